//! Real Gymnasium envs (MuJoCo included) through an embedded CPython, with pyo3.
//!
//! [`GymEnv::make`] wraps `gymnasium.make(id)`, so the env has Gymnasium's own wrappers (its
//! `TimeLimit` among them: truncation comes from Python). [`crate::make`] uses it for every id
//! that is not a native one, and [`crate::VecEnv`] steps a vector of them under one attachment
//! to the interpreter (see [`crate::Env::uses_python`]); autoreset stays in Rust.
//!
//! Before the first env, [`python_setup`] finds the project's venv and checks it (it runs by
//! itself with the default search if nobody called it):
//!
//! ```no_run
//! use critic_envs::Env;
//! use critic_envs::gymnasium::{GymEnv, python_setup};
//!
//! let info = python_setup(None)?; // or Some(path), from --python-venv
//! eprintln!("{info}");
//! let mut env = GymEnv::make("Hopper-v5")?;
//! let first = env.reset(Some(0))?;
//! # Ok::<(), critic_envs::EnvError>(())
//! ```
//!
//! Conversions: Box spaces of float32 or float64 and Discrete spaces (starting at 0) only.
//! Observations are read from numpy's buffer (float32 ones widened to `f64`); Box actions go to
//! Python as a numpy array of the action space's dtype, Discrete ones as a Python int. The
//! float-valued scalars of the info dict land in [`crate::Info::values`]. A Python exception becomes an
//! [`EnvError::Other`] naming its type and message; an id Gymnasium does not know becomes
//! [`EnvError::UnknownEnv`]. As with the native envs, `step` before the first `reset` or after a
//! step that terminated returns [`EnvError::NeedsReset`] (Gymnasium would step on); stepping on
//! after a truncation is allowed.
//!
//! Saved states: [`Env::save_state`] saves a MuJoCo env's whole state (MuJoCo's integration
//! state, the kinematics its next step reads, `np_random`, the `TimeLimit` count), so that
//! [`Env::load_state`] on a new `GymEnv::make` of the same id continues bit for bit. Other
//! Gymnasium envs give `Ok(None)`.
//!
//! Threads: any thread may use the envs. Python code of your own on a thread that also runs
//! these envs should go through [`with_python`] rather than `Python::attach` (see there why).

mod convert;
mod setup;
mod state;

use std::cell::Cell;
use std::fmt;

use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};

pub use setup::{
    GYMNASIUM_VERSION, MUJOCO_VERSION, NUMPY_VERSION, PythonInfo, VENV_ENV_VAR, VenvSource,
    python_info, python_setup,
};

use crate::{Action, Env, EnvError, EnvState, Frame, Reset, Space, Step};
use convert::{
    FloatDtype, action_to_py, describe_py_err, other, read_f64s, read_info, read_rgb_frame,
};

/// [`Python::attach`], keeping this thread's Python thread state alive afterwards.
///
/// A plain `Python::attach` on a thread with no thread state creates one and destroys it when
/// it returns, so every call gets a fresh one. pybind11 extensions remember a thread's state
/// across calls, and MuJoCo's bindings then deadlock (seen with two threads stepping MuJoCo
/// envs: a thread waits for the GIL it holds itself). So the first call on each thread takes
/// one extra, never-released `PyGILState_Ensure`, which keeps its thread state for the life
/// of the thread, as the thread that started the interpreter has anyway. This also makes
/// later attaches cheaper (no thread state to build and tear down).
///
/// Every Python call of this module goes through it; use it instead of `Python::attach` for
/// your own Python code on a thread that also runs Gymnasium envs.
pub fn with_python<F, R>(f: F) -> R
where
    F: for<'py> FnOnce(Python<'py>) -> R,
{
    thread_local! {
        static PINNED: Cell<bool> = const { Cell::new(false) };
    }
    Python::attach(|py| {
        if !PINNED.with(Cell::get) {
            // SAFETY: the thread is attached, so this only increments its thread state's
            // counter; the matching release never comes, on purpose.
            let _ = unsafe { pyo3::ffi::PyGILState_Ensure() };
            PINNED.with(|p| p.set(true));
        }
        f(py)
    })
}

/// One Gymnasium env, made by `gymnasium.make(id)` in the embedded Python.
///
/// `Send`: it holds only owned references to Python objects, which any thread may use while
/// attached to the interpreter.
pub struct GymEnv {
    id: String,
    env: Py<PyAny>,
    /// `env.step` and `env.reset`, looked up once.
    step_fn: Py<PyAny>,
    reset_fn: Py<PyAny>,
    observation_space: Space,
    action_space: Space,
    action_dtype: Option<FloatDtype>,
    max_episode_steps: Option<usize>,
    /// Why the env cannot step now, if it cannot.
    blocked: Option<&'static str>,
    /// `env.render`, for an env made with `render_mode="rgb_array"`.
    render_fn: Option<Py<PyAny>>,
    /// One of Gymnasium's MuJoCo envs (rendering needs OpenGL).
    is_mujoco: bool,
}

impl fmt::Debug for GymEnv {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("GymEnv")
            .field("id", &self.id)
            .field("observation_space", &self.observation_space.describe())
            .field("action_space", &self.action_space.describe())
            .field("max_episode_steps", &self.max_episode_steps)
            .field("renders", &self.render_fn.is_some())
            .finish_non_exhaustive()
    }
}

impl GymEnv {
    /// `gymnasium.make(id)`, after [`python_setup`] (with the default search, if it has not run).
    ///
    /// For one of Gymnasium's MuJoCo envs, first checks once that `mujoco` imports, at the
    /// pinned [`MUJOCO_VERSION`]. An id Gymnasium does not know gives [`EnvError::UnknownEnv`];
    /// a missing Python package [`EnvError::Python`]; an exception while making the env
    /// [`EnvError::Other`].
    ///
    /// Makes are serialised: `gymnasium.make` imports env modules lazily, and two threads
    /// importing the same package for the first time can see it partially initialised (a
    /// circular-import `ImportError`). The lock is taken before attaching to the interpreter,
    /// so a thread never waits for it while holding the GIL.
    pub fn make(id: &str) -> Result<Self, EnvError> {
        Self::make_with(id, false)
    }

    /// `gymnasium.make(id, render_mode="rgb_array")`: as [`GymEnv::make`], and
    /// [`Env::render`] gives `env.render()`'s picture (480x480 for the MuJoCo envs). Rendering
    /// costs time; train with [`GymEnv::make`].
    ///
    /// MuJoCo renders with OpenGL. On a machine without a display it needs a headless backend:
    /// unless `MUJOCO_GL` is set, critic sets it, before `mujoco` is first imported, to `egl`
    /// when `libEGL.so.1` and `libOpenGL.so.0` (or `libGL.so.1`) load, else to `osmesa` when
    /// `libOSMesa` loads. The GL context is made at the first `render`; if that fails, the
    /// [`EnvError::Python`] says which Debian packages to install.
    pub fn make_for_render(id: &str) -> Result<Self, EnvError> {
        Self::make_with(id, true)
    }

    /// [`GymEnv::make`] or, with `render`, [`GymEnv::make_for_render`].
    pub fn make_with(id: &str, render: bool) -> Result<Self, EnvError> {
        static MAKE: std::sync::Mutex<()> = std::sync::Mutex::new(());
        setup::ensure_python()?;
        let _one_at_a_time = MAKE.lock().unwrap_or_else(|poisoned| poisoned.into_inner());
        with_python(|py| Self::make_attached(py, id, render))
    }

    fn make_attached(py: Python<'_>, id: &str, render: bool) -> Result<Self, EnvError> {
        let gym = py.import("gymnasium").map_err(|e| {
            EnvError::Python(format!(
                "cannot import gymnasium: {}; {}",
                describe_py_err(py, &e),
                setup::SETUP_HINT
            ))
        })?;
        // `module:Env-v0` ids (Gymnasium's way to name an env a module registers on import):
        // `gymnasium.spec` does not import the module, so import it here.
        let (module, name) = match id.split_once(':') {
            Some((module, name)) => (Some(module), name),
            None => (None, id),
        };
        if let Some(module) = module {
            py.import(module).map_err(|e| {
                EnvError::Python(format!(
                    "cannot import `{module}`, the module part of env id `{id}`: {} (is its \
                     folder on PYTHONPATH?)",
                    describe_py_err(py, &e)
                ))
            })?;
        }
        let spec = gym
            .call_method1("spec", (name,))
            .map_err(|e| make_error(py, &gym, id, &e))?;
        let entry_point: String = spec
            .getattr("entry_point")
            .and_then(|e| e.extract())
            .unwrap_or_default();
        let is_mujoco = entry_point.starts_with("gymnasium.envs.mujoco");
        if is_mujoco {
            setup::check_mujoco(py, id)?;
        }
        let kwargs = PyDict::new(py);
        if render {
            kwargs
                .set_item("render_mode", "rgb_array")
                .map_err(|e| other(py, id, "gymnasium.make", &e))?;
        }
        let env = gym
            .getattr("make")
            .and_then(|make| make.call((name,), Some(&kwargs)))
            .map_err(|e| make_error(py, &gym, id, &e))?;
        let env_spec = env
            .getattr("spec")
            .map_err(|e| other(py, id, "reading env.spec", &e))?;
        let full_id = env_spec
            .getattr("id")
            .and_then(|i| i.extract::<String>())
            .unwrap_or_else(|_| id.to_string());
        let max_episode_steps = env_spec
            .getattr("max_episode_steps")
            .and_then(|m| m.extract::<Option<usize>>())
            .unwrap_or(None);
        let (observation_space, _) = convert::convert_space(
            py,
            &env.getattr("observation_space")
                .map_err(|e| other(py, &full_id, "reading the observation space", &e))?,
            &full_id,
            "observation",
        )?;
        let (action_space, action_dtype) = convert::convert_space(
            py,
            &env.getattr("action_space")
                .map_err(|e| other(py, &full_id, "reading the action space", &e))?,
            &full_id,
            "action",
        )?;
        let method = |name: &str| {
            env.getattr(name)
                .map(Bound::unbind)
                .map_err(|e| other(py, &full_id, &format!("looking up env.{name}"), &e))
        };
        Ok(Self {
            step_fn: method("step")?,
            reset_fn: method("reset")?,
            render_fn: if render {
                Some(method("render")?)
            } else {
                None
            },
            is_mujoco,
            env: env.clone().unbind(),
            id: full_id,
            observation_space,
            action_space,
            action_dtype,
            max_episode_steps,
            blocked: Some("before reset"),
        })
    }

    /// The error for a failed `env.render()`.
    fn render_error(&self, problem: &str) -> EnvError {
        let mut message = format!("env `{}`: rendering failed: {problem}", self.id);
        if self.is_mujoco {
            let gl = setup::mujoco_gl();
            let backend = gl
                .and_then(|g| g.backend.as_deref())
                .map_or("unset".to_string(), |b| format!("`{b}`"));
            let why = gl.map_or(String::new(), |g| format!(" ({})", g.why));
            message.push_str(&format!(
                ". MuJoCo renders with OpenGL; its backend MUJOCO_GL is {backend}{why}. Without a \
                 display it needs EGL (Debian: `apt-get install libegl1 libegl-mesa0 \
                 libopengl0`) or OSMesa (`apt-get install libosmesa6`, then `MUJOCO_GL=osmesa`); \
                 set MUJOCO_GL (egl, osmesa or glfw) to choose the backend; \
                 `bash scripts/setup-python.sh` installs the EGL packages where it can"
            ));
        }
        EnvError::Python(message)
    }

    /// The Gymnasium env object (with its wrappers), for what the [`Env`] trait does not cover.
    pub fn py_env(&self) -> &Py<PyAny> {
        &self.env
    }

    /// The attribute `name` of `env.unwrapped` (the env under Gymnasium's wrappers) as a flat
    /// `f64` vector: `unwrapped_attr("state")` is CartPole's `[x, x_dot, theta, theta_dot]`.
    /// Numbers, sequences and numpy arrays of any shape work.
    pub fn unwrapped_attr(&self, name: &str) -> Result<Vec<f64>, EnvError> {
        with_python(|py| {
            let value = self
                .env
                .bind(py)
                .getattr("unwrapped")
                .and_then(|u| u.getattr(name))
                .map_err(|e| other(py, &self.id, &format!("reading env.unwrapped.{name}"), &e))?;
            read_f64s(&value).map_err(|e| {
                other(
                    py,
                    &self.id,
                    &format!("converting env.unwrapped.{name} to floats"),
                    &e,
                )
            })
        })
    }
}

/// The error for a failed `gymnasium.spec(id)` or `gymnasium.make(id)`.
fn make_error(py: Python<'_>, gym: &Bound<'_, PyModule>, id: &str, err: &PyErr) -> EnvError {
    let is = |name: &str| {
        gym.getattr("error")
            .and_then(|m| m.getattr(name))
            .is_ok_and(|ty| err.is_instance(py, &ty))
    };
    let message = err.value(py).to_string();
    if is("UnregisteredEnv") || is("DeprecatedEnv") {
        // The registry ([`crate::make`]) puts the names it knows in front.
        return EnvError::UnknownEnv {
            name: id.to_string(),
            known: format!("any id registered with Gymnasium (Gymnasium says: {message})"),
        };
    }
    if is("DependencyNotInstalled") {
        return EnvError::Python(format!(
            "env `{id}` needs a Python package the venv lacks ({}); install the pinned packages \
             of requirements.txt: {}",
            describe_py_err(py, err),
            setup::SETUP_HINT
        ));
    }
    other(py, id, "gymnasium.make", err)
}

impl Env for GymEnv {
    fn id(&self) -> &str {
        &self.id
    }

    fn observation_space(&self) -> &Space {
        &self.observation_space
    }

    fn action_space(&self) -> &Space {
        &self.action_space
    }

    fn reset(&mut self, seed: Option<u64>) -> Result<Reset, EnvError> {
        with_python(|py| {
            let fail = |what: &str, e: PyErr| other(py, &self.id, what, &e);
            let kwargs = PyDict::new(py);
            kwargs
                .set_item(pyo3::intern!(py, "seed"), seed)
                .map_err(|e| fail("reset", e))?;
            let out = self
                .reset_fn
                .bind(py)
                .call((), Some(&kwargs))
                .map_err(|e| fail("reset", e))?;
            let out = out.cast_into::<PyTuple>().map_err(|e| EnvError::Other {
                env: self.id.clone(),
                message: format!("reset returned {e}, not an (obs, info) tuple"),
            })?;
            if out.len() != 2 {
                return Err(EnvError::Other {
                    env: self.id.clone(),
                    message: format!("reset returned a tuple of {}, not (obs, info)", out.len()),
                });
            }
            let item = |i| {
                out.get_item(i)
                    .map_err(|e| fail("reading reset's result", e))
            };
            let obs = read_f64s(&item(0)?).map_err(|e| fail("reading the observation", e))?;
            let info = read_info(&item(1)?).map_err(|e| fail("reading the info dict", e))?;
            self.blocked = None;
            Ok(Reset { obs, info })
        })
    }

    fn step(&mut self, action: &Action) -> Result<Step, EnvError> {
        if let Some(reason) = self.blocked {
            return Err(EnvError::NeedsReset {
                env: self.id.clone(),
                reason,
            });
        }
        with_python(|py| {
            let fail = |what: &str, e: PyErr| other(py, &self.id, what, &e);
            let action = action_to_py(py, &self.id, &self.action_space, self.action_dtype, action)?;
            let out = self
                .step_fn
                .bind(py)
                .call1((action,))
                .map_err(|e| fail("step", e))?;
            let out = out.cast_into::<PyTuple>().map_err(|e| EnvError::Other {
                env: self.id.clone(),
                message: format!(
                    "step returned {e}, not an (obs, reward, terminated, truncated, info) tuple"
                ),
            })?;
            if out.len() != 5 {
                return Err(EnvError::Other {
                    env: self.id.clone(),
                    message: format!(
                        "step returned a tuple of {}, not (obs, reward, terminated, truncated, \
                         info)",
                        out.len()
                    ),
                });
            }
            let item = |i| {
                out.get_item(i)
                    .map_err(|e| fail("reading step's result", e))
            };
            let obs = read_f64s(&item(0)?).map_err(|e| fail("reading the observation", e))?;
            let reward: f64 = item(1)?
                .extract()
                .map_err(|e| fail("reading the reward", e))?;
            let terminated = item(2)?
                .is_truthy()
                .map_err(|e| fail("reading terminated", e))?;
            let truncated = item(3)?
                .is_truthy()
                .map_err(|e| fail("reading truncated", e))?;
            let info = read_info(&item(4)?).map_err(|e| fail("reading the info dict", e))?;
            if terminated {
                self.blocked = Some("after the episode terminated");
            }
            Ok(Step {
                obs,
                reward,
                terminated,
                truncated,
                info,
            })
        })
    }

    fn max_episode_steps(&self) -> Option<usize> {
        self.max_episode_steps
    }

    fn uses_python(&self) -> bool {
        true
    }

    /// `env.render()`, for an env made by [`GymEnv::make_for_render`]; `Ok(None)` for one made
    /// by [`GymEnv::make`].
    fn render(&mut self) -> Result<Option<Frame>, EnvError> {
        let Some(render_fn) = &self.render_fn else {
            return Ok(None);
        };
        if self.is_mujoco && setup::mujoco_gl().is_some_and(|gl| gl.backend.is_none()) {
            // MuJoCo would fall back to GLFW, which needs a display and, without one, can hang
            // when tried from several threads: fail at once instead.
            let display = ["DISPLAY", "WAYLAND_DISPLAY"]
                .iter()
                .any(|v| std::env::var_os(v).is_some_and(|d| !d.is_empty()));
            if cfg!(target_os = "linux") && !display {
                return Err(self.render_error(
                    "no headless OpenGL backend (EGL or OSMesa) was found and there is no display",
                ));
            }
        }
        with_python(|py| {
            if self.is_mujoco {
                // Gymnasium makes a viewer's GL context current only when it creates it, so
                // with two MuJoCo envs rendering, one would read the other's picture.
                let viewer = self
                    .env
                    .bind(py)
                    .getattr("unwrapped")
                    .and_then(|u| u.getattr("mujoco_renderer"))
                    .and_then(|r| r.getattr("viewer"));
                if let Ok(viewer) = viewer
                    && !viewer.is_none()
                {
                    viewer
                        .call_method0("make_context_current")
                        .map_err(|e| self.render_error(&describe_py_err(py, &e)))?;
                }
            }
            let picture = render_fn
                .bind(py)
                .call0()
                .map_err(|e| self.render_error(&describe_py_err(py, &e)))?;
            read_rgb_frame(&picture)
                .map(Some)
                .map_err(|problem| self.render_error(&problem))
        })
    }

    /// For a MuJoCo env, its whole state; `Ok(None)` for other Gymnasium envs. See the module
    /// `state` for what is saved.
    fn save_state(&self) -> Result<Option<EnvState>, EnvError> {
        state::save(self)
    }

    /// Restores a state saved by a MuJoCo env of the same id (resetting this env first if it
    /// was never reset, as Gymnasium's `OrderEnforcing` needs).
    fn load_state(&mut self, state: &EnvState) -> Result<(), EnvError> {
        state::load(self, state)
    }
}
