"""No command destroys a complete result by accident, and re-evaluations are not counted twice."""
import json

import pytest

from vltsafe_bench.eval.records import EpisodeRecord
from vltsafe_bench.report.results import Evaluated, load_evaluations, merge_duplicates
from vltsafe_bench.runs.commands import main

FAKE = "tests.fakes:VLTSafeFake/RandomConst-N6-v0"


def _evaluate(results, *extra):
    return main(["evaluate", "--method", "scripted", "--env", FAKE, "--episodes", "2", "--workers", "1",
                 "--no-progress", "--results", str(results), *extra])


def _stored(folder, seeds):
    from vltsafe_bench.eval.rollout import Evaluation

    records = list(_entry(folder, "", seeds).records)
    run = {"seeds": {"list": list(seeds)}, "marker": len(seeds), "policy": {"method": "scripted"},
           "env": {"id": "VLTSafe/RandomConst-N6-v0", "domain": "RandomConst", "n_objects": 6, "version": "v0"}}
    Evaluation(records=records, run=run).save(folder)
    return folder / "run.json"


def test_a_missing_results_folder_is_an_error_and_writes_nothing(tmp_path, capsys):
    for command in ("table", "plot", "leaderboard"):
        out = tmp_path / f"out-{command}"
        assert main([command, "--results", str(tmp_path / "nope"), "--out", str(out)]) == 2
        assert "results folder" in capsys.readouterr().err and not out.exists()


def test_evaluate_refuses_to_replace_a_complete_evaluation_without_force(tmp_path, capsys):
    run_file = _stored(tmp_path / "raw" / "scripted" / "RandomConst-N6", range(200))
    before = run_file.read_text()
    assert _evaluate(tmp_path) == 2
    assert "already holds a complete evaluation; pass --force" in capsys.readouterr().err
    assert run_file.read_text() == before


def test_a_replaced_evaluation_is_swapped_in_whole(tmp_path):
    folder = tmp_path / "raw" / "x" / "RandomConst-N6"
    _stored(folder, range(200))
    run_file = _stored(folder, [5])
    assert json.loads(run_file.read_text())["marker"] == 1
    assert [r.seed for r in load_evaluations(tmp_path)[0].records] == [5]
    assert sorted(p.name for p in folder.parent.iterdir()) == ["RandomConst-N6"]


def test_evaluate_writes_to_the_user_results_folder_by_default():
    from vltsafe_bench.report.results import USER_RESULTS
    from vltsafe_bench.runs.commands import _evaluate_parser

    assert _evaluate_parser().parse_args(["--method", "scripted"]).results == USER_RESULTS != "results"


def _entry(path, digest, seeds, env="VLTSafe/RandomConst-N6-v0"):
    records = tuple(EpisodeRecord(seed=s, outcome="success", length=10, violation_step=None, violation_cause="",
                                  min_g_x=0.1, final_l_x=0.1, episode_return=0.0, cost=0.0, target="bottom_goal",
                                  constraint_types="", object_names="", env_id=env, env_version="v0",
                                  package_version="0", mujoco_version="0", torch_version="0",
                                  gymnasium_version="0") for s in seeds)
    run = {"policy": {"method": "vltsafe", "checkpoint_sha256": digest}, "env": {"id": env}}
    return Evaluated(path=path, run=run, records=records)


def test_a_reevaluated_checkpoint_counts_each_seed_once(tmp_path):
    full = _entry(tmp_path / "a", "abc", range(200))
    again = _entry(tmp_path / "b", "abc", [0])  # the same checkpoint, one episode, another folder
    other_policy = _entry(tmp_path / "c", "def", [0])
    other_cell = _entry(tmp_path / "d", "abc", [0], env="VLTSafe/RandomConst-N8-v0")
    more_seeds = _entry(tmp_path / "e", "abc", [199, 200, 201])
    merged = {str(e.path.name): [r.seed for r in e.records]
              for e in merge_duplicates([again, full, other_policy, other_cell, more_seeds])}
    assert merged == {"a": list(range(200)), "c": [0], "d": [0], "e": [200, 201]}


def test_loading_skips_folders_being_swapped(tmp_path):
    cell = tmp_path / "raw" / "x" / "RandomConst-N6"
    _stored(cell, [1, 2])
    (cell.parent / (cell.name + ".old")).mkdir()
    (cell.parent / (cell.name + ".old") / "run.json").write_text("{")  # a half-removed previous result
    assert [e.path for e in load_evaluations(tmp_path)] == [cell]


@pytest.mark.parametrize("damage, named", [
    ("episodes", "episodes.csv, line"),
    ("run", "run.json: not valid JSON"),
])
def test_a_damaged_result_is_named_and_skip_invalid_skips_it(tmp_path, capsys, damage, named):
    good = tmp_path / "raw" / "good" / "RandomConst-N6"
    bad = tmp_path / "raw" / "bad" / "RandomConst-N6"
    _stored(good, [1, 2])
    _stored(bad, [3, 4])
    if damage == "episodes":
        text = (bad / "episodes.csv").read_text()
        (bad / "episodes.csv").write_text(text[: len(text) - 40])  # the last row cut short
    else:
        (bad / "run.json").write_text((bad / "run.json").read_text()[:25])
    with pytest.raises(ValueError, match=named):
        load_evaluations(tmp_path)
    for command in ("table", "leaderboard"):
        assert main([command, "--results", str(tmp_path), "--out", str(tmp_path / command)]) == 2
        assert named in capsys.readouterr().err
    skipped: list[str] = []
    assert [e.path for e in load_evaluations(tmp_path, skipped)] == [good]
    assert len(skipped) == 1 and str(bad) in skipped[0]
    assert main(["table", "--results", str(tmp_path), "--out", str(tmp_path / "t"), "--skip-invalid"]) == 0
    assert f"skipped: {bad}" in capsys.readouterr().err
    assert main(["leaderboard", "--results", str(tmp_path), "--out", str(tmp_path / "l"), "--skip-invalid"]) == 0
    assert str(bad) in (tmp_path / "l" / "leaderboard.md").read_text()


def test_bad_seeds_and_sweep_values_name_the_value(tmp_path, capsys):
    from vltsafe_bench.runs.sweep import SweepError, expand

    assert main(["evaluate", "--method", "scripted", "--env", FAKE, "--seeds", "5,-5", "--results", str(tmp_path)]) == 2
    assert "'-5' is not a non-negative integer" in capsys.readouterr().err
    grid = {"kind": "evaluate", "methods": ["scripted"], "domains": ["RandomConst"], "n_objects": [6]}
    with pytest.raises(SweepError, match="episodes=True"):
        expand({"name": "x", "grid": [{**grid, "episodes": True}]})
    train_grid = {"methods": ["mlp"], "domains": ["RandomConst"], "n_objects": [6], "presets": ["smoke"]}
    with pytest.raises(SweepError, match="seeds must be non-negative integers, got True"):
        expand({"name": "x", "grid": [{**train_grid, "seeds": [True]}]})
