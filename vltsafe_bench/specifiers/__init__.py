"""Test-time constraint specifiers: choose each object's constraint type and the goal region.

Public API::

    obs, info, pinned = reset_scene(env, seed)         # the seed's scene, pinned
    scene = describe_scene(env, info, obs)             # picture, names, positions, truth
    result = make_specifier("offline").specify(scene)  # or "vlm", "oracle"
    obs, info = env.reset(seed=seed, options={**pinned, **reset_options_from(result)})

(The env draws objects, types and goal only when they are not given, so a pinned ``target``
alone would move the clutter; ``reset_scene`` pins all three, see ``scene_options``.)

Backends: :class:`OracleSpecifier` (the env's truth), :class:`OfflineSpecifier` (a keyword
lexicon, no network) and :class:`VLMSpecifier` (an OpenAI-compatible vision-language model with a
structured-output schema). :func:`evaluate_specifier` scores a specifier on the published scenes.
"""
from .factory import BACKENDS, make_specifier
from .interface import ConstraintSpecifier, OracleSpecifier
from .lexicon import OfflineSpecifier, classify_name
from .result import SpecifierError, SpecifierResult, SpecifierWarning
from .scene import (
    DEFAULT_TASK,
    GOAL_REGIONS,
    SIM_CAMERA_NOTE,
    SceneDescription,
    SceneTruth,
    describe_scene,
    object_hints,
    reset_options_from,
    reset_scene,
    scene_options,
    scene_truth,
)


def __getattr__(name):
    # The VLM backend and the evaluation pull in openai / gymnasium: import them on first use.
    if name == "VLMSpecifier":
        from .vlm import VLMSpecifier
        return VLMSpecifier
    if name in ("evaluate_specifier", "load_scenes", "SceneSpec", "SpecifierEvaluation"):
        from . import evaluation
        return getattr(evaluation, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "BACKENDS", "DEFAULT_TASK", "GOAL_REGIONS", "SIM_CAMERA_NOTE", "ConstraintSpecifier",
    "OfflineSpecifier", "OracleSpecifier", "SceneDescription", "SceneSpec", "SceneTruth",
    "SpecifierError", "SpecifierEvaluation", "SpecifierResult", "SpecifierWarning",
    "VLMSpecifier", "classify_name", "describe_scene", "evaluate_specifier", "load_scenes",
    "make_specifier", "object_hints", "reset_options_from", "reset_scene", "scene_options",
    "scene_truth",
]
