use crate::{Action, Env, EnvError, EnvState, Frame, Reset, Space, Step};

/// Clips a Box action into the action space's bounds before the env sees it, like Gymnasium's
/// `ClipAction`. Discrete actions pass through unchanged.
///
/// The learner keeps the raw (unclipped) sample for its log-probability; only the env sees
/// the clipped one. [`crate::VecEnv`] clips Box actions itself; this wrapper is for single envs.
/// It has no state of its own: saving and loading go to the inner env.
pub struct ClipAction<E> {
    env: E,
}

impl<E: Env> ClipAction<E> {
    /// Wraps `env`.
    pub fn new(env: E) -> Self {
        Self { env }
    }
}

impl<E: Env> Env for ClipAction<E> {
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
        self.env.reset(seed)
    }
    fn step(&mut self, action: &Action) -> Result<Step, EnvError> {
        let action = self
            .env
            .action_space()
            .clip_action(action)
            .map_err(|reason| EnvError::InvalidAction {
                env: self.env.id().to_string(),
                reason,
            })?;
        self.env.step(&action)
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
        self.env.save_state()
    }
    fn load_state(&mut self, state: &EnvState) -> Result<(), EnvError> {
        self.env.load_state(state)
    }
}
