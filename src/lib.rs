//! critic: vanilla policy gradient with a well-trained critic (VPG-K) and PPO, on Burn.
//!
//! "Improving Value Estimation Critically Enhances Vanilla Policy Gradient" (Wang, Zhang, Gao,
//! ICML 2025) shows that VPG matches PPO on MuJoCo once its critic takes 50 to 100 gradient
//! steps per iteration. critic implements both algorithms on one machinery: a rollout buffer
//! with GAE, observation normalisation and global gradient clipping, the paper's
//! hyperparameters as defaults.
//!
//! ```no_run
//! use critic::{Algo, TrainConfig, Trainer, Vpg};
//!
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let config = TrainConfig {
//!     algo: Algo::Vpg(Vpg { value_steps: 50 }),
//!     total_steps: 200_000,
//!     ..TrainConfig::preset("vpg", "Pendulum-v1")?
//! };
//! // Envs by name (and one for evaluation), on config.device (flex, the CPU, by default).
//! let mut trainer = Trainer::new(config)?;
//! trainer.train(|stats| println!("{} steps: {:?}", stats.env_steps, stats.episode_return))?;
//! // A complete, self-contained checkpoint; `Trainer::restore` continues from it exactly.
//! trainer.save_checkpoint(std::path::Path::new("my-checkpoint"))?;
//! # Ok(())
//! # }
//! ```
//!
//! Your own envs ([`envs::register`], or [`TrainerBuilder::envs`]), networks
//! ([`TrainerBuilder::networks`], any Burn module implementing [`PolicyNetwork`] and
//! [`ValueNetwork`]) and update rules ([`TrainerBuilder::update`], an [`UpdateRule`]) get
//! everything critic's own get: see `examples/` and `docs/library.md`.
//!
//! [`run()`] does what the `critic` command does (a run folder with `progress.csv`, crash-safe
//! checkpoints, `status.json`, TensorBoard events, and with the `plots` feature a learning
//! curve), and [`resume()`] continues such a run folder from its latest checkpoint, bit for
//! bit, as `critic --resume` does; [`run_with`] and [`resume_with`] do the same for a trainer
//! of your own making.
//!
//! Cargo features (none by default: pure-Rust envs on the flex CPU backend, no Python, no
//! libmujoco): `gymnasium` (Gymnasium envs through an embedded Python), `mujoco` (native
//! MuJoCo envs, linking libmujoco), `ndarray`, `wgpu`, `vulkan`, `cuda` (other Burn backends),
//! `plots` (figures), `rl` (Burn's RL traits: `critic::burn_rl`).
#![warn(missing_docs)]

// The Rust code of README.md and docs/library.md compiles (as doctests).
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
struct ReadmeDoctests;
#[cfg(doctest)]
#[doc = include_str!("../docs/library.md")]
struct LibraryDocDoctests;

pub mod algo;
#[cfg(feature = "rl")]
pub mod burn_rl;
pub mod config;
pub mod device;
pub mod error;
pub mod eval;
#[doc(hidden)]
pub mod fault;
#[doc(hidden)]
pub mod flex;
pub mod memory;
pub mod nn;
#[cfg(feature = "plots")]
pub mod plot;
pub mod policy;
#[cfg(feature = "plots")]
pub mod results;
pub mod run;
pub mod sweep;
pub mod tensor;
pub mod train;

pub use burn;
pub use critic_envs as envs;

pub use algo::{Algo, PolicyUpdate, Ppo, UpdateRule, Vpg};
pub use config::{ConfigError, TrainConfig};
pub use error::{RunFolderProblem, TrainError};
pub use nn::{NetworkShape, PolicyNetwork, ValueNetwork};
pub use policy::{ActMode, TrainedPolicy};
pub use run::{RunSummary, resume, resume_with, run, run_with};
pub use train::{IterationStats, RestoreReport, Rollout, Trainer, TrainerBuilder};
