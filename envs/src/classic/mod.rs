//! Pure-Rust ports of Gymnasium 1.2.3's classic-control envs.
//!
//! | Type                      | Id                         | Actions        | Time limit (registry) |
//! |---------------------------|----------------------------|----------------|-----------------------|
//! | [`CartPole`]              | `CartPole-v1`              | `Discrete(2)`  | 500                   |
//! | [`Pendulum`]              | `Pendulum-v1`              | `Box([1])`     | 200                   |
//! | [`MountainCarContinuous`] | `MountainCarContinuous-v0` | `Box([1])`     | 999                   |
//! | [`Acrobot`]               | `Acrobot-v1`               | `Discrete(3)`  | 500                   |
//!
//! Conventions shared by the four envs:
//!
//! - **Dynamics, rewards, termination rules, spaces and initial-state distributions** are those
//!   of Gymnasium 1.2.3's `gymnasium/envs/classic_control/`, with the same constants and the same
//!   order of floating-point operations, so that from the same state and actions the trajectories
//!   agree with Gymnasium's to float32 precision (`envs/tests/classic_vs_gymnasium.rs` checks this
//!   against recorded Gymnasium trajectories).
//! - **Precision.** The state is kept and integrated in `f64`, as Gymnasium does (numpy `float64`),
//!   except where Gymnasium itself stores it as `float32`: Acrobot's initial state and
//!   MountainCarContinuous's state after each step are rounded to `f32` precision here too.
//!   Observations are rounded to `f32` precision (then widened back to `f64`), because
//!   Gymnasium returns `float32` observations: a learner sees exactly the values it would see
//!   through Gymnasium. The spaces' bounds are likewise Gymnasium's `float32` bounds, widened.
//! - **Raw envs.** `max_episode_steps()` is `None`; [`crate::make`] wraps each env in
//!   [`crate::wrappers::TimeLimit`] with Gymnasium's registered limit (see
//!   [`crate::NATIVE_ENVS`]). Rewards are Gymnasium's default ones (CartPole without
//!   `sutton_barto_reward`).
//! - **Randomness.** Each env owns a [`rand_chacha::ChaCha8Rng`]. `reset(Some(seed))` re-seeds
//!   it, `reset(None)` continues it, and a first `reset(None)` seeds it with 0, so every run is
//!   deterministic. The initial states are drawn from Gymnasium's distributions, but not with
//!   numpy's generator, so a given seed gives a different initial state than in Gymnasium.
//!   Only `reset` draws random numbers.
//! - **Step order.** `step` before the first `reset` returns [`crate::EnvError::NeedsReset`].
//!   So does a `step` after one that returned `terminated = true`: Gymnasium calls further steps
//!   undefined behaviour (its CartPole warns and returns reward 0; the others keep integrating),
//!   and an error catches the learner bug instead. Truncation is the wrappers' business, so a
//!   raw env may step on past any time limit.
//! - **Actions.** A wrong [`crate::Action`] variant, a Discrete index out of range, a Box action
//!   of the wrong length or with a NaN or infinite value returns
//!   [`crate::EnvError::InvalidAction`]. Finite Box actions outside the bounds are clipped inside
//!   the env as Gymnasium does (MountainCarContinuous's control cost still uses the unclipped
//!   action, as in Gymnasium).
//! - **State access.** Each env has `state()` and `set_state()` with the layout of Gymnasium's
//!   `env.unwrapped.state`, so that a test can start from a state recorded in Gymnasium, and
//!   `observation()`, the observation of the current state.
//! - **Saved states.** [`crate::Env::save_state`] gives the whole state as JSON: the env's id,
//!   the state vector, the episode phase and the RNG (its seed in hex, its stream and its word
//!   position as a decimal string), so that [`crate::Env::load_state`] on a new env continues
//!   the same steps and the same `reset(None)` draws.

mod acrobot;
mod cartpole;
mod mountain_car_continuous;
mod pendulum;

pub use acrobot::Acrobot;
pub use cartpole::{CARTPOLE_POLE_COLOR, CARTPOLE_RENDER_SIZE, CartPole};
pub use mountain_car_continuous::MountainCarContinuous;
pub use pendulum::{PENDULUM_RENDER_SIZE, Pendulum};

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::{Action, EnvError, EnvState};

/// The seed of an env's RNG when its first reset has no seed.
const DEFAULT_SEED: u64 = 0;

/// Rounds `x` to the nearest `f32` (ties to even, as numpy's cast does) and widens it back.
pub(crate) fn to_f32_precision(x: f64) -> f64 {
    x as f32 as f64
}

/// Where an env stands between resets.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub(crate) enum Phase {
    /// Never reset (nor given a state).
    Fresh,
    /// In an episode.
    Running,
    /// The last step terminated the episode.
    Terminated,
}

/// The env's RNG, seeded on first use, and its episode phase.
#[derive(Clone, Debug)]
pub(crate) struct Episode {
    pub(crate) rng: Option<ChaCha8Rng>,
    pub(crate) phase: Phase,
}

impl Episode {
    pub(crate) fn new() -> Self {
        Self {
            rng: None,
            phase: Phase::Fresh,
        }
    }

    /// Starts an episode: re-seeds the RNG with `seed`, or continues it (seeding it with
    /// [`DEFAULT_SEED`] the first time), and returns it for drawing the initial state.
    pub(crate) fn reset(&mut self, seed: Option<u64>) -> &mut ChaCha8Rng {
        self.phase = Phase::Running;
        match seed {
            Some(seed) => self.rng.insert(ChaCha8Rng::seed_from_u64(seed)),
            None => self
                .rng
                .get_or_insert_with(|| ChaCha8Rng::seed_from_u64(DEFAULT_SEED)),
        }
    }

    /// Marks the episode as running (after `set_state`).
    pub(crate) fn resume(&mut self) {
        self.phase = Phase::Running;
    }

    /// Records whether the step just taken terminated the episode.
    pub(crate) fn record(&mut self, terminated: bool) {
        if terminated {
            self.phase = Phase::Terminated;
        }
    }

    /// An error if the env cannot step now.
    pub(crate) fn check_can_step(&self, id: &str) -> Result<(), EnvError> {
        let reason = match self.phase {
            Phase::Running => return Ok(()),
            Phase::Fresh => "before reset",
            Phase::Terminated => "after the episode terminated",
        };
        Err(EnvError::NeedsReset {
            env: id.to_string(),
            reason,
        })
    }
}

/// A ChaCha8 RNG's position, exactly: seed (64 hex digits), stream, and word position (a `u128`,
/// as a decimal string since JSON numbers cannot hold it).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RngState {
    seed: String,
    stream: u64,
    word_pos: String,
}

impl RngState {
    pub(crate) fn save(rng: &ChaCha8Rng) -> Self {
        Self {
            seed: rng.get_seed().iter().map(|b| format!("{b:02x}")).collect(),
            stream: rng.get_stream(),
            word_pos: rng.get_word_pos().to_string(),
        }
    }

    pub(crate) fn load(&self) -> Result<ChaCha8Rng, String> {
        let hex = self.seed.as_bytes();
        if hex.len() != 64 || !hex.iter().all(u8::is_ascii_hexdigit) {
            return Err(format!(
                "rng.seed must be 64 hex digits, got {:?}",
                self.seed
            ));
        }
        let mut seed = [0u8; 32];
        for (i, byte) in seed.iter_mut().enumerate() {
            // Checked above: ASCII hex digits.
            *byte = u8::from_str_radix(&self.seed[2 * i..2 * i + 2], 16)
                .map_err(|e| format!("rng.seed: {e}"))?;
        }
        let word_pos: u128 = self.word_pos.parse().map_err(|e| {
            format!(
                "rng.word_pos must be a decimal integer string, got {:?} ({e})",
                self.word_pos
            )
        })?;
        let mut rng = ChaCha8Rng::from_seed(seed);
        rng.set_stream(self.stream);
        rng.set_word_pos(word_pos);
        Ok(rng)
    }
}

/// The saved state of a classic env, as [`crate::Env::save_state`] writes it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct ClassicState {
    env: String,
    state: Vec<f64>,
    /// MountainCarContinuous's "state is held as float32" flag; absent for the other envs.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    state_is_f32: Option<bool>,
    phase: Phase,
    /// A [`RngState`], or null before the first reset; read separately for a clearer error.
    rng: Option<serde_json::Value>,
}

/// What [`load_classic`] restores.
pub(crate) struct LoadedState<const N: usize> {
    pub(crate) state: [f64; N],
    pub(crate) state_is_f32: Option<bool>,
    pub(crate) episode: Episode,
}

/// The saved state of the classic env `id`: its state vector, the flag `state_is_f32` (only
/// MountainCarContinuous has it) and its episode.
pub(crate) fn save_classic(
    id: &str,
    state: &[f64],
    state_is_f32: Option<bool>,
    episode: &Episode,
) -> Result<EnvState, EnvError> {
    let saved = ClassicState {
        env: id.to_string(),
        state: state.to_vec(),
        state_is_f32,
        phase: episode.phase,
        rng: episode
            .rng
            .as_ref()
            .map(|rng| serde_json::to_value(RngState::save(rng)))
            .transpose()
            .map_err(|e| EnvError::Other {
                env: id.to_string(),
                message: format!("cannot save the RNG state: {e}"),
            })?,
    };
    serde_json::to_value(saved).map_err(|e| EnvError::Other {
        env: id.to_string(),
        message: format!("cannot save the state: {e}"),
    })
}

/// Reads a state from [`save_classic`] for the env `id`, whose state has `N` values and which
/// has the `state_is_f32` flag if `has_f32_flag`.
pub(crate) fn load_classic<const N: usize>(
    id: &str,
    value: &EnvState,
    has_f32_flag: bool,
) -> Result<LoadedState<N>, EnvError> {
    let bad = |message: String| EnvError::Other {
        env: id.to_string(),
        message: format!("cannot load the saved state: {message}"),
    };
    let saved: ClassicState = serde_json::from_value(value.clone()).map_err(|e| {
        bad(format!(
            "{e} (expected {{\"env\", \"state\", \"phase\", \"rng\"}} as save_state writes)"
        ))
    })?;
    if saved.env != id {
        return Err(bad(format!("it is a state of `{}`", saved.env)));
    }
    let state: [f64; N] = saved.state.as_slice().try_into().map_err(|_| {
        bad(format!(
            "the state vector needs {N} values, got {}",
            saved.state.len()
        ))
    })?;
    if saved.state_is_f32.is_some() != has_f32_flag {
        return Err(bad(if has_f32_flag {
            "the field state_is_f32 is missing".into()
        } else {
            "this env has no field state_is_f32".into()
        }));
    }
    let rng = saved
        .rng
        .map(|rng| {
            let rng: RngState = serde_json::from_value(rng).map_err(|e| {
                format!("rng: {e} (expected {{\"seed\", \"stream\", \"word_pos\"}})")
            })?;
            rng.load()
        })
        .transpose()
        .map_err(bad)?;
    Ok(LoadedState {
        state,
        state_is_f32: saved.state_is_f32,
        episode: Episode {
            rng,
            phase: saved.phase,
        },
    })
}

fn invalid(id: &str, reason: String) -> EnvError {
    EnvError::InvalidAction {
        env: id.to_string(),
        reason,
    }
}

/// The index of a Discrete action in `0..n`.
pub(crate) fn discrete_action(id: &str, action: &Action, n: usize) -> Result<usize, EnvError> {
    match action {
        Action::Discrete(a) if *a < n => Ok(*a),
        Action::Discrete(a) => Err(invalid(
            id,
            format!("discrete action {a} is out of range for Discrete({n}) (0..{n})"),
        )),
        Action::Box(v) => Err(invalid(
            id,
            format!(
                "got a Box action with {} values, but the action space is Discrete({n})",
                v.len()
            ),
        )),
    }
}

/// The values of a Box action of `dim` finite values (not yet clipped).
pub(crate) fn box_action<'a>(
    id: &str,
    action: &'a Action,
    dim: usize,
) -> Result<&'a [f64], EnvError> {
    match action {
        Action::Box(v) if v.len() != dim => Err(invalid(
            id,
            format!("expected a Box action of {dim} values, got {}", v.len()),
        )),
        Action::Box(v) => match v.iter().find(|x| !x.is_finite()) {
            Some(x) => Err(invalid(
                id,
                format!("Box action {v:?} holds the non-finite value {x}"),
            )),
            None => Ok(v),
        },
        Action::Discrete(a) => Err(invalid(
            id,
            format!("got Discrete action {a}, but the action space is a Box of {dim} values"),
        )),
    }
}

/// Checks the length of a state given to `set_state`.
///
/// # Panics
/// If `state.len() != expected`.
pub(crate) fn check_state_len(id: &str, state: &[f64], expected: usize) {
    assert_eq!(
        state.len(),
        expected,
        "{id}: set_state needs {expected} values, got {}",
        state.len()
    );
}

#[cfg(test)]
mod tests {
    use std::f64::consts::PI;

    use super::*;
    use crate::Env;

    fn all() -> Vec<Box<dyn Env>> {
        vec![
            Box::new(CartPole::new()),
            Box::new(Pendulum::new()),
            Box::new(MountainCarContinuous::new()),
            Box::new(Acrobot::new()),
        ]
    }

    fn valid_action(env: &dyn Env) -> Action {
        match env.action_space() {
            crate::Space::Discrete(_) => Action::Discrete(0),
            crate::Space::Box(b) => Action::Box(vec![0.0; b.flat_dim()]),
        }
    }

    #[test]
    fn ids_and_raw_envs_have_no_time_limit() {
        let ids: Vec<String> = all().iter().map(|e| e.id().to_string()).collect();
        assert_eq!(
            ids,
            [
                "CartPole-v1",
                "Pendulum-v1",
                "MountainCarContinuous-v0",
                "Acrobot-v1"
            ]
        );
        assert!(all().iter().all(|e| e.max_episode_steps().is_none()));
    }

    #[test]
    fn stepping_before_reset_needs_a_reset() {
        for mut env in all() {
            let action = valid_action(&*env);
            assert!(
                matches!(env.step(&action), Err(EnvError::NeedsReset { .. })),
                "{}",
                env.id()
            );
        }
    }

    #[test]
    fn seeding_is_deterministic_and_none_continues() {
        for mut env in all() {
            let unseeded_first = env.reset(None).unwrap().obs;
            let seeded = env.reset(Some(0)).unwrap().obs;
            assert_eq!(
                unseeded_first,
                seeded,
                "{}: the default seed is 0",
                env.id()
            );
            let next = env.reset(None).unwrap().obs;
            assert_ne!(next, seeded, "{}: reset(None) continues the RNG", env.id());
            assert_eq!(
                env.reset(Some(9)).unwrap().obs,
                env.reset(Some(9)).unwrap().obs,
                "{}",
                env.id()
            );
            assert_ne!(
                env.reset(Some(9)).unwrap().obs,
                env.reset(Some(10)).unwrap().obs,
                "{}",
                env.id()
            );
        }
    }

    #[test]
    fn initial_states_follow_gymnasium_distributions() {
        let (mut c, mut p, mut m, mut a) = (
            CartPole::new(),
            Pendulum::new(),
            MountainCarContinuous::new(),
            Acrobot::new(),
        );
        for seed in 0..200 {
            c.reset(Some(seed)).unwrap();
            assert!(c.state().iter().all(|x| (-0.05..0.05).contains(x)));
            p.reset(Some(seed)).unwrap();
            let [th, thdot] = p.state()[..] else {
                unreachable!()
            };
            assert!((-PI..PI).contains(&th) && (-1.0..1.0).contains(&thdot));
            m.reset(Some(seed)).unwrap();
            assert!((-0.6..-0.4).contains(&m.state()[0]) && m.state()[1] == 0.0);
            a.reset(Some(seed)).unwrap();
            assert!(
                a.state()
                    .iter()
                    .all(|x| (-0.1..=0.1).contains(x) && to_f32_precision(*x) == *x)
            );
        }
    }

    #[test]
    fn invalid_actions_are_errors() {
        for mut env in all() {
            env.reset(Some(0)).unwrap();
            let bad = match env.action_space().clone() {
                crate::Space::Discrete(n) => vec![Action::Discrete(n), Action::Box(vec![0.0])],
                crate::Space::Box(_) => vec![
                    Action::Box(vec![]),
                    Action::Box(vec![0.0, 0.0]),
                    Action::Box(vec![f64::NAN]),
                    Action::Box(vec![f64::INFINITY]),
                    Action::Discrete(0),
                ],
            };
            for action in bad {
                let result = env.step(&action);
                assert!(
                    matches!(result, Err(EnvError::InvalidAction { .. })),
                    "{} {action:?}: {result:?}",
                    env.id()
                );
            }
            // The env still steps after a rejected action.
            let action = valid_action(&*env);
            env.step(&action).unwrap();
        }
    }

    #[test]
    fn stepping_after_termination_needs_a_reset() {
        let mut cartpole = CartPole::new();
        cartpole.reset(Some(0)).unwrap();
        let mut steps = 0;
        while !cartpole.step(&Action::Discrete(1)).unwrap().terminated {
            steps += 1;
            assert!(steps < 100);
        }
        let after = cartpole.step(&Action::Discrete(1));
        assert!(
            matches!(after, Err(EnvError::NeedsReset { .. })),
            "{after:?}"
        );
        cartpole.reset(None).unwrap();
        cartpole.step(&Action::Discrete(1)).unwrap();

        let mut car = MountainCarContinuous::new();
        car.set_state(&[0.449, 0.05]);
        let step = car.step(&Action::Box(vec![1.0])).unwrap();
        assert!(step.terminated);
        assert!((step.reward - (100.0 - 0.1)).abs() < 1e-12);
        assert!(matches!(
            car.step(&Action::Box(vec![1.0])),
            Err(EnvError::NeedsReset { .. })
        ));

        let mut acrobot = Acrobot::new();
        acrobot.set_state(&[PI - 0.01, 0.0, 0.0, 0.0]);
        let step = acrobot.step(&Action::Discrete(1)).unwrap();
        assert!(step.terminated && step.reward == 0.0);
        assert!(matches!(
            acrobot.step(&Action::Discrete(1)),
            Err(EnvError::NeedsReset { .. })
        ));
    }

    #[test]
    fn box_actions_are_clipped_inside_the_env() {
        let mut a = Pendulum::new();
        let mut b = Pendulum::new();
        for env in [&mut a, &mut b] {
            env.set_state(&[0.3, -0.2]);
        }
        let clipped = a.step(&Action::Box(vec![2.0])).unwrap();
        let beyond = b.step(&Action::Box(vec![7.5])).unwrap();
        assert_eq!(clipped, beyond);

        let mut a = MountainCarContinuous::new();
        let mut b = MountainCarContinuous::new();
        for env in [&mut a, &mut b] {
            env.set_state(&[-0.5, 0.01]);
        }
        let clipped = a.step(&Action::Box(vec![1.0])).unwrap();
        let beyond = b.step(&Action::Box(vec![2.0])).unwrap();
        assert_eq!(clipped.obs, beyond.obs);
        // The control cost is on the unclipped action, as in Gymnasium.
        assert!((clipped.reward + 0.1).abs() < 1e-12 && (beyond.reward + 0.4).abs() < 1e-12);
    }

    #[test]
    fn observations_are_at_f32_precision_and_inside_the_space() {
        for mut env in all() {
            let mut obs = env.reset(Some(1)).unwrap().obs;
            for _ in 0..50 {
                assert!(
                    obs.iter().all(|x| to_f32_precision(*x) == *x),
                    "{}: {obs:?}",
                    env.id()
                );
                assert!(
                    env.observation_space().as_box().unwrap().contains(&obs),
                    "{}: {obs:?}",
                    env.id()
                );
                let action = valid_action(&*env);
                let step = env.step(&action).unwrap();
                if step.terminated {
                    break;
                }
                obs = step.obs;
            }
        }
    }
}
