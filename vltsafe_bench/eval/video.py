"""Rollout videos: one episode of any policy on any seed, as a GIF (pillow) or an MP4 (ffmpeg).

Frames are ``env.render()`` of an env made with ``render_mode="rgb_array"``: the reset state,
then the state after every step. The episode is the same one :func:`evaluate` scores for that
seed (rendering does not touch the simulation), and its record is returned beside the file.

The format, its writer and the output folder are checked before the first frame is rendered
(rendering an episode on a CPU takes minutes), by :func:`check_video_path`. MP4 goes through
imageio's ffmpeg plugin with the ffmpeg binary that the ``imageio-ffmpeg`` dependency ships.

Playback speed is ``fps``: the env steps at 100 Hz (``env.metadata["render_fps"]``), so the
default 20 fps plays five times slower than real time. GIF stores frame delays in hundredths of
a second and many players stretch delays under 20 ms, so for real time (fps 100) write MP4.
"""
from __future__ import annotations

import math
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from vltsafe_bench.eval.policies import Policy, PolicySpec
from vltsafe_bench.eval.records import EpisodeRecord
from vltsafe_bench.eval.rollout import EnvConfig, resolve_env, run_episode
from vltsafe_bench.files import write_file_atomic

__all__ = ["DEFAULT_FPS", "check_video_path", "record_rollout"]

_FORMATS = (".gif", ".mp4")
DEFAULT_FPS = 20.0


def check_video_path(path: str | os.PathLike, fps: float = DEFAULT_FPS) -> Path:
    """``path`` as a ``Path`` once its format can be written: raises before anything is rendered.

    Raises:
        ValueError: a suffix other than ``.gif`` / ``.mp4``, or ``fps`` not a positive number.
        ImportError: ``.mp4`` without a usable ffmpeg (the ``imageio-ffmpeg`` package).
    """
    path = Path(path)
    if path.suffix.lower() not in _FORMATS:
        raise ValueError(f"video path {path} must end in one of {list(_FORMATS)}")
    if isinstance(fps, bool) or not isinstance(fps, (int, float)) or not math.isfinite(fps) or fps <= 0:
        raise ValueError(f"fps must be a positive number, got {fps!r}")
    if path.suffix.lower() == ".mp4":
        try:
            import imageio_ffmpeg

            imageio_ffmpeg.get_ffmpeg_exe()
        except (ImportError, RuntimeError) as error:
            raise ImportError(f"writing {path} needs ffmpeg from the imageio-ffmpeg package "
                               f"(pip install imageio-ffmpeg), or write a .gif: {error}") from error
    return path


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
                   path: str | os.PathLike, fps: float = DEFAULT_FPS, max_steps: int | None = None,
                   **render_kwargs: Any) -> tuple[Path, EpisodeRecord]:
    """Roll out ``policy`` from ``reset(seed=seed)`` and write the frames to ``path``.

    ``fps`` is the playback rate (frames per second; see the module docstring). ``max_steps``
    cuts the episode short (for a quick look; the record then says ``timeout`` if the episode
    had not ended). ``render_kwargs`` go to the env (``camera_name``, ``width``, ``height``).
    Rendering costs far more than physics on a CPU; a bad path, format or fps fails first.

    Returns:
        ``(path, record)``: the written file and the episode's record.
    """
    import imageio.v3 as iio

    path = check_video_path(path, fps)
    config = resolve_env(env)
    records: list[EpisodeRecord] = []

    def render_into(tmp: Path) -> None:
        live = config.make(render_mode="rgb_array", **render_kwargs)
        loaded = policy.load() if isinstance(policy, PolicySpec) else policy
        try:
            recorder = _RenderingEnv(live)
            records.append(run_episode(recorder, loaded, seed, max_steps=max_steps, env_id=config.id))
        finally:
            live.close()
        if path.suffix.lower() == ".gif":
            iio.imwrite(tmp, np.stack(recorder.frames), plugin="pillow", duration=1000.0 / fps, loop=0)
        else:
            iio.imwrite(tmp, np.stack(recorder.frames), plugin="FFMPEG", fps=fps)

    # The temporary file is made before rendering, so an unwritable folder fails first.
    write_file_atomic(path, render_into)
    return path, records[0]
