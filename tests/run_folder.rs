//! What a run leaves behind: config, spaces, CSV, actor, critic and normaliser, loadable
//! into a policy that acts; and how it treats existing runs, a stop request and bad files.

use std::sync::atomic::AtomicBool;

use critic::envs::{Action, Env};
use critic::logger::COLUMNS;
use critic::{ActMode, Policy, TrainConfig, run};
use rand::SeedableRng;

fn short(algo: &str, env: &str) -> TrainConfig {
    let mut c = TrainConfig::preset(algo, env).unwrap();
    c.total_steps = c.batch_size() as u64 * 3;
    c.eval_every = c.total_steps;
    c
}

#[test]
fn a_run_folder_holds_everything_and_loads_back_into_a_policy() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let config = short("ppo", "Pendulum-v1");
    let summary = run(&config, &out, &AtomicBool::new(false), |_, _| {}).unwrap();
    assert_eq!((summary.iterations, summary.stopped_early), (3, false));
    for f in [
        "config.toml",
        "spaces.json",
        "progress.csv",
        "learning_curve.svg",
        "actor.bpk",
        "critic.bpk",
        "normalizer.json",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    assert_eq!(TrainConfig::load(&out.join("config.toml")).unwrap(), config);
    let csv = std::fs::read_to_string(out.join("progress.csv")).unwrap();
    let lines: Vec<_> = csv.lines().collect();
    assert_eq!(lines[0], COLUMNS.join(","));
    assert_eq!(lines.len(), 4);

    let policy = Policy::load(&out, &critic::device::Backend::Flex.device()).unwrap();
    let mut env = critic::envs::make("Pendulum-v1").unwrap();
    let obs = env.reset(Some(3)).unwrap().obs;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    let a = policy.act(&obs, ActMode::Deterministic, &mut rng).unwrap();
    assert_eq!(
        a,
        policy.act(&obs, ActMode::Deterministic, &mut rng).unwrap(),
        "deterministic acts differ"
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
    assert!(policy.value(&obs).unwrap().is_finite());
    assert!(
        policy
            .act(&[0.0; 5], ActMode::Deterministic, &mut rng)
            .is_err(),
        "a wrong observation length is accepted"
    );
}

#[test]
fn a_discrete_policy_loads_and_picks_a_valid_action() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    run(
        &short("vpg", "CartPole-v1"),
        &out,
        &AtomicBool::new(false),
        |_, _| {},
    )
    .unwrap();
    let policy = Policy::load(&out, &critic::device::Backend::Flex.device()).unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    let obs = critic::envs::make("CartPole-v1")
        .unwrap()
        .reset(Some(0))
        .unwrap()
        .obs;
    for mode in [ActMode::Deterministic, ActMode::Sampled] {
        assert!(matches!(
            policy.act(&obs, mode, &mut rng).unwrap(),
            Action::Discrete(0 | 1)
        ));
    }
}

#[test]
fn an_existing_run_is_never_overwritten() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let config = short("vpg", "CartPole-v1");
    run(&config, &out, &AtomicBool::new(false), |_, _| {}).unwrap();
    let before = std::fs::read(out.join("progress.csv")).unwrap();
    let err = run(&config, &out, &AtomicBool::new(false), |_, _| {})
        .unwrap_err()
        .to_string();
    assert!(err.contains("already holds a run"), "{err}");
    assert_eq!(std::fs::read(out.join("progress.csv")).unwrap(), before);
    let fresh = critic::run::fresh_run_dir(dir.path(), &config);
    assert_ne!(fresh, out);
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
    assert!(Policy::load(&out, &critic::device::Backend::Flex.device()).is_ok());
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
    let device = critic::device::Backend::Flex.device();

    let actor = out.join("actor.bpk");
    let bytes = std::fs::read(&actor).unwrap();
    std::fs::write(&actor, &bytes[..bytes.len() / 2]).unwrap();
    let err = Policy::load(&out, &device)
        .err()
        .expect("a truncated actor loads")
        .to_string();
    assert!(err.contains("actor.bpk"), "{err}");

    std::fs::write(&actor, b"not a burnpack file").unwrap();
    let err = Policy::load(&out, &device)
        .err()
        .expect("a garbage actor loads")
        .to_string();
    assert!(err.contains("actor.bpk"), "{err}");

    std::fs::write(out.join("normalizer.json"), "{\"stats\": 3}").unwrap();
    std::fs::write(&actor, &bytes).unwrap();
    let err = Policy::load(&out, &device)
        .err()
        .expect("a bad normaliser loads")
        .to_string();
    assert!(err.contains("normalizer.json"), "{err}");

    std::fs::remove_file(out.join("critic.bpk")).unwrap();
    let err = Policy::load(&out, &device)
        .err()
        .expect("a missing critic loads")
        .to_string();
    assert!(
        err.contains("critic.bpk") && err.contains("does not exist"),
        "{err}"
    );
}
