"""The planner's settings: margins, speeds, times and costs (one frozen dataclass)."""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class PlannerConfig:
    """Margins (m), speeds (m/s), times (s) and costs of the planner, tuned on training-range seeds."""

    # --- the field: where the box may be
    hard_margin: float = 0.005
    """Clearance (m) always kept beyond the 5 mm contact threshold (covers the grid's corner cuts)."""
    comfort_margin: float = 0.015
    """Below this clearance (m) a path costs ``tight_weight`` more: tight gaps are for scenes with
    no other way."""
    tight_weight: float = 6.0
    near_range: float = 0.05
    """Within this distance (m) of a blocking obstacle a path costs more ..."""
    near_weight: float = 2.0
    """... up to ``1 + near_weight`` times its length at the obstacle."""
    soft_weight: float = 3.0
    """A path through a ``soft_contact`` object's rectangle costs ``1 + soft_weight`` times more."""
    push_weight: float = 1.0
    """The same for an ``any_contact`` object: pushing it is allowed, but it may jam the box."""
    hover_height: float = 0.12
    """Box-centre height (m) of the hover layer: low enough to count as inside the goal (< 0.13 m)."""
    hover_margin: float = 0.004
    """Height (m) kept above an object's top plus the threshold when hovering over it (the hover
    band below the goal's top is narrow, and a hovering box holds its height well)."""
    cruise_margin: float = 0.015
    """The same at cruise height, where the box may still be settling from the lift."""
    lift_penalty: float = 0.15
    """Fixed cost (m of path) of leaving the table, so the box lifts only when it pays."""
    vertical_weight: float = 1.0
    """Cost per metre of height change, relative to a metre of horizontal path."""
    lag_feedback: float = 1.0
    """Share of the end-effector's lag that the action makes up for (1: the target is put where the
    lag needs it; 0: the target simply moves at the desired velocity, a smoother action that
    rounds corners by up to ``LAG_S`` times the speed)."""
    goal_inset: float = 0.004
    """How far (m) inside the goal region's faces the field's goal cells lie."""
    top_box_margin: float = 0.002
    """Clearance (m) kept from the fallen top box (touching it is no violation, pushing it far is)."""
    abstain: bool = False
    """Where there is no plan (no pull-out frees the box, or no path leads to the goal), answer NaN
    instead of the hold-still fallback. For labelling a learner's states: the fallback is a way to
    time out safely, not a demonstration, and a learner that clones it learns to stand still."""

    # --- the pull-out
    pull_speed: float = 0.7
    """Action magnitude of the pull-out (0.02 m per step per unit): fast enough not to drag the top box."""
    pull_clearance: float = 0.01
    """Footprint gap (m) to the top box at which the pull-out ends."""
    pull_margin: float = 0.004
    """Clearance (m) beyond the threshold that the pull-out's swept footprint keeps from objects."""
    pull_wide_margin: float = 0.0
    """A wider clearance (m) that the pull-out keeps where some direction allows it, falling back to
    ``pull_margin`` where none does (0: no preference). Slack for a learner that imitates the pull
    only roughly."""
    drag_reserve: float = 0.0
    """Room (a share of the pull's remaining release distance) that a pull-out is preferred to
    leave between its release point and the end of the end-effector's reach (0: no preference).
    Friction drags the top box along by 12-13 % of the pull, which moves the release point out;
    a pull that reaches the workspace's edge still under the top box turns back, dragging the top
    box along or lifting the box with it (a ``stack_fail``)."""
    pull_angle_margin: float = 0.0
    """Angle (degrees) by which a pull-out is preferred to be able to turn either way and still be
    safe (0: no preference). The cheapest safe pull often runs along the edge of the safe
    directions, parallel to an object beside the box: a learner that pulls a few degrees off it
    touches the object. Needs a ``fan_step_deg`` finer than the safe window it is to find."""
    brake_distance: float = 0.025
    """How far (m) the box runs on after the pull-out ends while it brakes."""
    soft_pull_distance: float = 0.015
    """A pull-out may start touching a ``soft_contact`` object, but must be clear of it by the pull
    margin after this distance (m), while the box is still slower than 1 m/s (the object may lean
    after the box, pushed by the dragged top box)."""
    pull_turn_weight: float = 2.0
    """Cost (m per m/s) of pulling at an angle to the box's current motion (keeps the choice steady)."""
    fan_step_deg: float = 10.0
    """Angle (degrees) between the pull-out directions tried, from +y through −x to −y."""
    fan_overhang_deg: float = 10.0
    """How far (degrees) the fan reaches past ±y toward +x: a few centimetres of +x motion still
    keep the gripper off the top box, and they open the gap to an object beside the box."""

    # --- following the field
    lookahead: float = 0.08
    """Path length (m) ahead of the box within which it steers at the farthest point in sight."""
    fast_speed: float = 1.0
    """Box speed (m/s) far from obstacles."""
    slow_speed: float = 0.12
    """Box speed (m/s) at the hard margin."""
    clearance_time: float = 0.05
    """Speed = clearance / clearance_time (s) between those two: the lag rounds corners by about
    ``LAG_S * speed``, which must stay inside the clearance."""
    soft_speed: float = 0.4
    """Box speed (m/s) at an object it may touch (``soft_contact`` touching is allowed below 1 m/s;
    ``any_contact`` objects are pushed gently too, so that they are not thrown about)."""
    stop_time: float = 0.12
    """Time constant (s) of the approach to a point where the box must stop (to lift)."""
    stop_to_descend: bool = False
    """Approach the place where the path goes down as one where it climbs (decelerate and stop
    there, then change height): a box that runs on over a descent one cell wide overshoots it,
    turns back and can keep doing so until the time runs out. (A learner cloned on such a
    demonstrator learnt to stop and hang above the goal: the vltsafe preset's notes, ``cpu-ed920e``.)"""
    descent_capture: float = 0.0
    """Distance (m) from the next cell of the path within which a descent there already starts
    (0: only a descent at the box's own cell). The box cannot always reach a cell's centre: at the
    workspace's edge the suction holds it 3-5 mm short of the edge cells, and sitting on the
    boundary between two cells the descent is commanded on one step and not on the next (a
    learner cloned on those labels hung at cruise height over the goal)."""
    settle_on_own_cell: bool = False
    """Where the box steers at the centre of its own cell (the path goes up or down right there),
    approach it as a stop (speed at most distance / ``stop_time``) instead of heading there at the
    cell's speed: a point millimetres away otherwise gets the full speed in its direction, which
    turns from step to step as the box passes it, and for good at the workspace's edge, where the
    box cannot reach the edge cells' centres (a learner's rollouts hang there, at cruise height
    beside the goal, while the labels flip: the vltsafe preset's notes, ``cpu-04ab24``). No preset
    uses it: as the VLTSafe demonstrator and labeller it made no better actors (``cpu-5831f9``)."""
    height_lead: float = 0.004
    """Commanded height (m) above a layer, so that the box settles inside it."""
    layer_tolerance: float = 0.002
    """The box counts as in the hover layer from this far (m) below its height; in the cruise
    layer from ``cruise_margin - 0.005`` below (so that it stays there while the layer's height
    moves with the quantised box size)."""
    vertical_speed: float = 1.0
    """Largest vertical speed (m/s) commanded."""
    vertical_time: float = 0.05
    """Time constant (s) of the height control."""
    escape_radius: float = 0.06
    """Radius (m) searched for a reachable cell when the box's own cell is blocked."""


DEFAULT_CONFIG = PlannerConfig()
