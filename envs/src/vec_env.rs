//! A vector of N envs stepped together, with autoreset in Rust.

use serde::{Deserialize, Serialize};

use crate::{Action, Env, EnvError, EnvState, EpisodeStats, Space, Step};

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
    /// Return and length (on raw rewards) of each episode that ended on this step: `Some` for
    /// exactly the envs whose `terminated` or `truncated` is set. The vector counts them itself,
    /// whatever wrappers its envs have.
    pub episodes: Vec<Option<EpisodeStats>>,
}

/// Everything a VecEnv's future depends on: per-env step counters, episode accumulators,
/// started flag, and each env's `save_state` (None where the env cannot save it).
///
/// Made by [`VecEnv::save_state`], restored by [`VecEnv::load_state`]; serialisable with serde
/// (as JSON, exactly: see [`EnvState`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct VecEnvState {
    /// Each env's id.
    pub ids: Vec<String>,
    /// Env steps each env has taken since the run started.
    pub steps: Vec<u64>,
    /// Each env's return so far in its current episode, on raw rewards.
    pub episode_returns: Vec<f64>,
    /// Each env's steps so far in its current episode.
    pub episode_lengths: Vec<usize>,
    /// Whether the vector had been reset.
    pub started: bool,
    /// Each env's [`Env::save_state`], `None` where the env cannot save its state.
    pub envs: Vec<Option<EnvState>>,
}

impl VecEnvState {
    /// Indices of the envs whose state was not saved (they will start fresh episodes on restore).
    pub fn unsaved_envs(&self) -> Vec<usize> {
        self.envs
            .iter()
            .enumerate()
            .filter_map(|(i, e)| e.is_none().then_some(i))
            .collect()
    }
}

/// N envs with the same spaces, stepped in lockstep.
///
/// An env whose episode ends is reset at once (without a seed, so its RNG continues): the step
/// reports `terminated`/`truncated` and the final observation, and the next observation is the
/// reset one. Every observation and reward is checked to be finite.
///
/// The vector itself clips Box actions into the action space's bounds before the envs see them
/// (as Gymnasium's `ClipAction`), and counts each episode's return and length on raw rewards
/// (as Gymnasium's `RecordEpisodeStatistics`, reported in [`VecStep::episodes`]), so the envs
/// need neither wrapper. [`VecEnv::save_state`] and [`VecEnv::load_state`] save and restore the
/// whole vector, so that a run can resume exactly.
pub struct VecEnv {
    envs: Vec<Box<dyn Env>>,
    obs_dim: usize,
    /// The envs' shared action space, which actions are clipped into.
    action_space: Space,
    steps: Vec<u64>,
    /// Return and length of each env's current episode so far.
    episode_returns: Vec<f64>,
    episode_lengths: Vec<usize>,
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
            action_space: act_space.clone(),
            steps: vec![0; n],
            episode_returns: vec![0.0; n],
            episode_lengths: vec![0; n],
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
        self.episode_returns.fill(0.0);
        self.episode_lengths.fill(0);
        self.started = true;
        Ok(obs)
    }

    /// Steps env `i` with `actions[i]`, resetting those whose episode ends.
    ///
    /// Box actions are clipped into the action space's bounds first; one with the wrong number
    /// of values is an [`EnvError::InvalidAction`].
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
            let clipped = self.action_space.clip_action(action).map_err(|reason| {
                EnvError::InvalidAction {
                    env: env.id().to_string(),
                    reason: format!("env {index} of the vector: {reason}"),
                }
            })?;
            let step = env.step(&clipped)?;
            self.steps[index] += 1;
            let at = self.steps[index];
            check_step(&**env, index, at, &step)?;
            self.episode_returns[index] += step.reward;
            self.episode_lengths[index] += 1;
            out.rewards.push(step.reward);
            out.terminated.push(step.terminated);
            out.truncated.push(step.truncated);
            if step.done() {
                out.episodes[index] = Some(EpisodeStats {
                    episode_return: std::mem::take(&mut self.episode_returns[index]),
                    length: std::mem::take(&mut self.episode_lengths[index]),
                });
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

impl VecEnv {
    /// Everything the vector's future depends on: see [`VecEnvState`]. An env that cannot save
    /// its state ([`Env::save_state`] gives `None`) is listed in
    /// [`VecEnvState::unsaved_envs`].
    pub fn save_state(&self) -> Result<VecEnvState, EnvError> {
        with_python_attached(self.python, || {
            let envs = self
                .envs
                .iter()
                .map(|env| env.save_state())
                .collect::<Result<Vec<_>, _>>()?;
            Ok(VecEnvState {
                ids: self.envs.iter().map(|e| e.id().to_string()).collect(),
                steps: self.steps.clone(),
                episode_returns: self.episode_returns.clone(),
                episode_lengths: self.episode_lengths.clone(),
                started: self.started,
                envs,
            })
        })
    }

    /// Restores `state` (from a VecEnv made the same way: same number of envs, same ids). Envs
    /// whose state was not saved are reset with seed `fresh_seed + i` and their episode
    /// accumulators zeroed; returns, for each of those, `(i, first observation)` so the caller
    /// can replace that env's row of its current observations.
    ///
    /// A state for another number of envs or other ids, or one that an env rejects, is an
    /// error. The counts and ids are checked before any env is touched; if an env rejects its
    /// state, the envs before it have already loaded theirs, so reset the vector (or load a
    /// good state) before stepping it.
    pub fn load_state(
        &mut self,
        state: &VecEnvState,
        fresh_seed: u64,
    ) -> Result<Vec<(usize, Vec<f64>)>, EnvError> {
        let n = self.envs.len();
        let mismatch = |message: String| EnvError::Other {
            env: self.id().to_string(),
            message: format!("cannot load the saved vector state: {message}"),
        };
        for (what, len) in [
            ("ids", state.ids.len()),
            ("step counters", state.steps.len()),
            ("episode returns", state.episode_returns.len()),
            ("episode lengths", state.episode_lengths.len()),
            ("env states", state.envs.len()),
        ] {
            if len != n {
                return Err(mismatch(format!(
                    "it has {len} {what}, this vector has {n} envs"
                )));
            }
        }
        for (i, (env, id)) in self.envs.iter().zip(&state.ids).enumerate() {
            if env.id() != id {
                return Err(mismatch(format!(
                    "env {i} was `{id}` when saved, here it is `{}`",
                    env.id()
                )));
            }
        }
        with_python_attached(self.python, || {
            let mut fresh = Vec::new();
            for (i, saved) in state.envs.iter().enumerate() {
                let env = &mut self.envs[i];
                match saved {
                    Some(saved) => {
                        env.load_state(saved)?;
                        self.episode_returns[i] = state.episode_returns[i];
                        self.episode_lengths[i] = state.episode_lengths[i];
                    }
                    None => {
                        let reset = env.reset(Some(fresh_seed.wrapping_add(i as u64)))?;
                        check_observation(&**env, i, state.steps[i], &reset.obs)?;
                        self.episode_returns[i] = 0.0;
                        self.episode_lengths[i] = 0;
                        fresh.push((i, reset.obs));
                    }
                }
                self.steps[i] = state.steps[i];
            }
            self.started = state.started;
            Ok(fresh)
        })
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
