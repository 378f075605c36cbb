//! Making a [`Trainer`]: [`TrainerBuilder`], and the trainer's first state (networks built for
//! the envs' spaces, envs reset with the seed).

use std::collections::VecDeque;

use burn::tensor::Device;
use critic_envs::{Env, ObsNormalizer, Space, VecEnv};
use rand_chacha::ChaCha8Rng;

use super::buffer::RolloutBuffer;
use super::reward_norm::RewardNormalizer;
use crate::algo::{Agent, Algo, CustomAlgo, PolicyUpdate, UpdateRule};
use crate::config::{ConfigError, TrainConfig};
use crate::error::TrainError;
use crate::nn::{Actor, Critic, NetworkShape, PolicyNetwork, ValueNetwork};

use super::{Trainer, rng};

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
    /// The caller's device ([`TrainerBuilder::device`]), else `config.device` is opened.
    device: Option<Device>,
    /// A learning-rate schedule of the caller's ([`TrainerBuilder::lr_schedule`]).
    schedule: Option<LrScheduleFn>,
}

/// A learning-rate schedule of your own: the factor of iteration `i` (from 1) of `n` on
/// `policy_lr` and `value_lr`.
pub type LrScheduleFn = std::sync::Arc<dyn Fn(u64, u64) -> f64 + Send + Sync>;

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
    pub(super) fn new(config: TrainConfig) -> Self {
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
            device: None,
            schedule: None,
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
    /// gives the same networks. The config records them as `networks = { custom = "NAME" }`
    /// with their type names (`MyActor+MyCritic`; [`TrainerBuilder::networks_named`] gives a
    /// name of yours), and without `[actor]` or `[critic]`, which they do not use.
    pub fn networks<P2: PolicyNetwork, V2: ValueNetwork>(
        self,
        make: impl FnOnce(&NetworkShape) -> (P2, V2) + 'static,
    ) -> TrainerBuilder<P2, V2, U> {
        let name = crate::config::networks_name_of::<P2, V2>();
        self.networks_named(&name, make)
    }

    /// [`TrainerBuilder::networks`], recorded under `name` (`networks = { custom = "name" }`):
    /// a resume must give networks of the same name.
    pub fn networks_named<P2: PolicyNetwork, V2: ValueNetwork>(
        mut self,
        name: &str,
        make: impl FnOnce(&NetworkShape) -> (P2, V2) + 'static,
    ) -> TrainerBuilder<P2, V2, U> {
        self.config.networks = crate::config::Networks::Custom(name.to_string());
        TrainerBuilder {
            config: self.config,
            envs: self.envs,
            eval_env: self.eval_env,
            networks: NetworkFactory::Given(Box::new(make)),
            update: self.update,
            rule_given: self.rule_given,
            error: self.error,
            device: self.device,
            schedule: self.schedule,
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
            device: self.device,
            schedule: self.schedule,
        }
    }

    /// Computes on `device`, a Burn device of your own (any backend this build has: flex,
    /// ndarray, wgpu, Vulkan, CUDA, Metal, ROCm, CubeCL's CPU runtime, a wgpu device of your
    /// own setup), instead of opening `config.device`. The networks train on its autodiff form
    /// and roll out on its plain one, whichever form you give. The config records its name
    /// ([`DeviceSpec::of`](crate::device::DeviceSpec::of)): `given` where it has none, and only
    /// a program that gives the device again can resume such a run.
    ///
    /// critic does not probe a device you give: a backend that has no device on this machine
    /// fails at the first tensor operation, as in the rest of your program.
    pub fn device(mut self, device: Device) -> Self {
        let device = device.without_autodiff();
        self.config.device = crate::device::DeviceSpec::of(&device);
        self.device = Some(device);
        self
    }

    /// Each network's optimizer: Burn's `AdamConfig` or `AdamWConfig` (betas, epsilon, weight
    /// decay), or critic's [`OptimizerConfig`](crate::config::OptimizerConfig). The config
    /// records them (`[policy_optimizer]`, `[value_optimizer]`, and Burn's epsilon as
    /// `adam_epsilon`), so a resume must give the same. Adam without weight decay steps with
    /// critic's one-pass kernel on flex (the same bits as Burn's Adam); the rest with Burn's
    /// optimizers. Refused at [`TrainerBuilder::build`]: AMSGrad, Burn's own gradient clipping
    /// (critic clips, `max_grad_norm`), cautious weight decay, and two different epsilons.
    pub fn optimizers(
        mut self,
        policy: impl crate::config::OptimizerChoice,
        value: impl crate::config::OptimizerChoice,
    ) -> Self {
        let (policy, value) = match (policy.settings(), value.settings()) {
            (Ok(p), Ok(v)) => (p, v),
            (Err(e), _) | (_, Err(e)) => {
                self.error = Some(ConfigError::Invalid(e).into());
                return self;
            }
        };
        match (policy.1, value.1) {
            (Some(a), Some(b)) if a != b => {
                self.error = Some(
                    ConfigError::Invalid(format!(
                        "the two optimizers have the epsilons {a} and {b}; critic keeps one \
                         (adam_epsilon): give both the same"
                    ))
                    .into(),
                );
                return self;
            }
            (Some(eps), _) | (None, Some(eps)) => self.config.adam_epsilon = eps,
            (None, None) => {}
        }
        self.config.policy_optimizer = policy.0;
        self.config.value_optimizer = value.0;
        self
    }

    /// A learning-rate schedule of your own, recorded as `lr_schedule = { custom = "name" }`:
    /// `factor(i, n)` multiplies `policy_lr` and `value_lr` at iteration `i` (from 1) of `n`.
    /// It must depend on `i` and `n` alone, so that a resumed run keeps it; a resume must give
    /// a schedule of the same name.
    pub fn lr_schedule(
        mut self,
        name: &str,
        factor: impl Fn(u64, u64) -> f64 + Send + Sync + 'static,
    ) -> Self {
        self.config.lr_schedule = crate::config::LrSchedule::Custom(name.to_string());
        self.schedule = Some(std::sync::Arc::new(factor));
        self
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
        let mut config = self.config;
        if let Some(device) = &self.device {
            // Also after a resume put the saved config in.
            config.device = crate::device::DeviceSpec::of(device);
        }
        if let Algo::Custom(custom) = &config.algo
            && !self.rule_given
        {
            return Err(ConfigError::Invalid(custom.not_built_in()).into());
        }
        config.validate()?;
        if let (NetworkFactory::Config(_), crate::config::Networks::Custom(name)) =
            (&self.networks, &config.networks)
        {
            return Err(ConfigError::Invalid(format!(
                "the config trains networks of a program's own (networks = {{ custom = \"{name}\" }}), \
                 which critic cannot build; give them to TrainerBuilder::networks (or \
                 networks_named), or set networks = \"mlp\" for critic's own"
            ))
            .into());
        }
        if let (crate::config::LrSchedule::Custom(name), None) =
            (&config.lr_schedule, &self.schedule)
        {
            return Err(ConfigError::Invalid(format!(
                "lr_schedule = {{ custom = \"{name}\" }} is a schedule of a program's own; give \
                 it to TrainerBuilder::lr_schedule, or choose \"constant\", \"linear\" or \
                 \"cosine\""
            ))
            .into());
        }
        let names = self.update.scalar_names();
        for (i, name) in names.iter().enumerate() {
            if let Some(problem) = crate::run::progress::rule_column_problem(name, &names[..i]) {
                return Err(ConfigError::Invalid(problem).into());
            }
        }
        let device = match self.device {
            Some(device) => device,
            None => config.device.open().map_err(TrainError::Device)?,
        };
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
        let mut trainer =
            Trainer::assemble(config, envs, eval_env, device, self.networks, self.update)?;
        trainer.schedule = self.schedule;
        Ok(trainer)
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
            return Err(TrainError::Unsupported(format!(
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
            .map_err(|source| TrainError::Threads {
                threads,
                purpose: "",
                source,
            })?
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
                    .map_err(|source| TrainError::Threads {
                        threads,
                        purpose: " for the critic's steps",
                        source,
                    })
            })
            .transpose()?
            .map(std::sync::Arc::new);
        let train_device = device.clone().autodiff();
        let shape = NetworkShape {
            obs_dim,
            observation_space: obs_space.clone(),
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
        )
        .with_optimizers(
            &config.policy_optimizer,
            &config.value_optimizer,
            config.adam_epsilon,
        );
        agent.normalize_advantages = config.normalize_advantages;
        agent.entropy_coef = config.entropy_coef;
        agent.fused_kernels = config.fused_kernels;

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
            rollouts_collected: 0,
            pending_rollout: None,
            schedule: None,
        })
    }
}
