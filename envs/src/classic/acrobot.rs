//! `Acrobot-v1`: Gymnasium's `AcrobotEnv`, with the "book" dynamics (Sutton and Barto).

use std::f64::consts::PI;

use rand::RngExt;

use super::{
    Episode, check_state_len, discrete_action, load_classic, save_classic, to_f32_precision,
};
use crate::{Action, BoxSpace, Env, EnvError, EnvState, Info, Reset, Space, Step};

const DT: f64 = 0.2;
const LINK_LENGTH_1: f64 = 1.0;
const LINK_MASS_1: f64 = 1.0;
const LINK_MASS_2: f64 = 1.0;
const LINK_COM_POS_1: f64 = 0.5;
const LINK_COM_POS_2: f64 = 0.5;
const LINK_MOI: f64 = 1.0;
const MAX_VEL_1: f64 = 4.0 * PI;
const MAX_VEL_2: f64 = 9.0 * PI;
const AVAIL_TORQUE: [f64; 3] = [-1.0, 0.0, 1.0];

/// Wraps `x` into `[m, M]` by adding or subtracting `M - m`, as Gymnasium's `wrap`.
fn wrap(mut x: f64, m: f64, big_m: f64) -> f64 {
    let diff = big_m - m;
    while x > big_m {
        x -= diff;
    }
    while x < m {
        x += diff;
    }
    x
}

/// `min(max(x, m), M)`, as Gymnasium's `bound`.
fn bound(x: f64, m: f64, big_m: f64) -> f64 {
    x.max(m).min(big_m)
}

/// Time derivative of `[theta1, theta2, dtheta1, dtheta2]` under torque `a` ("book" dynamics),
/// in Gymnasium's order of operations.
fn dsdt(s: [f64; 4], a: f64) -> [f64; 4] {
    let (m1, m2) = (LINK_MASS_1, LINK_MASS_2);
    let l1 = LINK_LENGTH_1;
    let (lc1, lc2) = (LINK_COM_POS_1, LINK_COM_POS_2);
    let (i1, i2) = (LINK_MOI, LINK_MOI);
    let g = 9.8;
    let [theta1, theta2, dtheta1, dtheta2] = s;
    let d1 =
        m1 * (lc1 * lc1) + m2 * (l1 * l1 + lc2 * lc2 + 2.0 * l1 * lc2 * theta2.cos()) + i1 + i2;
    let d2 = m2 * (lc2 * lc2 + l1 * lc2 * theta2.cos()) + i2;
    let phi2 = m2 * lc2 * g * (theta1 + theta2 - PI / 2.0).cos();
    let phi1 = -m2 * l1 * lc2 * (dtheta2 * dtheta2) * theta2.sin()
        - 2.0 * m2 * l1 * lc2 * dtheta2 * dtheta1 * theta2.sin()
        + (m1 * lc1 + m2 * l1) * g * (theta1 - PI / 2.0).cos()
        + phi2;
    let ddtheta2 = (a + d2 / d1 * phi1 - m2 * l1 * lc2 * (dtheta1 * dtheta1) * theta2.sin() - phi2)
        / (m2 * (lc2 * lc2) + i2 - (d2 * d2) / d1);
    let ddtheta1 = -(d2 * ddtheta2 + phi1) / d1;
    [dtheta1, dtheta2, ddtheta1, ddtheta2]
}

/// One classic Runge-Kutta step of length `dt` from `y0`, as Gymnasium's `rk4` over `[0, dt]`
/// (the torque, which Gymnasium appends to the state with derivative 0, stays constant).
fn rk4(y0: [f64; 4], a: f64, dt: f64) -> [f64; 4] {
    let dt2 = dt / 2.0;
    let axpy = |y: [f64; 4], h: f64, k: [f64; 4]| std::array::from_fn(|i| y[i] + h * k[i]);
    let k1 = dsdt(y0, a);
    let k2 = dsdt(axpy(y0, dt2, k1), a);
    let k3 = dsdt(axpy(y0, dt2, k2), a);
    let k4 = dsdt(axpy(y0, dt, k3), a);
    std::array::from_fn(|i| y0[i] + dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]))
}

/// Two links hanging from a pivot, actuated at the joint between them, to swing the tip above
/// a line: Gymnasium's `Acrobot-v1` ("book" dynamics, no torque noise).
///
/// - Observation `[cos theta1, sin theta1, cos theta2, sin theta2, dtheta1, dtheta2]`
///   (`f32` precision), in `Box(-high, high)` with `high = [1, 1, 1, 1, 4 pi, 9 pi]` (float32).
/// - Action `Discrete(3)`: torque -1, 0 or +1 on the joint between the links.
/// - Reward -1 for every step that does not terminate, 0 for the one that does.
/// - Terminates when `-cos(theta1) - cos(theta2 + theta1) > 1`; stepping after that returns
///   [`EnvError::NeedsReset`].
/// - Each step integrates `dt = 0.2` s with one RK4 step, then wraps the angles into
///   `[-pi, pi]` and bounds the velocities to `±4 pi` and `±9 pi`.
/// - Initial state uniform in `[-0.1, 0.1)^4`, rounded to `f32` precision (Gymnasium casts it to
///   `float32`).
#[derive(Clone, Debug)]
pub struct Acrobot {
    state: [f64; 4],
    episode: Episode,
    observation_space: Space,
    action_space: Space,
}

impl Acrobot {
    /// A new env; call [`Env::reset`] before stepping it.
    pub fn new() -> Self {
        let high = [1.0, 1.0, 1.0, 1.0, MAX_VEL_1, MAX_VEL_2]
            .map(to_f32_precision)
            .to_vec();
        let low = high.iter().map(|h| -h).collect();
        Self {
            state: [0.0; 4],
            episode: Episode::new(),
            observation_space: Space::Box(BoxSpace::new(low, high)),
            action_space: Space::Discrete(3),
        }
    }

    /// The state `[theta1, theta2, dtheta1, dtheta2]`, Gymnasium's `env.unwrapped.state` (zeros
    /// before the first reset).
    pub fn state(&self) -> Vec<f64> {
        self.state.to_vec()
    }

    /// Sets the state `[theta1, theta2, dtheta1, dtheta2]` and lets the env step from it (no
    /// reset needed). Does not touch the RNG.
    ///
    /// # Panics
    /// If `state` does not hold 4 values.
    pub fn set_state(&mut self, state: &[f64]) {
        check_state_len(self.id(), state, 4);
        self.state.copy_from_slice(state);
        self.episode.resume();
    }

    /// The observation of the current state, at `f32` precision.
    pub fn observation(&self) -> Vec<f64> {
        let [theta1, theta2, dtheta1, dtheta2] = self.state;
        [
            theta1.cos(),
            theta1.sin(),
            theta2.cos(),
            theta2.sin(),
            dtheta1,
            dtheta2,
        ]
        .map(to_f32_precision)
        .to_vec()
    }

    fn terminal(&self) -> bool {
        let [theta1, theta2, ..] = self.state;
        -theta1.cos() - (theta2 + theta1).cos() > 1.0
    }
}

impl Default for Acrobot {
    fn default() -> Self {
        Self::new()
    }
}

impl Env for Acrobot {
    fn id(&self) -> &str {
        "Acrobot-v1"
    }

    fn observation_space(&self) -> &Space {
        &self.observation_space
    }

    fn action_space(&self) -> &Space {
        &self.action_space
    }

    fn reset(&mut self, seed: Option<u64>) -> Result<Reset, EnvError> {
        let rng = self.episode.reset(seed);
        self.state = std::array::from_fn(|_| to_f32_precision(rng.random_range(-0.1..0.1)));
        Ok(Reset {
            obs: self.observation(),
            info: Info::default(),
        })
    }

    fn step(&mut self, action: &Action) -> Result<Step, EnvError> {
        let torque = AVAIL_TORQUE[discrete_action(self.id(), action, 3)?];
        self.episode.check_can_step(self.id())?;

        let ns = rk4(self.state, torque, DT);
        self.state = [
            wrap(ns[0], -PI, PI),
            wrap(ns[1], -PI, PI),
            bound(ns[2], -MAX_VEL_1, MAX_VEL_1),
            bound(ns[3], -MAX_VEL_2, MAX_VEL_2),
        ];
        let terminated = self.terminal();
        self.episode.record(terminated);
        let reward = if terminated { 0.0 } else { -1.0 };
        Ok(Step {
            obs: self.observation(),
            reward,
            terminated,
            truncated: false,
            info: Info::default(),
        })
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
