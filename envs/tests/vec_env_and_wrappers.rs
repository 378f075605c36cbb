//! `VecEnv`'s autoreset and seeding, and `TimeLimit`'s truncation, on the native envs.

use critic_envs::{Action, Env, VecEnv, env_seeds, make};

#[test]
fn env_seeds_are_seed_plus_index() {
    assert_eq!(env_seeds(7, 3), vec![7, 8, 9]);
    assert_eq!(env_seeds(u64::MAX, 2), vec![u64::MAX, 0]);
    assert!(env_seeds(1, 0).is_empty());
}

/// A VecEnv of CartPoles gives what single envs seeded `seed + i` give, and on an episode's end
/// hands back its final observation and starts the next episode at once.
#[test]
fn vec_env_autoresets_like_single_envs() {
    const N: usize = 3;
    const SEED: u64 = 42;
    let mut vec = VecEnv::new((0..N).map(|_| make("CartPole-v1").unwrap()).collect()).unwrap();
    let mut single: Vec<Box<dyn Env>> = (0..N).map(|_| make("CartPole-v1").unwrap()).collect();

    let obs = vec.reset(SEED).unwrap();
    let dim = vec.obs_dim();
    assert_eq!((dim, obs.len()), (4, N * 4));
    for (i, env) in single.iter_mut().enumerate() {
        let first = env.reset(Some(SEED + i as u64)).unwrap().obs;
        assert_eq!(
            obs[i * dim..(i + 1) * dim],
            first[..],
            "env {i} is seeded with seed + {i}"
        );
    }
    assert_ne!(obs[..dim], obs[dim..2 * dim], "envs get different seeds");

    let mut episodes_ended = [0usize; N];
    for t in 0..200 {
        // Env i pushes one way for a while, then the other: every episode ends within ~20 steps.
        let actions: Vec<Action> = (0..N)
            .map(|i| Action::Discrete((t / (5 + i)) % 2))
            .collect();
        let out = vec.step(&actions).unwrap();
        for (i, env) in single.iter_mut().enumerate() {
            let step = env.step(&actions[i]).unwrap();
            let row = &out.obs[i * dim..(i + 1) * dim];
            assert_eq!(out.rewards[i], step.reward);
            assert_eq!(
                (out.terminated[i], out.truncated[i]),
                (step.terminated, step.truncated)
            );
            if step.done() {
                episodes_ended[i] += 1;
                assert_eq!(
                    out.final_obs[i].as_deref(),
                    Some(&step.obs[..]),
                    "env {i}, step {t}: final obs"
                );
                // The vector resets without a seed, continuing the env's RNG.
                let reset = env.reset(None).unwrap().obs;
                assert_eq!(
                    row,
                    &reset[..],
                    "env {i}, step {t}: the returned obs is the reset one"
                );
                assert_ne!(row, &step.obs[..]);
                assert!(
                    row.iter().all(|x| x.abs() <= 0.05),
                    "a fresh CartPole state: {row:?}"
                );
            } else {
                assert_eq!(out.final_obs[i], None, "env {i}, step {t}");
                assert_eq!(row, &step.obs[..], "env {i}, step {t}");
            }
        }
    }
    assert!(
        episodes_ended.iter().all(|&n| n >= 2),
        "episodes ended: {episodes_ended:?}"
    );
}

#[test]
fn time_limit_truncates_pendulum_at_step_200() {
    let mut env = make("Pendulum-v1").unwrap();
    assert_eq!(env.max_episode_steps(), Some(200));
    env.reset(Some(3)).unwrap();
    for t in 1..=200 {
        let step = env.step(&Action::Box(vec![0.5])).unwrap();
        assert!(!step.terminated, "step {t}: Pendulum never terminates");
        assert_eq!(step.truncated, t == 200, "step {t}");
    }
    // A reset starts a new episode with a fresh count.
    env.reset(None).unwrap();
    for t in 1..=200 {
        assert_eq!(
            env.step(&Action::Box(vec![-0.5])).unwrap().truncated,
            t == 200,
            "step {t}"
        );
    }
}
