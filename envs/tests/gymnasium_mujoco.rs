//! The Gymnasium adapter on MuJoCo envs and on error paths: a `Walker2d-v5` rollout through the
//! adapter (alone and in a `VecEnv` of one, so with Rust's autoreset) equals the same rollout
//! done directly in Python; the five MuJoCo tasks have the right spaces; Python exceptions,
//! unknown ids and NaN observations give the right errors; `check_env` passes on Gymnasium's
//! `CartPole-v1` and `Hopper-v5`.
//!
//! Needs the project's venv (`bash scripts/setup-python.sh`).
#![cfg(feature = "gymnasium")]

use std::collections::BTreeMap;
use std::ffi::CString;
use std::sync::Once;

use critic_envs::gymnasium::{GymEnv, python_setup, with_python};
use critic_envs::{Action, Env, EnvError, Space, VecEnv, check_env};
use pyo3::prelude::*;
use pyo3::types::PyDict;

fn setup() {
    if let Err(e) = python_setup(None) {
        panic!("{e}");
    }
}

/// A fixed action sequence for a Box space of `dim` elements in [-1, 1].
fn actions(steps: usize, dim: usize) -> Vec<Vec<f64>> {
    (0..steps)
        .map(|t| {
            (0..dim)
                .map(|j| ((t * 7 + j * 3 + t / 5) % 11) as f64 / 5.0 - 1.0)
                .collect()
        })
        .collect()
}

/// One rollout: the first observation, then per step the step's observation, reward and flags,
/// and the observation of the reset that followed an episode end.
#[derive(Debug, PartialEq)]
struct Rollout {
    first: Vec<f64>,
    obs: Vec<Vec<f64>>,
    rewards: Vec<f64>,
    terminated: Vec<bool>,
    truncated: Vec<bool>,
    reset_obs: Vec<Option<Vec<f64>>>,
}

/// The rollout done by Python alone: `gymnasium.make(id)`, `reset(seed=seed)`, then each
/// action as a float32 array, with `reset()` (no seed) after an episode end.
fn python_rollout(id: &str, seed: u64, actions: &[Vec<f64>]) -> Rollout {
    with_python(|py| {
        let locals = PyDict::new(py);
        locals.set_item("env_id", id).unwrap();
        locals.set_item("seed", seed).unwrap();
        locals.set_item("actions", actions.to_vec()).unwrap();
        py.run(
            cr#"
import gymnasium as gym
import numpy as np

env = gym.make(env_id)
first, _ = env.reset(seed=seed)
first = first.tolist()
obs, rewards, terminated, truncated, reset_obs = [], [], [], [], []
for a in actions:
    o, r, te, tr, _ = env.step(np.array(a, dtype=np.float32))
    obs.append(o.tolist())
    rewards.append(float(r))
    terminated.append(bool(te))
    truncated.append(bool(tr))
    if te or tr:
        reset_obs.append(env.reset()[0].tolist())
    else:
        reset_obs.append(None)
env.close()
"#,
            Some(&locals),
            None,
        )
        .unwrap_or_else(|e| panic!("the Python rollout failed: {e}"));
        let get = |k: &str| locals.get_item(k).unwrap().unwrap();
        Rollout {
            first: get("first").extract().unwrap(),
            obs: get("obs").extract().unwrap(),
            rewards: get("rewards").extract().unwrap(),
            terminated: get("terminated").extract().unwrap(),
            truncated: get("truncated").extract().unwrap(),
            reset_obs: get("reset_obs").extract().unwrap(),
        }
    })
}

#[test]
fn walker2d_rollout_equals_python() {
    setup();
    let (id, seed) = ("Walker2d-v5", 7);
    let acts = actions(400, 6);
    let expected = python_rollout(id, seed, &acts);
    let episode_ends = expected.reset_obs.iter().flatten().count();
    assert!(
        episode_ends >= 1,
        "the rollout should end an episode, to cover autoreset"
    );

    // The adapter alone, resetting by hand.
    let mut env = GymEnv::make(id).unwrap();
    let first = env.reset(Some(seed)).unwrap().obs;
    let mut got = Rollout {
        first,
        obs: vec![],
        rewards: vec![],
        terminated: vec![],
        truncated: vec![],
        reset_obs: vec![],
    };
    for a in &acts {
        let step = env.step(&Action::Box(a.clone())).unwrap();
        got.reset_obs
            .push(step.done().then(|| env.reset(None).unwrap().obs));
        got.obs.push(step.obs);
        got.rewards.push(step.reward);
        got.terminated.push(step.terminated);
        got.truncated.push(step.truncated);
    }
    assert_eq!(got, expected, "the adapter's rollout differs from Python's");

    // A vector of one: Rust's autoreset.
    let mut vec = VecEnv::new(vec![Box::new(GymEnv::make(id).unwrap()) as Box<dyn Env>]).unwrap();
    assert_eq!(vec.reset(seed).unwrap(), expected.first);
    for (t, a) in acts.iter().enumerate() {
        let step = vec.step(&[Action::Box(a.clone())]).unwrap();
        assert_eq!(step.rewards, [expected.rewards[t]], "step {t}");
        assert_eq!(step.terminated, [expected.terminated[t]], "step {t}");
        assert_eq!(step.truncated, [expected.truncated[t]], "step {t}");
        match &expected.reset_obs[t] {
            Some(reset) => {
                assert_eq!(
                    step.final_obs[0].as_ref(),
                    Some(&expected.obs[t]),
                    "step {t}"
                );
                assert_eq!(&step.obs, reset, "step {t}: the autoreset observation");
            }
            None => {
                assert_eq!(step.final_obs[0], None, "step {t}");
                assert_eq!(step.obs, expected.obs[t], "step {t}");
            }
        }
    }
    eprintln!("Walker2d-v5: 400 steps, {episode_ends} episode ends, all equal");
}

#[test]
fn mujoco_tasks_have_gymnasiums_spaces() {
    setup();
    // (name, id, observation size, action size, action bound), as Gymnasium 1.2.3 has them.
    let tasks = [
        ("Hopper", "Hopper-v5", 11, 3, 1.0),
        ("Walker2d", "Walker2d-v5", 17, 6, 1.0),
        ("HalfCheetah", "HalfCheetah-v5", 17, 6, 1.0),
        ("Ant", "Ant-v5", 105, 8, 1.0),
        ("Humanoid", "Humanoid-v5", 348, 17, 0.4),
    ];
    // The short name is the native env (with the `mujoco` feature), `gym:NAME` Gymnasium's:
    // both have Gymnasium's spaces and time limit.
    let spellings = tasks.iter().flat_map(|t| {
        [
            (t.0.to_string(), !cfg!(feature = "mujoco")),
            (format!("gym:{}", t.0), true),
        ]
        .map(|(name, python)| (name, python, *t))
    });
    for (name, python, (_, id, obs_dim, act_dim, bound)) in spellings {
        let name = name.as_str();
        let mut env = critic_envs::make(name).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(env.id(), id);
        assert_eq!(env.uses_python(), python, "{name}");
        assert_eq!(env.max_episode_steps(), Some(1000), "{name}");
        let Space::Box(obs) = env.observation_space().clone() else {
            panic!("{name}: observation space is not a Box");
        };
        assert_eq!(obs.shape, [obs_dim], "{name}");
        assert!(obs.low.iter().all(|l| *l == f64::NEG_INFINITY), "{name}");
        let Space::Box(act) = env.action_space().clone() else {
            panic!("{name}: action space is not a Box");
        };
        assert_eq!(act.shape, [act_dim], "{name}");
        let bound32 = f64::from(bound as f32);
        assert!(
            act.low.iter().all(|l| *l == -bound32),
            "{name}: {:?}",
            act.low
        );
        assert!(
            act.high.iter().all(|h| *h == bound32),
            "{name}: {:?}",
            act.high
        );
        // Against what Gymnasium says directly.
        let (py_obs, py_act): (Vec<usize>, Vec<usize>) = with_python(|py| {
            let code = CString::new(format!(
                "__import__('gymnasium').make('{id}').observation_space.shape, \
                 __import__('gymnasium').make('{id}').action_space.shape"
            ))
            .unwrap();
            py.eval(&code, None, None).unwrap().extract().unwrap()
        });
        assert_eq!((py_obs, py_act), (vec![obs_dim], vec![act_dim]), "{name}");

        let reset = env.reset(Some(0)).unwrap();
        assert_eq!(reset.obs.len(), obs_dim, "{name}");
        let step = env.step(&Action::Box(vec![0.0; act_dim])).unwrap();
        assert_eq!(step.obs.len(), obs_dim, "{name}");
        assert!(step.reward.is_finite(), "{name}");
        assert!(
            step.info.values.contains_key("x_position"),
            "{name}: info {:?}",
            step.info.values
        );
    }
    assert!(!critic_envs::make("CartPole-v1").unwrap().uses_python());
}

#[test]
fn python_exceptions_become_errors_with_their_message() {
    setup();
    let mut env = GymEnv::make("Hopper-v5").unwrap();
    env.reset(Some(0)).unwrap();
    match env.step(&Action::Box(vec![0.0; 4])) {
        Err(EnvError::Other { env, message }) => {
            assert_eq!(env, "Hopper-v5");
            assert!(message.contains("ValueError"), "{message}");
            assert!(message.contains("Action dimension mismatch"), "{message}");
        }
        other => panic!("expected EnvError::Other, got {other:?}"),
    }
    // The env still works after the exception.
    env.step(&Action::Box(vec![0.0; 3])).unwrap();
    assert!(matches!(
        env.step(&Action::Discrete(0)),
        Err(EnvError::InvalidAction { .. })
    ));
}

#[test]
fn unknown_ids_are_unknown_envs() {
    setup();
    match critic_envs::make("NoSuchEnv-v0") {
        Err(EnvError::UnknownEnv { name, known }) => {
            assert_eq!(name, "NoSuchEnv-v0");
            assert!(known.contains("CartPole-v1"), "{known}");
            assert!(known.contains("Hopper-v5"), "{known}");
            assert!(known.contains("registered with Gymnasium"), "{known}");
        }
        Err(other) => panic!("expected UnknownEnv, got {other:?}"),
        Ok(env) => panic!("expected UnknownEnv, made {}", env.id()),
    }
    match GymEnv::make("Hoper-v5") {
        Err(EnvError::UnknownEnv { known, .. }) => {
            assert!(known.contains("Did you mean: `Hopper`"), "{known}")
        }
        other => panic!("expected UnknownEnv, got {other:?}"),
    }
    assert!(matches!(
        GymEnv::make("Hopper-v1"),
        Err(EnvError::UnknownEnv { .. })
    ));
}

/// Registers the test envs (once per process): `CriticTest/NanAfter{3,5}-v0` return NaN
/// observations after 3 or 5 steps; `CriticTest/DiscreteStart1-v0` has `Discrete(2, start=1)`
/// actions.
fn register_test_envs() {
    static ONCE: Once = Once::new();
    setup();
    ONCE.call_once(|| {
        with_python(|py| {
            let globals = PyDict::new(py);
            globals.set_item("__name__", "critic_test_envs").unwrap();
            py.run(
                cr#"
import gymnasium as gym
import numpy as np
from gymnasium import spaces


class NanAfter(gym.Env):
    def __init__(self, nan_after=3, start=0):
        self.observation_space = spaces.Box(-np.inf, np.inf, (2,), np.float64)
        self.action_space = spaces.Discrete(2, start=start)
        self.nan_after = nan_after
        self.t = 0

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return np.zeros(2), {}

    def step(self, action):
        self.t += 1
        x = np.nan if self.t > self.nan_after else float(self.t)
        info = {"t": self.t, "half": np.float32(0.5), "flag": True, "arr": np.zeros(2)}
        return np.array([x, 0.0]), 1.0, False, False, info


for name, kwargs in [
    ("CriticTest/NanAfter3-v0", {"nan_after": 3}),
    ("CriticTest/NanAfter5-v0", {"nan_after": 5}),
    ("CriticTest/DiscreteStart1-v0", {"start": 1}),
]:
    gym.register(id=name, entry_point=NanAfter, kwargs=kwargs, max_episode_steps=100)
"#,
                Some(&globals),
                None,
            )
            .unwrap_or_else(|e| panic!("registering the test envs failed: {e}"));
        });
    });
}

#[test]
fn nan_observations_are_caught_by_the_vector_env() {
    register_test_envs();
    let mut single = GymEnv::make("CriticTest/NanAfter3-v0").unwrap();
    single.reset(Some(0)).unwrap();
    let step = single.step(&Action::Discrete(1)).unwrap();
    // Float-valued scalars of the info dict, not bools or arrays.
    assert_eq!(
        step.info.values,
        BTreeMap::from([("half".to_string(), 0.5), ("t".to_string(), 1.0)])
    );

    let envs: Vec<Box<dyn Env>> = vec![
        Box::new(GymEnv::make("CriticTest/NanAfter5-v0").unwrap()),
        Box::new(GymEnv::make("CriticTest/NanAfter3-v0").unwrap()),
    ];
    let mut vec = VecEnv::new(envs).unwrap();
    vec.reset(0).unwrap();
    for _ in 0..3 {
        vec.step(&[Action::Discrete(0), Action::Discrete(1)])
            .unwrap();
    }
    match vec.step(&[Action::Discrete(0), Action::Discrete(1)]) {
        Err(EnvError::NonFinite {
            env,
            index,
            step,
            what,
        }) => {
            assert_eq!(
                (env.as_str(), index, step, what),
                ("CriticTest/NanAfter3-v0", 1, 4, "observation")
            );
        }
        other => panic!("expected NonFinite, got {other:?}"),
    }
}

#[test]
fn discrete_spaces_must_start_at_zero() {
    register_test_envs();
    match GymEnv::make("CriticTest/DiscreteStart1-v0") {
        Err(EnvError::Other { env, message }) => {
            assert_eq!(env, "CriticTest/DiscreteStart1-v0");
            assert!(message.contains("start=1"), "{message}");
        }
        other => panic!("expected EnvError::Other, got {other:?}"),
    }
}

#[test]
fn check_env_passes_on_gymnasium_envs() {
    setup();
    for id in ["CartPole-v1", "Hopper-v5"] {
        let mut env = GymEnv::make(id).unwrap();
        check_env(&mut env).unwrap_or_else(|e| panic!("{id}: {e}"));
    }
}

#[test]
fn python_setup_is_idempotent() {
    let info = python_setup(None).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(python_setup(Some(&info.venv)).unwrap(), info);
    assert_eq!(info.gymnasium_version, "1.2.3");
    match python_setup(Some(std::path::Path::new("/nonexistent/venv"))) {
        Err(EnvError::Python(message)) => {
            assert!(message.contains("already set up"), "{message}")
        }
        other => panic!("expected EnvError::Python, got {other:?}"),
    }
}
