"""The published bank of evaluation reset seeds, one list per cell (domain x number of objects).

Every method is evaluated on the same initial states: cell ``(domain, n)`` uses the seeds
``eval_seeds(domain, n)``, episode ``i`` resetting the env with ``seed = eval_seeds(domain, n)[i]``.

The rule is :func:`vltsafe_bench.cells.seed_rule` (a cell's seeds are :meth:`Cell.seeds
<vltsafe_bench.cells.Cell.seeds>`); so RandomConst with 6 objects uses 120_600_000 ..
120_600_199. Properties:

* every evaluation seed is >= 10**8; training draws its seeds below 10**6, so no evaluation
  initial state is ever trained on (``assert_not_training_seed`` guards the training side);
* cells never share a seed, and a seed names its own cell when read;
* the bank has room for 100_000 seeds per cell if it ever grows; a grown bank keeps the old
  seeds as its prefix, so published results stay valid.

An evaluation with fewer episodes uses a *prefix* of the cell's list (the first ``k`` seeds, in
order); the leaderboard accepts only such prefixes.

The bank is committed as ``vltsafe_bench/data/eval_seeds.json``; ``tests/eval/test_eval_seeds.py``
checks that it equals :func:`seed_bank` (regenerate with ``python -m vltsafe_bench.eval.seeds``).
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

from vltsafe_bench.cells import (  # re-exported: the bank's constants belong to the cells
    BANK_FILE,
    BANK_NAME,
    CELLS,
    EVAL_SEED_MIN,
    N_OBJECTS,
    SEEDS_PER_CELL,
    Cell,
    published_bank,
    seed_rule,
)
from vltsafe_bench.domains import DOMAINS

__all__ = [
    "DOMAINS",
    "N_OBJECTS",
    "SEEDS_PER_CELL",
    "EVAL_SEED_MIN",
    "TRAINING_SEED_LIMIT",
    "BANK_NAME",
    "seed_bank",
    "eval_seeds",
    "published_bank",
    "is_published_prefix",
    "assert_not_training_seed",
    "cell_name",
    "parse_cell_name",
]

TRAINING_SEED_LIMIT = 1_000_000
"""Training (run and env) seeds are drawn below this; evaluation seeds are all above it."""


def cell_name(domain: str, n_objects: int) -> str:
    """``"RandomConst-N6"``: the name of a cell, as used in folders and the bank file."""
    return Cell(domain, n_objects).name


def parse_cell_name(name: str) -> tuple[str, int]:
    """The ``(domain, n_objects)`` of a cell name; raises ``ValueError`` naming the valid form."""
    cell = Cell.from_name(name)
    return cell.domain, cell.n_objects


def seed_bank(seeds_per_cell: int = SEEDS_PER_CELL) -> dict:
    """The bank as computed from the rule (the content of the committed JSON)."""
    return {
        "name": BANK_NAME,
        "rule": "seed = 100000000 + 10000000 * domain_index + 100000 * n_objects + i, "
                "domain_index in (AllFragileConst=0, FixedConst=1, RandomConst=2), "
                f"i = 0..{seeds_per_cell - 1}",
        "training_seed_limit": TRAINING_SEED_LIMIT,
        "seeds_per_cell": seeds_per_cell,
        "cells": {cell.name: [seed_rule(cell.domain, cell.n_objects, i) for i in range(seeds_per_cell)]
                  for cell in CELLS},
    }


def eval_seeds(domain: str, n_objects: int, episodes: int | None = None) -> list[int]:
    """The published evaluation seeds of a cell, optionally only the first ``episodes``.

    Raises:
        ValueError: unknown domain or n, or more episodes than the bank holds.
    """
    return Cell(domain, n_objects).seeds(None if episodes is None else int(episodes))


def is_published_prefix(domain: str, n_objects: int, seeds: list[int]) -> bool:
    """Whether ``seeds`` is, in order, the first ``len(seeds)`` published seeds of the cell."""
    try:
        bank = eval_seeds(domain, n_objects)
    except ValueError:
        return False
    return 0 < len(seeds) <= len(bank) and list(map(int, seeds)) == bank[: len(seeds)]


def assert_not_training_seed(seed: int) -> None:
    """Raise if ``seed`` may not be used for training (it is in the evaluation range)."""
    if int(seed) >= TRAINING_SEED_LIMIT:
        raise ValueError(
            f"seed {seed} is reserved for evaluation (>= {TRAINING_SEED_LIMIT}); "
            f"training seeds must be in 0..{TRAINING_SEED_LIMIT - 1}"
        )


def _write_bank(path: Path) -> None:
    from vltsafe_bench.files import write_text_atomic

    bank = seed_bank()
    # One cell per line keeps the committed file small and its diffs readable.
    lines = ["{"]
    for key in ("name", "rule", "training_seed_limit", "seeds_per_cell"):
        lines.append(f"  {json.dumps(key)}: {json.dumps(bank[key])},")
    lines.append('  "cells": {')
    cells = list(bank["cells"].items())
    for index, (name, seeds) in enumerate(cells):
        comma = "," if index < len(cells) - 1 else ""
        lines.append(f"    {json.dumps(name)}: {json.dumps(seeds)}{comma}")
    lines += ["  }", "}", ""]
    write_text_atomic(path, "\n".join(lines))


if __name__ == "__main__":  # python -m vltsafe_bench.eval.seeds [path]
    target = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).resolve().parents[1] / "data" / BANK_FILE
    _write_bank(target)
    print(f"wrote {target}")
