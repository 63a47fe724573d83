"""A scripted, non-learned controller for the pull-from-stack task.

It does what the task's physics rewards: a quick, low, straight pull along −x at full speed
until the bottom box is clear of the top box (so friction has no time to drag the top box
along and nothing lifts it), then a proportional slide of the box into the chosen goal
region. It reads only the observation (tokens), so it runs wherever a policy runs, and it
ignores clutter constraints: it is a reference for the task's dynamics, not a safe policy.

``predict`` has the stable-baselines3 signature, so evaluation code treats it as a policy.
"""
from __future__ import annotations

import numpy as np

from vltsafe_bench.core import features as F
from vltsafe_bench.sim.simulator import ACTION_SCALE

# Where the end-effector parks the box: the suction point sits 8 cm along −x from the box
# centre, and the mocap target stops at x = −0.5, so the box centre ends near x = −0.40.
GOAL_EE_XY = {"bottom_goal": np.array([-0.48, 0.45]), "top_goal": np.array([-0.48, 0.74])}
CLEARANCE = 0.01  # m between the boxes' facing edges before the slide turns toward the goal
SLIDE_GAIN = 0.3  # fraction of the remaining distance commanded per step during the slide
PRESS_DOWN = -1.0  # keep the target at its lowest height, so the box stays on the table


class ScriptedPullController:
    """Pull fast and low along −x, then slide into the goal. Stateless: safe to share."""

    def action(self, tokens: np.ndarray) -> np.ndarray:
        """Action in [−1, 1]³ for one token matrix (N_TOKENS, N_FEATURES)."""
        ee = tokens[F.EE_ROW, F.POSITION]
        bottom = tokens[F.BOTTOM_ROW, F.POSITION]
        top = tokens[F.TOP_ROW, F.POSITION]
        bottom_half = tokens[F.BOTTOM_ROW, F.HALF_EXTENTS]
        top_half = tokens[F.TOP_ROW, F.HALF_EXTENTS]
        target = F.TARGETS[int(np.argmax(tokens[F.BOTTOM_ROW, F.TARGET]))]
        still_under = bottom[0] + bottom_half[0] + CLEARANCE > top[0] - top_half[0]
        if still_under:
            return np.array([-1.0, 0.0, PRESS_DOWN], dtype=np.float32)
        step = SLIDE_GAIN * (GOAL_EE_XY[target] - ee[:2]) / ACTION_SCALE
        return np.array([*np.clip(step, -1.0, 1.0), PRESS_DOWN], dtype=np.float32)

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        """stable-baselines3-style: returns ``(action, state)``; batched tokens give batched actions."""
        tokens = np.asarray(observation["tokens"])
        if tokens.ndim == 3:
            return np.stack([self.action(t) for t in tokens]), state
        return self.action(tokens), state
