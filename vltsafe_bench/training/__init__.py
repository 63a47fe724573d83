"""Training: reach-avoid DDPG runs from named presets (``vltsafe-bench train``).

- :mod:`~vltsafe_bench.training.config`: :class:`TrainConfig` (the paper's recipe as defaults),
  :data:`DEMO_SEEDED` and the learning-rate schedule;
- :mod:`~vltsafe_bench.training.presets`: the methods' named presets (package code);
- :mod:`~vltsafe_bench.training.checkpoints`: a run folder's state, each part written as one unit;
- :mod:`~vltsafe_bench.training.callbacks`: periodic checks, pre-training, checkpoints, progress;
- :mod:`~vltsafe_bench.training.run`: one run (:func:`train`) and the sweep entry (:func:`train_run`);
- :mod:`~vltsafe_bench.training.cli`: the ``vltsafe-bench train`` command.
"""
from vltsafe_bench.training.config import DEMO_SEEDED, EVAL_SEED_BASE, METHODS, CosineSchedule, TrainConfig
from vltsafe_bench.training.presets import get_preset, load_presets
from vltsafe_bench.training.run import train, train_run

__all__ = ["TrainConfig", "DEMO_SEEDED", "CosineSchedule", "EVAL_SEED_BASE", "METHODS", "load_presets", "get_preset",
           "train", "train_run"]
