"""Bring your own method: a stock stable-baselines3 agent trained on reward − λ·cost.

The env runs in cost mode (``on_violation="continue"``): a violation does not end the episode,
every violating step costs 1.0 (``info["cost"]``), and :class:`CostPenaltyWrapper` hands the
agent ``min(l_x, g_x) − λ·cost``. SB3's SAC or PPO learns from that as from any reward; with
``--obs-mode tokens`` (default) it reads the Dict observation through ``MultiInputPolicy``, with
``--obs-mode state`` the flat vector through ``MlpPolicy``. A Lagrangian method would adapt λ
from the episode costs instead of fixing it; this script is the fixed-λ starting point.

After training it runs a few deterministic episodes through :class:`SafetyGymnasiumWrapper`
(``(obs, reward, cost, terminated, truncated, info)``) and prints each episode's return (of the
env's own reward), summed cost and outcome. These episodes use training-range seeds; benchmark
numbers come from ``vltsafe-bench evaluate`` on the published seeds (terminate mode).

    python examples/train_cost_penalty.py --steps 50000 --algo sac --penalty 0.5 --out runs/sac-penalty
    python examples/train_cost_penalty.py --steps 64 --eval-episodes 1      # a smoke run

CPU only is fine: SAC with MultiInputPolicy on this env is a small MLP over the flattened tokens.
"""
from __future__ import annotations

import argparse
import dataclasses
from dataclasses import dataclass
from pathlib import Path

import gymnasium as gym
import numpy as np

import vltsafe_bench  # noqa: F401 - registers the env ids
from vltsafe_bench.envs.safety import CostPenaltyWrapper, SafetyGymnasiumWrapper
from vltsafe_bench.training.config import EVAL_SEED_BASE

ALGOS = ("sac", "ppo")


@dataclass(frozen=True)
class Config:
    env_id: str = "VLTSafe/RandomConst-N6-v0"
    """Registered env id (any domain and number of objects)."""
    algo: str = "sac"
    """``sac`` or ``ppo`` (stable-baselines3, default hyperparameters except those below)."""
    steps: int = 20_000
    """Env steps of training."""
    penalty: float = 0.5
    """λ: reward units taken per unit of cost (one violating step costs 1.0)."""
    obs_mode: str = "tokens"
    """``tokens`` (MultiInputPolicy) or ``state`` (MlpPolicy)."""
    seed: int = 0
    """Run seed (< 10**6): seeds torch, numpy, the action space and the env's first reset."""
    eval_episodes: int = 5
    """Deterministic episodes after training, seeds EVAL_SEED_BASE + i (training range)."""
    out: str | None = None
    """Folder for ``model.zip`` (not saved when unset)."""


def make_env(config: Config) -> gym.Env:
    return gym.make(config.env_id, obs_mode=config.obs_mode, on_violation="continue")


def make_model(config: Config, env: gym.Env):
    from stable_baselines3 import PPO, SAC

    policy = "MultiInputPolicy" if config.obs_mode == "tokens" else "MlpPolicy"
    common = dict(seed=config.seed, device="cpu", verbose=0)
    if config.algo == "sac":
        # SB3's default buffer holds 10**6 transitions (~2.6 GB of tokens); keep it to the run.
        return SAC(policy, env, buffer_size=max(config.steps, 1_000), learning_starts=min(1_000, config.steps // 2),
                   **common)
    n_steps = max(64, min(2_048, config.steps) // 64 * 64)  # a multiple of the batch size
    return PPO(policy, env, n_steps=n_steps, batch_size=64, **common)


def evaluate(model, config: Config) -> list[dict]:
    env = SafetyGymnasiumWrapper(make_env(config))
    episodes = []
    for i in range(config.eval_episodes):
        obs, info = env.reset(seed=EVAL_SEED_BASE + i)
        episode_return = episode_cost = 0.0
        terminated = truncated = False
        while not (terminated or truncated):
            action, _ = model.predict(obs, deterministic=True)
            obs, reward, cost, terminated, truncated, info = env.step(action)
            episode_return += reward
            episode_cost += cost
        outcome = info["outcome"] if terminated else "timeout"
        episodes.append(dict(seed=EVAL_SEED_BASE + i, episode_return=episode_return, cost=episode_cost,
                             violation_steps=info["violation_steps"], outcome=outcome))
    env.close()
    return episodes


def main(argv: list[str] | None = None) -> list[dict]:
    defaults = Config()
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--env", dest="env_id", default=defaults.env_id)
    parser.add_argument("--algo", choices=ALGOS, default=defaults.algo)
    parser.add_argument("--steps", type=int, default=defaults.steps)
    parser.add_argument("--penalty", type=float, default=defaults.penalty, help="λ (default %(default)s)")
    parser.add_argument("--obs-mode", choices=("tokens", "state"), default=defaults.obs_mode)
    parser.add_argument("--seed", type=int, default=defaults.seed)
    parser.add_argument("--eval-episodes", type=int, default=defaults.eval_episodes)
    parser.add_argument("--out", default=defaults.out)
    config = dataclasses.replace(defaults, **vars(parser.parse_args(argv)))
    if config.steps < 1:
        parser.error(f"--steps must be >= 1, got {config.steps}")

    # --- seeding: SB3's seed= seeds torch, numpy, random, the action space and the first reset
    env = CostPenaltyWrapper(make_env(config), config.penalty)
    model = make_model(config, env)
    model.learn(total_timesteps=config.steps)
    env.close()
    if config.out:
        Path(config.out).mkdir(parents=True, exist_ok=True)
        model.save(Path(config.out) / "model.zip")

    episodes = evaluate(model, config)
    for e in episodes:
        print(f"seed {e['seed']}: return {e['episode_return']:.2f}  cost {e['cost']:.0f} "
              f"({e['violation_steps']} violating steps)  {e['outcome']}")
    if episodes:
        print(f"mean over {len(episodes)}: return {np.mean([e['episode_return'] for e in episodes]):.2f}  "
              f"cost {np.mean([e['cost'] for e in episodes]):.1f}")
    return episodes


if __name__ == "__main__":
    main()
