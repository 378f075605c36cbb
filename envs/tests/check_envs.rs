//! Runs `check_env` on every native env, made as `critic_envs::make` makes it.

use critic_envs::{NATIVE_ENVS, check_env, make};

#[test]
fn every_native_env_passes_check_env() {
    for spec in NATIVE_ENVS {
        let mut env = make(spec.id).unwrap_or_else(|e| panic!("make({}): {e}", spec.id));
        assert_eq!(env.id(), spec.id);
        assert_eq!(
            env.max_episode_steps(),
            Some(spec.max_episode_steps),
            "{}",
            spec.id
        );
        check_env(&mut *env).unwrap_or_else(|e| panic!("{}: {e}", spec.id));
    }
}
