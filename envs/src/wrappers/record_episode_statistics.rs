use super::{bad_state, count_field, field};
use crate::{Action, Env, EnvError, EnvState, EpisodeStats, Frame, Reset, Space, Step};

/// Records each episode's return and length on raw rewards, like Gymnasium's
/// `RecordEpisodeStatistics`, and puts them into `info.episode` on the step that ends it.
///
/// [`crate::VecEnv`] records the same statistics itself, whatever wrappers its envs have; this
/// wrapper is for single envs. Its saved state is
/// `{"episode_return": r, "length": n, "env": inner state}`.
pub struct RecordEpisodeStatistics<E> {
    env: E,
    episode_return: f64,
    length: usize,
}

impl<E: Env> RecordEpisodeStatistics<E> {
    /// Wraps `env`.
    pub fn new(env: E) -> Self {
        Self {
            env,
            episode_return: 0.0,
            length: 0,
        }
    }
}

impl<E: Env> Env for RecordEpisodeStatistics<E> {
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
        self.episode_return = 0.0;
        self.length = 0;
        self.env.reset(seed)
    }
    fn step(&mut self, action: &Action) -> Result<Step, EnvError> {
        let mut step = self.env.step(action)?;
        self.episode_return += step.reward;
        self.length += 1;
        if step.done() {
            step.info.episode = Some(EpisodeStats {
                episode_return: self.episode_return,
                length: self.length,
            });
        }
        Ok(step)
    }
    fn max_episode_steps(&self) -> Option<usize> {
        self.env.max_episode_steps()
    }
    fn uses_python(&self) -> bool {
        self.env.uses_python()
    }
    fn render(&mut self) -> Result<Option<Frame>, EnvError> {
        self.env.render()
    }
    fn save_state(&self) -> Result<Option<EnvState>, EnvError> {
        Ok(self.env.save_state()?.map(|inner| {
            serde_json::json!({
                "episode_return": self.episode_return,
                "length": self.length,
                "env": inner,
            })
        }))
    }
    fn load_state(&mut self, state: &EnvState) -> Result<(), EnvError> {
        let id = self.env.id().to_string();
        const NAME: &str = "RecordEpisodeStatistics";
        let value = field(&id, NAME, state, "episode_return")?;
        let episode_return = value.as_f64().ok_or_else(|| {
            bad_state(
                &id,
                NAME,
                &format!("`episode_return` must be a number, got {value}"),
            )
        })?;
        let length = count_field(&id, NAME, state, "length")?;
        self.env.load_state(field(&id, NAME, state, "env")?)?;
        self.episode_return = episode_return;
        self.length = length;
        Ok(())
    }
}
