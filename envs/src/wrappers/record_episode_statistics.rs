use crate::{Action, Env, EnvError, EpisodeStats, Reset, Space, Step};

/// Records each episode's return and length on raw rewards, like Gymnasium's
/// `RecordEpisodeStatistics`, and puts them into `info.episode` on the step that ends it.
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
}
