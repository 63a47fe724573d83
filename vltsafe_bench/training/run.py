"""One training run: ReachAvoidDDPG on one config, into one run folder.

A run writes into its output folder:

- ``tb/``: TensorBoard logs (SB3's ``train/``, ``rollout/`` and the callbacks' ``eval/`` keys);
- ``evaluations.json``: every periodic evaluation (SafeSucc / StackFail / ObjFail and the rest,
  from ``info["outcome"]``, on fixed training-range reset seeds, never the published bank);
- ``checkpoint/``: the latest consistent state (model with optimizers, replay buffer, counters),
  written at the start of a rollout so that no collected step or gradient update is lost;
  ``--resume`` continues from it;
- ``config.json``: the resolved config, written when the run starts; ``--resume`` refuses a
  different one;
- ``demonstrations/``: the collected demonstrations, for configs that learn from them;
- ``relabelling.json``: the relabelling rounds' results, for configs that have them;
- ``best.zip`` (highest SafeSucc so far), ``model.zip`` (final) and ``train.json`` (resolved
  config, versions, CPU model, timings) at the end. Every file is written atomically
  (:mod:`vltsafe_bench.files`), the checkpoint folder as one unit.
"""
from __future__ import annotations

import dataclasses
import os
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np

from vltsafe_bench.demonstrations import check_metadata, read_metadata, success_rate
from vltsafe_bench.eval.periodic import PeriodicChecker
from vltsafe_bench.eval.records import cpu_model, software_versions
from vltsafe_bench.files import write_json_atomic
from vltsafe_bench.training.callbacks import (
    CheckpointCallback,
    DemonstrationCallback,
    OutcomeEvalCallback,
    ProgressBarCallback,
    RunClock,
    StopAtCallback,
    ThreadsCallback,
)
from vltsafe_bench.training.checkpoints import (
    CHECKPOINT_DIR,
    TRAIN_FILE,
    check_same_config,
    complete_checkpoint,
    load_checkpoint,
    save_checkpoint,
    save_model,
    steps_recorded,
)
from vltsafe_bench.training.config import EVAL_SEED_BASE, CosineSchedule, TrainConfig
from vltsafe_bench.training.dataset_cache import (
    COPIED_FROM,
    cache_entry,
    copy_from_cache,
    dataset_key,
    source_fingerprint,
    store_in_cache,
)
from vltsafe_bench.training.presets import get_preset

if TYPE_CHECKING:
    from stable_baselines3.common.callbacks import BaseCallback

__all__ = ["DEMONSTRATIONS_DIR", "make_env", "make_model", "train", "train_run", "run_demonstrations",
           "demonstration_buffer"]

DEMONSTRATIONS_DIR = "demonstrations"
OPENINGS_DIR = "openings"
COLLECTION_SECONDS = "collection_seconds"  # a run-folder dataset's metadata: its collection time


def make_env(config: TrainConfig) -> gym.Env:
    return gym.make(config.resolved_env_id())


def make_model(config: TrainConfig, env: gym.Env, tensorboard_log: str | None = None):
    import torch
    from stable_baselines3.common.noise import NormalActionNoise
    from stable_baselines3.common.preprocessing import get_action_dim

    from vltsafe_bench.algos import ReachAvoidDDPG

    policy_kwargs: dict[str, Any] = dict(
        optimizer_class=torch.optim.AdamW,
        optimizer_kwargs=dict(eps=config.adam_eps, weight_decay=config.weight_decay, foreach=True),
    )
    if config.policy == "MlpPolicy":
        policy_kwargs["net_arch"] = list(config.mlp_hidden)
    else:
        policy_kwargs["transformer"] = config.transformer
    n_actions = get_action_dim(env.action_space)
    lr = (config.learning_rate if config.min_learning_rate is None
          else CosineSchedule(config.learning_rate, config.min_learning_rate))
    from vltsafe_bench import policies

    return ReachAvoidDDPG(
        getattr(policies, config.policy), env,
        learning_rate=lr,
        buffer_size=config.buffer_size,
        learning_starts=config.update_after,
        start_steps=config.start_steps,
        batch_size=config.batch_size,
        tau=1.0 - config.polyak,
        gamma=config.gamma,
        train_freq=(config.update_every, "step"),
        gradient_steps=config.updates_per_round,
        action_noise=NormalActionNoise(np.zeros(n_actions), config.action_noise * np.ones(n_actions)),
        margin_scale=config.margin_scale,
        q_loss_scale=config.q_loss_scale,
        demo_share=config.demo_share,
        bc_weight=config.bc_weight,
        use_q_filter=config.q_filter,
        preactivation_penalty=config.preactivation_penalty,
        mode_choice_weight=config.mode_choice_weight,
        near_constraint_weight=config.near_constraint_weight,
        near_constraint_margin=config.near_constraint_margin,
        max_grad_norm=config.max_grad_norm,
        policy_kwargs=policy_kwargs,
        tensorboard_log=tensorboard_log,
        seed=config.seed,
        device=config.device,
    )


def train(config: TrainConfig, out_dir: str | os.PathLike, resume: bool = False, method: str | None = None,
          preset_name: str | None = None, progress_bar: bool = True, extra_callbacks: list | None = None,
          stop_at: int | None = None, dataset_cache: str | os.PathLike | None = None) -> Path:
    """Train one run into ``out_dir``; returns the path of the final ``model.zip``.

    With ``resume`` a finished run is returned as is and an unfinished one continues from its
    checkpoint (starting afresh if it has none). Without it, an existing run folder is an error.

    ``stop_at`` ends the run after that many env steps although it was planned for
    ``config.total_steps``: the learning-rate schedule keeps spanning the planned total, and
    ``train.json`` records both numbers, so a shortened run is never mistaken for a full one.
    It can be resumed later (without ``stop_at``) to the planned total.

    ``dataset_cache``: a folder of datasets shared between runs
    (:mod:`vltsafe_bench.training.dataset_cache`); the run copies its demonstrations and openings
    from there when an earlier run collected them, and stores there what it collects.
    """
    import torch
    from stable_baselines3.common.callbacks import CallbackList

    from vltsafe_bench.eval.seeds import assert_not_training_seed

    out = Path(out_dir)
    final = out / "model.zip"
    if stop_at is not None and not 0 < stop_at <= config.total_steps:
        raise ValueError(f"stop_at must lie in 1..total_steps ({config.total_steps}), got {stop_at}")
    goal = config.total_steps if stop_at is None else stop_at
    if resume and final.is_file() and steps_recorded(out) >= goal:
        return final
    if not resume and complete_checkpoint(out / CHECKPOINT_DIR) is not None:
        raise FileExistsError(f"{out} already holds a run; pass --resume to continue it or choose another --out")
    assert_not_training_seed(config.seed)
    if dataset_cache is not None and Path(dataset_cache).exists() and not Path(dataset_cache).is_dir():
        raise NotADirectoryError(f"dataset cache {dataset_cache} is a file, not a folder")
    if config.demonstrations is not None:  # checked before anything of the run is written
        check_metadata(read_metadata(config.demonstrations), config.resolved_env_id(), config.demonstrations,
                       config.demo_method, config.demo_options)
    check_same_config(out, config)
    n_threads = config.n_threads or torch.get_num_threads()

    env = make_env(config)
    tb = str(out / "tb")
    model, state = load_checkpoint(out / CHECKPOINT_DIR, env, config, tb) if resume else (None, {})
    clock = RunClock(state.get("wall_seconds", 0.0)) if model is not None else None
    resumed_from = None if model is None else int(model.num_timesteps)
    if model is None:
        model = make_model(config, env, tensorboard_log=tb)
        model.set_random_seed(config.seed)
    demo_record = None
    if config.uses_demonstrations:
        demos = run_demonstrations(config, out, dataset_cache)
        openings = run_openings(config, out, dataset_cache)
        model.set_demonstrations(demonstration_buffer(demos, env, model.device, openings,
                                                      drop_unplanned=config.labels_abstain,
                                                      horizon=config.transformer.actor_horizon))
        demo_record = {"path": str(demos_path(config, out)), "episodes": len(demos.lengths),
                       "success_rate": success_rate(demos), "sha256": demos.meta["episodes_sha256"],
                       COPIED_FROM: demos.meta.get(COPIED_FROM),
                       "openings": None if openings is None else {
                           "path": str(out / OPENINGS_DIR), "states": len(openings.lengths),
                           "sha256": openings.meta["episodes_sha256"], COPIED_FROM: openings.meta.get(COPIED_FROM)}}
    if clock is None:  # a run's time counts the collection of its datasets, whoever collected them
        clock = RunClock(earlier_collection_seconds(config, out))
    if config.expert_relabel:
        from vltsafe_bench.demonstrations import make_demonstrator

        model.set_expert(make_demonstrator(config.demo_method, config.labeller_options()))
    checker = PeriodicChecker(config.resolved_env_id(), config.eval_episodes, EVAL_SEED_BASE, config.eval_workers)
    callbacks: list[BaseCallback | None] = [ThreadsCallback(n_threads) if model.device.type == "cpu" else None,
                 DemonstrationCallback(config, out / CHECKPOINT_DIR, clock, state, model.expert)
                 if config.uses_demonstrations else None,
                 CheckpointCallback(out, config.checkpoint_every, clock),
                 OutcomeEvalCallback(checker, config.eval_every, out, clock, at_start=config.uses_demonstrations)
                 if config.eval_every else None]
    if progress_bar:
        callbacks.append(ProgressBarCallback(goal))
    if stop_at is not None:
        callbacks.append(StopAtCallback(stop_at))
    active = [c for c in callbacks if c is not None] + (extra_callbacks or [])
    start, steps_before = time.perf_counter(), int(model.num_timesteps)
    try:
        if model.num_timesteps < goal:
            # learn() always gets the planned total, so that the schedule does not depend on stop_at
            model.learn(total_timesteps=config.total_steps - model.num_timesteps, callback=CallbackList(active),
                        reset_num_timesteps=resumed_from is None, tb_log_name="run")
    finally:
        checker.close()
    seconds = time.perf_counter() - start
    save_checkpoint(model, out / CHECKPOINT_DIR, clock.seconds())
    save_model(model, final)
    record = {
        "method": method, "preset": preset_name, "config": dataclasses.asdict(config),
        "env_id": config.resolved_env_id(), "num_timesteps": int(model.num_timesteps),
        "planned_steps": config.total_steps, "stopped_at": stop_at,
        "final_learning_rate": float(model.lr_schedule(model._current_progress_remaining)),
        "n_updates": int(model._n_updates), "resumed_from": resumed_from, "device": str(model.device),
        "torch_threads": n_threads, "seconds_this_session": seconds, "wall_seconds": clock.seconds(),
        "steps_per_second_this_session": (model.num_timesteps - steps_before) / max(seconds, 1e-9),
        "demonstrations": demo_record,
        "versions": software_versions(), "cpu": cpu_model(), "checkpoint": str(final),
    }
    write_json_atomic(out / TRAIN_FILE, record)
    env.close()
    return final


def demos_path(config: TrainConfig, out: Path) -> Path:
    return Path(config.demonstrations) if config.demonstrations is not None else out / DEMONSTRATIONS_DIR


def collected_dataset(path: Path, env_id: str, collect=None, describe=str, cached: Path | None = None):
    """The dataset in ``path``, checked against ``env_id``. A folder without one is first filled
    (when ``collect`` is given): copied from the cache entry ``cached`` if that exists, else by
    ``collect()``, its collection time recorded in its metadata and a copy stored as ``cached``;
    ``describe(dataset)`` names what was collected or copied on stderr."""
    from vltsafe_bench.demonstrations import META_FILE, load_demonstrations, save_demonstrations

    if collect is not None and not (path / META_FILE).is_file():
        if cached is not None and copy_from_cache(cached, path):
            copied = load_demonstrations(path, env_id)  # loaded (and its hash checked) once
            print(f"copied {describe(copied)} from {cached} into {path}", file=sys.stderr, flush=True)
            return copied
        else:
            start = time.perf_counter()
            dataset = collect()
            dataset.meta[COLLECTION_SECONDS] = seconds = round(time.perf_counter() - start, 1)
            save_demonstrations(dataset, path)
            print(f"collected {describe(dataset)} in {seconds:.0f} s into {path}",
                  file=sys.stderr, flush=True)
            if cached is not None:
                store_in_cache(path, cached)
    return load_demonstrations(path, env_id)


def dataset_entry(cache: str | os.PathLike | None, kind: str, config: TrainConfig, count: int) -> Path | None:
    """The cache entry of the run's ``kind`` dataset (``demonstrations`` or ``openings``), or None
    without a cache."""
    if cache is None:
        return None
    key = dataset_key(kind, config.resolved_env_id(), config.demo_method, config.demo_options, count,
                      source_fingerprint())
    return cache_entry(cache, kind, config.resolved_env_id(), key)


def earlier_collection_seconds(config: TrainConfig, out: Path) -> float:
    """Seconds spent collecting the datasets in the run folder (by this run, by an interrupted
    session of it, or by the run whose cache entry it copied), as their metadata records (0 for a
    dataset given by path, or one recorded before the time was kept)."""
    from vltsafe_bench.demonstrations import META_FILE

    if not config.uses_demonstrations:
        return 0.0
    folders = [out / OPENINGS_DIR] + ([out / DEMONSTRATIONS_DIR] if config.demonstrations is None else [])
    return sum(float(read_metadata(folder).get(COLLECTION_SECONDS, 0.0)) for folder in folders
               if (folder / META_FILE).is_file())


def run_demonstrations(config: TrainConfig, out: Path, cache: str | os.PathLike | None = None):
    """The run's demonstrations: the given dataset, the one collected earlier into the run folder,
    a copy of the one in ``cache``, or a new collection of ``config.demo_episodes`` episodes of
    ``config.demo_method``."""
    from vltsafe_bench.demonstrations import collect_demonstrations

    def collect():
        return collect_demonstrations(config.resolved_env_id(), config.demo_method, config.demo_episodes,
                                      workers=config.eval_workers, progress=sys.stderr.isatty(),
                                      options=config.demo_options)

    return collected_dataset(demos_path(config, out), config.resolved_env_id(),
                             collect if config.demonstrations is None else None,
                             lambda demos: f"{len(demos.lengths)} {config.demo_method} episodes "
                                           f"({100 * success_rate(demos):.0f}% successful)",
                             dataset_entry(cache, DEMONSTRATIONS_DIR, config, config.demo_episodes))


def run_openings(config: TrainConfig, out: Path, cache: str | os.PathLike | None = None):
    """The run's openings (``config.opening_states`` first steps of the demonstrator), collected
    (or copied from ``cache``) into ``<out>/openings/`` once and loaded from there on a resume;
    None if it takes none."""
    from vltsafe_bench.demonstrations import DemonstrationError, collect_openings

    if not config.opening_states:
        return None
    path = out / OPENINGS_DIR

    def collect():
        return collect_openings(config.resolved_env_id(), config.demo_method, config.opening_states,
                                workers=config.eval_workers, progress=sys.stderr.isatty(),
                                options=config.demo_options)

    openings = collected_dataset(path, config.resolved_env_id(), collect,
                                 lambda found: f"{len(found.lengths)} {config.demo_method} openings",
                                 dataset_entry(cache, OPENINGS_DIR, config, config.opening_states))
    check_metadata(openings.meta, config.resolved_env_id(), str(path), config.demo_method, config.demo_options)
    found = (openings.meta.get("max_steps"), len(openings.lengths))
    if found != (1, config.opening_states):
        raise DemonstrationError(f"{path} holds {found[1]} episodes cut after {found[0]} steps, but this run "
                                 f"takes {config.opening_states} openings of one step; move it away to collect anew")
    return openings


def demonstration_buffer(demos, env: gym.Env, device="cpu", openings=None, drop_unplanned: bool = False,
                         horizon: int = 1):
    """A replay buffer of the successful demonstration episodes' transitions, and of the
    openings' first steps that did not end their episode; ``drop_unplanned`` leaves out the
    openings where the planner found no pull-out and stayed put. With ``horizon`` > 1 (an actor
    with action chunks) each row also carries the demonstrator's actions of the next
    ``horizon - 1`` steps of its episode (none for an opening: its episode was cut after it)."""
    from vltsafe_bench.algos.buffer import ReachAvoidReplayBuffer, later_labels
    from vltsafe_bench.demonstrations import CUT

    rows = demos.transitions(("success",))
    if horizon > 1:
        lengths = [length for length, outcome in zip(demos.lengths, demos.outcomes) if outcome == "success"]
        rows["later_actions"] = later_labels(rows["actions"], lengths, horizon - 1)
    if openings is not None:
        opening_rows = openings.transitions((CUT,))
        if drop_unplanned:
            opening_rows = select_rows(opening_rows, ~stayed_put(opening_rows["actions"]))
        if horizon > 1:
            opening_rows["later_actions"] = later_labels(opening_rows["actions"], [1] * len(opening_rows["actions"]),
                                                         horizon - 1)
        rows = join_rows(rows, opening_rows)
    return ReachAvoidReplayBuffer.from_transitions(env.observation_space, env.action_space, device=device, **rows)


def stayed_put(actions: np.ndarray) -> np.ndarray:
    """``(N,)`` True where an opening's action is the planner's stay-put under the top box
    (no pull-out frees the box)."""
    from vltsafe_bench.planner import NO_PULL_ACTION

    return (np.asarray(actions) == np.asarray(NO_PULL_ACTION, dtype=np.float32)).all(axis=1)


def select_rows(rows: dict[str, Any], keep: np.ndarray) -> dict[str, Any]:
    """The rows of a :meth:`Demonstrations.transitions` result where ``keep`` is True."""
    return {key: select_rows(value, keep) if isinstance(value, dict) else value[keep] for key, value in rows.items()}


def join_rows(first: dict[str, Any], second: dict[str, Any]) -> dict[str, Any]:
    """The rows of two :meth:`Demonstrations.transitions` results, ``first``'s first."""
    return {key: join_rows(value, second[key]) if isinstance(value, dict) else np.concatenate([value, second[key]])
            for key, value in first.items()}


def train_run(method: str, domain: str, n_objects: int, seed: int, preset: str, out_dir: str,
              resume: bool = True, dataset_cache: str | None = None) -> tuple[str, dict[str, Any]]:
    """Entry for ``vltsafe_bench.runs.sweep``: (checkpoint path, resolved config). The checkpoint
    is the run's ``best.zip`` (the benchmark's rule for the policy a run stands for: the best
    periodic check), or ``model.zip`` for a run that made no check. ``dataset_cache`` as in
    :func:`train`."""
    config = get_preset(method, preset, domain=domain, n_objects=n_objects, seed=seed)
    final = train(config, out_dir, resume=resume, method=method, preset_name=preset, progress_bar=False,
                  dataset_cache=dataset_cache)
    best = final.parent / "best.zip"
    return str(best if best.is_file() else final), {"method": method, "preset": preset, **dataclasses.asdict(config)}
