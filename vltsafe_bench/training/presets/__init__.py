"""The named presets of the trainable methods, one module per method (package code, so an
installed wheel trains without a checkout).

- :mod:`~vltsafe_bench.training.presets.vltsafe`: VLTSafe, the masked transformer;
- :mod:`~vltsafe_bench.training.presets.nomask`: VLTSafe-NoMask, the same with full attention;
- :mod:`~vltsafe_bench.training.presets.mlp`: the MLP.

Each holds ``PRESETS: dict[str, TrainConfig]`` (``paper``, ``cpu``, ``smoke``); its docstring
says what each preset is for and why it differs from the paper's recipe (the defaults of
:class:`~vltsafe_bench.training.config.TrainConfig`).
``baselines/<method>.py`` in the repository are runnable entry points over these.
"""
from __future__ import annotations

import dataclasses
import importlib
from typing import Any

from vltsafe_bench.training.config import METHODS, TrainConfig

__all__ = ["load_presets", "get_preset"]


def load_presets(method: str) -> dict[str, TrainConfig]:
    """The ``PRESETS`` of the trainable method ``method`` (a copy: changing it changes nothing)."""
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}; choose one of {list(METHODS)}")
    module = importlib.import_module(f"{__name__}.{method}")
    return dict(module.PRESETS)


def get_preset(method: str, name: str, **overrides: Any) -> TrainConfig:
    """Preset ``name`` of ``method`` with some fields replaced (e.g. ``seed=3``)."""
    presets = load_presets(method)
    if name not in presets:
        raise ValueError(f"unknown preset {name!r} for method {method!r}; choose one of {sorted(presets)}")
    return dataclasses.replace(presets[name], **overrides)
