"""One CLI vocabulary: the same flag for the same thing in every command; old names warn."""
import pytest

from vltsafe_bench.specifiers.commands import _parser as specify_parser


def test_specify_takes_the_shared_names_and_its_old_ones_with_a_warning(capsys):
    new = specify_parser().parse_args(["--env", "E-v0", "--seed", "1", "--method", "scripted", "--out", "r.json",
                                       "--envs", "A-v0", "B-v0"])
    assert capsys.readouterr().err == ""
    old = specify_parser().parse_args(["--env-id", "E-v0", "--seed", "1", "--policy", "scripted", "--output",
                                       "r.json", "--env-ids", "A-v0", "B-v0"])
    assert vars(old) == vars(new)
    err = capsys.readouterr().err
    for old_name, new_name in (("--env-id", "--env"), ("--policy", "--method"), ("--output", "--out"),
                               ("--env-ids", "--envs")):
        assert f"warning: {old_name} is deprecated and goes in version 0.2; use {new_name}" in err


def test_demo_counts_objects_with_n_objects_as_evaluate_does(capsys, monkeypatch):
    import argparse

    from vltsafe_bench import demo

    seen = {}

    def stop(self, args=None, namespace=None):  # parse, then stop before any episode runs
        seen["args"] = original(self, args, namespace)
        raise SystemExit(0)

    original = argparse.ArgumentParser.parse_args
    monkeypatch.setattr(argparse.ArgumentParser, "parse_args", stop)
    for argv, warned in ((["--n-objects", "4"], False), (["--objects", "4"], True)):
        with pytest.raises(SystemExit):
            demo.main(argv)
        assert seen["args"].objects == 4
        assert ("--objects is deprecated" in capsys.readouterr().err) == warned


def test_the_demo_compares_the_planner_and_the_committed_learned_policy(tmp_path, capsys):
    from pathlib import Path

    from vltsafe_bench import demo

    repo = Path(demo.__file__).resolve().parents[1]
    assert (repo / demo.SHIPPED_POLICY[1]).is_file()  # the constant names a committed checkpoint
    labels = [label for label, _ in demo._comparisons(repo)]
    assert labels[0] == "Planner (privileged)" and labels[1].startswith("VLTsafe (")
    assert [label for label, _ in demo._comparisons(tmp_path)] == ["Planner (privileged)"]
    assert "no shipped checkpoint" in capsys.readouterr().out
