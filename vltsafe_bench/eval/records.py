"""Episode records and run records: what an evaluation writes, and how it is written.

An *evaluation* is one policy run on one cell (domain x number of objects) over a list of reset
seeds. It leaves two files in its directory (Minari-style: the raw data, replayable by seed):

``episodes.csv``
    One row per episode, columns :data:`EPISODE_FIELDS` in that order. A row is enough to replay
    the episode: ``env_id`` + ``env_kwargs`` of the run record + ``seed`` fix the initial state,
    the policy is deterministic.

``run.json``
    The run record: what was evaluated (method, checkpoint and its sha256, training config when
    known), on what (env id, kwargs, env version, cell), with which seeds (the bank name and the
    list), the software versions, the host and wall time.

Outcomes (:data:`EPISODE_OUTCOMES`) are the env's terminal ``info["outcome"]``, plus
``"timeout"`` for an episode the ``TimeLimit`` truncated while it was still ``"running"``.

Every file is written atomically by :mod:`vltsafe_bench.files` (re-exported here): into a
temporary file in the same directory, flushed and fsync'ed, then moved over the target with
:func:`os.replace`. A reader never sees half a file, and a failed write leaves the previous good
file in place.
"""
from __future__ import annotations

import copy
import csv
import dataclasses
import hashlib
import io
import json
import math
import os
import platform
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from vltsafe_bench.eval.protocols import run_protocol
from vltsafe_bench.files import (  # re-exported: evaluation code writes its files through this module
    SWAP_SUFFIXES,
    replace_folder,
    write_atomic,
    write_bytes_atomic,
    write_file_atomic,
    write_json_atomic,
    write_text_atomic,
)

__all__ = [
    "EPISODE_OUTCOMES",
    "EPISODE_FIELDS",
    "EpisodeRecord",
    "software_versions",
    "cpu_model",
    "write_atomic",
    "write_file_atomic",
    "write_bytes_atomic",
    "write_text_atomic",
    "write_json_atomic",
    "replace_folder",
    "SWAP_SUFFIXES",
    "write_episodes_csv",
    "read_episodes_csv",
    "read_run_record",
    "read_json_object",
    "RunRecord",
    "file_sha256",
    "EPISODES_FILE",
    "RUN_FILE",
]

EPISODES_FILE = "episodes.csv"
RUN_FILE = "run.json"

EPISODE_OUTCOMES: tuple[str, ...] = (
    "success", "stack_fail", "object_fail", "out_of_bounds", "timeout", "sim_unstable"
)
"""Terminal outcomes of an evaluated episode; every episode has exactly one."""


@dataclass(frozen=True)
class EpisodeRecord:
    """One evaluated episode (one row of ``episodes.csv``).

    Margins are in metres, as the env reports them (positive is good).
    """

    seed: int
    """Reset seed, ``env.reset(seed=seed)``; replaying it reproduces the episode."""
    outcome: str
    """One of :data:`EPISODE_OUTCOMES`."""
    length: int
    """Number of ``env.step`` calls in the episode."""
    violation_step: int | None
    """1-based index of the first step whose ``info["violated"]`` is non-empty (0: already at
    reset); ``None`` if no step reported a violation."""
    violation_cause: str
    """``info["violated"]`` at that step (``"stack"`` or an object name); ``""`` if none."""
    min_g_x: float
    """Smallest safety margin ``g_x`` seen, reset state included (m)."""
    final_l_x: float
    """Target margin ``l_x`` of the last state (m)."""
    episode_return: float
    """Sum of rewards (``min(l_x, g_x)`` per step in the reference env)."""
    cost: float
    """Sum of ``info["cost"]`` over the steps (number of steps with ``g_x < 0``)."""
    target: str
    """``info["target"]`` at reset: ``"bottom_goal"`` or ``"top_goal"``."""
    constraint_types: str
    """True constraint types of the clutter objects, ``;``-joined in object order."""
    object_names: str
    """Names of the clutter objects, ``;``-joined."""
    env_id: str
    env_version: str
    package_version: str
    mujoco_version: str
    torch_version: str
    gymnasium_version: str

    def as_row(self) -> dict[str, Any]:
        row = dataclasses.asdict(self)
        if row["violation_step"] is None:
            row["violation_step"] = ""
        for key in ("min_g_x", "final_l_x", "episode_return", "cost"):
            row[key] = _format_float(row[key])
        return row

    @classmethod
    def from_row(cls, row: Mapping[str, str]) -> "EpisodeRecord":
        missing = [name for name in EPISODE_FIELDS if row.get(name) is None]  # csv gives None to cut rows
        if missing:
            raise ValueError(f"episode row lacks the columns {missing}; expected {list(EPISODE_FIELDS)}")
        step = row["violation_step"]
        return cls(
            seed=int(row["seed"]),
            outcome=row["outcome"],
            length=int(row["length"]),
            violation_step=None if step in ("", None) else int(step),
            violation_cause=row["violation_cause"] or "",
            min_g_x=float(row["min_g_x"]),
            final_l_x=float(row["final_l_x"]),
            episode_return=float(row["episode_return"]),
            cost=float(row["cost"]),
            target=row["target"] or "",
            constraint_types=row["constraint_types"] or "",
            object_names=row["object_names"] or "",
            env_id=row["env_id"],
            env_version=row["env_version"],
            package_version=row["package_version"],
            mujoco_version=row["mujoco_version"],
            torch_version=row["torch_version"],
            gymnasium_version=row["gymnasium_version"],
        )


EPISODE_FIELDS: tuple[str, ...] = tuple(f.name for f in dataclasses.fields(EpisodeRecord))


def _format_float(value: float) -> str:
    # repr round-trips a float exactly; inf/nan as Python and pandas read them.
    if math.isnan(value):
        return "nan"
    if math.isinf(value):
        return "inf" if value > 0 else "-inf"
    return repr(float(value))


def software_versions() -> dict[str, str]:
    """Versions of the package and of the libraries that can move a number.

    A library that is not installed is reported as ``"absent"`` rather than failing, so the
    records of a numpy-only use (e.g. a fake env in tests) can still be written.
    """
    from importlib import metadata

    def version_of(dist: str) -> str:
        try:
            return metadata.version(dist)
        except metadata.PackageNotFoundError:
            return "absent"

    return {
        "package": version_of("vltsafe-bench"),
        "mujoco": version_of("mujoco"),
        "torch": version_of("torch"),
        "gymnasium": version_of("gymnasium"),
        "numpy": version_of("numpy"),
        "stable_baselines3": version_of("stable-baselines3"),
        "python": platform.python_version(),
    }


def cpu_model(cpuinfo: str | None = None) -> str:
    """The CPU's model name, from ``cpuinfo`` (the text of ``/proc/cpuinfo``; read when not
    given) or else ``platform.processor()``; ``"unknown"`` if neither names one.

    Why a training record keeps it: the maths libraries take other code paths on other CPU
    models, so one recipe and seed can round differently there and, over thousands of gradient
    steps, end in another network. Two runs are comparable number for number only on one model.
    """
    if cpuinfo is None:
        try:
            with open("/proc/cpuinfo") as file:
                cpuinfo = file.read()
        except OSError:
            cpuinfo = ""
    for line in cpuinfo.splitlines():
        key, _, value = line.partition(":")
        if key.strip() == "model name" and value.strip():
            return value.strip()
    return platform.processor() or "unknown"


def episodes_csv_text(records: Iterable[EpisodeRecord]) -> str:
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=EPISODE_FIELDS, lineterminator="\n")
    writer.writeheader()
    for record in records:
        writer.writerow(record.as_row())
    return buffer.getvalue()


def write_episodes_csv(path: str | os.PathLike, records: Sequence[EpisodeRecord]) -> Path:
    """Write episode records as CSV (columns :data:`EPISODE_FIELDS`), atomically."""
    return write_text_atomic(path, episodes_csv_text(records))


def read_episodes_csv(path: str | os.PathLike) -> list[EpisodeRecord]:
    """Read the records written by :func:`write_episodes_csv`; validates every outcome."""
    path = Path(path)
    with path.open(newline="", encoding="utf-8") as handle:
        records = []
        for line, row in enumerate(csv.DictReader(handle), start=2):
            try:
                records.append(EpisodeRecord.from_row(row))
            except (ValueError, TypeError) as error:  # a truncated or edited row
                raise ValueError(f"{path}, line {line}: not a valid episode row ({error})") from None
    for record in records:
        if record.outcome not in EPISODE_OUTCOMES:
            raise ValueError(
                f"{path}: seed {record.seed} has outcome {record.outcome!r}; "
                f"valid outcomes are {list(EPISODE_OUTCOMES)}"
            )
    return records


class RunRecord(Mapping):
    """A run record (``run.json``): read-only, the mapping exactly as written, with typed access
    to its parts. Records written before a key existed keep reading as they did (``protocol``
    defaults to the benchmark's, ``run_id`` to None)."""

    def __init__(self, data: Mapping[str, Any], where: str = "run record"):
        if not isinstance(data, Mapping):
            raise ValueError(f"{where}: a run record must be a JSON object, got {type(data).__name__}")
        self._data = copy.deepcopy(dict(data))

    def __getitem__(self, key: str) -> Any:
        return self._data[key]

    def __iter__(self):
        return iter(self._data)

    def __len__(self) -> int:
        return len(self._data)

    def __repr__(self) -> str:
        return f"RunRecord({self._data!r})"

    @property
    def policy(self) -> Mapping[str, Any]:
        return self._data.get("policy", {})

    @property
    def env(self) -> Mapping[str, Any]:
        return self._data.get("env", {})

    @property
    def seeds(self) -> list[int]:
        return [int(seed) for seed in self._data.get("seeds", {}).get("list", [])]

    @property
    def protocol(self) -> str:
        return run_protocol(self._data)

    @property
    def run_id(self) -> str | None:
        value = self._data.get("run_id")
        return None if value is None else str(value)

    def with_run_id(self, run_id: str) -> "RunRecord":
        """The same record, naming the run it belongs to."""
        return RunRecord({**self._data, "run_id": str(run_id)})

    def as_dict(self) -> dict[str, Any]:
        """A deep copy as plain JSON types (for writing)."""
        return copy.deepcopy(self._data)


def read_json_object(path: str | os.PathLike) -> dict[str, Any]:
    """Read a JSON file that must hold an object; anything else is a ``ValueError`` naming it."""
    with Path(path).open(encoding="utf-8") as handle:
        try:
            record = json.load(handle)
        except json.JSONDecodeError as error:
            raise ValueError(f"{path}: not valid JSON ({error})") from None
    if not isinstance(record, dict):
        raise ValueError(f"{path}: a run record must be a JSON object, got {type(record).__name__}")
    return record


def read_run_record(path: str | os.PathLike) -> RunRecord:
    """Read a ``run.json``; a file that is not a JSON object is a ``ValueError`` naming it."""
    return RunRecord(read_json_object(path), where=str(path))


def file_sha256(path: str | os.PathLike) -> str:
    """Hex sha256 of a file (checkpoints are identified by content, not by path)."""
    digest = hashlib.sha256()
    with Path(path).open("rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()
