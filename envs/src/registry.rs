//! Making envs by name, as Gymnasium's `make` does.

use crate::classic::{Acrobot, CartPole, MountainCarContinuous, Pendulum};
use crate::wrappers::TimeLimit;
use crate::{Env, EnvError, VecEnv};
use std::collections::BTreeMap;
use std::sync::{Arc, RwLock};

/// A native env critic implements in Rust.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct EnvSpec {
    /// Gymnasium's id for it.
    pub id: &'static str,
    /// Its time limit, as Gymnasium registers it.
    pub max_episode_steps: usize,
}

/// The pure-Rust envs, with Gymnasium's ids and time limits.
pub const NATIVE_ENVS: [EnvSpec; 4] = [
    EnvSpec {
        id: "CartPole-v1",
        max_episode_steps: 500,
    },
    EnvSpec {
        id: "Pendulum-v1",
        max_episode_steps: 200,
    },
    EnvSpec {
        id: "MountainCarContinuous-v0",
        max_episode_steps: 999,
    },
    EnvSpec {
        id: "Acrobot-v1",
        max_episode_steps: 500,
    },
];

/// Short names for Gymnasium's MuJoCo tasks and the ids they stand for.
pub const MUJOCO_SHORT_NAMES: [(&str, &str); 5] = [
    ("Hopper", "Hopper-v5"),
    ("Walker2d", "Walker2d-v5"),
    ("HalfCheetah", "HalfCheetah-v5"),
    ("Ant", "Ant-v5"),
    ("Humanoid", "Humanoid-v5"),
];

/// The env names critic knows: the native ids, the MuJoCo tasks (short and full names), then
/// the envs registered with [`register`].
pub fn known_env_ids() -> Vec<String> {
    let native = NATIVE_ENVS.iter().map(|s| s.id);
    let mujoco = MUJOCO_SHORT_NAMES
        .iter()
        .flat_map(|(short, id)| [*short, *id]);
    let mut ids: Vec<String> = native.chain(mujoco).map(str::to_string).collect();
    ids.extend(registered().keys().cloned());
    ids
}

/// Makes one env of a registered name (see [`register`]).
pub type EnvFactory = dyn Fn() -> Result<Box<dyn Env>, EnvError> + Send + Sync;

fn registered() -> std::sync::RwLockReadGuard<'static, BTreeMap<String, Arc<EnvFactory>>> {
    REGISTERED
        .read()
        .unwrap_or_else(|poisoned| poisoned.into_inner())
}

static REGISTERED: RwLock<BTreeMap<String, Arc<EnvFactory>>> = RwLock::new(BTreeMap::new());

/// Registers an env of your own under `name`, so that everything that takes an env name takes
/// it: [`make`] and [`make_vec`], `critic::run` and `critic::resume`, evaluation, videos (when
/// the env renders), and the command line and sweeps of a binary that registers it before it
/// calls `critic_cli::main()`. `factory` makes one env with its time limit (wrap it in
/// [`crate::wrappers::TimeLimit`]); it is called once per env of a vector and once for evaluation.
///
/// A name of critic's own (a native id, a MuJoCo task or its short name), a `gym:` name, an
/// empty name and one registered already are refused.
///
/// ```
/// use critic_envs::{classic::CartPole, wrappers::TimeLimit};
/// critic_envs::register("MyCartPole-v0", || Ok(Box::new(TimeLimit::new(CartPole::new(), 200))))?;
/// let env = critic_envs::make("MyCartPole-v0")?;
/// assert_eq!(env.max_episode_steps(), Some(200));
/// # Ok::<(), critic_envs::EnvError>(())
/// ```
pub fn register(
    name: &str,
    factory: impl Fn() -> Result<Box<dyn Env>, EnvError> + Send + Sync + 'static,
) -> Result<(), EnvError> {
    let own = NATIVE_ENVS.iter().any(|s| s.id == name)
        || MUJOCO_SHORT_NAMES
            .iter()
            .any(|(short, id)| *short == name || *id == name);
    let why = if name.trim().is_empty() {
        Some("an env name must not be empty")
    } else if name.starts_with(GYMNASIUM_PREFIX) {
        Some("`gym:` names are Gymnasium's envs")
    } else if own {
        Some("critic has an env of that name")
    } else {
        None
    };
    if let Some(why) = why {
        return Err(EnvError::Register {
            name: name.to_string(),
            why: why.to_string(),
        });
    }
    let mut envs = REGISTERED
        .write()
        .unwrap_or_else(|poisoned| poisoned.into_inner());
    if envs.contains_key(name) {
        return Err(EnvError::Register {
            name: name.to_string(),
            why: "it is registered already".to_string(),
        });
    }
    envs.insert(name.to_string(), Arc::new(factory));
    Ok(())
}

/// Whether `name` was registered with [`register`].
pub fn is_registered(name: &str) -> bool {
    registered().contains_key(name)
}

/// The prefix that sends a name to the Gymnasium adapter even when critic has a native env of
/// that id: `gym:Hopper-v5` (or `gym:Hopper`) is Gymnasium's Hopper through Python.
pub const GYMNASIUM_PREFIX: &str = "gym:";

/// The full id a name stands for: `"Walker2d"` becomes `"Walker2d-v5"`, `"gym:Hopper"`
/// becomes `"gym:Hopper-v5"`; other names stay.
pub fn resolve_id(name: &str) -> String {
    let (prefix, rest) = match name.strip_prefix(GYMNASIUM_PREFIX) {
        Some(rest) => (GYMNASIUM_PREFIX, rest),
        None => ("", name),
    };
    let id = MUJOCO_SHORT_NAMES
        .iter()
        .find(|(short, _)| *short == rest)
        .map_or(rest, |(_, id)| *id);
    format!("{prefix}{id}")
}

/// The task a name stands for, whichever implementation runs it: [`resolve_id`] without the
/// [`GYMNASIUM_PREFIX`] (`"gym:Hopper"` and `"Hopper"` are both `"Hopper-v5"`).
pub fn task_id(name: &str) -> String {
    let id = resolve_id(name);
    match id.strip_prefix(GYMNASIUM_PREFIX) {
        Some(rest) => rest.to_string(),
        None => id,
    }
}

/// Which implementation [`make`] uses for a name.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EnvKind {
    /// One of the pure-Rust classic-control envs ([`NATIVE_ENVS`]).
    Classic,
    /// A native MuJoCo env in Rust (feature `mujoco`), no Python.
    NativeMujoco,
    /// Gymnasium's env through the embedded Python (feature `gymnasium`).
    Gymnasium,
    /// An env of the program's own, [`register`]ed under its name.
    Registered,
}

impl std::fmt::Display for EnvKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            EnvKind::Classic => "native (pure Rust)",
            EnvKind::NativeMujoco => "native MuJoCo (Rust, libmujoco 3.3.7, no Python)",
            EnvKind::Gymnasium => "Gymnasium adapter (Python)",
            EnvKind::Registered => "registered by this program",
        })
    }
}

/// The implementation [`make`] uses for `name`: a native env where critic has one (the
/// MuJoCo ones with the `mujoco` feature), else Gymnasium; `gym:` names always Gymnasium.
pub fn env_kind(name: &str) -> EnvKind {
    if is_registered(name) {
        return EnvKind::Registered;
    }
    let id = resolve_id(name);
    if id.starts_with(GYMNASIUM_PREFIX) {
        EnvKind::Gymnasium
    } else if NATIVE_ENVS.iter().any(|s| s.id == id) {
        EnvKind::Classic
    } else if cfg!(feature = "mujoco") && MUJOCO_SHORT_NAMES.iter().any(|(_, full)| *full == id) {
        EnvKind::NativeMujoco
    } else {
        EnvKind::Gymnasium
    }
}

/// Whether `name` runs without Python: a classic env, or a native MuJoCo env.
pub fn is_native(name: &str) -> bool {
    env_kind(name) != EnvKind::Gymnasium
}

/// Whether `name` is one of the pure-Rust classic-control envs.
pub fn is_classic(name: &str) -> bool {
    env_kind(name) == EnvKind::Classic
}

/// Makes the env `name` with its time limit, as `gymnasium.make(name)` does.
///
/// A [`register`]ed name gives its factory's env; classic ids give the pure-Rust env; MuJoCo tasks (`Hopper`, `Hopper-v5`, ...) the native
/// MuJoCo env when the `mujoco` feature is on. Any other name, and any name spelt
/// `gym:ID`, goes to Gymnasium through Python when the `gymnasium` feature is on.
pub fn make(name: &str) -> Result<Box<dyn Env>, EnvError> {
    if let Some(factory) = registered().get(name).cloned() {
        return factory();
    }
    let id = resolve_id(name);
    match env_kind(&id) {
        EnvKind::Classic => {
            let spec = NATIVE_ENVS
                .iter()
                .find(|s| s.id == id)
                .expect("a classic id");
            let env: Box<dyn Env> = match spec.id {
                "CartPole-v1" => Box::new(TimeLimit::new(CartPole::new(), spec.max_episode_steps)),
                "Pendulum-v1" => Box::new(TimeLimit::new(Pendulum::new(), spec.max_episode_steps)),
                "MountainCarContinuous-v0" => Box::new(TimeLimit::new(
                    MountainCarContinuous::new(),
                    spec.max_episode_steps,
                )),
                "Acrobot-v1" => Box::new(TimeLimit::new(Acrobot::new(), spec.max_episode_steps)),
                other => unreachable!("native env {other} has no constructor"),
            };
            Ok(env)
        }
        EnvKind::NativeMujoco => make_native_mujoco(&id),
        EnvKind::Registered => unreachable!("registered names are made above"),
        EnvKind::Gymnasium => make_gymnasium(id.strip_prefix(GYMNASIUM_PREFIX).unwrap_or(&id)),
    }
}

/// The time limit Gymnasium registers for its MuJoCo locomotion tasks.
pub const MUJOCO_MAX_EPISODE_STEPS: usize = 1000;

#[cfg(feature = "mujoco")]
fn make_native_mujoco(id: &str) -> Result<Box<dyn Env>, EnvError> {
    let env = crate::mujoco::MujocoEnv::new(id)?;
    Ok(Box::new(TimeLimit::new(env, MUJOCO_MAX_EPISODE_STEPS)))
}

#[cfg(not(feature = "mujoco"))]
fn make_native_mujoco(id: &str) -> Result<Box<dyn Env>, EnvError> {
    unreachable!("{id} is native MuJoCo only with the `mujoco` feature")
}

/// Makes the env `name` as [`make`] does, but ready to [`Env::render`]: Gymnasium envs are made
/// with `render_mode="rgb_array"` (`gymnasium::GymEnv::make_for_render`), and so are
/// the MuJoCo tasks (the native MuJoCo envs do not render; their dynamics are Gymnasium's).
/// Classic and [`register`]ed envs are the same as [`make`]'s (they draw themselves, if they do). Rendering Gymnasium envs
/// costs time, so train with [`make`] and record videos with this.
pub fn make_for_render(name: &str) -> Result<Box<dyn Env>, EnvError> {
    if is_classic(name) || is_registered(name) {
        return make(name);
    }
    make_gymnasium_for_render(&task_id(name))
}

#[cfg(feature = "gymnasium")]
fn make_gymnasium(id: &str) -> Result<Box<dyn Env>, EnvError> {
    Ok(Box::new(
        crate::gymnasium::GymEnv::make(id).map_err(with_known_ids)?,
    ))
}

#[cfg(feature = "gymnasium")]
fn make_gymnasium_for_render(id: &str) -> Result<Box<dyn Env>, EnvError> {
    Ok(Box::new(
        crate::gymnasium::GymEnv::make_for_render(id).map_err(with_known_ids)?,
    ))
}

#[cfg(not(feature = "gymnasium"))]
fn make_gymnasium_for_render(id: &str) -> Result<Box<dyn Env>, EnvError> {
    make_gymnasium(id)
}

#[cfg(not(feature = "gymnasium"))]
fn make_gymnasium(id: &str) -> Result<Box<dyn Env>, EnvError> {
    if MUJOCO_SHORT_NAMES.iter().any(|(_, full)| *full == id) {
        return Err(EnvError::GymnasiumDisabled(id.to_string()));
    }
    Err(unknown_env(id))
}

/// Gymnasium's "unknown env" with the names critic knows in front.
#[cfg(feature = "gymnasium")]
fn with_known_ids(e: EnvError) -> EnvError {
    match e {
        EnvError::UnknownEnv { name, known } => EnvError::UnknownEnv {
            name,
            known: format!("{}; or {known}", known_env_ids().join(", ")),
        },
        e => e,
    }
}

/// The error for a name no registry knows (with `gymnasium`, Gymnasium says it).
#[cfg(not(feature = "gymnasium"))]
fn unknown_env(name: &str) -> EnvError {
    EnvError::UnknownEnv {
        name: name.to_string(),
        known: known_env_ids().join(", "),
    }
}

/// Makes a vector of `n` envs `name`, each as [`make`] gives it (with its time limit), ready
/// for training: the [`VecEnv`] itself clips actions to the action bounds and records episode
/// statistics.
pub fn make_vec(name: &str, n: usize) -> Result<VecEnv, EnvError> {
    let envs = (0..n).map(|_| make(name)).collect::<Result<Vec<_>, _>>()?;
    VecEnv::new(envs)
}
