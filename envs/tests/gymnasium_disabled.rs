//! Without the `gymnasium` feature, Gymnasium-only names give `GymnasiumDisabled` and native
//! envs still work.
#![cfg(not(feature = "gymnasium"))]

use critic_envs::{EnvError, make, resolve_id};

#[test]
fn mujoco_names_need_the_gymnasium_feature() {
    for name in ["Hopper", "Walker2d-v5", "HalfCheetah", "Ant-v5", "Humanoid"] {
        match make(name) {
            Err(EnvError::GymnasiumDisabled(id)) => assert_eq!(id, resolve_id(name)),
            Err(other) => panic!("{name}: expected GymnasiumDisabled, got {other:?}"),
            Ok(_) => panic!("{name}: made an env without the gymnasium feature"),
        }
    }
    assert!(matches!(
        make("NoSuchEnv-v0"),
        Err(EnvError::UnknownEnv { .. })
    ));
    assert!(make("CartPole-v1").is_ok());
}
