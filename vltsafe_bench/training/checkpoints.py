"""A run folder's persistent state, each part written as one unit.

- ``checkpoint/``: everything ``--resume`` needs (model with optimizers, replay buffer,
  ``state.json`` with the counters), replaced as one folder (:func:`save_checkpoint`);
- ``config.json``: the resolved config, recorded when the run starts (:func:`check_same_config`);
- ``train.json``: the record of a finished (or stopped) run (:data:`TRAIN_FILE`);
- ``model.zip`` and ``best.zip``: SB3 saves, written atomically (:func:`save_model`).
"""
from __future__ import annotations

import dataclasses
import json
import pickle
from pathlib import Path
from typing import TYPE_CHECKING

from vltsafe_bench.files import SWAP_SUFFIXES, replace_folder, write_atomic, write_json_atomic

if TYPE_CHECKING:
    import gymnasium as gym

    from vltsafe_bench.training.config import TrainConfig

__all__ = ["CHECKPOINT_DIR", "TRAIN_FILE", "CONFIG_FILE", "save_model", "save_checkpoint", "complete_checkpoint",
           "load_checkpoint", "check_same_config", "with_neutral_options", "steps_recorded"]

CHECKPOINT_DIR = "checkpoint"
TRAIN_FILE = "train.json"
CONFIG_FILE = "config.json"


def save_model(model, path: Path) -> None:
    write_atomic(path, lambda f: model.save(f))


def save_checkpoint(model, directory: Path, wall_seconds: float = 0.0, pretraining: dict | None = None) -> None:
    """Write everything ``--resume`` needs as one unit (:func:`~vltsafe_bench.files.replace_folder`):
    model, replay buffer and ``state.json`` (last) go into ``<directory>.new``, which then replaces
    ``directory``; the previous checkpoint is kept as ``<directory>.old`` until the new one is in
    place. A kill at any moment leaves a complete checkpoint, which :func:`complete_checkpoint` finds.
    ``pretraining`` records how far the pre-training stages got (``DemonstrationCallback``)."""
    def fill(path: Path) -> None:
        save_model(model, path / "model.zip")
        write_atomic(path / "replay_buffer.pkl", lambda f: model.save_replay_buffer(f))
        write_json_atomic(path / "state.json", {"num_timesteps": int(model.num_timesteps),
                                                "n_updates": int(model._n_updates),
                                                "buffer_transitions": int(model.replay_buffer.size()),
                                                "wall_seconds": float(wall_seconds),
                                                **({} if pretraining is None else {"pretraining": pretraining})})

    replace_folder(directory, fill)


def complete_checkpoint(directory: Path) -> Path | None:
    """The newest complete checkpoint folder among ``directory`` and its swap siblings."""
    new, old = (directory.with_name(directory.name + suffix) for suffix in SWAP_SUFFIXES)
    for candidate in (directory, new, old):  # new is complete only if the swap was interrupted
        if (candidate / "state.json").is_file():
            return candidate
    return None


def load_checkpoint(directory: Path, env: gym.Env, config: TrainConfig, tensorboard_log: str | None):
    """The model of the newest complete checkpoint (with its replay buffer) and its state, or
    ``(None, {})`` if there is none."""
    from vltsafe_bench.algos import ReachAvoidDDPG

    found = complete_checkpoint(directory)
    if found is None:
        return None, {}
    state = json.loads((found / "state.json").read_text())
    model = ReachAvoidDDPG.load(found / "model.zip", env=env, device=config.device,
                                tensorboard_log=tensorboard_log)
    try:
        model.load_replay_buffer(found / "replay_buffer.pkl")
    except (EOFError, OSError, ValueError, TypeError, AttributeError, ImportError, pickle.UnpicklingError) as error:
        raise RuntimeError(f"the replay buffer of checkpoint {found} cannot be read ({type(error).__name__}: "
                           f"{error}); the checkpoint is damaged: remove {found} to resume from an "
                           f"earlier one, or start the run afresh") from None
    if (model.num_timesteps, model.replay_buffer.size()) != (state["num_timesteps"], state["buffer_transitions"]):
        raise RuntimeError(f"checkpoint in {found} is inconsistent: {state} vs model at "
                           f"{model.num_timesteps} steps with {model.replay_buffer.size()} transitions")
    # a fresh, reproducible stream of randomness for the continuation
    model.set_random_seed(config.seed + model.num_timesteps)
    return model, state


def check_same_config(out: Path, config: TrainConfig) -> None:
    """Record the run's config in ``out/config.json`` on its first start; on a resume, refuse a
    config that differs from the recorded one (a changed preset must not silently alter a run)."""
    wanted = json.loads(json.dumps(dataclasses.asdict(config)))
    path = out / CONFIG_FILE
    if path.is_file():
        recorded = with_neutral_options(json.loads(path.read_text()))
        changed = sorted(k for k in set(recorded) | set(wanted) if recorded.get(k) != wanted.get(k))
        if changed:
            details = "; ".join(f"{k}: run {recorded.get(k)!r}, now {wanted.get(k)!r}" for k in changed)
            raise ValueError(f"{out} was started with another config ({details}); resume it with the "
                             f"same preset and overrides, or choose another --out")
        return
    out.mkdir(parents=True, exist_ok=True)
    write_json_atomic(path, wanted)


def with_neutral_options(recorded: dict) -> dict:
    """``recorded`` with the options added since it was written
    (:data:`~vltsafe_bench.eval.policies.NEUTRAL_OPTIONS`) at their neutral values: a run started
    before an option existed resumes under the code that has it, and keeps its recipe."""
    import copy

    from vltsafe_bench.eval.policies import neutral_option_slots

    filled = copy.deepcopy(recorded)
    for parent, option, neutral in neutral_option_slots(filled):
        parent.setdefault(option, neutral)
    return filled


def steps_recorded(out: Path) -> int:
    """Env steps of the run that ``out/train.json`` describes (0 without one)."""
    try:
        return int(json.loads((out / TRAIN_FILE).read_text())["num_timesteps"])
    except (OSError, ValueError, KeyError, TypeError):
        return 0
