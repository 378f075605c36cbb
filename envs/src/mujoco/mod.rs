//! Gymnasium's MuJoCo locomotion tasks in Rust: `Hopper-v5`, `Walker2d-v5`, `HalfCheetah-v5`,
//! `Ant-v5` and `Humanoid-v5`, stepping MuJoCo through its C API (the `mujoco-rs` bindings)
//! with no Python interpreter in the loop.
//!
//! - **The same MuJoCo.** The crate links the `libmujoco.so.3.3.7` of the pinned `mujoco`
//!   wheel in critic's venv (`scripts/setup-python.sh` makes the link, `.cargo/config.toml`
//!   points `mujoco-rs` at it), and the model XML files are read from the `gymnasium` package
//!   installed beside that library, so the physics are those of the Python envs.
//! - **Gymnasium's definitions** (`gymnasium/envs/mujoco/*_v5.py`, default arguments): the
//!   reward terms, the healthy ranges with their strict or closed comparisons, the observation
//!   layout (Hopper's and Walker2d's velocity clipping to [-10, 10], Ant's clipped contact
//!   forces, Humanoid's `cinert`, `cvel`, `qfrc_actuator` and `cfrc_ext`), the frame skip
//!   followed by `mj_rnePostConstraint`, the reset-noise distributions, and the `info` values.
//!   Sums of squares follow numpy's pairwise summation, so rewards match bit for bit; only
//!   `distance_from_origin`, a BLAS `ddot` in numpy, may differ in its last bits on some CPUs.
//!   `envs/tests/mujoco_parity.rs` checks 1,000 steps of every env against the Python env.
//! - **Randomness.** Reset noise comes from the env's own seeded ChaCha8 RNG (as in the
//!   classic envs), not numpy's PCG64: a seed gives a different initial state than in
//!   Gymnasium, from the same distribution.
//! - **Raw envs.** `max_episode_steps()` is `None`; [`crate::make`] adds Gymnasium's
//!   1000-step [`crate::wrappers::TimeLimit`].
//! - **No rendering.** [`crate::make_for_render`] gives the Gymnasium env for these ids: the
//!   dynamics are the same, so a policy trained on the native env records through Python.

mod task;

use std::path::{Path, PathBuf};
use std::sync::Arc;

use mujoco_rs::mujoco_c::mjtState_;
use mujoco_rs::prelude::{MjData, MjModel};
use rand::RngExt;
use serde::{Deserialize, Serialize};

use crate::classic::{Episode, Phase, RngState, box_action};
use crate::{Action, BoxSpace, Env, EnvError, EnvState, Info, Reset, Space, Step};
pub use task::Task;

/// The MuJoCo version critic links (the pinned `mujoco` wheel's).
pub const MUJOCO_VERSION: &str = "3.3.7";

/// The native MuJoCo envs' ids, with Gymnasium's 1000-step time limit.
pub const NATIVE_MUJOCO_IDS: [&str; 5] = [
    "Hopper-v5",
    "Walker2d-v5",
    "HalfCheetah-v5",
    "Ant-v5",
    "Humanoid-v5",
];

/// One of Gymnasium's MuJoCo tasks, simulated natively.
pub struct MujocoEnv {
    task: Task,
    data: MjData<Arc<MjModel>>,
    init_qpos: Vec<f64>,
    init_qvel: Vec<f64>,
    dt: f64,
    episode: Episode,
    observation_space: Space,
    action_space: Space,
}

/// The folder of Gymnasium's MuJoCo model files beside the libmujoco this process runs on:
/// `site-packages/gymnasium/envs/mujoco/assets`, where `site-packages/mujoco/libmujoco.so.*`
/// is the loaded library.
pub fn assets_dir() -> Result<PathBuf, String> {
    let lib = loaded_libmujoco()?;
    let site_packages = lib
        .parent()
        .and_then(Path::parent)
        .ok_or_else(|| format!("libmujoco at {} is not inside a package", lib.display()))?;
    let assets = site_packages.join("gymnasium/envs/mujoco/assets");
    if assets.is_dir() {
        Ok(assets)
    } else {
        Err(format!(
            "the native MuJoCo envs read their model files from the gymnasium package installed \
             beside the libmujoco they run on ({}), and {} does not exist; install the pinned \
             packages into that venv with `bash scripts/setup-python.sh`",
            lib.display(),
            assets.display()
        ))
    }
}

/// MuJoCo's global timer callback (`mjcb_time`), taken out of the process for a while.
///
/// While it is set, every `mj_step` of the process reads the clock for its profiling timers
/// (`mjData.timer`), native envs' steps included. Gymnasium's MuJoCo envs, stepped through
/// Python, leave one set, so in a process that has used the Gymnasium adapter (`gym:Hopper-v5`)
/// a native step costs more than in a training run on native envs, which never starts Python
/// (`critic bench` on Hopper-v5: 9,500 against 11,200 env steps/s on one thread). `critic
/// bench` takes it out for the lines that run natively and puts it back for the adapter's. The
/// timers are diagnostics only: the physics are the same with or without them.
pub struct TimerCallback(mujoco_rs::mujoco_c::mjfTime);

impl TimerCallback {
    /// Takes the callback out: none is set afterwards. The value puts it back.
    ///
    /// # Safety
    /// No MuJoCo env of the process may be stepping (MuJoCo reads the callback during steps).
    pub unsafe fn take() -> Self {
        // SAFETY: no step reads it meanwhile (the caller's promise).
        unsafe {
            let callback = mujoco_rs::mujoco_c::mjcb_time;
            mujoco_rs::mujoco_c::mjcb_time = None;
            Self(callback)
        }
    }

    /// Whether a callback was set when it was taken.
    pub fn was_set(&self) -> bool {
        self.0.is_some()
    }

    /// Puts the callback back.
    ///
    /// # Safety
    /// As for [`TimerCallback::take`].
    pub unsafe fn restore(self) {
        // SAFETY: no step reads it meanwhile (the caller's promise).
        unsafe { mujoco_rs::mujoco_c::mjcb_time = self.0 };
    }
}

/// The path of the libmujoco shared library loaded into this process.
fn loaded_libmujoco() -> Result<PathBuf, String> {
    let symbol = mujoco_rs::mujoco_c::mj_version as *const std::ffi::c_void;
    let mut info: libc::Dl_info = unsafe { std::mem::zeroed() };
    // SAFETY: dladdr only reads the loader's tables; `info` is a valid out-pointer.
    let found = unsafe { libc::dladdr(symbol, &mut info) };
    if found == 0 || info.dli_fname.is_null() {
        return Err("cannot find where libmujoco is loaded from (dladdr failed)".into());
    }
    // SAFETY: dli_fname is a NUL-terminated path owned by the loader.
    let name = unsafe { std::ffi::CStr::from_ptr(info.dli_fname) };
    let path = PathBuf::from(name.to_string_lossy().into_owned());
    Ok(std::fs::canonicalize(&path).unwrap_or(path))
}

impl MujocoEnv {
    /// Makes the env with Gymnasium's id `id` (`"Hopper-v5"`), reading its model file from
    /// [`assets_dir`]. Call [`Env::reset`] before stepping it.
    pub fn new(id: &str) -> Result<Self, EnvError> {
        let task = Task::from_id(id).ok_or_else(|| EnvError::UnknownEnv {
            name: id.to_string(),
            known: Task::ALL.map(Task::id).join(", "),
        })?;
        let fail = |message: String| EnvError::Other {
            env: id.to_string(),
            message,
        };
        let xml = assets_dir().map_err(fail)?.join(task.xml_file());
        let model = MjModel::from_xml(&xml)
            .map_err(|e| fail(format!("MuJoCo cannot load {}: {e}", xml.display())))?;
        let model = Arc::new(model);
        let data = MjData::new(model.clone());
        let init_qpos = data.qpos().to_vec();
        let init_qvel = data.qvel().to_vec();
        let dt = model.ffi().opt.timestep * task.frame_skip() as f64;
        // Gymnasium's action bounds are the actuators' ctrlrange cast to float32.
        let (low, high): (Vec<f64>, Vec<f64>) = model
            .actuator_ctrlrange()
            .iter()
            .map(|[lo, hi]| (*lo as f32 as f64, *hi as f32 as f64))
            .unzip();
        let mut env = Self {
            task,
            data,
            init_qpos,
            init_qvel,
            dt,
            episode: Episode::new(),
            observation_space: Space::Box(BoxSpace::uniform(f64::NEG_INFINITY, f64::INFINITY, 0)),
            action_space: Space::Box(BoxSpace::new(low, high)),
        };
        let obs_dim = env.observation().len();
        env.observation_space =
            Space::Box(BoxSpace::uniform(f64::NEG_INFINITY, f64::INFINITY, obs_dim));
        Ok(env)
    }

    /// The task this env simulates.
    pub fn task(&self) -> Task {
        self.task
    }

    /// The simulation time step times the frame skip: the time one [`Env::step`] covers.
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// `(qpos, qvel)`, the joint positions and velocities.
    pub fn state(&self) -> (Vec<f64>, Vec<f64>) {
        (self.data.qpos().to_vec(), self.data.qvel().to_vec())
    }

    /// Gymnasium's `set_state(qpos, qvel)`: sets positions and velocities and runs
    /// `mj_forward`, so the env can step from there (no reset needed). Does not touch the RNG.
    ///
    /// # Panics
    /// If the lengths are not the model's `nq` and `nv`.
    pub fn set_state(&mut self, qpos: &[f64], qvel: &[f64]) {
        self.data.qpos_mut().copy_from_slice(qpos);
        self.data.qvel_mut().copy_from_slice(qvel);
        self.data.forward();
        self.episode.resume();
    }

    /// The observation of the current state, in Gymnasium's layout.
    pub fn observation(&self) -> Vec<f64> {
        self.task.observation(&self.data)
    }
}

impl Env for MujocoEnv {
    fn id(&self) -> &str {
        self.task.id()
    }

    fn observation_space(&self) -> &Space {
        &self.observation_space
    }

    fn action_space(&self) -> &Space {
        &self.action_space
    }

    fn reset(&mut self, seed: Option<u64>) -> Result<Reset, EnvError> {
        let scale = self.task.reset_noise_scale();
        let rng = self.episode.reset(seed);
        // numpy's uniform(low, high) is low + (high - low) * random().
        let mut uniform = |x: f64| x + (-scale + (scale - -scale) * rng.random::<f64>());
        let qpos: Vec<f64> = self.init_qpos.iter().map(|&x| uniform(x)).collect();
        let qvel: Vec<f64> = if self.task.normal_velocity_noise() {
            let mut normal = StandardNormal::default();
            self.init_qvel
                .iter()
                .map(|&x| x + scale * normal.sample(rng))
                .collect()
        } else {
            self.init_qvel.iter().map(|&x| uniform(x)).collect()
        };
        self.data.reset();
        self.set_state(&qpos, &qvel);
        Ok(Reset {
            obs: self.observation(),
            info: Info {
                episode: None,
                values: self.task.reset_info(&self.data, &self.init_qpos),
            },
        })
    }

    fn step(&mut self, action: &Action) -> Result<Step, EnvError> {
        let nu = self.data.ctrl().len();
        let action = box_action(self.id(), action, nu)?;
        self.episode.check_can_step(self.id())?;
        let before = self.task.position(&self.data);
        self.data.ctrl_mut().copy_from_slice(action);
        for _ in 0..self.task.frame_skip() {
            self.data.step();
        }
        self.data.rne_post_constraint();
        let after = self.task.position(&self.data);
        let velocity = [
            (after[0] - before[0]) / self.dt,
            (after[1] - before[1]) / self.dt,
        ];
        let outcome = self
            .task
            .outcome(&self.data, action, velocity, &self.init_qpos);
        self.episode.record(outcome.terminated);
        Ok(Step {
            obs: self.observation(),
            reward: outcome.reward,
            terminated: outcome.terminated,
            truncated: false,
            info: Info {
                episode: None,
                values: outcome.info,
            },
        })
    }

    fn save_state(&self) -> Result<Option<EnvState>, EnvError> {
        let saved = SavedState {
            env: self.id().to_string(),
            physics: self
                .data
                .get_state(mjtState_::mjSTATE_INTEGRATION as u32)
                .to_vec(),
            xpos: self.data.xpos().iter().flatten().copied().collect(),
            xipos: self.data.xipos().iter().flatten().copied().collect(),
            phase: self.episode.phase,
            rng: self.episode.rng.as_ref().map(RngState::save),
        };
        serde_json::to_value(saved)
            .map(Some)
            .map_err(|e| EnvError::Other {
                env: self.id().to_string(),
                message: format!("cannot save the state: {e}"),
            })
    }

    fn load_state(&mut self, state: &EnvState) -> Result<(), EnvError> {
        let bad = |message: String| EnvError::Other {
            env: self.id().to_string(),
            message: format!("cannot load the saved state: {message}"),
        };
        let saved: SavedState = serde_json::from_value(state.clone()).map_err(|e| {
            bad(format!(
                "{e} (expected {{\"env\", \"physics\", \"xpos\", \"xipos\", \"phase\", \"rng\"}} as save_state writes)"
            ))
        })?;
        if saved.env != self.id() {
            return Err(bad(format!("it is a state of `{}`", saved.env)));
        }
        let spec = mjtState_::mjSTATE_INTEGRATION as u32;
        let sizes = [
            (
                "physics",
                saved.physics.len(),
                self.data.get_state(spec).len(),
            ),
            ("xpos", saved.xpos.len(), 3 * self.data.xpos().len()),
            ("xipos", saved.xipos.len(), 3 * self.data.xipos().len()),
        ];
        for (name, got, want) in sizes {
            if got != want {
                return Err(bad(format!("{name} needs {want} values, got {got}")));
            }
        }
        let rng = saved
            .rng
            .as_ref()
            .map(RngState::load)
            .transpose()
            .map_err(bad)?;
        self.data.set_state(&saved.physics, spec);
        // The position stage of the last step: Ant and Humanoid read it before they step.
        for (dst, src) in self.data.xpos_mut().iter_mut().zip(saved.xpos.chunks(3)) {
            dst.copy_from_slice(src);
        }
        for (dst, src) in self.data.xipos_mut().iter_mut().zip(saved.xipos.chunks(3)) {
            dst.copy_from_slice(src);
        }
        self.episode = Episode {
            rng,
            phase: saved.phase,
        };
        Ok(())
    }
}

/// What [`Env::save_state`] writes for a native MuJoCo env.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct SavedState {
    env: String,
    /// `mj_getState(mjSTATE_INTEGRATION)`: time, qpos, qvel, act, warm start, controls and
    /// applied forces.
    physics: Vec<f64>,
    /// Body positions and centres of mass of the last step's position stage.
    xpos: Vec<f64>,
    xipos: Vec<f64>,
    phase: Phase,
    rng: Option<RngState>,
}

/// Standard normal draws by the Box-Muller transform, two per pair of uniforms.
#[derive(Default)]
struct StandardNormal {
    spare: Option<f64>,
}

impl StandardNormal {
    fn sample(&mut self, rng: &mut impl RngExt) -> f64 {
        if let Some(z) = self.spare.take() {
            return z;
        }
        // 1 - u is in (0, 1], so its log is finite.
        let u1 = 1.0 - rng.random::<f64>();
        let u2 = rng.random::<f64>();
        let r = (-2.0 * u1.ln()).sqrt();
        let (sin, cos) = (std::f64::consts::TAU * u2).sin_cos();
        self.spare = Some(r * sin);
        r * cos
    }
}
