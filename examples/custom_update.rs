//! Bring your own update rule: VPG whose policy step clips the advantages, written outside
//! critic, trained through a run folder (its settings round-trip through `config.toml`, so the
//! resume checks them), on any network. It reports a number of its own, the fraction of
//! advantages it clipped: a `clipped_fraction` column in `progress.csv` and a TensorBoard
//! scalar `rule/clipped_fraction`.
//!
//! `cargo run --release -p critic --example custom_update`

use std::sync::atomic::AtomicBool;

use burn::optim::GradientsParams;
use critic::algo::{
    ActorLearner, ActorStats, Batch, CriticLearner, CriticStats, NonFinite, UpdatePlan, UpdateRng,
};
use critic::{PolicyNetwork, PolicyUpdate, TrainConfig, Trainer, UpdateRule, ValueNetwork, Vpg};
use serde::{Deserialize, Serialize};

/// VPG with advantages clipped to `[-max_advantage, max_advantage]` in the policy step, and
/// critic's own VPG value steps (`value_steps` full-batch steps).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ClippedVpg {
    /// Full-batch value steps per iteration.
    pub value_steps: usize,
    /// The largest advantage, in absolute value, the policy step uses.
    pub max_advantage: f64,
}

impl UpdateRule for ClippedVpg {
    const NAME: &'static str = "clipped-vpg";
}

impl PolicyUpdate for ClippedVpg {
    fn plan(&self, _batch_len: usize, _rng: &mut UpdateRng) -> UpdatePlan {
        UpdatePlan::default()
    }

    fn update_actor<P: PolicyNetwork>(
        &self,
        learner: &mut ActorLearner<'_, P>,
        batch: &Batch,
        _plan: &UpdatePlan,
    ) -> Result<ActorStats, NonFinite> {
        let m = self.max_advantage;
        let clipped = batch
            .advantages
            .clone()
            .abs()
            .greater_elem(m)
            .float()
            .mean();
        let clipped_fraction = clipped.into_scalar::<f32>() as f64;
        let advantages = batch.advantages.clone().clamp(-m, m);
        let dist = learner.actor.forward(batch.obs.clone());
        let entropy = dist.mean_entropy().into_scalar::<f32>() as f64;
        let loss = (dist.log_prob(batch.actions.clone()) * advantages)
            .mean()
            .neg();
        let grads = GradientsParams::from_grads(loss.backward(), &*learner.actor);
        let policy_loss = loss.into_scalar::<f32>() as f64;
        let policy_grad_norm = learner.step_params(grads, || "the policy step".into())?;
        Ok(ActorStats {
            policy_loss,
            entropy,
            policy_grad_norm,
            scalars: vec![("clipped_fraction".into(), clipped_fraction)],
            ..ActorStats::default()
        })
    }

    fn update_critic<V: ValueNetwork>(
        &self,
        learner: &mut CriticLearner<'_, V>,
        batch: &Batch,
        plan: &UpdatePlan,
    ) -> Result<CriticStats, NonFinite> {
        // The critic's half as critic's VPG takes it.
        let vpg = Vpg {
            value_steps: self.value_steps,
        };
        vpg.update_critic(learner, batch, plan)
    }

    fn scalar_names(&self) -> Vec<String> {
        vec!["clipped_fraction".into()]
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let rule = ClippedVpg {
        value_steps: 20,
        max_advantage: 2.0,
    };
    let mut config = TrainConfig::preset("vpg", "CartPole-v1")?;
    config.total_steps = 20 * config.batch_size() as u64;
    let out = std::env::temp_dir().join(format!("critic-custom-update-{}", std::process::id()));
    let stop = AtomicBool::new(false);
    let builder = |total_steps| {
        let config = TrainConfig {
            total_steps,
            ..config.clone()
        };
        Trainer::builder(config).update(rule.clone())
    };
    critic::run_with(builder(config.total_steps / 2), &out, &stop, |_, _| {})?;
    let saved = std::fs::read_to_string(out.join("config.toml"))?;
    let algo = saved
        .split("[algo]")
        .nth(1)
        .unwrap_or_default()
        .split("\n[")
        .next()
        .unwrap_or_default();
    println!("config.toml records the rule:\n[algo]{algo}");
    let summary = critic::resume_with(builder(config.total_steps), &out, &stop, |_, s| {
        println!(
            "iteration {}: return {:?}, advantages clipped {:?}",
            s.iteration, s.episode_return, s.update.scalars
        );
    })?;
    println!(
        "trained {} env steps with `clipped-vpg`; recent return {:?}",
        summary.env_steps, summary.recent_return
    );
    std::fs::remove_dir_all(&out)?;
    Ok(())
}
