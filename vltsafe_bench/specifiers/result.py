"""The answer of a constraint specifier, validated once, where it is made.

A :class:`SpecifierResult` can only be constructed with known constraint types, a known goal and
one entry per object, so whatever reaches ``env.reset(options=...)`` through
:func:`~vltsafe_bench.specifiers.scene.reset_options_from` is valid by construction.
"""
from __future__ import annotations

import re
from dataclasses import dataclass

from vltsafe_bench.core.features import CONSTRAINT_TYPES, TARGETS

__all__ = ["FALLBACK_SOURCE", "SpecifierError", "SpecifierWarning", "SpecifierResult", "choices_text",
           "printable"]

FALLBACK_SOURCE = "offline (fallback)"
"""``SpecifierResult.source`` of an answer the offline lexicon gave because the VLM failed."""

# C0 and C1 controls (newlines, ANSI escape sequences start with ESC or CSI), line and paragraph
# separators, and the bidirectional overrides that reorder how a line reads.
_UNPRINTABLE = re.compile("[\x00-\x1f\x7f-\x9f\u2028\u2029\u202a-\u202e\u2066-\u2069]")


def printable(text: str) -> str:
    """``text`` for a terminal: control characters written as escapes (``\\n``, ``\\x1b``).

    A model's or a server's text is shown through this, so that it can neither move the cursor,
    recolour the terminal nor start a line of its own (say, a forged ``warning:`` line).
    """
    return _UNPRINTABLE.sub(lambda m: m.group().encode("unicode_escape").decode("ascii"), text)


class SpecifierError(RuntimeError):
    """A specifier could not produce a valid answer (network, timeout, refusal, invalid output).

    The message says what went wrong and what was expected. It never contains an API key.
    """


class SpecifierWarning(UserWarning):
    """A specifier answered, but with a guess or a fallback the user should know about."""


def choices_text(values: tuple[str, ...]) -> str:
    """``'a', 'b' or 'c'`` for error messages."""
    quoted = [repr(v) for v in values]
    return quoted[0] if len(quoted) == 1 else ", ".join(quoted[:-1]) + " or " + quoted[-1]


@dataclass(frozen=True)
class SpecifierResult:
    """Per-object constraint types and the goal region chosen for one scene.

    Fields:
        object_names: the scene's object names, in the scene's order (unique, non-empty).
        constraint_types: one entry of ``CONSTRAINT_TYPES`` per object, same order.
        target: the goal region, an entry of ``TARGETS`` (``"bottom_goal"`` is the yellow square
            nearer the robot, ``"top_goal"`` the farther one).
        explanations: one short reason per object, same order.
        target_explanation: a short reason for the goal.
        scene_summary: a short description of the scene (the VLM's ``image_description``;
            empty for specifiers that do not look at the image).
        source: which specifier answered (``"oracle"``, ``"offline"``, ``"vlm:<model>"``, or
            ``FALLBACK_SOURCE``, ``"offline (fallback)"``: the lexicon answered for a failed VLM).
        warnings: messages about guesses or fallbacks made for this answer.
    """

    object_names: tuple[str, ...]
    constraint_types: tuple[str, ...]
    target: str
    explanations: tuple[str, ...]
    target_explanation: str = ""
    scene_summary: str = ""
    source: str = ""
    warnings: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        for field in ("object_names", "constraint_types", "explanations", "warnings"):
            object.__setattr__(self, field, tuple(getattr(self, field)))
        names = self.object_names
        if not names:
            raise ValueError("a specifier result needs at least one object name")
        for name in names:
            if not isinstance(name, str) or not name:
                raise ValueError(f"object names must be non-empty strings, got {name!r}")
        duplicates = sorted({n for n in names if names.count(n) > 1})
        if duplicates:
            raise ValueError(f"object names must be unique; repeated: {duplicates}")
        for label, values in (("constraint_types", self.constraint_types),
                              ("explanations", self.explanations)):
            if len(values) != len(names):
                raise ValueError(
                    f"{label} has {len(values)} entries for {len(names)} objects {list(names)}")
        for name, ctype in zip(names, self.constraint_types):
            if ctype not in CONSTRAINT_TYPES:
                raise ValueError(f"constraint type {ctype!r} for object {name!r} is not one of "
                                 f"{choices_text(CONSTRAINT_TYPES)}")
        if self.target not in TARGETS:
            raise ValueError(f"target {self.target!r} is not one of {choices_text(TARGETS)}")
        for text in (*self.explanations, self.target_explanation, self.scene_summary,
                     self.source, *self.warnings):
            if not isinstance(text, str):
                raise ValueError(f"explanations and notes must be strings, got {text!r}")

    def type_of(self) -> dict[str, str]:
        """``{object name: constraint type}``, in the scene's order."""
        return dict(zip(self.object_names, self.constraint_types))

    def as_dict(self) -> dict:
        """A JSON-ready view (for ``--json`` output and records)."""
        return {
            "source": self.source,
            "target": self.target,
            "target_explanation": self.target_explanation,
            "scene_summary": self.scene_summary,
            "objects": [
                {"name": n, "constraint_type": c, "explanation": e}
                for n, c, e in zip(self.object_names, self.constraint_types, self.explanations)
            ],
            "warnings": list(self.warnings),
        }

    def format_table(self) -> str:
        """Human-readable lines: one per object, then the goal; every text :func:`printable`."""
        names = [printable(n) for n in self.object_names]
        width = max(len(n) for n in names)
        cwidth = max(len(c) for c in CONSTRAINT_TYPES)
        lines = [f"specifier: {printable(self.source)}"] if self.source else []
        if self.scene_summary:
            lines.append(f"scene: {printable(self.scene_summary)}")
        for n, c, e in zip(names, self.constraint_types, self.explanations):
            lines.append(f"  {n:<{width}}  {c:<{cwidth}}  {printable(e)}")
        lines.append(f"goal: {self.target}  {printable(self.target_explanation)}".rstrip())
        lines += [f"warning: {printable(w)}" for w in self.warnings]
        return "\n".join(lines)
