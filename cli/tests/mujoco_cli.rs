//! Training on MuJoCo's Hopper-v5 through the CLI, as a user runs it: the native env
//! (`--env Hopper`) and Gymnasium's through Python (`--env gym:Hopper`). Needs the venv of
//! requirements.txt (`bash scripts/setup-python.sh`, which `scripts/test.sh` runs).
#![cfg(all(feature = "gymnasium", feature = "mujoco"))]

#[path = "../../tests/support/skip.rs"]
mod skip;

use std::process::Command;

#[test]
fn a_short_vpg_run_on_native_hopper_completes_and_records_through_gymnasium() {
    short_run("Hopper", "native MuJoCo (Rust, libmujoco 3.3.7, no Python)");
}

#[test]
fn a_short_vpg_run_on_gymnasiums_hopper_completes_and_records() {
    short_run("gym:Hopper", "gymnasium 1.2.3");
}

/// Trains `env` for two iterations (the run says `announces` on stderr), checks the run
/// folder, then records a GIF of the policy through Gymnasium's renderer.
fn short_run(env: &str, announces: &str) {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let output = Command::new(env!("CARGO_BIN_EXE_critic"))
        .args([
            "--algo",
            "vpg",
            "--value-steps",
            "5",
            "--env",
            env,
            "--total-steps",
            "4096",
        ])
        .arg("--out")
        .arg(&out)
        .current_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(output.status.success(), "{stderr}");
    assert!(stderr.contains(announces), "{stderr}");
    let csv = std::fs::read_to_string(out.join("progress.csv")).unwrap();
    let rows: Vec<&str> = csv.lines().collect();
    assert_eq!(rows.len(), 3, "{csv}");
    assert!(rows[2].starts_with("2,4096,"), "{}", rows[2]);
    let checkpoint = critic::run::checkpoint::latest(&out).unwrap().unwrap();
    let spaces = critic::run::checkpoint::load_spaces(&checkpoint).unwrap();
    assert_eq!(
        (spaces.observation.flat_dim(), spaces.action.flat_dim()),
        (11, 3)
    );
    assert!(checkpoint.join("actor.bpk").is_file() && checkpoint.join("normalizer.json").is_file());

    // A video of the policy, rendered offscreen through Gymnasium's rgb_array (EGL or OSMesa).
    let gif = dir.path().join("hopper.gif");
    let output = Command::new(env!("CARGO_BIN_EXE_critic"))
        .args([
            "--evaluate".as_ref(),
            out.as_os_str(),
            "--episodes".as_ref(),
            "1".as_ref(),
        ])
        .args([
            "--record".as_ref(),
            gif.as_os_str(),
            "--frame-skip".as_ref(),
            "10".as_ref(),
        ])
        .current_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    // Skip only where no headless GL library is installed at all (judged from the linker's
    // cache, not from the error): where EGL or OSMesa is there, recording must work.
    let gl = Command::new("ldconfig").arg("-p").output().is_ok_and(|o| {
        let libs = String::from_utf8_lossy(&o.stdout);
        libs.contains("libEGL.so.1") || libs.contains("libOSMesa")
    });
    if !gl {
        skip::skipped(
            "opengl",
            "the Hopper recording",
            &format!("no EGL or OSMesa library here: {stderr}"),
        );
        return;
    }
    assert!(output.status.success(), "{stderr}");
    let mut decoder = gif::DecodeOptions::new()
        .read_info(std::fs::File::open(&gif).unwrap())
        .unwrap();
    assert_eq!((decoder.width(), decoder.height()), (240, 240));
    let mut frames = 0;
    while decoder.read_next_frame().unwrap().is_some() {
        frames += 1;
    }
    assert!(frames >= 2, "{frames} frames");
}

#[test]
fn a_missing_venv_says_what_to_run() {
    let output = Command::new(env!("CARGO_BIN_EXE_critic"))
        .args([
            "--env",
            "gym:Hopper",
            "--total-steps",
            "10",
            "--python-venv",
            "/nonexistent/venv",
        ])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(!output.status.success());
    assert!(
        stderr.contains("/nonexistent/venv") && stderr.contains("setup-python.sh"),
        "{stderr}"
    );
}

/// A Hopper-v5 run killed mid-way and resumed is the uninterrupted run, to the byte: the
/// native envs' physics, RNGs and time-limit counters are restored exactly.
#[test]
#[cfg_attr(
    not(feature = "fault-injection"),
    ignore = "needs --features fault-injection"
)]
fn a_killed_native_hopper_run_resumes_exactly() {
    killed_run_resumes_exactly("Hopper");
}

/// The same through Gymnasium: its envs' physics, `np_random` and time-limit counters.
#[test]
#[cfg_attr(
    not(feature = "fault-injection"),
    ignore = "needs --features fault-injection"
)]
fn a_killed_gymnasium_hopper_run_resumes_exactly() {
    killed_run_resumes_exactly("gym:Hopper");
}

fn killed_run_resumes_exactly(env: &str) {
    use std::os::unix::process::ExitStatusExt;
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("hopper.toml");
    std::fs::write(
        &cfg,
        format!(
            "env = \"{env}\"\nnum_envs = 4\nnum_steps = 64\ntotal_steps = 1536\n\
         checkpoint_every = 512\neval_every = 768\neval_episodes = 1\n\
         [algo]\nname = \"vpg\"\nvalue_steps = 3\n"
        ),
    )
    .unwrap();
    let critic = critic_with_fault;
    let (whole, parts) = (dir.path().join("whole"), dir.path().join("parts"));
    let out = critic(
        &[
            "--config".as_ref(),
            cfg.as_os_str(),
            "--out".as_ref(),
            whole.as_os_str(),
        ],
        None,
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let out = critic(
        &[
            "--config".as_ref(),
            cfg.as_os_str(),
            "--out".as_ref(),
            parts.as_os_str(),
        ],
        Some("iteration-logged:3"),
    );
    assert_eq!(
        out.status.signal(),
        Some(9),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let out = critic(&["--resume".as_ref(), parts.as_os_str()], None);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(!stderr.contains("fresh episodes"), "{stderr}");

    let rows = |run: &std::path::Path| {
        critic::run::progress::comparable_rows(&run.join("progress.csv")).unwrap()
    };
    assert_eq!(rows(&whole), rows(&parts));
    let latest = |run: &std::path::Path| critic::run::checkpoint::latest(run).unwrap().unwrap();
    for file in [
        "actor.bpk",
        "critic.bpk",
        "actor_adam.bpk",
        "critic_adam.bpk",
        "envs.json",
        "trainer.json",
        "normalizer.json",
    ] {
        assert!(
            std::fs::read(latest(&whole).join(file)).unwrap()
                == std::fs::read(latest(&parts).join(file)).unwrap(),
            "{file} differs"
        );
    }
}

/// `critic bench` on Hopper measures the native env, the adapter and the plain Python loop, and
/// runs every line but the adapter's without the MuJoCo timer callback that stepping
/// Gymnasium's envs through Python leaves set in the process (which slows every native step),
/// and says so.
#[test]
fn bench_keeps_pythons_mujoco_timer_out_of_the_native_lines() {
    let output = Command::new(env!("CARGO_BIN_EXE_critic"))
        .args(["bench", "--env", "Hopper", "--value-steps", "2"])
        .args(["--rounds", "1", "--iterations", "1", "--env-batches", "1"])
        .output()
        .unwrap();
    let (stdout, stderr) = (
        String::from_utf8_lossy(&output.stdout),
        String::from_utf8_lossy(&output.stderr),
    );
    assert!(output.status.success(), "{stderr}");
    for line in [
        "| raw env: Hopper-v5 native, 1 thread |",
        "| raw env: Hopper-v5 Gymnasium adapter |",
        "| raw env: plain Python loop (16 envs) |",
        "| end to end, env_threads 0, overlap true |",
        "MuJoCo's timer callback, which the Gymnasium envs stepped through Python leave set, \
         was off for every line but the adapter's",
    ] {
        assert!(stdout.contains(line), "{line} missing from\n{stdout}");
    }
}

/// The native env runs no Python: a bad `--python-venv` does not matter to it.
#[test]
fn native_hopper_needs_no_python() {
    let dir = tempfile::tempdir().unwrap();
    let output = Command::new(env!("CARGO_BIN_EXE_critic"))
        .args([
            "--env",
            "Hopper",
            "--total-steps",
            "2048",
            "--python-venv",
            "/nonexistent/venv",
        ])
        .arg("--out")
        .arg(dir.path().join("run"))
        .env_remove("CRITIC_VENV")
        .env_remove("VIRTUAL_ENV")
        .current_dir(dir.path())
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(output.status.success(), "{stderr}");
    assert!(
        stderr.contains("env Hopper-v5: native MuJoCo") && !stderr.contains("gymnasium 1.2.3"),
        "{stderr}"
    );
}

/// A run trained when `Hopper` meant Gymnasium's env (its config says `env = "Hopper"`, its
/// checkpoints hold the adapter's env states) resumes on the adapter, says so, and continues
/// exactly: the same rows as an uninterrupted `gym:Hopper` run.
#[test]
#[cfg_attr(
    not(feature = "fault-injection"),
    ignore = "needs --features fault-injection"
)]
fn a_run_from_before_the_native_envs_resumes_on_gymnasium() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("hopper.toml");
    std::fs::write(
        &cfg,
        "env = \"gym:Hopper\"\nnum_envs = 2\nnum_steps = 64\ntotal_steps = 768\n\
         checkpoint_every = 256\neval_every = 0\n[algo]\nname = \"vpg\"\nvalue_steps = 2\n",
    )
    .unwrap();
    let critic = critic_with_fault;
    let (whole, old) = (dir.path().join("whole"), dir.path().join("old"));
    let args = |out: &std::path::Path| {
        vec![
            "--config".into(),
            cfg.clone().into_os_string(),
            "--out".into(),
            out.as_os_str().to_owned(),
        ]
    };
    let out = critic(&refs(&args(&whole)), None);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let out = critic(&refs(&args(&old)), Some("iteration-logged:4"));
    assert!(!out.status.success());
    // What an older critic wrote: `Hopper`, meaning Gymnasium's.
    for file in walk(&old)
        .into_iter()
        .filter(|p| p.ends_with("config.toml"))
    {
        let text = std::fs::read_to_string(&file).unwrap();
        std::fs::write(
            &file,
            text.replace("env = \"gym:Hopper\"", "env = \"Hopper\""),
        )
        .unwrap();
    }
    for sums in walk(&old)
        .into_iter()
        .filter(|p| p.ends_with(critic::run::checksums::CHECKSUMS_FILE))
    {
        std::fs::remove_file(&sums).unwrap();
        critic::run::checksums::seal(sums.parent().unwrap()).unwrap();
    }
    let out = critic(&["--resume".as_ref(), old.as_os_str()], None);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(
        stderr.contains("resumes on the same Gymnasium env"),
        "{stderr}"
    );
    let rows = |run: &std::path::Path| {
        critic::run::progress::comparable_rows(&run.join("progress.csv")).unwrap()
    };
    assert_eq!(rows(&whole), rows(&old));
    let config = std::fs::read_to_string(old.join("config.toml")).unwrap();
    assert!(config.contains("env = \"gym:Hopper\""), "{config}");
}

/// Runs the binary from the source tree with `args`, killed at the `CRITIC_FAULT` point
/// `fault` if one is given.
fn critic_with_fault(args: &[&std::ffi::OsStr], fault: Option<&str>) -> std::process::Output {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_critic"));
    cmd.args(args)
        .current_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/.."));
    match fault {
        Some(f) => cmd.env(critic::fault::FAULT_ENV_VAR, f),
        None => cmd.env_remove(critic::fault::FAULT_ENV_VAR),
    };
    cmd.output().unwrap()
}

/// The arguments as `&OsStr`s.
fn refs(v: &[std::ffi::OsString]) -> Vec<&std::ffi::OsStr> {
    v.iter().map(|s| s.as_os_str()).collect()
}

/// Every file below `dir`.
fn walk(dir: &std::path::Path) -> Vec<std::path::PathBuf> {
    let mut files = Vec::new();
    for entry in std::fs::read_dir(dir).unwrap().flatten() {
        let path = entry.path();
        if path.is_dir() {
            files.extend(walk(&path));
        } else {
            files.push(path);
        }
    }
    files
}
