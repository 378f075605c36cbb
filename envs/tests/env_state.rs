//! Saved env states: every native env (through `make`, so with its `TimeLimit`) continues
//! exactly after `save_state` → JSON text → `load_state` on a fresh env; bad states are errors.

use critic_envs::wrappers::{ClipAction, RecordEpisodeStatistics, TimeLimit};
use critic_envs::{Action, Env, EnvState, NATIVE_ENVS, Space, make};

/// A fixed, deterministic action for step `t` of an env with `space`, that ends episodes now
/// and then (CartPole falls, Acrobot flails, MountainCar pushes past the bounds).
fn action(space: &Space, t: usize) -> Action {
    match space {
        Space::Discrete(n) => Action::Discrete((t / 7) % n),
        Space::Box(b) => Action::Box(
            (0..b.flat_dim())
                .map(|j| ((t * 7 + j * 3 + t / 5) % 11) as f64 / 2.0 - 2.5)
                .collect(),
        ),
    }
}

/// Everything a rollout shows: per step the observation, reward and flags, and the
/// observation of the `reset(None)` that followed an episode end.
#[derive(Debug, PartialEq)]
struct Record {
    obs: Vec<Vec<f64>>,
    rewards: Vec<f64>,
    flags: Vec<(bool, bool)>,
    reset_obs: Vec<Vec<f64>>,
}

fn run(env: &mut dyn Env, from: usize, steps: usize) -> Record {
    let mut r = Record {
        obs: vec![],
        rewards: vec![],
        flags: vec![],
        reset_obs: vec![],
    };
    for t in from..from + steps {
        let step = env.step(&action(env.action_space(), t)).unwrap();
        r.obs.push(step.obs.clone());
        r.rewards.push(step.reward);
        r.flags.push((step.terminated, step.truncated));
        if step.done() {
            r.reset_obs.push(env.reset(None).unwrap().obs);
        }
    }
    r
}

/// Through JSON text and back, as a checkpoint file would hold it.
fn through_text(state: &EnvState) -> EnvState {
    let text = serde_json::to_string(state).unwrap();
    serde_json::from_str(&text).unwrap()
}

#[test]
fn native_envs_continue_exactly_after_a_restore() {
    for spec in NATIVE_ENVS {
        // Long enough for several episode ends: Pendulum's time limit (200) included.
        let steps = match spec.id {
            "Pendulum-v1" => 450,
            "MountainCarContinuous-v0" => 2100,
            _ => 1200,
        };
        let mut env = make(spec.id).unwrap();
        env.reset(Some(11)).unwrap();
        let warmup = run(&mut *env, 0, 23);
        let saved = through_text(&env.save_state().unwrap().expect("native envs save state"));
        let original = run(&mut *env, 23, steps);
        assert!(
            original.reset_obs.len() >= 2,
            "{}: only {} episode ends",
            spec.id,
            original.reset_obs.len()
        );

        let mut restored = make(spec.id).unwrap();
        restored.load_state(&saved).unwrap();
        let continued = run(&mut *restored, 23, steps);
        assert_eq!(original, continued, "{}", spec.id);
        // A state saved again after loading is the same state.
        let mut again = make(spec.id).unwrap();
        again.load_state(&saved).unwrap();
        assert_eq!(
            again.save_state().unwrap().as_ref(),
            Some(&saved),
            "{}",
            spec.id
        );
        // And the warm-up did step (the test compares something).
        assert_eq!(warmup.obs.len(), 23);
    }
}

/// The restore covers the time limit's count: a state saved 10 steps before the limit
/// truncates 10 steps later.
#[test]
fn time_limit_count_is_restored() {
    let mut env = make("Pendulum-v1").unwrap();
    env.reset(Some(0)).unwrap();
    for _ in 0..190 {
        env.step(&Action::Box(vec![0.0])).unwrap();
    }
    let saved = env.save_state().unwrap().unwrap();
    assert_eq!(saved["elapsed"], 190);
    let mut restored = make("Pendulum-v1").unwrap();
    restored.load_state(&saved).unwrap();
    for t in 1..=10 {
        let step = restored.step(&Action::Box(vec![0.0])).unwrap();
        assert_eq!(step.truncated, t == 10, "step {t}");
    }
}

/// The episode phase is part of the state: fresh and terminated envs refuse to step after a
/// restore too, and an unreset env's first `reset(None)` still uses the default seed.
#[test]
fn episode_phase_is_restored() {
    let fresh = make("CartPole-v1").unwrap();
    let saved = through_text(&fresh.save_state().unwrap().unwrap());
    let mut restored = make("CartPole-v1").unwrap();
    restored.load_state(&saved).unwrap();
    assert!(restored.step(&Action::Discrete(0)).is_err());
    assert_eq!(
        restored.reset(None).unwrap(),
        make("CartPole-v1").unwrap().reset(None).unwrap()
    );

    let mut env = make("CartPole-v1").unwrap();
    env.reset(Some(4)).unwrap();
    while !env.step(&Action::Discrete(1)).unwrap().terminated {}
    let saved = through_text(&env.save_state().unwrap().unwrap());
    let mut restored = make("CartPole-v1").unwrap();
    restored.load_state(&saved).unwrap();
    assert!(restored.step(&Action::Discrete(1)).is_err());
    assert_eq!(restored.reset(None).unwrap(), env.reset(None).unwrap());
}

#[test]
fn wrappers_save_their_counters_around_the_inner_state() {
    let make_env = || {
        RecordEpisodeStatistics::new(ClipAction::new(TimeLimit::new(
            critic_envs::classic::Pendulum::new(),
            50,
        )))
    };
    let mut env = make_env();
    env.reset(Some(2)).unwrap();
    for t in 0..30 {
        env.step(&action(env.action_space(), t)).unwrap();
    }
    let saved = through_text(&env.save_state().unwrap().unwrap());
    assert_eq!(saved["length"], 30);
    assert_eq!(saved["env"]["elapsed"], 30);
    let mut restored = make_env();
    restored.load_state(&saved).unwrap();
    let finish = |e: &mut dyn Env| {
        (30..50)
            .map(|t| e.step(&action(e.action_space(), t)).unwrap())
            .collect::<Vec<_>>()
    };
    let (a, b) = (finish(&mut env), finish(&mut restored));
    assert_eq!(a, b);
    let stats = b.last().unwrap().info.episode.expect("the episode ended");
    assert_eq!(stats.length, 50);
}

/// A tiny env that cannot save its state.
struct Opaque(Space, Space);
impl Env for Opaque {
    fn id(&self) -> &str {
        "Opaque-v0"
    }
    fn observation_space(&self) -> &Space {
        &self.0
    }
    fn action_space(&self) -> &Space {
        &self.1
    }
    fn reset(&mut self, _seed: Option<u64>) -> Result<critic_envs::Reset, critic_envs::EnvError> {
        unimplemented!()
    }
    fn step(&mut self, _: &Action) -> Result<critic_envs::Step, critic_envs::EnvError> {
        unimplemented!()
    }
}

#[test]
fn wrappers_of_an_env_without_state_have_none() {
    let opaque = || Opaque(Space::Discrete(2), Space::Discrete(2));
    assert_eq!(opaque().save_state().unwrap(), None);
    assert_eq!(TimeLimit::new(opaque(), 5).save_state().unwrap(), None);
    let wrapped = RecordEpisodeStatistics::new(ClipAction::new(opaque()));
    assert_eq!(wrapped.save_state().unwrap(), None);
    let err = TimeLimit::new(opaque(), 5)
        .load_state(&serde_json::json!({"elapsed": 0, "env": {}}))
        .unwrap_err();
    assert!(err.to_string().contains("cannot restore"), "{err}");
}

#[test]
fn bad_states_are_errors_that_say_what_is_wrong() {
    let mut cartpole = make("CartPole-v1").unwrap();
    cartpole.reset(Some(0)).unwrap();
    let good = cartpole.save_state().unwrap().unwrap();
    let mut pendulum = make("Pendulum-v1").unwrap();
    pendulum.reset(Some(0)).unwrap();
    let pendulum_state = pendulum.save_state().unwrap().unwrap();

    let with = |path: &[&str], value: serde_json::Value| {
        let mut s = good.clone();
        let mut at = &mut s;
        for key in &path[..path.len() - 1] {
            at = &mut at[*key];
        }
        at[path[path.len() - 1]] = value;
        s
    };
    let cases: Vec<(EnvState, &str)> = vec![
        (serde_json::json!(3), "JSON object"),
        (serde_json::json!({"env": good["env"].clone()}), "elapsed"),
        (with(&["elapsed"], serde_json::json!(-1)), "elapsed"),
        (with(&["elapsed"], serde_json::json!(501)), "limit"),
        (with(&["env"], serde_json::json!("x")), "CartPole-v1"),
        (pendulum_state, "Pendulum-v1"),
        (
            with(&["env", "state"], serde_json::json!([1.0, 2.0])),
            "4 values",
        ),
        (
            with(&["env", "phase"], serde_json::json!("flying")),
            "flying",
        ),
        (
            with(&["env", "rng", "seed"], serde_json::json!("00ff")),
            "64 hex digits",
        ),
        (
            with(&["env", "rng", "word_pos"], serde_json::json!(12)),
            "word_pos",
        ),
        (
            with(&["env", "rng", "word_pos"], serde_json::json!("-3")),
            "word_pos",
        ),
        (with(&["env", "extra"], serde_json::json!(1)), "extra"),
        (
            with(&["env", "state_is_f32"], serde_json::json!(true)),
            "state_is_f32",
        ),
    ];
    for (state, expect) in cases {
        let mut env = make("CartPole-v1").unwrap();
        let err = env
            .load_state(&state)
            .expect_err(&format!("loaded {state}"));
        let message = err.to_string();
        assert!(
            message.contains(expect) && message.contains("CartPole-v1"),
            "{state}: {message}"
        );
    }
    // MountainCarContinuous needs its flag.
    let mut car = make("MountainCarContinuous-v0").unwrap();
    car.reset(Some(0)).unwrap();
    let mut state = car.save_state().unwrap().unwrap();
    state["env"].as_object_mut().unwrap().remove("state_is_f32");
    let err = car.load_state(&state).unwrap_err().to_string();
    assert!(err.contains("state_is_f32"), "{err}");
}
