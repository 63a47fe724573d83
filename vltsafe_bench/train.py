"""Compatibility module: the training code lives in :mod:`vltsafe_bench.training`.

``from vltsafe_bench.train import TrainConfig, get_preset, train, train_run, main`` and the other
names below keep working; new code imports from :mod:`vltsafe_bench.training` (or its modules).
"""
import sys

from vltsafe_bench.training.callbacks import (
    METRIC_NAMES,
    SATURATED_SHARE,
    CheckpointCallback,
    DemonstrationCallback,
    OutcomeEvalCallback,
    ProgressBarCallback,
    RunClock,
    StopAtCallback,
    ThreadsCallback,
    actor_snapshot,
    progress_line,
    saturation_report,
    saturation_warning,
)
from vltsafe_bench.training.checkpoints import (
    CHECKPOINT_DIR,
    CONFIG_FILE,
    TRAIN_FILE,
    complete_checkpoint,
    load_checkpoint,
    save_checkpoint,
    save_model,
)
from vltsafe_bench.training.cli import main
from vltsafe_bench.training.config import (
    DEMO_SEEDED,
    EVAL_SEED_BASE,
    METHODS,
    POLICIES,
    CosineSchedule,
    TrainConfig,
)
from vltsafe_bench.training.presets import get_preset, load_presets
from vltsafe_bench.training.run import (
    DEMONSTRATIONS_DIR,
    demonstration_buffer,
    make_env,
    make_model,
    run_demonstrations,
    train,
    train_run,
)

__all__ = [
    "METHODS", "POLICIES", "EVAL_SEED_BASE", "CHECKPOINT_DIR", "TRAIN_FILE", "CONFIG_FILE", "DEMONSTRATIONS_DIR",
    "TrainConfig", "DEMO_SEEDED", "CosineSchedule", "load_presets", "get_preset",
    "make_env", "make_model", "train", "train_run", "run_demonstrations", "demonstration_buffer", "main",
    "save_model", "save_checkpoint", "complete_checkpoint", "load_checkpoint",
    "METRIC_NAMES", "SATURATED_SHARE", "RunClock", "actor_snapshot", "saturation_report", "saturation_warning",
    "progress_line", "OutcomeEvalCallback", "DemonstrationCallback", "CheckpointCallback", "StopAtCallback",
    "ThreadsCallback", "ProgressBarCallback",
]

if __name__ == "__main__":
    sys.exit(main())
