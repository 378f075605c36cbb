//! A vector of N envs stepped together, with autoreset in Rust.

use crate::{Action, Env, EnvError, EpisodeStats, Space, Step};

/// Seeds for the `n` envs of a vector, derived from one run seed: env `i` gets `seed + i`,
/// as Gymnasium's vector envs do.
pub fn env_seeds(seed: u64, n: usize) -> Vec<u64> {
    (0..n as u64).map(|i| seed.wrapping_add(i)).collect()
}

/// What one [`VecEnv::step`] returns, one entry per env, env-major.
#[derive(Clone, Debug, PartialEq)]
pub struct VecStep {
    /// Observations to act on next, `[n, obs_dim]` row-major. Where an episode ended, this is
    /// the first observation of the next episode; the ended episode's last one is in
    /// [`VecStep::final_obs`].
    pub obs: Vec<f64>,
    /// Rewards of the step.
    pub rewards: Vec<f64>,
    /// Whether each env's episode reached a terminal state.
    pub terminated: Vec<bool>,
    /// Whether each env's episode was cut short (time limit).
    pub truncated: Vec<bool>,
    /// The true next observation of each env whose episode ended on this step.
    pub final_obs: Vec<Option<Vec<f64>>>,
    /// Return and length of each episode that ended on this step (when the envs record them).
    pub episodes: Vec<Option<EpisodeStats>>,
}

/// N envs with the same spaces, stepped in lockstep.
///
/// An env whose episode ends is reset at once (without a seed, so its RNG continues): the step
/// reports `terminated`/`truncated` and the final observation, and the next observation is the
/// reset one. Every observation and reward is checked to be finite.
pub struct VecEnv {
    envs: Vec<Box<dyn Env>>,
    obs_dim: usize,
    steps: Vec<u64>,
    started: bool,
    /// Some env calls into Python: step the vector under one attachment to the interpreter.
    python: bool,
}

impl VecEnv {
    /// A vector of `envs`, which must share their observation and action spaces.
    pub fn new(envs: Vec<Box<dyn Env>>) -> Result<Self, EnvError> {
        let first = envs.first().ok_or_else(|| EnvError::Other {
            env: "vector".into(),
            message: "a vector env needs at least one env".into(),
        })?;
        let (obs_space, act_space) = (
            first.observation_space().clone(),
            first.action_space().clone(),
        );
        for (index, env) in envs.iter().enumerate().skip(1) {
            for (what, found, expected) in [
                ("observation space", env.observation_space(), &obs_space),
                ("action space", env.action_space(), &act_space),
            ] {
                if found != expected {
                    return Err(EnvError::SpaceMismatch {
                        index,
                        env: env.id().to_string(),
                        what,
                        found: found.describe(),
                        expected: expected.describe(),
                    });
                }
            }
        }
        let obs_dim = obs_space.flat_dim();
        let n = envs.len();
        let python = envs.iter().any(|e| e.uses_python());
        Ok(Self {
            envs,
            obs_dim,
            steps: vec![0; n],
            started: false,
            python,
        })
    }

    /// Number of envs.
    pub fn num_envs(&self) -> usize {
        self.envs.len()
    }

    /// Elements per observation.
    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }

    /// The envs' shared observation space.
    pub fn observation_space(&self) -> &Space {
        self.envs[0].observation_space()
    }

    /// The envs' shared action space.
    pub fn action_space(&self) -> &Space {
        self.envs[0].action_space()
    }

    /// The envs' id.
    pub fn id(&self) -> &str {
        self.envs[0].id()
    }

    /// Resets every env, env `i` with seed `seed + i` (see [`env_seeds`]); returns the first
    /// observations, `[n, obs_dim]`.
    pub fn reset(&mut self, seed: u64) -> Result<Vec<f64>, EnvError> {
        with_python_attached(self.python, || self.reset_all(seed))
    }

    fn reset_all(&mut self, seed: u64) -> Result<Vec<f64>, EnvError> {
        let seeds = env_seeds(seed, self.envs.len());
        let mut obs = Vec::with_capacity(self.envs.len() * self.obs_dim);
        for (index, (env, seed)) in self.envs.iter_mut().zip(seeds).enumerate() {
            let reset = env.reset(Some(seed))?;
            check_observation(&**env, index, self.steps[index], &reset.obs)?;
            obs.extend_from_slice(&reset.obs);
        }
        self.started = true;
        Ok(obs)
    }

    /// Steps env `i` with `actions[i]`, resetting those whose episode ends.
    ///
    /// When the envs call into Python (Gymnasium envs), the whole vector steps under one
    /// attachment to the interpreter.
    pub fn step(&mut self, actions: &[Action]) -> Result<VecStep, EnvError> {
        with_python_attached(self.python, || self.step_all(actions))
    }

    fn step_all(&mut self, actions: &[Action]) -> Result<VecStep, EnvError> {
        let n = self.envs.len();
        if !self.started {
            return Err(EnvError::NeedsReset {
                env: self.id().to_string(),
                reason: "before reset",
            });
        }
        if actions.len() != n {
            return Err(EnvError::InvalidAction {
                env: self.id().to_string(),
                reason: format!(
                    "a vector of {n} envs needs {n} actions, got {}",
                    actions.len()
                ),
            });
        }
        let mut out = VecStep {
            obs: Vec::with_capacity(n * self.obs_dim),
            rewards: Vec::with_capacity(n),
            terminated: Vec::with_capacity(n),
            truncated: Vec::with_capacity(n),
            final_obs: vec![None; n],
            episodes: vec![None; n],
        };
        for (index, (env, action)) in self.envs.iter_mut().zip(actions).enumerate() {
            let step = env.step(action)?;
            self.steps[index] += 1;
            let at = self.steps[index];
            check_step(&**env, index, at, &step)?;
            out.rewards.push(step.reward);
            out.terminated.push(step.terminated);
            out.truncated.push(step.truncated);
            if step.done() {
                out.episodes[index] = step.info.episode;
                out.final_obs[index] = Some(step.obs);
                let reset = env.reset(None)?;
                check_observation(&**env, index, at, &reset.obs)?;
                out.obs.extend_from_slice(&reset.obs);
            } else {
                out.obs.extend_from_slice(&step.obs);
            }
        }
        Ok(out)
    }
}

/// Runs `f` attached to the Python interpreter if `attach`, so that the Gymnasium envs `f`
/// steps find the interpreter already attached (a nested attach is a counter increment) instead
/// of taking and releasing the GIL once per env.
#[cfg(feature = "gymnasium")]
fn with_python_attached<R>(attach: bool, f: impl FnOnce() -> R) -> R {
    if attach {
        crate::gymnasium::with_python(|_py| f())
    } else {
        f()
    }
}

#[cfg(not(feature = "gymnasium"))]
fn with_python_attached<R>(_attach: bool, f: impl FnOnce() -> R) -> R {
    f()
}

fn non_finite(env: &dyn Env, index: usize, step: u64, what: &'static str) -> EnvError {
    EnvError::NonFinite {
        env: env.id().to_string(),
        index,
        step,
        what,
    }
}

/// Checks an observation of `env` (env `index` of a vector, `step` steps into the run): it
/// must have as many values as the observation space and all of them finite.
pub fn check_observation(
    env: &dyn Env,
    index: usize,
    step: u64,
    obs: &[f64],
) -> Result<(), EnvError> {
    let dim = env.observation_space().flat_dim();
    if obs.len() != dim {
        return Err(EnvError::Other {
            env: env.id().to_string(),
            message: format!("observation has {} values, its space says {dim}", obs.len()),
        });
    }
    if obs.iter().any(|x| !x.is_finite()) {
        return Err(non_finite(env, index, step, "observation"));
    }
    Ok(())
}

/// Checks what one step of `env` returned: a valid observation ([`check_observation`]) and a
/// finite reward.
pub fn check_step(env: &dyn Env, index: usize, step: u64, result: &Step) -> Result<(), EnvError> {
    check_observation(env, index, step, &result.obs)?;
    if !result.reward.is_finite() {
        return Err(non_finite(env, index, step, "reward"));
    }
    Ok(())
}
