"""A privileged planner for the pull-from-stack task (method ``planner``).

Privileged: it reads the exact positions, sizes and *observed* constraint types in the tokens, as
no policy could from pixels; it never touches the simulator. It is a reference for what a
constraint-aware controller can reach, not a learned method.

Pure: the action is a function of the current observation only (no memory between steps), so it
can label arbitrary states (DAgger) and run on a batch. It replans every step:

1. **Pull-out**, while the bottom box is still under the top box: a quick, low, straight pull, as
   the scripted controller does, along the best direction of a fan from +y through −x to −y. A
   direction counts as safe if the box's footprint, swept from here to where it clears the top
   box plus a braking distance, keeps clear of every object it may not touch at speed; the safe
   one with the shortest pull plus cost-to-go from its end wins. With none safe the box stays
   put (a timeout rather than a violation).
2. **Transfer**: descent of a cost-to-go field to the goal region. The field is a Dijkstra
   shortest-path cost on a 1 cm grid of box-centre positions in three height layers: on the
   table, a low hover (still inside the goal's height band) and a cruise height above every
   object that may be passed over. A rectangle per object (the object's footprint grown by the
   box's, the 5 mm threshold and a margin) blocks the layers below the object's top for
   ``no_contact`` objects and every layer for ``no_over`` ones (their margin is the footprint
   clearance); ``soft_contact`` and ``any_contact`` objects may be entered, slowly and at a
   cost; after the pull-out the top box is avoided too. Lifting costs its height plus a fixed
   penalty, so the box stays on the table unless lifting is the only or the shorter way. The
   box lifts in place before it moves into a cell that needs the height, steers at the farthest
   waypoint in sight, and slows down near obstacles.
3. **Tracking**: the mocap target leads the end-effector by about ``LAG_S`` times its velocity, so
   a desired velocity becomes the target step ``((LAG_S + DT) v* - LAG_S v_ee) / ACTION_SCALE``.

The field depends on the obstacles and the target only, not on where the box is, so it is
memoised (``FIELD_CACHE`` scenes) on a quantised copy of them; it is always computed from that
quantised copy, so the cache never changes an action, it only saves recomputing the field while
the clutter stands still.

Modules, each importing only those above it: ``config`` (:class:`PlannerConfig`), ``scene`` (the
token reading, the obstacle rectangles and the quantised copy), ``field`` (the grid and the
memoised cost-to-go field), ``follow`` (the transfer velocity), ``pull`` (the pull-out direction)
and ``policy`` (tracking, :func:`planner_action`, :class:`PlannerPolicy`).

Public API: :class:`PlannerPolicy` (``predict`` with the stable-baselines3 signature, one
observation or a batch), :func:`planner_action` (one token matrix), :class:`PlannerConfig`, and
the pure pieces :func:`scene_from_tokens`, :func:`obstacles_of`, :func:`cost_to_go`,
:func:`scene_field`, :func:`start_node`, :func:`planned_path`, :func:`pull_direction`; and the
grid's constants and the finer pieces that tests and ``scripts/bench_planner.py`` use.
"""
from vltsafe_bench.planner.config import DEFAULT_CONFIG, PlannerConfig
from vltsafe_bench.planner.field import (
    CRUISE,
    FIELD_CACHE,
    GRID_STEP,
    GRID_X,
    GRID_Y,
    HOVER,
    N_LAYERS,
    SUCTION_OFFSET_X,
    TABLE,
    Field,
    cost_to_go,
    layer_heights,
    layer_margins,
    scene_field,
)
from vltsafe_bench.planner.field import _cached_field as _cached_field
from vltsafe_bench.planner.follow import _cell as _cell
from vltsafe_bench.planner.follow import current_layer, in_sight, planned_path, start_node, transfer_velocity
from vltsafe_bench.planner.policy import (
    LAG_S,
    NO_PLAN,
    NO_PULL_ACTION,
    PlannerPolicy,
    action_for_velocity,
    planner_action,
)
from vltsafe_bench.planner.pull import pull_direction
from vltsafe_bench.planner.scene import Obstacles, Scene, obstacles_of, scene_from_tokens, under_top_box

# ``_cached_field`` and ``_cell`` (imported ``as`` themselves: re-exported) stay private, but
# reachable here as before the split: the tests and scripts/bench_planner.py clear and count the
# memo, and the tests look up a point's grid cell.
__all__ = ["PlannerConfig", "PlannerPolicy", "Scene", "Obstacles", "Field", "planner_action",
           "scene_from_tokens", "obstacles_of", "cost_to_go", "scene_field", "start_node",
           "planned_path", "pull_direction", "GRID_X", "GRID_Y",
           # the constants and finer pieces
           "DEFAULT_CONFIG", "LAG_S", "NO_PLAN", "NO_PULL_ACTION",
           "SUCTION_OFFSET_X", "GRID_STEP", "N_LAYERS", "TABLE", "HOVER", "CRUISE",
           "FIELD_CACHE", "under_top_box", "layer_heights", "layer_margins", "current_layer", "in_sight",
           "transfer_velocity", "action_for_velocity"]
