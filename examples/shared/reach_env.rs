//! The env of the `custom_env` examples (a module of theirs, not an example of its own).
#![allow(dead_code)]

use critic::envs::{Action, BoxSpace, Env, EnvError, EnvState, Info, Reset, Space, Step};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Reach-v0: a point on a line starts at a random place in [-1, 1] and is pushed by the action
/// (in [-1, 1], times 0.1 per step); the reward is minus its distance to 0. Episodes last 50
/// steps (the time limit the factory puts on it). A random policy returns about -25.
pub struct Reach {
    x: f64,
    /// The seed of the last `reset(Some(seed))`, and the resets since: the start of each
    /// episode is drawn from them.
    seed: u64,
    resets: u64,
    obs_space: Space,
    action_space: Space,
}

impl Reach {
    /// The env, seeded with 0 until its first `reset(Some(seed))`.
    pub fn new() -> Self {
        Self {
            x: 0.0,
            seed: 0,
            resets: 0,
            obs_space: Space::Box(BoxSpace::new(vec![-10.0], vec![10.0])),
            action_space: Space::Box(BoxSpace::new(vec![-1.0], vec![1.0])),
        }
    }

    /// Registers it as `Reach-v0` with a 50-step time limit.
    pub fn register() -> Result<(), EnvError> {
        critic::envs::register("Reach-v0", || {
            Ok(Box::new(critic::envs::wrappers::TimeLimit::new(
                Reach::new(),
                50,
            )))
        })
    }
}

impl Env for Reach {
    fn id(&self) -> &str {
        "Reach-v0"
    }
    fn observation_space(&self) -> &Space {
        &self.obs_space
    }
    fn action_space(&self) -> &Space {
        &self.action_space
    }
    fn reset(&mut self, seed: Option<u64>) -> Result<Reset, EnvError> {
        if let Some(seed) = seed {
            (self.seed, self.resets) = (seed, 0);
        }
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed.wrapping_add(self.resets << 32));
        self.resets += 1;
        // Uniform in [-1, 1), from 53 random bits.
        self.x = (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0;
        Ok(Reset {
            obs: vec![self.x],
            info: Info::default(),
        })
    }
    fn step(&mut self, action: &Action) -> Result<Step, EnvError> {
        let Action::Box(a) = action else {
            return Err(EnvError::Other {
                env: self.id().into(),
                message: "Reach-v0 takes a Box action".into(),
            });
        };
        self.x = (self.x + 0.1 * a[0].clamp(-1.0, 1.0)).clamp(-10.0, 10.0);
        Ok(Step {
            obs: vec![self.x],
            reward: -self.x.abs(),
            terminated: false,
            truncated: false,
            info: Info::default(),
        })
    }
    /// Its whole state, so that a resumed run goes on exactly.
    fn save_state(&self) -> Result<Option<EnvState>, EnvError> {
        Ok(Some(
            serde_json::json!({ "x": self.x, "seed": self.seed, "resets": self.resets }),
        ))
    }
    fn load_state(&mut self, state: &EnvState) -> Result<(), EnvError> {
        let bad = || EnvError::Other {
            env: "Reach-v0".into(),
            message: "not a Reach-v0 state".into(),
        };
        self.x = state["x"].as_f64().ok_or_else(bad)?;
        self.seed = state["seed"].as_u64().ok_or_else(bad)?;
        self.resets = state["resets"].as_u64().ok_or_else(bad)?;
        Ok(())
    }
}
