//! A whole training run with a run folder: what the CLI does, callable from a library.
//!
//! The run folder holds `config.toml` (the resolved config), `spaces.json`, `progress.csv`
//! (one row per iteration), `learning_curve.svg` (training and evaluation returns against env
//! steps), and the checkpoint files of [`crate::checkpoint`], written every
//! `checkpoint_every` env steps, at the end, when the run is stopped, and when an env fails.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use critic_envs::wrappers::ClipAction;

use crate::checkpoint::{Spaces, save_spaces};
use crate::config::TrainConfig;
use crate::logger::CsvLogger;
use crate::plot::{Series, line_plot_svg};
use crate::trainer::{IterationStats, TrainError, Trainer};

/// How a run ended.
#[derive(Clone, Debug, PartialEq)]
pub struct RunSummary {
    /// The run folder.
    pub out_dir: PathBuf,
    /// Iterations done.
    pub iterations: u64,
    /// Env steps taken.
    pub env_steps: u64,
    /// Whether the run was stopped before `total_steps`.
    pub stopped_early: bool,
    /// Mean return of the last (up to) 20 training episodes.
    pub recent_return: Option<f64>,
}

/// A fresh folder name under `root` for a run: `ALGO-ENV-seedSEED`, with `-2`, `-3`, ... added
/// when that exists, so an earlier run is never overwritten.
pub fn fresh_run_dir(root: &Path, config: &TrainConfig) -> PathBuf {
    let base = format!(
        "{}-{}-seed{}",
        config.algo.name(),
        critic_envs::resolve_id(&config.env),
        config.seed
    );
    let mut dir = root.join(&base);
    let mut k = 2;
    while dir.exists() {
        dir = root.join(format!("{base}-{k}"));
        k += 1;
    }
    dir
}

/// Trains `config` into the folder `out_dir`, which must not hold an earlier run. Calls
/// `on_iteration` after each iteration; stops cleanly (saving a checkpoint) once `stop` is set.
pub fn run(
    config: &TrainConfig,
    out_dir: &Path,
    stop: &AtomicBool,
    mut on_iteration: impl FnMut(&Trainer, &IterationStats),
) -> Result<RunSummary, TrainError> {
    config.validate()?;
    if out_dir.join("progress.csv").exists() || out_dir.join("config.toml").exists() {
        return Err(TrainError::Io(format!(
            "{} already holds a run; choose another --out folder (critic never overwrites a run)",
            out_dir.display()
        )));
    }
    let envs = critic_envs::make_vec(&config.env, config.num_envs)?;
    let eval_env = Box::new(ClipAction::new(critic_envs::make(&config.env)?));
    let spaces = Spaces {
        observation: envs.observation_space().clone(),
        action: envs.action_space().clone(),
    };
    let mut trainer =
        Trainer::new(config.clone(), envs, config.device.device())?.with_eval_env(eval_env);

    std::fs::create_dir_all(out_dir)
        .map_err(|e| TrainError::Io(format!("cannot create {}: {e}", out_dir.display())))?;
    let config_path = out_dir.join("config.toml");
    critic_envs::write_atomically(&config_path, config.to_toml().as_bytes())
        .map_err(|e| TrainError::Io(format!("cannot write {}: {e}", config_path.display())))?;
    save_spaces(out_dir, &spaces)?;
    let mut log = CsvLogger::create(&out_dir.join("progress.csv"))?;

    let start = Instant::now();
    let mut stopped_early = false;
    let mut curves = Curves::default();
    while !trainer.is_done() {
        if stop.load(Ordering::SeqCst) {
            stopped_early = true;
            break;
        }
        let stats = match trainer.iteration() {
            Ok(stats) => stats,
            Err(e) => {
                // Keep what was learnt up to the failure, then report it.
                trainer.save_checkpoint(out_dir)?;
                curves.save(out_dir, config)?;
                return Err(e);
            }
        };
        log.write(&stats, start.elapsed().as_secs_f64())?;
        curves.add(&stats);
        if crate::trainer::crossed(
            stats.env_steps,
            config.batch_size() as u64,
            config.checkpoint_every,
        ) {
            trainer.save_checkpoint(out_dir)?;
            curves.save(out_dir, config)?;
        }
        on_iteration(&trainer, &stats);
    }
    trainer.save_checkpoint(out_dir)?;
    curves.save(out_dir, config)?;
    Ok(RunSummary {
        out_dir: out_dir.to_path_buf(),
        iterations: trainer.iterations_done(),
        env_steps: trainer.env_steps(),
        stopped_early,
        recent_return: trainer.recent_return(),
    })
}

/// The learning curves of a run, plotted into `learning_curve.svg`.
#[derive(Default)]
struct Curves {
    train: Vec<(f64, f64)>,
    eval: Vec<(f64, f64)>,
}

impl Curves {
    fn add(&mut self, stats: &IterationStats) {
        let x = stats.env_steps as f64;
        if let Some(r) = stats.episode_return {
            self.train.push((x, r));
        }
        if let Some(e) = &stats.eval {
            self.eval.push((x, e.mean_return));
        }
    }

    fn save(&self, dir: &Path, config: &TrainConfig) -> Result<(), TrainError> {
        let title = format!(
            "{} on {} (seed {})",
            config.algo.name(),
            config.env,
            config.seed
        );
        let svg = line_plot_svg(
            &title,
            "env steps",
            "episode return",
            &[
                Series {
                    label: "training episodes (mean per iteration)",
                    color: "#1f77b4",
                    points: &self.train,
                },
                Series {
                    label: "deterministic evaluation",
                    color: "#d62728",
                    points: &self.eval,
                },
            ],
        );
        let path = dir.join("learning_curve.svg");
        critic_envs::write_atomically(&path, svg.as_bytes())
            .map_err(|e| TrainError::Io(format!("cannot write {}: {e}", path.display())))
    }
}
