"""Record Gymnasium classic-control trajectories for critic-envs' Rust ports.

Pinned to Gymnasium 1.2.3 (asserted below): `envs/src/classic/` ports that release's
`CartPole-v1`, `Pendulum-v1`, `MountainCarContinuous-v0` and `Acrobot-v1`, and
`envs/tests/classic_vs_gymnasium.rs` replays the trajectories recorded here and checks the Rust
envs reproduce them (observations and rewards within 1e-5, terminated/truncated exactly).

For each env and a few seeds, the script makes the env with `gymnasium.make(id)` (so the
registered `TimeLimit` applies), resets it with the seed, records `env.unwrapped.state` as
float64, then steps a fixed action sequence (random from a seeded numpy generator, or a simple
feedback policy to reach a termination; continuous actions include out-of-bounds ones, which the
envs clip) until the episode ends or a step cap, recording each action, observation (float32
widened to float64), reward, terminated and truncated (stored column by column). Non-finite
space bounds are written as "inf"/"-inf". The Rust test only needs the recorded state, since
numpy's RNG is not reproduced in Rust.

Writes `envs/tests/fixtures/<id>.json`. Run from anywhere with the project's venv:

    /work/main/.venv/bin/python scripts/record_classic_fixtures.py
"""

import json
from pathlib import Path

import gymnasium
import numpy as np

assert gymnasium.__version__ == "1.2.3", (
    f"the fixtures are pinned to Gymnasium 1.2.3, found {gymnasium.__version__}"
)

OUT_DIR = Path(__file__).resolve().parent.parent / "envs" / "tests" / "fixtures"

# Most trajectories stop after this many steps (or at the end of the episode) to keep the
# fixtures small; the ones meant to reach the time limit run on to it.
STEP_CAP = 300


def cartpole_random(rng, obs):
    return int(rng.integers(0, 2))


def cartpole_balance(rng, obs):
    # Push towards the side the pole leans/falls to, with a little noise: long episodes.
    if rng.random() < 0.1:
        return int(rng.integers(0, 2))
    return int(obs[2] + 0.5 * obs[3] > 0.0)


def box_random(low, high):
    def policy(rng, obs):
        return rng.uniform(low, high, size=(1,)).astype(np.float64)

    return policy


def mountain_car_pump(rng, obs):
    # Push (beyond the bounds, so the env clips) along the velocity: reaches the goal.
    return np.array([1.3 if obs[1] >= 0.0 else -1.3]) + rng.normal(0.0, 0.2, size=(1,))


def acrobot_random(rng, obs):
    return int(rng.integers(0, 3))


def acrobot_pump(rng, obs):
    # Torque along the second link's angular velocity, with a little noise: swings up and
    # terminates within a few hundred steps.
    if rng.random() < 0.1:
        return int(rng.integers(0, 3))
    return 2 if obs[5] >= 0.0 else 0


# id -> list of (seed, policy name, policy, step cap or None for "until the episode ends").
EPISODES = {
    "CartPole-v1": [
        (0, "random", cartpole_random, STEP_CAP),
        (1, "random", cartpole_random, STEP_CAP),
        (2, "random", cartpole_random, STEP_CAP),
        (3, "balance", cartpole_balance, None),  # reaches the time limit
    ],
    "Pendulum-v1": [
        (0, "uniform(-3, 3)", box_random(-3.0, 3.0), None),  # reaches the time limit
        (1, "uniform(-2, 2)", box_random(-2.0, 2.0), 100),
        (2, "uniform(-10, 10)", box_random(-10.0, 10.0), 100),
    ],
    "MountainCarContinuous-v0": [
        (0, "uniform(-1.5, 1.5)", box_random(-1.5, 1.5), 150),
        (1, "pump", mountain_car_pump, None),  # terminates at the goal
        (2, "uniform(-1, 1)", box_random(-1.0, 1.0), None),  # reaches the time limit, 999
    ],
    "Acrobot-v1": [
        (0, "random", acrobot_random, STEP_CAP),
        (1, "pump", acrobot_pump, None),  # terminates
        (2, "pump", acrobot_pump, None),
    ],
}


def floats(x):
    return [float(v) for v in np.asarray(x, dtype=np.float64).ravel()]


def bounds(x):
    # JSON has no infinities: unbounded elements are written as the strings "inf" and "-inf".
    return [v if np.isfinite(v) else ("inf" if v > 0 else "-inf") for v in floats(x)]


def space_json(space):
    if isinstance(space, gymnasium.spaces.Discrete):
        return {"discrete": int(space.n)}
    return {"low": bounds(space.low), "high": bounds(space.high), "shape": list(space.shape)}


def record_episode(env_id, seed, policy_name, policy, cap):
    env = gymnasium.make(env_id)
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(1000 + seed)
    episode = {
        "seed": seed,
        "policy": policy_name,
        "reset_obs": floats(obs),
        "state": floats(env.unwrapped.state),
        # One entry per step, column by column to keep the files small: step t took
        # actions[t] and returned obs[t], rewards[t], terminated[t], truncated[t].
        "actions": [],
        "obs": [],
        "rewards": [],
        "terminated": [],
        "truncated": [],
    }
    while cap is None or len(episode["actions"]) < cap:
        action = policy(rng, obs)
        obs, reward, terminated, truncated, _ = env.step(action)
        episode["actions"].append(action if isinstance(action, int) else floats(action))
        episode["obs"].append(floats(obs))
        episode["rewards"].append(float(reward))
        episode["terminated"].append(bool(terminated))
        episode["truncated"].append(bool(truncated))
        if terminated or truncated:
            break
    env.close()
    end = "terminated" if terminated else "truncated" if truncated else "cut"
    print(f"{env_id} seed {seed} ({policy_name}): {len(episode['actions'])} steps, {end}")
    return episode


def main():
    OUT_DIR.mkdir(parents=True, exist_ok=True)
    for env_id, episodes in EPISODES.items():
        env = gymnasium.make(env_id)
        fixture = {
            "id": env_id,
            "gymnasium_version": gymnasium.__version__,
            "max_episode_steps": env.spec.max_episode_steps,
            "observation_space": space_json(env.observation_space),
            "action_space": space_json(env.action_space),
            "episodes": [record_episode(env_id, *spec) for spec in episodes],
        }
        env.close()
        path = OUT_DIR / f"{env_id}.json"
        path.write_text(json.dumps(fixture, separators=(",", ":"), allow_nan=False) + "\n")
        print(f"wrote {path} ({path.stat().st_size / 1024:.0f} KiB)")


if __name__ == "__main__":
    main()
