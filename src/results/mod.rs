//! Results across runs: reading run folders, grouping seeds of one setting, and the paper's
//! figures and table drawn from them (`critic plot`, and the end of `critic sweep`).
//!
//! A group is every run with the same env and the same config but for the seed, the budget,
//! and the keys that change only speed or bookkeeping ([`IGNORED_KEYS`]). Its label is the
//! algorithm's name (`VPG-50`, `PPO`), followed by the keys that tell it apart from the other
//! groups of that algorithm on that env or from its preset (`PPO epochs=1`); keys that every
//! group on an env sets away from its preset are named once, in the panel's title.

mod aggregate;
mod figures;
mod lr_study;
mod paper;
mod summary;

use std::path::{Path, PathBuf};

pub use aggregate::{Band, aggregate, first_at_or_after, mean_std, value_at};
pub use figures::{figure_names, figures};
pub use lr_study::{LR_FIGURE, LrLine, LrPoint, lr_figure, lr_lines};
pub use paper::{PAPER_ENVS, paper_row};
pub use summary::summary_markdown;

use crate::config::TrainConfig;
use crate::error::{RunFolderProblem, TrainError};
use crate::run::PROGRESS_FILE;
use crate::run::checkpoint::CONFIG_FILE;
use crate::sweep::{MANIFEST_FILE, Manifest};

/// Config keys that do not make runs different settings: the seed and budget, and keys that
/// change only speed, evaluation or files.
pub const IGNORED_KEYS: [&str; 11] = [
    "env",
    "seed",
    "total_steps",
    "env_threads",
    "overlap",
    "cpu_threads",
    "checkpoint_every",
    "tensorboard",
    "eval_every",
    "eval_episodes",
    "eval_max_episode_steps",
];

/// A run's `progress.csv` compressed with gzip, as committed under `docs/results` (read when the
/// folder has no `progress.csv`).
pub const PROGRESS_GZ_FILE: &str = "progress.csv.gz";

/// One run folder's config and `progress.csv`.
#[derive(Clone, Debug)]
pub struct RunData {
    /// The run folder.
    pub dir: PathBuf,
    /// Its `config.toml`.
    pub config: TrainConfig,
    columns: Vec<String>,
    rows: Vec<Vec<Option<f64>>>,
    /// See [`RunData::damaged_rows`].
    damaged_rows: Vec<usize>,
    /// See [`RunData::policy_steps_per_iteration`].
    policy_steps_per_iteration: u64,
}

impl RunData {
    /// The policy's gradient steps per iteration: from the config for VPG and PPO, from
    /// `status.json` for an update rule of your own (one if it does not say).
    pub fn policy_steps_per_iteration(&self) -> u64 {
        self.policy_steps_per_iteration
    }

    /// The rows of `progress.csv` (1 for the first after the header) that were left out
    /// because their number of fields is not the header's: a row cut short or torn would
    /// otherwise put its values under other columns.
    pub fn damaged_rows(&self) -> &[usize] {
        &self.damaged_rows
    }

    /// Reads a run folder's `config.toml` (which must have every key critic writes: an emptied
    /// one is an error, never read as the defaults) and `progress.csv` (or, without it,
    /// [`PROGRESS_GZ_FILE`]).
    pub fn load(dir: &Path) -> Result<Self, TrainError> {
        let config = TrainConfig::load_complete(&dir.join(CONFIG_FILE)).map_err(|e| {
            TrainError::run_folder(
                dir,
                RunFolderProblem::NotARunFolder,
                format!("{} is not a run folder: {e}", dir.display()),
            )
        })?;
        let text = read_progress(dir)?;
        Ok(Self::from_csv(dir, config, &text))
    }

    /// A run from its config and the text of its `progress.csv`.
    pub fn from_csv(dir: &Path, config: TrainConfig, csv: &str) -> Self {
        let mut lines = csv.lines();
        let columns: Vec<String> = lines
            .next()
            .unwrap_or_default()
            .split(',')
            .map(str::to_string)
            .collect();
        let mut damaged_rows = Vec::new();
        let mut rows = Vec::new();
        for (i, line) in lines.enumerate() {
            let fields: Vec<Option<f64>> = line.split(',').map(|f| f.parse::<f64>().ok()).collect();
            if fields.len() == columns.len() {
                rows.push(fields);
            } else {
                damaged_rows.push(i + 1);
            }
        }
        // Read once here: the figures ask for it per column.
        let policy_steps_per_iteration = match &config.algo {
            crate::Algo::Custom(_) => crate::run::read_status(dir)
                .and_then(|s| s.policy_steps_per_iteration)
                .unwrap_or(1),
            algo => algo.policy_steps(config.batch_size()),
        };
        Self {
            dir: dir.to_path_buf(),
            config,
            columns,
            rows,
            damaged_rows,
            policy_steps_per_iteration,
        }
    }

    /// The env's full id (`Hopper-v5`).
    pub fn env_id(&self) -> String {
        critic_envs::task_id(&self.config.env)
    }

    /// `(x, y)` for the rows where both columns are measured, in row order.
    pub fn series(&self, x: &str, y: &str) -> Vec<(f64, f64)> {
        let find = |name: &str| self.columns.iter().position(|c| c == name);
        let (Some(xi), Some(yi)) = (find(x), find(y)) else {
            return Vec::new();
        };
        self.rows
            .iter()
            .filter_map(|r| Some((r.get(xi).copied()??, r.get(yi).copied()??)))
            .collect()
    }

    /// `column` against the policy's gradient steps so far (iteration times
    /// [`crate::Algo::policy_steps`]).
    pub fn series_by_policy_steps(&self, column: &str) -> Vec<(f64, f64)> {
        let per = self.policy_steps_per_iteration() as f64;
        self.series("iteration", column)
            .into_iter()
            .map(|(i, y)| (i * per, y))
            .collect()
    }

    /// The last measured value of `column` (a run's final evaluation for `eval_return`).
    pub fn last_value(&self, column: &str) -> Option<f64> {
        self.series("env_steps", column).last().map(|p| p.1)
    }

    /// Env steps of the last row (0 without rows).
    pub fn env_steps(&self) -> f64 {
        self.series("env_steps", "env_steps")
            .last()
            .map_or(0.0, |p| p.0)
    }
}

/// The text of `dir`'s `progress.csv`, or of its [`PROGRESS_GZ_FILE`] when it has none.
fn read_progress(dir: &Path) -> Result<String, TrainError> {
    let csv = dir.join(PROGRESS_FILE);
    let gz = dir.join(PROGRESS_GZ_FILE);
    if csv.is_file() || !gz.is_file() {
        return std::fs::read_to_string(&csv).map_err(|e| TrainError::io("read", &csv, e));
    }
    let file = std::fs::File::open(&gz).map_err(|e| TrainError::io("read", &gz, e))?;
    let mut text = String::new();
    std::io::Read::read_to_string(&mut flate2::read::MultiGzDecoder::new(file), &mut text)
        .map_err(|e| {
            TrainError::corrupt(
                &gz,
                format!(
                    "cannot read {}: {e} (is it a gzip file? `gzip -t` checks it)",
                    gz.display()
                ),
            )
        })?;
    Ok(text)
}

/// The runs under `paths`: a sweep folder gives the runs of its manifest, a run folder gives
/// itself, and any other folder the run folders found below it (four levels deep at most).
/// Runs without a `progress.csv` (or [`PROGRESS_GZ_FILE`]) yet are left out.
pub fn collect_runs(paths: &[PathBuf]) -> Result<Vec<RunData>, TrainError> {
    let mut dirs = Vec::new();
    for path in paths {
        if !path.is_dir() {
            return Err(TrainError::run_folder(
                path,
                RunFolderProblem::NoRuns,
                format!(
                    "{} is not a folder; give sweep folders or run folders",
                    path.display()
                ),
            ));
        }
        let found = run_dirs(path, 4)?;
        if found.is_empty() {
            return Err(TrainError::run_folder(
                path,
                RunFolderProblem::NoRuns,
                format!(
                    "{} holds no runs (no {MANIFEST_FILE}, and no folder with {CONFIG_FILE} \
                     and {PROGRESS_FILE} or {PROGRESS_GZ_FILE})",
                    path.display()
                ),
            ));
        }
        for dir in found {
            if !dirs.contains(&dir) {
                dirs.push(dir);
            }
        }
    }
    dirs.iter().map(|d| RunData::load(d)).collect()
}

fn is_run_dir(dir: &Path) -> bool {
    dir.join(CONFIG_FILE).is_file()
        && (dir.join(PROGRESS_FILE).is_file() || dir.join(PROGRESS_GZ_FILE).is_file())
}

fn run_dirs(dir: &Path, depth: usize) -> Result<Vec<PathBuf>, TrainError> {
    let manifest = dir.join(MANIFEST_FILE);
    if manifest.is_file() {
        let text =
            std::fs::read_to_string(&manifest).map_err(|e| TrainError::io("read", &manifest, e))?;
        let m: Manifest = serde_json::from_str(&text).map_err(|e| {
            TrainError::corrupt(
                &manifest,
                format!("{} is not a sweep manifest: {e}", manifest.display()),
            )
        })?;
        return Ok(m
            .runs
            .iter()
            .map(|r| dir.join(&r.dir))
            .filter(|d| is_run_dir(d))
            .collect());
    }
    if is_run_dir(dir) {
        return Ok(vec![dir.to_path_buf()]);
    }
    if depth == 0 {
        return Ok(Vec::new());
    }
    let mut subdirs: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| TrainError::io("read", &dir, e))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_dir())
        .collect();
    subdirs.sort();
    let mut out = Vec::new();
    for sub in subdirs {
        out.extend(run_dirs(&sub, depth - 1)?);
    }
    Ok(out)
}

/// The seeds of one setting on one env.
#[derive(Clone, Debug, PartialEq)]
pub struct Group {
    /// The env's full id.
    pub env: String,
    /// The setting's label (`VPG-50`, `PPO epochs=1`).
    pub label: String,
    /// What every setting on this env holds away from its preset (`gae_lambda=1.0`): named
    /// once, in the panels' titles and the summary, rather than in each label.
    pub off_preset: Vec<String>,
    /// Indices of its runs in the slice given to [`group_runs`], in order of seed.
    pub runs: Vec<usize>,
}

/// The envs of `groups`, in order of first appearance.
pub fn envs_of(groups: &[Group]) -> Vec<&str> {
    let mut envs: Vec<&str> = Vec::new();
    for g in groups {
        if !envs.contains(&g.env.as_str()) {
            envs.push(&g.env);
        }
    }
    envs
}

/// A config as sorted dotted keys and TOML values, without [`IGNORED_KEYS`].
pub(super) type Identity = Vec<(String, String)>;

/// The config as dotted keys and TOML values, without [`IGNORED_KEYS`].
pub(super) fn identity(config: &TrainConfig) -> Identity {
    fn flatten(v: &toml::Value, path: String, out: &mut Vec<(String, String)>) {
        match v {
            toml::Value::Table(t) => {
                for (k, v) in t {
                    let p = if path.is_empty() {
                        k.clone()
                    } else {
                        format!("{path}.{k}")
                    };
                    flatten(v, p, out);
                }
            }
            other => out.push((path, other.to_string())),
        }
    }
    let mut out = Vec::new();
    flatten(
        &toml::Value::try_from(config).expect("config serialises to TOML"),
        String::new(),
        &mut out,
    );
    out.retain(|(k, _)| !IGNORED_KEYS.contains(&k.as_str()));
    out.sort();
    out
}

/// Keys a setting may hold away from its preset without it being worth saying: the budget
/// (a split group's `total_steps`, already in its label) and the backend.
const NOT_A_SETTING: [&str; 2] = ["total_steps", "device"];

/// The identity of `config`'s preset (its algorithm on its env, with VPG's value steps kept, as
/// they are in its name); `None` for an update rule of your own, which has no preset.
fn preset_identity(config: &TrainConfig) -> Option<Identity> {
    let mut preset = match &config.algo {
        crate::Algo::Custom(_) => return None,
        algo => TrainConfig::preset(algo.name(), &config.env).ok()?,
    };
    if let crate::Algo::Vpg(_) = config.algo {
        preset.algo = config.algo.clone();
    }
    Some(identity(&preset))
}

/// `key=value` words for `pairs` (the `algo.` prefix dropped): a `policy_lr` and `value_lr` of
/// the same value are written once, as `lr=0.001`.
fn words(pairs: &[(&str, &str)]) -> Vec<String> {
    let pairs: Vec<(&str, &str)> = pairs
        .iter()
        .map(|&(k, v)| (k.strip_prefix("algo.").unwrap_or(k), v))
        .collect();
    let value = |key: &str| pairs.iter().find(|(k, _)| *k == key).map(|kv| kv.1);
    let tied_lr = value("policy_lr").filter(|lr| value("value_lr") == Some(*lr));
    pairs
        .iter()
        .filter_map(|&(k, v)| match (k, tied_lr) {
            ("policy_lr", Some(lr)) => Some(format!("lr={lr}")),
            ("value_lr", Some(_)) => None,
            _ => Some(format!("{k}={v}")),
        })
        .collect()
}

/// The labels of the settings of one env (each its identity and a config of it), and what they
/// all share away from their presets.
///
/// A label is the algorithm's name (`VPG-50`, `PPO`), then each key whose value tells the
/// setting apart from the env's other settings of that algorithm, or from its own preset
/// (`PPO epochs=1`, `VPG-100 gae_lambda=1.0`). A key that every setting on the env holds at one
/// value away from its preset is left out of the labels and named once in the second list, for
/// the panel's title: the legend then shows only what tells its lines apart.
pub(super) fn label_settings(settings: &[(&Identity, &TrainConfig)]) -> (Vec<String>, Vec<String>) {
    let off_preset: Vec<Vec<&(String, String)>> = settings
        .iter()
        .map(|(id, config)| match preset_identity(config) {
            Some(preset) => id
                .iter()
                .filter(|kv| !NOT_A_SETTING.contains(&kv.0.as_str()) && !preset.contains(kv))
                .collect(),
            None => Vec::new(),
        })
        .collect();
    let shared: Vec<&(String, String)> = off_preset
        .first()
        .map(|first| {
            first
                .iter()
                .copied()
                .filter(|kv| off_preset.iter().all(|off| off.contains(kv)))
                .collect()
        })
        .unwrap_or_default();
    let labels = settings
        .iter()
        .zip(&off_preset)
        .map(|((id, config), off)| {
            let name = config.algo.display_name();
            let others: Vec<&Identity> = settings
                .iter()
                .filter(|(_, c)| c.algo.display_name() == name)
                .map(|(other, _)| *other)
                .collect();
            let differing: Vec<(&str, &str)> = id
                .iter()
                .filter(|kv| {
                    others.iter().any(|other| !other.contains(kv))
                        || (off.contains(kv) && !shared.contains(kv))
                })
                .map(|(k, v)| (k.as_str(), v.as_str()))
                .collect();
            std::iter::once(name)
                .chain(words(&differing))
                .collect::<Vec<_>>()
                .join(" ")
        })
        .collect();
    let shared: Vec<(&str, &str)> = shared
        .iter()
        .map(|(k, v)| (k.as_str(), v.as_str()))
        .collect();
    (labels, words(&shared))
}

/// A panel's title: the env, then what all its settings share away from their presets.
pub(super) fn env_title(env: &str, off_preset: &[String]) -> String {
    std::iter::once(env.to_string())
        .chain(off_preset.iter().cloned())
        .collect::<Vec<_>>()
        .join(" ")
}

/// Sorts settings as the paper does: VPG by K, then PPO, then rules of your own, then by label.
pub(super) fn setting_order(config: &TrainConfig) -> (u8, usize) {
    match &config.algo {
        crate::Algo::Vpg(v) => (0, v.value_steps),
        crate::Algo::Ppo(_) => (1, 0),
        crate::Algo::Custom(_) => (2, 0),
    }
}

/// Groups `runs` by env and setting (see the module's doc). Envs keep the order in which they
/// first appear; within an env, settings are ordered VPG by K, then PPO. Where one setting has
/// the same seed at two budgets, each budget is a setting of its own (`PPO total_steps=1000000`).
pub fn group_runs(runs: &[RunData]) -> Vec<Group> {
    let mut ids: Vec<Identity> = runs.iter().map(|r| identity(&r.config)).collect();
    // Two runs of one setting with the same seed at two budgets are one run trained twice (a
    // 1M study plotted beside a 5M sweep): that setting's budgets become settings of their own.
    let same_setting =
        |i: usize, j: usize| runs[i].env_id() == runs[j].env_id() && ids[i] == ids[j];
    let split: Vec<bool> = (0..runs.len())
        .map(|i| {
            let setting: Vec<&TrainConfig> = (0..runs.len())
                .filter(|&j| same_setting(i, j))
                .map(|j| &runs[j].config)
                .collect();
            setting.iter().any(|a| {
                setting
                    .iter()
                    .any(|b| a.seed == b.seed && a.total_steps != b.total_steps)
            })
        })
        .collect();
    for (i, id) in ids.iter_mut().enumerate().filter(|(i, _)| split[*i]) {
        id.push(("total_steps".into(), runs[i].config.total_steps.to_string()));
        id.sort();
    }
    let mut envs: Vec<String> = Vec::new();
    for r in runs {
        if !envs.contains(&r.env_id()) {
            envs.push(r.env_id());
        }
    }
    let mut groups = Vec::new();
    for env in envs {
        // Distinct settings on this env: (identity, run indices).
        let mut settings: Vec<(&Identity, Vec<usize>)> = Vec::new();
        for (i, _) in runs.iter().enumerate().filter(|(_, r)| r.env_id() == env) {
            match settings.iter_mut().find(|(id, _)| **id == ids[i]) {
                Some((_, members)) => members.push(i),
                None => settings.push((&ids[i], vec![i])),
            }
        }
        let configs: Vec<(&Identity, &TrainConfig)> = settings
            .iter()
            .map(|(id, members)| (*id, &runs[members[0]].config))
            .collect();
        let (labels, off_preset) = label_settings(&configs);
        let mut env_groups: Vec<((u8, usize), Group)> = settings
            .iter()
            .zip(labels)
            .map(|((_, members), label)| {
                let mut members = members.clone();
                members.sort_by_key(|&i| runs[i].config.seed);
                (
                    setting_order(&runs[members[0]].config),
                    Group {
                        env: env.clone(),
                        label,
                        off_preset: off_preset.clone(),
                        runs: members,
                    },
                )
            })
            .collect();
        env_groups.sort_by(|a, b| a.0.cmp(&b.0).then_with(|| a.1.label.cmp(&b.1.label)));
        groups.extend(env_groups.into_iter().map(|(_, g)| g));
    }
    groups
}

/// Draws every figure of [`figure_names`] (PNG and SVG) and writes `summary.md` into `out`, for
/// `runs`; the table reports evaluations at the budget and at each of `step_counts` that a run
/// reached. Where the runs hold a learning-rate study ([`lr_lines`]), it also draws
/// [`LR_FIGURE`], and the other figures show each of its lines at its preset's learning rate
/// only (`lr_study::curve_runs`). Returns the files written.
pub fn write_report(
    runs: &[RunData],
    out: &Path,
    step_counts: &[u64],
) -> Result<Vec<PathBuf>, TrainError> {
    std::fs::create_dir_all(out).map_err(|e| TrainError::io("create", &out, e))?;
    let groups = group_runs(runs);
    let lines = lr_lines(runs);
    let mut drawn = figures_of(runs, &lines);
    if !lines.is_empty() {
        drawn.push((LR_FIGURE.0, lr_figure(runs, &lines)));
    }
    let mut written = Vec::new();
    for (name, figure) in drawn {
        figure.write(out, name)?;
        written.push(out.join(format!("{name}.png")));
        written.push(out.join(format!("{name}.svg")));
    }
    let summary = out.join("summary.md");
    crate::run::checkpoint::write_durably(
        &summary,
        summary_markdown(runs, &groups, step_counts).as_bytes(),
    )?;
    written.push(summary);
    Ok(written)
}

/// The figures of [`figures`] for `runs`, less the runs of `lines` that
/// [`lr_study::curve_runs`] leaves out.
fn figures_of(runs: &[RunData], lines: &[LrLine]) -> Vec<(&'static str, crate::plot::Figure)> {
    if lines.is_empty() {
        return figures(runs, &group_runs(runs));
    }
    let kept: Vec<RunData> = lr_study::curve_runs(runs, lines)
        .into_iter()
        .map(|i| runs[i].clone())
        .collect();
    figures(&kept, &group_runs(&kept))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::algo::{Algo, Ppo, Vpg};

    fn run(env: &str, algo: Algo, seed: u64, edit: impl Fn(&mut TrainConfig)) -> RunData {
        let mut config = TrainConfig {
            env: env.into(),
            algo,
            seed,
            ..TrainConfig::default()
        };
        edit(&mut config);
        RunData::from_csv(Path::new("x"), config, "iteration,env_steps\n1,2048\n")
    }

    #[test]
    fn seeds_group_and_labels_name_what_differs() {
        let vpg = |k| Algo::Vpg(Vpg { value_steps: k });
        let ppo = |epochs| {
            Algo::Ppo(Ppo {
                epochs,
                ..Ppo::default()
            })
        };
        let runs = vec![
            run("Hopper", ppo(10), 2, |_| {}),
            run("Hopper", vpg(50), 1, |_| {}),
            run("Hopper-v5", vpg(50), 2, |c| c.total_steps = 7),
            run("Hopper", ppo(1), 1, |_| {}),
            run("Hopper", ppo(10), 1, |c| c.env_threads = 3),
            run("Hopper", vpg(1), 1, |_| {}),
            run("Walker2d", vpg(50), 1, |c| c.gae_lambda = 1.0),
        ];
        let groups = group_runs(&runs);
        let got: Vec<(&str, &str, Vec<usize>)> = groups
            .iter()
            .map(|g| (g.env.as_str(), g.label.as_str(), g.runs.clone()))
            .collect();
        assert_eq!(
            got,
            vec![
                ("Hopper-v5", "VPG-1", vec![5]),
                ("Hopper-v5", "VPG-50", vec![1, 2]),
                ("Hopper-v5", "PPO epochs=1", vec![3]),
                ("Hopper-v5", "PPO epochs=10", vec![4, 0]),
                ("Walker2d-v5", "VPG-50", vec![6]),
            ]
        );
    }

    #[test]
    fn a_seed_at_two_budgets_keeps_the_budgets_apart() {
        let vpg = Algo::Vpg(Vpg { value_steps: 50 });
        let ppo = Algo::Ppo(Ppo::default());
        let runs = vec![
            run("Hopper", vpg.clone(), 1, |c| c.total_steps = 1_000_000),
            run("Hopper", vpg.clone(), 1, |c| c.total_steps = 5_000_000),
            run("Hopper", vpg.clone(), 2, |c| c.total_steps = 1_000_000),
            // Other seeds at other budgets still make one setting.
            run("Hopper", ppo.clone(), 1, |c| c.total_steps = 1_000_000),
            run("Hopper", ppo, 2, |c| c.total_steps = 5_000_000),
        ];
        let got: Vec<(String, Vec<usize>)> = group_runs(&runs)
            .into_iter()
            .map(|g| (g.label, g.runs))
            .collect();
        assert_eq!(
            got,
            vec![
                ("VPG-50 total_steps=1000000".to_string(), vec![0, 2]),
                ("VPG-50 total_steps=5000000".to_string(), vec![1]),
                ("PPO".to_string(), vec![3, 4]),
            ]
        );
    }

    #[test]
    fn keys_away_from_the_preset_are_named_in_the_label_or_once_for_the_env() {
        let preset = |algo: &str, env: &str, seed, lambda| {
            let mut config = TrainConfig::preset(algo, env).unwrap();
            if algo == "vpg" {
                config.algo = Algo::Vpg(Vpg { value_steps: 100 });
            }
            config.seed = seed;
            config.gae_lambda = lambda;
            RunData::from_csv(
                Path::new("x"),
                config,
                "iteration,env_steps,eval_return\n1,2048,3\n",
            )
        };
        let runs = vec![
            // On Hopper, VPG-100 is alone but for its preset; PPO has two settings.
            preset("vpg", "Hopper", 1, 1.0),
            preset("ppo", "Hopper", 1, 0.95),
            preset("ppo", "Hopper", 1, 1.0),
            // On Walker2d every setting is at lambda 1.0: the panel says so, once.
            preset("vpg", "Walker2d", 1, 1.0),
            preset("ppo", "Walker2d", 1, 1.0),
            preset("ppo", "Walker2d", 2, 1.0),
        ];
        let groups = group_runs(&runs);
        let got: Vec<(&str, &str, Vec<String>)> = groups
            .iter()
            .map(|g| (g.env.as_str(), g.label.as_str(), g.off_preset.clone()))
            .collect();
        let shared = vec!["gae_lambda=1.0".to_string()];
        assert_eq!(
            got,
            vec![
                ("Hopper-v5", "VPG-100 gae_lambda=1.0", vec![]),
                ("Hopper-v5", "PPO gae_lambda=0.95", vec![]),
                ("Hopper-v5", "PPO gae_lambda=1.0", vec![]),
                ("Walker2d-v5", "VPG-100", shared.clone()),
                ("Walker2d-v5", "PPO", shared),
            ]
        );
        let eval = &figures(&runs, &groups)[0].1;
        let titles: Vec<&str> = eval.panels.iter().map(|p| p.title.as_str()).collect();
        assert_eq!(titles, ["Hopper-v5", "Walker2d-v5 gae_lambda=1.0"]);
        let md = summary_markdown(&runs, &groups, &[]);
        assert!(
            md.contains("Every run on Walker2d-v5 is set away from its preset (`configs/`) in: `gae_lambda=1.0`."),
            "{md}"
        );
        assert!(!md.contains("Every run on Hopper-v5"), "{md}");
    }

    #[test]
    fn series_skip_unmeasured_rows_and_count_policy_steps() {
        let config = TrainConfig {
            algo: Algo::Ppo(Ppo::default()),
            ..TrainConfig::default()
        };
        let csv = "iteration,env_steps,eval_return\n1,2048,\n2,4096,5.5\n3,6144,7\n";
        let r = RunData::from_csv(Path::new("x"), config, csv);
        assert_eq!(
            r.series("env_steps", "eval_return"),
            vec![(4096.0, 5.5), (6144.0, 7.0)]
        );
        // 10 epochs of 32 minibatches of 64 per iteration.
        assert_eq!(
            r.series_by_policy_steps("eval_return"),
            vec![(640.0, 5.5), (960.0, 7.0)]
        );
        assert_eq!(r.env_steps(), 6144.0);
        assert!(r.series("env_steps", "nope").is_empty());
    }
}
