//! The speed settings change nothing but the speed: with the envs stepped on 1, 2 or 3 threads
//! (`env_threads`) and the critic's steps run alongside the next rollout or after the policy's
//! (`overlap`), and the built-in networks' gradients from critic's fused kernels or from Burn's
//! autodiff (`fused_kernels`), one seed gives the same `progress.csv` rows (timing columns
//! aside) and the same checkpoint files. A loop of `collect` and `update` computes what
//! `iteration` does. A stop with a rollout collected ahead, an env that cannot save its state
//! and an env failing during a rollout collected ahead behave as without overlap.

use std::path::Path;
use std::sync::atomic::AtomicBool;

use critic::envs::{Action, Env, EnvError, EnvState, Reset, Space, Step, VecEnv};
use critic::{IterationStats, TrainConfig, Trainer};

/// A short run of `algo` on `env`: 6 iterations of 4 envs x 64 steps, a checkpoint after
/// iteration 3 (no rollout is collected ahead of it) and evaluations every 2 iterations.
fn config(algo: &str, env: &str) -> TrainConfig {
    let mut c = TrainConfig::preset(algo, env).unwrap();
    if let critic::Algo::Vpg(v) = &mut c.algo {
        v.value_steps = 5;
    }
    if let critic::Algo::Ppo(p) = &mut c.algo {
        p.epochs = 2;
    }
    c.num_envs = 4;
    c.num_steps = 64;
    c.total_steps = 6 * c.batch_size() as u64;
    c.checkpoint_every = 3 * c.batch_size() as u64;
    c.eval_every = 2 * c.batch_size() as u64;
    c.eval_episodes = 1;
    c.tensorboard = false;
    c
}

/// The latest checkpoint's files by name, `config.toml` with the speed keys at their defaults.
fn checkpoint_files(run: &Path) -> Vec<(String, Vec<u8>)> {
    let dir = critic::run::checkpoint::latest(run)
        .unwrap()
        .expect("a checkpoint");
    let mut files: Vec<(String, Vec<u8>)> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| {
            let e = e.unwrap();
            let name: String = e.file_name().to_string_lossy().into();
            let mut bytes = std::fs::read(e.path()).unwrap();
            if name == critic::run::checkpoint::CONFIG_FILE {
                let mut c = TrainConfig::load(&e.path()).unwrap();
                let d = TrainConfig::default();
                (c.env_threads, c.overlap, c.fused_kernels) =
                    (d.env_threads, d.overlap, d.fused_kernels);
                bytes = c.to_toml().into_bytes();
            }
            (name, bytes)
        })
        // The checksums cover config.toml, whose speed keys differ (compared above).
        .filter(|(name, _)| name != critic::run::checksums::CHECKSUMS_FILE)
        .collect();
    files.sort();
    files
}

#[test]
fn runs_are_the_same_for_any_env_threads_with_or_without_overlap_or_fused_kernels() {
    let dir = tempfile::tempdir().unwrap();
    for (algo, env) in [
        ("vpg", "Pendulum-v1"),
        ("ppo", "CartPole-v1"),
        ("vpg", "CartPole-v1"),
        ("ppo", "Pendulum-v1"),
    ] {
        let mut runs = Vec::new();
        for (env_threads, overlap, fused) in [
            (1, false, true),
            (2, false, true),
            (1, true, true),
            (2, true, true),
            (3, true, true),
            (1, false, false),
            (2, true, false),
        ] {
            let mut c = config(algo, env);
            (c.env_threads, c.overlap, c.fused_kernels) = (env_threads, overlap, fused);
            let out = dir
                .path()
                .join(format!("{algo}-{env}-{env_threads}-{overlap}-{fused}"));
            critic::run(&c, &out, &AtomicBool::new(false), |_, _| {}).unwrap();
            let rows = critic::run::progress::comparable_rows(&out.join("progress.csv")).unwrap();
            runs.push(((env_threads, overlap, fused), rows, checkpoint_files(&out)));
        }
        let (_, rows, files) = &runs[0];
        assert_eq!(rows.len(), 7, "{algo} {env}: a header and 6 rows");
        for (setting, other_rows, other_files) in &runs[1..] {
            assert_eq!(
                rows, other_rows,
                "{algo} {env}: rows differ for {setting:?}"
            );
            assert_eq!(files.len(), other_files.len());
            for ((name, x), (_, y)) in files.iter().zip(other_files) {
                assert!(x == y, "{algo} {env}: {name} differs for {setting:?}");
            }
        }
    }
}

fn trainer(config: &TrainConfig, envs: Vec<Box<dyn Env>>) -> Trainer {
    Trainer::builder(config.clone())
        .envs(VecEnv::new(envs).unwrap())
        .eval_env(critic::envs::make(&config.env).unwrap())
        .build()
        .unwrap()
}

fn native(config: &TrainConfig) -> Vec<Box<dyn Env>> {
    (0..config.num_envs)
        .map(|_| critic::envs::make(&config.env).unwrap())
        .collect()
}

/// The stats without their timings.
fn untimed(s: &IterationStats) -> IterationStats {
    IterationStats {
        steps_per_second: 0.0,
        rollout_seconds: 0.0,
        update_seconds: 0.0,
        resident_bytes: None,
        ..s.clone()
    }
}

#[test]
fn a_rollout_collected_ahead_is_put_back_before_a_checkpoint() {
    let dir = tempfile::tempdir().unwrap();
    let mut c = config("vpg", "Pendulum-v1");
    c.checkpoint_every = 0;
    c.overlap = false;
    let mut plain = trainer(&c, native(&c));
    c.overlap = true;
    let mut ahead = trainer(&c, native(&c));
    for _ in 0..2 {
        assert_eq!(
            untimed(&plain.iteration().unwrap()),
            untimed(&ahead.iteration().unwrap())
        );
    }
    assert!(!plain.collected_ahead());
    assert!(ahead.collected_ahead());
    // A checkpoint of a trainer that collected ahead is at the end of the iteration it
    // returned, as the one without overlap.
    plain.save_checkpoint(&dir.path().join("plain")).unwrap();
    ahead.save_checkpoint(&dir.path().join("ahead")).unwrap();
    assert!(ahead.collected_ahead());
    ahead.pause().unwrap();
    assert!(!ahead.collected_ahead());
    ahead.save_checkpoint(&dir.path().join("paused")).unwrap();
    for file in [
        critic::run::checkpoint::ACTOR_FILE,
        critic::run::checkpoint::CRITIC_FILE,
        critic::run::checkpoint::ACTOR_ADAM_FILE,
        critic::run::checkpoint::CRITIC_ADAM_FILE,
        critic::run::checkpoint::TRAINER_FILE,
        critic::run::checkpoint::ENVS_FILE,
        critic::run::checkpoint::NORMALIZER_FILE,
    ] {
        let read = |d: &str| std::fs::read(dir.path().join(d).join(file)).unwrap();
        assert!(read("plain") == read("ahead"), "{file} differs");
        assert!(
            read("plain") == read("paused"),
            "{file} differs after the pause"
        );
    }
    // The rollout put back is collected again, the same.
    for _ in 0..2 {
        assert_eq!(
            untimed(&plain.iteration().unwrap()),
            untimed(&ahead.iteration().unwrap())
        );
    }
}

/// A Pendulum that cannot save its state, or that returns a NaN observation at its `nan_at`th
/// step.
struct Odd {
    inner: Box<dyn Env>,
    steps: u64,
    nan_at: Option<u64>,
}

impl Odd {
    fn boxed(config: &TrainConfig, nan_at: Option<u64>) -> Box<dyn Env> {
        Box::new(Self {
            inner: critic::envs::make(&config.env).unwrap(),
            steps: 0,
            nan_at,
        })
    }
}

impl Env for Odd {
    fn id(&self) -> &str {
        self.inner.id()
    }
    fn observation_space(&self) -> &Space {
        self.inner.observation_space()
    }
    fn action_space(&self) -> &Space {
        self.inner.action_space()
    }
    fn reset(&mut self, seed: Option<u64>) -> Result<Reset, EnvError> {
        self.inner.reset(seed)
    }
    fn step(&mut self, action: &Action) -> Result<Step, EnvError> {
        self.steps += 1;
        let mut step = self.inner.step(action)?;
        if self.nan_at == Some(self.steps) {
            step.obs[0] = f64::NAN;
        }
        Ok(step)
    }
    fn save_state(&self) -> Result<Option<EnvState>, EnvError> {
        Ok(None)
    }
}

#[test]
fn with_an_env_that_cannot_save_nothing_is_collected_ahead_and_the_run_is_the_same() {
    let mut c = config("ppo", "Pendulum-v1");
    c.checkpoint_every = 0;
    let envs = |c: &TrainConfig| {
        let mut envs = native(c);
        envs[2] = Odd::boxed(c, None);
        envs
    };
    c.overlap = false;
    let mut plain = trainer(&c, envs(&c));
    c.overlap = true;
    let mut ahead = trainer(&c, envs(&c));
    for _ in 0..3 {
        assert_eq!(
            untimed(&plain.iteration().unwrap()),
            untimed(&ahead.iteration().unwrap())
        );
        assert!(!ahead.collected_ahead());
    }
}

#[test]
fn an_env_failing_in_a_rollout_collected_ahead_fails_the_iteration_that_uses_it() {
    let mut c = config("vpg", "Pendulum-v1");
    c.checkpoint_every = 0;
    // Env 1 returns a NaN observation in the second iteration's rollout.
    let nan_at = c.num_steps as u64 + 10;
    let envs = |c: &TrainConfig| {
        let mut envs = native(c);
        envs[1] = Odd::boxed(c, Some(nan_at));
        envs
    };
    let mut errors = Vec::new();
    for overlap in [false, true] {
        c.overlap = overlap;
        let mut t = trainer(&c, envs(&c));
        let first = t.iteration().unwrap();
        assert_eq!(first.iteration, 1);
        let err = t.iteration().unwrap_err().to_string();
        assert!(
            err.contains("non-finite observation") && err.contains(&format!("step {nan_at}")),
            "{err}"
        );
        errors.push((untimed(&first), err));
    }
    assert_eq!(errors[0], errors[1]);
}

#[test]
fn a_resume_may_change_the_speed_keys_and_continues_the_same_run() {
    let dir = tempfile::tempdir().unwrap();
    let mut c = config("ppo", "Pendulum-v1");
    c.checkpoint_every = 0;
    let whole = dir.path().join("whole");
    (c.env_threads, c.overlap) = (1, false);
    critic::run(&c, &whole, &AtomicBool::new(false), |_, _| {}).unwrap();

    // Stopped after iteration 2 with overlap on (a rollout is collected ahead then, and put
    // back), resumed with other settings twice.
    let parts = dir.path().join("parts");
    let stop = AtomicBool::new(false);
    (c.env_threads, c.overlap) = (2, true);
    let go = |_: &Trainer, s: &IterationStats| {
        if s.iteration == 2 {
            stop.store(true, std::sync::atomic::Ordering::SeqCst);
        }
    };
    let summary = critic::run(&c, &parts, &stop, go).unwrap();
    assert!(summary.stopped_early && summary.iterations == 2);
    (c.env_threads, c.overlap) = (1, false);
    let stop = AtomicBool::new(false);
    let go = |_: &Trainer, s: &IterationStats| {
        if s.iteration == 4 {
            stop.store(true, std::sync::atomic::Ordering::SeqCst);
        }
    };
    let summary = critic::resume(&c, &parts, &stop, go).unwrap();
    assert!(summary.stopped_early && summary.iterations == 4);
    (c.env_threads, c.overlap) = (3, true);
    critic::resume(&c, &parts, &AtomicBool::new(false), |_, _| {}).unwrap();
    let saved = TrainConfig::load(&parts.join(critic::run::checkpoint::CONFIG_FILE)).unwrap();
    assert_eq!((saved.env_threads, saved.overlap), (3, true));

    let rows = |d: &Path| critic::run::progress::comparable_rows(&d.join("progress.csv")).unwrap();
    assert_eq!(rows(&whole), rows(&parts));
    assert_eq!(checkpoint_files(&whole), checkpoint_files(&parts));
}

/// `config(algo, env)` with every experiment knob on.
fn with_knobs(algo: &str, env: &str) -> TrainConfig {
    let mut c = config(algo, env);
    c.normalize_advantages = true;
    c.normalize_rewards = true;
    c.entropy_coef = 0.01;
    c.anneal_lr = true;
    c
}

#[test]
fn runs_with_every_knob_on_are_the_same_with_or_without_overlap_and_resume_exactly() {
    let dir = tempfile::tempdir().unwrap();
    for (algo, env) in [("vpg", "Pendulum-v1"), ("ppo", "CartPole-v1")] {
        let mut c = with_knobs(algo, env);
        c.checkpoint_every = 0;
        let mut runs = Vec::new();
        for (env_threads, overlap) in [(1, false), (2, true)] {
            (c.env_threads, c.overlap) = (env_threads, overlap);
            let out = dir.path().join(format!("{algo}-{env}-{overlap}"));
            critic::run(&c, &out, &AtomicBool::new(false), |_, _| {}).unwrap();
            runs.push(out);
        }
        // Stopped after iterations 2 and 4 (with overlap on, a rollout collected ahead is put
        // back), resumed: the reward normaliser's state and the annealed rates carry over.
        let parts = dir.path().join(format!("{algo}-{env}-parts"));
        for stop_at in [2, 4, 0] {
            let stop = AtomicBool::new(false);
            let go = |_: &Trainer, s: &IterationStats| {
                if s.iteration == stop_at {
                    stop.store(true, std::sync::atomic::Ordering::SeqCst);
                }
            };
            if stop_at == 2 {
                critic::run(&c, &parts, &stop, go).unwrap();
            } else {
                critic::resume(&c, &parts, &stop, go).unwrap();
            }
        }
        let saved = std::fs::read_to_string(
            critic::run::checkpoint::latest(&parts)
                .unwrap()
                .unwrap()
                .join(critic::run::checkpoint::TRAINER_FILE),
        )
        .unwrap();
        assert!(saved.contains("reward_normalizer"), "{saved}");
        runs.push(parts);
        let rows =
            |d: &Path| critic::run::progress::comparable_rows(&d.join("progress.csv")).unwrap();
        for other in &runs[1..] {
            assert_eq!(rows(&runs[0]), rows(other), "{algo} {env}: {other:?}");
            assert_eq!(checkpoint_files(&runs[0]), checkpoint_files(other));
        }
        // Without the knobs the run is another one, but its first rollout is the same and
        // its logged returns are raw in both.
        let mut plain = config(algo, env);
        plain.checkpoint_every = 0;
        let out = dir.path().join(format!("{algo}-{env}-plain"));
        critic::run(&plain, &out, &AtomicBool::new(false), |_, _| {}).unwrap();
        let (a, b) = (rows(&runs[0]), rows(&out));
        assert_ne!(a, b);
        let header: Vec<&str> = a[0].split(',').collect();
        let col = header.iter().position(|h| *h == "episode_return").unwrap();
        let cell = |rows: &[String], i: usize| rows[i].split(',').nth(col).unwrap().to_string();
        assert_eq!(cell(&a, 1), cell(&b, 1), "iteration 1's raw returns");
    }
}

#[test]
fn annealed_rates_follow_the_iteration_counter() {
    let mut c = with_knobs("vpg", "Pendulum-v1");
    c.policy_lr = 1e-3;
    c.value_lr = 2e-3;
    let mut t = trainer(&c, native(&c));
    // 6 iterations: iteration i uses (1 - (i - 1) / 6) * lr.
    for i in 1..=6u64 {
        t.iteration().unwrap();
        let frac = 1.0 - (i - 1) as f64 / 6.0;
        assert!((t.agent().policy_lr - frac * 1e-3).abs() < 1e-15);
        assert!((t.agent().value_lr - frac * 2e-3).abs() < 1e-15);
    }
}

#[test]
fn ppo_with_one_epoch_and_full_batch_minibatches_trains() {
    for (env, minibatch) in [
        ("CartPole-v1", 256),
        ("Pendulum-v1", 256),
        ("Pendulum-v1", 64),
    ] {
        let mut c = config("ppo", env);
        if let critic::Algo::Ppo(p) = &mut c.algo {
            (p.epochs, p.minibatch_size) = (1, minibatch);
        }
        assert_eq!(c.batch_size(), 256);
        c.validate().unwrap();
        let mut runs = Vec::new();
        for overlap in [false, true] {
            c.overlap = overlap;
            let mut t = trainer(&c, native(&c));
            let stats: Vec<IterationStats> =
                (0..3).map(|_| untimed(&t.iteration().unwrap())).collect();
            for s in &stats {
                assert!(s.update.policy_loss.is_finite() && s.update.value_loss_after.is_finite());
                assert!(s.update.clip_fraction.is_some());
            }
            runs.push(stats);
        }
        assert_eq!(runs[0], runs[1], "{env} {minibatch}");
    }
}

#[test]
fn a_loop_of_collect_and_update_computes_what_iteration_computes() {
    let dir = tempfile::tempdir().unwrap();
    for overlap in [false, true] {
        let mut c = config("ppo", "Pendulum-v1");
        c.overlap = overlap;
        let mut whole = trainer(&c, native(&c));
        let mut halves = trainer(&c, native(&c));
        for i in 0..4 {
            let s = whole.iteration().unwrap();
            let rollout = halves.collect().unwrap();
            assert_eq!(rollout.mean_return(), s.episode_return);
            assert_eq!(rollout.episodes().len(), s.episodes);
            if i == 0 {
                let again = halves.collect().err().expect("a second collect is refused");
                assert!(
                    matches!(again, critic::TrainError::CallOrder(_))
                        && again.to_string().contains("call update(&rollout) first"),
                    "{again}"
                );
                let save = halves.save_checkpoint(&dir.path().join("between"));
                assert!(matches!(save, Err(critic::TrainError::CallOrder(_))));
            }
            assert_eq!(halves.update(&rollout).unwrap(), s.update);
            assert_eq!(halves.env_steps(), s.env_steps);
            if i == 0 {
                let stale = halves
                    .update(&rollout)
                    .err()
                    .expect("a rollout trains once");
                assert!(stale.to_string().contains("trained on already"), "{stale}");
            }
        }
        let (a, b) = (dir.path().join("whole"), dir.path().join("halves"));
        whole.save_checkpoint(&a).unwrap();
        halves.save_checkpoint(&b).unwrap();
        for file in ["actor.bpk", "critic.bpk", "trainer.json", "envs.json"] {
            assert_eq!(
                std::fs::read(a.join(file)).unwrap(),
                std::fs::read(b.join(file)).unwrap(),
                "{file} (overlap {overlap})"
            );
        }
        std::fs::remove_dir_all(&a).unwrap();
        std::fs::remove_dir_all(&b).unwrap();
    }
}
