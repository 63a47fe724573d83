"""Sweeps: a file of grids expanded into runs, run locally or on Ray, resumable.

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

A ``train+evaluate`` grid expands into ``methods x domains x n_objects x seeds x presets``
runs; each run trains once (through ``train_fn``) and is then evaluated on
``eval_domains x eval_n_objects``. An ``evaluate`` grid has no training: ``methods`` are
untrained (``scripted``, ``planner``) or learned methods with a ``checkpoint = "path"``, and ``domains x n_objects`` are
the evaluated cells directly. Methods are the registered ones (:mod:`vltsafe_bench.methods`,
entry points included); an outside method gets an ``evaluate`` grid of its own, with
``policy`` and ``name`` instead of ``methods``, as ``vltsafe-bench evaluate --policy --name``::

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
``results/raw/<run_id>/<Domain>-N<n>/`` (see :mod:`.results`).

Resumption, at three levels:

* a finished training (``<checkpoints>/<run_id>/sweep_train.json`` + its checkpoint) is not redone;
  an unfinished one is restarted with ``resume=True`` for the trainer to pick up its own state;
* a finished evaluation (``run.json`` with the same seeds and env version) is skipped;
* an interrupted evaluation keeps ``episodes.partial.csv`` (one row per finished episode);
  those episodes are not rolled out again.

Every result file is written atomically and only after its evaluation succeeded, so a failed or
interrupted run never overwrites a good result (``--force`` re-runs, replacing only on success).

Backends: ``local`` (a process pool, ``jobs`` processes, default 2) and ``ray`` (one Ray task
per run, ``num_cpus=1``; ``ray.init(address)`` joins a cluster, ``address=None`` starts a
single-node Ray on this machine with ``jobs`` CPUs: the "local mode" CI uses, since Ray 2.40+
removed the in-process ``local_mode``). Each Ray task evaluates its episodes serially. On a
cluster every node needs this package installed (the driver's import path is passed only to a
Ray instance started here), and ``results`` / ``checkpoints`` must be on a shared filesystem.
"""
from __future__ import annotations

import contextlib
import csv
import dataclasses
import hashlib
import io
import itertools
import json
import os
import re
import sys
import time
import traceback
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from vltsafe_bench.eval.policies import PolicySpec, resolve_callable
from vltsafe_bench.eval.records import (
    EPISODE_FIELDS,
    EPISODES_FILE,
    RUN_FILE,
    EpisodeRecord,
    file_sha256,
    read_run_record,
    software_versions,
)
from vltsafe_bench.eval.results import evaluation_dir
from vltsafe_bench.eval.rollout import EvaluationPool
from vltsafe_bench.eval.seeds import (
    DOMAINS,
    N_OBJECTS,
    SEEDS_PER_CELL,
    assert_not_training_seed,
    cell_name,
    eval_seeds,
)
from vltsafe_bench.files import write_json_atomic
from vltsafe_bench.methods import Method, method_named, method_names, outside_method
from vltsafe_bench.processes import exit_with_parent

__all__ = ["SweepError", "TrainRequest", "Run", "SweepFile", "load_sweep", "expand", "run_sweep",
           "execute_run", "default_train", "checkpoint_run_id", "describe_runs", "PARTIAL_FILE"]

PARTIAL_FILE = "episodes.partial.csv"
TRAIN_FILE = "sweep_train.json"  # beside the trainer's own train.json, never over it
KINDS = ("train+evaluate", "evaluate")
DEFAULT_ENV_TEMPLATE = "VLTSafe/{domain}-N{n}"  # + the registered version, see Run.env_id
_TOP_KEYS = {"name", "results", "checkpoints", "env_id", "grid"}
_GRID_KEYS = {"kind", "methods", "domains", "n_objects", "seeds", "presets", "eval_domains",
              "eval_n_objects", "episodes", "checkpoint", "policy", "name"}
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
    """One expanded sweep run: at most one training, then evaluations on ``cells``."""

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

    def env_id(self, domain: str, n_objects: int) -> str:
        if self.env_template == DEFAULT_ENV_TEMPLATE:
            from vltsafe_bench.envs import env_id  # the registered id, whatever the env version

            return env_id(domain, n_objects)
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
        episodes = grid.get("episodes", SEEDS_PER_CELL)
        if isinstance(episodes, bool) or not isinstance(episodes, int) or not 1 <= episodes <= SEEDS_PER_CELL:
            raise SweepError(f"{where}: episodes={episodes!r}; choose an integer in 1..{SEEDS_PER_CELL}")
        if kind == "evaluate":
            for key in ("seeds", "presets", "eval_domains", "eval_n_objects"):
                if key in grid:
                    raise SweepError(f"{where}: key {key!r} applies to kind 'train+evaluate' only")
            cells = tuple((d, int(n)) for d in domains for n in ns)
            if outside is not None:
                _merge(runs, Run(run_id=outside.name, kind=kind, method=outside.name, cells=cells, episodes=episodes,
                                 env_template=template, factory=outside.factory, label=outside.label), where)
                continue
            checkpoint = grid.get("checkpoint")
            learned = [m for m in methods if method_named(m).trainable]
            if learned and checkpoint is None:
                raise SweepError(f"{where}: methods {learned} in an 'evaluate' grid need a 'checkpoint'")
            if checkpoint is not None and (len(methods) != 1 or not method_named(methods[0]).trainable):
                raise SweepError(f"{where}: 'checkpoint' needs exactly one learned method, got {methods}")
            for method in methods:
                run_id = checkpoint_run_id(method, checkpoint)
                _merge(runs, Run(run_id=run_id, kind=kind, method=method, cells=cells, episodes=episodes,
                                 env_template=template, checkpoint=checkpoint), where)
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
            _merge(runs, Run(run_id=run_id, kind=kind, method=method, cells=cells, episodes=episodes,
                             env_template=template, train=request), where)
    return SweepFile(name=name, runs=tuple(runs.values()), results=str(spec.get("results", "results")),
                     checkpoints=str(spec.get("checkpoints", "runs/checkpoints")))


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
    runs[run.run_id] = Run(**{**_fields(old), "cells": cells})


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


# --- execution -----------------------------------------------------------------------------

def default_train(request: TrainRequest) -> tuple[str, dict[str, Any]]:
    """Train through :func:`vltsafe_bench.training.train_run` (the training package's entry):
    ``train_run(method, domain, n_objects, seed, preset, out_dir, resume) -> (checkpoint_path,
    resolved_config)``. A ``train_fn`` given instead takes the :class:`TrainRequest` itself."""
    try:
        from vltsafe_bench.training import train_run
    except ImportError as error:
        raise RuntimeError(f"training needs vltsafe_bench.training, which is not importable: {error}") from error
    checkpoint, config = train_run(method=request.method, domain=request.domain, n_objects=request.n_objects,
                                   seed=request.seed, preset=request.preset, out_dir=request.out_dir,
                                   resume=request.resume)
    return str(checkpoint), dict(config)


def _evaluation_complete(folder: Path, seeds: list[int], env_version: str,
                         checkpoint_sha256: str | None = None) -> bool:
    """A finished evaluation of these seeds on this env version, and (when the checkpoint's hash
    is known) of this checkpoint's content: a checkpoint replaced at the same path is evaluated again."""
    run_file, episodes = folder / RUN_FILE, folder / EPISODES_FILE
    if not (run_file.is_file() and episodes.is_file()):
        return False
    try:
        run = read_run_record(run_file)
    except (OSError, json.JSONDecodeError):
        return False
    if checkpoint_sha256 is not None and run.get("policy", {}).get("checkpoint_sha256") != checkpoint_sha256:
        return False
    return [int(s) for s in run.get("seeds", {}).get("list", [])] == seeds and \
        str(run.get("env", {}).get("version")) == env_version


PARTIAL_POLICY_FILE = "episodes.partial.policy.json"
"""Beside a partial file: the identity of the policy its episodes came from."""


def _policy_identity(spec: PolicySpec) -> dict[str, Any]:
    described = spec.describe()
    identity = {"method": described["method"], "checkpoint_sha256": described["checkpoint_sha256"],
                "loader": spec.loader}
    identity.update({k: described[k] for k in ("factory", "label") if k in described})
    return identity


def _known_checkpoint_sha256(run: "Run", checkpoints_root: str) -> str | None:
    """The content hash of the run's checkpoint where it is known before training or loading."""
    if run.checkpoint is not None:
        return file_sha256(run.checkpoint) if Path(run.checkpoint).is_file() else None
    if run.train is not None:
        marker = Path(checkpoints_root) / run.run_id / TRAIN_FILE
        if marker.is_file():
            try:
                return read_run_record(marker).get("checkpoint_sha256")
            except (OSError, json.JSONDecodeError):
                return None
    return None


def _read_partial(path: Path, seeds: set[int], versions: Mapping[str, str], env_version: str,
                  identity: Mapping[str, Any]) -> list[EpisodeRecord]:
    """Episodes of an interrupted evaluation that can be kept: same policy content, same seeds
    set, same software. Episodes of another policy (a checkpoint replaced at the same path) are
    never mixed in: the partial file is then discarded."""
    if not path.is_file():
        return []
    sidecar = path.with_name(PARTIAL_POLICY_FILE)
    try:
        recorded = json.loads(sidecar.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        recorded = None
    if recorded != dict(identity):
        path.unlink()
        sidecar.unlink(missing_ok=True)
        return []
    kept = {}
    with path.open(newline="", encoding="utf-8") as handle:
        for row in csv.DictReader(handle):
            try:
                record = EpisodeRecord.from_row(row)
            except (ValueError, TypeError):
                continue  # a row cut short by the interruption
            same_software = (record.package_version, record.mujoco_version, record.torch_version,
                             record.env_version) == (versions["package"], versions["mujoco"],
                                                     versions["torch"], env_version)
            if record.seed in seeds and same_software:
                kept[record.seed] = record
    return list(kept.values())


class _PartialWriter:
    """Appends each finished episode to ``episodes.partial.csv`` (flushed per row); a new file
    first gets its policy's identity beside it (``episodes.partial.policy.json``)."""

    def __init__(self, path: Path, identity: Mapping[str, Any]):
        path.parent.mkdir(parents=True, exist_ok=True)
        new = not path.is_file() or path.stat().st_size == 0
        if new:
            write_json_atomic(path.with_name(PARTIAL_POLICY_FILE), dict(identity))
        self._handle = path.open("a", newline="", encoding="utf-8")
        self._writer = csv.DictWriter(self._handle, fieldnames=EPISODE_FIELDS, lineterminator="\n")
        if new:
            self._writer.writeheader()

    def __call__(self, record: EpisodeRecord) -> None:
        self._writer.writerow(record.as_row())
        self._handle.flush()

    def close(self) -> None:
        self._handle.close()


def _resolve_train_fn(train_fn: Callable | str | None) -> Callable[[TrainRequest], tuple[str, dict]]:
    if train_fn is None:
        return default_train
    if isinstance(train_fn, str):
        return resolve_callable(train_fn)
    return train_fn


def _train(run: Run, checkpoints: Path, train_fn) -> tuple[str, dict[str, Any]]:
    from vltsafe_bench.eval.rollout import env_version

    out_dir = checkpoints / run.run_id
    marker = out_dir / TRAIN_FILE
    current = env_version(run.env_id(run.train.domain, run.train.n_objects))
    if marker.is_file():
        done = read_run_record(marker)
        if Path(done["checkpoint"]).is_file():
            if str(done.get("env_version")) != current:
                raise RuntimeError(
                    f"checkpoint {done['checkpoint']} was trained on env version {done.get('env_version')}, "
                    f"the registered env version is {current}; delete {out_dir} to retrain")
            return done["checkpoint"], done
    request = TrainRequest(**{**asdict(run.train), "out_dir": str(out_dir), "resume": True})
    started = time.time()
    checkpoint, config = _resolve_train_fn(train_fn)(request)
    if not Path(checkpoint).is_file():
        raise RuntimeError(f"train_fn returned checkpoint {checkpoint}, which does not exist")
    record = {"run_id": run.run_id, "checkpoint": str(checkpoint), "checkpoint_sha256": file_sha256(checkpoint),
              "request": asdict(request), "config": config, "env_version": current,
              "wall_s": round(time.time() - started, 3),
              "versions": software_versions()}
    write_json_atomic(marker, record)
    return str(checkpoint), record


def execute_run(run: Run, results_root: str, checkpoints_root: str, *, train_fn: Callable | str | None = None,
                policy_loader: str | None = None, workers: int = 1, force: bool = False,
                progress: bool = False) -> dict[str, Any]:
    """Train (if needed) and evaluate one run; never raises, returns a status dict.

    Status: ``{"run_id", "status": "done" | "skipped" | "failed", "cells": {cell: status},
    "error": traceback or None}``.
    """
    from vltsafe_bench.eval.rollout import env_version

    status: dict[str, Any] = {"run_id": run.run_id, "status": "skipped", "cells": {}, "error": None}
    try:
        versions = software_versions()
        todo = []
        known_sha256 = _known_checkpoint_sha256(run, checkpoints_root)
        for domain, n in run.cells:
            folder = evaluation_dir(results_root, run.run_id, domain, n)
            seeds = eval_seeds(domain, n, run.episodes)
            if not force and _evaluation_complete(folder, seeds, env_version(run.env_id(domain, n)), known_sha256):
                status["cells"][cell_name(domain, n)] = "skipped"
            else:
                todo.append((domain, n, folder, seeds))
        if not todo:
            return status
        policy_info: dict[str, Any] = {}
        checkpoint = run.checkpoint
        if checkpoint is not None:
            from vltsafe_bench.eval.policies import training_info

            train = training_info(checkpoint)
            if train:
                policy_info["train"] = train
        if run.train is not None:
            checkpoint, train_record = _train(run, Path(checkpoints_root), train_fn)
            from vltsafe_bench.eval.policies import training_info

            # the trainer's own record labels the recipe as the evaluate command does (name-fingerprint)
            policy_info["train"] = training_info(checkpoint) or {
                "domain": run.train.domain, "n_objects": run.train.n_objects, "seed": run.train.seed,
                "preset": run.train.preset}
            policy_info["train_config"] = train_record.get("config", {})
        spec = PolicySpec(method=run.method, checkpoint=checkpoint, loader=policy_loader, factory=run.factory,
                          label=run.label)
        with contextlib.ExitStack() as stack:
            # One set of workers for all the run's cells: starting them costs seconds each time.
            pool = stack.enter_context(EvaluationPool(spec, workers)) if workers > 1 else None
            _evaluate_cells(run, spec, todo, pool, versions, policy_info, force, progress, status)
        status["status"] = "done"
    except BaseException as error:  # noqa: BLE001 - a run's failure is reported, not raised
        if isinstance(error, KeyboardInterrupt):
            raise
        status["status"] = "failed"
        status["error"] = "".join(traceback.format_exception(error))
    return status


def _evaluate_cells(run, spec, todo, pool, versions, policy_info, force, progress, status) -> None:
    from vltsafe_bench.eval.rollout import env_version, evaluate

    identity = _policy_identity(spec)
    for domain, n, folder, seeds in todo:
        env_id = run.env_id(domain, n)
        partial_path = folder / PARTIAL_FILE
        if force:
            partial_path.unlink(missing_ok=True)
        skip = [] if force else _read_partial(partial_path, set(seeds), versions, env_version(env_id), identity)
        writer = _PartialWriter(partial_path, identity)
        try:
            evaluation = evaluate(spec, env_id, seeds, workers=1, pool=pool, progress=progress,
                                  policy_info=policy_info, skip_records=skip, on_record=writer,
                                  config={"sweep_run": _jsonable(run)})
        finally:
            writer.close()
        evaluation.run["run_id"] = run.run_id
        evaluation.save(folder)
        partial_path.unlink(missing_ok=True)
        status["cells"][cell_name(domain, n)] = "done"


def _jsonable(run: Run) -> dict[str, Any]:
    data = asdict(run)
    data["cells"] = [list(c) for c in run.cells]
    for key in ("factory", "label"):  # a registered method's run keeps the record it always had
        if data[key] is None:
            del data[key]
    return data


def _worker_init() -> None:
    """Initializer of the local backend's run processes: they end with the sweep that started them."""
    exit_with_parent()


def preflight(runs: Sequence[Run], train_fn: Callable | str | None) -> None:
    """Refuse, before any run starts, what would only fail hours into a sweep: an env id that is
    not registered (a wrong version, say) and, for the default trainer, a preset that does not exist."""
    import gymnasium as gym

    import vltsafe_bench  # noqa: F401  (registers the ids)

    for run in runs:
        for domain, n in run.cells + ((run.train.domain, run.train.n_objects),) if run.train else run.cells:
            env_id = run.env_id(domain, n)
            if ":" not in env_id and env_id not in gym.registry:
                raise SweepError(f"run {run.run_id}: env id {env_id!r} is not registered "
                                 f"(registered ids look like {vltsafe_bench.envs.env_id('RandomConst', 6)})")
        if run.factory is not None:
            try:
                resolve_callable(run.factory)
            except ValueError as error:
                raise SweepError(f"run {run.run_id}: {error}") from None
        if run.train is not None and train_fn is None:
            from vltsafe_bench.training.presets import load_presets

            presets = load_presets(run.method)
            if run.train.preset not in presets:
                raise SweepError(f"run {run.run_id}: unknown preset {run.train.preset!r} for method "
                                 f"{run.method!r}; choose one of {sorted(presets)}")


def run_sweep(sweep: SweepFile, *, backend: str = "local", jobs: int = 2, address: str | None = None,
              train_fn: Callable | str | None = None, policy_loader: str | None = None,
              force: bool = False, progress: bool = True, results: str | None = None,
              checkpoints: str | None = None) -> list[dict[str, Any]]:
    """Run every run of ``sweep``; returns their status dicts in sweep order.

    ``train_fn`` may be a callable (local backend) or a ``"module:function"`` string (any backend;
    resolved inside the worker).
    """
    if backend not in ("local", "ray"):
        raise ValueError(f"unknown backend {backend!r}; choose 'local' or 'ray'")
    if jobs < 1:
        raise ValueError(f"jobs must be >= 1, got {jobs}")
    results_root = str(results or sweep.results)
    checkpoints_root = str(checkpoints or sweep.checkpoints)
    runs = list(sweep.runs)
    preflight(runs, train_fn)
    from tqdm.auto import tqdm

    bar = tqdm(total=len(runs), desc=f"sweep {sweep.name}", unit="run", disable=not progress)
    statuses: dict[str, dict] = {}
    try:
        if backend == "ray":
            statuses = _run_on_ray(runs, results_root, checkpoints_root, address, jobs, train_fn,
                                   policy_loader, force, bar)
        elif jobs == 1 or len(runs) == 1:
            eval_workers = jobs if len(runs) == 1 else 1  # one run: spend the cores on its episodes
            for run in runs:
                statuses[run.run_id] = execute_run(run, results_root, checkpoints_root, train_fn=train_fn,
                                                   policy_loader=policy_loader, workers=eval_workers, force=force,
                                                   progress=progress)
                bar.update(1)
        else:
            import multiprocessing
            from concurrent.futures import ProcessPoolExecutor, as_completed

            context = multiprocessing.get_context("spawn")
            with ProcessPoolExecutor(max_workers=min(jobs, len(runs)), mp_context=context,
                                     initializer=_worker_init) as pool:
                futures = {pool.submit(execute_run, run, results_root, checkpoints_root, train_fn=train_fn,
                                       policy_loader=policy_loader, workers=1, force=force): run.run_id
                           for run in runs}
                try:
                    for future in as_completed(futures):
                        try:
                            statuses[futures[future]] = future.result()
                        except Exception as error:  # noqa: BLE001 - e.g. the worker died
                            statuses[futures[future]] = {"run_id": futures[future], "status": "failed",
                                                         "cells": {}, "error": f"{type(error).__name__}: {error}"}
                        bar.update(1)
                except BaseException:
                    # Ctrl-C: start nothing new; runs in progress keep their partial files.
                    pool.shutdown(wait=False, cancel_futures=True)
                    raise
    finally:
        bar.close()
    return [statuses[run.run_id] for run in runs]


def _run_on_ray(runs, results_root, checkpoints_root, address, jobs, train_fn, policy_loader, force, bar):
    try:
        import ray
    except ImportError as error:
        raise RuntimeError('backend "ray" needs ray: pip install "vltsafe-bench[ray]"') from error
    if train_fn is not None and not isinstance(train_fn, str):
        raise ValueError("with backend 'ray', give train_fn as a 'module:function' string")
    started_here = not ray.is_initialized()
    if started_here:
        kwargs: dict[str, Any] = {"address": address, "include_dashboard": False, "log_to_driver": False,
                                  "configure_logging": False}
        if address is None:
            # A local single-node instance (Ray >= 2.40 has no in-process "local_mode"): as many
            # CPUs as jobs, a small object store (runs return only status dicts), and the
            # driver's import path so tasks import this package as the driver does.
            kwargs.update(num_cpus=jobs, object_store_memory=100 * 1024 * 1024,
                          runtime_env={"env_vars": {"PYTHONPATH": os.pathsep.join(p for p in sys.path if p)}})
        ray.init(**kwargs)
    try:
        remote = ray.remote(num_cpus=1, max_retries=0)(execute_run)
        refs = {remote.remote(run, results_root, checkpoints_root, train_fn=train_fn, policy_loader=policy_loader,
                              workers=1, force=force): run.run_id for run in runs}
        statuses = {}
        pending = list(refs)
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            for ref in done:
                try:
                    statuses[refs[ref]] = ray.get(ref)
                except Exception as error:  # noqa: BLE001 - a task that died
                    statuses[refs[ref]] = {"run_id": refs[ref], "status": "failed", "cells": {},
                                           "error": f"{type(error).__name__}: {error}"}
                bar.update(1)
        return statuses
    finally:
        if started_here:
            ray.shutdown()


def describe_runs(sweep: SweepFile, results: str | None = None) -> str:
    """One line per run and cell with its state (complete / partial / pending), for ``--dry-run``."""
    from vltsafe_bench.eval.rollout import env_version

    results_root = results or sweep.results
    out = io.StringIO()
    for run in sweep.runs:
        known_sha256 = _known_checkpoint_sha256(run, sweep.checkpoints)
        for domain, n in run.cells:
            folder = evaluation_dir(results_root, run.run_id, domain, n)
            seeds = eval_seeds(domain, n, run.episodes)
            if _evaluation_complete(folder, seeds, env_version(run.env_id(domain, n)), known_sha256):
                state = "complete"
            elif (folder / PARTIAL_FILE).is_file():
                state = "partial"
            else:
                state = "pending"
            out.write(f"{run.run_id:40s} {cell_name(domain, n):22s} {run.episodes:4d} ep  {state}\n")
    return out.getvalue()

