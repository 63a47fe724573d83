"""The specifier interface and the oracle.

The factory by backend name is in ``factory.py``: it names the concrete specifiers, which import
this module, so keeping it here would make the interface import its own implementations.
"""
from __future__ import annotations

import abc

from .result import SpecifierError, SpecifierResult
from .scene import SceneDescription

__all__ = ["ConstraintSpecifier", "OracleSpecifier"]


class ConstraintSpecifier(abc.ABC):
    """Chooses a constraint type per object and a goal region for one scene.

    Subclasses implement :meth:`_specify`; :meth:`specify` checks that the answer covers exactly
    the scene's objects, in order. ``needs_image`` says whether the scene must carry a picture
    (evaluation renders only when it does).
    """

    name: str = "specifier"
    needs_image: bool = False

    def specify(self, scene: SceneDescription) -> SpecifierResult:
        """Return a validated answer for ``scene``, or raise :class:`SpecifierError`."""
        if self.needs_image and scene.image is None:
            raise SpecifierError(f"the {self.name} specifier needs an image of the scene; "
                                 f"render the env with render_mode='rgb_array' or pass --image")
        result = self._specify(scene)
        if result.object_names != scene.object_names:
            raise SpecifierError(f"{self.name} answered for objects {list(result.object_names)}, "
                                 f"expected {list(scene.object_names)}")
        return result

    @abc.abstractmethod
    def _specify(self, scene: SceneDescription) -> SpecifierResult:
        """Produce the answer; the result's own validation checks the vocabulary."""


class OracleSpecifier(ConstraintSpecifier):
    """Answers with the env's true constraint types and goal (an upper bound for evaluation)."""

    name = "oracle"

    def _specify(self, scene: SceneDescription) -> SpecifierResult:
        if scene.truth is None:
            raise SpecifierError("the oracle needs the env's true types: describe the scene with "
                                 "describe_scene(env, info) (not available for an image alone)")
        n = len(scene.object_names)
        return SpecifierResult(
            object_names=scene.object_names,
            constraint_types=scene.truth.constraint_types,
            target=scene.truth.target,
            explanations=("true type from the env",) * n,
            target_explanation="true goal from the env",
            source="oracle",
        )

