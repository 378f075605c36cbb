//! Saved states of Gymnasium MuJoCo envs: a `GymEnv` restored from a saved state (through JSON
//! text) continues bit for bit, resets (`reset(None)`, so `np_random` matters) included; a
//! non-MuJoCo Gymnasium env cannot save its state.
//!
//! Needs the project's venv (`bash scripts/setup-python.sh`).
#![cfg(feature = "gymnasium")]

use critic_envs::gymnasium::{GymEnv, python_setup};
use critic_envs::{Action, Env, EnvState, VecEnv};

fn setup() {
    if let Err(e) = python_setup(None) {
        panic!("{e}");
    }
}

/// Fixed pseudo-random actions in [-1, 1]: strong enough that the robots fall (episodes
/// terminate).
fn action(t: usize, dim: usize) -> Action {
    Action::Box(
        (0..dim)
            .map(|j| ((t * 7 + j * 3 + t / 5) % 11) as f64 / 5.0 - 1.0)
            .collect(),
    )
}

#[derive(Debug, PartialEq)]
struct Record {
    obs: Vec<Vec<f64>>,
    rewards: Vec<f64>,
    flags: Vec<(bool, bool)>,
    reset_obs: Vec<Vec<f64>>,
}

fn run(env: &mut GymEnv, from: usize, steps: usize) -> Record {
    let dim = env.action_space().flat_dim();
    let mut r = Record {
        obs: vec![],
        rewards: vec![],
        flags: vec![],
        reset_obs: vec![],
    };
    for t in from..from + steps {
        let step = env.step(&action(t, dim)).unwrap();
        r.obs.push(step.obs.clone());
        r.rewards.push(step.reward);
        r.flags.push((step.terminated, step.truncated));
        if step.done() {
            r.reset_obs.push(env.reset(None).unwrap().obs);
        }
    }
    r
}

fn through_text(state: &EnvState) -> EnvState {
    serde_json::from_str(&serde_json::to_string(state).unwrap()).unwrap()
}

/// Save after `warmup` steps, run `steps` more; a new env loads the state and runs the same
/// steps: everything is identical. Returns the number of episode ends.
fn check_continuation(id: &str, warmup: usize, steps: usize) -> usize {
    setup();
    let mut env = GymEnv::make(id).unwrap();
    env.reset(Some(3)).unwrap();
    let _ = run(&mut env, 0, warmup);
    let saved = through_text(&env.save_state().unwrap().expect("MuJoCo envs save state"));
    assert!(
        saved["python"].is_string(),
        "{id}: Python's JSON is kept as a string"
    );
    let original = run(&mut env, warmup, steps);

    let mut restored = GymEnv::make(id).unwrap();
    restored.load_state(&saved).unwrap();
    let continued = run(&mut restored, warmup, steps);
    assert_eq!(original.obs, continued.obs, "{id}: observations");
    assert_eq!(original.rewards, continued.rewards, "{id}: rewards");
    assert_eq!(original.flags, continued.flags, "{id}: flags");
    assert_eq!(
        original.reset_obs, continued.reset_obs,
        "{id}: reset observations"
    );
    original.reset_obs.len()
}

#[test]
fn hopper_continues_bit_for_bit_after_a_restore() {
    let ends = check_continuation("Hopper-v5", 37, 300);
    assert!(
        ends >= 1,
        "the Hopper must fall at least once: {ends} episode ends"
    );
}

#[test]
fn walker2d_and_ant_continue_bit_for_bit_after_a_restore() {
    check_continuation("Walker2d-v5", 20, 80);
    // Ant's step reads the torso position MuJoCo computed before the last substep (data.xpos),
    // which is not in MuJoCo's integration state: this fails if it is not restored.
    check_continuation("Ant-v5", 10, 30);
}

/// The state includes Gymnasium's TimeLimit count and the "terminated, needs a reset" phase.
#[test]
fn time_limit_count_and_phase_are_restored() {
    setup();
    let mut env = GymEnv::make("Hopper-v5").unwrap();
    env.reset(Some(0)).unwrap();
    // Push hard until the Hopper falls, then save.
    let mut t = 0;
    while !env
        .step(&Action::Box(vec![1.0, -1.0, 1.0]))
        .unwrap()
        .terminated
    {
        t += 1;
        assert!(t < 1000);
    }
    let saved = through_text(&env.save_state().unwrap().unwrap());
    let mut restored = GymEnv::make("Hopper-v5").unwrap();
    restored.load_state(&saved).unwrap();
    assert!(
        restored.step(&Action::Box(vec![0.0; 3])).is_err(),
        "terminated: needs a reset"
    );
    assert_eq!(
        restored.reset(None).unwrap().obs,
        env.reset(None).unwrap().obs
    );

    // A state saved 3 steps before the time limit truncates 3 steps after the restore.
    let mut env = GymEnv::make("InvertedPendulum-v5").unwrap();
    let limit = env.max_episode_steps().unwrap();
    env.reset(Some(0)).unwrap();
    let saved = {
        let mut s = env.save_state().unwrap().unwrap();
        let mut python: serde_json::Value =
            serde_json::from_str(s["python"].as_str().unwrap()).unwrap();
        python["elapsed_steps"] = serde_json::json!(limit - 3);
        s["python"] = serde_json::json!(python.to_string());
        s
    };
    let mut restored = GymEnv::make("InvertedPendulum-v5").unwrap();
    restored.load_state(&saved).unwrap();
    for k in 1..=3 {
        let step = restored.step(&Action::Box(vec![0.0])).unwrap();
        assert_eq!(step.truncated, k == 3, "step {k}");
    }
}

#[test]
fn non_mujoco_envs_cannot_save_and_bad_states_are_errors() {
    setup();
    let mut cartpole = GymEnv::make("CartPole-v1").unwrap();
    cartpole.reset(Some(0)).unwrap();
    assert_eq!(cartpole.save_state().unwrap(), None);

    let mut hopper = GymEnv::make("Hopper-v5").unwrap();
    hopper.reset(Some(0)).unwrap();
    let good = hopper.save_state().unwrap().unwrap();
    let walker_state = {
        let mut w = GymEnv::make("Walker2d-v5").unwrap();
        w.reset(Some(0)).unwrap();
        w.save_state().unwrap().unwrap()
    };
    let mut renamed = walker_state.clone();
    renamed["env"] = serde_json::json!("Hopper-v5");
    let mut unknown_phase = good.clone();
    unknown_phase["blocked"] = serde_json::json!("sleeping");
    let mut bad_python = good.clone();
    bad_python["python"] = serde_json::json!("{\"format\": 1}");
    for (state, expect) in [
        (serde_json::json!([1, 2]), "expected"),
        (walker_state, "Walker2d-v5"),
        (renamed, "values"),
        (unknown_phase, "sleeping"),
        (bad_python, "KeyError"),
    ] {
        let mut env = GymEnv::make("Hopper-v5").unwrap();
        let err = env.load_state(&state).unwrap_err().to_string();
        assert!(
            err.contains(expect) && err.contains("Hopper-v5"),
            "{state}: {err}"
        );
    }
    let err = cartpole.load_state(&good).unwrap_err().to_string();
    assert!(err.contains("Hopper-v5"), "{err}");
    // A mismatched state did not break the env.
    hopper.step(&Action::Box(vec![0.0; 3])).unwrap();
}

/// A vector of MuJoCo envs saves and restores under one Python attachment and continues
/// exactly; a vector of non-MuJoCo Gymnasium envs reports them all unsaved.
#[test]
fn vec_of_gym_envs_saves_and_restores() {
    setup();
    let make = || -> Box<dyn Env> { Box::new(GymEnv::make("Hopper-v5").unwrap()) };
    let mut vec = VecEnv::new(vec![make(), make()]).unwrap();
    vec.reset(1).unwrap();
    let step = |vec: &mut VecEnv, t: usize| {
        let actions = vec![action(t, 3), action(t + 50, 3)];
        vec.step(&actions).unwrap()
    };
    for t in 0..15 {
        step(&mut vec, t);
    }
    let saved = vec.save_state().unwrap();
    let saved: critic_envs::VecEnvState =
        serde_json::from_str(&serde_json::to_string(&saved).unwrap()).unwrap();
    let original: Vec<_> = (15..140).map(|t| step(&mut vec, t)).collect();
    let mut restored = VecEnv::new(vec![make(), make()]).unwrap();
    assert!(restored.load_state(&saved, 0).unwrap().is_empty());
    let continued: Vec<_> = (15..140).map(|t| step(&mut restored, t)).collect();
    assert_eq!(original, continued);

    let cartpoles: Vec<Box<dyn Env>> = (0..2)
        .map(|_| Box::new(GymEnv::make("CartPole-v1").unwrap()) as Box<dyn Env>)
        .collect();
    let mut cartpoles = VecEnv::new(cartpoles).unwrap();
    cartpoles.reset(0).unwrap();
    assert_eq!(cartpoles.save_state().unwrap().unsaved_envs(), vec![0, 1]);
}
