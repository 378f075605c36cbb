//! critic and Burn's RL traits (`burn::rl`, feature `rl`): a `burn::rl::Environment` trains
//! with critic ([`BurnEnv`]), and a trained policy serves where a `burn::rl::Policy` is
//! expected ([`BurnPolicy`]).
//!
//! critic keeps its own [`Env`] (Gymnasium's API: seeded resets, spaces with bounds,
//! terminated and truncated apart, savable state for exact resume) and its own trained policy
//! ([`TrainedPolicy`]), because `burn::rl` has none of these: its `Environment` has no spaces
//! and no seed, and its `Policy` is a batch forward with a state record. The two types here
//! are the bridge in each direction.

use burn::rl::{Environment, Policy, PolicyState};
use burn::store::ModuleRecord;
use burn::tensor::{Device, Tensor, TensorData};
use critic_envs::{Action, Env, EnvError, ObsNormalizer, Reset, Space, Step};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::TrainedPolicy;
use crate::nn::{PolicyNetwork, PolicyOutput, ValueNetwork};
use crate::tensor::to_f32s;

/// A `burn::rl::Environment` as a critic [`Env`], with the spaces you give it and the two
/// conversions: its state to a flat observation, critic's [`Action`] to its action.
///
/// Burn's environments take no seed: `reset(seed)` ignores the seed, so a run repeats only
/// as far as the environment does. Its `done` is critic's `terminated`, its `truncated` is
/// kept, and an episode is also truncated after `E::MAX_STEPS` steps (when that is not 0). It
/// cannot save its state, so a resume starts it on a fresh episode (the run says so).
pub struct BurnEnv<E: Environment> {
    env: E,
    id: String,
    observation_space: Space,
    action_space: Space,
    observe: Box<dyn Fn(&E::State) -> Vec<f64> + Send>,
    act: Box<dyn Fn(&Action) -> E::Action + Send>,
    steps: usize,
    /// Whether the episode has ended (then `step` needs a `reset`).
    ended: bool,
}

impl<E: Environment> BurnEnv<E> {
    /// `env` under the name `id`, with its observations in `observation_space` (a Box: what
    /// `observe` returns, flattened) and its actions in `action_space` (what `act` takes: a
    /// Box action is clipped to the bounds before `act` sees it).
    pub fn new(
        id: &str,
        env: E,
        observation_space: Space,
        action_space: Space,
        observe: impl Fn(&E::State) -> Vec<f64> + Send + 'static,
        act: impl Fn(&Action) -> E::Action + Send + 'static,
    ) -> Self {
        Self {
            env,
            id: id.to_string(),
            observation_space,
            action_space,
            observe: Box::new(observe),
            act: Box::new(act),
            steps: 0,
            ended: true,
        }
    }

    /// The wrapped environment.
    pub fn inner(&self) -> &E {
        &self.env
    }

    /// The current observation, checked against the observation space.
    fn observation(&self) -> Result<Vec<f64>, EnvError> {
        let obs = (self.observe)(&self.env.state());
        let expected = self.observation_space.flat_dim();
        if obs.len() != expected {
            return Err(EnvError::Other {
                env: self.id.clone(),
                message: format!(
                    "the observation function returned {} values, but the observation space \
                     {} has {expected}",
                    obs.len(),
                    self.observation_space.describe()
                ),
            });
        }
        Ok(obs)
    }
}

impl<E: Environment + Send + 'static> Env for BurnEnv<E> {
    fn id(&self) -> &str {
        &self.id
    }

    fn observation_space(&self) -> &Space {
        &self.observation_space
    }

    fn action_space(&self) -> &Space {
        &self.action_space
    }

    fn reset(&mut self, _seed: Option<u64>) -> Result<Reset, EnvError> {
        self.env.reset();
        self.steps = 0;
        self.ended = false;
        Ok(Reset {
            obs: self.observation()?,
            info: Default::default(),
        })
    }

    fn step(&mut self, action: &Action) -> Result<Step, EnvError> {
        if self.ended {
            return Err(EnvError::NeedsReset {
                env: self.id.clone(),
                reason: "after the episode ended",
            });
        }
        let action =
            self.action_space
                .clip_action(action)
                .map_err(|reason| EnvError::InvalidAction {
                    env: self.id.clone(),
                    reason,
                })?;
        let result = self.env.step((self.act)(&action));
        self.steps += 1;
        let limit = E::MAX_STEPS > 0 && self.steps >= E::MAX_STEPS;
        let truncated = (result.truncated || limit) && !result.done;
        self.ended = result.done || truncated;
        Ok(Step {
            obs: (self.observe)(&result.next_state),
            reward: result.reward,
            terminated: result.done,
            truncated,
            info: Default::default(),
        })
    }

    fn max_episode_steps(&self) -> Option<usize> {
        (E::MAX_STEPS > 0).then_some(E::MAX_STEPS)
    }
}

/// A trained critic policy as a `burn::rl::Policy`: batches of raw observations
/// `[batch, obs_dim]` in, actions `[batch, act]` out (Box actions clipped to the bounds; a
/// discrete action as its index, a float), with the run's frozen observation normaliser in
/// between. Its state is the actor module ([`ActorState`]), so `burn::rl` code can update it,
/// record it and load it. Sampled actions draw from an RNG of its own, seeded at
/// [`TrainedPolicy::to_burn`].
#[derive(Clone)]
pub struct BurnPolicy<P: PolicyNetwork> {
    actor: P,
    normalizer: Option<ObsNormalizer>,
    action_space: Space,
    device: Device,
    rng: ChaCha8Rng,
}

/// The state of a [`BurnPolicy`]: its actor module, whose record is the module's.
#[derive(Clone)]
pub struct ActorState<P: PolicyNetwork>(pub P);

impl<P: PolicyNetwork> PolicyState for ActorState<P> {
    type Record = ModuleRecord;

    fn into_record(self) -> Self::Record {
        self.0.into_record()
    }

    fn load_record(&self, record: Self::Record) -> Self {
        ActorState(self.0.clone().load_record(record))
    }
}

impl<P: PolicyNetwork, V: ValueNetwork> TrainedPolicy<P, V> {
    /// This policy as a `burn::rl::Policy` ([`BurnPolicy`]), its sampled actions drawn from
    /// a ChaCha8 RNG seeded with `seed`.
    pub fn to_burn(&self, seed: u64) -> BurnPolicy<P> {
        BurnPolicy {
            actor: self.actor().clone(),
            normalizer: self.normalizer.clone(),
            action_space: self.action_space().clone(),
            device: self.device.clone(),
            rng: ChaCha8Rng::seed_from_u64(seed),
        }
    }
}

impl<P: PolicyNetwork> BurnPolicy<P> {
    /// `obs` normalised as in training, on the policy's device.
    fn normalized(&self, obs: Tensor<2>) -> Tensor<2> {
        let [batch, dim] = obs.dims();
        let mut rows: Vec<f64> = to_f32s(obs).into_iter().map(f64::from).collect();
        if let Some(n) = &self.normalizer {
            for row in rows.chunks_mut(dim) {
                n.normalize(row);
            }
        }
        let rows: Vec<f32> = rows.into_iter().map(|x| x as f32).collect();
        Tensor::from_data(TensorData::new(rows, [batch, dim]), &self.device)
    }
}

impl<P: PolicyNetwork> Policy for BurnPolicy<P> {
    type Observation = Tensor<2>;
    type ActionDistribution = PolicyOutput;
    type Action = Tensor<2>;
    type ActionContext = ();
    type PolicyState = ActorState<P>;

    fn forward(&mut self, obs: Tensor<2>) -> PolicyOutput {
        self.actor.forward(self.normalized(obs))
    }

    fn action(&mut self, obs: Tensor<2>, deterministic: bool) -> (Tensor<2>, Vec<()>) {
        let dist = self.forward(obs);
        let actions = match deterministic {
            true => dist.mode(),
            false => dist.sample(&mut self.rng).1,
        };
        let batch = actions.len();
        let mut values = Vec::new();
        for a in &actions {
            match self.action_space.clip_action(a) {
                Ok(Action::Box(v)) => values.extend(v.iter().map(|x| *x as f32)),
                Ok(Action::Discrete(i)) => values.push(i as f32),
                Err(e) => unreachable!("the policy's own action space refused its action: {e}"),
            }
        }
        let width = values.len() / batch.max(1);
        let tensor = Tensor::from_data(TensorData::new(values, [batch, width]), &self.device);
        (tensor, vec![(); batch])
    }

    fn update(&mut self, update: ActorState<P>) {
        self.actor = update.0;
    }

    fn state(&self) -> ActorState<P> {
        ActorState(self.actor.clone())
    }

    fn to_device(self, device: &Device) -> Self {
        Self {
            actor: self.actor.to_device(device),
            device: device.clone(),
            ..self
        }
    }

    fn load_record(self, record: ModuleRecord) -> Self {
        Self {
            actor: self.actor.load_record(record),
            ..self
        }
    }
}
