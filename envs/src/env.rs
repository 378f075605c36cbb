//! The [`Env`] trait and the data it exchanges.

use std::collections::BTreeMap;

use crate::{EnvError, Space};

/// A saved env state, as JSON (see [`Env::save_state`]). Exact: f64 values round-trip bit for
/// bit (serde_json's `float_roundtrip`), and integers that JSON numbers cannot hold exactly
/// (128-bit RNG positions) are stored as decimal strings.
pub type EnvState = serde_json::Value;

/// An action for one env.
#[derive(Clone, Debug, PartialEq)]
pub enum Action {
    /// A point of a Box action space, flattened.
    Box(Vec<f64>),
    /// An index into a Discrete action space.
    Discrete(usize),
}

/// Return and length of one finished episode, counted on raw rewards.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EpisodeStats {
    /// Sum of the episode's (undiscounted, unnormalised) rewards.
    pub episode_return: f64,
    /// Number of steps in the episode.
    pub length: usize,
}

/// Extra information an env hands back, like Gymnasium's `info` dict.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Info {
    /// Set by [`crate::wrappers::RecordEpisodeStatistics`] on the step that ends an episode.
    pub episode: Option<EpisodeStats>,
    /// Named scalar values the env reports (MuJoCo's `x_position`, say).
    pub values: BTreeMap<String, f64>,
}

/// What [`Env::reset`] returns.
#[derive(Clone, Debug, PartialEq)]
pub struct Reset {
    /// The first observation of the episode.
    pub obs: Vec<f64>,
    /// Extra information.
    pub info: Info,
}

/// What [`Env::step`] returns.
#[derive(Clone, Debug, PartialEq)]
pub struct Step {
    /// The observation after the action.
    pub obs: Vec<f64>,
    /// The reward for the transition.
    pub reward: f64,
    /// The episode reached a terminal state: the next state has value 0.
    pub terminated: bool,
    /// The episode was cut short (a time limit): the next state still has a value.
    pub truncated: bool,
    /// Extra information.
    pub info: Info,
}

impl Step {
    /// Whether the episode is over, for either reason.
    pub fn done(&self) -> bool {
        self.terminated || self.truncated
    }
}

/// An RGB picture of an env's state, for videos (see [`Env::render`] and [`crate::video`]).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Frame {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `width * height` RGB8 pixels, row-major, top row first: pixel `(x, y)` is at
    /// `3 * (y * width + x)`.
    pub rgb: Vec<u8>,
}

impl Frame {
    /// The frame shrunk by `factor` in both directions, each pixel the mean of a
    /// `factor x factor` block (a last partial row or column of blocks is dropped).
    ///
    /// # Panics
    /// If `factor` is 0.
    pub fn downscale(&self, factor: u32) -> Frame {
        assert!(factor > 0, "downscale needs factor >= 1");
        let (w, h) = (self.width / factor, self.height / factor);
        let mut rgb = Vec::with_capacity((w * h * 3) as usize);
        let n = factor * factor;
        for y in 0..h {
            for x in 0..w {
                let mut sum = [0u32; 3];
                for dy in 0..factor {
                    for dx in 0..factor {
                        let p = self.pixel(x * factor + dx, y * factor + dy);
                        for c in 0..3 {
                            sum[c] += p[c] as u32;
                        }
                    }
                }
                rgb.extend(sum.map(|s| ((s + n / 2) / n) as u8));
            }
        }
        Frame {
            width: w,
            height: h,
            rgb,
        }
    }

    /// The RGB value of pixel `(x, y)` (`y = 0` is the top row).
    ///
    /// # Panics
    /// If `(x, y)` lies outside the frame.
    pub fn pixel(&self, x: u32, y: u32) -> [u8; 3] {
        assert!(
            x < self.width && y < self.height,
            "pixel ({x}, {y}) outside a {}x{} frame",
            self.width,
            self.height
        );
        let i = 3 * (y as usize * self.width as usize + x as usize);
        [self.rgb[i], self.rgb[i + 1], self.rgb[i + 2]]
    }
}

/// An environment with Gymnasium's semantics.
///
/// Envs are `Send` so a vector of them can move between threads; they are stepped from one
/// thread at a time.
pub trait Env: Send {
    /// The env's id, as given to [`crate::make`] (`"CartPole-v1"`); used in error messages.
    fn id(&self) -> &str;

    /// The space observations belong to.
    fn observation_space(&self) -> &Space;

    /// The space actions must belong to.
    fn action_space(&self) -> &Space;

    /// Starts a new episode. `Some(seed)` re-seeds the env's RNG; `None` continues it.
    fn reset(&mut self, seed: Option<u64>) -> Result<Reset, EnvError>;

    /// Takes one step with `action`.
    fn step(&mut self, action: &Action) -> Result<Step, EnvError>;

    /// The episode length after which [`crate::wrappers::TimeLimit`] truncates, if any.
    fn max_episode_steps(&self) -> Option<usize> {
        None
    }

    /// Whether stepping this env calls into the embedded Python interpreter (a Gymnasium env).
    ///
    /// [`crate::VecEnv`] then steps the whole vector under one attachment to the interpreter
    /// instead of one per env and step. Wrappers forward it.
    fn uses_python(&self) -> bool {
        false
    }

    /// The env's complete state, everything its next steps and resets depend on (dynamics state,
    /// RNG position, episode phase, wrapper counters), or `Ok(None)` when this env cannot save
    /// it.
    ///
    /// Wrappers save their own counters around their inner env's state, and return `Ok(None)`
    /// when the inner env does.
    fn save_state(&self) -> Result<Option<EnvState>, EnvError> {
        Ok(None)
    }

    /// An RGB picture of the current state, for videos: `None` when the env cannot render.
    ///
    /// `CartPole-v1` and `Pendulum-v1` draw themselves in pure Rust; Gymnasium envs render
    /// when made with [`crate::make_for_render`] (or `gymnasium::GymEnv::make_for_render`, with
    /// the feature `gymnasium`). Rendering never changes the env's dynamics or RNG.
    /// Wrappers forward it.
    fn render(&mut self) -> Result<Option<Frame>, EnvError> {
        Ok(None)
    }

    /// Restores a state from [`Env::save_state`] of an env made the same way: afterwards the env
    /// steps and resets (`reset(None)` included) exactly as the saved one would have. Errors
    /// (never panics) on a state that does not fit this env.
    fn load_state(&mut self, state: &EnvState) -> Result<(), EnvError> {
        let _ = state;
        Err(EnvError::Other {
            env: self.id().to_string(),
            message: "this env cannot restore a saved state".into(),
        })
    }
}

impl<E: Env + ?Sized> Env for Box<E> {
    fn id(&self) -> &str {
        (**self).id()
    }
    fn observation_space(&self) -> &Space {
        (**self).observation_space()
    }
    fn action_space(&self) -> &Space {
        (**self).action_space()
    }
    fn reset(&mut self, seed: Option<u64>) -> Result<Reset, EnvError> {
        (**self).reset(seed)
    }
    fn step(&mut self, action: &Action) -> Result<Step, EnvError> {
        (**self).step(action)
    }
    fn max_episode_steps(&self) -> Option<usize> {
        (**self).max_episode_steps()
    }
    fn uses_python(&self) -> bool {
        (**self).uses_python()
    }
    fn save_state(&self) -> Result<Option<EnvState>, EnvError> {
        (**self).save_state()
    }
    fn load_state(&mut self, state: &EnvState) -> Result<(), EnvError> {
        (**self).load_state(state)
    }
    fn render(&mut self) -> Result<Option<Frame>, EnvError> {
        (**self).render()
    }
}
