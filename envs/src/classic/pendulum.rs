//! `Pendulum-v1`: Gymnasium's `PendulumEnv`, the inverted-pendulum swing-up.

use std::f64::consts::PI;

use rand::RngExt;

use super::{Episode, box_action, check_state_len, load_classic, save_classic, to_f32_precision};
use crate::render::Canvas;
use crate::{Action, BoxSpace, Env, EnvError, EnvState, Frame, Info, Reset, Space, Step};

const MAX_SPEED: f64 = 8.0;
const MAX_TORQUE: f64 = 2.0;
const DT: f64 = 0.05;
const G: f64 = 10.0;
const M: f64 = 1.0;
const L: f64 = 1.0;

/// `((x + pi) mod 2 pi) - pi` with a floored modulo, as numpy's `%` computes it.
fn angle_normalize(x: f64) -> f64 {
    (x + PI).rem_euclid(2.0 * PI) - PI
}

/// Size of [`Env::render`]'s pictures: Gymnasium's 500x500 at half scale.
pub const PENDULUM_RENDER_SIZE: (u32, u32) = (250, 250);

/// Gymnasium's `PendulumEnv.render` picture at half scale, without its torque arrow: white
/// background, the red rod from the centre at angle `theta` (`theta = 0` points up, positive
/// angles turn counter-clockwise), rounded ends and the black axle.
fn draw(theta: f64) -> Frame {
    let (width, height) = PENDULUM_RENDER_SIZE;
    let bound = 2.2;
    let scale = width as f64 / (bound * 2.0);
    let offset = (width / 2) as f64;
    let rod_length = L * scale;
    let rod_width = 0.2 * scale;
    let red = [204, 77, 77];
    let angle = theta + PI / 2.0;

    let mut canvas = Canvas::new(width, height, [255, 255, 255]);
    canvas.fill_rotated_rect(
        (0.0, rod_length, -rod_width / 2.0, rod_width / 2.0),
        angle,
        (offset, offset),
        red,
    );
    canvas.fill_circle((offset, offset), rod_width / 2.0, red);
    let (sin, cos) = angle.sin_cos();
    let rod_end = (rod_length * cos + offset, rod_length * sin + offset);
    canvas.fill_circle(rod_end, rod_width / 2.0, red);
    canvas.fill_circle((offset, offset), 0.05 * scale, [0, 0, 0]);
    canvas.into_frame()
}

/// A pendulum to swing up and hold upright with a bounded torque: Gymnasium's `Pendulum-v1`
/// (default `g = 10`).
///
/// - Observation `[cos theta, sin theta, theta_dot]` (`f32` precision), in
///   `Box([-1, -1, -8], [1, 1, 8])`.
/// - Action `Box([-2], [2])`: the torque, clipped into the bounds inside the env.
/// - Reward `-(angle_normalize(theta)^2 + 0.1 theta_dot^2 + 0.001 u^2)` on the state before the
///   step and the clipped torque `u`. Never terminates (the registry truncates at 200 steps).
/// - Initial state: `theta` uniform in `[-pi, pi)`, `theta_dot` uniform in `[-1, 1)`.
/// - [`Env::render`] draws Gymnasium's picture at half its size ([`PENDULUM_RENDER_SIZE`]),
///   without the torque arrow.
#[derive(Clone, Debug)]
pub struct Pendulum {
    state: [f64; 2],
    episode: Episode,
    observation_space: Space,
    action_space: Space,
}

impl Pendulum {
    /// A new env; call [`Env::reset`] before stepping it.
    pub fn new() -> Self {
        let high = vec![1.0, 1.0, MAX_SPEED];
        let low = high.iter().map(|h| -h).collect();
        Self {
            state: [0.0; 2],
            episode: Episode::new(),
            observation_space: Space::Box(BoxSpace::new(low, high)),
            action_space: Space::Box(BoxSpace::uniform(-MAX_TORQUE, MAX_TORQUE, 1)),
        }
    }

    /// The state `[theta, theta_dot]`, Gymnasium's `env.unwrapped.state` (zeros before the first
    /// reset).
    pub fn state(&self) -> Vec<f64> {
        self.state.to_vec()
    }

    /// Sets the state `[theta, theta_dot]` and lets the env step from it (no reset needed).
    /// Does not touch the RNG.
    ///
    /// # Panics
    /// If `state` does not hold 2 values.
    pub fn set_state(&mut self, state: &[f64]) {
        check_state_len(self.id(), state, 2);
        self.state.copy_from_slice(state);
        self.episode.resume();
    }

    /// The observation of the current state, at `f32` precision.
    pub fn observation(&self) -> Vec<f64> {
        let [theta, theta_dot] = self.state;
        [theta.cos(), theta.sin(), theta_dot]
            .map(to_f32_precision)
            .to_vec()
    }
}

impl Default for Pendulum {
    fn default() -> Self {
        Self::new()
    }
}

impl Env for Pendulum {
    fn id(&self) -> &str {
        "Pendulum-v1"
    }

    fn observation_space(&self) -> &Space {
        &self.observation_space
    }

    fn action_space(&self) -> &Space {
        &self.action_space
    }

    fn reset(&mut self, seed: Option<u64>) -> Result<Reset, EnvError> {
        let rng = self.episode.reset(seed);
        let theta = rng.random_range(-PI..PI);
        let theta_dot = rng.random_range(-1.0..1.0);
        self.state = [theta, theta_dot];
        Ok(Reset {
            obs: self.observation(),
            info: Info::default(),
        })
    }

    fn step(&mut self, action: &Action) -> Result<Step, EnvError> {
        let u = box_action(self.id(), action, 1)?[0].clamp(-MAX_TORQUE, MAX_TORQUE);
        self.episode.check_can_step(self.id())?;

        let [th, thdot] = self.state;
        let costs = angle_normalize(th).powi(2) + 0.1 * (thdot * thdot) + 0.001 * (u * u);
        let newthdot = thdot + (3.0 * G / (2.0 * L) * th.sin() + 3.0 / (M * (L * L)) * u) * DT;
        let newthdot = newthdot.clamp(-MAX_SPEED, MAX_SPEED);
        let newth = th + newthdot * DT;
        self.state = [newth, newthdot];

        Ok(Step {
            obs: self.observation(),
            reward: -costs,
            terminated: false,
            truncated: false,
            info: Info::default(),
        })
    }

    fn render(&mut self) -> Result<Option<Frame>, EnvError> {
        Ok(Some(draw(self.state[0])))
    }

    fn save_state(&self) -> Result<Option<EnvState>, EnvError> {
        save_classic(self.id(), &self.state, None, &self.episode).map(Some)
    }

    fn load_state(&mut self, state: &EnvState) -> Result<(), EnvError> {
        let loaded = load_classic::<2>(self.id(), state, false)?;
        self.state = loaded.state;
        self.episode = loaded.episode;
        Ok(())
    }
}
