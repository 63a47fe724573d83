"""``vltsafe-bench train``: train ReachAvoidDDPG with one method's named preset.

The trainable methods are those of :mod:`vltsafe_bench.methods`; their presets are in
:mod:`vltsafe_bench.training.presets`, one module per method, each a ``PRESETS`` dict of
:class:`~vltsafe_bench.training.config.TrainConfig` values whose defaults are the paper's recipe
(docs/reference.md §6), so a preset states only what it changes. What a run writes:
:mod:`vltsafe_bench.training.run`.

Budgets. The ``paper`` preset (3 M env steps, one update of batch 200 per env step) is meant for
a GPU: on the project's 2-core CPU a transformer update costs 0.2-0.6 s (docs/measured.md), so 3 M
updates would take about a week. The ``cpu`` presets cut the update cost (narrower transformer,
smaller batch) and the update ratio to fit about two hours; both presets run unchanged on a GPU
(``device="auto"``).
"""
from __future__ import annotations

import argparse
import sys

from vltsafe_bench.training.config import METHODS
from vltsafe_bench.training.presets import get_preset, load_presets

__all__ = ["main"]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="vltsafe-bench train", description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--method", required=True, choices=METHODS, help="a trainable method")
    parser.add_argument("--preset", default="cpu", help="a preset of that method (paper, cpu, smoke, ...)")
    parser.add_argument("--out", help="run folder (checkpoints, logs, final model); required unless --list")
    parser.add_argument("--seed", type=int, help="run seed (< 10**6); default: the preset's")
    parser.add_argument("--domain", help="training domain; default: the preset's")
    parser.add_argument("--n-objects", type=int, help="clutter objects; default: the preset's")
    parser.add_argument("--steps", type=int, help="total env steps; default: the preset's")
    parser.add_argument("--device", help="torch device; default: the preset's ('auto')")
    parser.add_argument("--demonstrations", metavar="DIR",
                        help="a demonstration dataset to learn from instead of collecting one (presets "
                             "with demo_episodes > 0 collect their own into <out>/demonstrations)")
    parser.add_argument("--dataset-cache", metavar="DIR",
                        help="a folder of datasets shared between runs: copy the demonstrations and openings "
                             "from there if an earlier run collected the same ones, store there what this run "
                             "collects")
    parser.add_argument("--resume", action="store_true", help="continue the run in --out from its checkpoint")
    parser.add_argument("--stop-at", type=int, help="end after this many env steps; the schedule still spans "
                                                     "the planned total, and train.json records both")
    parser.add_argument("--list", action="store_true", help="print the method's presets and exit")
    args = parser.parse_args(argv)
    if not args.list and args.out is None:
        parser.error("the following arguments are required: --out")
    try:
        if args.list:
            for name, config in load_presets(args.method).items():
                print(f"{name}: {config}")
            return 0
        overrides = {k: v for k, v in dict(seed=args.seed, domain=args.domain, n_objects=args.n_objects,
                                           total_steps=args.steps, device=args.device,
                                           demonstrations=args.demonstrations).items() if v is not None}
        config = get_preset(args.method, args.preset, **overrides)
        from vltsafe_bench.training.run import train  # torch and SB3 only for a run, not for --list

        path = train(config, args.out, resume=args.resume, method=args.method, preset_name=args.preset,
                     stop_at=args.stop_at, dataset_cache=args.dataset_cache)
    except (ValueError, OSError, RuntimeError) as error:  # DemonstrationError and missing or wrong paths too
        print(f"vltsafe-bench train: {error}", file=sys.stderr)
        return 2
    print(f"saved {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
