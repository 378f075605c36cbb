use super::{bad_state, count_field, field};
use crate::{Action, Env, EnvError, EnvState, Frame, Reset, Space, Step};

/// Truncates an episode after `max_episode_steps` steps, like Gymnasium's `TimeLimit`.
///
/// A step that reaches the limit has `truncated = true`; if the env also terminated on that
/// step, `terminated` stays true as well.
///
/// Its saved state is `{"elapsed": n, "env": inner state}`.
pub struct TimeLimit<E> {
    env: E,
    max_episode_steps: usize,
    elapsed: usize,
}

impl<E: Env> TimeLimit<E> {
    /// Wraps `env`, truncating after `max_episode_steps` steps.
    ///
    /// # Panics
    /// If `max_episode_steps` is 0.
    pub fn new(env: E, max_episode_steps: usize) -> Self {
        assert!(
            max_episode_steps > 0,
            "TimeLimit needs max_episode_steps > 0"
        );
        Self {
            env,
            max_episode_steps,
            elapsed: 0,
        }
    }

    /// The wrapped env.
    pub fn inner(&self) -> &E {
        &self.env
    }

    /// The wrapped env, mutably.
    pub fn inner_mut(&mut self) -> &mut E {
        &mut self.env
    }
}

impl<E: Env> Env for TimeLimit<E> {
    fn id(&self) -> &str {
        self.env.id()
    }
    fn observation_space(&self) -> &Space {
        self.env.observation_space()
    }
    fn action_space(&self) -> &Space {
        self.env.action_space()
    }
    fn reset(&mut self, seed: Option<u64>) -> Result<Reset, EnvError> {
        self.elapsed = 0;
        self.env.reset(seed)
    }
    fn step(&mut self, action: &Action) -> Result<Step, EnvError> {
        let mut step = self.env.step(action)?;
        self.elapsed += 1;
        if self.elapsed >= self.max_episode_steps {
            step.truncated = true;
        }
        Ok(step)
    }
    fn max_episode_steps(&self) -> Option<usize> {
        Some(self.max_episode_steps)
    }
    fn uses_python(&self) -> bool {
        self.env.uses_python()
    }
    fn render(&mut self) -> Result<Option<Frame>, EnvError> {
        self.env.render()
    }
    fn save_state(&self) -> Result<Option<EnvState>, EnvError> {
        Ok(self
            .env
            .save_state()?
            .map(|inner| serde_json::json!({ "elapsed": self.elapsed, "env": inner })))
    }
    fn load_state(&mut self, state: &EnvState) -> Result<(), EnvError> {
        let id = self.env.id().to_string();
        let elapsed = count_field(&id, "TimeLimit", state, "elapsed")?;
        if elapsed > self.max_episode_steps {
            return Err(bad_state(
                &id,
                "TimeLimit",
                &format!(
                    "elapsed = {elapsed} is past this env's limit of {} steps",
                    self.max_episode_steps
                ),
            ));
        }
        self.env
            .load_state(field(&id, "TimeLimit", state, "env")?)?;
        self.elapsed = elapsed;
        Ok(())
    }
}
