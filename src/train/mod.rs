//! The on-policy loop shared by VPG and PPO: collect a rollout, compute GAE, update, report.
//!
//! One [`Trainer::iteration`]:
//! 1. `num_steps` steps of all envs with the current stochastic policy (the actor alone).
//!    Observations are normalised by the running statistics, updated with each batch the envs
//!    return before it is used. The raw Gaussian sample is stored; the env receives it clipped
//!    to the bounds.
//! 2. The critic's values, as it stands before the update, of the rollout's observations, of
//!    the truncated episodes' final observations and of the observations after the last step,
//!    in one batched forward; then GAE, bootstrapping truncated episodes from their final
//!    observation and the rollout's end from the next observation.
//! 3. The algorithm's update ([`crate::algo::PolicyUpdate`]): the policy's steps, then the
//!    critic's.
//!
//! With `overlap` (the default), the critic's steps of step 3 run on a thread of their own
//! from the start of the update, while this thread takes the policy's steps and then collects
//! the next iteration's rollout (step 1 of the next iteration, which needs only the actor,
//! already updated). The iteration waits for the critic's steps
//! before it evaluates and returns, so its statistics, evaluation, checkpoints and NaN checks
//! all see the finished update, and the run computes exactly what it computes without overlap.
//! The rollout is not collected ahead before an iteration that ends at a checkpoint
//! (`checkpoint_every`) or the run's end; [`Trainer::pause`] puts a rollout collected ahead
//! back (as a stop does).
//!
//! Conversion between env data (`f64` rows) and tensors happens here and nowhere else.

pub mod buffer;
mod builder;
pub mod reward_norm;
mod rollout;
mod state;

pub use builder::{LrScheduleFn, TrainerBuilder};
use rollout::{Ahead, Collected, collect};
use state::LastLosses;
pub use state::RestoreReport;
pub(crate) use state::resume_may_change;

use std::collections::VecDeque;
use std::time::Instant;

use burn::tensor::{Device, Tensor, TensorData};
use critic_envs::{Env, EpisodeStats, ObsNormalizer, VecEnv};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::algo::{Agent, Algo, Batch, NonFinite, PolicyUpdate, UpdateStats};
use crate::config::TrainConfig;
pub use crate::error::TrainError;
use crate::eval::{EvalSettings, EvalStats, evaluate};
use crate::nn::{Actor, Critic, PolicyNetwork, ValueNetwork};
use crate::tensor::to_f64s;
use buffer::{RolloutBuffer, explained_variance};
use reward_norm::RewardNormalizer;

/// Diagnostics of one iteration: one row of `progress.csv`.
#[derive(Clone, Debug, PartialEq)]
pub struct IterationStats {
    /// 1-based iteration number.
    pub iteration: u64,
    /// Env steps taken so far, all envs together.
    pub env_steps: u64,
    /// Episodes that ended during this iteration's rollout.
    pub episodes: usize,
    /// Mean raw return of those episodes, if any ended.
    pub episode_return: Option<f64>,
    /// Mean length of those episodes, if any ended.
    pub episode_length: Option<f64>,
    /// Explained variance of the rollout's values with respect to the value targets (`None`
    /// when the targets have no variance, as in a batch of one).
    pub explained_variance: Option<f64>,
    /// The update's diagnostics.
    pub update: UpdateStats,
    /// Evaluation, on the iterations that evaluate.
    pub eval: Option<EvalStats>,
    /// Env steps per second over the iteration (evaluation aside). With `overlap` the
    /// iteration's rollout was collected during the previous iteration and the next one's is
    /// collected during this one, so this is the batch over this iteration's own wall time.
    pub steps_per_second: f64,
    /// Seconds spent collecting the rollout.
    pub rollout_seconds: f64,
    /// Seconds spent in the update (values, GAE, the policy's and the critic's steps). With
    /// `overlap`, the critic's steps run while the next rollout is collected, and this
    /// includes that time.
    pub update_seconds: f64,
    /// The process's resident memory at the end of the iteration, in bytes (`None` where the
    /// platform cannot tell): see [`crate::memory::resident_bytes`].
    pub resident_bytes: Option<u64>,
}

/// RNG streams of a run, all derived from its seed.
fn rng(seed: u64, stream: u64) -> ChaCha8Rng {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    r.set_stream(stream);
    r
}

/// Trains an agent on a vector of envs with one config: critic's own networks and update rule
/// ([`Trainer::new`]), or networks, envs and an update rule of yours ([`Trainer::builder`]).
pub struct Trainer<P = Actor, V = Critic, U = Algo> {
    config: TrainConfig,
    envs: VecEnv,
    eval_env: Option<Box<dyn Env>>,
    normalizer: ObsNormalizer,
    agent: Agent<P, V>,
    update: U,
    device: Device,
    buffer: RolloutBuffer,
    /// Normalised observations the next step acts on, `[num_envs, obs_dim]`.
    obs: Vec<f64>,
    action_rng: ChaCha8Rng,
    update_rng: ChaCha8Rng,
    iteration: u64,
    env_steps: u64,
    recent_returns: VecDeque<f64>,
    /// The losses of the last iteration, for the message of a non-finite update.
    last_losses: Option<LastLosses>,
    /// Reward normalisation's state, with `normalize_rewards`.
    reward_normalizer: Option<RewardNormalizer>,
    /// The thread pool the backend's kernels run in (see `TrainConfig::cpu_threads`).
    pool: std::sync::Arc<rayon::ThreadPool>,
    /// With `overlap`: as many threads again, for the critic's steps while the next rollout
    /// is collected.
    critic_pool: Option<std::sync::Arc<rayon::ThreadPool>>,
    /// The next iteration's rollout, collected during the last iteration's critic steps.
    ahead: Option<Ahead>,
    /// Rollouts [`Trainer::collect`] returned so far (numbering them).
    rollouts_collected: u64,
    /// The number of the rollout collected and not yet trained on, if any.
    pending_rollout: Option<u64>,
    /// The learning-rate schedule of the program's own (`lr_schedule = { custom = .. }`).
    schedule: Option<builder::LrScheduleFn>,
}

/// A rollout that [`Trainer::collect`] returned, for [`Trainer::update`]: `num_steps` steps of
/// every env with the policy as it was, held in the trainer's buffer ([`Trainer::buffer`]).
pub struct Rollout {
    collected: Collected,
    /// Which of the trainer's rollouts this is, from 1.
    number: u64,
    /// Seconds it took to collect (with `overlap`, during the last update's critic steps).
    pub seconds: f64,
}

impl Rollout {
    /// The episodes that ended during the rollout, in the order they ended (raw returns).
    pub fn episodes(&self) -> &[EpisodeStats] {
        &self.collected.episodes
    }

    /// Mean raw return of the episodes that ended, if any did.
    pub fn mean_return(&self) -> Option<f64> {
        self.mean(|e| e.episode_return)
    }

    /// Mean length of the episodes that ended, if any did.
    pub fn mean_length(&self) -> Option<f64> {
        self.mean(|e| e.length as f64)
    }

    fn mean(&self, of: impl Fn(&EpisodeStats) -> f64) -> Option<f64> {
        let episodes = self.episodes();
        (!episodes.is_empty()).then(|| episodes.iter().map(of).sum::<f64>() / episodes.len() as f64)
    }
}

/// What [`Trainer::update`] measured, with what an iteration reports besides.
struct Updated {
    stats: UpdateStats,
    explained_variance: Option<f64>,
    seconds: f64,
}

impl Trainer {
    /// A trainer for `config` with critic's own networks (`config.actor`, `config.critic`) and
    /// update rule (`config.algo`), on `config.num_envs` envs of `config.env` (made by name,
    /// [`critic_envs::make_vec`]; envs you [`critic_envs::register`]ed included) and one more
    /// for evaluation, computing on `config.device`. For your own envs, networks or update
    /// rule, see [`Trainer::builder`].
    pub fn new(config: TrainConfig) -> Result<Self, TrainError> {
        Self::builder(config).build()
    }

    /// A builder for a trainer of `config`: give it envs ([`TrainerBuilder::envs`]), networks
    /// ([`TrainerBuilder::networks`]) or an update rule ([`TrainerBuilder::update`]) of your
    /// own; what you do not give comes from the config as in [`Trainer::new`].
    pub fn builder(config: TrainConfig) -> TrainerBuilder {
        TrainerBuilder::new(config)
    }
}

impl<P: PolicyNetwork, V: ValueNetwork, U: PolicyUpdate + Send + Sync> Trainer<P, V, U> {
    /// The policy's gradient steps per iteration ([`PolicyUpdate::policy_steps`]).
    pub fn policy_steps_per_iteration(&self) -> u64 {
        self.update.policy_steps(self.config.batch_size())
    }

    /// The device the trainer computes on (its plain form; the networks train on its
    /// autodiff form): `config.device` opened, or the one given to [`TrainerBuilder::device`].
    pub fn device(&self) -> &Device {
        &self.device
    }

    /// The names of the update rule's own scalars ([`PolicyUpdate::scalar_names`]).
    pub fn scalar_names(&self) -> Vec<String> {
        self.update.scalar_names()
    }

    /// The run's config.
    pub fn config(&self) -> &TrainConfig {
        &self.config
    }

    /// The agent (networks and optimizers).
    pub fn agent(&self) -> &Agent<P, V> {
        &self.agent
    }

    /// The observation normaliser.
    pub fn normalizer(&self) -> &ObsNormalizer {
        &self.normalizer
    }

    /// The vector env.
    pub fn envs(&self) -> &VecEnv {
        &self.envs
    }

    /// Iterations done so far.
    pub fn iterations_done(&self) -> u64 {
        self.iteration
    }

    /// Env steps taken so far.
    pub fn env_steps(&self) -> u64 {
        self.env_steps
    }

    /// Whether `total_steps` have been taken.
    pub fn is_done(&self) -> bool {
        self.iteration >= self.config.iterations()
    }

    /// Mean return of the last (up to) 20 finished episodes.
    pub fn recent_return(&self) -> Option<f64> {
        (!self.recent_returns.is_empty())
            .then(|| self.recent_returns.iter().sum::<f64>() / self.recent_returns.len() as f64)
    }

    /// Trains until `total_steps`, calling `on_iteration` after each iteration.
    pub fn train(
        &mut self,
        mut on_iteration: impl FnMut(&IterationStats),
    ) -> Result<(), TrainError> {
        while !self.is_done() {
            let stats = self.iteration()?;
            on_iteration(&stats);
        }
        Ok(())
    }

    /// One iteration: [`Trainer::collect`], then [`Trainer::update`], then an evaluation when
    /// one is due, in the run's thread pool; returns when the iteration has finished.
    ///
    /// With `overlap`, the next iteration's rollout may have been collected by then (see the
    /// module's documentation); [`Trainer::save_checkpoint`] saves the trainer as it was at the
    /// end of this iteration all the same.
    pub fn iteration(&mut self) -> Result<IterationStats, TrainError> {
        let pool = self.pool.clone();
        pool.install(|| {
            let start = Instant::now();
            let rollout = self.collect_in_pool()?;
            let done = self.update_in_pool(&rollout)?;
            let iteration_seconds = start.elapsed().as_secs_f64();
            let eval = self.evaluate_if_due()?;
            Ok(IterationStats {
                iteration: self.iteration,
                env_steps: self.env_steps,
                episodes: rollout.episodes().len(),
                episode_return: rollout.mean_return(),
                episode_length: rollout.mean_length(),
                explained_variance: done.explained_variance,
                update: done.stats,
                eval,
                // This call's time (evaluation aside): with overlap, the next iteration's
                // rollout instead of this one's, which the previous call collected.
                steps_per_second: self.config.batch_size() as f64 / iteration_seconds,
                rollout_seconds: rollout.seconds,
                update_seconds: done.seconds,
                resident_bytes: crate::memory::resident_bytes(),
            })
        })
    }

    /// The first half of an iteration: `num_steps` steps of every env with the current
    /// stochastic policy, into the trainer's buffer ([`Trainer::buffer`]), for
    /// [`Trainer::update`]. The envs' observations, the observation and reward normalisers,
    /// the action RNG and the env step count move on with it.
    ///
    /// With `overlap`, the last [`Trainer::update`] may have collected this rollout already,
    /// while the critic took its steps; then this returns that one (the same rollout).
    /// Call [`Trainer::update`] with the rollout before collecting another one.
    pub fn collect(&mut self) -> Result<Rollout, TrainError> {
        let pool = self.pool.clone();
        pool.install(|| self.collect_in_pool())
    }

    /// The second half of an iteration, on the rollout the last [`Trainer::collect`] returned:
    /// the critic's values (one forward, before the update), GAE, then the update rule's
    /// steps. It frees what the steps left in Burn's autodiff graph, so a loop of your own
    /// keeps flat memory; [`Trainer::iteration`] is this, [`Trainer::collect`] and an
    /// evaluation.
    pub fn update(&mut self, rollout: &Rollout) -> Result<UpdateStats, TrainError> {
        let pool = self.pool.clone();
        pool.install(|| self.update_in_pool(rollout))
            .map(|done| done.stats)
    }

    /// The trainer's rollout buffer: after [`Trainer::collect`], the rollout's observations,
    /// actions, rewards and episode ends; after [`Trainer::update`], its values as well.
    pub fn buffer(&self) -> &RolloutBuffer {
        &self.buffer
    }

    /// Whether the next iteration's rollout has been collected already (`overlap`).
    pub fn collected_ahead(&self) -> bool {
        self.ahead.is_some()
    }

    /// Brings the trainer back to the end of the last iteration it returned when the next
    /// iteration's rollout has been collected already (`overlap`): the envs are put back as
    /// they were before it (the next iteration collects it again, the same). Does nothing when
    /// nothing was collected ahead. [`Trainer::save_checkpoint`] does not need it; call it
    /// before you use [`Trainer::envs`] between iterations.
    pub fn pause(&mut self) -> Result<(), TrainError> {
        if let Some(ahead) = self.ahead.take() {
            self.envs.load_state(&ahead.envs_before, 0)?;
        }
        Ok(())
    }

    /// [`Trainer::collect`], in the run's thread pool.
    fn collect_in_pool(&mut self) -> Result<Rollout, TrainError> {
        if self.pending_rollout.is_some() {
            return Err(TrainError::CallOrder(
                "Trainer::collect was called again before Trainer::update trained on the \
                 rollout it returned; call update(&rollout) first (each rollout is trained on \
                 once)"
                    .into(),
            ));
        }
        let start = Instant::now();
        let (collected, seconds) = match self.ahead.take() {
            Some(ahead) => (ahead.collected?, ahead.seconds),
            None => {
                let actor = self.agent.actor.valid();
                let from = self.rollout_origin();
                let collected = collect(
                    &mut self.envs,
                    &mut self.buffer,
                    &actor,
                    &self.config,
                    &self.device,
                    from,
                )?;
                (collected, start.elapsed().as_secs_f64())
            }
        };
        self.take_over(&collected);
        self.rollouts_collected += 1;
        self.pending_rollout = Some(self.rollouts_collected);
        Ok(Rollout {
            collected,
            number: self.rollouts_collected,
            seconds,
        })
    }

    /// [`Trainer::update`], in the run's thread pool.
    fn update_in_pool(&mut self, rollout: &Rollout) -> Result<Updated, TrainError> {
        if self.pending_rollout != Some(rollout.number) {
            return Err(TrainError::CallOrder(format!(
                "Trainer::update was given rollout {} of this trainer, but {}; call \
                 Trainer::collect and give update the rollout it returns, once",
                rollout.number,
                match self.pending_rollout {
                    Some(n) => format!("the rollout to train on now is rollout {n}"),
                    None => "no rollout is waiting (it was trained on already)".to_string(),
                }
            )));
        }
        self.pending_rollout = None;
        let update_start = Instant::now();
        let collected = &rollout.collected;
        let last_values = self.values(collected);
        let adv = self
            .buffer
            .advantages(&last_values, self.config.gamma, self.config.gae_lambda);
        let explained_variance = explained_variance(&self.buffer.values, &adv.returns);
        let batch = Batch::new(
            &self.buffer.obs,
            &self.buffer.actions,
            &adv.advantages,
            &adv.returns,
            &self.device.clone().autodiff(),
        );
        if self.config.schedule() != crate::config::LrSchedule::Constant {
            let custom = |i, n| self.schedule.as_ref().map_or(1.0, |f| f(i, n));
            (self.agent.policy_lr, self.agent.value_lr) =
                self.config.learning_rates_with(self.iteration + 1, custom);
        }
        let algo = &self.update;
        let plan = algo.plan(batch.len, &mut self.update_rng);
        let batch_size = self.config.batch_size() as u64;
        let ahead = self.iteration + 1 < self.config.iterations()
            && !crossed(self.env_steps, batch_size, self.config.checkpoint_every);
        let (actor_stats, critic_stats) = match &self.critic_pool {
            Some(critic_pool) => {
                // The critic's steps share nothing with the policy's: they run on a thread of
                // their own from the start of the update, while this thread takes the policy's
                // steps and then (`ahead`) collects the next rollout with the updated actor.
                let from = self.rollout_origin();
                let (mut actor, mut critic) = self.agent.split();
                let (envs, buffer, config, device) =
                    (&mut self.envs, &mut self.buffer, &self.config, &self.device);
                let (actor_stats, critic_stats, next) = std::thread::scope(|scope| {
                    let job = scope.spawn(|| {
                        critic_pool.install(|| algo.update_critic(&mut critic, &batch, &plan))
                    });
                    let actor_stats = algo.update_actor(&mut actor, &batch, &plan);
                    let next = (ahead && actor_stats.is_ok())
                        .then(|| {
                            let t0 = Instant::now();
                            // The envs as they are now, for a checkpoint or a stop before the
                            // next iteration: where some env cannot save its state, the next
                            // rollout is not collected ahead (the run computes the same).
                            let envs_before = envs
                                .save_state()
                                .ok()
                                .filter(|s| s.unsaved_envs().is_empty())?;
                            let collected =
                                collect(envs, buffer, &actor.actor.valid(), config, device, from);
                            Some(Ahead {
                                collected,
                                seconds: t0.elapsed().as_secs_f64(),
                                envs_before,
                            })
                        })
                        .flatten();
                    let critic_stats = job
                        .join()
                        .unwrap_or_else(|panic| std::panic::resume_unwind(panic));
                    (actor_stats, critic_stats, next)
                });
                self.ahead = next;
                (actor_stats, critic_stats)
            }
            None => {
                // The critic's steps run even when the policy's stopped, so that the error
                // reported is the same as with overlap.
                let actor_stats = algo.update_actor(&mut self.agent.split().0, &batch, &plan);
                let critic_stats = algo.update_critic(&mut self.agent.split().1, &batch, &plan);
                (actor_stats, critic_stats)
            }
        };
        // The update's optimizer steps left dead nodes in Burn's autodiff graph; free them
        // (memory would otherwise grow with every iteration).
        crate::nn::release_graph(&self.device);
        let stats =
            UpdateStats::of_halves(actor_stats, critic_stats).map_err(|e| self.non_finite(e))?;
        self.check_scalars(&stats)?;
        self.last_losses = Some(LastLosses {
            iteration: self.iteration + 1,
            value_loss_before: stats.value_loss_before,
            value_loss_after: stats.value_loss_after,
            policy_loss: stats.policy_loss,
        });
        self.iteration += 1;
        Ok(Updated {
            stats,
            explained_variance,
            seconds: update_start.elapsed().as_secs_f64(),
        })
    }

    /// An evaluation of the current policy when one is due after the iteration just done
    /// (every `eval_every` env steps, and at the end).
    fn evaluate_if_due(&mut self) -> Result<Option<EvalStats>, TrainError> {
        let batch_size = self.config.batch_size() as u64;
        let due = self.config.eval_every > 0
            && (crossed(self.env_steps, batch_size, self.config.eval_every) || self.is_done());
        let Some(env) = self.eval_env.as_mut().filter(|_| due) else {
            return Ok(None);
        };
        let normalizer = self
            .config
            .normalize_observations
            .then_some(&self.normalizer);
        let seed = self.config.seed.wrapping_add(1_000_003);
        let max_steps = self.config.eval_step_cap(env.max_episode_steps());
        Ok(Some(evaluate(
            env.as_mut(),
            &self.agent.actor.valid(),
            &self.agent.critic.valid(),
            normalizer,
            &self.device,
            EvalSettings {
                episodes: self.config.eval_episodes,
                seed,
                gamma: self.config.gamma,
                max_steps,
            },
        )?))
    }

    /// The rule's own scalars of an update, each one it declared
    /// ([`PolicyUpdate::scalar_names`]): the columns a run's `progress.csv` has for them.
    fn check_scalars(&self, stats: &UpdateStats) -> Result<(), TrainError> {
        let names = self.update.scalar_names();
        match stats.scalars.iter().find(|(name, _)| !names.contains(name)) {
            Some((name, _)) => Err(TrainError::Config(crate::config::ConfigError::Invalid(
                format!(
                    "the update rule reported the scalar `{name}`, which its scalar_names() \
                     does not list ({}); list every scalar it reports, so that progress.csv has \
                     a column for it",
                    if names.is_empty() {
                        "it lists none".to_string()
                    } else {
                        names.join(", ")
                    }
                ),
            ))),
            None => Ok(()),
        }
    }

    /// The error of a non-finite update in the iteration under way.
    fn non_finite(&self, error: NonFinite) -> TrainError {
        TrainError::NonFinite {
            iteration: self.iteration + 1,
            error,
            last_finite: match &self.last_losses {
                Some(l) => format!(
                    "Last finite losses (iteration {}): value loss {} before and {} after \
                     the update, policy loss {}",
                    l.iteration, l.value_loss_before, l.value_loss_after, l.policy_loss
                ),
                None => "No iteration had finished yet".to_string(),
            },
        }
    }

    /// The critic's values of the rollout in the buffer, in one forward: the observations
    /// acted on and the truncated episodes' final observations go into the buffer; returns
    /// those of the observations after the last step, `[num_envs]`.
    fn values(&mut self, collected: &Collected) -> Vec<f64> {
        let critic = self.agent.critic.valid();
        let obs_dim = self.envs.obs_dim();
        let batch = self.buffer.len();
        let mut rows =
            Vec::with_capacity(self.buffer.obs.len() + collected.final_obs.len() + self.obs.len());
        rows.extend_from_slice(&self.buffer.obs);
        rows.extend(collected.final_obs.iter().map(|x| *x as f32));
        rows.extend(self.obs.iter().map(|x| *x as f32));
        let len = rows.len() / obs_dim;
        let rows = Tensor::<2>::from_data(TensorData::new(rows, [len, obs_dim]), &self.device);
        let values = to_f64s(critic.forward(rows));
        let (values, rest) = values.split_at(batch);
        let (finals, last) = rest.split_at(collected.truncated.len());
        let mut final_values = vec![0.0; batch];
        for (&i, &v) in collected.truncated.iter().zip(finals) {
            final_values[i] = v;
        }
        self.buffer.set_values(values, &final_values);
        last.to_vec()
    }
}

/// Finished episodes whose mean is the "recent return".
const RECENT_EPISODES: usize = 20;

/// Whether the iteration that brought the step count to `steps` (from `steps - batch`)
/// crossed a multiple of `every` (never when `every` is 0).
pub(crate) fn crossed(steps: u64, batch: u64, every: u64) -> bool {
    every > 0 && steps / every > (steps - batch) / every
}
