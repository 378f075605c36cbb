//! Sweeps: a grid of runs (envs x algorithm settings x `--set` values x seeds), each with its
//! own config, and the manifest (`sweep.json`) that names them.
//!
//! This module only plans: it turns a [`Grid`] into [`PlannedRun`]s. `critic sweep` starts
//! them as processes, and `critic::results` (feature `plots`) reads what they wrote.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::algo::{Algo, Vpg};
use crate::config::{ConfigError, TrainConfig, default_algo};

/// The manifest of a sweep folder.
pub const MANIFEST_FILE: &str = "sweep.json";
/// The folder of a sweep that holds its run folders.
pub const RUNS_DIR: &str = "runs";
/// The folder of a sweep that holds each run's config.
pub const CONFIGS_DIR: &str = "configs";
/// The folder of a sweep that holds each run's output (stdout and stderr).
pub const LOGS_DIR: &str = "logs";

/// Keys `--set` refuses: the grid's own axes say them.
const AXIS_KEYS: [(&str, &str); 4] = [
    ("env", "--envs"),
    ("seed", "--seeds"),
    ("total_steps", "--total-steps"),
    ("algo.name", "--algos"),
];

/// One `--set KEY=V1,V2` axis: a config key and the values (TOML text) it takes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SetAxis {
    /// The key as given: a top-level key (`gae_lambda`), an algorithm key (`epochs`, which
    /// means `algo.epochs`) or a dotted path (`critic.hidden`).
    pub key: String,
    /// Its values, as TOML (`0.95`, `true`, `[64, 64]`); a bare word is a string.
    pub values: Vec<String>,
}

impl SetAxis {
    /// Parses `KEY=V1,V2,...` (commas inside brackets belong to a value: `hidden=[64,64],[32]`).
    pub fn parse(arg: &str) -> Result<Self, ConfigError> {
        let bad = |why: &str| {
            ConfigError::Invalid(format!(
                "--set `{arg}`: {why}; write it as KEY=V1,V2 (for example --set gae_lambda=0.95,1.0)"
            ))
        };
        let (key, values) = arg.split_once('=').ok_or_else(|| bad("no `=`"))?;
        let key = key.trim();
        if key.is_empty() {
            return Err(bad("no key before `=`"));
        }
        let mut out = Vec::new();
        let (mut depth, mut current) = (0i32, String::new());
        for c in values.chars() {
            match c {
                '[' | '{' => depth += 1,
                ']' | '}' => depth -= 1,
                ',' if depth == 0 => {
                    out.push(std::mem::take(&mut current).trim().to_string());
                    continue;
                }
                _ => {}
            }
            current.push(c);
        }
        out.push(current.trim().to_string());
        if out.iter().any(String::is_empty) {
            return Err(bad("an empty value"));
        }
        Ok(Self {
            key: key.to_string(),
            values: out,
        })
    }
}

/// What a sweep runs: every combination of its axes, for every seed.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Grid {
    /// Env names as `--env` takes them.
    pub envs: Vec<String>,
    /// Algorithm settings: `vpg:K` (VPG with K value steps), `vpg` (the preset's K), `ppo`.
    pub algos: Vec<String>,
    /// Run seeds.
    pub seeds: Vec<u64>,
    /// Env steps per run (`None`: each preset's own budget).
    pub total_steps: Option<u64>,
    /// The `--set` axes, in the order given.
    pub sets: Vec<SetAxis>,
}

/// A config and the `--set` values that made it.
type Combination = (TrainConfig, BTreeMap<String, String>);

/// One run of a sweep: its folder name and config.
#[derive(Clone, Debug, PartialEq)]
pub struct PlannedRun {
    /// Folder name, also the name of its config and log: `vpg50-gae_lambda=1.0-Hopper-v5-seed1`
    /// (the values of the `--set` axes that have several).
    pub name: String,
    /// The `--set` values this run takes (keys as given).
    pub sets: BTreeMap<String, String>,
    /// Its complete config.
    pub config: TrainConfig,
}

/// The manifest of a sweep folder: the grid and the runs it expands to.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// The grid the runs came from; a rerun must ask for the same.
    pub grid: Grid,
    /// The runs, in the order they are started.
    pub runs: Vec<ManifestRun>,
    /// The Slurm job arrays submitted for the runs (`critic sweep --launcher slurm`), oldest
    /// first.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub slurm_jobs: Vec<SlurmJob>,
}

/// One job array submitted to Slurm for some of a sweep's runs.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct SlurmJob {
    /// The job id `sbatch` gave.
    pub job_id: String,
    /// The runs it holds, by index in [`Manifest::runs`] (its array task ids).
    pub runs: Vec<usize>,
    /// Its batch script, relative to the sweep folder.
    pub script: String,
}

/// One run as the manifest lists it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ManifestRun {
    /// Its name (see [`PlannedRun::name`]).
    pub name: String,
    /// Its env, as resolved (`Hopper-v5`).
    pub env: String,
    /// Its algorithm setting (`VPG-50`, `PPO`).
    pub algo: String,
    /// Its seed.
    pub seed: u64,
    /// The `--set` values it takes.
    pub sets: BTreeMap<String, String>,
    /// Its run folder, relative to the sweep folder.
    pub dir: String,
    /// Its config file, relative to the sweep folder.
    pub config: String,
}

/// Seeds from `1-5`, `1,2,7` or a mix (`1-3,10`), in order and without repeats.
pub fn parse_seeds(spec: &str) -> Result<Vec<u64>, ConfigError> {
    let bad = |why: String| {
        ConfigError::Invalid(format!(
            "--seeds `{spec}`: {why}; write seeds as 1-5, 1,2,7 or 1-3,10"
        ))
    };
    let number = |s: &str| {
        s.trim()
            .parse::<u64>()
            .map_err(|_| bad(format!("`{}` is not a seed (a whole number)", s.trim())))
    };
    let mut seeds = Vec::new();
    for part in spec.split(',') {
        let (lo, hi) = match part.split_once('-') {
            Some((a, b)) => (number(a)?, number(b)?),
            None => (number(part)?, number(part)?),
        };
        if lo > hi {
            return Err(bad(format!("the range `{}` runs backwards", part.trim())));
        }
        if hi - lo >= 10_000 {
            return Err(bad(format!(
                "the range `{}` holds over 10,000 seeds",
                part.trim()
            )));
        }
        for s in lo..=hi {
            if !seeds.contains(&s) {
                seeds.push(s);
            }
        }
    }
    Ok(seeds)
}

/// The algorithm of `vpg:K`, `vpg` (with `None`: keep the preset's K) or `ppo`.
fn parse_algo(spec: &str) -> Result<(&'static str, Option<usize>), ConfigError> {
    let bad = || {
        ConfigError::Invalid(format!(
            "--algos: unknown setting `{spec}`; use vpg:K (K value steps, e.g. vpg:50), vpg or ppo"
        ))
    };
    match spec.trim().split_once(':') {
        None if spec.trim() == "vpg" => Ok(("vpg", None)),
        None if spec.trim() == "ppo" => Ok(("ppo", None)),
        Some(("vpg", k)) => match k.trim().parse::<usize>() {
            Ok(k) if k >= 1 => Ok(("vpg", Some(k))),
            _ => Err(ConfigError::Invalid(format!(
                "--algos `{spec}`: K must be a whole number of value steps, at least 1 (vpg:50)"
            ))),
        },
        _ => Err(bad()),
    }
}

/// `config` with `key` set to `value` (TOML text; a bare word is a string). `None` when the key
/// belongs to the other algorithm only (`epochs` for a VPG run): the axis does not apply.
pub fn with_key(
    config: &TrainConfig,
    key: &str,
    value: &str,
) -> Result<Option<TrainConfig>, ConfigError> {
    if let Some((_, flag)) = AXIS_KEYS.iter().find(|(k, _)| *k == key) {
        return Err(ConfigError::Invalid(format!(
            "--set {key}: the sweep's {flag} sets it; use that instead"
        )));
    }
    let mut table = toml::Value::try_from(config).expect("config serialises to TOML");
    let path: Vec<String> = if key.contains('.') {
        key.split('.').map(str::to_string).collect()
    } else if table.get(key).is_some() {
        vec![key.to_string()]
    } else {
        vec!["algo".to_string(), key.to_string()]
    };
    let exists = |t: &toml::Value| path.iter().try_fold(t, |v, p| v.get(p)).is_some();
    if !exists(&table) {
        let elsewhere = ["vpg", "ppo"].iter().any(|name| {
            let mut other = config.clone();
            other.algo = default_algo(name).expect("known algo");
            exists(&toml::Value::try_from(&other).expect("config serialises to TOML"))
        });
        if elsewhere {
            return Ok(None);
        }
        return Err(ConfigError::Invalid(format!(
            "--set: unknown config key `{key}`; `critic --print-config` lists the keys (an algorithm's own keys, such as epochs, may be given without `algo.`)"
        )));
    }
    let parsed = toml::from_str::<toml::Table>(&format!("v = {value}"))
        .ok()
        .and_then(|mut t| t.remove("v"))
        .unwrap_or_else(|| toml::Value::String(value.to_string()));
    let (last, parents) = path.split_last().expect("a key has a part");
    let slot = parents
        .iter()
        .try_fold(&mut table, |v, p| v.get_mut(p))
        .and_then(|v| v.as_table_mut())
        .expect("the key exists");
    slot.insert(last.clone(), parsed);
    let config: TrainConfig = table.try_into().map_err(|e: toml::de::Error| {
        ConfigError::Invalid(format!("--set {key}={value}: {}", e.message()))
    })?;
    Ok(Some(config))
}

/// A value as it may stand in a folder name.
fn file_safe(value: &str) -> String {
    value
        .chars()
        .map(|c| match c {
            'a'..='z' | 'A'..='Z' | '0'..='9' | '.' | '-' | '_' | '+' => c,
            _ => '_',
        })
        .collect()
}

impl Grid {
    /// Every run of the grid, seed by seed (all settings of the first seed come first, so a
    /// partial sweep already covers every setting), each config checked. Combinations that an
    /// axis does not apply to (PPO's `epochs` on a VPG run) are one run, not several.
    pub fn runs(&self) -> Result<Vec<PlannedRun>, ConfigError> {
        if self.envs.is_empty() || self.algos.is_empty() || self.seeds.is_empty() {
            return Err(ConfigError::Invalid(
                "a sweep needs at least one env (--envs), algorithm (--algos) and seed (--seeds)"
                    .into(),
            ));
        }
        let mut runs: Vec<PlannedRun> = Vec::new();
        let mut applied = std::collections::BTreeSet::new();
        for &seed in &self.seeds {
            for env in &self.envs {
                for spec in &self.algos {
                    let (algo, k) = parse_algo(spec)?;
                    let mut base = TrainConfig::preset(algo, env)?;
                    if let Some(k) = k {
                        base.algo = Algo::Vpg(Vpg { value_steps: k });
                    }
                    base.seed = seed;
                    if let Some(steps) = self.total_steps {
                        base.total_steps = steps;
                    }
                    for (config, sets) in self.combinations(base, &mut applied)? {
                        let mut name = config.algo.label();
                        // An axis of one value is a fixed override: it tells no run apart.
                        for (k, v) in sets.iter().filter(|(k, _)| self.varies(k)) {
                            name.push_str(&format!("-{}={}", file_safe(k), file_safe(v)));
                        }
                        name.push_str(&format!(
                            "-{}-seed{seed}",
                            file_safe(&critic_envs::resolve_id(env))
                        ));
                        config.validate().map_err(|e| {
                            let sets: Vec<String> =
                                sets.iter().map(|(k, v)| format!("{k}={v}")).collect();
                            ConfigError::Invalid(format!(
                                "the run {name} ({spec} on {env}{}) cannot run: {e}",
                                if sets.is_empty() {
                                    String::new()
                                } else {
                                    format!(", --set {}", sets.join(" --set "))
                                }
                            ))
                        })?;
                        if !runs.iter().any(|r| r.name == name) {
                            runs.push(PlannedRun { name, sets, config });
                        }
                    }
                }
            }
        }
        if let Some(axis) = self.sets.iter().find(|a| !applied.contains(&a.key)) {
            return Err(ConfigError::Invalid(format!(
                "--set {}={} applies to none of the runs: no algorithm of --algos {} has the key \
                 `{}` (`epochs`, `minibatch_size` and `clip_epsilon` are PPO's, `value_steps` \
                 VPG's); remove it, or add an algorithm that has it",
                axis.key,
                axis.values.join(","),
                self.algos.join(","),
                axis.key
            )));
        }
        Ok(runs)
    }

    /// Whether the `--set` axis of `key` has more than one value.
    fn varies(&self, key: &str) -> bool {
        self.sets.iter().any(|a| a.key == key && a.values.len() > 1)
    }

    /// `base` with every combination of the `--set` axes that apply to it.
    /// Adds to `applied` the keys of the axes that apply to it.
    fn combinations(
        &self,
        base: TrainConfig,
        applied: &mut std::collections::BTreeSet<String>,
    ) -> Result<Vec<Combination>, ConfigError> {
        let mut out = vec![(base, BTreeMap::new())];
        for axis in &self.sets {
            let mut next = Vec::new();
            for (config, sets) in &out {
                for value in &axis.values {
                    match with_key(config, &axis.key, value)? {
                        Some(c) => {
                            applied.insert(axis.key.clone());
                            let mut s = sets.clone();
                            s.insert(axis.key.clone(), value.clone());
                            next.push((c, s));
                        }
                        None => {
                            next.push((config.clone(), sets.clone()));
                            break;
                        }
                    }
                }
            }
            out = next;
        }
        Ok(out)
    }

    /// The manifest of these runs.
    pub fn manifest(&self, runs: &[PlannedRun]) -> Manifest {
        Manifest {
            slurm_jobs: Vec::new(),
            grid: self.clone(),
            runs: runs
                .iter()
                .map(|r| ManifestRun {
                    name: r.name.clone(),
                    env: critic_envs::resolve_id(&r.config.env),
                    algo: r.config.algo.display_name(),
                    seed: r.config.seed,
                    sets: r.sets.clone(),
                    dir: format!("{RUNS_DIR}/{}", r.name),
                    config: format!("{CONFIGS_DIR}/{}.toml", r.name),
                })
                .collect(),
        }
    }

    /// A short stable name for the default sweep folder: `sweep-` and 8 hex digits of a hash
    /// of the grid (FNV-1a of its JSON), the same for the same command.
    pub fn default_folder_name(&self) -> String {
        let json = serde_json::to_string(self).expect("grid serialises");
        let hash = json.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
            (h ^ b as u64).wrapping_mul(0x0100_0000_01b3)
        });
        format!("sweep-{:08x}", hash >> 32)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid() -> Grid {
        Grid {
            envs: vec!["CartPole-v1".into(), "Pendulum-v1".into()],
            algos: vec!["vpg:1".into(), "vpg:10".into(), "ppo".into()],
            seeds: vec![1, 2],
            total_steps: Some(4096),
            sets: vec![],
        }
    }

    #[test]
    fn an_axis_that_applies_to_no_run_and_a_run_that_cannot_run_are_named() {
        let vpg_only = Grid {
            algos: vec!["vpg:1".into(), "vpg:10".into()],
            sets: vec![SetAxis::parse("epochs=1,10").unwrap()],
            ..grid()
        };
        let err = vpg_only.runs().unwrap_err().to_string();
        assert!(
            err.contains("--set epochs=1,10 applies to none of the runs")
                && err.contains("vpg:1,vpg:10"),
            "{err}"
        );
        let bad = Grid {
            sets: vec![SetAxis::parse("num_steps=32,0").unwrap()],
            ..grid()
        };
        let err = bad.runs().unwrap_err().to_string();
        assert!(
            err.contains("the run vpg1-num_steps=0-CartPole-v1-seed1")
                && err.contains("--set num_steps=0"),
            "{err}"
        );
    }

    #[test]
    fn seeds_take_ranges_and_lists() {
        assert_eq!(parse_seeds("1-5").unwrap(), vec![1, 2, 3, 4, 5]);
        assert_eq!(parse_seeds("3,1-2,3").unwrap(), vec![3, 1, 2]);
        for bad in ["", "a", "5-1", "1-", "1-100000"] {
            assert!(parse_seeds(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn set_values_split_outside_brackets() {
        let axis = SetAxis::parse("critic.hidden=[64, 64],[32]").unwrap();
        assert_eq!(axis.key, "critic.hidden");
        assert_eq!(axis.values, vec!["[64, 64]", "[32]"]);
        assert!(SetAxis::parse("gae_lambda").is_err());
        assert!(SetAxis::parse("gae_lambda=0.9,").is_err());
    }

    #[test]
    fn the_grid_expands_seed_by_seed_with_presets() {
        let runs = grid().runs().unwrap();
        let names: Vec<&str> = runs.iter().map(|r| r.name.as_str()).collect();
        assert_eq!(names.len(), 12);
        assert_eq!(
            &names[..3],
            &[
                "vpg1-CartPole-v1-seed1",
                "vpg10-CartPole-v1-seed1",
                "ppo-CartPole-v1-seed1"
            ]
        );
        assert_eq!(names[11], "ppo-Pendulum-v1-seed2");
        let r = &runs[1];
        assert_eq!((r.config.seed, r.config.total_steps), (1, 4096));
        assert_eq!(r.config.algo, Algo::Vpg(Vpg { value_steps: 10 }));
        // The preset's own settings are kept (CartPole's learning rates, say).
        let preset = TrainConfig::preset("vpg", "CartPole-v1").unwrap();
        assert_eq!(r.config.policy_lr, preset.policy_lr);
    }

    #[test]
    fn set_axes_multiply_only_where_they_apply() {
        let mut g = grid();
        g.envs.truncate(1);
        g.seeds.truncate(1);
        g.sets = vec![
            SetAxis::parse("gae_lambda=0.95,1").unwrap(),
            SetAxis::parse("epochs=1,10").unwrap(),
        ];
        let runs = g.runs().unwrap();
        // 2 VPG settings x 2 lambdas, and PPO x 2 lambdas x 2 epoch counts.
        assert_eq!(runs.len(), 8);
        let ppo = runs
            .iter()
            .find(|r| r.name == "ppo-epochs=1-gae_lambda=1-CartPole-v1-seed1")
            .unwrap();
        assert_eq!(ppo.config.gae_lambda, 1.0);
        match &ppo.config.algo {
            Algo::Ppo(p) => assert_eq!(p.epochs, 1),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn an_axis_of_one_value_overrides_without_naming() {
        let mut g = grid();
        g.sets = vec![SetAxis::parse("num_steps=32").unwrap()];
        let runs = g.runs().unwrap();
        assert_eq!(runs[0].name, "vpg1-CartPole-v1-seed1");
        assert!(runs.iter().all(|r| r.config.num_steps == 32));
        assert_eq!(runs[0].sets["num_steps"], "32");
    }

    #[test]
    fn bad_sets_say_what_is_wrong() {
        let c = TrainConfig::default();
        let err = |k: &str, v: &str| with_key(&c, k, v).unwrap_err().to_string();
        assert!(err("gae_lamda", "1").contains("unknown config key `gae_lamda`"));
        assert!(err("seed", "1").contains("--seeds"));
        assert!(err("gae_lambda", "fast").contains("gae_lambda"));
        let mut g = grid();
        g.sets = vec![SetAxis::parse("gae_lambda=2").unwrap()];
        assert!(g.runs().unwrap_err().to_string().contains("gae_lambda"));
        g.sets.clear();
        g.algos = vec!["a2c".into()];
        assert!(g.runs().unwrap_err().to_string().contains("a2c"));
    }

    #[test]
    fn the_folder_name_follows_the_grid() {
        let mut g = grid();
        let a = g.default_folder_name();
        assert_eq!(a, grid().default_folder_name());
        g.seeds.push(3);
        assert_ne!(a, g.default_folder_name());
    }
}
