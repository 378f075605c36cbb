//! Wrappers that add behaviour to an [`Env`](crate::Env), as Gymnasium's wrappers do.
//!
//! Observation normalisation is not a per-env wrapper here: the paper keeps one running mean and
//! variance over the whole vector of envs, so it lives in [`crate::ObsNormalizer`] and is applied
//! to the vector's batches.

mod clip_action;
mod record_episode_statistics;
mod time_limit;

pub use clip_action::ClipAction;
pub use record_episode_statistics::RecordEpisodeStatistics;
pub use time_limit::TimeLimit;
