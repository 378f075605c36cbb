//! A whole training run with a run folder: what the CLI does, callable from a library.
//!
//! The run folder holds:
//! - `config.toml`: the resolved config, the run's identity (a resume must match it);
//! - `spaces.json`: the observation and action spaces;
//! - `progress.csv`: one row per iteration;
//! - `learning_curve.svg`: training and evaluation returns against env steps (with the `plots`
//!   feature, which the `critic` command has);
//! - `status.json`: `running`, `stopped`, `failed` or `finished`, with the latest checkpoint;
//! - `checkpoints/NNNNNNNN/` and `checkpoints/latest`: the latest complete checkpoint (see
//!   [`crate::run::checkpoint`]), written every `checkpoint_every` env steps, at the end, and when
//!   the run is stopped;
//! - `.lock`: held by the process that trains the run.
//!
//! [`run`] starts a run in a new folder; [`resume`] continues one from its latest checkpoint,
//! exactly as the uninterrupted run would have gone on. A failure (a non-finite loss, an env
//! error, a full disk) never replaces the last good checkpoint.

pub mod checkpoint;
pub mod checksums;
mod crc32c;
mod folder;
pub mod progress;
pub mod tensorboard;

use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

pub(crate) use folder::killed_note;
pub use folder::{
    FolderLock, KILLED_CAUSES, LOCK_FILE, RunFolder, RunState, RunStatus, STATUS_FILE,
    create_fresh_run_dir, is_locked, read_status, was_killed,
};

use crate::algo::{Algo, PolicyUpdate};
use crate::config::{TrainConfig, first_difference, value_of};
use crate::error::{RunFolderProblem, TrainError};
use crate::eval::EvalStats;
use crate::nn::{PolicyNetwork, ValueNetwork};
use crate::run::progress::{CsvLogger, numbers, read_column, row};
use crate::train::{IterationStats, Trainer, TrainerBuilder};
use checkpoint::{CONFIG_FILE, write_durably};
use tensorboard::EventWriter;

/// The CSV of a run folder.
pub const PROGRESS_FILE: &str = "progress.csv";
/// The learning-curve plot of a run folder (with the `plots` feature).
pub const CURVE_FILE: &str = "learning_curve.svg";

/// How a run ended.
#[derive(Clone, Debug, PartialEq)]
pub struct RunSummary {
    /// The run folder.
    pub out_dir: std::path::PathBuf,
    /// Iterations done.
    pub iterations: u64,
    /// Env steps taken.
    pub env_steps: u64,
    /// Whether the run was stopped before `total_steps`.
    pub stopped_early: bool,
    /// Mean return of the last (up to) 20 training episodes.
    pub recent_return: Option<f64>,
    /// Envs that started fresh episodes on resume because their state could not be restored.
    pub fresh_envs: Vec<usize>,
    /// The last evaluation of this session, if any.
    pub last_eval: Option<EvalStats>,
    /// Seconds this session trained.
    pub wall_seconds: f64,
    /// Env steps per second over this session (rollout, update, evaluation, checkpoints).
    pub steps_per_second: f64,
    /// The latest checkpoint.
    pub checkpoint: Option<std::path::PathBuf>,
    /// The TensorBoard event file, if the run writes one.
    pub event_file: Option<std::path::PathBuf>,
}

/// Trains `config` into `out_dir`, a new folder (or an empty one). Calls `on_iteration` after
/// each iteration; once `stop` is set, saves a checkpoint and returns with `stopped_early`.
///
/// With `overlap`, the next iteration's rollout may have been collected when `on_iteration`
/// runs; a stop puts it back (the envs' saved state), so the checkpoint is at the iteration
/// after which `stop` was set. Where an env cannot save its state, that next iteration is
/// finished and logged first.
pub fn run(
    config: &TrainConfig,
    out_dir: &Path,
    stop: &AtomicBool,
    on_iteration: impl FnMut(&Trainer, &IterationStats),
) -> Result<RunSummary, TrainError> {
    run_with(
        Trainer::builder(config.clone()),
        out_dir,
        stop,
        on_iteration,
    )
}

/// [`run`] with a trainer of your own making: envs, networks or an update rule of yours (see
/// [`Trainer::builder`]). The run folder records `builder`'s config; [`resume_with`] continues
/// it given the same parts.
pub fn run_with<P: PolicyNetwork, V: ValueNetwork, U: PolicyUpdate + Send + Sync>(
    builder: TrainerBuilder<P, V, U>,
    out_dir: &Path,
    stop: &AtomicBool,
    on_iteration: impl FnMut(&Trainer<P, V, U>, &IterationStats),
) -> Result<RunSummary, TrainError> {
    let config = &builder.config().clone();
    config.validate()?;
    let folder = RunFolder::create_new(out_dir)?;
    let setup = (|| {
        let trainer = builder.build()?;
        write_durably(&out_dir.join(CONFIG_FILE), config.to_toml().as_bytes())?;
        let spaces = serde_json::to_string_pretty(&trainer.spaces()).expect("spaces serialise");
        write_durably(&out_dir.join(checkpoint::SPACES_FILE), spaces.as_bytes())?;
        let log = CsvLogger::create(&out_dir.join(PROGRESS_FILE), &trainer.scalar_names())?;
        let events = config
            .tensorboard
            .then(|| EventWriter::create(out_dir, &config.to_toml()))
            .transpose()?;
        Ok((trainer, log, events))
    })();
    let (trainer, log, events) = match setup {
        Ok(x) => x,
        Err(e) => {
            if !out_dir.join(CONFIG_FILE).exists() {
                folder.remove_if_unused();
            }
            return Err(e);
        }
    };
    let session = Session {
        folder,
        trainer,
        log,
        events,
        saved_at: None,
        fresh_envs: Vec::new(),
        notes: Vec::new(),
        wall_offset: 0.0,
        last_eval: None,
        seconds: 0.0,
        steps: 0,
    };
    session.train(stop, on_iteration)
}

/// Continues the run in `out_dir` from its latest checkpoint (from the start if it has none),
/// with `config`, which must be the run's own config (`config.toml`) but for a larger
/// `total_steps`, which extends the run, and for the keys that only change the speed
/// ([`crate::config::SPEED_KEYS`]). The resumed run gives the same `progress.csv` rows and
/// the same networks as the uninterrupted run would have; envs whose state could not be saved
/// start fresh episodes (a warning on stderr, a note in `status.json`).
pub fn resume(
    config: &TrainConfig,
    out_dir: &Path,
    stop: &AtomicBool,
    on_iteration: impl FnMut(&Trainer, &IterationStats),
) -> Result<RunSummary, TrainError> {
    resume_with(
        Trainer::builder(config.clone()),
        out_dir,
        stop,
        on_iteration,
    )
}

/// [`resume`] with a trainer of your own making (see [`run_with`]): `builder` must give the
/// run's own envs, networks and update rule, and its config must be the run's (as for
/// [`resume`]).
pub fn resume_with<P: PolicyNetwork, V: ValueNetwork, U: PolicyUpdate + Send + Sync>(
    mut builder: TrainerBuilder<P, V, U>,
    out_dir: &Path,
    stop: &AtomicBool,
    on_iteration: impl FnMut(&Trainer<P, V, U>, &IterationStats),
) -> Result<RunSummary, TrainError> {
    let config = &builder.config().clone();
    config.validate()?;
    if checkpoint::is_checkpoint_name(out_dir) {
        let run_dir = out_dir.parent().and_then(Path::parent).unwrap_or(out_dir);
        return Err(TrainError::run_folder(
            out_dir,
            RunFolderProblem::CheckpointFolder,
            format!(
                "{} is a checkpoint folder of the run folder {}: resume the run folder (`critic \
                 --resume {}`), which continues from its latest checkpoint",
                out_dir.display(),
                run_dir.display(),
                run_dir.display()
            ),
        ));
    }
    let folder = RunFolder::open(out_dir)?;
    let saved = TrainConfig::load_complete(&out_dir.join(CONFIG_FILE))?;
    check_resume_config(out_dir, &saved, config)?;
    let lost_pointer = checkpoint::lost_latest(out_dir);
    let latest = checkpoint::latest(out_dir)?;
    let mut notes = Vec::new();
    if let Some(how) = lost_pointer {
        let note = match &latest {
            Some(dir) => format!(
                "{}/{} was {how}: resuming from the newest complete checkpoint, {}",
                checkpoint::CHECKPOINTS_DIR,
                checkpoint::LATEST_FILE,
                dir.display()
            ),
            None => {
                return Err(TrainError::run_folder(
                    out_dir,
                    RunFolderProblem::NoIntactCheckpoint,
                    format!(
                        "{}/{} is {how} and no checkpoint folder in {} passes its checksums; \
                         nothing was changed (restore the folder from a copy, or start a new run)",
                        checkpoint::CHECKPOINTS_DIR,
                        checkpoint::LATEST_FILE,
                        out_dir.join(checkpoint::CHECKPOINTS_DIR).display()
                    ),
                ));
            }
        };
        eprintln!("warning: {note}");
        notes.push(note);
    }
    // A corrupted latest checkpoint costs one interval: the run goes on from the previous one.
    let latest = match latest {
        Some(dir) => match crate::run::checksums::verify(&dir) {
            Ok(()) => Some(dir),
            Err(e) => {
                let Some(previous) = checkpoint::previous_complete(out_dir, &dir) else {
                    return Err(e);
                };
                let note = format!(
                    "the latest checkpoint cannot be used ({e}); resuming from the previous \
                     one, {}: the iterations after it are trained again",
                    previous.display()
                );
                eprintln!("warning: {note}");
                notes.push(note);
                checkpoint::point_latest_at(out_dir, &previous)?;
                Some(previous)
            }
        },
        None => None,
    };
    if let Some(dir) = &latest {
        checkpoint::check_own(dir, out_dir)?;
    }
    // This process holds the lock now, so a `running` status was left by a process that died.
    if let Some(status) = read_status(out_dir).filter(|s| s.state == RunState::Running) {
        let note = killed_note(status.checkpoint_iteration);
        eprintln!("warning: {note}");
        notes.push(note);
    }
    let adapter_env = resumed_env(out_dir, config).filter(|env| *env != config.env);
    let config = &match adapter_env {
        Some(env) => {
            let note = format!(
                "this run was trained when `{}` meant Gymnasium's env through Python (before critic had native MuJoCo envs): it resumes on the same Gymnasium env, as `{env}`",
                config.env
            );
            eprintln!("note: {note}");
            notes.push(note);
            TrainConfig {
                env,
                ..config.clone()
            }
        }
        None => config.clone(),
    };
    if latest.is_none() && out_dir.join(checkpoint::ACTOR_FILE).exists() {
        return Err(TrainError::run_folder(
            out_dir,
            RunFolderProblem::OldFormat,
            format!(
                "{} was written by an older critic that saved no resume state (networks at the \
                 top of the folder, no checkpoints/); it cannot be resumed, and is left as it is \
                 (--evaluate still reads it)",
                out_dir.display()
            ),
        ));
    }
    let done = latest
        .as_deref()
        .and_then(checkpoint::iteration_of)
        .unwrap_or(0);
    // A run whose final checkpoint is complete but whose end was cut short (a full disk while
    // its curve, `checkpoints/latest` or status was written) is finished by this resume.
    let finished = read_status(out_dir).is_some_and(|s| s.state == RunState::Finished);
    if done >= config.iterations() && finished {
        return Err(TrainError::run_folder(
            out_dir,
            RunFolderProblem::Finished,
            format!(
                "{} has finished: it trained {} env steps ({done} iterations of {}) for its \
                 total_steps = {}; pass a --total-steps larger than {} to train it further",
                out_dir.display(),
                done * saved.batch_size() as u64,
                saved.batch_size(),
                saved.total_steps,
                done * saved.batch_size() as u64
            ),
        ));
    }
    builder.config_mut().clone_from(config);
    let mut trainer = builder.build()?;
    let mut fresh_envs = Vec::new();
    if let Some(dir) = &latest {
        let report = trainer.restore(dir)?;
        if !report.fresh_envs.is_empty() {
            let note = format!(
                "resumed at iteration {}: envs {:?} of `{}` cannot save their state, so they \
                 started fresh episodes; the rest of the run is not the same as an \
                 uninterrupted one",
                report.iteration, report.fresh_envs, config.env
            );
            eprintln!("warning: {note}");
            notes.push(note);
            fresh_envs = report.fresh_envs;
        }
    }
    let progress = out_dir.join(PROGRESS_FILE);
    let (log, rows, damage) = CsvLogger::resume(
        &progress,
        trainer.iterations_done(),
        &trainer.scalar_names(),
    )?;
    if rows < trainer.iterations_done() {
        let why = match damage {
            Some(damage) => format!("{damage}, so it and the rows after it were dropped"),
            None => "the file ends there".to_string(),
        };
        let note = format!(
            "progress.csv keeps {rows} good rows but the checkpoint is at iteration {}: {why}; \
             the missing rows cannot be restored, the run goes on from the checkpoint",
            trainer.iterations_done()
        );
        eprintln!("warning: {note}");
        notes.push(note);
    }
    let wall_offset = read_column(&progress, "wall_seconds")
        .ok()
        .and_then(|c| c.last().map(|(_, w)| *w))
        .unwrap_or(0.0);
    if *config != saved {
        write_durably(&out_dir.join(CONFIG_FILE), config.to_toml().as_bytes())?;
    }
    let events = if config.tensorboard {
        let (events, damage) =
            EventWriter::resume(out_dir, trainer.env_steps(), &config.to_toml())?;
        if let Some(note) = damage {
            eprintln!("warning: {note}");
            notes.push(note);
        }
        Some(events)
    } else {
        None
    };
    let session = Session {
        folder,
        saved_at: latest.as_ref().map(|_| trainer.iterations_done()),
        trainer,
        log,
        events,
        fresh_envs,
        notes,
        wall_offset,
        last_eval: None,
        seconds: 0.0,
        steps: 0,
    };
    session.train(stop, on_iteration)
}

#[doc(hidden)]
/// The env a resume of the run in `out_dir` with `config` trains on: `config.env`, or
/// `gym:TASK` for a run trained when `config.env` meant Gymnasium's env (see
/// [`resume`]); `None` when the folder has no checkpoint yet (then it is `config.env`).
pub fn resumed_env(out_dir: &Path, config: &TrainConfig) -> Option<String> {
    let latest = checkpoint::latest(out_dir).ok()??;
    Some(trained_through_gymnasium(&latest, &config.env).unwrap_or_else(|| config.env.clone()))
}

/// `gym:TASK` when `env` now means a native MuJoCo env but the checkpoint in `dir` holds env
/// states written by the Gymnasium adapter (a run from before the native envs, when `Hopper`
/// meant Gymnasium's Hopper-v5): such a run resumes on the adapter, whose states it has.
fn trained_through_gymnasium(dir: &Path, env: &str) -> Option<String> {
    if critic_envs::env_kind(env) != critic_envs::EnvKind::NativeMujoco {
        return None;
    }
    let text = std::fs::read_to_string(dir.join(checkpoint::ENVS_FILE)).ok()?;
    let state: critic_envs::VecEnvState = serde_json::from_str(&text).ok()?;
    let by_adapter = state
        .envs
        .iter()
        .flatten()
        .any(|s| s.get("python").is_some());
    by_adapter.then(|| format!("{}{}", critic_envs::GYMNASIUM_PREFIX, env))
}

/// An error unless `asked` is `saved` but for a `total_steps` at least as large.
fn check_resume_config(
    dir: &Path,
    saved: &TrainConfig,
    asked: &TrainConfig,
) -> Result<(), TrainError> {
    if let Some(key) = first_difference(saved, asked, &crate::train::resume_may_change()) {
        let message = format!(
            "cannot resume {}: `{key}` differs (the run has {}, this asks for {}); \
             config.toml is the run's identity, so start a new run (another --out) to change it",
            dir.display(),
            value_of(saved, &key),
            value_of(asked, &key)
        );
        return Err(TrainError::ConfigChanged {
            path: dir.to_path_buf(),
            key,
            message,
        });
    }
    if asked.total_steps < saved.total_steps {
        return Err(TrainError::ConfigChanged {
            path: dir.to_path_buf(),
            key: "total_steps".into(),
            message: format!(
                "cannot resume {} with total_steps = {}: the run's total_steps is {}; a resume \
                 can only extend a run",
                dir.display(),
                asked.total_steps,
                saved.total_steps
            ),
        });
    }
    Ok(())
}

/// A run folder being trained into.
struct Session<P, V, U> {
    folder: RunFolder,
    trainer: Trainer<P, V, U>,
    log: CsvLogger,
    events: Option<EventWriter>,
    /// The last evaluation of this session.
    last_eval: Option<EvalStats>,
    /// Seconds and env steps of this session.
    seconds: f64,
    steps: u64,
    /// The iteration of the latest checkpoint, if there is one.
    saved_at: Option<u64>,
    fresh_envs: Vec<usize>,
    notes: Vec<String>,
    /// Wall seconds of the run before this session (a resumed run continues the column).
    wall_offset: f64,
}

impl<P: PolicyNetwork, V: ValueNetwork, U: PolicyUpdate + Send + Sync> Session<P, V, U> {
    fn train(
        mut self,
        stop: &AtomicBool,
        mut on_iteration: impl FnMut(&Trainer<P, V, U>, &IterationStats),
    ) -> Result<RunSummary, TrainError> {
        let result = self.train_loop(stop, &mut on_iteration);
        let state = match &result {
            Ok(true) => RunState::Stopped,
            Ok(false) => RunState::Finished,
            Err(e) => {
                self.notes.push(format!("failed: {e}"));
                RunState::Failed
            }
        };
        // Best effort on a failure (the disk may be full): the error below says what is saved.
        let status = self.write_status(state);
        let stopped_early = match result {
            Ok(stopped) => {
                status?;
                stopped
            }
            Err(e) => return Err(self.with_what_is_saved(e)),
        };
        Ok(RunSummary {
            out_dir: self.folder.path().to_path_buf(),
            iterations: self.trainer.iterations_done(),
            env_steps: self.trainer.env_steps(),
            stopped_early,
            recent_return: self.trainer.recent_return(),
            fresh_envs: self.fresh_envs,
            last_eval: self.last_eval,
            wall_seconds: self.seconds,
            steps_per_second: self.steps as f64 / self.seconds.max(1e-9),
            checkpoint: checkpoint::latest(self.folder.path()).ok().flatten(),
            event_file: self.events.as_ref().map(|e| e.path().to_path_buf()),
        })
    }

    /// Trains to the end or until `stop`; returns whether it was stopped.
    fn train_loop(
        &mut self,
        stop: &AtomicBool,
        on_iteration: &mut impl FnMut(&Trainer<P, V, U>, &IterationStats),
    ) -> Result<bool, TrainError> {
        self.write_status(RunState::Running)?;
        let start = Instant::now();
        let config = self.trainer.config().clone();
        let mut stopped = false;
        let end_to_finish = self.trainer.is_done();
        while !self.trainer.is_done() {
            if stop.load(Ordering::SeqCst) {
                // A rollout collected ahead (overlap) is put back.
                self.trainer.pause()?;
                stopped = !self.trainer.is_done();
                break;
            }
            let stats = self.trainer.iteration()?;
            self.record(&stats, &config, start, on_iteration)?;
        }
        if self.saved_at != Some(self.trainer.iterations_done()) {
            self.checkpoint()?;
        } else if end_to_finish {
            self.finish_end()?;
        }
        self.seconds = start.elapsed().as_secs_f64();
        Ok(stopped)
    }

    /// For a run resumed at its final checkpoint: does again what committing that checkpoint
    /// does after the checkpoint itself, which a full disk may have cut short: `latest` names
    /// it, older checkpoints go, the curve is drawn.
    fn finish_end(&mut self) -> Result<(), TrainError> {
        self.log.sync()?;
        if let Some(events) = &mut self.events {
            events.sync()?;
        }
        let dir = self.folder.path();
        checkpoint::switch_to(
            dir,
            &checkpoint::folder_of(dir, self.trainer.iterations_done()),
        )?;
        #[cfg(feature = "plots")]
        save_curve(dir, self.trainer.config())?;
        Ok(())
    }

    /// Logs a finished iteration, checkpoints when one is due, and calls `on_iteration`.
    fn record(
        &mut self,
        stats: &IterationStats,
        config: &TrainConfig,
        start: Instant,
        on_iteration: &mut impl FnMut(&Trainer<P, V, U>, &IterationStats),
    ) -> Result<(), TrainError> {
        let fields = row(stats, self.wall_offset + start.elapsed().as_secs_f64());
        self.log.write_row(&fields, stats)?;
        if let Some(events) = &mut self.events {
            events.write_scalars(stats.env_steps, &numbers(&fields), &stats.update.scalars)?;
        }
        self.steps += config.batch_size() as u64;
        self.seconds = start.elapsed().as_secs_f64();
        if stats.eval.is_some() {
            self.last_eval = stats.eval.clone();
        }
        crate::fault::point("iteration-logged");
        crate::fault::pace();
        if crate::train::crossed(
            stats.env_steps,
            config.batch_size() as u64,
            config.checkpoint_every,
        ) {
            self.checkpoint()?;
        }
        on_iteration(&self.trainer, stats);
        Ok(())
    }

    /// Commits a checkpoint of the trainer as it stands, with the rows and plot it covers.
    fn checkpoint(&mut self) -> Result<(), TrainError> {
        self.log.sync()?;
        if let Some(events) = &mut self.events {
            events.sync()?;
        }
        let dir = self.folder.path();
        checkpoint::commit(dir, self.trainer.iterations_done(), |tmp| {
            self.trainer.save_checkpoint(tmp)
        })?;
        self.saved_at = Some(self.trainer.iterations_done());
        #[cfg(feature = "plots")]
        save_curve(dir, self.trainer.config())?;
        self.write_status(RunState::Running)
    }

    fn write_status(&self, state: RunState) -> Result<(), TrainError> {
        let (iteration, env_steps) = match self.saved_at {
            Some(i) if i == self.trainer.iterations_done() => (i, self.trainer.env_steps()),
            Some(i) => (i, i * self.trainer.config().batch_size() as u64),
            None => (0, 0),
        };
        self.folder.write_status(&RunStatus {
            state,
            checkpoint_iteration: iteration,
            checkpoint_env_steps: env_steps,
            total_steps: self.trainer.config().total_steps,
            notes: self.notes.clone(),
            policy_steps_per_iteration: matches!(self.trainer.config().algo, Algo::Custom(_))
                .then(|| self.trainer.policy_steps_per_iteration()),
        })
    }

    /// `e`, with a sentence on what the run folder holds now (read from the disk: a checkpoint
    /// may be complete although switching to it failed).
    fn with_what_is_saved(&self, e: TrainError) -> TrainError {
        let dir = self.folder.path();
        let on_disk_at = checkpoint::latest(dir)
            .ok()
            .flatten()
            .or_else(|| checkpoint::newest_complete(dir))
            .and_then(|c| checkpoint::iteration_of(&c));
        let config = self.trainer.config();
        let on_disk = match on_disk_at {
            _ if !dir.join(CONFIG_FILE).is_file() => format!(
                "{} is gone (or lost its {CONFIG_FILE}), and with it what the run had saved.",
                dir.display()
            ),
            Some(i) if i >= config.iterations() => format!(
                "The run's final checkpoint (iteration {i}, {} env steps) is complete in {}; \
                 `critic --resume {}` finishes the run (draws its curve and marks it finished) \
                 once the cause is fixed.",
                i * config.batch_size() as u64,
                dir.display(),
                dir.display()
            ),
            Some(i) => format!(
                "The latest complete checkpoint in {} is at iteration {i} ({} env steps); \
                 `critic --resume {}` continues from it once the cause is fixed.",
                dir.display(),
                i * config.batch_size() as u64,
                dir.display()
            ),
            None => format!(
                "{} has no checkpoint yet; `critic --resume {}` starts the run again.",
                dir.display(),
                dir.display()
            ),
        };
        TrainError::Run {
            error: Box::new(e),
            on_disk,
        }
    }
}

/// Draws `learning_curve.svg` from the run's `progress.csv`.
#[cfg(feature = "plots")]
fn save_curve(dir: &Path, config: &TrainConfig) -> Result<(), TrainError> {
    use crate::plot::{Curve, Figure, Panel};
    let csv = dir.join(PROGRESS_FILE);
    let train = read_column(&csv, "episode_return")?;
    let eval = read_column(&csv, "eval_return")?;
    let title = format!(
        "{} on {} (seed {})",
        config.algo.label(),
        config.env,
        config.seed
    );
    let curve = |label: &str, points| Curve {
        label: label.into(),
        points,
        band: Vec::new(),
    };
    let figure = Figure {
        title,
        columns: 1,
        panels: vec![Panel {
            x_label: "env steps".into(),
            y_label: "episode return".into(),
            curves: vec![
                curve("training episodes (mean per iteration)", train),
                curve("deterministic evaluation", eval),
            ],
            ..Panel::default()
        }],
    };
    let svg = figure.to_svg()?;
    let path = dir.join(CURVE_FILE);
    crate::fault::io_point("curve-write").map_err(|e| TrainError::io("write", &path, e))?;
    write_durably(&path, svg.as_bytes())
}
