"""How a method (and, for a learned one, its checkpoint) becomes a policy.

A *policy* is anything with the SB3 signature ``predict(obs, deterministic=True) -> (action,
state)``. The methods and how each is made are the table of :mod:`vltsafe_bench.methods`;
:func:`load_policy` follows it: an untrained method's ``factory`` is called with no arguments,
a learned method's checkpoint is loaded with ``ReachAvoidDDPG.load`` (one loader for all of
them: the checkpoint knows its own policy class, the method says which class it must be).
Imports are lazy, so evaluation tools work (e.g. on a fake env in tests) without torch or the
algorithms being importable.

:class:`PolicySpec` is the picklable description that evaluation workers load a policy from; it
also describes an outside method (``--policy module:callable --name LABEL``) by its factory and
label, and is rebuilt from a run record by :meth:`PolicySpec.from_record`.
"""
from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from vltsafe_bench.eval.episode import Policy  # noqa: F401  (re-exported: the protocol every policy meets)
from vltsafe_bench.methods import Method, is_builtin, method_named, method_names, registered_methods

__all__ = ["Policy", "PolicySpec", "load_policy", "build_policy", "resolve_checkpoint", "resolve_callable",
           "training_info"]


def resolve_callable(reference: str):
    """The object named by ``"package.module:attribute"`` (the attribute may be dotted)."""
    import importlib

    module, sep, attribute = reference.partition(":")
    if not sep or not module or not attribute:
        raise ValueError(f"{reference!r} is not of the form 'package.module:function'")
    try:
        target = importlib.import_module(module)
        for part in attribute.split("."):
            target = getattr(target, part)
        return target
    except (ImportError, AttributeError) as error:
        raise ValueError(f"cannot resolve {reference!r}: {error}") from error


def check_method(method: str) -> str:
    """``method`` if it is registered; else a ValueError naming the valid methods."""
    return method_named(method).name


def resolve_checkpoint(checkpoint: str | os.PathLike | None, method: str) -> Path:
    """The checkpoint file to load; SB3 saves ``name.zip``, so ``name`` is also accepted."""
    if checkpoint is None:
        raise ValueError(f"method {method!r} needs a checkpoint (--checkpoint PATH)")
    path = Path(checkpoint)
    if path.is_file():
        return path
    zipped = path.with_name(path.name + ".zip")
    if zipped.is_file():
        return zipped
    raise FileNotFoundError(
        f"checkpoint for method {method!r} not found: {path}"
        + ("" if path.suffix == ".zip" else f" (nor {zipped})")
    )


def build_policy(method: Method) -> Policy:
    """The policy of an untrained method: its ``factory()``, checked to have ``predict``."""
    try:
        factory = resolve_callable(method.factory)
    except ValueError as error:
        raise ImportError(f"method {method.name!r} needs {method.factory}: {error}") from error
    policy = factory()
    if not callable(getattr(policy, "predict", None)):
        raise ValueError(f"{method.factory} returned a {type(policy).__name__}, which has no "
                         "predict(obs, deterministic=True) -> (action, state)")
    return policy


def load_policy(method: str | Method, checkpoint: str | os.PathLike | None = None, device: str = "cpu") -> Policy:
    """A policy with ``predict(obs, deterministic=True)`` for ``method`` (a name or a :class:`Method`).

    Raises:
        ValueError: unknown method, or a learned method without a checkpoint, or a checkpoint
            given to an untrained method (``scripted``, ``planner``, an outside method).
        FileNotFoundError: the checkpoint does not exist.
        ImportError: the module that provides the method is not available.
    """
    method = method if isinstance(method, Method) else method_named(method)
    if not method.trainable:
        if checkpoint is not None:
            raise ValueError(f"method {method.name!r} takes no checkpoint")
        return build_policy(method)
    path = resolve_checkpoint(checkpoint, method.name)
    check_trusted(path)
    from vltsafe_bench.algos import ReachAvoidDDPG  # torch loads only here

    model = ReachAvoidDDPG.load(str(path), device=device)
    found = type(getattr(model, "policy", None)).__name__
    if found != method.policy:
        raise ValueError(f"checkpoint {path} holds a {found}, but method {method.name!r} expects a {method.policy}; "
                         f"pick the method that matches the checkpoint ({', '.join(method_names(trainable=True))})")
    return model


SHIPPED_MANIFEST = "SHA256SUMS"
"""In a checkpoints folder (``results/checkpoints/``): ``<sha256>  <run_id>/best.zip`` per
shipped checkpoint, written by ``scripts/publish_run.py``."""
_WARNED: set[str] = set()


def shipped_sha256(path: Path) -> str | None:
    """The sha256 a shipped checkpoint must have: its line in the ``SHA256SUMS`` of the folder
    two levels up (``<checkpoints>/<run_id>/best.zip``), or None for any other file."""
    manifest = path.resolve().parent.parent / SHIPPED_MANIFEST
    if not manifest.is_file():
        return None
    name = f"{path.resolve().parent.name}/{path.name}"
    for line in manifest.read_text(encoding="utf-8").splitlines():
        digest, _, listed = line.partition("  ")
        if listed.strip() == name:
            return digest.strip()
    return None


def check_trusted(path: Path) -> None:
    """Before a checkpoint is unpickled: a shipped one must match its recorded sha256 (else
    ``ValueError``); any other file gets a one-time warning that loading it can run code."""
    from vltsafe_bench.eval.records import file_sha256

    expected = shipped_sha256(path)
    if expected is not None:
        found = file_sha256(path)
        if found != expected:
            raise ValueError(f"checkpoint {path} does not match its sha256 in {SHIPPED_MANIFEST} "
                             f"({found[:12]}… instead of {expected[:12]}…); it was changed after it was shipped")
        return
    key = str(path.resolve())
    if key not in _WARNED:
        _WARNED.add(key)
        import sys

        print(f"warning: {path} is not a shipped checkpoint; loading a checkpoint unpickles it, which can "
              f"run any code: load only files you trust", file=sys.stderr)


@dataclass(frozen=True)
class PolicySpec:
    """A method and its checkpoint, or an outside method's factory: loaded inside each evaluation
    worker, and written into the run record by :meth:`describe`."""

    method: str
    checkpoint: str | None = None
    device: str = "cpu"
    loader: str | None = None
    """Optional ``"module:function"`` called as ``function(method, checkpoint, device)`` instead of
    :func:`load_policy` (a substitute loader, e.g. for the fake env of the tests)."""
    factory: str | None = None
    """An outside method's ``"module:callable"`` (``--policy``), called with no arguments; its
    ``method`` is then a name no registered method has (:func:`~vltsafe_bench.methods.outside_method`)."""
    label: str | None = None
    """An outside method's display label (``--name``); default: its name."""

    def __post_init__(self) -> None:
        self.resolved()  # an unknown method fails here, naming the valid ones

    def resolved(self) -> Method:
        """The :class:`Method` this spec loads."""
        if self.factory is None:
            return method_named(self.method)
        if self.method in registered_methods():
            raise ValueError(f"method {self.method!r} is registered; an outside method needs a name of its own")
        return Method(self.method, self.label or self.method, factory=self.factory)

    def load(self) -> Policy:
        if self.loader is not None:
            return resolve_callable(self.loader)(self.method, self.checkpoint, self.device)
        return load_policy(self.resolved(), self.checkpoint, self.device)

    def describe(self) -> dict[str, Any]:
        """Provenance for the run record: method, checkpoint path and content hash; for a method
        that is not built in, also its ``factory`` and ``label``, so that the record can be read
        and replayed where that method is not registered."""
        from vltsafe_bench.eval.records import file_sha256

        info: dict[str, Any] = {"method": self.method, "checkpoint": None, "checkpoint_sha256": None}
        method = self.resolved()
        if not is_builtin(method.name):
            info.update(factory=method.factory, label=method.label)
        if self.checkpoint is not None:
            path = resolve_checkpoint(self.checkpoint, self.method)
            info["checkpoint"] = str(path)
            info["checkpoint_sha256"] = file_sha256(path)
        return info

    @classmethod
    def from_record(cls, policy: Mapping[str, Any], device: str = "cpu") -> "PolicySpec":
        """The spec that made a run record's ``policy`` section (``run.json``): replays the run."""
        method = str(policy["method"])
        if method in registered_methods() or policy.get("factory") is None:
            return cls(method, checkpoint=policy.get("checkpoint"), device=device)
        return cls(method, device=device, factory=str(policy["factory"]), label=policy.get("label"))


RECIPE_FIELDS_IGNORED = ("seed", "domain", "n_objects", "env_id", "device", "n_threads", "eval_workers",
                         "demonstrations")
"""Config fields that do not make another recipe: what a run is trained on, where, and with
which files; everything else (steps, sizes, rates, the demonstration recipe) does."""


NEUTRAL_OPTIONS: dict[tuple[str, ...], Any] = {("transformer", "box_relative"): False,
                                               ("transformer", "readout"): "mean",
                                               ("transformer", "actor_horizon"): 1,
                                               ("dagger_retry_share",): 0.0,
                                               ("dagger_average_rounds",): 0,
                                               ("mode_choice_weight",): 0.1,
                                               ("dagger_success_labels",): False,
                                               ("near_constraint_weight",): 1.0,
                                               ("near_constraint_margin",): 0.015,
                                               ("label_options",): None}
"""Options added after recipes were published (a config field, or a field of a config section),
at the value that changes nothing: a config that has them at that value names the same recipe
as one written before they existed."""


def neutral_option_slots(config: dict[str, Any]):
    """``(section, option, neutral value)`` for each of :data:`NEUTRAL_OPTIONS` whose section
    (the config itself, or a config section such as ``transformer``) ``config`` has: the dict to
    read or edit the option in."""
    for path, neutral in NEUTRAL_OPTIONS.items():
        *sections, option = path
        parent: Any = config
        for section in sections:
            parent = parent.get(section) if isinstance(parent, dict) else None
        if isinstance(parent, dict):
            yield parent, option, neutral


def recipe_fingerprint(config: dict[str, Any]) -> str:
    """Six hex digits that name a training recipe: the sha256 of the config without
    :data:`RECIPE_FIELDS_IGNORED` (and without :data:`NEUTRAL_OPTIONS` at their neutral values).
    Two runs of one preset name but different recipes (a preset changed between them) get
    different fingerprints, so they are never pooled into one row."""
    import copy
    import hashlib
    import json

    kept = copy.deepcopy({k: v for k, v in config.items() if k not in RECIPE_FIELDS_IGNORED})
    for parent, option, neutral in neutral_option_slots(kept):
        if option in parent and parent[option] == neutral:
            del parent[option]
    return hashlib.sha256(json.dumps(kept, sort_keys=True, default=str).encode()).hexdigest()[:6]


def training_info(checkpoint: str | os.PathLike) -> dict[str, Any] | None:
    """What a checkpoint was trained on, from the ``train.json`` that ``vltsafe_bench.training``
    writes beside ``model.zip``: ``{"domain", "n_objects", "seed", "preset"}``, or ``None`` when
    there is no such record (the evaluation then counts as trained on an unknown setting and
    stays out of Table 1 and the figures). ``preset`` is the preset's name and its recipe's
    fingerprint, ``cpu-1a2b3c`` (:func:`recipe_fingerprint`)."""
    import json

    record_path = Path(checkpoint).parent / "train.json"
    if not record_path.is_file():
        return None
    try:
        record = json.loads(record_path.read_text(encoding="utf-8"))
        config = record["config"]
        preset = f"{record.get('preset') or 'unknown'}-{recipe_fingerprint(config)}"
        if record.get("stopped_at"):  # a shortened run is its own row, never the full preset's
            preset = f"{preset}@{int(record['num_timesteps'])}-of-{int(record['planned_steps'])}"
        return {"domain": str(config["domain"]), "n_objects": int(config["n_objects"]),
                "seed": int(config["seed"]), "preset": preset}
    except (ValueError, KeyError, TypeError):
        return None
