//! The native MuJoCo envs against Gymnasium's Python envs: from the same initial state
//! (Gymnasium's `set_state(qpos, qvel)` with the native env's), with the same actions, 1,000
//! steps. Each episode end resets both envs: the Python env's reset restarts its time limit,
//! then takes the native env's new initial state.
//!
//! What is compared at which precision, by where Gymnasium's value comes from:
//! - **Exact** (bit for bit): observations, rewards, terminated/truncated flags and every info
//!   value but the one below. Both sides compute them with MuJoCo's own arithmetic (the same
//!   libmujoco) and numpy's elementwise operations and pairwise sums (`np.sum`), whose order is
//!   fixed in numpy's C code; critic reproduces that order (`numpy_sum`, `sum_of_squares`).
//! - **Within [`BLAS_ULPS`] ulps**: `distance_from_origin` (Ant, Humanoid), which Gymnasium
//!   computes with `np.linalg.norm`, the square root of a BLAS `ddot`. OpenBLAS picks its `ddot`
//!   kernel by CPU (with or without FMA, in another order), so its last bit depends on the CPU:
//!   one ulp apart on an AVX-512 CPU, equal on the AVX2 one the test was written on.
//!
//! The largest differences are printed (`--nocapture`).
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
/// The info values Gymnasium computes through BLAS (`np.linalg.norm`), whose rounding depends on
/// the CPU; everything else must agree exactly.
const BLAS_FIELDS: [&str; 1] = ["distance_from_origin"];
/// How many ulps a BLAS-computed value may differ by.
const BLAS_ULPS: u64 = 4;

/// The distance between `a` and `b` in units in the last place (0 for equal values; huge for
/// values of opposite sign or a NaN).
fn ulps(a: f64, b: f64) -> u64 {
    if a == b {
        return 0;
    }
    if a.is_nan() || b.is_nan() || a.is_sign_negative() != b.is_sign_negative() {
        return u64::MAX;
    }
    a.to_bits().abs_diff(b.to_bits())
}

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
    /// Over the exactly compared info values.
    info: f64,
    /// Over the BLAS-computed info values, in ulps.
    blas_ulps: u64,
}

fn compare(id: &str, t: usize, native: &Step, python: &PyStep, worst: &mut Worst) {
    assert_eq!(
        native.obs.len(),
        python.obs.len(),
        "{id}: observation length"
    );
    for (i, (a, b)) in native.obs.iter().zip(&python.obs).enumerate() {
        worst.obs = worst.obs.max((a - b).abs());
        assert!(a == b, "{id} step {t}: obs[{i}] native {a} python {b}");
    }
    worst.reward = worst.reward.max((native.reward - python.reward).abs());
    assert!(
        native.reward == python.reward,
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
    for (k, &a) in &native.info.values {
        let b = python.info[k];
        let d = ulps(a, b);
        if BLAS_FIELDS.contains(&k.as_str()) {
            worst.blas_ulps = worst.blas_ulps.max(d);
            assert!(
                d <= BLAS_ULPS,
                "{id} step {t}: info {k} native {a} python {b}: {d} ulps apart (at most \
                 {BLAS_ULPS} allowed for a value numpy computes through BLAS)"
            );
        } else {
            worst.info = worst.info.max((a - b).abs());
            assert!(d == 0, "{id} step {t}: info {k} native {a} python {b}");
        }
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
            blas_ulps: 0,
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
        "{id}: {STEPS} steps, {episodes} episode ends; largest differences: obs {:e}, reward {:e}, \
         info {:e}, BLAS-computed info {} ulps",
        worst.obs, worst.reward, worst.info, worst.blas_ulps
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
