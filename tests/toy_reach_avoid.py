"""A 2-D reach-avoid problem with an exactly computable answer, to check ReachAvoidDDPG.

A point in the square [-1, 1]^2 drifts in +x by ``DRIFT`` per step and steers in y by at most
``DRIFT`` per step (action ``u`` in [-1, 1]). It must reach the target disc without touching the
obstacle disc or leaving the square. Because the drift cannot be stopped, many free states are
doomed (too far off in y, or too close behind the obstacle), so the reach-avoid set is a real
subset of the free space and a critic that only learned ``g`` would get it wrong.

Margins follow the benchmark's convention (metres-like units, positive is good):
``l = R_TARGET - |p - C_TARGET|``; ``g = min(|p - C_OBSTACLE| - R_OBSTACLE, 1 - |y|, 1 - x)``.
The env reports them in ``info["l_x"]``/``info["g_x"]`` for the state it returns, like the
benchmark env, with ``info["outcome"]`` (running, success, object_fail for the obstacle,
out_of_bounds), and terminates on ``l > 0`` (success) or ``g < 0`` (failure).

:func:`reach_avoid_value_iteration` solves the undiscounted (gamma = 1) or discounted
reach-avoid Bellman equation on a grid with bilinear interpolation and a fine action grid; its
zero superlevel set is the ground-truth reach-avoid set.
"""
from __future__ import annotations

import gymnasium as gym
import numpy as np

DRIFT = 0.2
C_TARGET = np.array([0.6, 0.0])
R_TARGET = 0.25
C_OBSTACLE = np.array([0.0, 0.0])
R_OBSTACLE = 0.3
MAX_EPISODE_STEPS = 20


def target_margin(p: np.ndarray) -> np.ndarray:
    """``l`` of points ``p`` (..., 2): positive inside the target disc."""
    return R_TARGET - np.linalg.norm(p - C_TARGET, axis=-1)


def safety_margin(p: np.ndarray) -> np.ndarray:
    """``g`` of points ``p`` (..., 2): negative inside the obstacle or outside the square."""
    obstacle = np.linalg.norm(p - C_OBSTACLE, axis=-1) - R_OBSTACLE
    return np.minimum(obstacle, np.minimum(1.0 - np.abs(p[..., 1]), 1.0 - p[..., 0]))


def dynamics(p: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Next point for points ``p`` (..., 2) and actions ``u`` (...,) clipped to [-1, 1]."""
    x, y = np.broadcast_arrays(p[..., 0] + DRIFT, p[..., 1] + DRIFT * np.clip(u, -1.0, 1.0))
    return np.stack([x, y], axis=-1)


class PointReachAvoidEnv(gym.Env):
    """The toy problem as a Gymnasium env with a Dict observation ``{"state": (x, y)}``."""

    def __init__(self):
        self.observation_space = gym.spaces.Dict({"state": gym.spaces.Box(-1.5, 1.5, (2,), np.float32)})
        self.action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
        self._p = np.zeros(2)
        self._t = 0

    def _obs_info(self):
        l, g = float(target_margin(self._p)), float(safety_margin(self._p))
        outcome = "running"
        if g < 0:
            outside = np.abs(self._p[1]) > 1.0 or self._p[0] > 1.0
            outcome = "out_of_bounds" if outside else "object_fail"
        elif l > 0:
            outcome = "success"
        return {"state": self._p.astype(np.float32)}, {"l_x": l, "g_x": g, "outcome": outcome}

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        while True:  # uniform over the non-terminal states
            p = self.np_random.uniform(-1.0, 1.0, size=2)
            if target_margin(p) <= 0 and safety_margin(p) >= 0:
                break
        self._p, self._t = p, 0
        return self._obs_info()

    def step(self, action):
        self._p = dynamics(self._p, float(np.asarray(action).reshape(-1)[0]))
        self._t += 1
        obs, info = self._obs_info()
        terminated = info["l_x"] > 0 or info["g_x"] < 0
        truncated = not terminated and self._t >= MAX_EPISODE_STEPS
        return obs, min(info["l_x"], info["g_x"]), terminated, truncated, info


def grid(n: int = 101) -> tuple[np.ndarray, np.ndarray]:
    """Axis coordinates and the (n, n, 2) grid of points, indexed [ix, iy]."""
    axis = np.linspace(-1.0, 1.0, n)
    return axis, np.stack(np.meshgrid(axis, axis, indexing="ij"), axis=-1)


def _interpolate(values: np.ndarray, axis: np.ndarray, p: np.ndarray, outside: np.ndarray) -> np.ndarray:
    """Bilinear interpolation of grid ``values`` at points ``p``; ``outside`` where p leaves the grid."""
    h = axis[1] - axis[0]
    fx = (p[..., 0] - axis[0]) / h
    fy = (p[..., 1] - axis[0]) / h
    inside = (fx >= 0) & (fx <= len(axis) - 1) & (fy >= 0) & (fy <= len(axis) - 1)
    ix = np.clip(np.floor(fx).astype(int), 0, len(axis) - 2)
    iy = np.clip(np.floor(fy).astype(int), 0, len(axis) - 2)
    wx, wy = np.clip(fx - ix, 0, 1), np.clip(fy - iy, 0, 1)
    v = (values[ix, iy] * (1 - wx) * (1 - wy) + values[ix + 1, iy] * wx * (1 - wy)
         + values[ix, iy + 1] * (1 - wx) * wy + values[ix + 1, iy + 1] * wx * wy)
    return np.where(inside, v, outside)


def reach_avoid_value_iteration(n: int = 101, gamma: float = 1.0, n_actions: int = 41,
                                tol: float = 1e-7, max_iter: int = 500) -> tuple[np.ndarray, np.ndarray]:
    """Reach-avoid value on the grid, and the grid points; ``value > 0`` is the reach-avoid set.

    Terminal states (``l > 0`` or ``g < 0``) keep ``min(l, g)``, as in ReachAvoidDDPG's backup;
    the other states iterate ``V = (1-gamma) min(l, g) + gamma min(g, max(l, max_u V(f(s, u))))``.
    """
    axis, points = grid(n)
    l, g = target_margin(points), safety_margin(points)
    terminal = (l > 0) | (g < 0)
    u = np.linspace(-1.0, 1.0, n_actions)
    nxt = dynamics(points[:, :, None, :], u[None, None, :])  # (n, n, n_actions, 2)
    outside = np.minimum(target_margin(nxt), safety_margin(nxt))  # leaving the grid = leaving the square
    value = np.minimum(l, g)
    for _ in range(max_iter):
        best = _interpolate(value, axis, nxt, outside).max(axis=-1)
        new = (1 - gamma) * np.minimum(l, g) + gamma * np.minimum(g, np.maximum(l, best))
        new = np.where(terminal, np.minimum(l, g), new)
        if np.max(np.abs(new - value)) < tol:
            return new, points
        value = new
    return value, points
