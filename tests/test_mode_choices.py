"""scripts/mode_choices.py: its per-state measure, the expert it labels with, and what it refuses."""
import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

_spec = importlib.util.spec_from_file_location("mode_choices",
                                               Path(__file__).parents[1] / "scripts" / "mode_choices.py")
mode_choices = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(mode_choices)

SHIPPED = Path(__file__).parents[1] / "results" / "checkpoints" / "vltsafe-RandomConst-N6-s0-cpu-763ffd" / "best.zip"


def test_a_choice_is_right_when_nearest_and_wrong_when_far_while_another_is_near():
    candidates = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, -1.0], [0.5, 0.0, 0.0]])
    label = np.array([0.0, 0.1, 0.9])  # nearest: candidate 0 (squared distance 0.02)
    assert mode_choices.choice_quality(candidates, 0, label, far=0.5, near=0.1) == (True, False)
    assert mode_choices.choice_quality(candidates, 1, label, far=0.5, near=0.1) == (False, True)
    # candidate 2 (squared distance 1.07) is not the nearest, and not far with far=2
    assert mode_choices.choice_quality(candidates, 2, label, far=2.0, near=0.1) == (False, False)
    # no candidate near the label: a wrong choice is not counted as having had the right one
    assert mode_choices.choice_quality(candidates, 1, np.array([1.0, 1.0, 1.0]), far=0.5, near=0.1)[1] is False


def test_the_labeller_is_the_runs_demonstrator_abstaining_where_the_run_did():
    config = {"demo_options": [["cruise_margin", 0.03], ["lag_feedback", 0.5]], "labels_abstain": True}
    assert mode_choices.labeller_options(config) == (("cruise_margin", 0.03), ("lag_feedback", 0.5), ("abstain", True))
    assert mode_choices.labeller_options({**config, "labels_abstain": False}) == (("cruise_margin", 0.03),
                                                                                  ("lag_feedback", 0.5))


def test_a_missing_checkpoint_or_config_is_refused_naming_it(tmp_path, capsys):
    missing = tmp_path / "best.zip"
    with pytest.raises(SystemExit):
        mode_choices.main([str(missing)])
    assert f"{missing} does not exist" in capsys.readouterr().err
    missing.write_bytes(b"")
    with pytest.raises(SystemExit):
        mode_choices.main([str(missing)])
    assert f"{tmp_path / 'config.json'} does not exist" in capsys.readouterr().err


def test_a_run_without_the_planner_as_demonstrator_is_refused(tmp_path, capsys):
    (tmp_path / "best.zip").write_bytes(b"")
    (tmp_path / "config.json").write_text(json.dumps({"demo_method": "scripted"}))
    with pytest.raises(SystemExit):
        mode_choices.main([str(tmp_path / "best.zip")])
    assert "the run's demonstrator is 'scripted'" in capsys.readouterr().err


@pytest.mark.slow
def test_the_shipped_actor_is_measured_on_a_training_range_scene(capsys):
    assert mode_choices.main([str(SHIPPED), "--env", "VLTSafe/RandomConst-N6-v0", "--scenes", "1"]) == 0
    out = capsys.readouterr().out
    assert "1 scenes from seed 780000:" in out and "labelled states; the chosen candidate is the nearest" in out
