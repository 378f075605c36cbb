//! Making envs by name, as Gymnasium's `make` does.

use crate::classic::{Acrobot, CartPole, MountainCarContinuous, Pendulum};
use crate::wrappers::TimeLimit;
use crate::{Env, EnvError, VecEnv};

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

/// The env names critic knows: the native ids, then the MuJoCo tasks (short and full names).
pub fn known_env_ids() -> Vec<&'static str> {
    let native = NATIVE_ENVS.iter().map(|s| s.id);
    let mujoco = MUJOCO_SHORT_NAMES
        .iter()
        .flat_map(|(short, id)| [*short, *id]);
    native.chain(mujoco).collect()
}

/// The full id a name stands for: `"Walker2d"` becomes `"Walker2d-v5"`, other names stay.
pub fn resolve_id(name: &str) -> &str {
    MUJOCO_SHORT_NAMES
        .iter()
        .find(|(short, _)| *short == name)
        .map_or(name, |(_, id)| *id)
}

/// Whether `name` is one of the pure-Rust envs.
pub fn is_native(name: &str) -> bool {
    NATIVE_ENVS.iter().any(|s| s.id == name)
}

/// Makes the env `name` with its time limit, as `gymnasium.make(name)` does.
///
/// Native ids give the pure-Rust env. Any other name goes to Gymnasium through Python when the
/// `gymnasium` feature is on (short MuJoCo names first become their `-v5` id).
pub fn make(name: &str) -> Result<Box<dyn Env>, EnvError> {
    let id = resolve_id(name);
    if let Some(spec) = NATIVE_ENVS.iter().find(|s| s.id == id) {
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
        return Ok(env);
    }
    make_gymnasium(id)
}

/// Makes the env `name` as [`make`] does, but ready to [`Env::render`]: Gymnasium envs are made
/// with `render_mode="rgb_array"` ([`crate::gymnasium::GymEnv::make_for_render`]). Native envs
/// are the same as [`make`]'s (those that draw themselves always can). Rendering Gymnasium envs
/// costs time, so train with [`make`] and record videos with this.
pub fn make_for_render(name: &str) -> Result<Box<dyn Env>, EnvError> {
    let id = resolve_id(name);
    if is_native(id) {
        return make(id);
    }
    make_gymnasium_for_render(id)
}

#[cfg(feature = "gymnasium")]
fn make_gymnasium(id: &str) -> Result<Box<dyn Env>, EnvError> {
    Ok(Box::new(crate::gymnasium::GymEnv::make(id)?))
}

#[cfg(feature = "gymnasium")]
fn make_gymnasium_for_render(id: &str) -> Result<Box<dyn Env>, EnvError> {
    Ok(Box::new(crate::gymnasium::GymEnv::make_for_render(id)?))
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

/// The error for a name no registry knows.
pub(crate) fn unknown_env(name: &str) -> EnvError {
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
