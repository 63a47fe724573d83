"""Render options (width, height, camera_name) and rollout videos (fps, formats, early checks)."""
import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import vltsafe_bench  # noqa: F401 - registers the ids
from vltsafe_bench.eval import video
from vltsafe_bench.runs.commands import main as commands_main
from vltsafe_bench.scripted import ScriptedPullController


def make(**kwargs):
    return gym.make("VLTSafe/RandomConst-N4-v0", render_mode="rgb_array", **kwargs)


def test_default_render_is_256_square_front():
    env = make()
    env.reset(seed=0)
    frame = env.render()
    unwrapped = env.unwrapped
    assert (unwrapped.width, unwrapped.height, unwrapped.camera_name) == (256, 256, "front")
    np.testing.assert_array_equal(frame, unwrapped.sim.render("front", 256, 256))
    env.close()


def test_width_height_and_camera():
    env = make(width=48, height=30, camera_name="side")
    env.reset(seed=0)
    side = env.render()
    assert side.shape == (30, 48, 3) and side.dtype == np.uint8
    front = make(width=48, height=30)
    front.reset(seed=0)
    assert not np.array_equal(side, front.render())
    env.close()
    front.close()


def test_pictures_wider_than_the_default_offscreen_buffer():
    env = make(width=700, height=24)  # MuJoCo's offscreen buffer is 640 x 480 unless raised
    env.reset(seed=0)
    assert env.render().shape == (24, 700, 3)
    env.close()


def test_render_check_of_gymnasium():
    env = make(width=32, height=32)
    check_env(env.unwrapped)
    env.close()


def test_bad_render_options_name_the_valid_choices():
    with pytest.raises(ValueError, match=r"unknown camera_name 'top'; valid choices: front, side"):
        make(camera_name="top")
    for key, value in (("width", 0), ("height", -3), ("width", 2.5), ("height", True)):
        with pytest.raises(ValueError, match=f"{key} must be a positive integer"):
            make(**{key: value})


def test_gif_plays_at_the_chosen_fps(tmp_path):
    from PIL import Image

    path, record = video.record_rollout(ScriptedPullController(), "VLTSafe/RandomConst-N4-v0", 1,
                                        tmp_path / "ep.gif", fps=25, max_steps=3, width=32, height=32)
    with Image.open(path) as gif:
        assert gif.n_frames == record.length + 1 and 1 <= record.length <= 3
        assert gif.info["duration"] == 40  # ms per frame
        assert gif.size == (32, 32)


def test_mp4_works_out_of_the_box(tmp_path):
    import imageio.v3 as iio

    path, record = video.record_rollout(ScriptedPullController(), "VLTSafe/RandomConst-N4-v0", 1,
                                        tmp_path / "ep.mp4", fps=50, max_steps=3, width=64, height=48,
                                        camera_name="side")
    meta = iio.immeta(path, plugin="FFMPEG")
    assert meta["fps"] == 50 and meta["size"] == (64, 48)
    assert iio.imread(path, plugin="FFMPEG").shape[0] == record.length + 1


def _no_rollout(*args, **kwargs):
    raise AssertionError("frames were rendered before the video writer was checked")


@pytest.mark.parametrize("name, fps, error, match", [
    ("ep.avi", 20, ValueError, r"must end in one of \['.gif', '.mp4'\]"),
    ("ep.gif", 0, ValueError, "fps must be a positive number"),
    ("ep.gif", float("nan"), ValueError, "fps must be a positive number"),
])
def test_bad_video_options_fail_before_rendering(tmp_path, monkeypatch, name, fps, error, match):
    monkeypatch.setattr(video, "run_episode", _no_rollout)
    with pytest.raises(error, match=match):
        video.record_rollout(ScriptedPullController(), "VLTSafe/RandomConst-N4-v0", 1, tmp_path / name, fps=fps)
    assert list(tmp_path.iterdir()) == []


def test_mp4_without_ffmpeg_fails_before_rendering(tmp_path, monkeypatch):
    monkeypatch.setitem(__import__("sys").modules, "imageio_ffmpeg", None)  # as if not installed
    monkeypatch.setattr(video, "run_episode", _no_rollout)
    with pytest.raises(ImportError, match="imageio-ffmpeg"):
        video.record_rollout(ScriptedPullController(), "VLTSafe/RandomConst-N4-v0", 1, tmp_path / "ep.mp4")
    assert list(tmp_path.iterdir()) == []


def test_cli_record_fps_and_camera(tmp_path, monkeypatch, capsys):
    calls = {}

    def fake_record(spec, env, seed, path, fps, max_steps, camera_name):
        calls.update(fps=fps, camera_name=camera_name, path=path)
        raise SystemExit(0)

    monkeypatch.setattr(video, "record_rollout", fake_record)
    cell = ["evaluate", "--method", "scripted", "--domain", "RandomConst", "--n-objects", "4", "--record-only"]
    with pytest.raises(SystemExit):
        commands_main(cell + ["--record", str(tmp_path / "ep.gif"), "--record-fps", "12.5", "--record-camera", "side"])
    assert calls == {"fps": 12.5, "camera_name": "side", "path": str(tmp_path / "ep.gif")}
    # a bad format is refused with exit code 2 and a message, before anything runs
    monkeypatch.setattr(video, "record_rollout", _no_rollout)
    assert commands_main(cell + ["--record", str(tmp_path / "ep.webm")]) == 2
    assert "must end in one of" in capsys.readouterr().err
