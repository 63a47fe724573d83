"""Sweep files: a file of grids, validated and expanded into runs.

Sweep file (TOML or JSON, same keys)::

    name = "table1-cpu"            # required; names the sweep in messages
    results = "results"            # optional: results root (default "results")
    checkpoints = "runs/checkpoints"  # optional: where trained checkpoints go (default)
    env_id = "..."                 # optional: env id template with {domain} and {n} (tests use
                                   # a fake env); default: the registered benchmark ids

    [[grid]]
    kind = "train+evaluate"        # default; or "evaluate" (no training)
    methods = ["mlp", "nomask", "vltsafe"]
    domains = ["AllFragileConst", "RandomConst"]
    n_objects = [6]
    seeds = [0, 1, 2]              # training seeds, < 10**6
    presets = ["cpu"]              # training presets of vltsafe_bench.training
    eval_domains = ["RandomConst"] # optional; default: the training domain
    eval_n_objects = [2, 6, 10]    # optional; default: the training n
    episodes = 200                 # optional; first k published seeds (default 200)
    protocol = "paper"             # optional; "benchmark" (default) or the paper's evaluation
                                   # protocol (vltsafe_bench.eval.protocols)

A ``train+evaluate`` grid expands into ``methods x domains x n_objects x seeds x presets``
runs; each run trains once (through ``train_fn``) and is then evaluated on
``eval_domains x eval_n_objects``, under the grid's ``protocol``. A second grid that names the
same runs with ``protocol = "paper"`` adds the paper-protocol cells to them (one training, both
protocols' evaluations; results of the paper's go to ``<Domain>-N<n>-paper/``). An ``evaluate``
grid has no training: ``methods`` are untrained (``scripted``, ``planner``) or learned methods
with a ``checkpoint = "path"``, and ``domains x n_objects`` are the evaluated cells directly.
Methods are the registered ones (:mod:`vltsafe_bench.methods`, entry points included); an
outside method gets an ``evaluate`` grid of its own, with ``policy`` and ``name`` instead of
``methods``, as ``vltsafe-bench evaluate --policy --name``::

    [[grid]]
    kind = "evaluate"
    policy = "mypkg.mod:make_policy"   # called with no arguments, returns the policy
    name = "MyPolicy"                  # its label; the method's name and run id come from it
    domains = ["RandomConst"]
    n_objects = [6]

Naming a module to import runs its code, so a file with ``policy`` loads only with
``allow_imports`` (``--allow-imports``), as does an ``env_id`` of the form ``"module:Id"``.

Run ids are deterministic: ``<method>-<domain>-N<n>-s<seed>-<preset>`` for a trained policy,
the method's name for an untrained method (``scripted``, ``planner``, an outside method),
``<method>-ckpt-<8 hex of sha256(path)>`` for a given checkpoint. Results go to
``results/raw/<run_id>/<Domain>-N<n>/`` (see :mod:`vltsafe_bench.report.results`).
"""
from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import os
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from vltsafe_bench.cells import N_OBJECTS, SEEDS_PER_CELL, Cell
from vltsafe_bench.domains import DOMAINS
from vltsafe_bench.eval.protocols import DEFAULT_PROTOCOL, PROTOCOLS
from vltsafe_bench.eval.seeds import assert_not_training_seed
from vltsafe_bench.methods import Method, method_named, method_names, outside_method

__all__ = ["SweepError", "TrainRequest", "Run", "SweepFile", "load_sweep", "expand", "recipe_label",
           "checkpoint_run_id", "KINDS", "DEFAULT_ENV_TEMPLATE"]

KINDS = ("train+evaluate", "evaluate")
DEFAULT_ENV_TEMPLATE = "VLTSafe/{domain}-N{n}"  # + the registered version, see Run.env_id
_TOP_KEYS = {"name", "results", "checkpoints", "env_id", "grid"}
_GRID_KEYS = {"kind", "methods", "domains", "n_objects", "seeds", "presets", "eval_domains",
              "eval_n_objects", "episodes", "checkpoint", "policy", "name", "protocol"}
_NAME = re.compile(r"^[A-Za-z0-9_.+-]+$")


class SweepError(ValueError):
    """A sweep file is invalid; the message names the key, the bad value and the valid choices."""


@dataclass(frozen=True)
class TrainRequest:
    """What ``train_fn`` is asked to do; it returns ``(checkpoint path, resolved config dict)``."""

    method: str
    domain: str
    n_objects: int
    seed: int
    preset: str
    out_dir: str
    resume: bool = True


@dataclass(frozen=True)
class Run:
    """One expanded sweep run: at most one training, then evaluations on ``cells`` (the
    benchmark's protocol) and ``paper_cells`` (the paper's)."""

    run_id: str
    kind: str
    method: str
    cells: tuple[tuple[str, int], ...]
    episodes: int
    env_template: str = DEFAULT_ENV_TEMPLATE
    train: TrainRequest | None = None
    checkpoint: str | None = None
    factory: str | None = None
    """An outside method's ``"module:callable"`` (the grid's ``policy``)."""
    label: str | None = None
    """An outside method's label (the grid's ``name``)."""
    paper_cells: tuple[tuple[str, int], ...] = ()
    """Cells evaluated under the paper's protocol (grids with ``protocol = "paper"``)."""

    @property
    def evaluations(self) -> tuple[tuple[str, int, str], ...]:
        """``(domain, n, protocol)`` of every evaluation of the run, the benchmark's first."""
        return tuple((d, n, DEFAULT_PROTOCOL) for d, n in self.cells) + \
            tuple((d, n, "paper") for d, n in self.paper_cells)

    def env_id(self, domain: str, n_objects: int) -> str:
        if self.env_template == DEFAULT_ENV_TEMPLATE:
            return Cell(domain, n_objects).env_id  # the registered id, whatever the env version
        return self.env_template.format(domain=domain, n=n_objects)


@dataclass(frozen=True)
class SweepFile:
    name: str
    runs: tuple[Run, ...]
    results: str = "results"
    checkpoints: str = "runs/checkpoints"


def _load_mapping(path: Path) -> dict:
    text = path.read_text(encoding="utf-8")
    if path.suffix == ".json":
        return json.loads(text)
    if path.suffix == ".toml":
        import tomllib

        return tomllib.loads(text)
    raise SweepError(f"{path}: sweep files are .toml or .json, not {path.suffix or 'extensionless'}")


def _list(grid: Mapping, key: str, where: str, default: Sequence | None = None) -> list:
    value = grid.get(key, default)
    if value is None:
        raise SweepError(f"{where}: missing key {key!r}")
    if not isinstance(value, list | tuple):
        value = [value]
    if not value:
        raise SweepError(f"{where}: {key!r} is empty")
    return list(value)


def _check_values(values: list, valid: Sequence, key: str, where: str) -> None:
    bad = [v for v in values if v not in valid]
    if bad:
        raise SweepError(f"{where}: {key} {bad} not valid; choose from {list(valid)}")


def expand(spec: Mapping, source: str = "<sweep>") -> SweepFile:
    """Validate a parsed sweep mapping and expand its grids into runs (deterministic order)."""
    unknown = sorted(set(spec) - _TOP_KEYS)
    if unknown:
        raise SweepError(f"{source}: unknown keys {unknown}; valid keys are {sorted(_TOP_KEYS)}")
    name = spec.get("name")
    if not isinstance(name, str) or not _NAME.match(name):
        raise SweepError(f"{source}: 'name' must be a string of letters, digits, '_', '.', '+', '-', got {name!r}")
    template = str(spec.get("env_id", DEFAULT_ENV_TEMPLATE))
    if "{domain}" not in template or "{n}" not in template:
        raise SweepError(f"{source}: env_id {template!r} must contain '{{domain}}' and '{{n}}'")
    grids = spec.get("grid")
    if not isinstance(grids, list) or not grids:
        raise SweepError(f"{source}: needs at least one [[grid]] table")

    runs: dict[str, Run] = {}
    for index, grid in enumerate(grids):
        where = f"{source} grid #{index + 1}"
        unknown = sorted(set(grid) - _GRID_KEYS)
        if unknown:
            raise SweepError(f"{where}: unknown keys {unknown}; valid keys are {sorted(_GRID_KEYS)}")
        kind = grid.get("kind", "train+evaluate")
        _check_values([kind], KINDS, "kind", where)
        outside = _outside_method(grid, kind, where)
        if outside is None:
            methods = _list(grid, "methods", where)
            _check_values(methods, method_names(), "methods", where)
        else:
            methods = [outside.name]
        domains = _list(grid, "domains", where)
        _check_values(domains, DOMAINS, "domains", where)
        ns = _list(grid, "n_objects", where)
        _check_values(ns, N_OBJECTS, "n_objects", where)
        protocol = grid.get("protocol", DEFAULT_PROTOCOL)
        _check_values([protocol], PROTOCOLS, "protocol", where)
        episodes = grid.get("episodes", SEEDS_PER_CELL)
        if isinstance(episodes, bool) or not isinstance(episodes, int) or not 1 <= episodes <= SEEDS_PER_CELL:
            raise SweepError(f"{where}: episodes={episodes!r}; choose an integer in 1..{SEEDS_PER_CELL}")
        if kind == "evaluate":
            for key in ("seeds", "presets", "eval_domains", "eval_n_objects"):
                if key in grid:
                    raise SweepError(f"{where}: key {key!r} applies to kind 'train+evaluate' only")
            placed = _place_cells(tuple((d, int(n)) for d in domains for n in ns), protocol)
            if outside is not None:
                _merge(runs, Run(run_id=outside.name, kind=kind, method=outside.name, episodes=episodes,
                                 env_template=template, factory=outside.factory, label=outside.label, **placed),
                       where)
                continue
            checkpoint = grid.get("checkpoint")
            learned = [m for m in methods if method_named(m).trainable]
            if learned and checkpoint is None:
                raise SweepError(f"{where}: methods {learned} in an 'evaluate' grid need a 'checkpoint'")
            if checkpoint is not None and (len(methods) != 1 or not method_named(methods[0]).trainable):
                raise SweepError(f"{where}: 'checkpoint' needs exactly one learned method, got {methods}")
            for method in methods:
                run_id = checkpoint_run_id(method, checkpoint)
                _merge(runs, Run(run_id=run_id, kind=kind, method=method, episodes=episodes,
                                 env_template=template, checkpoint=checkpoint, **placed), where)
            continue
        untrained = [m for m in methods if not method_named(m).trainable]
        if untrained:
            raise SweepError(f"{where}: {', '.join(repr(m) for m in untrained)} "
                             f"{'is' if len(untrained) == 1 else 'are'} not trained; "
                             "put it in a grid with kind = 'evaluate'")
        if "checkpoint" in grid:
            raise SweepError(f"{where}: 'checkpoint' applies to kind 'evaluate' only")
        seeds = _list(grid, "seeds", where)
        for seed in seeds:
            if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
                raise SweepError(f"{where}: seeds must be non-negative integers, got {seed!r}")
            try:
                assert_not_training_seed(seed)
            except ValueError as error:
                raise SweepError(f"{where}: {error}") from None
        presets = _list(grid, "presets", where)
        for preset in presets:
            if not isinstance(preset, str) or not _NAME.match(preset):
                raise SweepError(f"{where}: preset {preset!r} must be letters, digits, '_', '.', '+', '-'")
        eval_domains = grid.get("eval_domains")
        eval_ns = grid.get("eval_n_objects")
        if eval_domains is not None:
            _check_values(_list(grid, "eval_domains", where), DOMAINS, "eval_domains", where)
        if eval_ns is not None:
            _check_values(_list(grid, "eval_n_objects", where), N_OBJECTS, "eval_n_objects", where)
        for method, domain, n, seed, preset in itertools.product(methods, domains, ns, seeds, presets):
            cells = tuple((d, int(m)) for d in (_list(grid, "eval_domains", where) if eval_domains else [domain])
                          for m in (_list(grid, "eval_n_objects", where) if eval_ns else [n]))
            run_id = f"{method}-{domain}-N{n}-s{seed}-{recipe_label(method, preset)}"
            request = TrainRequest(method=method, domain=domain, n_objects=int(n), seed=int(seed), preset=preset,
                                   out_dir="")  # filled in by run_sweep, which knows the checkpoints root
            _merge(runs, Run(run_id=run_id, kind=kind, method=method, episodes=episodes,
                             env_template=template, train=request, **_place_cells(cells, protocol)), where)
    return SweepFile(name=name, runs=tuple(runs.values()), results=str(spec.get("results", "results")),
                     checkpoints=str(spec.get("checkpoints", "runs/checkpoints")))


def _place_cells(cells: tuple[tuple[str, int], ...], protocol: str) -> dict[str, tuple]:
    """``Run`` fields for ``cells`` evaluated under ``protocol``."""
    return {"cells": (), "paper_cells": cells} if protocol == "paper" else {"cells": cells, "paper_cells": ()}


def _outside_method(grid: Mapping, kind: str, where: str) -> Method | None:
    """The outside method of a grid with ``policy = "module:callable"`` and ``name = "LABEL"``."""
    if "policy" not in grid and "name" not in grid:
        return None
    if kind != "evaluate":
        raise SweepError(f"{where}: an outside 'policy' is evaluated, not trained here; set kind = 'evaluate'")
    for key in ("methods", "checkpoint"):
        if key in grid:
            raise SweepError(f"{where}: key {key!r} does not go with 'policy'; "
                             "give the outside method a grid of its own")
    for key in ("policy", "name"):
        if key not in grid:
            raise SweepError(f"{where}: 'policy' and 'name' go together; missing key {key!r}")
    try:
        return outside_method(grid["policy"], grid["name"])
    except ValueError as error:
        raise SweepError(f"{where}: {error}") from None


def recipe_label(method: str, preset: str) -> str:
    """``<preset>-<recipe fingerprint>`` for a preset of the package (the label tables and
    ``scripts/publish_run.py`` give its runs), so a run of a changed recipe gets a new run id
    instead of being taken for the finished run of the old one; the plain ``preset`` for a name
    the package does not know (a custom ``train_fn``'s own presets)."""
    from vltsafe_bench.eval.policies import recipe_fingerprint
    from vltsafe_bench.training.presets import load_presets

    try:
        config = load_presets(method).get(preset)
    except ValueError:
        return preset
    return preset if config is None else f"{preset}-{recipe_fingerprint(dataclasses.asdict(config))}"


def checkpoint_run_id(method: str, checkpoint: str | None) -> str:
    """Run id of an untrained (``scripted``, ``planner``) or given-checkpoint policy; stable across machines
    for the same path string."""
    if checkpoint is None:
        return method
    return f"{method}-ckpt-{hashlib.sha256(str(checkpoint).encode()).hexdigest()[:8]}"


def _merge(runs: dict[str, Run], run: Run, where: str) -> None:
    """Two grids may name the same run (e.g. more cells for one policy): join their cells."""
    old = runs.get(run.run_id)
    if old is None:
        runs[run.run_id] = run
        return
    if (old.kind, old.train, old.checkpoint, old.factory, old.label, old.episodes, old.env_template) != \
            (run.kind, run.train, run.checkpoint, run.factory, run.label, run.episodes, run.env_template):
        raise SweepError(f"{where}: run {run.run_id!r} is defined twice with different settings")
    cells = old.cells + tuple(c for c in run.cells if c not in old.cells)
    paper_cells = old.paper_cells + tuple(c for c in run.paper_cells if c not in old.paper_cells)
    runs[run.run_id] = Run(**{**_fields(old), "cells": cells, "paper_cells": paper_cells})


def _fields(run: Run) -> dict[str, Any]:
    return {f: getattr(run, f) for f in run.__dataclass_fields__}


def load_sweep(path: str | os.PathLike, allow_imports: bool = False) -> SweepFile:
    """Read and expand a sweep file (``.toml`` or ``.json``).

    An ``env_id`` of the form ``"module:Id"`` makes gymnasium import ``module``, that is, run its
    code: a file may do so only with ``allow_imports`` (``vltsafe-bench sweep --allow-imports``).
    """
    path = Path(path)
    if not path.is_file():
        raise SweepError(f"sweep file not found: {path}")
    try:
        spec = _load_mapping(path)
    except (json.JSONDecodeError, ValueError) as error:
        if isinstance(error, SweepError):
            raise
        raise SweepError(f"{path}: cannot parse: {error}") from error
    template = str(spec.get("env_id", DEFAULT_ENV_TEMPLATE)) if isinstance(spec, Mapping) else ""
    imported = [("env_id", template)] if ":" in template else []
    grids = spec.get("grid") if isinstance(spec, Mapping) else None
    imported += [("policy", str(g["policy"])) for g in grids or () if isinstance(g, Mapping) and "policy" in g]
    if imported and not allow_imports:
        key, value = imported[0]
        module = value.partition(":")[0]
        raise SweepError(f"{path}: {key} {value!r} imports the module {module!r} (runs its code); "
                         f"pass --allow-imports if you trust this file")
    return expand(spec, source=str(path))
