"""Build a specifier by backend name: ``make_specifier("offline" | "vlm" | "oracle")``.

The factory names the concrete specifiers, so it lives apart from the interface they implement:
``interface.py`` then imports none of them, and they can import it without a cycle.
"""
from __future__ import annotations

from typing import Any, Callable

from .interface import ConstraintSpecifier, OracleSpecifier
from .lexicon import OfflineSpecifier
from .result import choices_text

__all__ = ["BACKENDS", "make_specifier"]


def _offline(**options: Any) -> ConstraintSpecifier:
    return OfflineSpecifier(**options)


def _vlm(**options: Any) -> ConstraintSpecifier:
    # Imported on use, like the package's own VLMSpecifier: choosing another backend never loads it.
    from .vlm import VLMSpecifier

    return VLMSpecifier(**options)


def _oracle(**options: Any) -> ConstraintSpecifier:
    if options:
        raise TypeError(f"the oracle takes no options, got {sorted(options)}")
    return OracleSpecifier()


_BUILDERS: dict[str, Callable[..., ConstraintSpecifier]] = {
    "offline": _offline,
    "vlm": _vlm,
    "oracle": _oracle,
}

BACKENDS: tuple[str, ...] = tuple(_BUILDERS)
"""The backend names :func:`make_specifier` accepts (the CLI's ``--backend`` choices)."""


def make_specifier(backend: str, **kwargs: Any) -> ConstraintSpecifier:
    """Build a specifier by name: ``"offline"`` (kwargs go to ``OfflineSpecifier``), ``"vlm"``
    (kwargs go to ``VLMSpecifier``) or ``"oracle"`` (no kwargs)."""
    build = _BUILDERS.get(backend)
    if build is None:
        raise ValueError(f"unknown specifier backend {backend!r}; choose {choices_text(BACKENDS)}")
    return build(**kwargs)
