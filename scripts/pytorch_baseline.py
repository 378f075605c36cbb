"""A CleanRL-style PyTorch loop for VPG-K and PPO, the yardstick of `scripts/speed_vs_pytorch.sh`.

Same algorithm and settings as critic (../shared/PAPER.md and critic's defaults): 16 envs x 128
steps, observation normalisation (running mean/var, clip 10), GAE(0.99, 0.95) with bootstrap on
truncation, [64, 64] tanh actor and critic, state-independent log-std -0.5, orthogonal init,
separate Adam optimisers (eps 1e-8), gradient clipping 1.0; VPG-K: K full-batch value steps and
one full-batch policy step; PPO: 10 epochs of minibatches of 64, clip 0.2. Not part of critic
or its test suite: it needs torch (see the script that runs it).

Usage: python scripts/pytorch_baseline.py --algo vpg --value-steps 50 --env Hopper-v5 \
           --total-steps 100352 [--seed 1] [--lr 3e-4]
Prints the wall seconds of the training loop and the mean return of the last 20 episodes.
"""

import argparse
import time

import gymnasium as gym
import numpy as np
import torch
import torch.nn as nn


def layer(i, o, gain):
    lin = nn.Linear(i, o)
    nn.init.orthogonal_(lin.weight, gain)
    nn.init.zeros_(lin.bias)
    return lin


def mlp(i, o, out_gain):
    g = np.sqrt(2)
    return nn.Sequential(layer(i, 64, g), nn.Tanh(), layer(64, 64, g), nn.Tanh(), layer(64, o, out_gain))


class RunningMeanStd:
    def __init__(self, shape):
        self.mean, self.var, self.count = np.zeros(shape), np.ones(shape), 1e-4

    def update(self, x):
        m, v, n = x.mean(0), x.var(0), x.shape[0]
        d, tot = m - self.mean, self.count + n
        self.mean = self.mean + d * n / tot
        self.var = (self.var * self.count + v * n + d**2 * self.count * n / tot) / tot
        self.count = tot

    def norm(self, x):
        return np.clip((x - self.mean) / np.sqrt(self.var + 1e-8), -10, 10)


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--algo", choices=["vpg", "ppo"], default="vpg")
    p.add_argument("--value-steps", type=int, default=50)
    p.add_argument("--env", default="Hopper-v5")
    p.add_argument("--total-steps", type=int, default=100352)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--lr", type=float, default=3e-4)
    a = p.parse_args()
    torch.manual_seed(a.seed)
    n_envs, n_steps, batch = 16, 128, 2048
    envs = gym.vector.SyncVectorEnv(
        [lambda: gym.wrappers.RecordEpisodeStatistics(gym.make(a.env)) for _ in range(n_envs)],
        autoreset_mode=gym.vector.AutoresetMode.SAME_STEP,
    )
    obs_dim = envs.single_observation_space.shape[0]
    act_space = envs.single_action_space
    act_dim = act_space.shape[0]
    actor, critic = mlp(obs_dim, act_dim, 0.01), mlp(obs_dim, 1, 1.0)
    log_std = nn.Parameter(torch.full((act_dim,), -0.5))
    actor_opt = torch.optim.Adam(list(actor.parameters()) + [log_std], lr=a.lr, eps=1e-8)
    critic_opt = torch.optim.Adam(critic.parameters(), lr=a.lr, eps=1e-8)
    rms = RunningMeanStd(obs_dim)

    def dist(o):
        return torch.distributions.Normal(actor(o), log_std.exp())

    start = time.perf_counter()
    raw, _ = envs.reset(seed=a.seed)
    rms.update(raw)
    obs = rms.norm(raw)
    returns = []
    for _ in range(a.total_steps // batch):
        O = np.zeros((n_steps, n_envs, obs_dim), np.float32)
        A = np.zeros((n_steps, n_envs, act_dim), np.float32)
        R = np.zeros((n_steps, n_envs))
        term = np.zeros((n_steps, n_envs))
        trunc = np.zeros((n_steps, n_envs))
        final_v = np.zeros((n_steps, n_envs))
        with torch.no_grad():
            for t in range(n_steps):
                O[t] = obs
                act = dist(torch.as_tensor(obs, dtype=torch.float32)).sample().numpy()
                A[t] = act
                raw, r, te, tr, info = envs.step(np.clip(act, act_space.low, act_space.high))
                R[t], term[t], trunc[t] = r, te, tr
                done = te | tr
                if done.any():
                    fi = info.get("final_info", info)
                    if "episode" in fi:
                        returns.extend(fi["episode"]["r"][fi["_episode"]].tolist())
                    cut = tr & ~te
                    if cut.any():
                        fo = np.stack([info["final_obs"][i] for i in np.nonzero(cut)[0]])
                        fv = critic(torch.as_tensor(rms.norm(fo), dtype=torch.float32)).squeeze(-1)
                        final_v[t, cut] = fv.numpy()
                rms.update(raw)
                obs = rms.norm(raw)
            V = critic(torch.as_tensor(O.reshape(batch, obs_dim))).squeeze(-1).numpy().reshape(n_steps, n_envs)
            last_v = critic(torch.as_tensor(obs, dtype=torch.float32)).squeeze(-1).numpy()
        adv = np.zeros((n_steps, n_envs))
        gae = np.zeros(n_envs)
        for t in reversed(range(n_steps)):
            nxt = last_v if t == n_steps - 1 else V[t + 1]
            done = np.maximum(term[t], trunc[t])
            nxt = np.where(done > 0, np.where(term[t] > 0, 0.0, final_v[t]), nxt)
            delta = R[t] + 0.99 * nxt - V[t]
            gae = delta + 0.99 * 0.95 * (1 - done) * gae
            adv[t] = gae
        ret = adv + V
        bo = torch.as_tensor(O.reshape(batch, obs_dim))
        ba = torch.as_tensor(A.reshape(batch, act_dim))
        badv = torch.as_tensor(adv.reshape(batch), dtype=torch.float32)
        bret = torch.as_tensor(ret.reshape(batch), dtype=torch.float32)

        def step(opt, params, loss):
            opt.zero_grad()
            loss.backward()
            nn.utils.clip_grad_norm_(params, 1.0)
            opt.step()

        if a.algo == "vpg":
            lp = dist(bo).log_prob(ba).sum(-1)
            step(actor_opt, list(actor.parameters()) + [log_std], -(lp * badv).mean())
            for _ in range(a.value_steps):
                step(critic_opt, critic.parameters(), ((critic(bo).squeeze(-1) - bret) ** 2).mean())
        else:
            with torch.no_grad():
                old = dist(bo).log_prob(ba).sum(-1)
            for _ in range(10):
                for idx in torch.randperm(batch).split(64):
                    ratio = (dist(bo[idx]).log_prob(ba[idx]).sum(-1) - old[idx]).exp()
                    pg = -torch.min(ratio * badv[idx], ratio.clamp(0.8, 1.2) * badv[idx]).mean()
                    step(actor_opt, list(actor.parameters()) + [log_std], pg)
                    vl = ((critic(bo[idx]).squeeze(-1) - bret[idx]) ** 2).mean()
                    step(critic_opt, critic.parameters(), vl)
    wall = time.perf_counter() - start
    recent = np.mean(returns[-20:]) if returns else float("nan")
    print(f"pytorch {a.algo} {a.env}: {a.total_steps // batch * batch} steps in {wall:.1f} s "
          f"({a.total_steps // batch * batch / wall:.0f} steps/s); last 20 episodes {recent:.1f}")


if __name__ == "__main__":
    main()
