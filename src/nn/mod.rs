//! The policy (actor) and value (critic) networks, and their initialisation; the traits a
//! network of your own implements to be trained ([`PolicyNetwork`], [`ValueNetwork`]).
//!
//! Both are `[64, 64]` tanh MLPs by default, initialised as in the paper's code: orthogonal
//! weights with gain sqrt(2) for hidden layers, 0.01 for the policy's output layer and 1.0 for
//! the value output, zero biases, and a state-independent log-std initialised to -0.5.
//! Initialisation draws from a seeded ChaCha RNG on the CPU, so the same seed gives the same
//! networks on every backend.

mod actor;
mod critic;
pub(crate) mod distribution;
mod graph;
mod init;
mod mlp;
mod network;

pub use actor::{Actor, ActorConfig, PolicyOutput};
pub use critic::{Critic, CriticConfig};
pub use distribution::{
    categorical_entropy, categorical_log_prob, gaussian_entropy, gaussian_log_prob,
};
pub use graph::release_graph;
pub use init::orthogonal;
pub(crate) use init::{ACTOR_PARAM_IDS, CRITIC_PARAM_IDS, with_sequential_ids};
pub use mlp::Mlp;
pub use network::{NetworkShape, PolicyNetwork, ValueNetwork};
