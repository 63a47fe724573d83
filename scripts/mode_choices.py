"""How well a multi-mode actor chooses among its candidates, on its own training-range rollouts.

    python scripts/mode_choices.py results/checkpoints/<run>/best.zip --env VLTSafe/RandomConst-N6-v0

The actor (``TransformerConfig(actor_modes=K)``, :mod:`vltsafe_bench.policies.modes`) rolls
``--scenes`` training-range scenes from reset seed ``--first`` deterministically. At every state
the run's relabelling expert (the demonstrator of the run's ``config.json``, abstaining where it
has no plan) gives its label, as in the relabelling rounds. Printed: how often the chosen
candidate is the one nearest the label, and how often it is far from the label (squared
distance above ``--far``) while another candidate is near it (below ``--near``): states where
the actor had the demonstrator's action and chose another. Per outcome, the mean number of such
states an episode.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np


def choice_quality(candidates: np.ndarray, chosen: int, label: np.ndarray, far: float,
                   near: float) -> tuple[bool, bool]:
    """For one state: is the chosen candidate the one nearest the label, and is it far from the
    label (squared distance > ``far``) while another is near it (< ``near``)? ``candidates`` (K, A)."""
    distance = ((np.asarray(candidates) - np.asarray(label)) ** 2).sum(axis=1)
    return bool(distance.argmin() == chosen), bool(distance[chosen] > far and distance.min() < near)


def labeller_options(config: dict) -> tuple[tuple[str, object], ...]:
    """The relabelling expert's planner options as a run's ``config.json`` records them
    (:meth:`TrainConfig.labeller_options` of the recorded demonstrator fields)."""
    from vltsafe_bench.training.config import TrainConfig

    return TrainConfig(demo_method=config.get("demo_method", "planner"),
                       demo_options=tuple(tuple(option) for option in config.get("demo_options", ())),
                       labels_abstain=bool(config.get("labels_abstain"))).labeller_options()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkpoint", type=Path, help="a multi-mode ReachAvoidDDPG checkpoint (best.zip)")
    parser.add_argument("--config", type=Path, help="the run's config.json (default: beside the checkpoint)")
    parser.add_argument("--env", default="VLTSafe/AllFragileConst-N6-v0")
    parser.add_argument("--scenes", type=int, default=40)
    parser.add_argument("--first", type=int, default=780_000, help="first reset seed (training range)")
    parser.add_argument("--far", type=float, default=0.5, help="squared distance of a wrong choice")
    parser.add_argument("--near", type=float, default=0.1, help="squared distance of a right candidate")
    args = parser.parse_args(argv)
    config_path = args.config or args.checkpoint.parent / "config.json"
    for path in (args.checkpoint, config_path):
        if not path.is_file():
            parser.error(f"{path} does not exist: give a run's best.zip (and its config.json with --config)")
    config = json.loads(config_path.read_text())
    if config.get("demo_method", "planner") != "planner":
        parser.error(f"the run's demonstrator is {config['demo_method']!r}; this script labels with the planner")

    import gymnasium as gym
    import torch

    from vltsafe_bench.algos import ReachAvoidDDPG
    from vltsafe_bench.demonstrations import make_demonstrator
    from vltsafe_bench.eval.seeds import assert_not_training_seed
    from vltsafe_bench.policies.modes import ModeHead

    assert_not_training_seed(args.first + args.scenes - 1)
    torch.set_num_threads(1)
    model = ReachAvoidDDPG.load(args.checkpoint, device="cpu")
    if not isinstance(model.actor.mu, ModeHead):
        parser.error(f"{args.checkpoint} has a single-action actor head: nothing to choose among")
    options = labeller_options(config)
    env = gym.make(args.env)
    states = nearest = wrong = 0
    per_outcome: dict[str, list[int]] = {}
    for seed in range(args.first, args.first + args.scenes):
        expert = make_demonstrator("planner", options)  # a fresh expert a scene, as the rounds' envs have
        obs, _ = env.reset(seed=seed)
        wrong_here = 0
        while True:
            with torch.no_grad():
                batch, _ = model.policy.obs_to_tensor(obs)
                pre_tanh, scores = model.actor_candidates(batch)
            candidates, chosen = torch.tanh(pre_tanh)[0].numpy(), int(scores[0].argmax())
            label, _ = expert.predict(obs, deterministic=True)
            if np.all(np.isfinite(label)):  # the expert abstains (NaN) where it has no plan
                is_nearest, is_wrong = choice_quality(candidates, chosen, label, args.far, args.near)
                states, nearest, wrong = states + 1, nearest + is_nearest, wrong + is_wrong
                wrong_here += is_wrong
            obs, _, terminated, truncated, info = env.step(candidates[chosen])
            if terminated or truncated:
                break
        per_outcome.setdefault(str(info["outcome"]), []).append(wrong_here)
    env.close()
    print(f"{args.env}, {args.scenes} scenes from seed {args.first}: {states} labelled states; the chosen "
          f"candidate is the nearest to the label in {nearest / max(states, 1):.1%}, far from it (> {args.far}) "
          f"while another is near (< {args.near}) in {wrong / max(states, 1):.1%}")
    for outcome, counts in sorted(per_outcome.items()):
        print(f"  {outcome}: {len(counts)} episodes, {np.mean(counts):.1f} such states an episode")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
