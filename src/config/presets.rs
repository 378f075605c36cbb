//! The TOML presets of `configs/`, built into the binary so the CLI finds them anywhere.

macro_rules! presets {
    ($($algo:literal / $id:literal),* $(,)?) => {
        /// `(algo, env id, TOML text)` of every preset in `configs/`.
        pub const PRESETS: &[(&str, &str, &str)] = &[
            $(($algo, $id, include_str!(concat!("../../configs/", $algo, "/", $id, ".toml")))),*
        ];
    };
}

presets!(
    "vpg" / "CartPole-v1",
    "ppo" / "CartPole-v1",
    "vpg" / "Pendulum-v1",
    "ppo" / "Pendulum-v1",
    "vpg" / "MountainCarContinuous-v0",
    "ppo" / "MountainCarContinuous-v0",
    "vpg" / "Acrobot-v1",
    "ppo" / "Acrobot-v1",
    "vpg" / "Hopper-v5",
    "ppo" / "Hopper-v5",
    "vpg" / "Walker2d-v5",
    "ppo" / "Walker2d-v5",
    "vpg" / "HalfCheetah-v5",
    "ppo" / "HalfCheetah-v5",
    "vpg" / "Ant-v5",
    "ppo" / "Ant-v5",
    "vpg" / "Humanoid-v5",
    "ppo" / "Humanoid-v5",
);

/// The preset text for `algo` on the env `id`, if `configs/` has one.
pub fn find(algo: &str, id: &str) -> Option<&'static str> {
    PRESETS
        .iter()
        .find(|(a, i, _)| *a == algo && *i == id)
        .map(|(_, _, text)| *text)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::TrainConfig;

    #[test]
    fn every_preset_parses_validates_and_matches_its_file_name() {
        for (algo, id, text) in PRESETS {
            let c = TrainConfig::from_toml(text, id).unwrap_or_else(|e| panic!("{algo}/{id}: {e}"));
            c.validate().unwrap_or_else(|e| panic!("{algo}/{id}: {e}"));
            assert_eq!(c.algo.name(), *algo, "{algo}/{id}");
            assert_eq!(critic_envs::resolve_id(&c.env), *id, "{algo}/{id}");
        }
    }

    #[test]
    fn every_file_in_configs_is_a_preset() {
        for algo in ["vpg", "ppo"] {
            let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("configs")
                .join(algo);
            for entry in std::fs::read_dir(dir).unwrap() {
                let name = entry.unwrap().file_name().into_string().unwrap();
                let id = name.strip_suffix(".toml").unwrap();
                assert!(
                    find(algo, id).is_some(),
                    "configs/{algo}/{name} is not listed in presets.rs"
                );
            }
        }
    }

    #[test]
    fn mujoco_presets_carry_the_papers_learning_rates() {
        for (id, vpg_lr) in [
            ("Hopper-v5", 3e-4),
            ("Walker2d-v5", 7e-4),
            ("HalfCheetah-v5", 7e-4),
            ("Ant-v5", 7e-4),
            ("Humanoid-v5", 7e-4),
        ] {
            let v = TrainConfig::from_toml(find("vpg", id).unwrap(), id).unwrap();
            let p = TrainConfig::from_toml(find("ppo", id).unwrap(), id).unwrap();
            assert_eq!((v.policy_lr, v.value_lr), (vpg_lr, vpg_lr), "{id}");
            assert_eq!((p.policy_lr, p.value_lr), (3e-4, 3e-4), "{id}");
        }
    }
}
