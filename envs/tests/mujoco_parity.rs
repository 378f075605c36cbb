//! The native MuJoCo envs against Gymnasium's Python envs: from the same initial state
//! (Gymnasium's `set_state(qpos, qvel)` with the native env's), with the same actions, 1,000
//! steps of observations, rewards, terminated/truncated flags and info values agree bit for bit
//! (asserted exactly; the largest difference is printed, 0 on the reference machine). Each episode
//! end resets both envs: the Python env's reset restarts its time limit, then takes the
//! native env's new initial state.
//!
//! Needs the project's venv (`bash scripts/setup-python.sh`).
#![cfg(all(feature = "gymnasium", feature = "mujoco"))]

use std::collections::BTreeMap;

use critic_envs::gymnasium::{python_setup, with_python};
use critic_envs::mujoco::{MujocoEnv, NATIVE_MUJOCO_IDS};
use critic_envs::wrappers::TimeLimit;
use critic_envs::{Action, Env, Space, Step};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

const STEPS: usize = 1000;
/// Bit for bit: the same libmujoco, the same operations in the same order.
const TOLERANCE: f64 = 0.0;

struct PyStep {
    obs: Vec<f64>,
    reward: f64,
    terminated: bool,
    truncated: bool,
    info: BTreeMap<String, f64>,
}

fn py_step(env: &Bound<'_, PyAny>, action: &[f64]) -> PyStep {
    let py = env.py();
    let out = env
        .call_method1("step", (PyList::new(py, action).unwrap(),))
        .unwrap();
    let obs: Vec<f64> = out
        .get_item(0)
        .unwrap()
        .call_method0("tolist")
        .unwrap()
        .extract()
        .unwrap();
    let info = out.get_item(4).unwrap();
    let info = info.cast::<PyDict>().unwrap();
    let mut values = BTreeMap::new();
    for (k, v) in info.iter() {
        // Scalars only (Humanoid's tendon arrays are not in critic's Info).
        if let Ok(x) = v.extract::<f64>() {
            values.insert(k.extract::<String>().unwrap(), x);
        }
    }
    PyStep {
        obs,
        reward: out.get_item(1).unwrap().extract().unwrap(),
        terminated: out.get_item(2).unwrap().extract().unwrap(),
        truncated: out.get_item(3).unwrap().extract().unwrap(),
        info: values,
    }
}

/// Resets the Python env (its time limit too) and gives it the native env's state.
fn py_take_state(env: &Bound<'_, PyAny>, native: &MujocoEnv) {
    env.call_method0("reset").unwrap();
    let (qpos, qvel) = native.state();
    let np = env.py().import("numpy").unwrap();
    let arr = |v: &[f64]| {
        np.call_method1("array", (PyList::new(env.py(), v).unwrap(),))
            .unwrap()
    };
    env.getattr("unwrapped")
        .unwrap()
        .call_method1("set_state", (arr(&qpos), arr(&qvel)))
        .unwrap();
}

struct Worst {
    obs: f64,
    reward: f64,
    info: f64,
}

fn compare(id: &str, t: usize, native: &Step, python: &PyStep, worst: &mut Worst) {
    assert_eq!(
        native.obs.len(),
        python.obs.len(),
        "{id}: observation length"
    );
    for (i, (a, b)) in native.obs.iter().zip(&python.obs).enumerate() {
        let d = (a - b).abs();
        worst.obs = worst.obs.max(d);
        assert!(
            d <= TOLERANCE,
            "{id} step {t}: obs[{i}] native {a} python {b}"
        );
    }
    let d = (native.reward - python.reward).abs();
    worst.reward = worst.reward.max(d);
    assert!(
        d <= TOLERANCE,
        "{id} step {t}: reward native {} python {}",
        native.reward,
        python.reward
    );
    assert_eq!(
        native.terminated, python.terminated,
        "{id} step {t}: terminated"
    );
    assert_eq!(
        native.truncated, python.truncated,
        "{id} step {t}: truncated"
    );
    let keys: Vec<_> = native.info.values.keys().collect();
    assert_eq!(
        keys,
        python.info.keys().collect::<Vec<_>>(),
        "{id} step {t}: info keys"
    );
    for (k, a) in &native.info.values {
        let d = (a - python.info[k]).abs();
        worst.info = worst.info.max(d);
        assert!(
            d <= TOLERANCE,
            "{id} step {t}: info {k} native {a} python {}",
            python.info[k]
        );
    }
}

fn parity(id: &str) {
    let mut native = TimeLimit::new(MujocoEnv::new(id).unwrap(), 1000);
    native.reset(Some(7)).unwrap();
    let Space::Box(bounds) = native.action_space().clone() else {
        panic!("{id}: Box actions")
    };
    // Actions a bit beyond the bounds half the time, as an untrained policy's are before
    // clipping (the env itself does not clip, in either implementation).
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let (mut episodes, mut worst) = (
        0,
        Worst {
            obs: 0.0,
            reward: 0.0,
            info: 0.0,
        },
    );
    with_python(|py| {
        let gym = py.import("gymnasium").unwrap();
        let env = gym.call_method1("make", (id,)).unwrap();
        py_take_state(&env, native.inner());
        for t in 0..STEPS {
            let action: Vec<f64> = bounds
                .low
                .iter()
                .zip(&bounds.high)
                .map(|(lo, hi)| lo + (hi - lo) * rng.random_range(-0.1..1.1))
                .collect();
            let a = native.step(&Action::Box(action.clone())).unwrap();
            let b = py_step(&env, &action);
            compare(id, t, &a, &b, &mut worst);
            if a.done() {
                episodes += 1;
                native.reset(None).unwrap();
                py_take_state(&env, native.inner());
            }
        }
    });
    eprintln!(
        "{id}: {STEPS} steps, {episodes} episode ends; largest differences: obs {:e}, reward {:e}, info {:e}",
        worst.obs, worst.reward, worst.info
    );
}

#[test]
fn native_mujoco_envs_match_gymnasium() {
    python_setup(None).unwrap_or_else(|e| panic!("{e}"));
    for id in NATIVE_MUJOCO_IDS {
        parity(id);
    }
}

#[test]
fn native_spaces_are_gymnasiums() {
    python_setup(None).unwrap_or_else(|e| panic!("{e}"));
    for id in NATIVE_MUJOCO_IDS {
        let native = MujocoEnv::new(id).unwrap();
        let gym = critic_envs::gymnasium::GymEnv::make(id).unwrap();
        assert_eq!(native.observation_space(), gym.observation_space(), "{id}");
        assert_eq!(native.action_space(), gym.action_space(), "{id}");
    }
}
