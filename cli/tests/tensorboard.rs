//! The run folder's TensorBoard event file holds what `progress.csv` holds: checked with the
//! suite's own reader (every CRC), and with TensorBoard's own `EventAccumulator` in the venv.

#[path = "../../tests/support/skip.rs"]
mod skip;

use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;
use std::sync::atomic::AtomicBool;

use critic::TrainConfig;
use critic::run::progress::COLUMNS;
use critic::run::tensorboard::{find_event_file, read_events, tag_of};

fn config() -> TrainConfig {
    let mut c = TrainConfig::preset("ppo", "CartPole-v1").unwrap();
    c.num_envs = 4;
    c.num_steps = 64;
    c.total_steps = 6 * c.batch_size() as u64;
    c.eval_every = 2 * c.batch_size() as u64;
    c.eval_episodes = 1;
    c.checkpoint_every = 2 * c.batch_size() as u64;
    c
}

/// `tag -> [(step, value as f32)]` from `progress.csv`.
fn csv_scalars(run: &Path) -> BTreeMap<String, Vec<(i64, f32)>> {
    let text = std::fs::read_to_string(run.join("progress.csv")).unwrap();
    let mut out: BTreeMap<String, Vec<(i64, f32)>> = BTreeMap::new();
    for line in text.lines().skip(1) {
        let fields: Vec<&str> = line.split(',').collect();
        let step: i64 = fields[1].parse().unwrap();
        for (column, field) in COLUMNS.iter().zip(&fields) {
            if let (Some(tag), Ok(v)) = (tag_of(column), field.parse::<f64>()) {
                out.entry(tag.to_string())
                    .or_default()
                    .push((step, v as f32));
            }
        }
    }
    out
}

/// The same from the event file, with the suite's reader.
fn event_scalars(run: &Path) -> BTreeMap<String, Vec<(i64, f32)>> {
    let file = find_event_file(run).expect("an event file");
    let mut out: BTreeMap<String, Vec<(i64, f32)>> = BTreeMap::new();
    for event in read_events(&file).unwrap() {
        for (tag, v) in event.scalars {
            out.entry(tag).or_default().push((event.step, v));
        }
    }
    out
}

#[test]
fn the_event_file_holds_every_column_of_progress_csv() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    critic::run(&config(), &run, &AtomicBool::new(false), |_, _| {}).unwrap();
    let (csv, events) = (csv_scalars(&run), event_scalars(&run));
    assert!(csv.contains_key("charts/episodic_return") && csv.contains_key("losses/clipfrac"));
    assert!(csv.contains_key("charts/eval_return") && csv.contains_key("perf/steps_per_second"));
    assert_eq!(events, csv);
    let file = find_event_file(&run).unwrap();
    let all = read_events(&file).unwrap();
    assert_eq!(all[0].file_version.as_deref(), Some("brain.Event:2"));
    let config_text: Vec<&String> = all
        .iter()
        .flat_map(|e| {
            e.texts
                .iter()
                .filter(|(t, _)| t == "config")
                .map(|(_, x)| x)
        })
        .collect();
    assert_eq!(config_text.len(), 1);
    assert!(
        config_text[0].contains("name = \"ppo\""),
        "{}",
        config_text[0]
    );
}

#[test]
#[cfg_attr(
    not(feature = "fault-injection"),
    ignore = "needs --features fault-injection"
)]
fn a_killed_and_resumed_run_has_each_step_once() {
    use std::os::unix::process::ExitStatusExt;
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("c.toml");
    std::fs::write(&cfg, config().to_toml()).unwrap();
    let run = dir.path().join("run");
    let critic = |args: &[&str], fault: Option<&str>| {
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_critic"));
        cmd.args(args);
        match fault {
            Some(f) => cmd.env(critic::fault::FAULT_ENV_VAR, f),
            None => cmd.env_remove(critic::fault::FAULT_ENV_VAR),
        };
        cmd.output().unwrap()
    };
    let r = run.to_str().unwrap();
    let out = critic(
        &["--config", cfg.to_str().unwrap(), "--out", r],
        Some("iteration-logged:3"),
    );
    assert_eq!(out.status.signal(), Some(9));
    assert!(critic(&["--resume", r], None).status.success());
    let (csv, events) = (csv_scalars(&run), event_scalars(&run));
    let steps: Vec<i64> = events["charts/iteration"].iter().map(|(s, _)| *s).collect();
    assert_eq!(steps, vec![256, 512, 768, 1024, 1280, 1536]);
    assert_eq!(events, csv);
}

#[test]
fn tensorboard_off_writes_no_event_file() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    let c = TrainConfig {
        tensorboard: false,
        ..config()
    };
    critic::run(&c, &run, &AtomicBool::new(false), |_, _| {}).unwrap();
    assert!(find_event_file(&run).is_none());
}

/// TensorBoard's own reader, from the venv of requirements.txt.
#[test]
fn tensorboards_event_accumulator_reads_the_same_scalars() {
    let venv = std::env::var("CRITIC_VENV")
        .unwrap_or_else(|_| format!("{}/../.venv", env!("CARGO_MANIFEST_DIR")));
    let python = Path::new(&venv).join("bin/python");
    let has_tensorboard = python.is_file()
        && Command::new(&python)
            .args(["-c", "import tensorboard"])
            .status()
            .is_ok_and(|s| s.success());
    // scripts/test.sh sets CRITIC_VENV after installing requirements.txt: then TensorBoard
    // must be there. Only a bare `cargo test` without a venv skips.
    if std::env::var_os("CRITIC_VENV").is_some() {
        assert!(
            has_tensorboard,
            "CRITIC_VENV={venv} has no tensorboard: run scripts/setup-python.sh"
        );
    }
    if !has_tensorboard {
        skip::skipped(
            "tensorboard",
            "tensorboards_event_accumulator_reads_the_same_scalars",
            &format!("no venv with tensorboard at {venv} (run bash scripts/setup-python.sh)"),
        );
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    critic::run(&config(), &run, &AtomicBool::new(false), |_, _| {}).unwrap();
    let script = r#"
import json, sys
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator
acc = EventAccumulator(sys.argv[1], size_guidance={"scalars": 0, "tensors": 0})
acc.Reload()
out = {t: [[e.step, e.value] for e in acc.Scalars(t)] for t in acc.Tags()["scalars"]}
texts = acc.Tags()["tensors"]
print(json.dumps({"scalars": out, "tensors": texts}))
"#;
    let out = Command::new(&python)
        .args(["-c", script])
        .arg(&run)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let parsed: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let csv = csv_scalars(&run);
    let scalars = parsed["scalars"].as_object().unwrap();
    assert_eq!(
        scalars.keys().cloned().collect::<Vec<_>>(),
        csv.keys().cloned().collect::<Vec<_>>()
    );
    for (tag, points) in &csv {
        let tb: Vec<(i64, f32)> = scalars[tag]
            .as_array()
            .unwrap()
            .iter()
            .map(|p| (p[0].as_i64().unwrap(), p[1].as_f64().unwrap() as f32))
            .collect();
        assert_eq!(&tb, points, "{tag}");
    }
    assert!(
        parsed["tensors"]
            .as_array()
            .unwrap()
            .iter()
            .any(|t| t == "config"),
        "{parsed}"
    );
}
