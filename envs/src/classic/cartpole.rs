//! `CartPole-v1`: Gymnasium's `CartPoleEnv` (Barto, Sutton and Anderson's cart-pole).

use rand::RngExt;

use super::{
    Episode, check_state_len, discrete_action, load_classic, save_classic, to_f32_precision,
};
use crate::render::Canvas;
use crate::{Action, BoxSpace, Env, EnvError, EnvState, Frame, Info, Reset, Space, Step};

const GRAVITY: f64 = 9.8;
const MASS_CART: f64 = 1.0;
const MASS_POLE: f64 = 0.1;
/// Half the pole's length.
const LENGTH: f64 = 0.5;
const FORCE_MAG: f64 = 10.0;
/// Seconds between state updates.
const TAU: f64 = 0.02;
const X_THRESHOLD: f64 = 2.4;

/// Termination angle, 12 degrees: `12 * 2 * pi / 360` as Gymnasium computes it.
fn theta_threshold() -> f64 {
    12.0 * 2.0 * std::f64::consts::PI / 360.0
}

/// Size of [`Env::render`]'s pictures: Gymnasium's 600x400 at half scale.
pub const CARTPOLE_RENDER_SIZE: (u32, u32) = (300, 200);
/// Colour of the pole in [`Env::render`]'s pictures (Gymnasium's).
pub const CARTPOLE_POLE_COLOR: [u8; 3] = [202, 152, 101];

/// Gymnasium's `CartPoleEnv.render` picture at half scale: white background, a black track
/// line, the black cart at `x`, the pole tilted by `theta` (to the right for `theta > 0`) and
/// its blue-grey axle.
fn draw(state: &[f64; 4]) -> Frame {
    // Gymnasium's geometry in its 600x400 pixels, scaled to the picture.
    let (width, height) = CARTPOLE_RENDER_SIZE;
    let k = width as f64 / 600.0;
    let scale = 600.0 / (X_THRESHOLD * 2.0) * k;
    let pole_width = 10.0 * k;
    let pole_len = scale * (2.0 * LENGTH);
    let (cart_width, cart_height) = (50.0 * k, 30.0 * k);
    let axle_offset = cart_height / 4.0;
    let cart_x = state[0] * scale + width as f64 / 2.0;
    let cart_y = 100.0 * k;

    let black = [0, 0, 0];
    let mut canvas = Canvas::new(width, height, [255, 255, 255]);
    canvas.fill_rect(
        cart_x - cart_width / 2.0,
        cart_x + cart_width / 2.0,
        cart_y - cart_height / 2.0,
        cart_y + cart_height / 2.0,
        black,
    );
    // The pole stands along +y; pygame's `rotate_rad(-theta)` tilts it right for theta > 0.
    canvas.fill_rotated_rect(
        (
            -pole_width / 2.0,
            pole_width / 2.0,
            -pole_width / 2.0,
            pole_len - pole_width / 2.0,
        ),
        -state[2],
        (cart_x, cart_y + axle_offset),
        CARTPOLE_POLE_COLOR,
    );
    canvas.fill_circle(
        (cart_x, cart_y + axle_offset),
        pole_width / 2.0,
        [129, 132, 203],
    );
    canvas.hline(cart_y, black);
    canvas.into_frame()
}

/// A pole hinged on a cart that is pushed left or right: Gymnasium's `CartPole-v1`.
///
/// - Observation `[x, x_dot, theta, theta_dot]` (`f32` precision), in
///   `Box(-high, high)` with `high = [4.8, inf, 0.41887903, inf]` (float32).
/// - Action `Discrete(2)`: 0 pushes the cart left with force 10, 1 pushes it right.
/// - Reward 1 for every step, the terminating one included.
/// - Terminates when `|x| > 2.4` or `|theta| > 12°`; stepping after that returns
///   [`EnvError::NeedsReset`] (Gymnasium warns and returns reward 0).
/// - Initial state uniform in `[-0.05, 0.05)^4`; explicit Euler integration with `tau = 0.02`.
/// - [`Env::render`] draws Gymnasium's picture at half its size ([`CARTPOLE_RENDER_SIZE`]).
#[derive(Clone, Debug)]
pub struct CartPole {
    state: [f64; 4],
    episode: Episode,
    observation_space: Space,
    action_space: Space,
}

impl CartPole {
    /// A new env; call [`Env::reset`] before stepping it.
    pub fn new() -> Self {
        let high = [
            X_THRESHOLD * 2.0,
            f64::INFINITY,
            theta_threshold() * 2.0,
            f64::INFINITY,
        ]
        .map(to_f32_precision)
        .to_vec();
        let low = high.iter().map(|h| -h).collect();
        Self {
            state: [0.0; 4],
            episode: Episode::new(),
            observation_space: Space::Box(BoxSpace::new(low, high)),
            action_space: Space::Discrete(2),
        }
    }

    /// The state `[x, x_dot, theta, theta_dot]`, Gymnasium's `env.unwrapped.state` (zeros before
    /// the first reset).
    pub fn state(&self) -> Vec<f64> {
        self.state.to_vec()
    }

    /// Sets the state `[x, x_dot, theta, theta_dot]` and lets the env step from it (no reset
    /// needed). Does not touch the RNG.
    ///
    /// # Panics
    /// If `state` does not hold 4 values.
    pub fn set_state(&mut self, state: &[f64]) {
        check_state_len(self.id(), state, 4);
        self.state.copy_from_slice(state);
        self.episode.resume();
    }

    /// The observation of the current state: the state at `f32` precision.
    pub fn observation(&self) -> Vec<f64> {
        self.state.iter().map(|x| to_f32_precision(*x)).collect()
    }
}

impl Default for CartPole {
    fn default() -> Self {
        Self::new()
    }
}

impl Env for CartPole {
    fn id(&self) -> &str {
        "CartPole-v1"
    }

    fn observation_space(&self) -> &Space {
        &self.observation_space
    }

    fn action_space(&self) -> &Space {
        &self.action_space
    }

    fn reset(&mut self, seed: Option<u64>) -> Result<Reset, EnvError> {
        let rng = self.episode.reset(seed);
        self.state = std::array::from_fn(|_| rng.random_range(-0.05..0.05));
        Ok(Reset {
            obs: self.observation(),
            info: Info::default(),
        })
    }

    fn step(&mut self, action: &Action) -> Result<Step, EnvError> {
        let action = discrete_action(self.id(), action, 2)?;
        self.episode.check_can_step(self.id())?;

        let total_mass = MASS_POLE + MASS_CART;
        let polemass_length = MASS_POLE * LENGTH;
        let [x, x_dot, theta, theta_dot] = self.state;
        let force = if action == 1 { FORCE_MAG } else { -FORCE_MAG };
        let costheta = theta.cos();
        let sintheta = theta.sin();
        let temp = (force + polemass_length * (theta_dot * theta_dot) * sintheta) / total_mass;
        let thetaacc = (GRAVITY * sintheta - costheta * temp)
            / (LENGTH * (4.0 / 3.0 - MASS_POLE * (costheta * costheta) / total_mass));
        let xacc = temp - polemass_length * thetaacc * costheta / total_mass;

        // Gymnasium's default "euler" kinematics integrator.
        let x = x + TAU * x_dot;
        let x_dot = x_dot + TAU * xacc;
        let theta = theta + TAU * theta_dot;
        let theta_dot = theta_dot + TAU * thetaacc;
        self.state = [x, x_dot, theta, theta_dot];

        let threshold = theta_threshold();
        let terminated = !(-X_THRESHOLD..=X_THRESHOLD).contains(&x)
            || !(-threshold..=threshold).contains(&theta);
        self.episode.record(terminated);
        Ok(Step {
            obs: self.observation(),
            reward: 1.0,
            terminated,
            truncated: false,
            info: Info::default(),
        })
    }

    fn render(&mut self) -> Result<Option<Frame>, EnvError> {
        Ok(Some(draw(&self.state)))
    }

    fn save_state(&self) -> Result<Option<EnvState>, EnvError> {
        save_classic(self.id(), &self.state, None, &self.episode).map(Some)
    }

    fn load_state(&mut self, state: &EnvState) -> Result<(), EnvError> {
        let loaded = load_classic::<4>(self.id(), state, false)?;
        self.state = loaded.state;
        self.episode = loaded.episode;
        Ok(())
    }
}
