//! critic's native `CartPole-v1` and `Pendulum-v1` against the same envs in Gymnasium, through
//! the adapter: the Gymnasium env is reset with a seed, its `env.unwrapped.state` goes into the
//! native env, and both step with the same actions through at least one episode end.
//! Observations and rewards must agree within 1e-5, `terminated` and `truncated` exactly.
//!
//! Needs the project's venv (`bash scripts/setup-python.sh`).
#![cfg(feature = "gymnasium")]

use critic_envs::classic::{CartPole, Pendulum};
use critic_envs::gymnasium::{GymEnv, python_setup};
use critic_envs::wrappers::TimeLimit;
use critic_envs::{Action, Env, Step};

const TOLERANCE: f64 = 1e-5;

fn setup() {
    if let Err(e) = python_setup(None) {
        panic!("{e}");
    }
}

fn assert_close(what: &str, ours: &[f64], theirs: &[f64]) {
    assert_eq!(ours.len(), theirs.len(), "{what}: lengths differ");
    for (a, b) in ours.iter().zip(theirs) {
        assert!(
            (a - b).abs() <= TOLERANCE,
            "{what}: native {ours:?}, Gymnasium {theirs:?}"
        );
    }
}

fn assert_same_step(what: &str, native: &Step, gym: &Step) {
    assert_close(what, &native.obs, &gym.obs);
    assert!(
        (native.reward - gym.reward).abs() <= TOLERANCE,
        "{what}: reward native {}, Gymnasium {}",
        native.reward,
        gym.reward
    );
    assert_eq!(
        (native.terminated, native.truncated),
        (gym.terminated, gym.truncated),
        "{what}: (terminated, truncated) differ"
    );
}

#[test]
fn cartpole_matches_gymnasium() {
    setup();
    let mut gym = GymEnv::make("CartPole-v1").unwrap();
    let mut native = TimeLimit::new(CartPole::new(), 500);
    assert_eq!(gym.id(), "CartPole-v1");
    assert_eq!(gym.observation_space(), native.observation_space());
    assert_eq!(gym.action_space(), native.action_space());
    assert_eq!(gym.max_episode_steps(), Some(500));

    let (mut terminations, mut truncations, mut steps) = (0, 0, 0);
    // Seed 0: always push right (terminates fast). Seed 1: a balancing policy (runs long, maybe
    // to the time limit). Seed 2: a fixed pseudo-random pattern.
    for seed in [0u64, 1, 2] {
        let reset = gym.reset(Some(seed)).unwrap();
        let state = gym.unwrapped_attr("state").unwrap();
        assert_eq!(state.len(), 4);
        native.reset(Some(seed)).unwrap();
        native.inner_mut().set_state(&state);
        assert_close(
            "reset observation",
            &native.inner().observation(),
            &reset.obs,
        );
        let mut obs = reset.obs;
        for t in 0..600usize {
            let a = match seed {
                0 => 1,
                1 => usize::from(obs[2] + 0.5 * obs[3] > 0.0),
                _ => (t * 7 + t / 3) % 2,
            };
            let action = Action::Discrete(a);
            let g = gym.step(&action).unwrap();
            let n = native.step(&action).unwrap();
            assert_same_step(&format!("seed {seed}, step {t}"), &n, &g);
            steps += 1;
            obs = g.obs.clone();
            if g.done() {
                terminations += usize::from(g.terminated);
                truncations += usize::from(g.truncated);
                break;
            }
        }
    }
    assert!(terminations >= 1, "no episode terminated");
    assert!(steps >= 36, "only {steps} steps compared");
    eprintln!("CartPole: {steps} steps, {terminations} terminations, {truncations} truncations");
}

#[test]
fn pendulum_matches_gymnasium() {
    setup();
    let mut gym = GymEnv::make("Pendulum-v1").unwrap();
    let mut native = TimeLimit::new(Pendulum::new(), 200);
    assert_eq!(gym.observation_space(), native.observation_space());
    assert_eq!(gym.action_space(), native.action_space());
    assert_eq!(gym.max_episode_steps(), Some(200));

    for seed in [3u64, 4] {
        let reset = gym.reset(Some(seed)).unwrap();
        let state = gym.unwrapped_attr("state").unwrap();
        assert_eq!(state.len(), 2);
        native.reset(Some(seed)).unwrap();
        native.inner_mut().set_state(&state);
        assert_close(
            "reset observation",
            &native.inner().observation(),
            &reset.obs,
        );
        let mut truncated = false;
        for t in 0..200usize {
            // Torques exact in float32, some outside [-2, 2] (both envs clip them).
            let u = ((t * 5 + seed as usize) % 21) as f64 * 0.25 - 2.5;
            let action = Action::Box(vec![u]);
            let g = gym.step(&action).unwrap();
            let n = native.step(&action).unwrap();
            assert_same_step(&format!("seed {seed}, step {t}"), &n, &g);
            if g.done() {
                assert_eq!(t, 199, "Pendulum ends only at its time limit");
                truncated = g.truncated;
                break;
            }
        }
        assert!(truncated, "the episode was not truncated at 200 steps");
    }
}
