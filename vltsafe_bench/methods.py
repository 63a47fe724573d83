"""The benchmark's methods, said once: every layer (train, evaluate, sweep, table, figures,
leaderboard) reads this table instead of keeping its own list.

==========  =====================  =========  ==============================================
name        label                  trainable  how a policy is made
==========  =====================  =========  ==============================================
mlp         MLP                    yes        checkpoint of ReachAvoidDDPG with ``MlpPolicy``
nomask      VLTsafe-NoMask         yes        the same, ``NoMaskPolicy`` (full attention)
vltsafe     VLTsafe                yes        the same, ``VLTSafePolicy`` (k-NN mask)
scripted    Scripted controller    no         ``vltsafe_bench.scripted:ScriptedPullController``
planner     Planner (privileged)   no         ``vltsafe_bench.planner:PlannerPolicy``
==========  =====================  =========  ==============================================

Trainable methods are loaded from their checkpoint (it knows its own policy class; ``policy``
is what it must be). Every other method has a ``factory``: a ``"module:callable"`` that returns
an object with the SB3 signature ``predict(obs, deterministic=True) -> (action, state)`` when
called with no arguments.

Bring your own method, without editing the package, in one of two ways:

- an entry point in the group ``vltsafe_bench.methods`` (:data:`ENTRY_POINT_GROUP`) whose
  object is a :class:`Method` or a callable returning a policy (the method is then named and
  labelled by the entry point's name): it joins :func:`registered_methods`;
- ``vltsafe-bench evaluate --policy module:callable --name LABEL`` (or ``policy`` and ``name``
  in a sweep grid): :func:`outside_method` makes its :class:`Method` for that one evaluation.

Either way the run record stores the method's ``factory`` and ``label``, so results made with
an outside method are read (and replayed) without the method being registered here.
"""
from __future__ import annotations

import re
import warnings
from collections.abc import Mapping
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

__all__ = ["ATTENTION_KINDS", "ENTRY_POINT_GROUP", "BUILTIN_METHODS", "Method", "registered_methods", "method_named",
           "method_names", "builtin_method", "is_builtin", "outside_method", "recorded_method", "attention_of"]

ENTRY_POINT_GROUP = "vltsafe_bench.methods"
NAME_PATTERN = re.compile(r"^[A-Za-z0-9_.+-]+$")
"""A method's name is a folder name (it becomes the run id of an untrained method)."""
_FACTORY = re.compile(r"^[A-Za-z_][\w.]*:[A-Za-z_][\w.]*$")
ATTENTION_KINDS = ("knn", "full")
"""The transformer's attention masks (built in :mod:`vltsafe_bench.policies.transformer`)."""


@dataclass(frozen=True)
class Method:
    """One method of the benchmark: what records group by and how its policy is made."""

    name: str
    """Identifier in records, run ids and ``--method`` (letters, digits, ``_ . + -``)."""
    label: str
    """Display name in tables, figures and the leaderboard."""
    trainable: bool = False
    """Trained by ``vltsafe-bench train`` from its presets (``vltsafe_bench.training.presets.<name>``)
    and loaded from a checkpoint."""
    factory: str | None = None
    """``"module:callable"`` returning the policy when called with no arguments (untrained methods)."""
    policy: str | None = None
    """The SB3 policy class a checkpoint of this method holds (``vltsafe_bench.policies``)."""
    attention: str | None = None
    """Attention kind of a transformer policy: ``"knn"`` (VLTSafe mask) or ``"full"`` (NoMask)."""
    colour: str | None = None
    """Matplotlib colour of its lines in the figures; None: a spare colour chosen by its name."""

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not NAME_PATTERN.match(self.name):
            raise ValueError(f"method name {self.name!r} must be letters, digits, '_', '.', '+' or '-'")
        if not isinstance(self.label, str) or not self.label.strip():
            raise ValueError(f"method {self.name!r} needs a non-empty label")
        if self.trainable and self.policy is None:
            raise ValueError(f"trainable method {self.name!r} needs the policy class its checkpoints hold")
        if not self.trainable:
            check_factory(self.factory, f"method {self.name!r}")
        if self.attention not in (None, *ATTENTION_KINDS):
            raise ValueError(f"method {self.name!r}: attention must be one of {ATTENTION_KINDS} or None, "
                             f"got {self.attention!r}")


def check_factory(factory: Any, where: str) -> str:
    """``factory`` if it names a callable as ``"package.module:callable"``; else a ValueError."""
    if not isinstance(factory, str) or not _FACTORY.match(factory):
        raise ValueError(f"{where}: {factory!r} is not of the form 'package.module:callable' "
                         "(a callable returning a policy with predict(obs, deterministic=True))")
    return factory


BUILTIN_METHODS: tuple[Method, ...] = (
    Method("mlp", "MLP", trainable=True, policy="MlpPolicy", colour="tab:green"),
    Method("nomask", "VLTsafe-NoMask", trainable=True, policy="NoMaskPolicy", attention="full",
           colour="tab:orange"),
    Method("vltsafe", "VLTsafe", trainable=True, policy="VLTSafePolicy", attention="knn", colour="tab:blue"),
    Method("scripted", "Scripted controller", factory="vltsafe_bench.scripted:ScriptedPullController",
           colour="tab:gray"),
    Method("planner", "Planner (privileged)", factory="vltsafe_bench.planner:PlannerPolicy", colour="tab:red"),
)
"""The paper's three architectures (in its table order), then our two reference controllers."""


def _entry_points() -> list:
    """The installed entry points of :data:`ENTRY_POINT_GROUP`, looked up when first asked for."""
    from importlib.metadata import entry_points

    return list(entry_points(group=ENTRY_POINT_GROUP))


def _method_of_entry_point(entry_point) -> Method:
    target = entry_point.load()
    if isinstance(target, Method):
        if target.name != entry_point.name:
            raise ValueError(f"it is a Method named {target.name!r}; name the entry point the same")
        return target
    if callable(target):
        return Method(entry_point.name, entry_point.name, factory=entry_point.value)
    raise TypeError(f"it is a {type(target).__name__}, neither a Method nor a callable returning a policy")


@lru_cache(maxsize=1)
def _discovered() -> tuple[Method, ...]:
    # A broken or clashing plugin is left out with a warning: it must not break the built-ins.
    found: dict[str, Method] = {}
    taken = {m.name for m in BUILTIN_METHODS}
    for entry_point in _entry_points():
        where = f"entry point {entry_point.name!r} = {entry_point.value!r} of group {ENTRY_POINT_GROUP!r}"
        if entry_point.name in taken or entry_point.name in found:
            warnings.warn(f"{where} is left out: method {entry_point.name!r} is already registered", stacklevel=3)
            continue
        try:
            found[entry_point.name] = _method_of_entry_point(entry_point)
        except Exception as error:  # noqa: BLE001 - any failure of a plugin is reported, not raised
            warnings.warn(f"{where} is left out: {type(error).__name__}: {error}", stacklevel=3)
    return tuple(found.values())


def registered_methods() -> dict[str, Method]:
    """Built-in methods, then those of installed entry points (discovered once per process)."""
    return {m.name: m for m in (*BUILTIN_METHODS, *_discovered())}


def method_names(trainable: bool | None = None, *, builtin: bool = False) -> tuple[str, ...]:
    """Names of the registered methods (only the built-in ones with ``builtin``, which imports no
    plugin), all of them or only the (un)trainable ones."""
    methods = BUILTIN_METHODS if builtin else registered_methods().values()
    return tuple(m.name for m in methods if trainable is None or m.trainable == trainable)


def method_named(name: str) -> Method:
    """The registered method ``name``; an unknown name is a ValueError naming the valid ones."""
    method = registered_methods().get(name)
    if method is None:
        raise ValueError(f"unknown method {name!r}; valid methods are {list(method_names())} "
                         "(or bring your own: --policy module:callable --name LABEL)")
    return method


def builtin_method(name: str) -> Method:
    """The built-in method ``name`` (no entry point is looked at, so no plugin is imported)."""
    for method in BUILTIN_METHODS:
        if method.name == name:
            return method
    raise ValueError(f"unknown built-in method {name!r}; built-in methods are {[m.name for m in BUILTIN_METHODS]}")


def is_builtin(name: str) -> bool:
    return any(m.name == name for m in BUILTIN_METHODS)


def outside_method(factory: str, label: str) -> Method:
    """The method of ``--policy factory --name label``: untrained, named after its label.

    The name is the label with every run of other characters than letters, digits and
    ``_ . + -`` replaced by ``-`` (``"My policy"`` is ``My-policy``). A name or label that a
    registered method already has is refused: its rows would be mistaken for that method's.
    """
    check_factory(factory, "policy")
    name = re.sub(r"[^A-Za-z0-9_.+-]+", "-", str(label).strip()).strip("-")
    if not name:
        raise ValueError(f"name {label!r} has no letters or digits to name the method by")
    for method in registered_methods().values():
        if name.lower() == method.name.lower() or str(label).strip().lower() == method.label.lower():
            raise ValueError(f"name {label!r} is taken by the registered method {method.name!r} "
                             f"(label {method.label!r}); choose another name")
    return Method(name, str(label).strip(), factory=factory)


def recorded_method(policy: Mapping[str, Any]) -> Method | None:
    """The method of a run record's ``policy`` section: the registered one of its name, else the
    outside method its ``factory`` and ``label`` describe, else None (an unknown method)."""
    name = str(policy.get("method"))
    registered = registered_methods().get(name)
    if registered is not None:
        return registered
    factory = policy.get("factory")
    if factory is None:
        return None
    try:
        return Method(name, str(policy.get("label") or name), factory=factory)
    except ValueError:
        return None


def attention_of(policy_class: str) -> str | None:
    """The attention kind the built-in methods give the policy class ``policy_class`` (None: an MLP)."""
    return next((m.attention for m in BUILTIN_METHODS if m.policy == policy_class), None)
