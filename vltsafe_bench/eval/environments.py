"""Which env an evaluation runs: an id and its kwargs, the cell they define, the env version.

The cell comes from what the id was registered with (its ``domain`` / ``n_objects`` kwargs, or
the env class's defaults) and the kwargs given: the id itself is never parsed.
"""
from __future__ import annotations

import importlib
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any

from vltsafe_bench.cells import ENV_VERSION
from vltsafe_bench.eval.protocols import DEFAULT_PROTOCOL, FAILURE_CHECK, check_protocol
from vltsafe_bench.eval.seeds import cell_name

__all__ = ["DEFAULT_ENV_ID", "EnvConfig", "env_version", "resolve_env", "protocol_env"]

DEFAULT_ENV_ID = "VLTSafe/PullFromStack-v0"


@dataclass(frozen=True)
class EnvConfig:
    """An env id and the kwargs for ``gym.make``, with the cell they define."""

    id: str
    kwargs: Mapping[str, Any] = field(default_factory=dict)
    domain: str | None = None
    n_objects: int | None = None

    @property
    def cell(self) -> str | None:
        if self.domain is None or self.n_objects is None:
            return None
        return cell_name(self.domain, self.n_objects)

    def make(self, **extra: Any):
        import gymnasium as gym

        return gym.make(self.id, **{**dict(self.kwargs), **extra})

    def describe(self) -> dict[str, Any]:
        return {"id": self.id, "kwargs": dict(self.kwargs), "domain": self.domain,
                "n_objects": self.n_objects, "cell": self.cell, "version": env_version(self.id)}


def _registered_kwargs(env_id: str) -> dict[str, Any]:
    import gymnasium as gym

    module, _, name = env_id.rpartition(":")
    if module:
        importlib.import_module(module)
    try:
        return dict(gym.spec(name).kwargs)
    except gym.error.Error as error:
        raise ValueError(f"env id {env_id!r} is not registered: {error}") from error


def _entry_point_defaults(env_id: str) -> dict[str, Any]:
    """``domain`` / ``n_objects`` defaults of the env class (``VLTSafe/PullFromStack-v0`` without
    kwargs is RandomConst with 6 objects)."""
    import inspect

    import gymnasium as gym
    from gymnasium.envs.registration import load_env_creator

    name = env_id.rpartition(":")[2]
    try:
        entry = gym.spec(name).entry_point
        creator = load_env_creator(entry) if isinstance(entry, str) else entry
        parameters = inspect.signature(creator).parameters
    except (gym.error.Error, ImportError, AttributeError, TypeError, ValueError):
        return {}
    return {key: parameters[key].default for key in ("domain", "n_objects")
            if key in parameters and parameters[key].default is not inspect.Parameter.empty}


def env_version(env_id: str) -> str:
    """The env version a record is tied to.

    For the benchmark's ids this is :data:`vltsafe_bench.cells.ENV_VERSION` (the version of the
    dynamics and margins, bumped with any change that can move a number); for any other id, the
    version gymnasium registered it with (``"unversioned"`` if none).
    """
    from gymnasium.envs.registration import parse_env_id

    name = env_id.rpartition(":")[2]
    if name.startswith("VLTSafe/"):
        return ENV_VERSION
    try:
        version = parse_env_id(name)[2]
    except Exception:  # noqa: BLE001 - gymnasium's error for an id it cannot read
        return "unversioned"
    return "unversioned" if version is None else f"v{version}"


def resolve_env(env: str | Mapping[str, Any] | EnvConfig) -> EnvConfig:
    """An :class:`EnvConfig` from an id (``"VLTSafe/RandomConst-N6-v0"``) or a kwargs mapping
    (``{"id": ..., "domain": ..., "n_objects": ...}``; ``id`` defaults to
    ``VLTSafe/PullFromStack-v0``). The cell is read from the registered kwargs, the given kwargs,
    in that order of precedence (given over registered): the id itself is never parsed."""
    if isinstance(env, EnvConfig):
        return env
    if isinstance(env, str):
        env_id, kwargs = env, {}
    elif isinstance(env, Mapping):
        kwargs = dict(env)
        env_id = str(kwargs.pop("id", DEFAULT_ENV_ID))
    else:
        raise TypeError(f"env must be an id string, a kwargs mapping or an EnvConfig, got {type(env).__name__}")
    merged = {**_entry_point_defaults(env_id), **_registered_kwargs(env_id), **kwargs}
    domain, n = merged.get("domain"), merged.get("n_objects")
    return EnvConfig(id=env_id, kwargs=kwargs, domain=domain, n_objects=None if n is None else int(n))


def protocol_env(env_config: EnvConfig, protocol: str = DEFAULT_PROTOCOL) -> EnvConfig:
    """The env an evaluation under ``protocol`` runs: ``env_config`` with the protocol's
    ``failure_check``. The benchmark's is the env default and is left out of the kwargs (a
    benchmark record looks as it did before the option existed).

    Raises:
        ValueError: an unknown protocol, or kwargs whose ``failure_check`` is another protocol's.
    """
    check_protocol(protocol)
    kwargs = dict(env_config.kwargs)
    given = kwargs.pop("failure_check", FAILURE_CHECK[protocol])
    if given != FAILURE_CHECK[protocol]:
        implied = [p for p, check in FAILURE_CHECK.items() if check == given]
        raise ValueError(f"env kwargs failure_check={given!r} contradict protocol {protocol!r} (which runs "
                         f"failure_check={FAILURE_CHECK[protocol]!r})"
                         + (f"; pass protocol={implied[0]!r} instead" if implied else ""))
    if protocol != DEFAULT_PROTOCOL:
        kwargs["failure_check"] = FAILURE_CHECK[protocol]
    return replace(env_config, kwargs=kwargs)
