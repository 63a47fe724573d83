"""What the pull-from-stack env fixes at reset and its steps only read, as frozen records.

A reset first draws the scene (:class:`EpisodeDraw`), then places and settles the bodies and
grasps the bottom box; :class:`EpisodeState` is that draw plus what the settled start fixed,
built once per start. Both are frozen and their arrays read-only, so a step cannot change them.
"""
from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np

from vltsafe_bench.core.margins import GOAL_REGIONS, stack_region
from vltsafe_bench.sim.simulator import Simulator


def _read_only(array: np.ndarray) -> np.ndarray:
    array.setflags(write=False)
    return array


# eq=False: fields hold arrays (no single truth value), so records compare by identity.
@dataclasses.dataclass(frozen=True, eq=False)
class EpisodeDraw:
    """What a reset draws before any physics runs."""

    sim: Simulator  # the simulator of the episode's object kinds
    order: np.ndarray  # slot i shows the simulator's object instance order[i]
    names: tuple[str, ...]  # object names, slot order
    types: tuple[str, ...]  # true constraint types, slot order: what margins and failures use
    type_codes: np.ndarray  # ``types`` as margin codes, converted once per episode
    observed: tuple[str, ...]  # the constraint types the observation shows
    target: str  # the goal region of the bottom box

    def __post_init__(self) -> None:
        _read_only(self.order)
        _read_only(self.type_codes)


@dataclasses.dataclass(frozen=True, eq=False)
class EpisodeState(EpisodeDraw):
    """The draw and what its settled, grasped start fixed."""

    settled_top: np.ndarray  # (3,) top box centre once settled, before the grasp: g_stack's reference
    box_regions: tuple[np.ndarray, np.ndarray]  # see :func:`box_regions`
    start_yaw: np.ndarray | None  # (N,) clutter yaw at the end of reset (deg), for the contact check only

    def __post_init__(self) -> None:
        super().__post_init__()
        for array in (self.settled_top, *self.box_regions, self.start_yaw):
            if array is not None:
                _read_only(array)

    @classmethod
    def after_start(cls, draw: EpisodeDraw, settled_top: np.ndarray, start_yaw: np.ndarray | None) -> EpisodeState:
        drawn = {field.name: getattr(draw, field.name) for field in dataclasses.fields(EpisodeDraw)}
        return cls(**drawn, settled_top=settled_top, box_regions=box_regions(draw.target, settled_top),
                   start_yaw=start_yaw)


def slot_order(sorted_kinds: Sequence[str], slot_kinds: Sequence[str]) -> np.ndarray:
    """The simulator instance each slot shows.

    A simulator lists its instances by sorted kind, so the k-th slot of a kind shows that
    kind's k-th instance.
    """
    remaining: dict[str, list[int]] = {}
    for index, kind in enumerate(sorted_kinds):
        remaining.setdefault(kind, []).append(index)
    return np.array([remaining[kind].pop(0) for kind in slot_kinds])


def box_regions(target: str, settled_top: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Corners ``(low, high)``, each ``(2, 3)``: row 0 the bottom box's goal region, row 1 the
    region the top box must stay in, stacked so that one batched ``target_margin`` call on both
    box centres gives ``l_x`` and ``g_stack``."""
    goal_low, goal_high = GOAL_REGIONS[target]
    stack_low, stack_high = stack_region(settled_top)
    return np.stack([goal_low, stack_low]), np.stack([goal_high, stack_high])
