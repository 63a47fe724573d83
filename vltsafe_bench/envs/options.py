"""Checks of what callers hand the pull-from-stack env: constructor arguments, reset seeds and
options, actions. Each returns the value in the form the env uses, or raises a ``ValueError``
that names the argument and what it accepts (the env's docstring lists them).
"""
from __future__ import annotations

import dataclasses
from collections.abc import Mapping

import numpy as np

from vltsafe_bench.core import features as F
from vltsafe_bench.sim.objects import object_kind
from vltsafe_bench.sim.scene import SceneOptions

RESET_OPTION_KEYS = ("constraint_types", "observed_constraint_types", "target", "objects")
OBS_MODES = ("tokens", "state", "rgb")


def check_choice(name: str, value, choices) -> None:
    if value not in choices:
        raise ValueError(f"unknown {name} {value!r}; valid choices: {', '.join(map(str, choices))}")


def _is_list(value) -> bool:
    """A list, tuple or 1-D array, not a string: what a per-object option may be."""
    return (isinstance(value, (list, tuple)) or (isinstance(value, np.ndarray) and value.ndim == 1))


def checked_n_objects(n_objects) -> int:
    if isinstance(n_objects, bool) or not isinstance(n_objects, (int, np.integer)) \
            or not F.MIN_OBJECTS <= n_objects <= F.MAX_OBJECTS:
        raise ValueError(f"n_objects must be an integer in {F.MIN_OBJECTS}..{F.MAX_OBJECTS}, "
                         f"got {n_objects!r}")
    return int(n_objects)


def checked_positive_int(name: str, value) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ValueError(f"{name} must be a positive integer, got {value!r}")
    return int(value)


def checked_physics(values) -> SceneOptions:
    """The ``physics`` argument as ``SceneOptions``: one already, a dict of its fields, or None."""
    if isinstance(values, SceneOptions):
        return values
    if values is None:
        return SceneOptions()
    valid = [f.name for f in dataclasses.fields(SceneOptions)]
    if not isinstance(values, Mapping):
        raise ValueError(f"physics must be a SceneOptions, a dict of options or None, got {values!r}; "
                         f"valid options: {', '.join(valid)}")
    unknown = sorted(set(values) - set(valid))
    if unknown:
        raise ValueError(f"unknown physics option(s) {unknown}; valid options: {', '.join(valid)}")
    return SceneOptions(**values)


def checked_seed(seed) -> int | None:
    """A reset seed as gymnasium takes it: None or a Python int >= 0 (numpy integers too)."""
    if seed is None:
        return None
    if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool) and seed >= 0:
        return int(seed)
    raise ValueError(f"seed must be an integer >= 0 or None, got {seed!r}")


def checked_reset_options(options, n_objects: int) -> dict:
    """A copy of the reset options, after checking what does not depend on the episode's draw
    (the per-object types are checked against the drawn names by :func:`types_from_option`)."""
    options = dict(options or {})
    unknown = sorted(set(options) - set(RESET_OPTION_KEYS))
    if unknown:
        raise ValueError(f"unknown reset option(s) {unknown}; valid options: {', '.join(RESET_OPTION_KEYS)}")
    if "target" in options:
        check_choice("target", options["target"], F.TARGETS)
    if "objects" in options:
        if not _is_list(options["objects"]):
            raise ValueError(f"reset option objects must be a list of object names in slot order, "
                             f"got {options['objects']!r}")
        objects = list(options["objects"])
        if len(objects) != n_objects:
            raise ValueError(f"objects has {len(objects)} entries but n_objects={n_objects}")
        for name in objects:
            object_kind(name)
    return options


def types_from_option(name: str, value, object_names: tuple[str, ...]) -> tuple[str, ...]:
    """Constraint types from a reset option: dict name→type or list in slot order."""
    if not (isinstance(value, Mapping) or _is_list(value)):
        raise ValueError(f"reset option {name} must be a dict object name → constraint type or a "
                         f"list of constraint types in slot order, got {value!r}")
    if isinstance(value, Mapping):
        unknown = sorted(set(value) - set(object_names))
        missing = [n for n in object_names if n not in value]
        if unknown or missing:
            raise ValueError(f"{name} must give a type for exactly the episode's objects "
                             f"{list(object_names)}; unknown: {unknown}, missing: {missing}")
        types = tuple(value[n] for n in object_names)
    else:
        types = tuple(value)
        if len(types) != len(object_names):
            raise ValueError(f"{name} has {len(types)} entries but the episode has "
                             f"{len(object_names)} objects {list(object_names)}")
    for t in types:
        check_choice(f"constraint type in {name}", t, F.CONSTRAINT_TYPES)
    return types


def checked_action(action) -> np.ndarray:
    """A (3,) float64 copy of an action that is three real numbers, or a ValueError.

    (The env's fast path takes a real (3,) ndarray without coming here.)
    """
    array = np.asarray(action)
    if array.dtype.kind not in "fiu":  # no strings, complex numbers, booleans or objects
        raise ValueError(f"action must hold real numbers, got dtype {array.dtype}: {action!r}"[:200])
    if array.shape != (3,):
        raise ValueError(f"action must have shape (3,), got shape {array.shape}")
    return array.astype(np.float64)
