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

use crate::{EnvError, EnvState};

/// The error for a saved wrapper state that does not fit.
fn bad_state(id: &str, wrapper: &str, what: &str) -> EnvError {
    EnvError::Other {
        env: id.to_string(),
        message: format!("cannot load the saved {wrapper} state: {what}"),
    }
}

/// The field `name` of a saved wrapper state, which must be an object.
fn field<'a>(
    id: &str,
    wrapper: &str,
    state: &'a EnvState,
    name: &str,
) -> Result<&'a EnvState, EnvError> {
    let object = state
        .as_object()
        .ok_or_else(|| bad_state(id, wrapper, &format!("expected a JSON object, got {state}")))?;
    object
        .get(name)
        .ok_or_else(|| bad_state(id, wrapper, &format!("the field `{name}` is missing")))
}

/// The field `name` of a saved wrapper state as a count.
fn count_field(id: &str, wrapper: &str, state: &EnvState, name: &str) -> Result<usize, EnvError> {
    let value = field(id, wrapper, state, name)?;
    value
        .as_u64()
        .and_then(|n| usize::try_from(n).ok())
        .ok_or_else(|| {
            bad_state(
                id,
                wrapper,
                &format!("`{name}` must be a non-negative integer, got {value}"),
            )
        })
}
