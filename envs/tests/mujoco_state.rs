//! Saved states of the native MuJoCo envs: an env restored from a saved state (through JSON
//! text) continues bit for bit, `reset(None)` draws included; a state of another env or a
//! damaged one is refused with an error.
#![cfg(feature = "mujoco")]

use critic_envs::mujoco::NATIVE_MUJOCO_IDS;
use critic_envs::{Action, Env, EnvState, make};

/// Fixed pseudo-random actions in [-1, 1]: strong enough that the robots fall.
fn action(t: usize, dim: usize) -> Action {
    Action::Box(
        (0..dim)
            .map(|j| ((t * 7 + j * 3 + t / 5) % 11) as f64 / 5.0 - 1.0)
            .collect(),
    )
}

/// Observations, rewards and flags of `steps` steps from `from`, resetting at episode ends.
fn run(env: &mut dyn Env, from: usize, steps: usize) -> Vec<(Vec<f64>, f64, bool, bool)> {
    let dim = env.action_space().flat_dim();
    (from..from + steps)
        .map(|t| {
            let s = env.step(&action(t, dim)).unwrap();
            let row = (s.obs.clone(), s.reward, s.terminated, s.truncated);
            if s.done() {
                env.reset(None).unwrap();
            }
            row
        })
        .collect()
}

fn through_text(state: &EnvState) -> EnvState {
    serde_json::from_str(&serde_json::to_string(state).unwrap()).unwrap()
}

#[test]
fn a_restored_env_continues_bit_for_bit() {
    for id in NATIVE_MUJOCO_IDS {
        let mut env = make(id).unwrap();
        env.reset(Some(3)).unwrap();
        run(env.as_mut(), 0, 37);
        let saved = through_text(&env.save_state().unwrap().expect("native MuJoCo saves"));
        let expected = run(env.as_mut(), 37, 300);
        let mut restored = make(id).unwrap();
        restored.load_state(&saved).unwrap();
        let got = run(restored.as_mut(), 37, 300);
        assert_eq!(got, expected, "{id}");
        assert!(
            expected.iter().any(|r| r.2 || r.3) || id == "HalfCheetah-v5",
            "{id}: no episode ended"
        );
    }
}

#[test]
fn wrong_or_damaged_states_are_refused() {
    let mut hopper = make("Hopper-v5").unwrap();
    hopper.reset(Some(1)).unwrap();
    let state = hopper.save_state().unwrap().unwrap();
    let mut walker = make("Walker2d-v5").unwrap();
    let e = walker.load_state(&state).unwrap_err().to_string();
    assert!(e.contains("state of `Hopper-v5`"), "{e}");
    let mut damaged = state.clone();
    damaged["env"]["physics"] = serde_json::json!([1.0, 2.0]);
    let mut fresh = make("Hopper-v5").unwrap();
    let e = fresh.load_state(&damaged).unwrap_err().to_string();
    assert!(e.contains("physics needs"), "{e}");
}
