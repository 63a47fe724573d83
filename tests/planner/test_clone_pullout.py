"""scripts/clone_pullout.py: the angle between pulls, and its report on a tiny openings set."""
import importlib.util
from pathlib import Path

import numpy as np
import pytest

_spec = importlib.util.spec_from_file_location("clone_pullout",
                                               Path(__file__).parents[2] / "scripts" / "clone_pullout.py")
clone_pullout = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(clone_pullout)


def test_the_angle_between_pulls_is_unsigned_and_wraps_at_180_degrees():
    first = np.array([[1.0, 0.0, -1.0], [-1.0, 0.01, 0.0], [0.0, 2.0, 0.0]])
    second = np.array([[0.0, 1.0, 1.0], [-1.0, -0.01, 0.0], [0.0, 1.0, 0.0]])
    assert clone_pullout.angle_between(first, second) == pytest.approx([90.0, np.degrees(0.02), 0.0], abs=1e-3)


def test_the_report_has_the_planner_and_one_line_per_head(tmp_path, capsys):
    from vltsafe_bench.demonstrations import collect_openings, save_demonstrations

    openings = collect_openings("VLTSafe/RandomConst-N2-v0", count=6, workers=1, progress=False,
                                options=(("lag_feedback", 0.5),))
    save_demonstrations(openings, tmp_path / "openings")
    assert clone_pullout.main([str(tmp_path / "openings"), "--modes", "1", "2", "--steps", "3", "--scenes", "2"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[1].startswith("planner: safe pull in ")
    assert [line.split(":")[0] for line in lines[2:]] == ["actor_modes 1", "actor_modes 2"]
    for line in lines[1:]:
        assert float(line.split("safe pull in ")[1].split(",")[0]) in {0.0, 0.5, 1.0}  # a share of two scenes
    with pytest.raises(SystemExit, match="overlap"):
        clone_pullout.main([str(tmp_path / "openings"), "--first", "149999", "--scenes", "2"])
