"""Tracking and the policy: the planner's action for one token matrix, behind ``predict``.

The mocap target leads the end-effector by about ``LAG_S`` times its velocity, so a desired
velocity becomes the target step ``((LAG_S + DT) v* - LAG_S v_ee) / ACTION_SCALE``.
"""
from __future__ import annotations

import numpy as np

from vltsafe_bench.envs.pull_from_stack import DT
from vltsafe_bench.planner.config import DEFAULT_CONFIG, PlannerConfig
from vltsafe_bench.planner.field import scene_field
from vltsafe_bench.planner.follow import start_node, transfer_velocity
from vltsafe_bench.planner.pull import pull_direction
from vltsafe_bench.planner.scene import scene_from_tokens, under_top_box
from vltsafe_bench.sim.simulator import ACTION_SCALE

NO_PULL_ACTION = (0.0, 0.0, -1.0)
"""The planner's action under the top box when no pull-out frees the box: stay put, pressed down."""
NO_PLAN = (float("nan"),) * 3
"""The answer of an abstaining planner (``PlannerConfig.abstain``) where it has no plan."""

LAG_S = 0.04
"""How far (s) the mocap target leads the end-effector per unit of its velocity (fitted on
training-range seeds: target − ee ≈ 0.04 s × v_ee, residual about 1 cm)."""


def action_for_velocity(velocity: np.ndarray, ee_velocity: np.ndarray, press_down: bool,
                        lag_feedback: float = 1.0) -> np.ndarray:
    """Target step (action in [−1, 1]³) that makes the end-effector move at ``velocity`` (m/s).

    In steady motion the target leads the end-effector by ``LAG_S * v``; so the next target is
    put at ``ee + (LAG_S + DT) v*`` from the estimated current one at ``ee + LAG_S v_ee``.
    ``press_down`` keeps the target at its lowest height (the box stays on the table).
    """
    lag = lag_feedback * LAG_S
    step = ((lag + DT) * np.asarray(velocity) - lag * np.asarray(ee_velocity)) / ACTION_SCALE
    action = np.clip(step, -1.0, 1.0)
    if press_down:
        action[2] = -1.0
    return action.astype(np.float32)


def planner_action(tokens: np.ndarray, token_mask: np.ndarray | None = None,
                   config: PlannerConfig = DEFAULT_CONFIG) -> np.ndarray:
    """The planner's action (float32 (3,) in [−1, 1]) for one token matrix ``(N_TOKENS, N_FEATURES)``;
    :data:`NO_PLAN` where it has none and ``config.abstain`` is set."""
    scene = scene_from_tokens(tokens, token_mask)
    if under_top_box(scene, config.pull_clearance):
        field, _ = scene_field(scene, include_top_box=False, config=config)
        direction = pull_direction(scene, field, config)
        if direction is None:  # every pull would hit something: stay put
            return np.array(NO_PLAN if config.abstain else NO_PULL_ACTION, dtype=np.float32)
        return np.array([*(config.pull_speed * direction), -1.0], dtype=np.float32)
    field, obstacles = scene_field(scene, include_top_box=True, config=config)
    if config.abstain and start_node(field, scene.box, config) is None:
        return np.array(NO_PLAN, dtype=np.float32)
    velocity, press = transfer_velocity(scene, field, obstacles, config)
    return action_for_velocity(velocity, scene.ee_velocity, press, config.lag_feedback)


class PlannerPolicy:
    """The ``planner`` method: :func:`planner_action` behind the stable-baselines3 ``predict``.

    Stateless (``state`` is passed through untouched), so one instance may serve many envs.
    """

    def __init__(self, config: PlannerConfig = DEFAULT_CONFIG):
        self.config = config

    def action(self, tokens: np.ndarray, token_mask: np.ndarray | None = None) -> np.ndarray:
        return planner_action(tokens, token_mask, self.config)

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        """Returns ``(action, state)``: ``(3,)`` for one observation, ``(B, 3)`` for batched tokens."""
        tokens = np.asarray(observation["tokens"])
        mask = observation.get("token_mask") if hasattr(observation, "get") else None
        mask = None if mask is None else np.asarray(mask)
        if tokens.ndim == 3:
            masks = [None] * len(tokens) if mask is None else mask
            return np.stack([self.action(t, m) for t, m in zip(tokens, masks)]), state
        return self.action(tokens, mask), state
