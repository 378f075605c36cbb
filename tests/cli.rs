//! The `critic` binary as a user runs it: training, and clear errors for bad input.

use std::process::Command;

fn critic(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_critic"))
        .args(args)
        .output()
        .unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into(),
        String::from_utf8_lossy(&out.stderr).into(),
    )
}

#[test]
fn trains_from_the_command_line_into_a_run_folder() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let (ok, stdout, stderr) = critic(&[
        "--algo",
        "vpg",
        "--value-steps",
        "5",
        "--env",
        "Pendulum-v1",
        "--seed",
        "3",
        "--total-steps",
        "512",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(ok, "{stderr}");
    assert!(stdout.contains("done after 512 env steps"), "{stdout}");
    let config = critic::TrainConfig::load(&out.join("config.toml")).unwrap();
    assert_eq!(
        config.algo,
        critic::Algo::Vpg(critic::Vpg { value_steps: 5 })
    );
    assert_eq!((config.seed, config.total_steps), (3, 512));
    assert!(
        std::fs::read_to_string(out.join("progress.csv"))
            .unwrap()
            .lines()
            .count()
            > 1
    );
}

#[test]
fn an_unknown_env_lists_the_known_ones() {
    let (ok, _, stderr) = critic(&[
        "--env",
        "CartPoel-v1",
        "--total-steps",
        "10",
        "--out",
        "/nonexistent/x",
    ]);
    assert!(!ok);
    assert!(
        stderr.contains("CartPoel-v1")
            && stderr.contains("CartPole-v1")
            && stderr.contains("Pendulum-v1"),
        "{stderr}"
    );
}

#[test]
fn bad_flag_values_say_what_is_allowed() {
    let (ok, _, stderr) = critic(&["--algo", "trpo"]);
    assert!(
        !ok && stderr.contains("vpg") && stderr.contains("ppo"),
        "{stderr}"
    );
    let (ok, _, stderr) = critic(&["--value-steps", "0"]);
    assert!(!ok && stderr.contains("--value-steps"), "{stderr}");
    let (ok, _, stderr) = critic(&["--algo", "ppo", "--value-steps", "50", "--print-config"]);
    assert!(!ok && stderr.contains("--algo vpg only"), "{stderr}");
    let (ok, _, stderr) = critic(&["--device", "tpu"]);
    assert!(!ok && stderr.contains("flex"), "{stderr}");
}

#[test]
fn a_config_file_with_an_unknown_key_is_an_error_naming_the_key() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("c.toml");
    std::fs::write(&path, "env = \"CartPole-v1\"\nlearning_rat = 0.1\n").unwrap();
    let (ok, _, stderr) = critic(&["--config", path.to_str().unwrap(), "--print-config"]);
    assert!(
        !ok && stderr.contains("learning_rat") && stderr.contains("c.toml"),
        "{stderr}"
    );
}

#[test]
fn print_config_shows_the_preset_with_flags_applied() {
    let (ok, stdout, stderr) = critic(&[
        "--algo",
        "vpg",
        "--value-steps",
        "100",
        "--env",
        "Walker2d",
        "--print-config",
    ]);
    assert!(ok, "{stderr}");
    let config = critic::TrainConfig::from_toml(&stdout, "stdout").unwrap();
    assert_eq!((config.policy_lr, config.value_lr), (7e-4, 7e-4));
    assert_eq!(
        config.algo,
        critic::Algo::Vpg(critic::Vpg { value_steps: 100 })
    );
    assert_eq!(config.env, "Walker2d");
}

#[test]
fn evaluates_a_saved_run() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let out_s = out.to_str().unwrap();
    let (ok, _, stderr) = critic(&[
        "--algo",
        "ppo",
        "--env",
        "CartPole-v1",
        "--total-steps",
        "2048",
        "--out",
        out_s,
    ]);
    assert!(ok, "{stderr}");
    let (ok, stdout, stderr) = critic(&["--evaluate", out_s, "--episodes", "3"]);
    assert!(ok, "{stderr}");
    assert!(
        stdout.contains("ppo on CartPole-v1: mean return") && stdout.contains("over 3 episodes"),
        "{stdout}"
    );
    let (ok, _, stderr) = critic(&["--evaluate", dir.path().to_str().unwrap()]);
    assert!(!ok && stderr.contains("not a run folder"), "{stderr}");
}
