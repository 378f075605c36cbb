//! What a run leaves behind: config, spaces, CSV, actor, critic and normaliser, loadable
//! into a policy that acts; and how it treats existing runs, a stop request and bad files.

use std::sync::atomic::AtomicBool;

use critic::envs::{Action, Env};
use critic::run::progress::COLUMNS;
use critic::{ActMode, RunFolderProblem, TrainConfig, TrainError, TrainedPolicy, run};
use rand::SeedableRng;

fn short(algo: &str, env: &str) -> TrainConfig {
    let mut c = TrainConfig::preset(algo, env).unwrap();
    c.total_steps = c.batch_size() as u64 * 3;
    c.eval_every = c.total_steps;
    c
}

/// What the trained networks say about `obs` at the end of a run: the deterministic action
/// and the critic's value, computed from the trainer itself.
fn trained_outputs(trainer: &critic::Trainer, obs: &[f64]) -> (Action, f64) {
    use critic::burn::module::Module;
    let mut x = obs.to_vec();
    trainer.normalizer().normalize(&mut x);
    let device = critic::device::DeviceSpec::Flex.device().unwrap();
    let t = critic::tensor::rows_to_tensor(&x, x.len(), &device);
    let actor = trainer.agent().actor.valid();
    let mean = actor.forward(t.clone()).mode().remove(0);
    let action = trainer.envs().action_space().clip_action(&mean).unwrap();
    let value = trainer
        .agent()
        .critic
        .valid()
        .forward(t)
        .into_scalar::<f32>() as f64;
    (action, value)
}

#[test]
fn a_run_folder_holds_everything_and_loads_back_into_the_trained_policy() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let config = short("ppo", "Pendulum-v1");
    let obs = critic::envs::make("Pendulum-v1")
        .unwrap()
        .reset(Some(3))
        .unwrap()
        .obs;
    let mut trained = None;
    let summary = run(&config, &out, &AtomicBool::new(false), |trainer, stats| {
        if stats.iteration == 3 {
            trained = Some(trained_outputs(trainer, &obs));
        }
    })
    .unwrap();
    assert_eq!((summary.iterations, summary.stopped_early), (3, false));
    for f in [
        "config.toml",
        "spaces.json",
        "progress.csv",
        "learning_curve.svg",
        "status.json",
        "checkpoints/latest",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    let status = critic::run::read_status(&out).unwrap();
    assert_eq!(status.state, critic::run::RunState::Finished);
    assert_eq!(status.checkpoint_iteration, 3);
    let checkpoint = critic::run::checkpoint::latest(&out).unwrap().unwrap();
    assert_eq!(checkpoint, out.join("checkpoints/00000003"));
    for f in [
        "config.toml",
        "spaces.json",
        "actor.bpk",
        "critic.bpk",
        "actor_adam.bpk",
        "critic_adam.bpk",
        "normalizer.json",
        "trainer.json",
        "envs.json",
    ] {
        assert!(checkpoint.join(f).is_file(), "checkpoint file {f} missing");
    }
    assert_eq!(TrainConfig::load(&out.join("config.toml")).unwrap(), config);
    let csv = std::fs::read_to_string(out.join("progress.csv")).unwrap();
    let lines: Vec<_> = csv.lines().collect();
    assert_eq!(lines[0], COLUMNS.join(","));
    assert_eq!(lines.len(), 4);

    let policy =
        TrainedPolicy::load(&out, &critic::device::DeviceSpec::Flex.device().unwrap()).unwrap();
    let mut env = critic::envs::make("Pendulum-v1").unwrap();
    env.reset(Some(3)).unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    let a = policy.act(&obs, ActMode::Deterministic, &mut rng).unwrap();
    let (want_action, want_value) = trained.expect("the last iteration was seen");
    assert_eq!(a, want_action, "the loaded actor is not the trained one");
    assert_eq!(
        policy.value(&obs).unwrap(),
        want_value,
        "the loaded critic is not the trained one"
    );
    let sampled = policy.act(&obs, ActMode::Sampled, &mut rng).unwrap();
    match (&a, &sampled) {
        (Action::Box(a), Action::Box(s)) => {
            assert!(a.len() == 1 && (-2.0..=2.0).contains(&a[0]) && (-2.0..=2.0).contains(&s[0]));
            assert_ne!(a, s, "a sample equals the mean");
        }
        other => panic!("Pendulum acts in a Box, got {other:?}"),
    }
    assert!(env.step(&a).is_ok());
    assert!(
        policy
            .act(&[0.0; 5], ActMode::Deterministic, &mut rng)
            .is_err(),
        "a wrong observation length is accepted"
    );
}

#[test]
fn a_discrete_policy_loads_and_matches_the_trained_one() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let obs = critic::envs::make("CartPole-v1")
        .unwrap()
        .reset(Some(0))
        .unwrap()
        .obs;
    let mut trained = None;
    run(
        &short("vpg", "CartPole-v1"),
        &out,
        &AtomicBool::new(false),
        |trainer, _| trained = Some(trained_outputs(trainer, &obs)),
    )
    .unwrap();
    let policy =
        TrainedPolicy::load(&out, &critic::device::DeviceSpec::Flex.device().unwrap()).unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    let (want_action, want_value) = trained.unwrap();
    assert_eq!(
        policy.act(&obs, ActMode::Deterministic, &mut rng).unwrap(),
        want_action
    );
    assert_eq!(policy.value(&obs).unwrap(), want_value);
    assert!(matches!(
        policy.act(&obs, ActMode::Sampled, &mut rng).unwrap(),
        Action::Discrete(0 | 1)
    ));
}

#[test]
fn an_existing_run_is_never_overwritten() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let config = short("vpg", "CartPole-v1");
    run(&config, &out, &AtomicBool::new(false), |_, _| {}).unwrap();
    let before = std::fs::read(out.join("progress.csv")).unwrap();
    let err = run(&config, &out, &AtomicBool::new(false), |_, _| {}).unwrap_err();
    assert!(
        matches!(&err, TrainError::RunFolder { problem: RunFolderProblem::NotEmpty, dir, .. } if *dir == out),
        "{err:?}"
    );
    let err = err.to_string();
    assert!(
        err.contains("already holds a run") && err.contains("--resume"),
        "{err}"
    );
    assert_eq!(std::fs::read(out.join("progress.csv")).unwrap(), before);
    // Default folder names tell K apart and never collide.
    let a = critic::run::create_fresh_run_dir(dir.path(), &config).unwrap();
    let b = critic::run::create_fresh_run_dir(dir.path(), &config).unwrap();
    assert_ne!(a, b);
    assert_eq!(a.file_name().unwrap(), "vpg50-CartPole-v1-seed1");
    assert_eq!(b.file_name().unwrap(), "vpg50-CartPole-v1-seed1-2");
}

#[test]
fn a_stop_request_ends_the_run_with_a_checkpoint() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let stop = AtomicBool::new(false);
    let summary = run(&short("vpg", "CartPole-v1"), &out, &stop, |_, stats| {
        if stats.iteration == 1 {
            stop.store(true, std::sync::atomic::Ordering::SeqCst);
        }
    })
    .unwrap();
    assert!(summary.stopped_early);
    assert_eq!(summary.iterations, 1);
    assert!(TrainedPolicy::load(&out, &critic::device::DeviceSpec::Flex.device().unwrap()).is_ok());
    let status = critic::run::read_status(&out).unwrap();
    assert_eq!(status.state, critic::run::RunState::Stopped);
    assert_eq!(status.checkpoint_iteration, 1);
}

#[test]
fn corrupt_or_missing_checkpoints_give_errors_that_name_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    run(
        &short("vpg", "CartPole-v1"),
        &out,
        &AtomicBool::new(false),
        |_, _| {},
    )
    .unwrap();
    let device = critic::device::DeviceSpec::Flex.device().unwrap();
    let checkpoint = critic::run::checkpoint::latest(&out).unwrap().unwrap();

    let actor = checkpoint.join("actor.bpk");
    let bytes = std::fs::read(&actor).unwrap();
    let sums = checkpoint.join(critic::run::checksums::CHECKSUMS_FILE);
    let broken_actors_are_named = |reseal: bool| {
        for (what, content) in [
            ("truncated", &bytes[..bytes.len() / 2]),
            ("zero-byte", &[][..]),
            ("garbage", &b"not a burnpack file"[..]),
        ] {
            std::fs::write(&actor, content).unwrap();
            if reseal {
                std::fs::remove_file(&sums).unwrap();
                critic::run::checksums::seal(&checkpoint).unwrap();
            }
            let err = TrainedPolicy::load(&out, &device)
                .err()
                .unwrap_or_else(|| panic!("a {what} actor loads"));
            assert!(
                matches!(&err, TrainError::Corrupt { path, .. } if path.ends_with("actor.bpk")),
                "{what}: {err:?}"
            );
            let err = err.to_string();
            assert!(err.contains("actor.bpk"), "{what}: {err}");
        }
    };
    broken_actors_are_named(false);

    // The checksums named the file each time; with checksums that match the broken file (a
    // checkpoint made by hand) the loaders themselves still do.
    broken_actors_are_named(true);

    // A checkpoint without checksums.json is incomplete, and a file it does not list is named.
    std::fs::write(&actor, &bytes).unwrap();
    std::fs::remove_file(&sums).unwrap();
    critic::run::checksums::seal(&checkpoint).unwrap();
    assert!(TrainedPolicy::load(&out, &device).is_ok());
    std::fs::write(checkpoint.join("extra.bin"), b"copied in").unwrap();
    let err = TrainedPolicy::load(&out, &device)
        .err()
        .expect("an unlisted file loads");
    assert!(err.to_string().contains("extra.bin is not listed"), "{err}");
    std::fs::remove_file(checkpoint.join("extra.bin")).unwrap();
    std::fs::remove_file(&sums).unwrap();
    let err = TrainedPolicy::load(&out, &device)
        .err()
        .expect("a checkpoint without checksums loads");
    assert!(
        err.to_string().contains("incomplete") && err.to_string().contains("checksums.json"),
        "{err}"
    );
    critic::run::checksums::seal(&checkpoint).unwrap();

    // Another architecture: the actor of a run with other hidden layers.
    let other = dir.path().join("other");
    let mut wide = short("vpg", "CartPole-v1");
    wide.actor.hidden = vec![8];
    run(&wide, &other, &AtomicBool::new(false), |_, _| {}).unwrap();
    let other_actor = critic::run::checkpoint::latest(&other)
        .unwrap()
        .unwrap()
        .join("actor.bpk");
    // Each below with checksums that match the change, so that the loaders themselves speak.
    let reseal = || {
        std::fs::remove_file(&sums).unwrap();
        critic::run::checksums::seal(&checkpoint).unwrap();
    };
    std::fs::copy(other_actor, &actor).unwrap();
    reseal();
    let err = TrainedPolicy::load(&out, &device)
        .err()
        .expect("an actor of another architecture loads");
    assert!(matches!(err, TrainError::Corrupt { .. }), "{err:?}");
    let err = err.to_string();
    assert!(
        err.contains("actor.bpk") && err.contains("architecture"),
        "{err}"
    );

    std::fs::write(checkpoint.join("normalizer.json"), "{\"stats\": 3}").unwrap();
    std::fs::write(&actor, &bytes).unwrap();
    reseal();
    let err = TrainedPolicy::load(&out, &device)
        .err()
        .expect("a bad normaliser loads")
        .to_string();
    assert!(err.contains("normalizer.json"), "{err}");

    std::fs::remove_file(checkpoint.join("critic.bpk")).unwrap();
    reseal();
    let err = TrainedPolicy::load(&out, &device)
        .err()
        .expect("a missing critic loads")
        .to_string();
    assert!(
        err.contains("critic.bpk") && err.contains("does not exist"),
        "{err}"
    );

    let err = TrainedPolicy::load(dir.path(), &device)
        .err()
        .expect("a folder that is not a run loads");
    assert!(
        matches!(
            err,
            TrainError::RunFolder {
                problem: RunFolderProblem::NotARunFolder,
                ..
            }
        ),
        "{err:?}"
    );
    assert!(err.to_string().contains("not a run folder"), "{err}");

    // The operating system's error is the source of an Io error, and its message is in the
    // error's own.
    let file = dir.path().join("a-file");
    std::fs::write(&file, "").unwrap();
    let config = short("vpg", "CartPole-v1");
    let err = run(
        &config,
        &file.join("run"),
        &AtomicBool::new(false),
        |_, _| {},
    )
    .unwrap_err();
    let TrainError::Io { path, source, .. } = &err else {
        panic!("expected Io, got {err:?}");
    };
    assert!(path.starts_with(&file), "{err}");
    assert!(err.to_string().contains(&source.to_string()), "{err}");
    let inner = std::error::Error::source(&err).expect("a source");
    assert!(
        inner.downcast_ref::<std::io::Error>().is_some(),
        "{inner:?}"
    );
}
