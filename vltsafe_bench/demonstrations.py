"""Demonstrations as data: episodes of a demonstrator on training-range seeds, on disk.

A dataset is a folder with two files, written once and never edited:

- ``episodes.npz`` (compressed numpy arrays, laid out per episode as Minari lays out its
  episodes: an episode of ``n`` steps has ``n + 1`` observations and ``n`` of everything else;
  episodes follow each other):

  ==================  =====================  ==================================================
  array               shape                  meaning
  ==================  =====================  ==================================================
  ``tokens``          (Σ(n+1), 17, 18) f32   observation tokens, the reset observation first
  ``token_mask``      (Σ(n+1), 17) f32       their token mask
  ``actions``         (Σn, 3) f32            the demonstrator's action at each step
  ``l_x``, ``g_x``    (Σn,) f32              margins (m) of the state each step returned
  ``terminations``    (Σn,) bool             the step ended the episode (success, violation, ...)
  ``truncations``     (Σn,) bool             the step hit the time limit
  ``lengths``         (E,) i64               steps per episode
  ``seeds``           (E,) i64               reset seed of each episode
  ==================  =====================  ==================================================

- ``dataset.json``: ``format`` and ``format_version``; ``env_id`` (with its version, e.g.
  ``VLTSafe/RandomConst-N6-v0``); ``layout`` (token count, feature names: the observation
  layout of :mod:`vltsafe_bench.core.features`); ``demonstrator``; ``seeds`` (first, count);
  ``outcomes`` (one per episode); ``package_version``; ``episodes_sha256`` of the npz file.

Why not Minari, the Farama standard for such datasets: its releases for Gymnasium 1.x
(0.5) require numpy >= 2, which the Panda model's package (robosuite 1.5, through mink) rules
out, and the last release for numpy 1 (0.4.3) requires google-cloud-storage and predates
Gymnasium 1. The layout above mirrors Minari's episodes, so converting is a loop.

An *openings* dataset has the same layout, with every episode cut after its first step
(``max_steps`` 1 in ``dataset.json``, outcome ``"cut"``): the demonstrator's first action on
many reset states, the decision a cloned actor most often gets wrong (which way to pull the box
out from under the top box), at a small fraction of an episode's cost.

Seeds are always training-range seeds (< 10**6); the published evaluation bank is refused.
"""
from __future__ import annotations

import dataclasses
import hashlib
import io
import json
import os
import sys
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from vltsafe_bench.core import features as F
from vltsafe_bench.eval.episode import episode_outcome, play_episode
from vltsafe_bench.processes import exit_with_parent

__all__ = ["Demonstrations", "DemonstrationError", "collect_demonstrations", "collect_openings",
           "save_demonstrations", "load_demonstrations", "DEMO_SEED_BASE", "OPENING_SEED_BASE", "MAX_OPENINGS",
           "CUT", "FORMAT", "FORMAT_VERSION"]

FORMAT = "vltsafe-bench-demonstrations"
FORMAT_VERSION = 1
EPISODES_FILE = "episodes.npz"
META_FILE = "dataset.json"
DEMO_SEED_BASE = 100_000
"""Demonstration episodes reset with seeds DEMO_SEED_BASE + i (training range, apart from the
run seeds and from the periodic checks' seeds)."""
OPENING_SEED_BASE = 150_000
"""Openings reset with seeds OPENING_SEED_BASE + i: above any demonstration episode's seed and
below the relabelling rollouts' (``training.dagger.DAGGER_SEED_RANGE``)."""
MAX_OPENINGS = 50_000
"""At most this many openings, so that their seeds stay below the relabelling rollouts'."""
CUT = "cut"
"""The outcome of an episode cut off by ``max_steps`` before it ended."""
_STEP_ARRAYS = ("actions", "l_x", "g_x", "terminations", "truncations")


class DemonstrationError(ValueError):
    """A demonstration dataset that cannot be used for this run (the message says why)."""


def observation_layout() -> dict[str, Any]:
    """The token layout a dataset must share with the env it is used on."""
    return {"n_tokens": F.N_TOKENS, "n_features": F.N_FEATURES, "feature_names": list(F.FEATURE_NAMES)}


@dataclass
class Demonstrations:
    """Episodes of one demonstrator (arrays as in the module docstring) and their metadata."""

    tokens: np.ndarray
    token_mask: np.ndarray
    actions: np.ndarray
    l_x: np.ndarray
    g_x: np.ndarray
    terminations: np.ndarray
    truncations: np.ndarray
    lengths: np.ndarray
    seeds: np.ndarray
    meta: dict[str, Any]

    @property
    def outcomes(self) -> list[str]:
        return list(self.meta["outcomes"])

    def transitions(self, outcomes: Sequence[str] = ("success",)) -> dict[str, Any]:
        """(s, a, s') rows of the episodes whose outcome is in ``outcomes``, as arrays.

        :return: ``observations`` and ``next_observations`` (dicts of ``tokens`` and
            ``token_mask``), ``actions``, ``l_next``, ``g_next``, ``terminated``.
        """
        step_starts = np.concatenate([[0], np.cumsum(self.lengths)[:-1]])
        obs_starts = step_starts + np.arange(len(self.lengths))  # each episode has one more observation
        chosen = [i for i, outcome in enumerate(self.outcomes) if outcome in outcomes]
        if not chosen:
            raise DemonstrationError(f"no demonstration episode has an outcome in {list(outcomes)} "
                                     f"(outcomes: {sorted(set(self.outcomes))})")
        steps = np.concatenate([step_starts[i] + np.arange(self.lengths[i]) for i in chosen])
        obs = np.concatenate([obs_starts[i] + np.arange(self.lengths[i]) for i in chosen])
        return {
            "observations": {"tokens": self.tokens[obs], "token_mask": self.token_mask[obs]},
            "next_observations": {"tokens": self.tokens[obs + 1], "token_mask": self.token_mask[obs + 1]},
            "actions": self.actions[steps], "l_next": self.l_x[steps], "g_next": self.g_x[steps],
            "terminated": self.terminations[steps].astype(np.float32),
        }


# --- collection ----------------------------------------------------------------------------

_WORKER: dict[str, Any] = {}


def check_demonstrator(method: str, options: tuple = (), field: str = "demo_options") -> dict[str, Any]:
    """``options`` as a dict of :class:`~vltsafe_bench.planner.PlannerConfig` fields, after
    checking that they are planner settings (other demonstrators take none) with known names;
    an error names them as the config's ``field``."""
    options = dict(options)
    if not options:
        return options
    if method != "planner":
        raise ValueError(f"demonstrator options are planner settings; demo_method {method!r} takes none")
    from vltsafe_bench.planner import PlannerConfig

    known = {setting.name for setting in dataclasses.fields(PlannerConfig)}
    unknown = sorted(set(options) - known)
    if unknown:
        raise ValueError(f"unknown planner setting(s) {unknown} in {field}; valid: {sorted(known)}")
    return options


def make_demonstrator(method: str, options: tuple = ()):
    """The demonstrator: ``method`` as ``evaluate`` loads it, or the planner with ``options``
    (pairs of ``PlannerConfig`` field and value) in place of its defaults."""
    settings = check_demonstrator(method, options)
    if not settings:
        from vltsafe_bench.eval.policies import load_policy

        return load_policy(method)
    from vltsafe_bench.planner import PlannerConfig, PlannerPolicy

    return PlannerPolicy(dataclasses.replace(PlannerConfig(), **settings))


def _worker_init(method: str, options: tuple, env_id: str, sys_path: list[str], max_steps: int | None = None) -> None:
    exit_with_parent()
    for entry in sys_path:
        if entry not in sys.path:
            sys.path.append(entry)
    import gymnasium as gym

    _WORKER.update(policy=make_demonstrator(method, options), env=gym.make(env_id), max_steps=max_steps)


class _Float32Actions:
    """The dataset stores actions as float32, and the env is stepped with exactly those."""

    def __init__(self, policy):
        self.policy = policy

    def predict(self, observation, deterministic: bool = True):
        action, state = self.policy.predict(observation, deterministic=deterministic)
        return np.asarray(action, dtype=np.float32), state


def record_episode(env, policy, seed: int, max_steps: int | None = None) -> dict[str, Any]:
    """One episode of ``policy`` from ``env.reset(seed=seed)``, as the dataset's arrays; with
    ``max_steps``, only its first steps (outcome :data:`CUT` if it had not ended by then)."""
    steps = play_episode(env, _Float32Actions(policy), seed, max_steps=max_steps)
    last = next(steps)
    tokens, masks = [last.obs["tokens"]], [last.obs["token_mask"]]
    arrays: dict[str, list] = {key: [] for key in _STEP_ARRAYS}
    for last in steps:
        tokens.append(last.obs["tokens"])
        masks.append(last.obs["token_mask"])
        values = (last.action, last.info["l_x"], last.info["g_x"], last.terminated, last.truncated)
        for key, value in zip(_STEP_ARRAYS, values):
            arrays[key].append(value)
    ended = last.terminated or last.truncated
    outcome = CUT if max_steps is not None and not ended else episode_outcome(last)
    return {"tokens": np.stack(tokens), "token_mask": np.stack(masks), "seed": int(seed), "outcome": outcome,
            **{key: np.asarray(values) for key, values in arrays.items()}}


def _worker_episode(seed: int) -> dict[str, Any]:
    return record_episode(_WORKER["env"], _WORKER["policy"], seed, _WORKER["max_steps"])


def collect_demonstrations(env_id: str, method: str = "planner", episodes: int = 500,
                           seed_base: int = DEMO_SEED_BASE, workers: int = 2,
                           progress: bool = True, options: tuple = (), max_steps: int | None = None) -> Demonstrations:
    """``episodes`` episodes of ``method`` (any evaluable method without a checkpoint, e.g.
    ``planner``, with ``options`` as in :func:`make_demonstrator`) on ``env_id``, reset seeds
    ``seed_base .. seed_base + episodes - 1``, rolled out on ``workers`` processes; with
    ``max_steps``, each cut after that many steps."""
    import multiprocessing

    from tqdm import tqdm

    from vltsafe_bench.eval.seeds import assert_not_training_seed

    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    if max_steps is not None and max_steps < 1:
        raise ValueError(f"max_steps must be >= 1 or None, got {max_steps}")
    settings = check_demonstrator(method, options)
    seeds = list(range(seed_base, seed_base + episodes))
    for seed in (seeds[0], seeds[-1]):
        assert_not_training_seed(seed)
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=workers, mp_context=context, initializer=_worker_init,
                             initargs=(method, tuple(settings.items()), env_id, list(sys.path), max_steps)) as pool:
        what = "openings" if max_steps is not None else "demonstrations"
        results = list(tqdm(pool.map(_worker_episode, seeds, chunksize=16 if max_steps else 4), total=len(seeds),
                            unit="episode", desc=f"{what} ({method})", disable=not progress, mininterval=5))
    return _assemble(results, env_id, method, settings, max_steps)


def collect_openings(env_id: str, method: str = "planner", count: int = 10_000, workers: int = 2,
                     progress: bool = True, options: tuple = ()) -> Demonstrations:
    """The first step of ``method`` from ``count`` reset states (seeds ``OPENING_SEED_BASE + i``):
    the dataset of :func:`collect_demonstrations` with every episode cut after one step."""
    if not 1 <= count <= MAX_OPENINGS:
        raise ValueError(f"openings must number 1..{MAX_OPENINGS}, got {count}")
    return collect_demonstrations(env_id, method, count, OPENING_SEED_BASE, workers, progress, options, max_steps=1)


def _assemble(results: list[dict[str, Any]], env_id: str, method: str,
              options: dict[str, Any] | None = None, max_steps: int | None = None) -> Demonstrations:
    from vltsafe_bench.eval.records import software_versions

    arrays = {key: np.concatenate([r[key] for r in results]) for key in ("tokens", "token_mask", *_STEP_ARRAYS)}
    arrays["actions"] = arrays["actions"].astype(np.float32)
    for key in ("l_x", "g_x"):
        arrays[key] = arrays[key].astype(np.float32)
    seeds = np.array([r["seed"] for r in results], dtype=np.int64)
    meta = {
        "format": FORMAT, "format_version": FORMAT_VERSION, "env_id": env_id, "layout": observation_layout(),
        "demonstrator": method, "demonstrator_options": dict(options or {}),
        "seeds": {"first": int(seeds.min()), "count": len(seeds)}, "max_steps": max_steps,
        "outcomes": [r["outcome"] for r in results], "package_version": software_versions()["package"],
    }
    return Demonstrations(**arrays, lengths=np.array([len(r["actions"]) for r in results], dtype=np.int64),
                          seeds=seeds, meta=meta)


# --- files ---------------------------------------------------------------------------------


def save_demonstrations(demos: Demonstrations, directory: str | os.PathLike) -> Path:
    """Write the dataset into ``directory`` (created; an existing dataset there is an error).

    The npz file is written first and the json (which holds its hash) last, each atomically, so a
    folder with a ``dataset.json`` always holds a complete dataset.
    """
    from vltsafe_bench.files import write_bytes_atomic, write_json_atomic

    out = Path(directory)
    if (out / META_FILE).exists():
        raise FileExistsError(f"{out} already holds a demonstration dataset")
    buffer = io.BytesIO()
    arrays = {f.name: getattr(demos, f.name) for f in dataclasses.fields(demos) if f.name != "meta"}
    np.savez_compressed(buffer, **arrays)
    payload = buffer.getvalue()
    write_bytes_atomic(out / EPISODES_FILE, payload)
    meta = dict(demos.meta, episodes_sha256=hashlib.sha256(payload).hexdigest())
    write_json_atomic(out / META_FILE, meta)
    demos.meta = meta
    return out


def read_metadata(directory: str | os.PathLike) -> dict[str, Any]:
    path = Path(directory) / META_FILE
    if not Path(directory).is_dir():
        raise FileNotFoundError(f"demonstrations folder {directory} does not exist")
    if not path.is_file():
        raise DemonstrationError(f"{directory} is not a demonstration dataset: it has no {META_FILE}")
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except ValueError as error:
        raise DemonstrationError(f"{path} is not valid JSON: {error}") from None


def check_metadata(meta: dict[str, Any], env_id: str, where: str, demonstrator: str | None = None,
                   options: tuple = ()) -> None:
    """Refuse a dataset of another format, env (id or version) or observation layout, or (when
    ``demonstrator`` is given) one recorded by another demonstrator or with other options."""
    if meta.get("format") != FORMAT or meta.get("format_version") != FORMAT_VERSION:
        raise DemonstrationError(f"{where}: format {meta.get('format')!r} version {meta.get('format_version')!r}; "
                                 f"expected {FORMAT!r} version {FORMAT_VERSION}")
    if meta.get("env_id") != env_id:
        raise DemonstrationError(f"{where} was recorded on {meta.get('env_id')!r}, but this run trains on "
                                 f"{env_id!r} (another env id or version); record demonstrations on {env_id!r}")
    if meta.get("layout") != observation_layout():
        raise DemonstrationError(f"{where} has the token layout {meta.get('layout')!r}, which differs from "
                                 f"this package's {observation_layout()!r}")
    if demonstrator is not None:
        recorded = (meta.get("demonstrator"), meta.get("demonstrator_options", {}))
        if recorded != (demonstrator, dict(options)):
            raise DemonstrationError(f"{where} was recorded by demonstrator {recorded[0]!r} with options "
                                     f"{recorded[1]!r}, but this run's is {demonstrator!r} with {dict(options)!r}")


def load_demonstrations(directory: str | os.PathLike, env_id: str) -> Demonstrations:
    """The dataset in ``directory``, checked against ``env_id`` and this package's token layout
    (:class:`DemonstrationError` names what differs) and against its recorded hash."""
    meta = read_metadata(directory)
    check_metadata(meta, env_id, str(directory))
    payload = (Path(directory) / EPISODES_FILE).read_bytes()
    if hashlib.sha256(payload).hexdigest() != meta.get("episodes_sha256"):
        raise DemonstrationError(f"{directory}/{EPISODES_FILE} does not match the hash in its {META_FILE}")
    with np.load(io.BytesIO(payload), allow_pickle=False) as data:
        arrays = {key: data[key] for key in data.files}
    return Demonstrations(**arrays, meta=meta)


def success_rate(demos: Demonstrations) -> float:
    return float(np.mean([o == "success" for o in demos.outcomes]))

