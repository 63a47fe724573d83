"""Datasets shared between runs: a folder of demonstrations and openings collected once.

A run's demonstrations and openings depend only on the env, the demonstrator, its options, how
many are taken and this package's code; never on the run's seed or method (their reset seeds are
fixed training-range seeds). The 21 runs of the reproduction sweep hold three distinct pairs of
them, each 25-35 minutes of collection. With a cache, the first run of a domain collects them and
stores a copy; the later runs copy them into their own folder instead of collecting again.

An entry is named by :func:`dataset_key`, a hash of everything the content depends on, the
source code of the env, the planner and the rollouts included (:func:`source_fingerprint`): a
changed planner or env never serves an old dataset. The copy keeps the dataset's recorded
``collection_seconds``, so the run clock counts the collection as if the run had done it (wall
times stay comparable between runs that collected and runs that copied), and adds
``copied_from`` (the entry), so that the records say which it was. An entry is written like any
dataset (the npz first, the json last, each atomically) into a temporary folder that is then
renamed into place, so it is complete or absent. Two runs that start together both collect;
the first to finish stores its copy.
"""
from __future__ import annotations

import functools
import hashlib
import json
import os
import shutil
import uuid
from pathlib import Path
from typing import Any

from vltsafe_bench.demonstrations import EPISODES_FILE, META_FILE, read_metadata
from vltsafe_bench.files import write_file_atomic, write_json_atomic

__all__ = ["COPIED_FROM", "DATASET_SOURCES", "dataset_key", "source_fingerprint", "cache_entry", "copy_from_cache",
           "store_in_cache"]

COPIED_FROM = "copied_from"
"""Metadata key of a run folder's dataset that was copied from a cache entry: the entry's path."""


DATASET_SOURCES = ("__init__.py", "cells.py", "core", "demonstrations.py", "domains.py", "envs", "eval", "files.py",
                   "methods.py", "planner", "processes.py", "sim")
"""The parts of the package (relative to its folder) that a collection runs: the env, the planner
and the rollout code. A test checks that a planner episode imports nothing outside them."""


@functools.lru_cache(maxsize=1)
def source_fingerprint() -> str:
    """SHA-256 over the sources of :data:`DATASET_SOURCES` (relative path and content of every
    Python file): a change to the env, the planner or the rollouts gives new cache keys, while a
    change to the learning code keeps them."""
    root = Path(__file__).resolve().parents[1]
    files = sorted(path for part in DATASET_SOURCES
                   for path in ([root / part] if part.endswith(".py") else (root / part).rglob("*.py")))
    digest = hashlib.sha256()
    for path in files:
        digest.update(path.relative_to(root).as_posix().encode())
        digest.update(b"\0")
        digest.update(path.read_bytes())
        digest.update(b"\0")
    return digest.hexdigest()


def dataset_key(kind: str, env_id: str, demonstrator: str, options: tuple, count: int, fingerprint: str) -> str:
    """The cache key (hex SHA-256) of the ``count`` episodes of ``kind`` (``demonstrations`` or
    ``openings``) that ``demonstrator`` with ``options`` records on ``env_id`` with the code of
    ``fingerprint``; options are compared as a mapping, so their order does not matter."""
    described = {"kind": kind, "env_id": env_id, "demonstrator": demonstrator,
                 "options": {str(k): v for k, v in options}, "count": int(count), "source": fingerprint}
    return hashlib.sha256(json.dumps(described, sort_keys=True).encode()).hexdigest()


def cache_entry(cache: str | os.PathLike, kind: str, env_id: str, key: str) -> Path:
    """The folder of the entry ``key`` in ``cache``, named so that a listing reads."""
    return Path(cache) / f"{kind}-{env_id.replace('/', '-')}-{key[:16]}"


def _copy_dataset(source: Path, target: Path, meta: dict[str, Any]) -> None:
    """The dataset of ``source`` into ``target`` with metadata ``meta``: the npz hard-linked where
    the file system allows (else copied), the json written last."""
    target.mkdir(parents=True, exist_ok=True)

    def link_or_copy(tmp: Path) -> None:
        tmp.unlink()
        try:
            os.link(source / EPISODES_FILE, tmp)
        except OSError:  # another file system, or one without hard links
            shutil.copyfile(source / EPISODES_FILE, tmp)

    write_file_atomic(target / EPISODES_FILE, link_or_copy)
    write_json_atomic(target / META_FILE, meta)


def copy_from_cache(entry: Path, target: Path) -> bool:
    """Copy the dataset of cache ``entry`` into ``target`` (a folder without a dataset); False,
    and nothing written, if the cache holds no such entry."""
    if not (entry / META_FILE).is_file():
        return False
    _copy_dataset(entry, target, dict(read_metadata(entry), **{COPIED_FROM: str(entry)}))
    return True


def store_in_cache(source: Path, entry: Path) -> None:
    """Store the dataset of ``source`` as cache ``entry``, unless the entry exists (a run beside
    this one stored the same dataset first)."""
    if (entry / META_FILE).is_file():
        return
    entry.parent.mkdir(parents=True, exist_ok=True)
    meta = {k: v for k, v in read_metadata(source).items() if k != COPIED_FROM}
    staging = entry.parent / f".{entry.name}.{uuid.uuid4().hex}"
    staging.mkdir()  # not mkdtemp: an entry gets the usual folder mode, readable by other users' runs
    try:
        _copy_dataset(source, staging, meta)
        try:
            staging.rename(entry)
        except OSError:  # the entry appeared meanwhile
            if not (entry / META_FILE).is_file():
                raise
    finally:
        shutil.rmtree(staging, ignore_errors=True)
