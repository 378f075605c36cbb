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
//! use critic::envs::make_vec;
//!
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let config = TrainConfig {
//!     env: "Pendulum-v1".into(),
//!     algo: Algo::Vpg(Vpg { value_steps: 50 }),
//!     total_steps: 200_000,
//!     ..TrainConfig::preset("vpg", "Pendulum-v1")?
//! };
//! let envs = make_vec(&config.env, config.num_envs)?; // or VecEnv::new(your envs), no wrappers
//! let eval = critic::envs::make(&config.env)?; // a Box<dyn Env>; evaluation clips actions itself
//! let mut trainer = Trainer::new(config, envs, burn::tensor::Device::flex())?.with_eval_env(eval);
//! trainer.train(|stats| println!("{} steps: {:?}", stats.env_steps, stats.episode_return))?;
//! // A complete, self-contained checkpoint; `Trainer::restore` continues from it exactly.
//! trainer.save_checkpoint(std::path::Path::new("my-checkpoint"))?;
//! # Ok(())
//! # }
//! ```
//!
//! [`run()`] does what the `critic` command does (a run folder with `progress.csv`, crash-safe
//! checkpoints, `status.json` and a learning curve), and [`resume()`] continues such a run folder
//! from its latest checkpoint, bit for bit, as `critic --resume` does.
#![warn(missing_docs)]

pub mod algo;
pub mod alloc;
pub mod buffer;
pub mod checkpoint;
pub mod checksums;
pub mod config;
mod crc32c;
pub mod device;
pub mod error;
pub mod eval;
#[doc(hidden)]
pub mod fault;
pub mod logger;
pub mod memory;
pub mod nn;
pub mod plot;
pub mod policy;
pub mod presets;
pub mod results;
pub mod reward_norm;
pub mod run;
pub mod sweep;
pub mod tensor;
pub mod trainer;

pub use burn;
pub use critic_envs as envs;

pub use algo::{Algo, Ppo, Vpg};
pub use config::{ConfigError, TrainConfig};
pub use error::TrainError;
pub use policy::{ActMode, Policy};
pub use run::{RunSummary, resume, run};
pub use trainer::{IterationStats, RestoreReport, Trainer};
