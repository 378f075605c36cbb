//! `VecEnv` on a pool of threads (`set_threads`) returns exactly what it returns in the calling
//! thread: the same steps, the same saved states, and, of several failing envs, the error of
//! the lowest index.

use critic_envs::{Action, BoxSpace, Env, EnvError, Reset, Space, Step, VecEnv, VecStep, make_vec};

/// Actions that depend on the env index and the step, Box ones out of bounds half the time.
fn actions(space: &Space, n: usize, t: usize) -> Vec<Action> {
    (0..n)
        .map(|i| match space {
            Space::Discrete(k) => Action::Discrete((t / (3 + i) + i) % k),
            Space::Box(b) => Action::Box(
                (0..b.flat_dim())
                    .map(|j| ((t * 7 + i * 5 + j * 3 + t / 5) % 11) as f64 - 5.0)
                    .collect(),
            ),
        })
        .collect()
}

fn run(vec: &mut VecEnv, from: usize, steps: usize) -> Vec<VecStep> {
    (from..from + steps)
        .map(|t| {
            let a = actions(vec.action_space(), vec.num_envs(), t);
            vec.step(&a).unwrap()
        })
        .collect()
}

#[test]
fn the_pure_rust_envs_step_the_same_on_one_two_and_three_threads() {
    for (id, steps) in [
        ("CartPole-v1", 400),
        ("Pendulum-v1", 450),
        ("Acrobot-v1", 600),
        ("MountainCarContinuous-v0", 1100),
    ] {
        let n = 5;
        let runs: Vec<_> = [1, 2, 3]
            .into_iter()
            .map(|threads| {
                let mut vec = make_vec(id, n).unwrap();
                vec.set_threads(threads).unwrap();
                assert_eq!(vec.threads(), threads, "{id}");
                let first = vec.reset(11).unwrap();
                let mut steps = run(&mut vec, 0, steps);
                // Save, reset and restore on the threads too.
                let saved = vec.save_state().unwrap();
                vec.reset(3).unwrap();
                vec.load_state(&saved, 0).unwrap();
                steps.extend(run(&mut vec, 10_000, 50));
                (first, steps, vec.save_state().unwrap())
            })
            .collect();
        let ended: usize = runs[0]
            .1
            .iter()
            .map(|s| s.episodes.iter().flatten().count())
            .sum();
        assert!(ended >= n, "{id}: only {ended} episodes ended");
        for (threads, other) in [(2, &runs[1]), (3, &runs[2])] {
            assert!(
                runs[0] == *other,
                "{id}: {threads} threads step differently"
            );
        }
    }
}

#[test]
fn thread_counts_are_capped_at_the_envs_and_zero_means_every_core() {
    let mut vec = make_vec("CartPole-v1", 2).unwrap();
    assert_eq!(vec.threads(), 1, "a new vector steps in the calling thread");
    vec.set_threads(8).unwrap();
    assert_eq!(vec.threads(), 2);
    vec.set_threads(0).unwrap();
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    assert_eq!(vec.threads(), cores.min(2));
    vec.set_threads(1).unwrap();
    assert_eq!(vec.threads(), 1);
}

/// An env that counts its steps and fails at chosen ones: a NaN observation, or an error.
struct Failing {
    spaces: (Space, Space),
    t: u64,
    nan_at: Option<u64>,
    error_at: Option<u64>,
    /// Sleeps this long per step, so that later envs finish first on a pool.
    sleep_ms: u64,
}

impl Failing {
    fn boxed(nan_at: Option<u64>, error_at: Option<u64>, sleep_ms: u64) -> Box<dyn Env> {
        Box::new(Self {
            spaces: (
                Space::Box(BoxSpace::uniform(-1e9, 1e9, 1)),
                Space::Box(BoxSpace::uniform(-1.0, 1.0, 1)),
            ),
            t: 0,
            nan_at,
            error_at,
            sleep_ms,
        })
    }
}

impl Env for Failing {
    fn id(&self) -> &str {
        "Failing-v0"
    }
    fn observation_space(&self) -> &Space {
        &self.spaces.0
    }
    fn action_space(&self) -> &Space {
        &self.spaces.1
    }
    fn reset(&mut self, _seed: Option<u64>) -> Result<Reset, EnvError> {
        Ok(Reset {
            obs: vec![self.t as f64],
            info: Default::default(),
        })
    }
    fn step(&mut self, _: &Action) -> Result<Step, EnvError> {
        std::thread::sleep(std::time::Duration::from_millis(self.sleep_ms));
        self.t += 1;
        if self.error_at == Some(self.t) {
            return Err(EnvError::Other {
                env: self.id().into(),
                message: format!("failed on purpose at step {}", self.t),
            });
        }
        let obs = if self.nan_at == Some(self.t) {
            f64::NAN
        } else {
            self.t as f64
        };
        Ok(Step {
            obs: vec![obs],
            reward: 1.0,
            terminated: false,
            truncated: false,
            info: Default::default(),
        })
    }
}

#[test]
fn of_several_failing_envs_the_lowest_index_wins_on_any_thread_count() {
    for threads in [1, 2, 3, 4] {
        // Env 0 is slow and fine; envs 1 (NaN) and 3 (an error) fail at step 3, env 2 at 4.
        let mut vec = VecEnv::new(vec![
            Failing::boxed(None, None, 20),
            Failing::boxed(Some(3), None, 10),
            Failing::boxed(Some(4), None, 0),
            Failing::boxed(None, Some(3), 0),
        ])
        .unwrap();
        vec.set_threads(threads).unwrap();
        vec.reset(0).unwrap();
        let a = vec![Action::Box(vec![0.5]); 4];
        for _ in 0..2 {
            vec.step(&a).unwrap();
        }
        match vec.step(&a) {
            Err(EnvError::NonFinite {
                index: 1, step: 3, ..
            }) => {}
            other => panic!("{threads} threads: expected env 1's NaN at step 3, got {other:?}"),
        }

        // Only env 3's error at its step 3 (env 1 is fine): that error is returned.
        let mut vec = VecEnv::new(vec![
            Failing::boxed(None, None, 20),
            Failing::boxed(None, None, 0),
            Failing::boxed(None, Some(3), 5),
            Failing::boxed(Some(3), None, 0),
        ])
        .unwrap();
        vec.set_threads(threads).unwrap();
        vec.reset(0).unwrap();
        for _ in 0..2 {
            vec.step(&a).unwrap();
        }
        let err = vec.step(&a).unwrap_err().to_string();
        assert!(
            err.contains("failed on purpose at step 3"),
            "{threads}: {err}"
        );

        // An invalid action is reported with its env's index, before any env fails later.
        let mut bad = a.clone();
        bad[2] = Action::Box(vec![0.0, 0.0]);
        let err = vec.step(&bad).unwrap_err().to_string();
        assert!(err.contains("env 2 of the vector"), "{threads}: {err}");
        assert!(vec.step(&a[..3]).is_err(), "too few actions");
    }
}
