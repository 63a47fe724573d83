"""scripts/diagnose_failures.py: the phase of a failing state, and its report on a scene."""
import importlib.util
from pathlib import Path

import numpy as np
import pytest

_spec = importlib.util.spec_from_file_location(
    "diagnose_failures", Path(__file__).parents[2] / "scripts" / "diagnose_failures.py")
diagnose_failures = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(diagnose_failures)


def test_a_state_is_in_the_pull_out_while_under_the_top_box_then_on_the_table_or_lifted():
    assert diagnose_failures.phase_of(True, 0.2) == "pull-out"
    assert diagnose_failures.phase_of(False, 0.03) == "table"
    assert diagnose_failures.phase_of(False, diagnose_failures.LIFTED_Z + 0.01) == "lifted"


def test_the_gaps_to_an_object_are_beside_its_footprint_and_above_its_top():
    half = np.array([0.1, 0.05, 0.03])
    mug = np.array([0.0, 0.0, 0.07]), np.array([0.05, 0.05, 0.07])  # top at 0.14 m
    beside, above = diagnose_failures.gaps_to_object(np.array([0.18, 0.0, 0.2]), half, *mug)
    assert beside == pytest.approx(0.03) and above == pytest.approx(0.03)
    beside, _ = diagnose_failures.gaps_to_object(np.array([-0.18, 0.13, 0.2]), half, *mug)
    assert beside == pytest.approx(np.hypot(0.03, 0.03))  # off a corner: both axes count
    beside, above = diagnose_failures.gaps_to_object(np.array([0.1, 0.0, 0.16]), half, *mug)
    assert beside == 0.0 and above == pytest.approx(-0.01)  # over the mug and sunk into it


def test_an_object_failure_names_the_object_and_the_gaps_to_it(capsys):
    assert diagnose_failures.main(["--method", "scripted", "--scenes", "1"]) == 0
    line = capsys.readouterr().out.splitlines()[-1]
    # the scripted pull of training-range seed 700 000 hits the blue mug on the table
    assert line.startswith("seed 700000: object_fail") and "blue_mug: " in line
    assert " m beside, " in line and line.endswith(" m above its top")


def test_the_report_counts_every_scene_and_each_phase(capsys):
    assert diagnose_failures.main(["--method", "scripted", "--scenes", "2"]) == 0
    lines = capsys.readouterr().out.splitlines()
    outcomes = dict(part.rsplit(" ", 1) for part in lines[0].split(": ", 1)[1].split(", "))
    assert sum(int(n) for n in outcomes.values()) == 2
    assert [line.split(":")[0] for line in lines[1:4]] == [f"object failures, {p}" for p in diagnose_failures.PHASES]
    assert lines[4].startswith("failures that end with the goal out of reach: ")
    assert len(lines[5:]) == 2 - int(outcomes.get("success", 0))  # one line per episode that failed


def _reset_scene(seed: int = 700_000):
    import gymnasium as gym

    import vltsafe_bench  # noqa: F401 - registers the envs
    from vltsafe_bench.planner.scene import scene_from_tokens

    env = gym.make("VLTSafe/AllFragileConst-N6-v0")
    obs, _ = env.reset(seed=seed)
    env.close()
    return scene_from_tokens(obs["tokens"], obs["token_mask"])


def test_the_goal_is_out_of_reach_only_where_objects_fill_the_part_of_it_the_box_can_reach():
    from vltsafe_bench.core.margins import GOAL_REGIONS

    scene = _reset_scene()
    assert not diagnose_failures.goal_out_of_reach(scene)
    low, high = (np.asarray(corner) for corner in GOAL_REGIONS[scene.target])
    wall = scene.objects.copy(), scene.object_half.copy()
    wall[0][0] = [(low[0] + high[0]) / 2, (low[1] + high[1]) / 2, 0.05]  # one object as large as the region
    wall[1][0] = [(high[0] - low[0]) / 2, (high[1] - low[1]) / 2, 0.05]
    assert diagnose_failures.goal_out_of_reach(scene._replace(objects=wall[0], object_half=wall[1]))


def test_the_demonstrator_option_is_for_the_planner_only(capsys):
    with pytest.raises(SystemExit):
        diagnose_failures.main(["--method", "scripted", "--demonstrator"])
    assert "--demonstrator needs --method planner, got --method scripted" in capsys.readouterr().err


def test_set_replaces_a_demonstrator_setting_or_adds_one_after_the_others():
    base = (("lag_feedback", 0.5), ("cruise_margin", 0.03))
    options = diagnose_failures.demonstrator_options(base, ["cruise_margin=0.05", "hover_height=0.123"])
    assert options == (("lag_feedback", 0.5), ("cruise_margin", 0.05), ("hover_height", 0.123))
    assert diagnose_failures.demonstrator_options(base, []) == base
    switched = diagnose_failures.demonstrator_options(base, ["stop_to_descend=True", "abstain=false"])
    assert switched[2:] == (("stop_to_descend", True), ("abstain", False))


@pytest.mark.parametrize("assignment", ["hover_height", "hover_height=high", "=0.1"])
def test_set_refuses_an_assignment_without_a_name_or_a_number(assignment):
    with pytest.raises(ValueError, match=f"NAME=VALUE with a number or true/false, got {assignment!r}"):
        diagnose_failures.demonstrator_options((), [assignment])


def test_set_needs_the_demonstrator_and_a_known_planner_setting(capsys):
    with pytest.raises(SystemExit):
        diagnose_failures.main(["--method", "planner", "--set", "hover_height=0.123"])
    assert "it needs --demonstrator, got --set hover_height=0.123" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        diagnose_failures.main(["--method", "planner", "--demonstrator", "--set", "hover_hieght=0.123"])
    assert "unknown planner setting(s) ['hover_hieght']" in capsys.readouterr().err
