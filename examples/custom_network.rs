//! Bring your own networks: a policy and a value network of your own (any Burn module), trained
//! by critic's VPG-50 on Pendulum, checkpointed, resumed bit for bit and loaded as a `TrainedPolicy`.
//!
//! `cargo run --release -p critic --example custom_network`

use burn::module::{Module, Param};
use burn::nn::{LayerNorm, LayerNormConfig, Linear, LinearConfig};
use burn::tensor::Tensor;
use burn::tensor::activation::relu;
use critic::nn::PolicyOutput;
use critic::{NetworkShape, PolicyNetwork, TrainConfig, TrainedPolicy, Trainer, ValueNetwork};

/// A ReLU MLP with a LayerNorm after each hidden layer, widths of your choice per layer.
#[derive(Module, Debug)]
pub struct NormedMlp {
    layers: Vec<Linear>,
    norms: Vec<LayerNorm>,
    out: Linear,
}

impl NormedMlp {
    /// `d_in` inputs, the `hidden` widths, `d_out` outputs, on `shape.device`.
    pub fn new(d_in: usize, hidden: &[usize], d_out: usize, shape: &NetworkShape) -> Self {
        let (mut layers, mut norms, mut d) = (Vec::new(), Vec::new(), d_in);
        for &h in hidden {
            layers.push(LinearConfig::new(d, h).init(&shape.device));
            norms.push(LayerNormConfig::new(h).init(&shape.device));
            d = h;
        }
        let out = LinearConfig::new(d, d_out).init(&shape.device);
        Self { layers, norms, out }
    }

    /// `[batch, d_in] -> [batch, d_out]`.
    pub fn forward(&self, mut x: Tensor<2>) -> Tensor<2> {
        for (layer, norm) in self.layers.iter().zip(&self.norms) {
            x = relu(norm.forward(layer.forward(x)));
        }
        self.out.forward(x)
    }
}

/// A Gaussian (Box actions) or categorical (Discrete) policy on a [`NormedMlp`].
#[derive(Module, Debug)]
pub struct MyActor {
    net: NormedMlp,
    /// State-independent log standard deviation (Box actions only).
    log_std: Option<Param<Tensor<1>>>,
}

impl MyActor {
    /// A policy for the envs' `shape`: widths 96 then 48.
    pub fn new(shape: &NetworkShape) -> Self {
        let n = shape.policy_outputs();
        let gaussian = matches!(shape.action_space, critic::envs::Space::Box(_));
        Self {
            net: NormedMlp::new(shape.obs_dim, &[96, 48], n, shape),
            log_std: gaussian
                .then(|| Param::from_tensor(Tensor::<1>::full([n], -0.5, &shape.device))),
        }
    }
}

impl PolicyNetwork for MyActor {
    fn forward(&self, obs: Tensor<2>) -> PolicyOutput {
        let out = self.net.forward(obs);
        match &self.log_std {
            Some(log_std) => PolicyOutput::Gaussian {
                mean: out,
                log_std: log_std.val(),
            },
            None => PolicyOutput::Categorical { logits: out },
        }
    }
}

/// A value network on a [`NormedMlp`]: widths 128 then 64.
#[derive(Module, Debug)]
pub struct MyCritic {
    net: NormedMlp,
}

impl MyCritic {
    /// A value network for the envs' `shape`.
    pub fn new(shape: &NetworkShape) -> Self {
        Self {
            net: NormedMlp::new(shape.obs_dim, &[128, 64], 1, shape),
        }
    }
}

impl ValueNetwork for MyCritic {
    fn forward(&self, obs: Tensor<2>) -> Tensor<1> {
        let [batch, _] = obs.dims();
        self.net.forward(obs).reshape([batch])
    }
}

/// Both networks for `shape`: what `TrainerBuilder::networks` and `TrainedPolicy::load_with` take.
pub fn my_networks(shape: &NetworkShape) -> (MyActor, MyCritic) {
    (MyActor::new(shape), MyCritic::new(shape))
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut config = TrainConfig::preset("vpg", "Pendulum-v1")?;
    config.total_steps = 40 * config.batch_size() as u64;
    config.eval_every = 0;
    let builder = || Trainer::builder(config.clone()).networks(my_networks);

    let mut trainer = builder().build()?;
    for _ in 0..20 {
        trainer.iteration()?;
    }
    let dir = tempfile_dir("critic-custom-network")?;
    trainer.save_checkpoint(&dir)?;
    let next = trainer.iteration()?;

    // A new trainer with the same parts, restored from the checkpoint, goes on exactly.
    let mut resumed = builder().build()?;
    resumed.restore(&dir)?;
    let again = resumed.iteration()?;
    assert_eq!(
        next.update, again.update,
        "the resumed trainer computes the same update"
    );
    trainer.train(|s| {
        if s.iteration % 10 == 0 {
            println!(
                "iteration {}: recent return {:?}",
                s.iteration, s.episode_return
            );
        }
    })?;

    // The checkpoint as a policy, acting on raw observations.
    let policy: TrainedPolicy<MyActor, MyCritic> =
        TrainedPolicy::load_with(&dir, &burn::tensor::Device::flex(), my_networks)?;
    let mut env = critic::envs::make("Pendulum-v1")?;
    let obs = env.reset(Some(0))?.obs;
    let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(0);
    let action = policy.act(&obs, critic::ActMode::Deterministic, &mut rng)?;
    println!("the checkpoint's policy acts {action:?} on {obs:.3?}");
    std::fs::remove_dir_all(&dir)?;
    Ok(())
}

/// A fresh folder in the system's temp folder.
fn tempfile_dir(name: &str) -> std::io::Result<std::path::PathBuf> {
    let dir = std::env::temp_dir().join(format!("{name}-{}", std::process::id()));
    if dir.exists() {
        std::fs::remove_dir_all(&dir)?;
    }
    Ok(dir)
}
