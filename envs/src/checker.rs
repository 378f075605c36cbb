//! A sanity check of an [`Env`] implementation, in the spirit of Stable-Baselines3's
//! `env_checker`.

use std::panic::{AssertUnwindSafe, catch_unwind};

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::{Action, BoxSpace, Env, EnvError, Reset, Space, Step};

/// Seed of the resets and of the action sampler of [`check_env`].
const CHECK_SEED: u64 = 12345;
/// Steps of the determinism check.
const DETERMINISM_STEPS: usize = 50;
/// Steps of the random-action run: enough for MountainCarContinuous-v0 and Acrobot-v1 to reach
/// their time limits.
const RANDOM_STEPS: usize = 1000;

/// Checks that `env` behaves as critic's learners expect, and returns an
/// [`EnvError::Other`] describing the first check that fails:
///
/// 1. The spaces are well-formed: Box bounds as long as the shape says, not NaN, `low <= high`;
///    Discrete with at least one choice.
/// 2. `reset(Some(seed))` gives an observation of the right length, finite and inside the
///    observation space.
/// 3. The same seed gives the same first observation twice, and the same actions after it give
///    the same trajectory (observations, rewards and flags, exactly).
/// 4. A thousand steps with valid actions sampled from the action space (by a seeded RNG)
///    give finite observations inside the observation space and finite rewards; when an episode
///    ends the checker resets with `None` and goes on. An episode must end by the env's
///    `max_episode_steps()`, if it has one.
/// 5. Clearly invalid actions (a Discrete index out of range, a Box action of the wrong length,
///    the wrong [`Action`] variant) return an error, not a panic.
///
/// A panic inside the env fails the check (the panic message still goes to the panic hook,
/// usually stderr). The env is left mid-episode; reset it before using it.
pub fn check_env(env: &mut dyn Env) -> Result<(), EnvError> {
    let id = env.id().to_string();
    let fail = |message: String| EnvError::Other {
        env: id.clone(),
        message,
    };

    check_space(env.observation_space(), "observation").map_err(&fail)?;
    check_space(env.action_space(), "action").map_err(&fail)?;
    let obs_space = env.observation_space().clone();
    let act_space = env.action_space().clone();

    // Reset gives an observation inside the space; the same seed gives the same one.
    let first = reset(env, Some(CHECK_SEED), &fail)?;
    check_obs(&obs_space, &first.obs, "reset(Some(seed))").map_err(&fail)?;
    let again = reset(env, Some(CHECK_SEED), &fail)?;
    if again.obs != first.obs {
        return Err(fail(format!(
            "reset with the same seed gave different observations: {:?}, then {:?}",
            first.obs, again.obs
        )));
    }

    // The same seed and actions give the same trajectory.
    let mut rng = ChaCha8Rng::seed_from_u64(CHECK_SEED);
    let actions: Vec<Action> = (0..DETERMINISM_STEPS)
        .map(|_| sample(&act_space, &mut rng))
        .collect();
    let run = |env: &mut dyn Env| -> Result<(Vec<f64>, Vec<Step>), EnvError> {
        let obs = reset(env, Some(CHECK_SEED), &fail)?.obs;
        let mut steps = Vec::new();
        for (t, action) in actions.iter().enumerate() {
            let step = step(
                env,
                action,
                &format!("step {t} after reset(Some(seed))"),
                &fail,
            )?;
            let done = step.done();
            steps.push(step);
            if done {
                break;
            }
        }
        Ok((obs, steps))
    };
    let (obs_a, steps_a) = run(env)?;
    let (obs_b, steps_b) = run(env)?;
    if obs_a != obs_b {
        return Err(fail(
            "reset with the same seed gave different observations".into(),
        ));
    }
    for (t, (a, b)) in steps_a.iter().zip(&steps_b).enumerate() {
        if (&a.obs, a.reward, a.terminated, a.truncated)
            != (&b.obs, b.reward, b.terminated, b.truncated)
        {
            return Err(fail(format!(
                "the same seed and actions gave different trajectories at step {t}: \
                 (obs {:?}, reward {}, terminated {}, truncated {}) then \
                 (obs {:?}, reward {}, terminated {}, truncated {})",
                a.obs,
                a.reward,
                a.terminated,
                a.truncated,
                b.obs,
                b.reward,
                b.terminated,
                b.truncated
            )));
        }
    }
    if steps_a.len() != steps_b.len() {
        return Err(fail(format!(
            "the same seed and actions gave episodes of {} and {} steps",
            steps_a.len(),
            steps_b.len()
        )));
    }

    // Random valid actions give finite observations in the space and finite rewards.
    reset(env, Some(CHECK_SEED), &fail)?;
    let limit = env.max_episode_steps();
    let mut length = 0;
    for t in 0..RANDOM_STEPS {
        let action = sample(&act_space, &mut rng);
        let what = format!("step {t} of the random-action run (action {action:?})");
        let step = step(env, &action, &what, &fail)?;
        check_obs(&obs_space, &step.obs, &what).map_err(&fail)?;
        if !step.reward.is_finite() {
            return Err(fail(format!(
                "{what} returned the non-finite reward {}",
                step.reward
            )));
        }
        length += 1;
        if step.done() {
            let reset = reset(env, None, &fail)?;
            check_obs(&obs_space, &reset.obs, "reset(None) after an episode ended")
                .map_err(&fail)?;
            length = 0;
        } else if limit.is_some_and(|max| length >= max) {
            return Err(fail(format!(
                "an episode ran {length} steps without ending, but max_episode_steps() is {}",
                limit.unwrap_or_default()
            )));
        }
    }

    // Invalid actions give an error, not a panic.
    let invalid = match &act_space {
        Space::Discrete(n) => vec![
            Action::Discrete(*n),
            Action::Discrete(usize::MAX),
            Action::Box(vec![0.0]),
        ],
        Space::Box(b) => {
            let dim = b.flat_dim();
            let mut v = vec![Action::Box(vec![0.0; dim + 1]), Action::Discrete(0)];
            if dim > 0 {
                v.push(Action::Box(vec![0.0; dim - 1]));
            }
            v
        }
    };
    for action in &invalid {
        reset(env, Some(CHECK_SEED), &fail)?;
        match catch_unwind(AssertUnwindSafe(|| env.step(action))) {
            Ok(Err(_)) => {}
            Ok(Ok(_)) => {
                return Err(fail(format!(
                    "step accepted the invalid action {action:?} for action space {}; it should \
                     return an error (EnvError::InvalidAction)",
                    act_space.describe()
                )));
            }
            Err(panic) => {
                return Err(fail(format!(
                    "step panicked on the invalid action {action:?} ({}); it should return an \
                     error (EnvError::InvalidAction)",
                    panic_message(&*panic)
                )));
            }
        }
    }
    Ok(())
}

/// The text of a panic payload.
fn panic_message(panic: &(dyn std::any::Any + Send)) -> String {
    panic
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| panic.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "non-string panic".into())
}

/// Resets `env`, turning an error or a panic into a failed check.
fn reset(
    env: &mut dyn Env,
    seed: Option<u64>,
    fail: &impl Fn(String) -> EnvError,
) -> Result<Reset, EnvError> {
    match catch_unwind(AssertUnwindSafe(|| env.reset(seed))) {
        Ok(Ok(reset)) => Ok(reset),
        Ok(Err(e)) => Err(fail(format!("reset({seed:?}) failed: {e}"))),
        Err(panic) => Err(fail(format!(
            "reset({seed:?}) panicked: {}",
            panic_message(&*panic)
        ))),
    }
}

/// Steps `env` with a valid action, turning an error or a panic into a failed check.
fn step(
    env: &mut dyn Env,
    action: &Action,
    what: &str,
    fail: &impl Fn(String) -> EnvError,
) -> Result<Step, EnvError> {
    match catch_unwind(AssertUnwindSafe(|| env.step(action))) {
        Ok(Ok(step)) => Ok(step),
        Ok(Err(e)) => Err(fail(format!("{what} failed on a valid action: {e}"))),
        Err(panic) => Err(fail(format!(
            "{what} panicked on a valid action: {}",
            panic_message(&*panic)
        ))),
    }
}

/// Whether `space` is well-formed; `what` names it in the message.
fn check_space(space: &Space, what: &str) -> Result<(), String> {
    match space {
        Space::Discrete(0) => Err(format!(
            "the {what} space is Discrete(0), which holds nothing"
        )),
        Space::Discrete(_) => Ok(()),
        Space::Box(b) => {
            let dim = b.flat_dim();
            if b.shape.is_empty() {
                return Err(format!("the {what} space is a Box with an empty shape"));
            }
            if b.low.len() != dim || b.high.len() != dim {
                return Err(format!(
                    "the {what} space is a Box of shape {:?} ({dim} values) with {} low and {} \
                     high bounds",
                    b.shape,
                    b.low.len(),
                    b.high.len()
                ));
            }
            for (i, (l, h)) in b.low.iter().zip(&b.high).enumerate() {
                if l.is_nan() || h.is_nan() || l > h {
                    return Err(format!(
                        "the {what} space's bounds of element {i} are [{l}, {h}]"
                    ));
                }
            }
            Ok(())
        }
    }
}

/// Whether `obs` is a finite point of `space`; `what` says where it came from.
fn check_obs(space: &Space, obs: &[f64], what: &str) -> Result<(), String> {
    let dim = space.flat_dim();
    if obs.len() != dim {
        return Err(format!(
            "{what} returned an observation of {} values; the observation space {} has {dim}",
            obs.len(),
            space.describe()
        ));
    }
    if obs.iter().any(|x| !x.is_finite()) {
        return Err(format!("{what} returned a non-finite observation {obs:?}"));
    }
    let inside = match space {
        Space::Box(b) => b.contains(obs),
        Space::Discrete(n) => obs[0] >= 0.0 && obs[0] < *n as f64 && obs[0].fract() == 0.0,
    };
    if !inside {
        return Err(format!(
            "{what} returned the observation {obs:?}, outside the observation space {space:?}"
        ));
    }
    Ok(())
}

/// A random valid action of `space`. Unbounded Box elements are drawn from a unit interval
/// next to their finite bound (or around 0).
fn sample(space: &Space, rng: &mut ChaCha8Rng) -> Action {
    match space {
        Space::Discrete(n) => Action::Discrete(rng.random_range(0..*n)),
        Space::Box(BoxSpace { low, high, .. }) => Action::Box(
            low.iter()
                .zip(high)
                .map(|(&l, &h)| {
                    let (l, h) = match (l.is_finite(), h.is_finite()) {
                        (true, true) => (l, h),
                        (true, false) => (l, l + 1.0),
                        (false, true) => (h - 1.0, h),
                        (false, false) => (-1.0, 1.0),
                    };
                    (l + (h - l) * rng.random::<f64>()).clamp(l, h)
                })
                .collect(),
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Info;

    /// What is wrong with a [`Tiny`] env.
    #[derive(Clone, Copy, Debug, PartialEq)]
    enum Flaw {
        None,
        ObsOutOfBounds,
        NonDeterministicReset,
        PanicsOnInvalidAction,
        NanReward,
        BadSpace,
        OverrunsItsLimit,
    }

    /// A random walk on `[-1, 1]`, ending at either edge; `flaw` breaks it in one way.
    struct Tiny {
        flaw: Flaw,
        x: f64,
        resets: u64,
        steps: usize,
        obs_space: Space,
        act_space: Space,
    }

    impl Tiny {
        fn new(flaw: Flaw) -> Self {
            let obs_space = if flaw == Flaw::BadSpace {
                Space::Box(BoxSpace {
                    low: vec![1.0],
                    high: vec![-1.0],
                    shape: vec![1],
                })
            } else {
                Space::Box(BoxSpace::uniform(-1.0, 1.0, 1))
            };
            Self {
                flaw,
                x: 0.0,
                resets: 0,
                steps: 0,
                obs_space,
                act_space: Space::Discrete(2),
            }
        }
    }

    impl Env for Tiny {
        fn id(&self) -> &str {
            "Tiny-v0"
        }
        fn observation_space(&self) -> &Space {
            &self.obs_space
        }
        fn action_space(&self) -> &Space {
            &self.act_space
        }
        fn reset(&mut self, seed: Option<u64>) -> Result<Reset, EnvError> {
            self.resets += 1;
            self.steps = 0;
            self.x = match (self.flaw, seed) {
                (Flaw::NonDeterministicReset, _) => (self.resets % 7) as f64 * 0.1,
                (_, Some(s)) => (s % 5) as f64 * 0.1,
                (_, None) => 0.0,
            };
            Ok(Reset {
                obs: vec![self.x],
                info: Info::default(),
            })
        }
        fn step(&mut self, action: &Action) -> Result<Step, EnvError> {
            let a = match action {
                Action::Discrete(a) if *a < 2 => *a,
                _ if self.flaw == Flaw::PanicsOnInvalidAction => panic!("bad action {action:?}"),
                _ => {
                    return Err(EnvError::InvalidAction {
                        env: self.id().into(),
                        reason: format!("{action:?}"),
                    });
                }
            };
            self.steps += 1;
            let delta = if self.flaw == Flaw::OverrunsItsLimit {
                0.0
            } else {
                0.25
            };
            self.x += if a == 1 { delta } else { -delta };
            let terminated = self.x.abs() >= 1.0;
            let obs = if self.flaw == Flaw::ObsOutOfBounds {
                vec![self.x * 3.0]
            } else {
                vec![self.x]
            };
            let reward = if self.flaw == Flaw::NanReward {
                f64::NAN
            } else {
                1.0
            };
            Ok(Step {
                obs,
                reward,
                terminated,
                truncated: self.steps >= 100,
                info: Info::default(),
            })
        }
        fn max_episode_steps(&self) -> Option<usize> {
            // Truncation comes at step 100, so OverrunsItsLimit claims a limit it does not keep.
            Some(if self.flaw == Flaw::OverrunsItsLimit {
                10
            } else {
                100
            })
        }
    }

    #[test]
    fn check_env_accepts_a_sound_env_and_rejects_broken_ones() {
        check_env(&mut Tiny::new(Flaw::None)).expect("the sound env passes");
        for flaw in [
            Flaw::ObsOutOfBounds,
            Flaw::NonDeterministicReset,
            Flaw::PanicsOnInvalidAction,
            Flaw::NanReward,
            Flaw::BadSpace,
            Flaw::OverrunsItsLimit,
        ] {
            match check_env(&mut Tiny::new(flaw)) {
                Err(EnvError::Other { env, message }) => {
                    assert_eq!(env, "Tiny-v0");
                    assert!(!message.is_empty());
                }
                other => panic!("{flaw:?}: expected a failed check, got {other:?}"),
            }
        }
    }
}
