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

/// Frames and size of a GIF file.
fn gif_frames(path: &std::path::Path) -> (usize, u16, u16) {
    let mut options = gif::DecodeOptions::new();
    options.set_color_output(gif::ColorOutput::RGBA);
    let mut decoder = options
        .read_info(std::fs::File::open(path).unwrap())
        .unwrap();
    let (w, h) = (decoder.width(), decoder.height());
    let mut n = 0;
    while decoder.read_next_frame().unwrap().is_some() {
        n += 1;
    }
    (n, w, h)
}

#[test]
fn records_a_gif_of_a_saved_cartpole_policy() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let out_s = out.to_str().unwrap();
    let (ok, _, stderr) = critic(&[
        "--env",
        "CartPole-v1",
        "--total-steps",
        "4096",
        "--out",
        out_s,
    ]);
    assert!(ok, "{stderr}");
    let gif = dir.path().join("policy.gif");
    let (ok, stdout, stderr) = critic(&[
        "--evaluate",
        out_s,
        "--episodes",
        "1",
        "--record",
        gif.to_str().unwrap(),
    ]);
    assert!(ok, "{stderr}");
    // "mean length L" of the one episode: the GIF has a frame per step plus the first.
    let length: f64 = stdout
        .split("mean length ")
        .nth(1)
        .and_then(|s| s.split(',').next())
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| panic!("{stdout}"));
    assert!(stdout.contains("recorded"), "{stdout}");
    assert_eq!(gif_frames(&gif), (length as usize + 1, 300, 200));

    // Skipping and shrinking.
    let (ok, _, stderr) = critic(&[
        "--evaluate",
        out_s,
        "--episodes",
        "1",
        "--record",
        gif.to_str().unwrap(),
        "--frame-skip",
        "5",
        "--record-scale",
        "2",
    ]);
    assert!(ok, "{stderr}");
    let (n, w, h) = gif_frames(&gif);
    assert_eq!((w, h), (150, 100));
    assert_eq!(n, (length as usize).div_ceil(5) + 1);

    // An env that cannot render says which can.
    let acro = dir.path().join("acro");
    let (ok, _, stderr) = critic(&[
        "--env",
        "Acrobot-v1",
        "--total-steps",
        "1000",
        "--out",
        acro.to_str().unwrap(),
    ]);
    assert!(ok, "{stderr}");
    let (ok, _, stderr) = critic(&[
        "--evaluate",
        acro.to_str().unwrap(),
        "--record",
        dir.path().join("a.gif").to_str().unwrap(),
    ]);
    assert!(
        !ok && stderr.contains("cannot render") && stderr.contains("CartPole-v1"),
        "{stderr}"
    );
}

#[test]
fn bench_prints_its_table() {
    let (ok, stdout, stderr) = critic(&[
        "bench",
        "--env",
        "Pendulum-v1",
        "--value-steps",
        "5",
        "--rounds",
        "1",
        "--iterations",
        "1",
        "--env-batches",
        "1",
        "--no-python",
    ]);
    assert!(ok, "{stderr}");
    // Every measured line has a positive rate.
    let rates: Vec<f64> = stdout
        .lines()
        .filter(|l| {
            l.starts_with("| raw env")
                || l.starts_with("| rollout")
                || l.starts_with("| update")
                || l.starts_with("| end to end")
        })
        .map(|l| l.split('|').nth(2).unwrap().trim().parse().unwrap())
        .collect();
    assert!(
        rates.len() >= 6 && rates.iter().all(|r| *r > 0.0),
        "{stdout}"
    );
    for line in [
        "| raw env: Pendulum-v1 native, 1 thread |",
        "| rollout with the policy (1 env thread) |",
        "| update |",
        "| end to end, 1 env thread, no overlap |",
        "| end to end, env_threads 0, overlap true |",
        "core-seconds per iteration",
    ] {
        assert!(stdout.contains(line), "{line} missing from\n{stdout}");
    }
    let (ok, _, stderr) = critic(&["bench", "--env", "NoSuchEnv-v0", "--no-python"]);
    assert!(
        !ok && stderr.contains("not a native env") && stderr.contains("CartPole-v1"),
        "{stderr}"
    );
}

#[test]
fn bench_memory_prints_a_line_per_run_and_refuses_a_bad_algo() {
    let (ok, stdout, stderr) = critic(&[
        "bench-memory",
        "--env",
        "Pendulum-v1",
        "--iterations",
        "12",
        "--steady-from",
        "4",
        "--algos",
        "vpg:5,ppo",
    ]);
    assert!(ok, "{stderr}");
    assert!(
        stdout.contains("| run on Pendulum-v1 | MiB at iteration 4 | MiB at iteration 12 |"),
        "{stdout}"
    );
    for algo in ["vpg:5", "ppo"] {
        let line = stdout
            .lines()
            .find(|l| l.starts_with(&format!("| {algo} |")))
            .unwrap_or_else(|| panic!("no line for {algo} in\n{stdout}"));
        let numbers: Vec<f64> = line
            .split('|')
            .skip(2)
            .filter(|f| !f.trim().is_empty())
            .map(|f| f.trim().parse().unwrap())
            .collect();
        // steady, end, growth, peak: resident memory is positive, the peak at least the end.
        assert_eq!(numbers.len(), 4, "{line}");
        assert!(
            numbers[0] > 1.0 && numbers[1] > 1.0 && numbers[3] >= numbers[1],
            "{line}"
        );
    }
    let (ok, _, stderr) = critic(&["bench-memory", "--env", "Pendulum-v1", "--algos", "a2c"]);
    assert!(!ok && stderr.contains("`a2c` is neither"), "{stderr}");
}
