"""Rollout videos: one episode of any policy on any seed, as a GIF (or MP4 with imageio-ffmpeg).

Frames are ``env.render()`` of an env made with ``render_mode="rgb_array"``: the reset state,
then the state after every step. The episode is the same one :func:`evaluate` scores for that
seed (rendering does not touch the simulation), and its record is returned beside the file.
"""
from __future__ import annotations

import os
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from vltsafe_bench.eval.policies import Policy, PolicySpec
from vltsafe_bench.eval.records import EpisodeRecord
from vltsafe_bench.eval.rollout import EnvConfig, resolve_env, run_episode

__all__ = ["record_rollout"]

_FORMATS = (".gif", ".mp4")


class _RenderingEnv:
    """Forwards to the env and keeps a frame after reset and after every step."""

    def __init__(self, env):
        self.env, self.frames = env, []
        self.spec = env.spec

    def _grab(self) -> None:
        frame = self.env.render()
        if frame is None:
            raise RuntimeError("env.render() returned None; the env must support render_mode='rgb_array'")
        self.frames.append(np.asarray(frame, dtype=np.uint8))

    def reset(self, **kwargs):
        out = self.env.reset(**kwargs)
        self._grab()
        return out

    def step(self, action):
        out = self.env.step(action)
        self._grab()
        return out


def record_rollout(policy: Policy | PolicySpec, env: str | Mapping[str, Any] | EnvConfig, seed: int,
                   path: str | os.PathLike, fps: float = 20.0,
                   max_steps: int | None = None) -> tuple[Path, EpisodeRecord]:
    """Roll out ``policy`` from ``reset(seed=seed)`` and write the frames to ``path``.

    ``max_steps`` cuts the episode short (for a quick look; the record then says ``timeout``
    if the episode had not ended). Rendering costs far more than physics on a CPU.

    Returns:
        ``(path, record)``: the written file and the episode's record.
    """
    import imageio.v3 as iio

    path = Path(path)
    if path.suffix.lower() not in _FORMATS:
        raise ValueError(f"video path {path} must end in one of {list(_FORMATS)}")
    config = resolve_env(env)
    live = config.make(render_mode="rgb_array")
    policy = policy.load() if isinstance(policy, PolicySpec) else policy
    try:
        recorder = _RenderingEnv(live)
        record = run_episode(recorder, policy, seed, max_steps=max_steps, env_id=config.id)
    finally:
        live.close()
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=path.suffix, dir=path.parent)
    os.close(fd)
    try:
        if path.suffix.lower() == ".gif":
            iio.imwrite(tmp, np.stack(recorder.frames), duration=1000.0 / fps, loop=0)
        else:
            iio.imwrite(tmp, np.stack(recorder.frames), fps=fps)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path, record
