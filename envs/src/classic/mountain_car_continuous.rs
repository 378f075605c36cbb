//! `MountainCarContinuous-v0`: Gymnasium's `Continuous_MountainCarEnv`.

use rand::RngExt;

use super::{Episode, box_action, check_state_len, load_classic, save_classic, to_f32_precision};
use crate::{Action, BoxSpace, Env, EnvError, EnvState, Info, Reset, Space, Step};

const MIN_ACTION: f64 = -1.0;
const MAX_ACTION: f64 = 1.0;
const MIN_POSITION: f64 = -1.2;
const MAX_POSITION: f64 = 0.6;
const MAX_SPEED: f64 = 0.07;
const GOAL_POSITION: f64 = 0.45;
const GOAL_VELOCITY: f64 = 0.0;
const POWER: f64 = 0.0015;

/// An underpowered car in a valley that must rock itself up to the flag on the right hill:
/// Gymnasium's `MountainCarContinuous-v0` (default `goal_velocity = 0`).
///
/// - Observation `[position, velocity]`, in `Box([-1.2, -0.07], [0.6, 0.07])` (float32).
/// - Action `Box([-1], [1])`: the force, clipped into the bounds inside the env.
/// - Reward `-0.1 a^2` on the *unclipped* action `a` (as in Gymnasium), plus 100 on the step
///   that reaches the goal.
/// - Terminates when `position >= 0.45` and `velocity >= 0`; stepping after that returns
///   [`EnvError::NeedsReset`].
/// - Initial state: position uniform in `[-0.6, -0.4)`, velocity 0.
///
/// Precision: Gymnasium stores the state as `float32` after each step, so this env rounds it to
/// `f32` precision after each step too, and, as numpy does with a `float32` position, rounds
/// `3 * position` to `f32` before taking its cosine. Everything else is computed in `f64` (the
/// termination test on the values before rounding, as in Gymnasium). The state drawn by `reset`
/// (and one given to `set_state`) is used as is, like Gymnasium's `float64` initial state; its
/// observation is rounded. What is not reproduced: numpy also does some of the velocity and
/// position additions in `float32`, depending on the action's dtype and on whether it was
/// clipped, and compares a `float32` position with the goal in `float32`; these differ by about
/// one `f32` ulp a step (a few 1e-7 over hundreds of steps in the fixtures).
#[derive(Clone, Debug)]
pub struct MountainCarContinuous {
    state: [f64; 2],
    /// Whether Gymnasium would hold the state as float32 (after a step) rather than float64
    /// (after reset).
    state_is_f32: bool,
    episode: Episode,
    observation_space: Space,
    action_space: Space,
}

impl MountainCarContinuous {
    /// A new env; call [`Env::reset`] before stepping it.
    pub fn new() -> Self {
        let low = [MIN_POSITION, -MAX_SPEED].map(to_f32_precision).to_vec();
        let high = [MAX_POSITION, MAX_SPEED].map(to_f32_precision).to_vec();
        Self {
            state: [0.0; 2],
            state_is_f32: false,
            episode: Episode::new(),
            observation_space: Space::Box(BoxSpace::new(low, high)),
            action_space: Space::Box(BoxSpace::uniform(MIN_ACTION, MAX_ACTION, 1)),
        }
    }

    /// The state `[position, velocity]`, Gymnasium's `env.unwrapped.state` (zeros before the
    /// first reset).
    pub fn state(&self) -> Vec<f64> {
        self.state.to_vec()
    }

    /// Sets the state `[position, velocity]` (kept as given, not rounded) and lets the env step
    /// from it (no reset needed). Does not touch the RNG.
    ///
    /// # Panics
    /// If `state` does not hold 2 values.
    pub fn set_state(&mut self, state: &[f64]) {
        check_state_len(self.id(), state, 2);
        self.state.copy_from_slice(state);
        self.state_is_f32 = false;
        self.episode.resume();
    }

    /// The observation of the current state: the state at `f32` precision.
    pub fn observation(&self) -> Vec<f64> {
        self.state.iter().map(|x| to_f32_precision(*x)).collect()
    }
}

impl Default for MountainCarContinuous {
    fn default() -> Self {
        Self::new()
    }
}

impl Env for MountainCarContinuous {
    fn id(&self) -> &str {
        "MountainCarContinuous-v0"
    }

    fn observation_space(&self) -> &Space {
        &self.observation_space
    }

    fn action_space(&self) -> &Space {
        &self.action_space
    }

    fn reset(&mut self, seed: Option<u64>) -> Result<Reset, EnvError> {
        let rng = self.episode.reset(seed);
        self.state = [rng.random_range(-0.6..-0.4), 0.0];
        self.state_is_f32 = false;
        Ok(Reset {
            obs: self.observation(),
            info: Info::default(),
        })
    }

    fn step(&mut self, action: &Action) -> Result<Step, EnvError> {
        let a = box_action(self.id(), action, 1)?[0];
        self.episode.check_can_step(self.id())?;

        let [mut position, mut velocity] = self.state;
        let force = a.clamp(MIN_ACTION, MAX_ACTION);
        // Once Gymnasium's state is float32 (after the first step), numpy computes `3 * position`
        // in float32; the cosine itself is taken in f64.
        let mut angle = 3.0 * position;
        if self.state_is_f32 {
            angle = to_f32_precision(angle);
        }
        velocity += force * POWER - 0.0025 * angle.cos();
        velocity = velocity.clamp(-MAX_SPEED, MAX_SPEED);
        position += velocity;
        position = position.clamp(MIN_POSITION, MAX_POSITION);
        if position == MIN_POSITION && velocity < 0.0 {
            velocity = 0.0;
        }

        let terminated = position >= GOAL_POSITION && velocity >= GOAL_VELOCITY;
        let reward = (if terminated { 100.0 } else { 0.0 }) - a * a * 0.1;
        self.state = [position, velocity].map(to_f32_precision);
        self.state_is_f32 = true;
        self.episode.record(terminated);
        Ok(Step {
            obs: self.state.to_vec(),
            reward,
            terminated,
            truncated: false,
            info: Info::default(),
        })
    }

    fn save_state(&self) -> Result<Option<EnvState>, EnvError> {
        save_classic(
            self.id(),
            &self.state,
            Some(self.state_is_f32),
            &self.episode,
        )
        .map(Some)
    }

    fn load_state(&mut self, state: &EnvState) -> Result<(), EnvError> {
        let loaded = load_classic::<2>(self.id(), state, true)?;
        self.state = loaded.state;
        self.state_is_f32 = loaded.state_is_f32.unwrap_or(false);
        self.episode = loaded.episode;
        Ok(())
    }
}
