//! The update step of each algorithm. Everything else (rollout, GAE, normalisation, logging)
//! is shared and lives in [`crate::train`].
//!
//! Both algorithms work on one [`Batch`] of transitions and on an [`Agent`] (actor, critic and
//! their Adam optimizers), and return [`UpdateStats`].
//!
//! An update has two halves that share nothing but the batch and the [`UpdatePlan`] drawn
//! before either starts: the policy's steps ([`PolicyUpdate::update_actor`]) and the critic's
//! ([`PolicyUpdate::update_critic`]). The advantages are fixed before the update, so the
//! policy's steps do not depend on the critic's; the trainer can therefore run the critic's
//! steps on another thread while it collects the next rollout (`overlap`).

mod agent;
mod clip;
mod ppo;
mod vpg;

#[doc(hidden)]
pub use crate::flex::adam::{FusedAdam, adam};
pub use agent::{
    ADVANTAGE_EPSILON, ActorLearner, Agent, Batch, CriticLearner, NonFinite, normalize_advantages,
};
pub use clip::clip_grad_norm;
pub use ppo::Ppo;
#[cfg(test)]
pub(crate) use ppo::clipped_surrogate;
pub use vpg::Vpg;

use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::nn::{PolicyNetwork, ValueNetwork};

/// The RNG an update rule draws its plan from ([`PolicyUpdate::plan`]).
pub type UpdateRng = ChaCha8Rng;

/// Diagnostics of one update, averaged over its gradient steps where it takes several.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct UpdateStats {
    /// Policy loss (before the step for VPG; mean over minibatches for PPO).
    pub policy_loss: f64,
    /// Full-batch value loss before the update.
    pub value_loss_before: f64,
    /// Full-batch value loss after the update.
    pub value_loss_after: f64,
    /// Mean entropy of the policy on the batch, before the update.
    pub entropy: f64,
    /// Approximate KL divergence `mean((r - 1) - ln r)` between the old and new policy.
    pub approx_kl: f64,
    /// Largest probability ratio `pi(a|s) / pi_old(a|s)` seen during the update.
    pub ratio_max: f64,
    /// Smallest probability ratio seen during the update.
    pub ratio_min: f64,
    /// Fraction of ratios outside `[1 - eps, 1 + eps]` (PPO only).
    pub clip_fraction: Option<f64>,
    /// Mean global L2 norm of the actor's gradients before clipping.
    pub policy_grad_norm: f64,
    /// Mean global L2 norm of the critic's gradients before clipping.
    pub value_grad_norm: f64,
    /// The update rule's own named numbers (the policy's half's, then the critic's): each a
    /// column of `progress.csv` and a TensorBoard scalar `rule/NAME`. The rule lists their
    /// names in [`PolicyUpdate::scalar_names`].
    pub scalars: Vec<(String, f64)>,
}

impl UpdateStats {
    /// The update from its two halves' results. When a half stopped, its error; when both
    /// did, the critic's, which the paper's order (value steps first) would have met first.
    pub fn of_halves(
        actor: Result<ActorStats, NonFinite>,
        critic: Result<CriticStats, NonFinite>,
    ) -> Result<Self, NonFinite> {
        match (actor, critic) {
            (Ok(actor), Ok(critic)) => Ok(Self::of(actor, critic)),
            (_, Err(critic_error)) => Err(critic_error),
            (Err(actor_error), Ok(_)) => Err(actor_error),
        }
    }

    /// The diagnostics of an update from those of its two halves.
    pub fn of(actor: ActorStats, critic: CriticStats) -> Self {
        let mut scalars = actor.scalars;
        scalars.extend(critic.scalars);
        Self {
            policy_loss: actor.policy_loss,
            value_loss_before: critic.value_loss_before,
            value_loss_after: critic.value_loss_after,
            entropy: actor.entropy,
            approx_kl: actor.approx_kl,
            ratio_max: actor.ratio_max,
            ratio_min: actor.ratio_min,
            clip_fraction: actor.clip_fraction,
            policy_grad_norm: actor.policy_grad_norm,
            value_grad_norm: critic.value_grad_norm,
            scalars,
        }
    }
}

/// Diagnostics of the policy's half of an update (see [`UpdateStats`] for each field).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ActorStats {
    /// See [`UpdateStats::policy_loss`].
    pub policy_loss: f64,
    /// See [`UpdateStats::entropy`].
    pub entropy: f64,
    /// See [`UpdateStats::approx_kl`].
    pub approx_kl: f64,
    /// See [`UpdateStats::ratio_max`].
    pub ratio_max: f64,
    /// See [`UpdateStats::ratio_min`].
    pub ratio_min: f64,
    /// See [`UpdateStats::clip_fraction`].
    pub clip_fraction: Option<f64>,
    /// See [`UpdateStats::policy_grad_norm`].
    pub policy_grad_norm: f64,
    /// Numbers of the rule's own, by name (see [`UpdateStats::scalars`]).
    pub scalars: Vec<(String, f64)>,
}

/// Diagnostics of the critic's half of an update (see [`UpdateStats`] for each field).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CriticStats {
    /// See [`UpdateStats::value_loss_before`].
    pub value_loss_before: f64,
    /// See [`UpdateStats::value_loss_after`].
    pub value_loss_after: f64,
    /// See [`UpdateStats::value_grad_norm`].
    pub value_grad_norm: f64,
    /// Numbers of the rule's own, by name (see [`UpdateStats::scalars`]).
    pub scalars: Vec<(String, f64)>,
}

/// What an update draws from the run's RNG before it starts, so that its two halves can run
/// apart and still see the same minibatches: PPO's shuffled order of the batch for each
/// epoch (VPG draws nothing).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct UpdatePlan {
    /// For each epoch, the batch's indices in the order its minibatches take them.
    pub orders: Vec<Vec<i64>>,
}

/// An update rule: what VPG and PPO do differently. Write your own and give it to
/// [`crate::TrainerBuilder::update`]; it trains any networks ([`PolicyNetwork`],
/// [`ValueNetwork`]).
///
/// The trainer calls [`PolicyUpdate::plan`], then [`PolicyUpdate::update_actor`] and
/// [`PolicyUpdate::update_critic`] (with `overlap`, the critic's half on another thread while
/// the next rollout is collected, so the two halves must share nothing but the batch and the
/// plan: the advantages are fixed before either starts).
pub trait PolicyUpdate {
    /// Draws what the update needs from `rng` (PPO's minibatch orders) for a batch of
    /// `batch_len` transitions.
    fn plan(&self, batch_len: usize, rng: &mut ChaCha8Rng) -> UpdatePlan;

    /// The policy's steps on `batch`.
    ///
    /// Stops with [`NonFinite`] at the first loss or gradient that is NaN or infinite, before
    /// that gradient reaches the optimizer. (When both halves stop, the critic's error is the
    /// one reported: see [`UpdateStats::of_halves`].)
    fn update_actor<P: PolicyNetwork>(
        &self,
        actor: &mut ActorLearner<'_, P>,
        batch: &Batch,
        plan: &UpdatePlan,
    ) -> Result<ActorStats, NonFinite>;

    /// The critic's steps on `batch`, with the full-batch value loss before and after them.
    ///
    /// Stops with [`NonFinite`] like [`PolicyUpdate::update_actor`].
    fn update_critic<V: ValueNetwork>(
        &self,
        critic: &mut CriticLearner<'_, V>,
        batch: &Batch,
        plan: &UpdatePlan,
    ) -> Result<CriticStats, NonFinite>;

    /// Gradient steps the policy takes per iteration on a batch of `batch_size` (the x axis of
    /// the `return_vs_policy_steps` figure); 1 unless the rule says otherwise.
    fn policy_steps(&self, batch_size: usize) -> u64 {
        let _ = batch_size;
        1
    }

    /// The names of the numbers of its own the rule reports in [`ActorStats::scalars`] and
    /// [`CriticStats::scalars`]: a run's `progress.csv` has a column for each, after critic's
    /// own (empty in an iteration that does not report it), and TensorBoard a scalar
    /// `rule/NAME`. A name is letters, digits and `_`, and not one of critic's columns. None by
    /// default.
    fn scalar_names(&self) -> Vec<String> {
        Vec::new()
    }

    /// The whole update, in one thread: the plan, the policy's steps, the critic's steps.
    /// `rng` shuffles minibatches where the rule uses them.
    fn update<P: PolicyNetwork, V: ValueNetwork>(
        &self,
        agent: &mut Agent<P, V>,
        batch: &Batch,
        rng: &mut ChaCha8Rng,
    ) -> Result<UpdateStats, NonFinite> {
        let plan = self.plan(batch.len, rng);
        let (mut actor, mut critic) = agent.split();
        let actor = self.update_actor(&mut actor, batch, &plan);
        let stats = UpdateStats::of_halves(actor, self.update_critic(&mut critic, batch, &plan));
        // The optimizer's steps left dead nodes in Burn's autodiff graph (see
        // `crate::nn::release_graph`).
        crate::nn::release_graph(&batch.obs.device());
        stats
    }
}

/// The algorithm of a run and its own settings: the `[algo]` table of `config.toml`, with the
/// algorithm's name under `name`.
#[derive(Clone, Debug, PartialEq)]
pub enum Algo {
    /// Vanilla policy gradient with K value steps per iteration.
    Vpg(Vpg),
    /// Proximal policy optimisation.
    Ppo(Ppo),
    /// An update rule of your own ([`UpdateRule`]), as the config stores it.
    Custom(CustomAlgo),
}

/// An update rule of your own as a config stores it: its [`UpdateRule::NAME`] and its
/// settings (the rule serialised; they round-trip through `config.toml`, so a resume of the
/// run must give the same rule).
#[derive(Clone, Debug, PartialEq)]
pub struct CustomAlgo {
    /// The rule's name, `algo.name` in `config.toml`.
    pub name: String,
    /// The rule's own keys, the rest of the `[algo]` table.
    pub settings: toml::Table,
}

impl CustomAlgo {
    /// Why a config with this rule cannot train with [`Algo`] alone.
    pub(crate) fn not_built_in(&self) -> String {
        format!(
            "unknown algo `{}`: critic's own are `vpg` and `ppo`; an update rule of your own is \
             given to TrainerBuilder::update (it writes its name and settings into the config)",
            self.name
        )
    }

    /// How `rule` is stored in a config.
    pub fn of<U: UpdateRule>(rule: &U) -> Result<Self, String> {
        let settings = match toml::Value::try_from(rule) {
            Ok(toml::Value::Table(t)) => t,
            Ok(other) => {
                return Err(format!(
                    "the update rule `{}` serialises to a {}, not to a table of settings (make it a struct)",
                    U::NAME,
                    other.type_str()
                ));
            }
            Err(e) => {
                return Err(format!(
                    "the update rule `{}` does not serialise: {e}",
                    U::NAME
                ));
            }
        };
        if settings.contains_key("name") {
            return Err(format!(
                "the update rule `{}` has a setting called `name`, which config.toml keeps for the rule's name",
                U::NAME
            ));
        }
        Ok(Self {
            name: U::NAME.to_string(),
            settings,
        })
    }
}

/// An update rule of your own that a run can store: a [`PolicyUpdate`] with a name and
/// settings that serialise (to the `[algo]` table of `config.toml`, beside `name = NAME`), so
/// that a run folder records it and a resume checks that it is the same. Give it to
/// [`crate::TrainerBuilder::update`].
pub trait UpdateRule:
    PolicyUpdate + Serialize + serde::de::DeserializeOwned + Clone + Send + Sync + 'static
{
    /// The rule's name in configs, run folder names and figures; not `vpg` or `ppo`.
    const NAME: &'static str;
}

impl Serialize for Algo {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        #[derive(Serialize)]
        #[serde(tag = "name", rename_all = "lowercase")]
        enum BuiltIn<'a> {
            Vpg(&'a Vpg),
            Ppo(&'a Ppo),
        }
        match self {
            Algo::Vpg(v) => BuiltIn::Vpg(v).serialize(serializer),
            Algo::Ppo(p) => BuiltIn::Ppo(p).serialize(serializer),
            Algo::Custom(c) => {
                use serde::ser::SerializeMap;
                let mut map = serializer.serialize_map(Some(c.settings.len() + 1))?;
                map.serialize_entry("name", &c.name)?;
                for (key, value) in &c.settings {
                    map.serialize_entry(key, value)?;
                }
                map.end()
            }
        }
    }
}

impl<'de> Deserialize<'de> for Algo {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        use serde::de::Error;
        let mut table = toml::Table::deserialize(deserializer)?;
        let name = match table.remove("name") {
            Some(toml::Value::String(name)) => name,
            Some(other) => {
                return Err(D::Error::custom(format!(
                    "algo.name must be a string (\"vpg\", \"ppo\" or your update rule's), got {other}"
                )));
            }
            None => return Err(D::Error::missing_field("name")),
        };
        let settings = toml::Value::Table(table);
        match name.as_str() {
            "vpg" => Vpg::deserialize(settings)
                .map(Algo::Vpg)
                .map_err(D::Error::custom),
            "ppo" => Ppo::deserialize(settings)
                .map(Algo::Ppo)
                .map_err(D::Error::custom),
            _ => match settings {
                toml::Value::Table(settings) => Ok(Algo::Custom(CustomAlgo { name, settings })),
                _ => unreachable!("made from a table"),
            },
        }
    }
}

impl From<Vpg> for Algo {
    fn from(vpg: Vpg) -> Self {
        Algo::Vpg(vpg)
    }
}

impl From<Ppo> for Algo {
    fn from(ppo: Ppo) -> Self {
        Algo::Ppo(ppo)
    }
}

impl Algo {
    /// `"vpg"`, `"ppo"`, or a custom rule's name.
    pub fn name(&self) -> &str {
        match self {
            Algo::Vpg(_) => "vpg",
            Algo::Ppo(_) => "ppo",
            Algo::Custom(c) => &c.name,
        }
    }

    /// A short label that tells settings apart: `"vpg50"` (with K), `"ppo"`.
    pub fn label(&self) -> String {
        match self {
            Algo::Vpg(v) => format!("vpg{}", v.value_steps),
            Algo::Ppo(_) => "ppo".into(),
            Algo::Custom(c) => c.name.clone(),
        }
    }

    /// The name figures and tables use: `VPG-50`, `PPO`.
    pub fn display_name(&self) -> String {
        match self {
            Algo::Vpg(v) => format!("VPG-{}", v.value_steps),
            Algo::Ppo(_) => "PPO".into(),
            Algo::Custom(c) => c.name.clone(),
        }
    }

    /// Gradient steps the policy takes per iteration on a batch of `batch_size`: one for VPG,
    /// `epochs * ceil(batch_size / minibatch_size)` for PPO; one for a custom rule, whose own
    /// [`PolicyUpdate::policy_steps`] says (a run records it in `status.json`).
    pub fn policy_steps(&self, batch_size: usize) -> u64 {
        match self {
            Algo::Vpg(_) | Algo::Custom(_) => 1,
            Algo::Ppo(p) => (p.epochs * batch_size.div_ceil(p.minibatch_size.max(1))) as u64,
        }
    }

    /// Checks the settings, saying what to change.
    pub fn validate(&self, batch_size: usize) -> Result<(), String> {
        match self {
            Algo::Vpg(v) => v.validate(),
            Algo::Ppo(p) => p.validate(batch_size),
            Algo::Custom(c) if c.name.trim().is_empty() => {
                Err("algo.name must not be empty (\"vpg\", \"ppo\" or your update rule's)".into())
            }
            Algo::Custom(_) => Ok(()),
        }
    }
}

impl PolicyUpdate for Algo {
    fn policy_steps(&self, batch_size: usize) -> u64 {
        Algo::policy_steps(self, batch_size)
    }

    fn plan(&self, batch_len: usize, rng: &mut ChaCha8Rng) -> UpdatePlan {
        match self {
            Algo::Vpg(v) => v.plan(batch_len, rng),
            Algo::Ppo(p) => p.plan(batch_len, rng),
            Algo::Custom(_) => UpdatePlan::default(),
        }
    }

    fn update_actor<P: PolicyNetwork>(
        &self,
        actor: &mut ActorLearner<'_, P>,
        batch: &Batch,
        plan: &UpdatePlan,
    ) -> Result<ActorStats, NonFinite> {
        match self {
            Algo::Vpg(v) => v.update_actor(actor, batch, plan),
            Algo::Ppo(p) => p.update_actor(actor, batch, plan),
            Algo::Custom(c) => panic!("{}", c.not_built_in()),
        }
    }

    fn update_critic<V: ValueNetwork>(
        &self,
        critic: &mut CriticLearner<'_, V>,
        batch: &Batch,
        plan: &UpdatePlan,
    ) -> Result<CriticStats, NonFinite> {
        match self {
            Algo::Vpg(v) => v.update_critic(critic, batch, plan),
            Algo::Ppo(p) => p.update_critic(critic, batch, plan),
            Algo::Custom(c) => panic!("{}", c.not_built_in()),
        }
    }
}

/// Ratio statistics of new vs old log-probabilities: `(max r, min r, mean((r - 1) - ln r))`.
pub(crate) fn ratio_stats(log_ratio: &[f32]) -> (f64, f64, f64) {
    let mut max = f64::NEG_INFINITY;
    let mut min = f64::INFINITY;
    let mut kl = 0.0;
    for &lr in log_ratio {
        let lr = lr as f64;
        let r = lr.exp();
        max = max.max(r);
        min = min.min(r);
        kl += (r - 1.0) - lr;
    }
    (max, min, kl / log_ratio.len().max(1) as f64)
}

#[cfg(test)]
mod tests;
