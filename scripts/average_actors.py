"""One checkpoint whose actor is the parameter-wise mean of several checkpoints' actors.

    python scripts/average_actors.py OUT.zip RUN/rounds/round-10.zip RUN/rounds/round-11.zip RUN/rounds/round-12.zip

The rounds' actors lie close together in weight space (each round fine-tunes the previous one
for a few cloning steps), so their mean is a policy too (weight averaging along one training path; whether it beats
them is for ``scripts/check_scenes.py`` to say): what ``dagger_average_rounds`` does at the end
of a run's rounds, here for any checkpoints (a run keeps its rounds' models in ``<run>/rounds/``).
Everything else, critic included, is the first checkpoint's.
"""
from __future__ import annotations

import argparse
from pathlib import Path


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path, help="the checkpoint to write")
    parser.add_argument("checkpoints", nargs="+", type=Path, help="ReachAvoidDDPG checkpoints to average")
    args = parser.parse_args(argv)
    for path in args.checkpoints:
        if not path.is_file():
            parser.error(f"{path} does not exist: give ReachAvoidDDPG checkpoints")

    from vltsafe_bench.algos import ReachAvoidDDPG
    from vltsafe_bench.training.dagger import mean_parameters

    models = [ReachAvoidDDPG.load(path, device="cpu") for path in args.checkpoints]
    mean = mean_parameters([model.actor.state_dict() for model in models])
    first = models[0]
    first.actor.load_state_dict(mean)
    first.actor_target.load_state_dict(mean)
    first.save(args.out)
    print(f"{args.out}: mean actor of {len(models)} checkpoints")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
