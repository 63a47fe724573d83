"""scripts/diagnose_failures.py: the phase of a failing state, and its report on a scene."""
import importlib.util
from pathlib import Path

_spec = importlib.util.spec_from_file_location(
    "diagnose_failures", Path(__file__).parents[2] / "scripts" / "diagnose_failures.py")
diagnose_failures = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(diagnose_failures)


def test_a_state_is_in_the_pull_out_while_under_the_top_box_then_on_the_table_or_lifted():
    assert diagnose_failures.phase_of(True, 0.2) == "pull-out"
    assert diagnose_failures.phase_of(False, 0.03) == "table"
    assert diagnose_failures.phase_of(False, diagnose_failures.LIFTED_Z + 0.01) == "lifted"


def test_the_report_counts_every_scene_and_each_phase(capsys):
    assert diagnose_failures.main(["--method", "scripted", "--scenes", "2"]) == 0
    lines = capsys.readouterr().out.splitlines()
    outcomes = dict(part.rsplit(" ", 1) for part in lines[0].split(": ", 1)[1].split(", "))
    assert sum(int(n) for n in outcomes.values()) == 2
    assert [line.split(":")[0] for line in lines[1:4]] == [f"object failures, {p}" for p in diagnose_failures.PHASES]
    assert len(lines[4:]) == 2 - int(outcomes.get("success", 0))  # one line per episode that failed
