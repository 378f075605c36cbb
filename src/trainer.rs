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

use std::collections::VecDeque;
use std::time::Instant;

use std::path::Path;

use burn::optim::OptimizerRecord;
use burn::tensor::{Device, Tensor, TensorData};
use critic_envs::{Env, EpisodeStats, ObsNormalizer, Space, VecEnv, VecEnvState};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::algo::{
    Agent, Algo, Batch, CustomAlgo, NonFinite, PolicyUpdate, UpdateRule, UpdateStats,
};
use crate::buffer::{RolloutBuffer, explained_variance};
use crate::checkpoint::{self as ckpt, RngState, Spaces};
use crate::config::{ConfigError, TrainConfig};
pub use crate::error::TrainError;
use crate::eval::{EvalSettings, EvalStats, evaluate};
use crate::nn::{Actor, Critic, NetworkShape, PolicyNetwork, ValueNetwork};
use crate::reward_norm::RewardNormalizer;
use crate::tensor::{rows_to_tensor, to_f32s, to_f64s};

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

/// What a rollout changes besides the envs and the buffer it fills: the trainer takes it over
/// when the iteration that uses the rollout starts, so that a rollout collected ahead
/// (`overlap`) leaves the trainer as it was until then.
struct Collected {
    /// Normalised observations after the last step, `[num_envs, obs_dim]`.
    obs: Vec<f64>,
    /// The normaliser, updated with every observation of the rollout.
    normalizer: ObsNormalizer,
    action_rng: ChaCha8Rng,
    /// The reward normaliser, updated with every step of the rollout (`normalize_rewards`).
    reward_normalizer: Option<RewardNormalizer>,
    /// The episodes that ended, in the order they ended.
    episodes: Vec<EpisodeStats>,
    /// Buffer indices of the steps that truncated their episode (and did not terminate it).
    truncated: Vec<usize>,
    /// The normalised final observations of those steps, `[truncated.len(), obs_dim]`.
    final_obs: Vec<f64>,
}

/// A rollout collected during the previous iteration's critic steps (`overlap`).
struct Ahead {
    /// The rollout, or the error that stopped it, which the next iteration returns.
    collected: Result<Collected, TrainError>,
    /// Seconds it took.
    seconds: f64,
    /// The envs' state before it: what a checkpoint saves ([`Trainer::save_checkpoint`]), and
    /// what a stop puts back ([`Trainer::pause`]).
    envs_before: VecEnvState,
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

/// Makes a [`Trainer`]; see [`Trainer::builder`].
pub struct TrainerBuilder<P = Actor, V = Critic, U = Algo> {
    config: TrainConfig,
    envs: Option<VecEnv>,
    eval_env: EvalEnv,
    networks: NetworkFactory<P, V>,
    update: U,
    /// Whether [`TrainerBuilder::update`] gave the rule (else `update` is `config.algo`).
    rule_given: bool,
    /// A rule's settings that do not serialise, reported by [`TrainerBuilder::build`].
    error: Option<TrainError>,
}

/// Where the networks come from.
enum NetworkFactory<P, V> {
    /// `config.actor` and `config.critic` (only when `P` and `V` are [`Actor`] and [`Critic`]).
    Config(fn(&TrainConfig, &NetworkShape, &mut ChaCha8Rng) -> (P, V)),
    /// The caller's.
    Given(Box<dyn FnOnce(&NetworkShape) -> (P, V)>),
}

/// The evaluation env of a builder.
enum EvalEnv {
    /// One of `config.env`, made by name, when the training envs are too.
    ByName,
    Given(Box<dyn Env>),
    None,
}

impl TrainerBuilder {
    fn new(config: TrainConfig) -> Self {
        Self {
            update: config.algo.clone(),
            config,
            envs: None,
            eval_env: EvalEnv::ByName,
            networks: NetworkFactory::Config(|config, shape, rng| {
                let actor =
                    config
                        .actor
                        .init(shape.obs_dim, &shape.action_space, rng, &shape.device);
                let critic = config.critic.init(shape.obs_dim, rng, &shape.device);
                (actor, critic)
            }),
            rule_given: false,
            error: None,
        }
    }
}

impl<P: PolicyNetwork, V: ValueNetwork, U: PolicyUpdate + Send + Sync> TrainerBuilder<P, V, U> {
    /// Trains on `envs` (which must be `config.num_envs` envs) instead of envs made by name.
    /// They are not wrapped: give them their time limits
    /// ([`critic_envs::wrappers::TimeLimit`]); the vector clips actions to the bounds itself.
    /// Without [`TrainerBuilder::eval_env`] such a trainer does not evaluate.
    pub fn envs(mut self, envs: VecEnv) -> Self {
        self.envs = Some(envs);
        if matches!(self.eval_env, EvalEnv::ByName) {
            self.eval_env = EvalEnv::None;
        }
        self
    }

    /// Evaluates on `env` every `config.eval_every` env steps and at the end (deterministic
    /// actions, clipped to the bounds).
    pub fn eval_env(mut self, env: Box<dyn Env>) -> Self {
        self.eval_env = EvalEnv::Given(env);
        self
    }

    /// Trains networks of your own: `make` builds the policy and the value network for the
    /// envs' [`NetworkShape`], with their parameters on `shape.device`. Burn's initialisers
    /// draw from that device's RNG, which is seeded with `config.seed` first, so the same seed
    /// gives the same networks. `config.actor` and `config.critic` are not used (the config
    /// still records them).
    pub fn networks<P2: PolicyNetwork, V2: ValueNetwork>(
        self,
        make: impl FnOnce(&NetworkShape) -> (P2, V2) + 'static,
    ) -> TrainerBuilder<P2, V2, U> {
        TrainerBuilder {
            config: self.config,
            envs: self.envs,
            eval_env: self.eval_env,
            networks: NetworkFactory::Given(Box::new(make)),
            update: self.update,
            rule_given: self.rule_given,
            error: self.error,
        }
    }

    /// Trains with an update rule of your own instead of `config.algo`: the trainer's config
    /// (and a run folder's `config.toml`) records it as `[algo]` with `name = U2::NAME` and
    /// the rule's settings, so that a resume can check it is the same rule.
    pub fn update<U2: UpdateRule>(mut self, rule: U2) -> TrainerBuilder<P, V, U2> {
        let error = match CustomAlgo::of(&rule) {
            Ok(custom) => {
                self.config.algo = Algo::Custom(custom);
                None
            }
            Err(e) => Some(TrainError::Config(ConfigError::Invalid(e))),
        };
        TrainerBuilder {
            config: self.config,
            envs: self.envs,
            eval_env: self.eval_env,
            networks: self.networks,
            update: rule,
            rule_given: true,
            error,
        }
    }

    /// The config the trainer will have (with a rule of your own in `algo`).
    pub fn config(&self) -> &TrainConfig {
        &self.config
    }

    /// The config, to change before [`TrainerBuilder::build`] (a resume's env name).
    pub(crate) fn config_mut(&mut self) -> &mut TrainConfig {
        &mut self.config
    }

    /// The trainer: checks the config, opens `config.device`, makes the envs that were not
    /// given, resets them with the config's seed and builds the networks.
    pub fn build(self) -> Result<Trainer<P, V, U>, TrainError> {
        if let Some(error) = self.error {
            return Err(error);
        }
        let config = self.config;
        if let Algo::Custom(custom) = &config.algo
            && !self.rule_given
        {
            return Err(ConfigError::Invalid(custom.not_built_in()).into());
        }
        config.validate()?;
        let device = config.device.open().map_err(TrainError::Device)?;
        let (envs, eval_env) = match (self.envs, self.eval_env) {
            (Some(envs), EvalEnv::Given(env)) => (envs, Some(env)),
            (Some(envs), _) => (envs, None),
            (None, eval) => {
                let envs = critic_envs::make_vec(&config.env, config.num_envs)?;
                let eval = match eval {
                    EvalEnv::Given(env) => Some(env),
                    EvalEnv::ByName => Some(critic_envs::make(&config.env)?),
                    EvalEnv::None => None,
                };
                (envs, eval)
            }
        };
        Trainer::assemble(config, envs, eval_env, device, self.networks, self.update)
    }
}

impl<P: PolicyNetwork, V: ValueNetwork, U: PolicyUpdate + Send + Sync> Trainer<P, V, U> {
    /// The trainer of [`TrainerBuilder::build`]: resets the envs with the config's seed, and
    /// steps them on `config.env_threads` threads from now on ([`VecEnv::set_threads`]).
    fn assemble(
        config: TrainConfig,
        mut envs: VecEnv,
        eval_env: Option<Box<dyn Env>>,
        device: Device,
        networks: NetworkFactory<P, V>,
        update: U,
    ) -> Result<Self, TrainError> {
        if envs.num_envs() != config.num_envs {
            return Err(TrainError::Config(ConfigError::Invalid(format!(
                "the config asks for num_envs = {} but the vector env has {}",
                config.num_envs,
                envs.num_envs()
            ))));
        }
        envs.set_threads(config.env_threads)?;
        let obs_space = envs.observation_space().clone();
        if !matches!(obs_space, Space::Box(_)) {
            return Err(TrainError::Setup(format!(
                "env `{}` has observation space {}; critic needs a Box",
                envs.id(),
                obs_space.describe()
            )));
        }
        let obs_dim = envs.obs_dim();
        let action_space = envs.action_space().clone();
        let act_dim = action_space.flat_dim();

        let threads = config.kernel_threads();
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .map_err(|e| TrainError::Setup(format!("cannot start {threads} CPU threads: {e}")))?
            .into();
        // The same number of kernel threads, so that the critic's steps compute exactly what
        // they compute in `pool`.
        let critic_pool = config
            .overlap
            .then(|| {
                rayon::ThreadPoolBuilder::new()
                    .num_threads(threads)
                    .thread_name(|i| format!("critic-update-{i}"))
                    .build()
                    .map_err(|e| {
                        TrainError::Setup(format!(
                            "cannot start {threads} CPU threads for the critic's steps: {e}"
                        ))
                    })
            })
            .transpose()?
            .map(std::sync::Arc::new);
        let train_device = device.clone().autodiff();
        let shape = NetworkShape {
            obs_dim,
            action_space: action_space.clone(),
            device: train_device.clone(),
        };
        let (actor, critic) = match networks {
            NetworkFactory::Config(make) => make(&config, &shape, &mut rng(config.seed, 0)),
            NetworkFactory::Given(make) => {
                train_device.seed(config.seed);
                make(&shape)
            }
        };
        // Parameter ids of their own, the same in every run: the optimizer states of a
        // checkpoint are keyed by them.
        let actor = crate::nn::with_sequential_ids(actor, crate::nn::ACTOR_PARAM_IDS);
        let critic = crate::nn::with_sequential_ids(critic, crate::nn::CRITIC_PARAM_IDS);
        let mut agent = Agent::new(
            actor,
            critic,
            config.policy_lr,
            config.value_lr,
            config.adam_epsilon,
            config.max_grad_norm,
        );
        agent.normalize_advantages = config.normalize_advantages;
        agent.entropy_coef = config.entropy_coef;

        let mut normalizer = ObsNormalizer::new(obs_dim);
        normalizer.clip = config.obs_clip;
        let mut obs = envs.reset(config.seed)?;
        if config.normalize_observations {
            normalizer.update_and_normalize(&mut obs);
        }
        let buffer = RolloutBuffer::new(config.num_steps, config.num_envs, obs_dim, act_dim);
        let (config_normalize_rewards, num_envs) = (config.normalize_rewards, config.num_envs);
        Ok(Self {
            action_rng: rng(config.seed, 1),
            update_rng: rng(config.seed, 2),
            config,
            envs,
            eval_env,
            normalizer,
            agent,
            update,
            device,
            buffer,
            obs,
            iteration: 0,
            env_steps: 0,
            recent_returns: VecDeque::new(),
            last_losses: None,
            reward_normalizer: config_normalize_rewards.then(|| RewardNormalizer::new(num_envs)),
            pool,
            critic_pool,
            ahead: None,
        })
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

    /// What the next rollout starts from: the current observations, the observation
    /// normaliser, the action RNG and the reward normaliser, as [`collect`] takes them.
    fn rollout_origin(&self) -> RolloutOrigin {
        (
            self.obs.clone(),
            self.normalizer.clone(),
            self.action_rng.clone(),
            self.reward_normalizer.clone(),
        )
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

    /// Takes over the state a rollout moved to; returns its episode count, mean return and
    /// mean length.
    fn take_over(&mut self, collected: &Collected) -> (usize, Option<f64>, Option<f64>) {
        self.obs.clone_from(&collected.obs);
        self.normalizer = collected.normalizer.clone();
        self.action_rng = collected.action_rng.clone();
        self.reward_normalizer
            .clone_from(&collected.reward_normalizer);
        self.env_steps += self.config.batch_size() as u64;
        let (mut ret_sum, mut len_sum) = (0.0, 0.0);
        for ep in &collected.episodes {
            ret_sum += ep.episode_return;
            len_sum += ep.length as f64;
            if self.recent_returns.len() == RECENT_EPISODES {
                self.recent_returns.pop_front();
            }
            self.recent_returns.push_back(ep.episode_return);
        }
        let count = collected.episodes.len();
        let mean = |s: f64| (count > 0).then(|| s / count as f64);
        (count, mean(ret_sum), mean(len_sum))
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

    /// The spaces the networks were built for.
    pub fn spaces(&self) -> Spaces {
        Spaces {
            observation: self.envs.observation_space().clone(),
            action: self.envs.action_space().clone(),
        }
    }

    /// Writes a complete checkpoint (see [`crate::checkpoint`] for its files) into `dir`,
    /// which must not exist yet or be empty; every file is fsynced. For crash-safe checkpoints
    /// inside a run folder, [`crate::run`] wraps this in [`crate::checkpoint::commit`].
    ///
    /// Refuses to write non-finite parameters or statistics.
    pub fn save_checkpoint(&self, dir: &Path) -> Result<(), TrainError> {
        std::fs::create_dir_all(dir).map_err(|e| ckpt::io("create", dir, e))?;
        ckpt::write_new(
            &dir.join(ckpt::CONFIG_FILE),
            self.config.to_toml().as_bytes(),
        )?;
        ckpt::save_spaces(dir, &self.spaces())?;
        ckpt::save_module(&self.agent.actor, "actor", &dir.join(ckpt::ACTOR_FILE))?;
        ckpt::save_module(&self.agent.critic, "critic", &dir.join(ckpt::CRITIC_FILE))?;
        let (actor_adam, critic_adam) = self.agent.optimizer_records();
        for (record, file) in [
            (actor_adam, ckpt::ACTOR_ADAM_FILE),
            (critic_adam, ckpt::CRITIC_ADAM_FILE),
        ] {
            ckpt::save_optimizer(record, &dir.join(file))?;
        }
        self.normalizer.save(&dir.join(ckpt::NORMALIZER_FILE))?;
        let state = TrainerState {
            format: TrainerState::FORMAT,
            iteration: self.iteration,
            env_steps: self.env_steps,
            obs: self.obs.clone(),
            recent_returns: self.recent_returns.iter().copied().collect(),
            action_rng: RngState::of(&self.action_rng),
            update_rng: RngState::of(&self.update_rng),
            last_losses: self.last_losses.clone(),
            reward_normalizer: self.reward_normalizer.clone(),
        };
        let reward_state_finite = state.reward_normalizer.as_ref().is_none_or(|n| {
            n.returns
                .iter()
                .chain(&n.stats.mean)
                .chain(&n.stats.var)
                .all(|x| x.is_finite())
        });
        if !reward_state_finite {
            return Err(TrainError::Io(
                "the reward normaliser's returns or statistics are not finite; not writing a \
                 checkpoint"
                    .into(),
            ));
        }
        if state.obs.iter().any(|x| !x.is_finite()) {
            return Err(TrainError::Io(
                "the current observations are not finite; not writing a checkpoint".into(),
            ));
        }
        ckpt::write_json(&dir.join(ckpt::TRAINER_FILE), &state)?;
        // With a rollout collected ahead (overlap), the envs as they were before it: the state
        // the rest of the checkpoint is at.
        let envs = match &self.ahead {
            Some(ahead) => ahead.envs_before.clone(),
            None => self.envs.save_state()?,
        };
        ckpt::write_json(&dir.join(ckpt::ENVS_FILE), &envs)?;
        // Last: a folder with checksums is complete.
        crate::checksums::seal(dir)
    }

    /// Restores the whole state of the checkpoint in `dir` (written by
    /// [`Trainer::save_checkpoint`] of a trainer with the same config, but for `total_steps`,
    /// on the same kind of envs), so that training continues exactly as the run that saved
    /// it would have.
    ///
    /// Envs that could not save their state (see [`critic_envs::Env::save_state`]) start fresh
    /// episodes instead; the report lists them.
    pub fn restore(&mut self, dir: &Path) -> Result<RestoreReport, TrainError> {
        crate::checksums::verify(dir)?;
        let mut saved = TrainConfig::load_complete(&dir.join(ckpt::CONFIG_FILE))?;
        // The same task through another implementation (`Hopper` saved, `gym:Hopper` now) is
        // the same config; whether the env states fit is for the envs to say.
        if critic_envs::task_id(&saved.env) == critic_envs::task_id(&self.config.env) {
            saved.env = self.config.env.clone();
        }
        if let Some(key) =
            crate::config::first_difference(&saved, &self.config, &resume_may_change())
        {
            return Err(TrainError::Setup(format!(
                "the checkpoint {} was saved with another config: `{key}` differs",
                dir.display()
            )));
        }
        let spaces = ckpt::load_spaces(dir)?;
        if spaces != self.spaces() {
            return Err(TrainError::Setup(format!(
                "the checkpoint {} was saved for observation space {} and action space {}, \
                 but the envs have {} and {}",
                dir.display(),
                spaces.observation.describe(),
                spaces.action.describe(),
                self.envs.observation_space().describe(),
                self.envs.action_space().describe()
            )));
        }
        let state: TrainerState = ckpt::read_json(&dir.join(ckpt::TRAINER_FILE))?;
        if state.format != TrainerState::FORMAT {
            return Err(TrainError::Io(format!(
                "{} has checkpoint format {}; this critic reads format {}",
                dir.join(ckpt::TRAINER_FILE).display(),
                state.format,
                TrainerState::FORMAT
            )));
        }
        let batch = self.config.batch_size() as u64;
        let named = ckpt::iteration_of(dir).filter(|_| ckpt::is_checkpoint_name(dir));
        if named.is_some_and(|n| n != state.iteration)
            || state.iteration.checked_mul(batch) != Some(state.env_steps)
        {
            return Err(TrainError::Io(format!(
                "{} does not agree with its checkpoint: iteration {} and env_steps {} (a batch \
                 is {batch} env steps){}; the file was changed by hand",
                dir.join(ckpt::TRAINER_FILE).display(),
                state.iteration,
                state.env_steps,
                named.map_or(String::new(), |n| format!(
                    ", in the folder of iteration {n}"
                ))
            )));
        }
        let n = self.envs.num_envs() * self.envs.obs_dim();
        if state.obs.len() != n || state.recent_returns.len() > RECENT_EPISODES {
            return Err(TrainError::Io(format!(
                "{} does not fit this run ({} observation values, expected {n})",
                dir.join(ckpt::TRAINER_FILE).display(),
                state.obs.len()
            )));
        }
        let reward_state_fits = match &state.reward_normalizer {
            None => !self.config.normalize_rewards,
            Some(n) => {
                self.config.normalize_rewards
                    && n.returns.len() == self.envs.num_envs()
                    && n.stats.dim() == 1
            }
        };
        if !reward_state_fits {
            return Err(TrainError::Io(format!(
                "{} does not fit this run: its reward normaliser state is {} but \
                 normalize_rewards is {} for {} envs",
                dir.join(ckpt::TRAINER_FILE).display(),
                match &state.reward_normalizer {
                    None => "missing".to_string(),
                    Some(n) => format!("for {} envs", n.returns.len()),
                },
                self.config.normalize_rewards,
                self.envs.num_envs()
            )));
        }
        let bad_rng =
            |e: String| TrainError::Io(format!("{}: {e}", dir.join(ckpt::TRAINER_FILE).display()));
        let action_rng = state.action_rng.restore().map_err(bad_rng)?;
        let update_rng = state.update_rng.restore().map_err(bad_rng)?;
        let normalizer = ObsNormalizer::load(&dir.join(ckpt::NORMALIZER_FILE))?;
        if normalizer.stats.dim() != self.envs.obs_dim() {
            return Err(TrainError::Io(format!(
                "{} has statistics for {} values, the envs observe {}",
                dir.join(ckpt::NORMALIZER_FILE).display(),
                normalizer.stats.dim(),
                self.envs.obs_dim()
            )));
        }
        let actor = ckpt::load_module(self.agent.actor.clone(), &dir.join(ckpt::ACTOR_FILE))?;
        let critic = ckpt::load_module(self.agent.critic.clone(), &dir.join(ckpt::CRITIC_FILE))?;
        let load_adam = |file: &str| {
            let path = dir.join(file);
            if !path.is_file() {
                return Err(TrainError::Io(format!(
                    "checkpoint file {} does not exist",
                    path.display()
                )));
            }
            OptimizerRecord::load(&path).map_err(|e| {
                TrainError::Io(format!(
                    "{} is not a valid optimizer state (truncated or corrupt): {e:?}",
                    path.display()
                ))
            })
        };
        let (actor_adam, critic_adam) = (
            load_adam(ckpt::ACTOR_ADAM_FILE)?,
            load_adam(ckpt::CRITIC_ADAM_FILE)?,
        );
        let envs: VecEnvState = ckpt::read_json(&dir.join(ckpt::ENVS_FILE))?;

        // Everything is read and checked: now change the trainer.
        self.ahead = None;
        let fresh_seed = self
            .config
            .seed
            .wrapping_add(FRESH_SEED_OFFSET)
            .wrapping_add(state.iteration.wrapping_mul(self.envs.num_envs() as u64));
        let fresh = self.envs.load_state(&envs, fresh_seed)?;
        self.agent.actor = actor;
        self.agent.critic = critic;
        self.agent.load_optimizer_records(actor_adam, critic_adam);
        self.normalizer = normalizer;
        self.obs = state.obs;
        let dim = self.envs.obs_dim();
        let mut fresh_envs = Vec::with_capacity(fresh.len());
        for (i, mut first) in fresh {
            if self.config.normalize_observations {
                self.normalizer.normalize(&mut first);
            }
            self.obs[i * dim..(i + 1) * dim].copy_from_slice(&first);
            fresh_envs.push(i);
        }
        self.action_rng = action_rng;
        self.update_rng = update_rng;
        self.iteration = state.iteration;
        self.env_steps = state.env_steps;
        self.recent_returns = state.recent_returns.into_iter().collect();
        self.last_losses = state.last_losses;
        self.reward_normalizer = state.reward_normalizer;
        Ok(RestoreReport {
            iteration: self.iteration,
            env_steps: self.env_steps,
            fresh_envs,
        })
    }
}

/// The config keys a resume may change: `total_steps` (to extend the run) and the keys that
/// only change the speed ([`crate::config::SPEED_KEYS`]).
pub(crate) fn resume_may_change() -> Vec<&'static str> {
    let mut keys = vec!["total_steps"];
    keys.extend(crate::config::SPEED_KEYS);
    keys
}

/// Fills `buffer` with `config.num_steps` steps of `envs`, acting with `actor` (on the plain
/// device), from the observations, normaliser and action RNG in `from`; the values are left at
/// 0 for [`Trainer::values`].
/// What a rollout starts from: observations, observation normaliser, action RNG, reward
/// normaliser.
type RolloutOrigin = (
    Vec<f64>,
    ObsNormalizer,
    ChaCha8Rng,
    Option<RewardNormalizer>,
);

fn collect<P: PolicyNetwork>(
    envs: &mut VecEnv,
    buffer: &mut RolloutBuffer,
    actor: &P,
    config: &TrainConfig,
    device: &Device,
    from: RolloutOrigin,
) -> Result<Collected, TrainError> {
    let (mut obs, mut normalizer, mut action_rng, mut reward_normalizer) = from;
    let (n, obs_dim) = (envs.num_envs(), envs.obs_dim());
    let zeros = vec![0.0; n];
    let (mut episodes, mut truncated, mut final_obs) = (Vec::new(), Vec::new(), Vec::new());
    buffer.clear();
    for t in 0..config.num_steps {
        let obs_t = rows_to_tensor(&obs, obs_dim, device);
        let (raw, actions) = actor.forward(obs_t.clone()).sample(&mut action_rng);
        let step = envs.step(&actions)?;
        for i in 0..n {
            if step.truncated[i] && !step.terminated[i] {
                let mut last = step.final_obs[i]
                    .clone()
                    .expect("a truncated step has a final observation");
                if config.normalize_observations {
                    normalizer.normalize(&mut last);
                }
                truncated.push(t * n + i);
                final_obs.extend_from_slice(&last);
            }
        }
        episodes.extend(step.episodes.iter().flatten().copied());
        let scaled;
        let rewards = match &mut reward_normalizer {
            Some(n) => {
                scaled = n.normalize(&step.rewards, &step.terminated, config.gamma);
                &scaled
            }
            None => &step.rewards,
        };
        buffer.push(
            &to_f32s(obs_t),
            &raw,
            &zeros,
            rewards,
            &step.terminated,
            &step.truncated,
            &zeros,
        );
        obs = step.obs;
        if config.normalize_observations {
            normalizer.update_and_normalize(&mut obs);
        }
    }
    Ok(Collected {
        obs,
        normalizer,
        action_rng,
        reward_normalizer,
        episodes,
        truncated,
        final_obs,
    })
}

/// Seeds of envs that start fresh episodes on a resume are derived from the run seed plus this.
const FRESH_SEED_OFFSET: u64 = 7_000_003;

/// Finished episodes whose mean is the "recent return".
const RECENT_EPISODES: usize = 20;

/// What [`Trainer::restore`] did.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RestoreReport {
    /// Iterations done at the checkpoint.
    pub iteration: u64,
    /// Env steps taken at the checkpoint.
    pub env_steps: u64,
    /// Envs whose state could not be restored: they started fresh episodes.
    pub fresh_envs: Vec<usize>,
}

/// The losses of one iteration, kept for the message of a later non-finite update.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
struct LastLosses {
    iteration: u64,
    value_loss_before: f64,
    value_loss_after: f64,
    policy_loss: f64,
}

/// `trainer.json`: the trainer's own state in a checkpoint.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct TrainerState {
    format: u32,
    iteration: u64,
    env_steps: u64,
    /// The normalised observations the next step acts on, `[num_envs, obs_dim]`.
    obs: Vec<f64>,
    recent_returns: Vec<f64>,
    action_rng: RngState,
    update_rng: RngState,
    last_losses: Option<LastLosses>,
    /// Reward normalisation's returns and statistics (`normalize_rewards`; absent without).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    reward_normalizer: Option<RewardNormalizer>,
}

impl TrainerState {
    const FORMAT: u32 = 1;
}

/// Whether the iteration that brought the step count to `steps` (from `steps - batch`)
/// crossed a multiple of `every` (never when `every` is 0).
pub(crate) fn crossed(steps: u64, batch: u64, every: u64) -> bool {
    every > 0 && steps / every > (steps - batch) / every
}
