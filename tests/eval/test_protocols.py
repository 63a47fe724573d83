"""Evaluation protocols on the fake env (no MuJoCo): recorded, stored apart, never pooled together."""
import json
from pathlib import Path

import pytest

from tests.fakes import ConstantPolicy, fake_cell_id
from vltsafe_bench.eval.protocols import PROTOCOLS, check_protocol, run_protocol
from vltsafe_bench.eval.rollout import evaluate
from vltsafe_bench.report.results import evaluation_dir, load_evaluations, merge_duplicates
from vltsafe_bench.report.tables import render_table1, table1_rows
from vltsafe_bench.runs.commands import main

FAKE = fake_cell_id("RandomConst", 6)
ROOT = Path(__file__).resolve().parents[2]


def _evaluate_cli(results, *extra):
    return main(["evaluate", "--method", "scripted", "--env", FAKE, "--episodes", "30", "--workers", "1",
                 "--no-progress", "--results", str(results), *extra])


@pytest.fixture(scope="module")
def both(tmp_path_factory):
    """A results root holding the same policy, cell and seeds under each protocol (stored as the
    evaluate command stores them; the command itself runs on the real env in test_contact_check)."""
    results = tmp_path_factory.mktemp("results")
    for protocol in PROTOCOLS:
        evaluation = evaluate(ConstantPolicy(method="scripted"), FAKE, episodes=30, workers=1, protocol=protocol)
        evaluation.run = evaluation.run.with_run_id("scripted")
        evaluation.save(evaluation_dir(results, "scripted", "RandomConst", 6, protocol))
    return results


def test_run_record_states_its_protocol():
    benchmark = evaluate(ConstantPolicy(), FAKE, episodes=3, workers=1)
    paper = evaluate(ConstantPolicy(), FAKE, episodes=3, workers=1, protocol="paper")
    assert benchmark.run["protocol"] == "benchmark" and "failure_check" not in benchmark.run["env"]["kwargs"]
    assert paper.run["protocol"] == "paper" and paper.run["env"]["kwargs"] == {"failure_check": "contact"}


def test_records_without_the_key_are_the_benchmarks():
    assert run_protocol({}) == "benchmark"
    committed = load_evaluations(ROOT / "results", protocols=PROTOCOLS)
    older = [entry for entry in committed if "protocol" not in entry.run]
    assert older and {entry.protocol for entry in older} == {"benchmark"}
    assert {entry.protocol for entry in load_evaluations(ROOT / "results")} == {"benchmark"}


def test_unknown_protocols_are_refused_by_name(tmp_path):
    with pytest.raises(ValueError, match=r"unknown protocol 'real'; valid choices: benchmark, paper"):
        check_protocol("real")
    with pytest.raises(ValueError, match=r"unknown protocol 'real'"):
        evaluate(ConstantPolicy(), FAKE, episodes=1, workers=1, protocol="real")
    with pytest.raises(ValueError, match=r"unknown protocol 'real'"):
        load_evaluations(ROOT / "results", protocols=["real"])
    with pytest.raises(SystemExit):
        _evaluate_cli(tmp_path, "--protocol", "real")  # argparse names the choices


def test_env_kwargs_may_not_contradict_the_protocol():
    env = {"id": FAKE, "failure_check": "contact"}
    with pytest.raises(ValueError, match=r"failure_check='contact' contradict protocol 'benchmark'.*"
                                         r"pass protocol='paper'"):
        evaluate(ConstantPolicy(), env, episodes=1, workers=1)
    agreed = evaluate(ConstantPolicy(), env, episodes=1, workers=1, protocol="paper")
    assert agreed.run["env"]["kwargs"] == {"failure_check": "contact"}
    explicit = evaluate(ConstantPolicy(), {"id": FAKE, "failure_check": "margin"}, episodes=1, workers=1)
    assert explicit.run["env"]["kwargs"] == {}  # the benchmark's check is the default, left out


def test_the_protocols_are_stored_in_separate_folders(both):
    benchmark = evaluation_dir(both, "scripted", "RandomConst", 6)
    paper = evaluation_dir(both, "scripted", "RandomConst", 6, "paper")
    assert (benchmark.name, paper.name) == ("RandomConst-N6", "RandomConst-N6-paper")
    assert json.loads((benchmark / "run.json").read_text())["protocol"] == "benchmark"
    assert json.loads((paper / "run.json").read_text())["protocol"] == "paper"


def test_loading_keeps_the_benchmark_unless_asked_and_never_merges_protocols(both):
    (default,) = load_evaluations(both)
    assert default.protocol == "benchmark"
    entries = load_evaluations(both, protocols=PROTOCOLS)
    assert sorted(e.protocol for e in entries) == ["benchmark", "paper"]
    assert all(len(e.records) == 30 for e in entries)  # the same seeds, kept under each protocol
    assert merge_duplicates(entries) == entries
    (paper,) = load_evaluations(both, protocols="paper")
    assert paper.protocol == "paper"


def test_an_unknown_protocol_in_a_run_record_names_the_file(both, tmp_path):
    import shutil

    copy = tmp_path / "results"
    shutil.copytree(both, copy)
    run_file = evaluation_dir(copy, "scripted", "RandomConst", 6, "paper") / "run.json"
    run_file.write_text(json.dumps({**json.loads(run_file.read_text()), "protocol": "real"}))
    with pytest.raises(ValueError, match=rf"{run_file}: unknown protocol 'real'"):
        load_evaluations(copy)


def test_table1_shows_paper_protocol_rows_beside_ours(both):
    entries = load_evaluations(both, protocols=PROTOCOLS)
    rows = [r for r in table1_rows(entries) if r["method"] == "scripted" and r["domain"] == "RandomConst"]
    by_source = {r["source"]: r for r in rows if r["metric"] == "ObjFail"}
    assert set(by_source) == {"ours", "ours, paper protocol"}
    assert by_source["ours"]["n"] == by_source["ours, paper protocol"]["n"] == 30
    assert by_source["ours"]["k"] > 0 == by_source["ours, paper protocol"]["k"]  # the fake's near misses
    text = render_table1(table1_rows(entries))
    ours = text.index("| Scripted controller | ours |")
    assert text.index("| Scripted controller | ours, paper protocol |") > ours
    assert "Ours, paper protocol: our results with the paper's evaluation protocol" in text
    only_benchmark = render_table1(table1_rows(load_evaluations(both)))
    assert "paper protocol" not in only_benchmark
