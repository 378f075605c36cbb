//! `VecEnv` clips actions and records episode statistics itself, and saves and restores its
//! whole state: a restored vector continues exactly as the saved one.

use critic_envs::classic::Pendulum;
use critic_envs::wrappers::TimeLimit;
use critic_envs::{
    Action, Env, EnvError, EpisodeStats, Reset, Space, Step, VecEnv, VecEnvState, VecStep, make,
    make_vec,
};

fn actions(space: &Space, n: usize, t: usize) -> Vec<Action> {
    (0..n)
        .map(|i| match space {
            Space::Discrete(k) => Action::Discrete((t / (5 + i)) % k),
            // Out of the bounds [-2, 2] half the time: the vector clips them.
            Space::Box(b) => Action::Box(
                (0..b.flat_dim())
                    .map(|j| ((t * 7 + i * 5 + j * 3 + t / 5) % 11) as f64 - 5.0)
                    .collect(),
            ),
        })
        .collect()
}

fn run(vec: &mut VecEnv, from: usize, steps: usize) -> Vec<VecStep> {
    (from..from + steps)
        .map(|t| {
            let a = actions(vec.action_space(), vec.num_envs(), t);
            vec.step(&a).unwrap()
        })
        .collect()
}

fn through_text(state: &VecEnvState) -> VecEnvState {
    serde_json::from_str(&serde_json::to_string(state).unwrap()).unwrap()
}

#[test]
fn vec_envs_continue_exactly_after_a_restore() {
    for (id, n, steps) in [("CartPole-v1", 3, 300), ("Pendulum-v1", 2, 450)] {
        let mut vec = make_vec(id, n).unwrap();
        vec.reset(5).unwrap();
        run(&mut vec, 0, 37);
        let saved = through_text(&vec.save_state().unwrap());
        assert!(saved.unsaved_envs().is_empty(), "{id}");
        let original = run(&mut vec, 37, steps);
        let ended: usize = original
            .iter()
            .map(|s| s.episodes.iter().flatten().count())
            .sum();
        assert!(ended >= 2 * n, "{id}: {ended} episodes ended");

        let mut restored = make_vec(id, n).unwrap();
        let fresh = restored.load_state(&saved, 999).unwrap();
        assert!(fresh.is_empty());
        let continued = run(&mut restored, 37, steps);
        assert_eq!(original, continued, "{id}");
        assert_eq!(restored.save_state().unwrap(), vec.save_state().unwrap());
    }
}

/// The first episode of each env, saved mid-way, reports its whole length and return after a
/// restore (the accumulators are part of the state).
#[test]
fn episode_statistics_span_the_restore() {
    let mut vec = make_vec("Pendulum-v1", 2).unwrap();
    vec.reset(0).unwrap();
    let before = run(&mut vec, 0, 120);
    let saved = vec.save_state().unwrap();
    assert_eq!(saved.episode_lengths, vec![120, 120]);
    let mut restored = make_vec("Pendulum-v1", 2).unwrap();
    restored.load_state(&saved, 0).unwrap();
    let after = run(&mut restored, 120, 80);
    let last = after.last().unwrap();
    for i in 0..2 {
        let total: f64 = before.iter().chain(&after).map(|s| s.rewards[i]).sum();
        let stats = last.episodes[i].expect("the time limit ends the episode");
        assert_eq!(stats.length, 200);
        assert!(
            (stats.episode_return - total).abs() < 1e-9,
            "{stats:?} vs {total}"
        );
    }
}

/// A vector of raw envs (a time limit only, no ClipAction or RecordEpisodeStatistics) gets
/// clipped actions and reports episode statistics.
#[test]
fn vec_env_clips_actions_and_records_episodes_itself() {
    let raw = || -> Box<dyn Env> { Box::new(TimeLimit::new(Pendulum::new(), 10)) };
    let mut a = VecEnv::new(vec![raw(), raw()]).unwrap();
    let mut b = VecEnv::new(vec![raw(), raw()]).unwrap();
    assert_eq!(a.reset(3).unwrap(), b.reset(3).unwrap());
    let mut total = [0.0; 2];
    for t in 1..=10 {
        let sa = a
            .step(&[Action::Box(vec![7.5]), Action::Box(vec![-30.0])])
            .unwrap();
        let sb = b
            .step(&[Action::Box(vec![2.0]), Action::Box(vec![-2.0])])
            .unwrap();
        assert_eq!(sa, sb, "step {t}: beyond the bounds is the bound");
        for (i, r) in sa.rewards.iter().enumerate() {
            total[i] += r;
        }
        if t < 10 {
            assert_eq!(sa.episodes, vec![None, None]);
        } else {
            let expected: Vec<_> = total
                .iter()
                .map(|&episode_return| {
                    Some(EpisodeStats {
                        episode_return,
                        length: 10,
                    })
                })
                .collect();
            assert_eq!(sa.episodes, expected);
        }
    }
    // Wrong-length actions are still errors.
    let err = a.step(&[Action::Box(vec![]), Action::Box(vec![0.0])]);
    assert!(
        matches!(err, Err(EnvError::InvalidAction { .. })),
        "{err:?}"
    );
    let err = a.step(&[Action::Box(vec![0.0, 1.0]), Action::Box(vec![0.0])]);
    assert!(
        matches!(err, Err(EnvError::InvalidAction { .. })),
        "{err:?}"
    );
}

/// An env that cannot save its state: the default `save_state`. Counts its steps; its first
/// observation is its reset seed.
struct Counter {
    spaces: (Space, Space),
    t: f64,
}

impl Counter {
    fn boxed() -> Box<dyn Env> {
        Box::new(Counter {
            spaces: (
                Space::Box(critic_envs::BoxSpace::uniform(-1e9, 1e9, 1)),
                Space::Discrete(2),
            ),
            t: 0.0,
        })
    }
}

impl Env for Counter {
    fn id(&self) -> &str {
        "Counter-v0"
    }
    fn observation_space(&self) -> &Space {
        &self.spaces.0
    }
    fn action_space(&self) -> &Space {
        &self.spaces.1
    }
    fn reset(&mut self, seed: Option<u64>) -> Result<Reset, EnvError> {
        self.t = seed.map_or(0.0, |s| s as f64);
        Ok(Reset {
            obs: vec![self.t],
            info: Default::default(),
        })
    }
    fn step(&mut self, _: &Action) -> Result<Step, EnvError> {
        self.t += 1.0;
        Ok(Step {
            obs: vec![self.t],
            reward: 1.0,
            terminated: false,
            truncated: false,
            info: Default::default(),
        })
    }
}

#[test]
fn envs_that_cannot_save_are_reset_with_the_fresh_seed() {
    let mut vec = VecEnv::new(vec![Counter::boxed(), Counter::boxed()]).unwrap();
    vec.reset(0).unwrap();
    run(&mut vec, 0, 4);
    let saved = through_text(&vec.save_state().unwrap());
    assert_eq!(saved.unsaved_envs(), vec![0, 1]);
    assert_eq!(saved.steps, vec![4, 4]);

    let mut restored = VecEnv::new(vec![Counter::boxed(), Counter::boxed()]).unwrap();
    let fresh = restored.load_state(&saved, 100).unwrap();
    assert_eq!(fresh, vec![(0, vec![100.0]), (1, vec![101.0])]);
    let step = restored
        .step(&[Action::Discrete(0), Action::Discrete(1)])
        .unwrap();
    assert_eq!(step.obs, vec![101.0, 102.0]);
    let state = restored.save_state().unwrap();
    assert_eq!(state.episode_lengths, vec![1, 1], "accumulators restart");
    assert_eq!(state.steps, vec![5, 5], "step counters continue");
}

#[test]
fn mixed_vectors_report_only_the_unsaved_envs() {
    let state = VecEnvState {
        ids: vec!["CartPole-v1".into(), "Counter-v0".into()],
        steps: vec![0, 0],
        episode_returns: vec![0.0, 0.0],
        episode_lengths: vec![0, 0],
        started: true,
        envs: vec![Some(serde_json::json!({})), None],
    };
    assert_eq!(state.unsaved_envs(), vec![1]);
}

#[test]
fn mismatched_states_are_errors() {
    let mut two = make_vec("CartPole-v1", 2).unwrap();
    two.reset(0).unwrap();
    let saved = two.save_state().unwrap();

    let mut three = make_vec("CartPole-v1", 3).unwrap();
    let err = three.load_state(&saved, 0).unwrap_err().to_string();
    assert!(err.contains("2 ids") && err.contains("3 envs"), "{err}");

    let mut other = make_vec("Acrobot-v1", 2).unwrap();
    let err = other.load_state(&saved, 0).unwrap_err().to_string();
    assert!(
        err.contains("CartPole-v1") && err.contains("Acrobot-v1"),
        "{err}"
    );

    let mut short = saved.clone();
    short.episode_returns.pop();
    let err = two.load_state(&short, 0).unwrap_err().to_string();
    assert!(err.contains("1 episode returns"), "{err}");

    let mut broken = saved.clone();
    broken.envs[1] = Some(serde_json::json!({"elapsed": 1, "env": {"env": "CartPole-v1"}}));
    let err = two.load_state(&broken, 0).unwrap_err().to_string();
    assert!(
        err.contains("CartPole-v1") && err.contains("cannot load"),
        "{err}"
    );

    // A vector of the right envs loads a saved state even before its own reset.
    let mut fresh = VecEnv::new(vec![
        make("CartPole-v1").unwrap(),
        make("CartPole-v1").unwrap(),
    ])
    .unwrap();
    fresh.load_state(&saved, 0).unwrap();
    fresh
        .step(&[Action::Discrete(0), Action::Discrete(1)])
        .unwrap();
}
