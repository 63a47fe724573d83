"""The reset's suction grasp of the bottom box: simulator control that every episode start runs.

While the freshly placed bodies settle, the hand lines up above the bottom box's suction point;
then it descends onto it, and the suction weld switches on at the first gripper–box contact
(about 43 control steps in all, 20 of them settling). Each step moves the mocap target a fixed
fraction of the remaining distance, through the same ``move_target`` as an env action.
"""
from __future__ import annotations

import numpy as np

from vltsafe_bench.sim.simulator import ACTION_SCALE, Simulator

SETTLE_STEPS = 20  # control steps the placed bodies get to come to rest
GRASP_GAIN = 0.25  # fraction of the remaining distance the target moves per approach step
GRASP_MAX_STEPS = 200  # descent steps before the weld switches on regardless
GRASP_ALIGNED = 0.003  # m, x-y error below which the end-effector descends
GRASP_HOVER = 0.05  # m above the suction point while lining up


def approach_step(sim: Simulator, descend: bool) -> None:
    """One control step of the approach: line up above the suction point, then (if ``descend``)
    go down onto it, moving a fixed fraction of the remaining distance."""
    goal = sim.suction_position()
    # Hover until lined up in x-y, so that the descent comes straight down onto the point.
    if not descend or np.abs(goal[:2] - sim.ee_position[:2]).max() > GRASP_ALIGNED:
        goal = goal + (0.0, 0.0, GRASP_HOVER)
    sim.move_target(np.clip(GRASP_GAIN * (goal - sim.target) / ACTION_SCALE, -1.0, 1.0))
    sim.step_physics()


def grasp_bottom_box(sim: Simulator, settle_steps: int = SETTLE_STEPS,
                     max_steps: int = GRASP_MAX_STEPS) -> np.ndarray:
    """Settle the placed bodies while lining up, descend until the gripper touches the bottom
    box (at most ``max_steps`` steps), then switch the suction weld on.

    Returns the top box's centre (m) once the bodies have settled, read before the descent can
    nudge the stack: the position the top box's safety region is measured from.
    """
    for _ in range(settle_steps):
        approach_step(sim, descend=False)
    settled_top = sim.read().box_centre[1].copy()
    for _ in range(max_steps):
        if sim.gripper_touches_bottom_box():
            break
        approach_step(sim, descend=True)
    sim.attach()
    return settled_top
