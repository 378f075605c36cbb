//! A vector of N envs stepped together, with autoreset in Rust.

use std::sync::Mutex;

use serde::{Deserialize, Serialize};

use crate::step_pool::StepPool;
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
///
/// [`VecEnv::set_threads`] steps the envs in parallel on a persistent pool of threads; the
/// results do not depend on the number of threads.
pub struct VecEnv {
    slots: Vec<Slot>,
    obs_dim: usize,
    /// The envs' shared action space, which actions are clipped into.
    action_space: Space,
    started: bool,
    /// Some env calls into Python: step the vector under one attachment to the interpreter,
    /// in the calling thread.
    python: bool,
    /// The threads [`VecEnv::step`] steps the envs on, the calling thread among them; `None`:
    /// in the calling thread alone.
    pool: Option<StepPool>,
}

/// One env of a vector with its own counters, so that envs can step on separate threads.
struct Slot {
    env: Box<dyn Env>,
    /// Env steps this env has taken since the run started.
    steps: u64,
    /// Return and length of this env's current episode so far.
    episode_return: f64,
    episode_length: usize,
}

/// What one env's step gives the vector.
struct EnvStep {
    /// The observation to act on next (the reset one where the episode ended).
    obs: Vec<f64>,
    reward: f64,
    terminated: bool,
    truncated: bool,
    final_obs: Option<Vec<f64>>,
    episode: Option<EpisodeStats>,
}

impl Slot {
    /// Steps env `index` with `action` (clipped into `space` first), resetting it if its
    /// episode ends.
    fn step(&mut self, index: usize, action: &Action, space: &Space) -> Result<EnvStep, EnvError> {
        let env = &mut self.env;
        let clipped = space
            .clip_action(action)
            .map_err(|reason| EnvError::InvalidAction {
                env: env.id().to_string(),
                reason: format!("env {index} of the vector: {reason}"),
            })?;
        let step = env.step(&clipped)?;
        self.steps += 1;
        let at = self.steps;
        check_step(&**env, index, at, &step)?;
        self.episode_return += step.reward;
        self.episode_length += 1;
        if step.done() {
            let episode = Some(EpisodeStats {
                episode_return: std::mem::take(&mut self.episode_return),
                length: std::mem::take(&mut self.episode_length),
            });
            let reset = env.reset(None)?;
            check_observation(&**env, index, at, &reset.obs)?;
            Ok(EnvStep {
                obs: reset.obs,
                reward: step.reward,
                terminated: step.terminated,
                truncated: step.truncated,
                final_obs: Some(step.obs),
                episode,
            })
        } else {
            Ok(EnvStep {
                obs: step.obs,
                reward: step.reward,
                terminated: step.terminated,
                truncated: step.truncated,
                final_obs: None,
                episode: None,
            })
        }
    }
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
        let python = envs.iter().any(|e| e.uses_python());
        let slots = envs
            .into_iter()
            .map(|env| Slot {
                env,
                steps: 0,
                episode_return: 0.0,
                episode_length: 0,
            })
            .collect();
        Ok(Self {
            slots,
            obs_dim,
            action_space: act_space,
            started: false,
            python,
            pool: None,
        })
    }

    /// Steps the envs on a persistent pool of `threads` threads from now on (0: one per core),
    /// never more threads than envs. 1 steps them one after the other in the calling thread,
    /// as a new vector does. Envs that call into Python (Gymnasium envs) always step in the
    /// calling thread, in order: the interpreter lock would let only one of them run at a time.
    ///
    /// Whatever the thread count, [`VecEnv::step`] returns the same results: each env steps
    /// alone (envs share no state) and the results are put together in env order; of several
    /// envs that fail in one step, the error of the lowest index is returned.
    ///
    /// Returns an error, and keeps stepping as before, if the threads cannot be started.
    pub fn set_threads(&mut self, threads: usize) -> Result<(), EnvError> {
        let threads = match threads {
            0 => std::thread::available_parallelism().map_or(1, |n| n.get()),
            n => n,
        }
        .min(self.slots.len());
        if threads <= 1 || self.python {
            self.pool = None;
            return Ok(());
        }
        let pool = StepPool::new(threads, "critic-env").map_err(|e| EnvError::Other {
            env: self.id().to_string(),
            message: format!("cannot start {threads} threads to step the envs on: {e}"),
        })?;
        self.pool = Some(pool);
        Ok(())
    }

    /// The threads [`VecEnv::step`] steps the envs on (1: the calling thread).
    pub fn threads(&self) -> usize {
        self.pool.as_ref().map_or(1, StepPool::threads)
    }

    /// Number of envs.
    pub fn num_envs(&self) -> usize {
        self.slots.len()
    }

    /// Elements per observation.
    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }

    /// The envs' shared observation space.
    pub fn observation_space(&self) -> &Space {
        self.slots[0].env.observation_space()
    }

    /// The envs' shared action space.
    pub fn action_space(&self) -> &Space {
        self.slots[0].env.action_space()
    }

    /// The envs' id.
    pub fn id(&self) -> &str {
        self.slots[0].env.id()
    }

    /// Resets every env, env `i` with seed `seed + i` (see [`env_seeds`]); returns the first
    /// observations, `[n, obs_dim]`.
    pub fn reset(&mut self, seed: u64) -> Result<Vec<f64>, EnvError> {
        with_python_attached(self.python, || self.reset_all(seed))
    }

    fn reset_all(&mut self, seed: u64) -> Result<Vec<f64>, EnvError> {
        let seeds = env_seeds(seed, self.slots.len());
        let mut obs = Vec::with_capacity(self.slots.len() * self.obs_dim);
        for (index, (slot, seed)) in self.slots.iter_mut().zip(seeds).enumerate() {
            let reset = slot.env.reset(Some(seed))?;
            check_observation(&*slot.env, index, slot.steps, &reset.obs)?;
            obs.extend_from_slice(&reset.obs);
        }
        for slot in &mut self.slots {
            slot.episode_return = 0.0;
            slot.episode_length = 0;
        }
        self.started = true;
        Ok(obs)
    }

    /// Steps env `i` with `actions[i]`, resetting those whose episode ends.
    ///
    /// Box actions are clipped into the action space's bounds first; one with the wrong number
    /// of values is an [`EnvError::InvalidAction`].
    ///
    /// The envs step on the vector's threads (see [`VecEnv::set_threads`]); the result is the
    /// same for any number of threads. When the envs call into Python (Gymnasium envs), the
    /// whole vector steps in the calling thread under one attachment to the interpreter.
    ///
    /// On an error (the lowest failing env's), other envs may have stepped or not: reset the
    /// vector (or load a saved state) before stepping it again.
    pub fn step(&mut self, actions: &[Action]) -> Result<VecStep, EnvError> {
        with_python_attached(self.python, || self.step_all(actions))
    }

    fn step_all(&mut self, actions: &[Action]) -> Result<VecStep, EnvError> {
        let n = self.slots.len();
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
        let space = &self.action_space;
        let steps: Vec<EnvStep> = match &self.pool {
            None => self
                .slots
                .iter_mut()
                .zip(actions)
                .enumerate()
                .map(|(index, (slot, action))| slot.step(index, action, space))
                .collect::<Result<_, _>>()?,
            Some(pool) => {
                // Each env behind its own lock, which only the thread that claims it takes.
                let jobs: Vec<Mutex<(&mut Slot, Option<Result<EnvStep, EnvError>>)>> = self
                    .slots
                    .iter_mut()
                    .map(|slot| Mutex::new((slot, None)))
                    .collect();
                pool.run(n, |index| {
                    let mut job = jobs[index].lock().unwrap_or_else(|e| e.into_inner());
                    job.1 = Some(job.0.step(index, &actions[index], space));
                });
                // In env order, so that the lowest failing env's error is the one returned.
                jobs.into_iter()
                    .map(|job| {
                        let (_, result) = job.into_inner().unwrap_or_else(|e| e.into_inner());
                        result.expect("every env stepped")
                    })
                    .collect::<Result<_, _>>()?
            }
        };
        Ok(assemble(steps, self.obs_dim))
    }
}

/// The envs' steps, in env order, as one [`VecStep`].
fn assemble(steps: Vec<EnvStep>, obs_dim: usize) -> VecStep {
    let n = steps.len();
    let mut out = VecStep {
        obs: Vec::with_capacity(n * obs_dim),
        rewards: Vec::with_capacity(n),
        terminated: Vec::with_capacity(n),
        truncated: Vec::with_capacity(n),
        final_obs: Vec::with_capacity(n),
        episodes: Vec::with_capacity(n),
    };
    for step in steps {
        out.obs.extend_from_slice(&step.obs);
        out.rewards.push(step.reward);
        out.terminated.push(step.terminated);
        out.truncated.push(step.truncated);
        out.final_obs.push(step.final_obs);
        out.episodes.push(step.episode);
    }
    out
}

impl VecEnv {
    /// Everything the vector's future depends on: see [`VecEnvState`]. An env that cannot save
    /// its state ([`Env::save_state`] gives `None`) is listed in
    /// [`VecEnvState::unsaved_envs`].
    pub fn save_state(&self) -> Result<VecEnvState, EnvError> {
        with_python_attached(self.python, || {
            let envs = self
                .slots
                .iter()
                .map(|slot| slot.env.save_state())
                .collect::<Result<Vec<_>, _>>()?;
            Ok(VecEnvState {
                ids: self.slots.iter().map(|s| s.env.id().to_string()).collect(),
                steps: self.slots.iter().map(|s| s.steps).collect(),
                episode_returns: self.slots.iter().map(|s| s.episode_return).collect(),
                episode_lengths: self.slots.iter().map(|s| s.episode_length).collect(),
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
        let n = self.slots.len();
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
        for (i, (slot, id)) in self.slots.iter().zip(&state.ids).enumerate() {
            if slot.env.id() != id {
                return Err(mismatch(format!(
                    "env {i} was `{id}` when saved, here it is `{}`",
                    slot.env.id()
                )));
            }
        }
        with_python_attached(self.python, || {
            let mut fresh = Vec::new();
            for (i, saved) in state.envs.iter().enumerate() {
                let slot = &mut self.slots[i];
                match saved {
                    Some(saved) => {
                        slot.env.load_state(saved)?;
                        slot.episode_return = state.episode_returns[i];
                        slot.episode_length = state.episode_lengths[i];
                    }
                    None => {
                        let reset = slot.env.reset(Some(fresh_seed.wrapping_add(i as u64)))?;
                        check_observation(&*slot.env, i, state.steps[i], &reset.obs)?;
                        slot.episode_return = 0.0;
                        slot.episode_length = 0;
                        fresh.push((i, reset.obs));
                    }
                }
                slot.steps = state.steps[i];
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
