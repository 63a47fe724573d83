"""Gradient updates per second of ReachAvoidDDPG, against a bare PyTorch loop of the same update.

For each policy and thread count it times

- ``sb3``: ``ReachAvoidDDPG.train()`` (replay sampling from numpy, the backup, critic and actor
  steps, Polyak averaging, logging), and
- ``bare``: the same networks, optimizers and update written as a plain PyTorch loop on batches
  already in tensors (the compute bound of this update on this machine),

and prints their ratio. The replay buffer holds random token observations with ``--real``
objects per scene (the rest padding), like the benchmark's.

    python scripts/bench_learner.py                      # all policies, 1 and 2 threads
    python scripts/bench_learner.py --policies MlpPolicy --threads 2 --updates 50
"""
from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np
import torch
from torch.nn import functional as F

from vltsafe_bench.algos import ReachAvoidDDPG, reach_avoid_target
from vltsafe_bench.algos.ddpg import polyak_average
from vltsafe_bench.core.features import FIRST_OBJECT_ROW, N_FEATURES, N_TOKENS
from vltsafe_bench.methods import BUILTIN_METHODS

POLICIES = tuple(m.policy for m in BUILTIN_METHODS if m.trainable)


class TokenSpacesEnv(gym.Env):
    """Only the benchmark's spaces: the benchmark does not step an env."""

    observation_space = gym.spaces.Dict({
        "tokens": gym.spaces.Box(-np.inf, np.inf, (N_TOKENS, N_FEATURES), np.float32),
        "token_mask": gym.spaces.Box(0.0, 1.0, (N_TOKENS,), np.float32),
    })
    action_space = gym.spaces.Box(-1.0, 1.0, (3,), np.float32)

    def reset(self, *, seed=None, options=None):
        raise NotImplementedError

    def step(self, action):
        raise NotImplementedError


def random_obs(rng: np.random.Generator, n: int, real_objects: int) -> dict[str, np.ndarray]:
    tokens = rng.normal(size=(n, N_TOKENS, N_FEATURES)).astype(np.float32) * 0.3
    mask = np.zeros((n, N_TOKENS), np.float32)
    mask[:, : FIRST_OBJECT_ROW + real_objects] = 1.0
    tokens *= mask[:, :, None]
    return {"tokens": tokens, "token_mask": mask}


def make_model(policy: str, batch_size: int, transitions: int, real_objects: int) -> ReachAvoidDDPG:
    from vltsafe_bench import policies

    model = ReachAvoidDDPG(getattr(policies, policy), TokenSpacesEnv(), buffer_size=transitions, batch_size=batch_size,
                           learning_rate=1e-4, tau=0.005, gamma=0.99, device="cpu", seed=0,
                           policy_kwargs=dict(optimizer_class=torch.optim.AdamW,
                                              optimizer_kwargs=dict(eps=1e-8, weight_decay=0.01, foreach=True)))
    from stable_baselines3.common.logger import configure

    model.set_logger(configure(None, []))
    rng = np.random.default_rng(0)
    obs, nxt = random_obs(rng, transitions, real_objects), random_obs(rng, transitions, real_objects)
    for i in range(transitions):
        model.replay_buffer.add(
            {k: v[i : i + 1] for k, v in obs.items()}, {k: v[i : i + 1] for k, v in nxt.items()},
            rng.uniform(-1, 1, (1, 3)).astype(np.float32), np.zeros(1), np.array([rng.random() < 0.01]),
            [{"l_x": float(rng.uniform(-0.6, 0.0)), "g_x": float(rng.uniform(-0.01, 0.025))}],
        )
    return model


def time_sb3(model: ReachAvoidDDPG, updates: int) -> float:
    model.train(gradient_steps=2, batch_size=model.batch_size)  # warm-up
    start = time.perf_counter()
    model.train(gradient_steps=updates, batch_size=model.batch_size)
    return updates / (time.perf_counter() - start)


def time_bare(model: ReachAvoidDDPG, updates: int) -> float:
    """The same update as ReachAvoidDDPG.train, with batches pre-sampled into tensors."""
    buf = model.replay_buffer
    batches = [buf.sample(model.batch_size) for _ in range(updates + 2)]
    actor, critic = model.actor, model.critic
    actor_t, critic_t = model.actor_target, model.critic_target
    a_opt, c_opt = actor.optimizer, critic.optimizer

    def update(b):
        with torch.no_grad():
            q_next = critic_t.q1_forward(b.next_observations, actor_t(b.next_observations))
            y = reach_avoid_target(1000.0 * b.l_next, 1000.0 * b.g_next, q_next, b.dones, 0.99)
        loss_q = 1000.0 * F.mse_loss(critic.q1_forward(b.observations, b.actions), y)
        c_opt.zero_grad()
        loss_q.backward()
        torch.nn.utils.clip_grad_norm_(critic.parameters(), 5.0)
        c_opt.step()
        critic.requires_grad_(False)
        loss_pi = -critic.q1_forward(b.observations, actor(b.observations)).mean()
        a_opt.zero_grad()
        loss_pi.backward()
        torch.nn.utils.clip_grad_norm_(actor.parameters(), 5.0)
        a_opt.step()
        critic.requires_grad_(True)
        polyak_average(critic.parameters(), critic_t.parameters(), 0.005)
        polyak_average(actor.parameters(), actor_t.parameters(), 0.005)

    for b in batches[:2]:
        update(b)
    start = time.perf_counter()
    for b in batches[2:]:
        update(b)
    return updates / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--policies", nargs="+", default=list(POLICIES), choices=POLICIES)
    parser.add_argument("--threads", nargs="+", type=int, default=[1, 2])
    parser.add_argument("--batch-size", type=int, default=200)
    parser.add_argument("--updates", type=int, default=None, help="timed updates (default: 5 transformer, 50 MLP)")
    parser.add_argument("--real", type=int, default=6, help="real clutter objects per scene (of 14 slots)")
    parser.add_argument("--repeats", type=int, default=3, help="alternating timings per setting; the best is kept")
    args = parser.parse_args()

    print(f"torch {torch.__version__}, batch {args.batch_size}, {args.real} real objects of 14 slots")
    print(f"{'policy':<14} {'threads':>7} {'sb3 upd/s':>10} {'bare upd/s':>11} {'ratio':>6}")
    for policy in args.policies:
        model = make_model(policy, args.batch_size, transitions=2000, real_objects=args.real)
        updates = args.updates or (50 if policy == "MlpPolicy" else 5)
        for threads in args.threads:
            torch.set_num_threads(threads)
            # alternate, best of --repeats: other jobs on a shared machine only ever slow a run down
            sb3 = bare = 0.0
            for _ in range(args.repeats):
                sb3 = max(sb3, time_sb3(model, updates))
                bare = max(bare, time_bare(model, updates))
            print(f"{policy:<14} {threads:>7} {sb3:>10.2f} {bare:>11.2f} {sb3 / bare:>6.2f}", flush=True)


if __name__ == "__main__":
    main()
