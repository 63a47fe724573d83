"""The benchmark's cells: a constraint domain and a clutter count, with what belongs to them.

A :class:`Cell` owns its name (``"RandomConst-N6"``: folders, the seed bank, tables), its
registered env id (``"VLTSafe/RandomConst-N6-v0"``, with the current :data:`ENV_VERSION`) and
its published evaluation seeds. Every layer asks a cell for these instead of formatting or
parsing strings, so a new clutter count or domain is one edit here (and one in
:mod:`vltsafe_bench.domains`).

The evaluation seeds follow a rule (deterministic, so the committed bank can be checked and
regenerated)::

    seed(domain, n, i) = 100_000_000 + 10_000_000 * DOMAINS.index(domain) + 100_000 * n + i
    for i in 0 .. SEEDS_PER_CELL - 1  (SEEDS_PER_CELL = 200, the paper's episode count)

so RandomConst with 6 objects uses 120_600_000 .. 120_600_199. The bank is committed as
``vltsafe_bench/data/eval_seeds.json`` (see :mod:`vltsafe_bench.eval.seeds`).
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from functools import lru_cache
from importlib import resources

from vltsafe_bench.core.features import MAX_OBJECTS, MIN_OBJECTS
from vltsafe_bench.domains import DOMAINS

__all__ = ["Cell", "CELLS", "ENV_VERSION", "N_OBJECTS", "SEEDS_PER_CELL", "EVAL_SEED_MIN", "BANK_NAME",
           "published_bank", "seed_rule", "check_n_objects"]

ENV_VERSION = "v0"
"""Version of the dynamics and margins: bumped with any change that can move a number."""
N_OBJECTS: tuple[int, ...] = tuple(range(MIN_OBJECTS, MAX_OBJECTS + 1))
"""Clutter counts with a registered env and an evaluation cell."""
SEEDS_PER_CELL = 200
EVAL_SEED_MIN = 100_000_000
BANK_NAME = "vltsafe-eval-v0"
"""Name of the seed bank's version, stored in every run record."""
BANK_FILE = "eval_seeds.json"


def check_n_objects(n_objects, what: str = "n_objects") -> int:
    """``n_objects`` as an int, or a ``ValueError`` naming it and the valid counts."""
    try:
        count = int(n_objects)
    except (TypeError, ValueError):
        count = None
    if isinstance(n_objects, bool) or count is None or count != n_objects or count not in N_OBJECTS:
        raise ValueError(f"{what}={n_objects!r} has no cell; valid values are {N_OBJECTS[0]}..{N_OBJECTS[-1]}")
    return count


def seed_rule(domain: str, n_objects: int, index: int) -> int:
    """The ``index``-th published evaluation seed of a cell."""
    return EVAL_SEED_MIN + 10_000_000 * DOMAINS.index(domain) + 100_000 * int(n_objects) + index


@lru_cache(maxsize=1)
def published_bank() -> dict:
    """The committed bank, read from the package data (``vltsafe_bench/data/eval_seeds.json``)."""
    text = resources.files("vltsafe_bench").joinpath("data", BANK_FILE).read_text(encoding="utf-8")
    return json.loads(text)


@dataclass(frozen=True, order=True)
class Cell:
    """One cell of the benchmark: ``domain`` (see :data:`vltsafe_bench.domains.DOMAINS`) with
    ``n_objects`` clutter objects. Raises ``ValueError`` for a domain or count it does not have."""

    domain: str
    n_objects: int

    def __post_init__(self) -> None:
        if self.domain not in DOMAINS:
            raise ValueError(f"unknown domain {self.domain!r}; valid domains are {list(DOMAINS)}")
        object.__setattr__(self, "n_objects", check_n_objects(self.n_objects))

    @property
    def name(self) -> str:
        """``"RandomConst-N6"``: the cell's name in folders, the seed bank and tables."""
        return f"{self.domain}-N{self.n_objects}"

    @property
    def env_id(self) -> str:
        """The registered env id, ``"VLTSafe/RandomConst-N6-v0"``."""
        return f"VLTSafe/{self.name}-{ENV_VERSION}"

    def seeds(self, episodes: int | None = None) -> list[int]:
        """The published evaluation seeds, or only the first ``episodes`` of them."""
        seeds = list(published_bank()["cells"][self.name])
        if episodes is None:
            return seeds
        if isinstance(episodes, bool) or not isinstance(episodes, int) or not 1 <= episodes <= len(seeds):
            raise ValueError(f"episodes={episodes!r}: the bank holds {len(seeds)} seeds per cell; "
                             f"choose 1..{len(seeds)}")
        return seeds[:episodes]

    @classmethod
    def from_name(cls, name: str) -> "Cell":
        """The cell called ``name`` (a folder or bank key); ``ValueError`` names the valid form."""
        cell = _CELLS_BY_NAME.get(name)
        if cell is None:
            raise ValueError(f"cell name {name!r} is not of the form '<Domain>-N<n>' with a domain of "
                             f"{list(DOMAINS)} and n in {N_OBJECTS[0]}..{N_OBJECTS[-1]}, e.g. 'RandomConst-N6'")
        return cell

    @classmethod
    def of_env_id(cls, env_id: str) -> "Cell | None":
        """The cell whose registered id is ``env_id`` (looked up, not parsed); None for another id."""
        return _CELLS_BY_ENV_ID.get(env_id)

    def __str__(self) -> str:
        return self.name


CELLS: tuple[Cell, ...] = tuple(Cell(domain, n) for domain in DOMAINS for n in N_OBJECTS)
"""Every cell, domain-major: the benchmark's registered ids, the seed bank's keys."""
_CELLS_BY_NAME = {cell.name: cell for cell in CELLS}
_CELLS_BY_ENV_ID = {cell.env_id: cell for cell in CELLS}
