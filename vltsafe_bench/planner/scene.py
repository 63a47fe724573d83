"""The scene the planner reads from one token matrix, and the obstacle rectangles it avoids.

The field is memoised on a quantised copy of the scene (:func:`quantised_scene`): jitter of a
millimetre or less maps to the same copy, and so to the same field.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

from vltsafe_bench.core import features as F
from vltsafe_bench.core.margins import CONTACT_THRESHOLD
from vltsafe_bench.planner.config import DEFAULT_CONFIG, PlannerConfig

TYPE_INDEX = {name: i for i, name in enumerate(F.CONSTRAINT_TYPES)}
"""Index of each constraint type in ``features.CONSTRAINT_TYPES`` (the values of ``Scene.object_type``)."""
_CONSTRAINT_COLUMNS = slice(F.role_index(F.CONSTRAINT_TYPES[0]), F.role_index(F.CONSTRAINT_TYPES[-1]) + 1)
assert F.ROLES[-len(F.CONSTRAINT_TYPES):] == F.CONSTRAINT_TYPES  # the columns above are in type order


class Scene(NamedTuple):
    """What the planner reads from one token matrix (world frame; m, m/s)."""

    ee: np.ndarray  # (3,) end-effector position
    ee_velocity: np.ndarray  # (3,)
    box: np.ndarray  # (3,) bottom box centre
    box_velocity: np.ndarray  # (3,)
    box_half: np.ndarray  # (3,)
    top: np.ndarray  # (3,) top box centre
    top_half: np.ndarray  # (3,)
    objects: np.ndarray  # (N, 3) clutter centres
    object_half: np.ndarray  # (N, 3)
    object_type: np.ndarray  # (N,) index into features.CONSTRAINT_TYPES (the observed types)
    target: str


def scene_from_tokens(tokens: np.ndarray, token_mask: np.ndarray | None = None) -> Scene:
    """The planner's view of one ``(N_TOKENS, N_FEATURES)`` token matrix.

    Clutter rows are those with ``token_mask`` 1 (or, without a mask, a non-zero role one-hot).
    """
    t = np.asarray(tokens, dtype=np.float64)
    rows = t[F.FIRST_OBJECT_ROW:]
    if token_mask is not None:
        present = np.asarray(token_mask)[F.FIRST_OBJECT_ROW:] > 0.5
    else:
        present = rows[:, F.ROLE].sum(axis=1) > 0.5
    rows = rows[present]
    return Scene(
        ee=t[F.EE_ROW, F.POSITION], ee_velocity=t[F.EE_ROW, F.VELOCITY],
        box=t[F.BOTTOM_ROW, F.POSITION], box_velocity=t[F.BOTTOM_ROW, F.VELOCITY],
        box_half=t[F.BOTTOM_ROW, F.HALF_EXTENTS],
        top=t[F.TOP_ROW, F.POSITION], top_half=t[F.TOP_ROW, F.HALF_EXTENTS],
        objects=rows[:, F.POSITION], object_half=rows[:, F.HALF_EXTENTS],
        object_type=np.argmax(rows[:, _CONSTRAINT_COLUMNS], axis=1),
        target=F.TARGETS[int(np.argmax(t[F.BOTTOM_ROW, F.TARGET]))],
    )


def under_top_box(scene: Scene, clearance: float) -> bool:
    """True while the top box still rests on the bottom box: their footprints are closer than
    ``clearance`` (m) and the top box is above the bottom box's upper face, not beside it."""
    gap = np.abs(scene.box[:2] - scene.top[:2]) - scene.box_half[:2] - scene.top_half[:2]
    above = scene.top[2] - scene.top_half[2] > scene.box[2] + scene.box_half[2] - 0.02
    return bool(gap.max() < clearance and above)


# --- obstacles -----------------------------------------------------------------------------


class Obstacles(NamedTuple):
    """Rectangles in the plane of box-centre positions (per-axis ``|p - centre| < reach``).

    A rectangle blocks the box-centre heights below ``pass_height`` (m), above which the box's
    underside clears the object's top by the contact threshold (+inf for ``no_over`` objects,
    which may never be passed over). ``entry_cost`` is +inf where the box may not enter; a
    finite value lets it in, slowly, at that extra relative path cost.
    """

    centre: np.ndarray  # (M, 2)
    reach: np.ndarray  # (M, 2)
    pass_height: np.ndarray  # (M,)
    entry_cost: np.ndarray  # (M,)

    def subset(self, keep: np.ndarray) -> "Obstacles":
        return Obstacles(*(a[keep] for a in self))

    def blocking(self, height: float, margin: float) -> np.ndarray:
        """``(M,)`` which rectangles a box centre at ``height`` (m) must stay out of, keeping
        ``margin`` (m) above the objects it passes over."""
        return self.pass_height + margin > height + 1e-9


def obstacles_of(scene: Scene, include_top_box: bool, config: PlannerConfig = DEFAULT_CONFIG) -> Obstacles:
    """The rectangles of the clutter (and of the top box, after the pull-out).

    ``no_contact`` and ``no_over`` objects may not be entered; ``soft_contact`` and
    ``any_contact`` objects may, slowly, at ``soft_weight`` and ``push_weight`` extra cost.
    """
    types = scene.object_type
    centre = scene.objects[:, :2]
    reach = scene.object_half[:, :2] + scene.box_half[:2] + CONTACT_THRESHOLD + config.hard_margin
    pass_height = scene.objects[:, 2] + scene.object_half[:, 2] + CONTACT_THRESHOLD + scene.box_half[2]
    pass_height = np.where(types == TYPE_INDEX["no_over"], np.inf, pass_height)
    entry_cost = np.select([types == TYPE_INDEX["soft_contact"], types == TYPE_INDEX["any_contact"]],
                           [config.soft_weight, config.push_weight], np.inf)
    if include_top_box:
        centre = np.vstack([centre, scene.top[:2]])
        reach = np.vstack([reach, _top_box_reach(scene, config)])
        pass_height = np.append(pass_height, scene.top[2] + scene.top_half[2] + scene.box_half[2])
        entry_cost = np.append(entry_cost, np.inf)
    return Obstacles(centre, reach, pass_height, entry_cost)


def _top_box_reach(scene: Scene, config: PlannerConfig) -> np.ndarray:
    """Half-size (m) of the top box's rectangle; if the box is already inside it (the fallen top
    box may lie against the bottom box), shrunk to just short of the box along the axis where the
    box is farthest out, so that moving away is free and moving closer is not."""
    reach = scene.top_half[:2] + scene.box_half[:2] + config.top_box_margin
    offset = np.abs(scene.box[:2] - scene.top[:2])
    if (offset < reach).all():
        axis = int(np.argmax(offset / reach))
        reach = reach.copy()
        # rounded down to the top box's quantum, so that the memoised field changes in steps
        reach[axis] = max(np.floor((offset[axis] - 0.002) / _TOP_BOX_QUANTUM) * _TOP_BOX_QUANTUM, 0.0)
    return reach


# --- the quantised copy that the field is computed from ------------------------------------


# Quanta (m) the field's inputs are rounded to, so that jitter of a millimetre or less (a box
# rocking, the top box settling) maps to the same memoised field; the hard margin covers it.
# Objects that may be touched (and so get pushed about) and the top box only shape costs and
# speed limits, so a coarser quantum does for them.
_OBJECT_QUANTUM = 0.002
_PUSHED_QUANTUM = 0.01
_BOX_HALF_QUANTUM = 0.005
_TOP_BOX_QUANTUM = 0.01


def _quantised(values: np.ndarray, quantum: float | np.ndarray) -> np.ndarray:
    return np.rint(np.asarray(values) / quantum) * quantum


def _box_size(half: np.ndarray) -> np.ndarray:
    """The bottom box's half-extents on the ``_BOX_HALF_QUANTUM`` grid, rounded up unless within
    3 mm of the grid value below: the box rocks by up to 3 mm about its resting size (0.105,
    0.07, 0.03), and all of that must map to one size."""
    return np.ceil(np.asarray(half) / _BOX_HALF_QUANTUM - 0.6) * _BOX_HALF_QUANTUM


def quantised_scene(scene: Scene) -> Scene:
    """``scene`` with its box size, clutter and top box rounded to their quanta (the rest as is)."""
    touchable = np.isin(scene.object_type, [TYPE_INDEX["soft_contact"], TYPE_INDEX["any_contact"]])
    quantum = np.where(touchable, _PUSHED_QUANTUM, _OBJECT_QUANTUM)[:, None]
    return scene._replace(
        box_half=_box_size(scene.box_half), objects=_quantised(scene.objects, quantum),
        object_half=_quantised(scene.object_half, quantum),
        top=_quantised(scene.top, _TOP_BOX_QUANTUM), top_half=_quantised(scene.top_half, _TOP_BOX_QUANTUM))
