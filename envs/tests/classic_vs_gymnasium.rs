//! Replays trajectories recorded from Gymnasium 1.2.3 (`scripts/record_classic_fixtures.py`,
//! fixtures in `tests/fixtures/<id>.json`) through the Rust classic-control envs, each wrapped in
//! `TimeLimit` with its registered limit as `critic_envs::make` does: from the recorded initial
//! state and actions, observations and rewards must agree within 1e-5 and `terminated` and
//! `truncated` exactly.

use std::path::PathBuf;

use critic_envs::classic::{Acrobot, CartPole, MountainCarContinuous, Pendulum};
use critic_envs::wrappers::TimeLimit;
use critic_envs::{Action, BoxSpace, Env, NATIVE_ENVS, Space};
use serde_json::Value;

const TOLERANCE: f64 = 1e-5;

/// The state access the four classic envs share.
trait Classic: Env {
    fn make() -> Self;
    fn state(&self) -> Vec<f64>;
    fn set_state(&mut self, state: &[f64]);
    fn observation(&self) -> Vec<f64>;
}

macro_rules! classic {
    ($($ty:ty),*) => {$(
        impl Classic for $ty {
            fn make() -> Self {
                <$ty>::new()
            }
            fn state(&self) -> Vec<f64> {
                <$ty>::state(self)
            }
            fn set_state(&mut self, state: &[f64]) {
                <$ty>::set_state(self, state)
            }
            fn observation(&self) -> Vec<f64> {
                <$ty>::observation(self)
            }
        }
    )*};
}
classic!(CartPole, Pendulum, MountainCarContinuous, Acrobot);

fn load(id: &str) -> Value {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(format!("{id}.json"));
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| {
        panic!(
            "cannot read {}: {e}; run scripts/record_classic_fixtures.py",
            path.display()
        )
    });
    serde_json::from_str(&text)
        .unwrap_or_else(|e| panic!("{} is not valid JSON: {e}", path.display()))
}

fn floats(v: &Value) -> Vec<f64> {
    v.as_array()
        .expect("an array")
        .iter()
        .map(|x| x.as_f64().expect("a number"))
        .collect()
}

/// Float32 bounds, written as numbers or `"inf"`/`"-inf"`. serde_json's default float parser
/// may be off by one f64 ulp, so the values are rounded back to the f32 they came from.
fn bounds(v: &Value) -> Vec<f64> {
    let bound = |x: &Value| match x.as_str() {
        Some("inf") => f64::INFINITY,
        Some("-inf") => f64::NEG_INFINITY,
        _ => x.as_f64().expect("a bound") as f32 as f64,
    };
    v.as_array().expect("an array").iter().map(bound).collect()
}

fn space(v: &Value) -> Space {
    match v.get("discrete") {
        Some(n) => Space::Discrete(n.as_u64().expect("n") as usize),
        None => Space::Box(BoxSpace {
            low: bounds(&v["low"]),
            high: bounds(&v["high"]),
            shape: v["shape"]
                .as_array()
                .unwrap()
                .iter()
                .map(|d| d.as_u64().unwrap() as usize)
                .collect(),
        }),
    }
}

fn action(v: &Value) -> Action {
    match v.as_u64() {
        Some(a) => Action::Discrete(a as usize),
        None => Action::Box(floats(v)),
    }
}

fn assert_close(what: &str, rust: &[f64], gym: &[f64], max_err: &mut f64) {
    assert_eq!(
        rust.len(),
        gym.len(),
        "{what}: lengths differ: rust {rust:?}, gymnasium {gym:?}"
    );
    for (r, g) in rust.iter().zip(gym) {
        let err = (r - g).abs();
        *max_err = max_err.max(err);
        assert!(err <= TOLERANCE, "{what}: rust {rust:?}, gymnasium {gym:?}");
    }
}

fn replay<E: Classic>(id: &str) {
    let fixture = load(id);
    assert_eq!(fixture["id"], id);
    assert_eq!(fixture["gymnasium_version"], "1.2.3");
    let spec = NATIVE_ENVS
        .iter()
        .find(|s| s.id == id)
        .expect("a native env");
    assert_eq!(
        fixture["max_episode_steps"].as_u64(),
        Some(spec.max_episode_steps as u64),
        "{id}: time limit"
    );

    let mut env = TimeLimit::new(E::make(), spec.max_episode_steps);
    assert_eq!(env.id(), id);
    assert_eq!(
        env.observation_space(),
        &space(&fixture["observation_space"]),
        "{id}: observation space"
    );
    assert_eq!(
        env.action_space(),
        &space(&fixture["action_space"]),
        "{id}: action space"
    );

    let (mut max_obs_err, mut max_reward_err, mut steps) = (0.0f64, 0.0f64, 0usize);
    for episode in fixture["episodes"].as_array().expect("episodes") {
        let seed = episode["seed"].as_u64().expect("seed");
        let label = format!("{id} seed {seed} ({})", episode["policy"]);
        env.reset(Some(seed)).expect("reset");
        let state = floats(&episode["state"]);
        env.inner_mut().set_state(&state);
        assert_eq!(
            env.inner().state(),
            state,
            "{label}: set_state/state round trip"
        );
        assert_close(
            &format!("{label}: reset observation"),
            &env.inner().observation(),
            &floats(&episode["reset_obs"]),
            &mut max_obs_err,
        );

        let column = |key: &str| {
            episode[key]
                .as_array()
                .unwrap_or_else(|| panic!("{label}: no {key}"))
        };
        let (actions, observations) = (column("actions"), column("obs"));
        let (rewards, terminated, truncated) =
            (column("rewards"), column("terminated"), column("truncated"));
        let n = actions.len();
        assert!(
            n > 0
                && [observations, rewards, terminated, truncated]
                    .iter()
                    .all(|c| c.len() == n)
        );
        for t in 0..n {
            let what = format!("{label}, step {}", t + 1);
            let step = env
                .step(&action(&actions[t]))
                .unwrap_or_else(|e| panic!("{what}: {e}"));
            assert_close(
                &format!("{what}: observation"),
                &step.obs,
                &floats(&observations[t]),
                &mut max_obs_err,
            );
            let reward = rewards[t].as_f64().unwrap();
            assert_close(
                &format!("{what}: reward"),
                &[step.reward],
                &[reward],
                &mut max_reward_err,
            );
            assert_eq!(
                step.terminated,
                terminated[t].as_bool().unwrap(),
                "{what}: terminated"
            );
            assert_eq!(
                step.truncated,
                truncated[t].as_bool().unwrap(),
                "{what}: truncated"
            );
            if step.done() {
                assert_eq!(
                    t + 1,
                    n,
                    "{what}: the episode ended before the recording did"
                );
            }
        }
        steps += n;
    }
    println!(
        "{id}: {steps} steps match; max |obs error| {max_obs_err:.3e}, max |reward error| {max_reward_err:.3e}"
    );
}

#[test]
fn cartpole_matches_gymnasium() {
    replay::<CartPole>("CartPole-v1");
}

#[test]
fn pendulum_matches_gymnasium() {
    replay::<Pendulum>("Pendulum-v1");
}

#[test]
fn mountain_car_continuous_matches_gymnasium() {
    replay::<MountainCarContinuous>("MountainCarContinuous-v0");
}

#[test]
fn acrobot_matches_gymnasium() {
    replay::<Acrobot>("Acrobot-v1");
}

/// The fixtures between them cover both ways an episode ends.
#[test]
fn fixtures_cover_termination_and_truncation() {
    let (mut terminated, mut truncated) = (0, 0);
    for spec in NATIVE_ENVS {
        for episode in load(spec.id)["episodes"].as_array().unwrap() {
            let last = |key: &str| {
                episode[key]
                    .as_array()
                    .unwrap()
                    .last()
                    .unwrap()
                    .as_bool()
                    .unwrap()
            };
            terminated += last("terminated") as usize;
            truncated += last("truncated") as usize;
        }
    }
    assert!(
        terminated > 0 && truncated > 0,
        "terminated {terminated}, truncated {truncated}"
    );
}
