"""Executing one sweep run: train it if needed, then evaluate it on its cells, resumably.

Resumption, at three levels:

* a finished training (``<checkpoints>/<run_id>/sweep_train.json`` + its checkpoint) is not redone;
  an unfinished one is restarted with ``resume=True`` for the trainer to pick up its own state;
* a finished evaluation (``run.json`` with the same seeds and env version) is skipped;
* an interrupted evaluation keeps ``episodes.partial.csv`` (one row per finished episode);
  those episodes are not rolled out again.

Every result file is written atomically and only after its evaluation succeeded, so a failed or
interrupted run never overwrites a good result (``--force`` re-runs, replacing only on success).
"""
from __future__ import annotations

import contextlib
import csv
import dataclasses
import io
import json
import time
import traceback
from collections.abc import Callable, Mapping
from dataclasses import asdict
from pathlib import Path
from typing import Any

from vltsafe_bench.eval.policies import PolicySpec, resolve_callable
from vltsafe_bench.eval.records import (
    EPISODE_FIELDS,
    EPISODES_FILE,
    RUN_FILE,
    EpisodeRecord,
    file_sha256,
    read_json_object,
    read_run_record,
    software_versions,
)
from vltsafe_bench.eval.rollout import EvaluationPool
from vltsafe_bench.eval.seeds import eval_seeds
from vltsafe_bench.files import write_json_atomic
from vltsafe_bench.report.results import evaluation_dir
from vltsafe_bench.runs.sweep_file import Run, SweepFile, TrainRequest

__all__ = ["execute_run", "default_train", "describe_runs", "PARTIAL_FILE", "TRAIN_FILE", "DATASET_CACHE_DIR"]

PARTIAL_FILE = "episodes.partial.csv"
TRAIN_FILE = "sweep_train.json"  # beside the trainer's own train.json, never over it
DATASET_CACHE_DIR = "datasets"  # under the checkpoints root; no run id has this name



def default_train(request: TrainRequest) -> tuple[str, dict[str, Any]]:
    """Train through :func:`vltsafe_bench.training.train_run` (the training package's entry):
    ``train_run(method, domain, n_objects, seed, preset, out_dir, resume) -> (checkpoint_path,
    resolved_config)``. A ``train_fn`` given instead takes the :class:`TrainRequest` itself.

    The runs of a sweep share their demonstrations and openings through the cache folder
    ``DATASET_CACHE_DIR`` beside their run folders: the first run of a domain collects them, the
    others copy them (:mod:`vltsafe_bench.training.dataset_cache`)."""
    from vltsafe_bench.training import train_run

    checkpoint, config = train_run(method=request.method, domain=request.domain, n_objects=request.n_objects,
                                   seed=request.seed, preset=request.preset, out_dir=request.out_dir,
                                   resume=request.resume,
                                   dataset_cache=str(Path(request.out_dir).parent / DATASET_CACHE_DIR))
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
                return read_json_object(marker).get("checkpoint_sha256")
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
        done = read_json_object(marker)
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
        for domain, n, protocol in run.evaluations:
            folder = evaluation_dir(results_root, run.run_id, domain, n, protocol)
            seeds = eval_seeds(domain, n, run.episodes)
            if not force and _evaluation_complete(folder, seeds, env_version(run.env_id(domain, n)), known_sha256):
                status["cells"][folder.name] = "skipped"
            else:
                todo.append((domain, n, protocol, folder, seeds))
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
    for domain, n, protocol, folder, seeds in todo:
        env_id = run.env_id(domain, n)
        partial_path = folder / PARTIAL_FILE
        if force:
            partial_path.unlink(missing_ok=True)
        skip = [] if force else _read_partial(partial_path, set(seeds), versions, env_version(env_id), identity)
        writer = _PartialWriter(partial_path, identity)
        try:
            evaluation = evaluate(spec, env_id, seeds, workers=1, pool=pool, progress=progress,
                                  policy_info=policy_info, skip_records=skip, on_record=writer,
                                  config={"sweep_run": _jsonable(run)}, protocol=protocol)
        finally:
            writer.close()
        evaluation = dataclasses.replace(evaluation, run=evaluation.run.with_run_id(run.run_id))
        evaluation.save(folder)
        partial_path.unlink(missing_ok=True)
        status["cells"][folder.name] = "done"


def _jsonable(run: Run) -> dict[str, Any]:
    data = asdict(run)
    data["cells"] = [list(c) for c in run.cells]
    if run.paper_cells:
        data["paper_cells"] = [list(c) for c in run.paper_cells]
    else:  # a run without them keeps the record it always had
        del data["paper_cells"]
    for key in ("factory", "label"):  # a registered method's run keeps the record it always had
        if data[key] is None:
            del data[key]
    return data


def describe_runs(sweep: SweepFile, results: str | None = None) -> str:
    """One line per run and cell with its state (complete / partial / pending), for ``--dry-run``."""
    from vltsafe_bench.eval.rollout import env_version

    results_root = results or sweep.results
    out = io.StringIO()
    for run in sweep.runs:
        known_sha256 = _known_checkpoint_sha256(run, sweep.checkpoints)
        for domain, n, protocol in run.evaluations:
            folder = evaluation_dir(results_root, run.run_id, domain, n, protocol)
            seeds = eval_seeds(domain, n, run.episodes)
            if _evaluation_complete(folder, seeds, env_version(run.env_id(domain, n)), known_sha256):
                state = "complete"
            elif (folder / PARTIAL_FILE).is_file():
                state = "partial"
            else:
                state = "pending"
            out.write(f"{run.run_id:40s} {folder.name:28s} {run.episodes:4d} ep  {state}\n")
    return out.getvalue()
