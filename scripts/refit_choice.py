"""Refit only how a multi-mode actor chooses among its candidates, on its own relabelled rollouts.

    python scripts/refit_choice.py results/checkpoints/<run>/best.zip --env VLTSafe/RandomConst-N6-v0 \
        --out refit.zip

The actor (:mod:`vltsafe_bench.policies.modes`) rolls ``--scenes`` training-range scenes from reset
seed ``--first`` deterministically, and the run's relabelling expert labels every state (as
``scripts/mode_choices.py`` does). The candidates stay exactly as they are: only the score rows of
the mode head's last layer are refitted, a weighted logistic regression on the head's last hidden
features. Its target in each state is the candidate nearest the label; its weight is how much
the choice matters there (the squared distance of the farthest candidate minus that of the
nearest), so states where the candidates agree teach nothing. ``--rounds`` repeats the rollouts
with the refitted actor (on the next seeds) and refits on all states so far. A fifth of the
scenes of each round is held out: it chooses among the fits of the ``--pulls`` (and keeps the
scores as they were unless one chooses better there) and reports the choice's accuracy.
"""
from __future__ import annotations

import argparse
import importlib.util
import json
from pathlib import Path

import numpy as np


def choice_targets(candidates: np.ndarray, labels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per state, the index of the candidate nearest the label and how much the choice matters
    (largest minus smallest squared distance). ``candidates`` (N, K, A), ``labels`` (N, A)."""
    distance = ((candidates - labels[:, None]) ** 2).sum(axis=2)  # (N, K)
    return distance.argmin(axis=1), distance.max(axis=1) - distance.min(axis=1)


def fit_scores(hidden, targets, weights, weight, bias, steps: int = 300, pull: float = 1e-3):
    """Weighted cross-entropy of ``hidden @ weight.T + bias`` against ``targets``, by L-BFGS from the
    given rows, plus ``pull`` times their squared distance from where they started."""
    import torch

    start_w, start_b = weight.detach().clone(), bias.detach().clone()
    w, b = start_w.clone().requires_grad_(True), start_b.clone().requires_grad_(True)
    x, y = torch.as_tensor(hidden), torch.as_tensor(targets)
    share = torch.as_tensor(weights / max(float(weights.sum()), 1e-12), dtype=x.dtype)
    optimiser = torch.optim.LBFGS([w, b], max_iter=steps, line_search_fn="strong_wolfe")

    def loss():
        optimiser.zero_grad()
        ce = torch.nn.functional.cross_entropy(x @ w.T + b, y, reduction="none")
        value = (share * ce).sum() + pull * (((w - start_w) ** 2).sum() + ((b - start_b) ** 2).sum())
        value.backward()
        return value

    optimiser.step(loss)
    return w.detach(), b.detach()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkpoint", type=Path, help="a multi-mode ReachAvoidDDPG checkpoint (best.zip)")
    parser.add_argument("--config", type=Path, help="the run's config.json (default: beside the checkpoint)")
    parser.add_argument("--env", default="VLTSafe/AllFragileConst-N6-v0")
    parser.add_argument("--out", type=Path, required=True, help="where to write the refitted checkpoint")
    parser.add_argument("--scenes", type=int, default=200, help="scenes a round")
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--first", type=int, default=790_000, help="first reset seed (training range)")
    parser.add_argument("--pulls", type=float, nargs="+", default=[1e-3, 1e-2, 1e-1],
                        help="pulls of the score rows to their start to try; the held-out states choose")
    args = parser.parse_args(argv)
    if args.scenes < 5 or args.rounds < 1:
        parser.error(f"--scenes must be >= 5 (a fifth is held out) and --rounds >= 1, "
                     f"got {args.scenes} and {args.rounds}")
    config_path = args.config or args.checkpoint.parent / "config.json"
    for path in (args.checkpoint, config_path):
        if not path.is_file():
            parser.error(f"{path} does not exist: give a run's best.zip (and its config.json with --config)")
    if args.out.exists():
        parser.error(f"{args.out} exists: this script never overwrites a checkpoint")

    import gymnasium as gym
    import torch

    from vltsafe_bench.algos import ReachAvoidDDPG
    from vltsafe_bench.demonstrations import make_demonstrator
    from vltsafe_bench.eval.periodic import stack_observations, step_in_lockstep
    from vltsafe_bench.eval.seeds import assert_not_training_seed
    from vltsafe_bench.policies.modes import ModeHead
    from vltsafe_bench.training.dagger import ROLLOUT_ENVS

    spec = importlib.util.spec_from_file_location("mode_choices", Path(__file__).parent / "mode_choices.py")
    mode_choices = importlib.util.module_from_spec(spec)  # its labeller, beside this script
    spec.loader.exec_module(mode_choices)

    assert_not_training_seed(args.first + args.scenes * args.rounds - 1)
    torch.set_num_threads(1)
    model = ReachAvoidDDPG.load(args.checkpoint, device="cpu")
    head = model.actor.mu
    if not isinstance(head, ModeHead):
        parser.error(f"{args.checkpoint} has a single-action actor head: nothing to choose among")
    options = mode_choices.labeller_options(json.loads(config_path.read_text()))
    rows = head.score_rows()
    last = head.net[-1]
    envs = [gym.make(args.env) for _ in range(ROLLOUT_ENVS)]
    expert = make_demonstrator("planner", options)  # stateless: one serves every env

    def hidden_and_candidates(observations: list) -> tuple[np.ndarray, np.ndarray]:
        """The head's last hidden features and its candidate actions for a list of observations, in
        batches; neither changes when only the score rows do, so each state is passed once."""
        hidden, candidates = [], []
        for start in range(0, len(observations), 1024):
            batch, _ = model.policy.obs_to_tensor(stack_observations(observations[start:start + 1024]))
            with torch.no_grad():
                features = model.actor.extract_features(batch, model.actor.features_extractor)
                hidden.append(head.net[:-1](features).numpy())
                candidates.append(torch.tanh(head.candidates(features)[0]).numpy())
        return np.concatenate(hidden), np.concatenate(candidates)

    pools: dict[str, list[tuple]] = {"fit": [], "held": []}  # per round: hidden, candidates, labels
    for index in range(args.rounds):
        seeds = list(range(args.first + index * args.scenes, args.first + (index + 1) * args.scenes))
        labelled: dict[str, tuple[list, list]] = {"fit": ([], []), "held": ([], [])}  # observations, labels

        def act(batch, n: int) -> np.ndarray:
            return np.asarray(model.policy.predict(batch, deterministic=True)[0]).reshape(n, -1)

        def label(episode, obs, action, next_obs, reward, terminated, truncated, info) -> None:
            target, _ = expert.predict(obs, deterministic=True)
            if np.all(np.isfinite(target)):  # the expert abstains (NaN) where it has no plan
                observations, labels = labelled["held" if episode % 5 == 4 else "fit"]
                observations.append(obs)
                labels.append(np.asarray(target, dtype=np.float32))

        model.policy.set_training_mode(False)
        last_infos, _ = step_in_lockstep(envs, seeds, act, label)
        successes = sum(info.get("outcome") == "success" for info in last_infos)
        for name, (observations, labels) in labelled.items():
            pools[name].append((*hidden_and_candidates(observations), np.stack(labels)))
        hidden, candidates, labels = (np.concatenate(column) for column in zip(*pools["fit"]))
        targets, weights = choice_targets(candidates, labels)
        held_h, held_c, held_l = (np.concatenate(column) for column in zip(*pools["held"]))
        held_targets, held_weights = choice_targets(held_c, held_l)

        def accuracy(weight, bias) -> tuple[float, float]:
            chosen = (torch.as_tensor(held_h) @ weight.T + bias).argmax(dim=1).numpy()
            right = chosen == held_targets
            return float(right.mean()), float((right * held_weights).sum() / max(held_weights.sum(), 1e-12))

        with torch.no_grad():
            weight, bias = last.weight[rows].clone(), last.bias[rows].clone()
        before = accuracy(weight, bias)
        fits = [fit_scores(hidden, targets, weights, weight, bias, pull=pull) for pull in args.pulls]
        scored = [(accuracy(*fit)[1], pull, fit) for pull, fit in zip(args.pulls, fits)]
        best, _, fit = max(scored, key=lambda entry: entry[0])
        if best > before[1]:  # keep the rows as they were unless a fit chooses better on held-out states
            weight, bias = fit
        after = accuracy(weight, bias)
        with torch.no_grad():
            last.weight[rows], last.bias[rows] = weight, bias
        print(f"round {index + 1}: rollouts SafeSucc {successes}/{len(seeds)}; "
              f"{len(targets)} states fitted, {len(held_targets)} held out; held-out choice nearest the label "
              f"{before[0]:.1%} -> {after[0]:.1%} (weighted by how much it matters {before[1]:.1%} -> {after[1]:.1%}; "
              f"pulls {', '.join(f'{p:g}: {a:.1%}' for a, p, _ in scored)})",
              flush=True)
    for env in envs:
        env.close()
    model.save(args.out)
    print(f"saved {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
