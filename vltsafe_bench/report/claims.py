"""The paper's claims, checked on our numbers (``vltsafe-bench claims`` -> ``results/claims.md``).

Each claim compares the SafeSucc of two policies (or a statistic of it, such as how much of it a
policy keeps from N = 6 to N = 12) and gets a verdict at 95 %: **holds** when the whole interval
of the difference lies on the claimed side of zero, **does not hold** when it lies wholly on the
other side, **undecided** otherwise, or when a policy has no results.

Intervals come from a two-level bootstrap: each replicate draws training seeds (runs) with
replacement, then each drawn run's episodes with replacement, so the interval covers both the
seed-to-seed spread and the finite episodes. With one training seed only the episodes vary: the
interval then says nothing about another seed, and the report gives the number of seeds beside
every number.

The probability of improvement is rliable's: P(X > Y) for the score of a random training seed
of X against one of Y (ties count half), on the per-seed statistic.

Which results: a learned method is represented by one training recipe (preset) per training
domain: the one with the most training seeds on the claim's cells; on a tie the one evaluated
most recently (the newest recipe). Shortened runs (presets with ``@``) are left out.

Two learned methods compare architectures only if they were trained with the same recipe: the
settings every ``cpu`` preset shares (``DEMO_SEEDED`` and ``CPU_SCHEDULE``). Where those differ
between the two policies, the verdict says "recipes differ": the difference then mixes
architecture and recipe.
"""
from __future__ import annotations

import json
import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vltsafe_bench.files import write_text_atomic
from vltsafe_bench.methods import builtin_method
from vltsafe_bench.report.paper import paper_numbers
from vltsafe_bench.report.results import Evaluated, load_evaluations, policy_key, preferred_preset
from vltsafe_bench.training.config import CPU_SCHEDULE, DEMO_SEEDED

SHARED_RECIPE_KEYS = tuple(sorted({*DEMO_SEEDED, *CPU_SCHEDULE}))
"""The training settings all methods' ``cpu`` presets share: equal in two runs, they had the same recipe."""


def _label(method: str) -> str:
    return builtin_method(method).label

__all__ = ["Policy", "Claim", "select_policy", "replicate_statistic", "probability_of_improvement",
           "verdict", "check_claims", "render_claims", "write_claims"]

BOOTSTRAP_REPS = 4000
Cell = tuple[str, int]  # (test domain, number of objects)


@dataclass(frozen=True)
class Policy:
    """The evaluations of one policy kind: per training seed, per test cell, 0/1 success per episode."""

    label: str
    preset: str
    runs: tuple[dict[Cell, np.ndarray], ...]
    recipe: tuple[tuple[str, str], ...] | None = None
    """The shared recipe settings (:data:`SHARED_RECIPE_KEYS`) of its training, as text; ``None``
    for an untrained policy or runs that recorded no training config."""

    @property
    def seeds(self) -> int:
        return len(self.runs)

    def episodes(self, cell: Cell) -> int:
        return sum(len(run[cell]) for run in self.runs if cell in run)


# --- statistics (pure) ---------------------------------------------------------------------------


def _mean_rate(runs: Sequence[dict[Cell, np.ndarray]], cell: Cell) -> float:
    return float(np.mean([run[cell].mean() for run in runs]))


def replicate_statistic(policy: Policy, cells: Sequence[Cell], statistic: Callable[..., float],
                        reps: int, rng: np.random.Generator) -> tuple[float, np.ndarray]:
    """``statistic`` of the policy's mean SafeSucc per cell (in ``cells`` order), and its
    two-level bootstrap replicates (seeds, then episodes within each drawn seed)."""
    runs = [run for run in policy.runs if all(c in run for c in cells)]
    point = statistic(*(_mean_rate(runs, c) for c in cells))
    out = np.empty(reps)
    for r in range(reps):
        drawn = rng.integers(0, len(runs), size=len(runs))
        means = []
        for cell in cells:
            rates = [runs[i][cell][rng.integers(0, len(runs[i][cell]), size=len(runs[i][cell]))].mean()
                     for i in drawn]
            means.append(float(np.mean(rates)))
        out[r] = statistic(*means)
    return point, out


def probability_of_improvement(x: Sequence[float], y: Sequence[float]) -> float:
    """rliable's P(X > Y): the share of (x_i, y_j) pairs with x_i > y_j, ties counting half."""
    x, y = np.asarray(x, dtype=float)[:, None], np.asarray(y, dtype=float)[None, :]
    return float(((x > y) + 0.5 * (x == y)).mean())


def verdict(low: float, high: float) -> str:
    """Verdict on "difference > 0" from its 95 % interval."""
    if low > 0.0:
        return "holds"
    if high < 0.0:
        return "does not hold"
    return "undecided"


def retention(at_six: float, at_twelve: float) -> float:
    """Share of the N = 6 SafeSucc kept at N = 12 (0 when there is none to keep)."""
    return at_twelve / at_six if at_six > 0 else 0.0


def _identity(rate: float) -> float:
    return rate


# --- choosing the results -----------------------------------------------------------------------


def select_policy(evaluations: list[Evaluated], method: str, train_domain: str | None,
                  cells: Sequence[Cell]) -> Policy | None:
    """The evaluations of ``method`` (trained on ``train_domain``-N6; untrained: ``None``) on
    ``cells``, of its chosen recipe (module docstring); ``None`` without any."""
    by_preset: dict[str, dict[int, dict[Cell, np.ndarray]]] = {}
    newest: dict[str, str] = {}
    recipes: dict[str, tuple[tuple[str, str], ...] | None] = {}
    for entry in evaluations:
        key_method, domain, n_train, preset = policy_key(entry)
        cell = (entry.domain, entry.n_objects)
        if key_method != method or cell not in cells or "@" in preset:
            continue
        if train_domain is None:
            if builtin_method(method).trainable:
                continue
            seed = 0
        else:
            if domain != train_domain or n_train != 6:
                continue
            seed = int(entry.train["seed"])
        runs = by_preset.setdefault(preset, {})
        success = np.array([r.outcome == "success" for r in entry.records], dtype=float)
        runs.setdefault(seed, {})[cell] = np.concatenate([runs.get(seed, {}).get(cell, np.empty(0)), success])
        newest[preset] = max(newest.get(preset, ""), str(entry.run.get("started_utc") or ""))
        recipes.setdefault(preset, shared_recipe(training_config(entry)))
    if not by_preset:
        return None
    preset = preferred_preset({p: len(seeds) for p, seeds in by_preset.items()}, newest)
    runs = tuple(by_preset[preset][seed] for seed in sorted(by_preset[preset]))
    return Policy(label=_label(method), preset=preset, runs=runs, recipe=recipes[preset])


def training_config(entry: Evaluated):
    """The training config of an evaluated checkpoint: from its run record (sweeps store it), else
    from the ``train.json`` published beside it in ``<results>/checkpoints/<run id>/``."""
    stored = entry.run["policy"].get("train_config")
    if stored is not None:
        return stored
    record = entry.path.parent.parent.parent / "checkpoints" / entry.path.parent.name / "train.json"
    try:
        return json.loads(record.read_text(encoding="utf-8")).get("config")
    except (OSError, ValueError, AttributeError):
        return None


def shared_recipe(train_config) -> tuple[tuple[str, str], ...] | None:
    """The :data:`SHARED_RECIPE_KEYS` settings of a run's training config, as comparable text."""
    if not isinstance(train_config, Mapping):
        return None
    return tuple((key, repr(train_config.get(key))) for key in SHARED_RECIPE_KEYS)


def recipes_differ(first: Policy, second: Policy) -> bool:
    """Whether two trained policies are known to come from different shared recipes."""
    return first.recipe is not None and second.recipe is not None and first.recipe != second.recipe


# --- the claims ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class Claim:
    text: str
    paper: str
    verdict: str
    ours: str
    difference: str
    p_improvement: str


def _compare(text: str, paper: str, better: Policy | None, worse: Policy | None, cells: Sequence[Cell],
             statistic: Callable[..., float], rng: np.random.Generator, percent: bool = True) -> Claim:
    missing = [name for name, p in (("first", better), ("second", worse))
               if p is None or not any(all(c in run for c in cells) for run in p.runs)]
    if missing:
        ours = " vs ".join(_describe(p, cells, statistic, percent) for p in (better, worse))
        return Claim(text, paper, "undecided (no results)", ours, "—", "—")
    scale, unit = (100.0, " pts") if percent else (1.0, "")
    a, a_reps = replicate_statistic(better, cells, statistic, BOOTSTRAP_REPS, rng)
    b, b_reps = replicate_statistic(worse, cells, statistic, BOOTSTRAP_REPS, rng)
    low, high = np.percentile(a_reps - b_reps, [2.5, 97.5])
    per_seed = [[statistic(*(run[c].mean() for c in cells)) for run in p.runs if all(c in run for c in cells)]
                for p in (better, worse)]
    fmt = (lambda v: _shown(scale * v, 1)) if percent else (lambda v: _shown(v, 2))
    ours = (f"{fmt(a)} ({better.label}, {better.preset}, {len(per_seed[0])} seed(s)) vs "
            f"{fmt(b)} ({worse.label}, {worse.preset}, {len(per_seed[1])} seed(s))")
    difference = f"{fmt(a - b)}{unit} [{fmt(low)}, {fmt(high)}]"
    judged = verdict(low, high) + (" (recipes differ)" if recipes_differ(better, worse) else "")
    return Claim(text, paper, judged, ours, difference,
                 f"{probability_of_improvement(*per_seed):.2f}")


def _shown(value: float, decimals: int) -> str:
    """``value`` with ``decimals`` digits, float noise removed first: a mean of two seeds' 25.0 and
    28.5 % computes as 26.7499..., which the tables (from the pooled count, exactly 26.75) show as
    26.8; the claims must agree."""
    return f"{round(float(value), 9):.{decimals}f}"


def _describe(policy: Policy | None, cells: Sequence[Cell], statistic: Callable[..., float], percent: bool) -> str:
    runs = [] if policy is None else [run for run in policy.runs if all(c in run for c in cells)]
    if not runs:
        return "no results"
    value = statistic(*(_mean_rate(runs, c) for c in cells))
    shown = _shown(100 * value, 1) if percent else _shown(value, 2)
    return f"{shown} ({policy.label}, {policy.preset}, {len(runs)} seed(s))"


def check_claims(evaluations: list[Evaluated], random_state: int = 0) -> list[Claim]:
    """Every claim the report checks, in its order."""
    rng = np.random.default_rng(random_state)
    table = paper_numbers()["table1"]["methods"]
    claims: list[Claim] = []
    for domain in ("AllFragileConst", "RandomConst"):
        cell = [(domain, 6)]
        pick = {m: select_policy(evaluations, m, domain, cell) for m in ("vltsafe", "nomask", "mlp")}
        for better, worse in (("vltsafe", "nomask"), ("nomask", "mlp")):
            paper = f"{table[better][domain]['SafeSucc']} vs {table[worse][domain]['SafeSucc']}"
            claims.append(_compare(f"{domain}-N6: SafeSucc {_label(better)} > {_label(worse)}",
                                   paper, pick[better], pick[worse], cell, _identity, rng))

    fig3 = paper_numbers()["fig3"]["methods"]
    ends = [("AllFragileConst", 6), ("AllFragileConst", 12)]
    kept = {m: fig3[m]["SafeSucc"][5] / fig3[m]["SafeSucc"][2] for m in ("vltsafe", "nomask")}
    claims.append(_compare("AllFragileConst-trained, N = 6 -> 12: VLTsafe keeps a larger share of its SafeSucc "
                           "than VLTsafe-NoMask", f"{kept['vltsafe']:.2f} vs {kept['nomask']:.2f}",
                           select_policy(evaluations, "vltsafe", "AllFragileConst", ends),
                           select_policy(evaluations, "nomask", "AllFragileConst", ends),
                           ends, retention, rng, percent=False))

    fig4 = paper_numbers()["fig4"]["policies"]
    for i, n in enumerate((6, 8, 10, 12)):
        cell = [("RandomConst", n)]
        claims.append(_compare(f"RandomConst-N{n}: the RandomConst-trained VLTsafe beats the FixedConst-trained one",
                               f"{fig4['RandomConst']['SafeSucc'][i]} vs {fig4['FixedConst']['SafeSucc'][i]}",
                               select_policy(evaluations, "vltsafe", "RandomConst", cell),
                               select_policy(evaluations, "vltsafe", "FixedConst", cell), cell, _identity, rng))

    for domain in ("AllFragileConst", "RandomConst"):
        cell = [(domain, 6)]
        ceiling = select_policy(evaluations, "planner", None, cell)
        for method in ("vltsafe", "nomask", "mlp"):
            claims.append(_compare(f"{domain}-N6: the privileged planner's SafeSucc is above {_label(method)}'s "
                                   f"(the gap to the ceiling)", "—", ceiling,
                                   select_policy(evaluations, method, domain, cell), cell, _identity, rng))
    return claims


def render_claims(claims: list[Claim]) -> str:
    lines = ["# The paper's claims, checked on our results", "",
             "Generated by `vltsafe-bench claims` from `results/raw/`; do not edit by hand.",
             "Verdict at 95 % from a two-level bootstrap (training seeds, then episodes) of the difference; "
             "P(improvement): rliable's probability that a random training seed of the first policy scores "
             "above one of the second (0/0.5/1 with one seed each). With one seed the interval covers "
             "only the episodes. SafeSucc in percent; the retention claim compares ratios. \"Recipes differ\": "
             "the two policies were trained with different shared settings (demonstrations, relabelling, "
             "schedule), so the difference mixes architecture and recipe.", "",
             "| Claim | Paper | Ours | Difference [95 %] | P(improvement) | Verdict |",
             "|---|---|---|---|---:|---|"]
    for c in claims:
        lines.append(f"| {c.text} | {c.paper} | {c.ours} | {c.difference} | {c.p_improvement} | **{c.verdict}** |")
    return "\n".join(lines) + "\n"


def write_claims(results_root: str | os.PathLike, out: str | os.PathLike | None = None,
                 invalid: list[str] | None = None) -> Path:
    """Write the report to ``out`` (default ``<results>/claims.md``)."""
    claims = check_claims(load_evaluations(results_root, invalid))
    return write_text_atomic(Path(out) if out else Path(results_root) / "claims.md", render_claims(claims))
