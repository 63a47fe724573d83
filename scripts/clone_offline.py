"""Which transformer inputs clone a finished run's data best? Fresh actors on the same data.

    python scripts/clone_offline.py RUN --variants plain box_relative --steps 4000
    python scripts/clone_offline.py RUN --variants box_relative --set readout=stack --steps 5000
    python scripts/clone_offline.py RUN --variants box_relative --init RUN/best.zip --skip-best

For each variant of the ``cpu`` preset's VLTSafe transformer (``plain``: as the paper's;
``box_relative``: with :func:`vltsafe_bench.policies.transformer.box_relative_features`), clones a
fresh actor (seed 0) on what the run ``RUN`` gathered: its demonstrations, its openings and the
labelled states of its replay buffer (``RUN/checkpoint/replay_buffer.pkl``, which stays on the
machine that trained it). Batches are the relabelling rounds' (256 rows, the preset's
``dagger_demo_share`` of them from the demonstrations), the learning rate falls from the
pre-training rate (or ``--learning-rate``) to 1e-5 (cosine). ``--init CHECKPOINT`` starts the
actors from that checkpoint's instead (to polish a run's actor with a decaying rate; its config
must match the variant's). Every ``--check-every`` steps the actor acts (deterministic, argmax
candidate) in ``--scenes`` training-range scenes from seed ``--first`` on (neither the
demonstrations', the rounds', the periodic checks' nor the published bank's), and the outcomes
are printed, after those of the run's own ``best.zip`` on the same scenes. ``--set FIELD=VALUE``
(repeatable) changes a field of the transformer's config
(:class:`vltsafe_bench.policies.transformer.TransformerConfig`) for every variant, its value a
Python literal (``head_hidden=(256,256)``, ``readout='stack'``).
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

VARIANTS = {"plain": False, "box_relative": True}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", type=Path, help="a finished cpu run's folder (with checkpoint/replay_buffer.pkl)")
    parser.add_argument("--variants", nargs="+", default=list(VARIANTS), help=f"of {list(VARIANTS)}")
    parser.add_argument("--steps", type=int, default=4_000, help="cloning steps per actor")
    parser.add_argument("--check-every", type=int, default=2_000, help="cloning steps between checks")
    parser.add_argument("--scenes", type=int, default=200, help="episodes per check")
    parser.add_argument("--first", type=int, default=780_000, help="first check seed (training range)")
    parser.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                        help="a transformer config field for every variant (repeatable)")
    parser.add_argument("--skip-best", action="store_true", help="do not check the run's own best.zip")
    parser.add_argument("--init", type=Path, default=None, metavar="CHECKPOINT",
                        help="start every variant's actor from this checkpoint's instead of a fresh one")
    parser.add_argument("--learning-rate", type=float, default=None,
                        help="first learning rate of the cosine decay to 1e-5 (default: the pre-training rate)")
    args = parser.parse_args(argv)
    unknown = sorted(set(args.variants) - set(VARIANTS))
    if unknown:
        parser.error(f"unknown variant(s) {unknown}; choose from {list(VARIANTS)}")
    import dataclasses

    from vltsafe_bench.policies.transformer import TransformerConfig

    try:  # a bad field or value is refused before anything is loaded
        overrides = transformer_overrides(args.set)
        TransformerConfig(**overrides)
    except (TypeError, ValueError) as error:
        parser.error(f"--set: {error}; fields: {[f.name for f in dataclasses.fields(TransformerConfig)]}")
    buffer_file = args.run / "checkpoint" / "replay_buffer.pkl"
    needed_files = [buffer_file, args.run / "demonstrations", args.run / "openings"]
    needed_files += [args.init] if args.init else []
    needed_files += [] if args.skip_best else [args.run / "best.zip"]
    for needed in needed_files:
        if not needed.exists():
            parser.error(f"{needed} does not exist: give a finished cpu run trained on this machine")

    import json

    import gymnasium as gym
    import numpy as np
    import torch
    from stable_baselines3.common.logger import configure
    from torch.optim.lr_scheduler import CosineAnnealingLR

    from vltsafe_bench.algos import ReachAvoidDDPG
    from vltsafe_bench.eval.metrics import outcome_counts
    from vltsafe_bench.eval.periodic import roll_batch
    from vltsafe_bench.eval.seeds import assert_not_training_seed
    from vltsafe_bench.training.dagger import ROLLOUT_ENVS
    from vltsafe_bench.training.presets import get_preset
    from vltsafe_bench.training.run import demonstration_buffer, make_env, make_model, run_demonstrations, run_openings

    assert_not_training_seed(args.first + args.scenes - 1)
    torch.set_num_threads(1)
    recorded = json.loads((args.run / "config.json").read_text())
    base = get_preset("vltsafe", "cpu", domain=recorded["domain"], n_objects=recorded["n_objects"], seed=0)
    env_id = base.resolved_env_id()
    envs = [gym.make(env_id) for _ in range(ROLLOUT_ENVS)]
    seeds = list(range(args.first, args.first + args.scenes))
    print(f"{env_id}: cloning on the data of {args.run}; checks on {args.scenes} scenes from seed {args.first}")

    def report(name: str, policy) -> None:
        policy.set_training_mode(False)
        outcomes, _, _ = roll_batch(envs, policy, seeds)
        counts = {o: n for o, n in outcome_counts(outcomes).items() if n}
        print(f"{name}: SafeSucc {counts.get('success', 0)}/{len(outcomes)} {counts}", flush=True)

    if not args.skip_best:
        report("the run's best.zip", ReachAvoidDDPG.load(args.run / "best.zip", device="cpu").policy)
    for name in args.variants:
        config = dataclasses.replace(base, transformer=dataclasses.replace(
            base.transformer, **{"box_relative": VARIANTS[name], **overrides}))
        print(f"{name}: {config.transformer}", flush=True)
        env = make_env(config)
        model = make_model(config, env)
        model.set_random_seed(0)
        model.set_logger(configure(None, []))
        model.set_demonstrations(demonstration_buffer(run_demonstrations(config, args.run), env, model.device,
                                                      run_openings(config, args.run), drop_unplanned=True,
                                                      horizon=config.transformer.actor_horizon))
        model.load_replay_buffer(buffer_file)
        if args.init:
            start_from = ReachAvoidDDPG.load(args.init, device="cpu").policy
            model.policy.load_state_dict(start_from.state_dict())
            report(f"{name}, from {args.init}", model.policy)
        for group in model.actor.optimizer.param_groups:
            group["lr"] = args.learning_rate or config.pretrain_learning_rate
        schedule = CosineAnnealingLR(model.actor.optimizer, args.steps, eta_min=1e-5)
        start, losses = time.perf_counter(), []
        for step in range(1, args.steps + 1):
            losses.append(model.clone_step(config.pretrain_batch_size, config.dagger_demo_share))
            schedule.step()
            if step % args.check_every == 0 or step == args.steps:
                report(f"{name}, {step} steps (loss {np.nanmean(losses[-500:]):.4f}, "
                       f"{time.perf_counter() - start:.0f} s)", model.policy)
        env.close()
    for env in envs:
        env.close()
    return 0


def transformer_overrides(settings: list[str]) -> dict:
    """``["readout='stack'", "n_layer=3"]`` -> ``{"readout": "stack", "n_layer": 3}``; a bare word
    is taken as a string (``readout=stack``)."""
    import ast

    overrides = {}
    for setting in settings:
        field, sep, text = setting.partition("=")
        if not sep or not field.strip():
            raise ValueError(f"{setting!r} is not FIELD=VALUE")
        try:
            value = ast.literal_eval(text)
        except (ValueError, SyntaxError):
            value = text
        overrides[field.strip()] = tuple(value) if isinstance(value, list) else value  # config fields hold tuples
    return overrides


if __name__ == "__main__":
    sys.exit(main())
