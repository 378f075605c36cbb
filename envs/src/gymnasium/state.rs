//! Saving and restoring a Gymnasium MuJoCo env's state (see [`crate::Env::save_state`]).
//!
//! The Python side is serialised by Python's own `json.dumps` (Python floats' `repr` round-trips
//! exactly, and numpy's PCG64 state holds 128-bit ints that JSON numbers in Rust could not hold)
//! and kept in the saved [`EnvState`] as a string.
//!
//! What is saved, and why it is enough for the next steps and resets to be exact:
//! - MuJoCo's integration state (`mj_getState(..., mjSTATE_INTEGRATION)`: time, qpos, qvel,
//!   act, qacc_warmstart, ctrl, applied forces, mocap, ...), everything `mj_step` reads.
//! - The position-stage quantities MuJoCo computed at the start of the last substep (`xpos`,
//!   `xipos`, ... of bodies, geoms and sites, `subtree_com`). They are not part of any MuJoCo
//!   state, but some envs' `step` reads them before simulating (Ant's torso position,
//!   Humanoid's centre of mass, Reacher's fingertip): since they were computed from the qpos
//!   before the last substep, recomputing them (`mj_forward`) would not give the same values,
//!   so they are copied back as saved.
//! - `env.unwrapped.np_random`'s bit-generator state, for the next `reset()`.
//! - The `TimeLimit` wrapper's `_elapsed_steps`.

use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use serde::{Deserialize, Serialize};

use super::GymEnv;
use super::convert::other;
use crate::{EnvError, EnvState};

const CODE: &str = r#"
import json

import gymnasium
import numpy as np

FORMAT = 1
# Position-stage quantities some envs read at the start of `step`, before simulating.
DERIVED = (
    "xpos", "xquat", "xmat", "xipos", "ximat",
    "geom_xpos", "geom_xmat", "site_xpos", "site_xmat", "subtree_com",
)


def _mujoco(env):
    """The mujoco module if `env` is a MuJoCo env (has an MjModel and an MjData), else None."""
    u = env.unwrapped
    if not (hasattr(u, "model") and hasattr(u, "data")):
        return None
    import mujoco
    if not isinstance(u.model, mujoco.MjModel) or not isinstance(u.data, mujoco.MjData):
        return None
    return mujoco


def _wrappers(env):
    while isinstance(env, gymnasium.Wrapper):
        yield env
        env = env.env


def _time_limit(env):
    for w in _wrappers(env):
        if isinstance(w, gymnasium.wrappers.TimeLimit):
            return w
    return None


def save(env):
    mujoco = _mujoco(env)
    if mujoco is None:
        return None
    u = env.unwrapped
    sig = mujoco.mjtState.mjSTATE_INTEGRATION
    buf = np.empty(mujoco.mj_stateSize(u.model, sig), dtype=np.float64)
    mujoco.mj_getState(u.model, u.data, buf, sig)
    limit = _time_limit(env)
    return json.dumps({
        "format": FORMAT,
        "mujoco_version": mujoco.__version__,
        "integration_state": buf.tolist(),
        "derived": {k: np.asarray(getattr(u.data, k), dtype=np.float64).ravel().tolist() for k in DERIVED},
        "np_random": u.np_random.bit_generator.state,
        "elapsed_steps": None if limit is None else limit._elapsed_steps,
    })


def load(env, text):
    mujoco = _mujoco(env)
    if mujoco is None:
        raise ValueError("this env is not a MuJoCo env, so it cannot load a saved MuJoCo state")
    s = json.loads(text)
    if not isinstance(s, dict) or s.get("format") != FORMAT:
        raise ValueError(f"not a saved state of format {FORMAT}")
    u = env.unwrapped
    sig = mujoco.mjtState.mjSTATE_INTEGRATION
    size = mujoco.mj_stateSize(u.model, sig)
    state = np.array(s["integration_state"], dtype=np.float64)
    if state.shape != (size,):
        raise ValueError(f"the saved MuJoCo state has {state.size} values, this model's has {size}")
    derived = {}
    for k in DERIVED:
        target = getattr(u.data, k)
        value = np.array(s["derived"][k], dtype=np.float64)
        if value.size != target.size:
            raise ValueError(f"the saved data.{k} has {value.size} values, this model's has {target.size}")
        derived[k] = value
    bit_generator = u.np_random.bit_generator
    if s["np_random"].get("bit_generator") != bit_generator.state.get("bit_generator"):
        raise ValueError(
            f"the saved np_random is a {s['np_random'].get('bit_generator')}, "
            f"this env's a {bit_generator.state.get('bit_generator')}"
        )
    limit = _time_limit(env)
    # Gymnasium's OrderEnforcing refuses to step an env that was never reset.
    if any(isinstance(w, gymnasium.wrappers.OrderEnforcing) and not w.has_reset for w in _wrappers(env)):
        env.reset()
    mujoco.mj_setState(u.model, u.data, state, sig)
    for k, value in derived.items():
        getattr(u.data, k).flat[:] = value
    u.np_random.bit_generator.state = s["np_random"]
    if limit is not None:
        limit._elapsed_steps = s["elapsed_steps"]
"#;

/// The Python helpers above, compiled once.
fn helpers(py: Python<'_>) -> PyResult<&Bound<'_, PyModule>> {
    static MODULE: PyOnceLock<Py<PyModule>> = PyOnceLock::new();
    MODULE
        .get_or_try_init(py, || {
            let code = std::ffi::CString::new(CODE).expect("no NUL in the helper code");
            PyModule::from_code(py, &code, c"critic_env_state.py", c"critic_env_state")
                .map(Bound::unbind)
        })
        .map(|m| m.bind(py))
}

/// The Rust side of a saved Gymnasium env state.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct SavedGymState {
    /// The env's id.
    env: String,
    /// Why the env could not step when saved (`GymEnv::blocked`), if it could not.
    blocked: Option<String>,
    /// The Python side, as Python's `json.dumps` wrote it.
    python: String,
}

/// The values `GymEnv::blocked` takes.
const BLOCKED_REASONS: [&str; 2] = ["before reset", "after the episode terminated"];

pub(super) fn save(env: &GymEnv) -> Result<Option<EnvState>, EnvError> {
    super::with_python(|py| {
        let text = helpers(py)
            .and_then(|m| m.getattr("save"))
            .and_then(|f| f.call1((env.env.bind(py),)))
            .map_err(|e| other(py, &env.id, "saving the env state", &e))?;
        if text.is_none() {
            return Ok(None);
        }
        let python: String = text
            .extract()
            .map_err(|e| other(py, &env.id, "reading the saved env state", &e))?;
        let saved = SavedGymState {
            env: env.id.clone(),
            blocked: env.blocked.map(str::to_string),
            python,
        };
        serde_json::to_value(saved)
            .map(Some)
            .map_err(|e| EnvError::Other {
                env: env.id.clone(),
                message: format!("cannot save the state: {e}"),
            })
    })
}

pub(super) fn load(env: &mut GymEnv, state: &EnvState) -> Result<(), EnvError> {
    let bad = |message: String| EnvError::Other {
        env: env.id.clone(),
        message: format!("cannot load the saved state: {message}"),
    };
    let saved: SavedGymState = serde_json::from_value(state.clone()).map_err(|e| {
        bad(format!(
            "{e} (expected {{\"env\", \"blocked\", \"python\"}} as save_state writes)"
        ))
    })?;
    if saved.env != env.id {
        return Err(bad(format!("it is a state of `{}`", saved.env)));
    }
    let blocked = match saved.blocked.as_deref() {
        None => None,
        Some(reason) => Some(
            BLOCKED_REASONS
                .into_iter()
                .find(|r| *r == reason)
                .ok_or_else(|| bad(format!("unknown blocked reason {reason:?}")))?,
        ),
    };
    super::with_python(|py| {
        helpers(py)
            .and_then(|m| m.getattr("load"))
            .and_then(|f| f.call1((env.env.bind(py), saved.python.as_str())))
            .map(drop)
            .map_err(|e| other(py, &env.id, "loading the saved env state", &e))
    })?;
    env.blocked = blocked;
    Ok(())
}
