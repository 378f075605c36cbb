//! What the benches share: an agent with the paper's `[64, 64]` tanh networks and a batch of
//! random transitions, on Burn's flex CPU backend with autodiff.

use burn::tensor::Device;
use critic::algo::{Agent, Batch};
use critic::nn::{ActorConfig, CriticConfig};
use critic_envs::{BoxSpace, Space};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// An agent for `obs_dim` observations and `act_dim` actions in `[-1, 1]`, and `batch`
/// transitions: observations, actions and advantages uniform in `[-1, 1]`, returns in
/// `[-10, 10]`; all drawn from `seed`.
pub fn agent_and_batch(batch: usize, obs_dim: usize, act_dim: usize, seed: u64) -> (Agent, Batch) {
    let device = Device::flex().autodiff();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let space = Space::Box(BoxSpace::uniform(-1.0, 1.0, act_dim));
    let actor = ActorConfig::default().init(obs_dim, &space, &mut rng, &device);
    let critic = CriticConfig::default().init(obs_dim, &mut rng, &device);
    let agent = Agent::new(actor, critic, 3e-4, 3e-4, 1e-8, 1.0);
    let mut uniform = |n: usize| {
        (0..n)
            .map(|_| rng.random_range(-1.0f32..1.0))
            .collect::<Vec<_>>()
    };
    let obs = uniform(batch * obs_dim);
    let actions = uniform(batch * act_dim);
    let adv: Vec<f64> = uniform(batch).into_iter().map(f64::from).collect();
    let ret: Vec<f64> = uniform(batch)
        .into_iter()
        .map(|x| 10.0 * x as f64)
        .collect();
    (agent, Batch::new(&obs, &actions, &adv, &ret, &device))
}
