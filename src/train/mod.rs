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

pub use builder::TrainerBuilder;
use rollout::{Ahead, Collected, collect};
use state::LastLosses;
pub use state::RestoreReport;
pub(crate) use state::resume_may_change;

use std::collections::VecDeque;
use std::time::Instant;

use burn::tensor::{Device, Tensor, TensorData};
use critic_envs::{Env, ObsNormalizer, VecEnv};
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

    /// One iteration: rollout, values and GAE, update (and evaluation when due), in the run's
    /// thread pool; returns when the iteration has finished.
    ///
    /// With `overlap`, the next iteration's rollout may have been collected by then (see the
    /// module's documentation); [`Trainer::save_checkpoint`] saves the trainer as it was at the
    /// end of this iteration all the same.
    pub fn iteration(&mut self) -> Result<IterationStats, TrainError> {
        let pool = self.pool.clone();
        pool.install(|| self.iteration_in_pool())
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

    fn iteration_in_pool(&mut self) -> Result<IterationStats, TrainError> {
        let start = Instant::now();
        let (collected, rollout_seconds) = match self.ahead.take() {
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

        let update_start = Instant::now();
        let (episodes, episode_return, episode_length) = self.take_over(&collected);
        let last_values = self.values(&collected);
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
        if self.config.anneal_lr {
            (self.agent.policy_lr, self.agent.value_lr) =
                self.config.learning_rates(self.iteration + 1);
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
        let update =
            UpdateStats::of_halves(actor_stats, critic_stats).map_err(|e| self.non_finite(e))?;
        let update_seconds = update_start.elapsed().as_secs_f64();
        self.last_losses = Some(LastLosses {
            iteration: self.iteration + 1,
            value_loss_before: update.value_loss_before,
            value_loss_after: update.value_loss_after,
            policy_loss: update.policy_loss,
        });

        self.iteration += 1;
        let iteration_seconds = start.elapsed().as_secs_f64();
        let due = self.config.eval_every > 0
            && (crossed(self.env_steps, batch_size, self.config.eval_every) || self.is_done());
        let eval = match &mut self.eval_env {
            Some(env) if due => {
                let normalizer = self
                    .config
                    .normalize_observations
                    .then_some(&self.normalizer);
                let seed = self.config.seed.wrapping_add(1_000_003);
                let max_steps = self.config.eval_step_cap(env.max_episode_steps());
                Some(evaluate(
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
                )?)
            }
            _ => None,
        };
        Ok(IterationStats {
            iteration: self.iteration,
            env_steps: self.env_steps,
            episodes,
            episode_return,
            episode_length,
            explained_variance,
            update,
            eval,
            // This call's time (evaluation aside): with overlap, the next iteration's rollout
            // instead of this one's, which the previous call collected.
            steps_per_second: self.config.batch_size() as f64 / iteration_seconds,
            rollout_seconds,
            update_seconds,
            resident_bytes: crate::memory::resident_bytes(),
        })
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
