//! Committed results as they are made: a learning-rate study of tiny CartPole sweeps drawn by
//! `critic plot` (its figure and table, checked against the runs' own CSVs), collected with
//! scripts/collect-results.sh into a study folder that regenerates byte for byte
//! (scripts/check-results.sh, which fails once a figure is edited), and the table beside the
//! paper's numbers.

use std::path::{Path, PathBuf};
use std::process::Command;

mod binary;
use binary::critic;

/// Runs `bash scripts/NAME ARGS` from the repository root with this test's critic binary.
fn script(name: &str, args: &[&str], env: &[(&str, &Path)]) -> (i32, String, String) {
    let root = concat!(env!("CARGO_MANIFEST_DIR"), "/..");
    let mut cmd = Command::new("bash");
    cmd.arg(format!("{root}/scripts/{name}"))
        .args(args)
        .env("CRITIC_BIN", env!("CARGO_BIN_EXE_critic"));
    for (k, v) in env {
        cmd.env(k, v);
    }
    let out = cmd.output().unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into(),
        String::from_utf8_lossy(&out.stderr).into(),
    )
}

/// The last `eval_return` of a run folder's progress.csv, read here on its own.
fn final_eval(run: &Path) -> f64 {
    let text = std::fs::read_to_string(run.join("progress.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = header.iter().position(|c| *c == "eval_return").unwrap();
    lines
        .filter_map(|l| l.split(',').nth(col).and_then(|v| v.parse().ok()))
        .last()
        .unwrap()
}

/// `mean ± std (n)` as the summary writes it, with numpy's population std.
fn cell(values: &[f64]) -> String {
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    let std = (values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n).sqrt();
    format!("{mean:.1} ± {std:.1} ({})", values.len())
}

/// Tiny CartPole sweeps of VPG-5 and PPO, 2 seeds, at each learning rate of `lrs` (one sweep
/// per rate, as the study's commands), in `root/lr-RATE`.
fn lr_sweeps(root: &Path, lrs: &[&str]) -> Vec<PathBuf> {
    lrs.iter()
        .map(|lr| {
            let dir = root.join(format!("lr-{lr}"));
            let (code, stdout, stderr) = critic(&[
                "sweep",
                "--envs",
                "CartPole-v1",
                "--algos",
                "vpg:5,ppo",
                "--seeds",
                "1-2",
                "--total-steps",
                "2048",
                "--set",
                "num_steps=32",
                "--set",
                "eval_every=1024",
                "--set",
                "eval_episodes=2",
                "--set",
                &format!("policy_lr={lr}"),
                "--set",
                &format!("value_lr={lr}"),
                "--jobs",
                "2",
                "--no-plot",
                "--out",
                dir.to_str().unwrap(),
            ]);
            assert_eq!(code, 0, "{stdout}\n{stderr}");
            dir
        })
        .collect()
}

#[test]
fn a_learning_rate_study_is_drawn_tabled_collected_and_regenerated() {
    let tmp = tempfile::tempdir().unwrap();
    // CartPole's presets: VPG at 0.003, PPO at 0.0003.
    let lrs = ["0.0003", "0.003"];
    let sweeps = lr_sweeps(tmp.path(), &lrs);
    let plots = tmp.path().join("plots");
    let mut args = vec!["plot"];
    args.extend(sweeps.iter().map(|s| s.to_str().unwrap()));
    args.extend(["--out", plots.to_str().unwrap()]);
    let (code, stdout, stderr) = critic(&args);
    assert_eq!(code, 0, "{stdout}\n{stderr}");
    for ext in ["png", "svg"] {
        let f = plots.join(format!("lr_study.{ext}"));
        assert!(
            std::fs::metadata(&f).unwrap().len() > 1000,
            "{}",
            f.display()
        );
    }
    let svg = std::fs::read_to_string(plots.join("lr_study.svg")).unwrap();
    for text in [
        "VPG-5 (2 seeds)",
        "PPO (2 seeds)",
        "learning rate",
        "CartPole-v1",
    ] {
        assert!(svg.contains(text), "no `{text}` in lr_study.svg");
    }
    // The table: a row per algorithm, a column per rate, from the runs' own last evaluations.
    let summary = std::fs::read_to_string(plots.join("summary.md")).unwrap();
    assert!(
        summary.contains("### CartPole-v1\n\n| setting | 0.0003 | 0.003 |\n|---|---|---|\n"),
        "{summary}"
    );
    for (label, algo) in [("VPG-5", "vpg5"), ("PPO", "ppo")] {
        let cells: Vec<String> = sweeps
            .iter()
            .map(|s| {
                let finals: Vec<f64> = (1..=2)
                    .map(|seed| final_eval(&s.join(format!("runs/{algo}-CartPole-v1-seed{seed}"))))
                    .collect();
                cell(&finals)
            })
            .collect();
        let row = format!("| {label} | {} |\n", cells.join(" | "));
        assert!(summary.contains(&row), "no `{row}` in\n{summary}");
    }
    // The other figures show each algorithm at its preset's rate only, under its plain name;
    // the summary's tables keep every rate, as `lr=`.
    assert!(
        summary.contains("VPG-5 on CartPole-v1 at 0.003, PPO on CartPole-v1 at 0.0003"),
        "{summary}"
    );
    assert!(summary.contains("| VPG-5 lr=0.0003 |"), "{summary}");
    let eval = std::fs::read_to_string(plots.join("eval_return.svg")).unwrap();
    assert!(eval.contains("VPG-5 (2 seeds)") && eval.contains("PPO (2 seeds)"));
    assert!(
        !eval.contains("lr="),
        "eval_return.svg names learning rates"
    );

    // Collected into a study folder: config.toml and progress.csv.gz per finished run, and the
    // same figures and summary drawn from the compressed copy.
    let study = tmp.path().join("docs/lr");
    let mut args: Vec<&str> = sweeps.iter().map(|s| s.to_str().unwrap()).collect();
    args.extend(["--into", study.to_str().unwrap()]);
    let (code, stdout, stderr) = script("collect-results.sh", &args, &[]);
    assert_eq!(code, 0, "{stdout}\n{stderr}");
    assert!(stdout.contains("copied 4 finished runs"), "{stdout}");
    let run = study.join("runs/lr-0.003/ppo-CartPole-v1-seed2");
    let mut files: Vec<String> = std::fs::read_dir(&run)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    files.sort();
    assert_eq!(files, ["config.toml", "progress.csv.gz"]);
    for entry in std::fs::read_dir(&plots).unwrap() {
        let name = entry.unwrap().file_name();
        let a = std::fs::read(plots.join(&name)).unwrap();
        let b = std::fs::read(study.join(&name)).unwrap();
        assert!(a == b, "{name:?} from the collected runs differs");
    }

    // The check passes on it, skipping a folder of figures without run data, and fails once a
    // committed figure is edited.
    let docs = tmp.path().join("docs");
    std::fs::write(docs.join("summary.md"), "figures without runs\n").unwrap();
    let (code, stdout, stderr) = script("check-results.sh", &[], &[("RESULTS", &docs)]);
    assert_eq!(code, 0, "{stdout}\n{stderr}");
    assert!(stdout.contains("skipping"), "{stdout}");
    assert!(
        stdout.contains("1 study folders regenerate byte for byte"),
        "{stdout}"
    );
    let figure = study.join("eval_return.png");
    let mut bytes = std::fs::read(&figure).unwrap();
    let last = bytes.len() - 1;
    bytes[last] ^= 1;
    std::fs::write(&figure, bytes).unwrap();
    let (code, stdout, stderr) = script("check-results.sh", &[], &[("RESULTS", &docs)]);
    assert_eq!(code, 1, "{stdout}\n{stderr}");
    assert!(
        stderr.contains("eval_return.png is not what critic plot makes"),
        "{stderr}"
    );

    // A run that has not finished is left out of a collection, by name.
    let status = sweeps[0].join("runs/vpg5-CartPole-v1-seed1/status.json");
    let text = std::fs::read_to_string(&status).unwrap();
    std::fs::write(&status, text.replace("\"finished\"", "\"running\"")).unwrap();
    let again = tmp.path().join("again");
    let args = [
        sweeps[0].to_str().unwrap(),
        "--into",
        again.to_str().unwrap(),
    ];
    let (code, stdout, stderr) = script("collect-results.sh", &args, &[]);
    assert_eq!(code, 0, "{stdout}\n{stderr}");
    assert!(
        stdout.contains("left out 1 runs that have not finished: vpg5-CartPole-v1-seed1"),
        "{stdout}"
    );
    assert!(!again.join("runs/lr-0.0003/vpg5-CartPole-v1-seed1").exists());

    // With no run finished, nothing is drawn and no empty study folder is left.
    for run in std::fs::read_dir(sweeps[0].join("runs")).unwrap() {
        let status = run.unwrap().path().join("status.json");
        let text = std::fs::read_to_string(&status).unwrap();
        std::fs::write(&status, text.replace("\"finished\"", "\"running\"")).unwrap();
    }
    let none = tmp.path().join("none");
    let args = [
        sweeps[0].to_str().unwrap(),
        "--into",
        none.to_str().unwrap(),
    ];
    let (code, stdout, stderr) = script("collect-results.sh", &args, &[]);
    assert_eq!(code, 0, "{stdout}\n{stderr}");
    assert!(stdout.contains("no finished runs"), "{stdout}");
    assert!(!none.exists());
}

/// Hopper runs of the paper's settings (and one that is not), with progress.csv replaced by
/// evaluations at 1M and 5M env steps of known returns: `critic plot` tables them beside the
/// paper's numbers.
#[cfg(feature = "mujoco")]
#[test]
fn runs_of_the_papers_settings_sit_beside_its_table() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("sw");
    let (code, stdout, stderr) = critic(&[
        "sweep",
        "--envs",
        "Hopper",
        "--algos",
        "vpg:100,vpg:50,ppo",
        "--seeds",
        "1-2",
        // One iteration of the preset's batch: a paper setting keeps every preset key.
        "--total-steps",
        "2048",
        "--set",
        "gae_lambda=0.95,1.0",
        "--set",
        "eval_episodes=1",
        "--jobs",
        "2",
        "--no-plot",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{stdout}\n{stderr}");
    // Returns chosen per run: (at 1M, at 5M).
    let mut expected = std::collections::BTreeMap::<String, (Vec<f64>, Vec<f64>)>::new();
    for (i, entry) in std::fs::read_dir(dir.join("runs")).unwrap().enumerate() {
        let run = entry.unwrap().path();
        let name = run.file_name().unwrap().to_string_lossy().into_owned();
        let (early, late) = (100.0 * i as f64, 1000.0 + 37.0 * (i * i) as f64);
        std::fs::write(
            run.join("progress.csv"),
            format!("iteration,env_steps,eval_return\n1,1001472,{early}\n2,5001216,{late}\n"),
        )
        .unwrap();
        let setting = name.rsplit_once("-Hopper").unwrap().0.to_string();
        let e = expected.entry(setting).or_default();
        e.0.push(early);
        e.1.push(late);
    }
    let plots = tmp.path().join("plots");
    let (code, stdout, stderr) = critic(&[
        "plot",
        dir.to_str().unwrap(),
        "--out",
        plots.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{stdout}\n{stderr}");
    let summary = std::fs::read_to_string(plots.join("summary.md")).unwrap();
    let section = summary
        .split("## Beside the paper")
        .nth(1)
        .unwrap_or_else(|| panic!("no table beside the paper in\n{summary}"));
    let section = section.split("\n## ").next().unwrap();
    assert!(
        section.contains("| algorithm | GAE λ | critic at 1M | critic at 5M | paper at 5M |"),
        "{section}"
    );
    for (setting, algo, lambda, paper) in [
        (
            "vpg100-gae_lambda=0.95",
            "VPG-100",
            "0.95",
            "2601.57 ± 232.14 (5)",
        ),
        (
            "vpg100-gae_lambda=1.0",
            "VPG-100",
            "1.0",
            "2323.28 ± 436.24 (5)",
        ),
        ("ppo-gae_lambda=0.95", "PPO", "0.95", "1965.29 ± 478.14 (5)"),
        ("ppo-gae_lambda=1.0", "PPO", "1.0", "1611.46 ± 541.32 (5)"),
    ] {
        let (early, late) = &expected[setting];
        let row = format!(
            "| {algo} | {lambda} | {} | {} | {paper} |",
            cell(early),
            cell(late)
        );
        assert!(section.contains(&row), "no `{row}` in\n{section}");
    }
    // VPG-50 is not one of the paper's settings; Walker2d and HalfCheetah were not run.
    assert!(!section.contains("VPG-50"), "{section}");
    assert!(
        !section.contains("### Walker2d") && !section.contains("### HalfCheetah"),
        "{section}"
    );
}
