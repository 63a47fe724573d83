"""scripts/pull_slack.py: turning a pull in the table plane, and its report on a few scenes."""
import importlib.util
from pathlib import Path

import numpy as np
import pytest

_spec = importlib.util.spec_from_file_location("pull_slack", Path(__file__).parents[2] / "scripts" / "pull_slack.py")
pull_slack = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(pull_slack)


def test_a_pull_is_turned_counter_clockwise_by_positive_degrees():
    assert pull_slack.turned(np.array([-1.0, 0.0]), 90.0) == pytest.approx([0.0, -1.0], abs=1e-12)
    assert pull_slack.turned(np.array([0.6, 0.8]), -30.0) == pytest.approx(
        [0.6 * np.cos(np.pi / 6) + 0.8 * np.sin(np.pi / 6), 0.8 * np.cos(np.pi / 6) - 0.6 * np.sin(np.pi / 6)])


def test_the_report_has_a_share_per_demonstrator_and_angle(capsys):
    assert pull_slack.main(["--scenes", "2", "--angles", "0", "12"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[1].split()[-2:] == ["0°", "12°"]
    rows = lines[2:]
    names = ("planner, half lag feedback", "cpu recipe's")
    assert len(rows) == 2 and all(row.startswith(name) for row, name in zip(rows, names))
    for row in rows:
        assert {float(v) for v in row.split()[-2:]} <= {0.0, 0.5, 1.0}  # shares of two scenes
