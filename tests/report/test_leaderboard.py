"""Table 1, Fig. 3/4 and the leaderboard are generated from stored results only, and checked."""
import csv
import json

import pytest

from vltsafe_bench.eval.metrics import iqm
from vltsafe_bench.eval.records import write_json_atomic
from vltsafe_bench.report.frames import across_seeds, evaluations_frame, pooled_rates
from vltsafe_bench.report.leaderboard import LeaderboardError, Registry, check_entry, write_leaderboard
from vltsafe_bench.report.results import evaluation_dir, load_evaluations
from vltsafe_bench.report.tables import table1_rows, write_table1
from vltsafe_bench.runs.sweep import expand, run_sweep

FAKE_ENV = "tests.fakes:VLTSafeFake/{domain}-N{n}-v0"
FAKE_REGISTRY = Registry(ids=frozenset(f"VLTSafeFake/{d}-N{n}-v0"
                                       for d in ("AllFragileConst", "FixedConst", "RandomConst") for n in range(2, 15)),
                         versions=frozenset({"v0"}))


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    root = tmp_path_factory.mktemp("lb")
    spec = {"name": "lb", "env_id": FAKE_ENV, "grid": [
        {"kind": "evaluate", "methods": ["scripted"], "domains": ["AllFragileConst", "RandomConst"],
         "n_objects": [6], "episodes": 10},
        {"methods": ["vltsafe", "nomask"], "domains": ["AllFragileConst"], "n_objects": [6], "seeds": [0, 1],
         "presets": ["smoke"], "eval_n_objects": [2, 6, 10], "episodes": 10},
        {"methods": ["vltsafe"], "domains": ["FixedConst"], "n_objects": [6], "seeds": [0], "presets": ["smoke"],
         "eval_domains": ["RandomConst"], "eval_n_objects": [6, 8], "episodes": 10},
    ]}
    statuses = run_sweep(expand(spec), jobs=1, train_fn="tests.fakes:fake_train",
                         policy_loader="tests.fakes:load_fake_policy", progress=False,
                         results=str(root / "results"), checkpoints=str(root / "ckpt"))
    assert all(s["status"] == "done" for s in statuses), statuses
    return root / "results"


def test_table1_pools_seeds_and_leaves_missing_cells_empty(results, tmp_path):
    rows = table1_rows(load_evaluations(results))
    ours = {(r["method"], r["domain"], r["metric"]): r for r in rows if r["source"] == "ours"}
    paper = {(r["method"], r["domain"], r["metric"]): r for r in rows if r["source"] == "paper"}
    assert ours[("vltsafe", "AllFragileConst", "SafeSucc")]["n"] == 20  # 2 seeds x 10 episodes
    assert ours[("vltsafe", "AllFragileConst", "SafeSucc")]["runs"] == 2
    assert ours[("mlp", "AllFragileConst", "SafeSucc")]["percent"] is None  # no MLP results: nothing invented
    assert paper[("nomask", "RandomConst", "SafeSucc")]["percent"] == 60.3
    assert ("scripted", "RandomConst", "SafeSucc") in ours and ("scripted", "RandomConst", "SafeSucc") not in paper
    md, table_csv, seeds_md, seeds_csv = write_table1(results, tmp_path)
    text = md.read_text()
    assert "| MLP | ours | — | — | — | — | — | — |" in text
    assert "| VLTsafe | paper | 95.5 | 0.5 | 4 | 78.5 | 11.5 | 4 |" in text
    with table_csv.open() as handle:
        assert len(list(csv.DictReader(handle))) == len(rows)
    with seeds_csv.open() as handle:
        seeds = {(r["method"], r["domain"]): r for r in csv.DictReader(handle)}
    vltsafe = seeds[("vltsafe", "AllFragileConst")]
    assert vltsafe["runs"] == "2" and vltsafe["seeds"] == "0;1"
    assert seeds[("scripted", "RandomConst")]["seeds"] == "—" and ("mlp", "AllFragileConst") not in seeds
    assert "| VLTsafe | **smoke** | AllFragileConst | 2 | 0, 1 |" in seeds_md.read_text()  # its one recipe


def test_frames_pool_episodes_and_summarise_runs(results):
    evaluations = [e for e in load_evaluations(results) if e.method == "vltsafe" and e.domain == "AllFragileConst"]
    frame = evaluations_frame(evaluations)
    assert list(frame["train_seed"]) == [e.train["seed"] for e in evaluations]
    assert frame["episodes"].sum() == sum(len(e.records) for e in evaluations)
    cell = frame[frame["cell"] == "AllFragileConst-N6"]
    successes = [sum(r.outcome == "success" for r in e.records) for e in evaluations if e.n_objects == 6]
    rates = pooled_rates(cell, ["method"]).set_index("metric")
    assert (rates.loc["SafeSucc", "k"], rates.loc["SafeSucc", "n"], rates.loc["SafeSucc", "runs"]) == (
        sum(successes), 20, 2)
    summary = across_seeds(frame, ["method"]).iloc[0]
    assert summary["cells"] == ["AllFragileConst-N2", "AllFragileConst-N6", "AllFragileConst-N10"]
    assert summary["runs"] == 2 and sorted(summary["seeds"]) == [0, 1]
    assert summary["low"] <= summary["iqm"] <= summary["high"]
    # the IQM of every run's score in every cell (runs x cells)
    per_evaluation = [100.0 * sum(r.outcome == "success" for r in e.records) / len(e.records) for e in evaluations]
    assert summary["iqm"] == pytest.approx(iqm(per_evaluation))
    with pytest.raises(ValueError, match="unknown metric 'Nope'"):
        across_seeds(frame, ["method"], metric="Nope")


def test_table_is_regenerated_identically(results, tmp_path):
    first = [p.read_bytes() for p in write_table1(results, tmp_path / "a")]
    second = [p.read_bytes() for p in write_table1(results, tmp_path / "b")]
    assert first == second


def test_figures_are_written_as_png_and_pdf(results, tmp_path):
    from vltsafe_bench.report.figures import fig3_series, fig4_series, write_figures

    series = fig3_series(load_evaluations(results))
    assert series[("vltsafe", "smoke")]["SafeSucc"]["n_objects"] == [2, 6, 10]
    assert series[("vltsafe", "smoke")]["SafeSucc"]["episodes"] == [20, 20, 20]
    fig4 = fig4_series(load_evaluations(results))
    assert fig4[("FixedConst", "smoke")]["curve"]["n_objects"] == [6, 8]
    assert fig4[("FixedConst", "smoke")]["star"] is None  # never evaluated in FixedConst: no star
    paths = write_figures(results, tmp_path)
    assert sorted(p.name for p in paths) == ["fig3.pdf", "fig3.png", "fig4.pdf", "fig4.png"]
    assert all(p.stat().st_size > 1000 for p in paths)
    assert paths[0].read_bytes()[:4] == b"\x89PNG" and paths[1].read_bytes()[:4] == b"%PDF"


def test_leaderboard_accepts_published_seeds_of_registered_envs(results, tmp_path):
    md, board, aggregate = write_leaderboard(results, tmp_path, registry=FAKE_REGISTRY)
    with board.open() as handle:
        rows = list(csv.DictReader(handle))
    assert len(rows) == 2 + 2 * 3 + 2
    cell = [r for r in rows if r["cell"] == "AllFragileConst-N6"]
    assert [float(r["SafeSucc"]) for r in cell] == sorted((float(r["SafeSucc"]) for r in cell), reverse=True)
    with aggregate.open() as handle:
        agg = {r["policy"]: r for r in csv.DictReader(handle)}
    vlt = agg["VLTsafe [AllFragileConst-N6, smoke]"]
    assert (vlt["runs"], vlt["cells"]) == ("2", "3")
    assert float(vlt["low"]) <= float(vlt["SafeSucc_IQM"]) <= float(vlt["high"])
    assert "## AllFragileConst-N6" in md.read_text()


def test_leaderboard_rejects_unpublished_seeds_and_unregistered_versions(results, tmp_path):
    # The real registry does not know the fake env: every entry is rejected, nothing written.
    with pytest.raises(LeaderboardError, match="not a registered benchmark id"):
        write_leaderboard(results, tmp_path / "none")
    assert not (tmp_path / "none").exists()

    entry = load_evaluations(results)[0]
    assert check_entry(entry, FAKE_REGISTRY) == []
    stale = Registry(ids=FAKE_REGISTRY.ids, versions=frozenset({"v1"}))
    assert any("env version v0 is not registered (registered: v1)" in p for p in check_entry(entry, stale))

    tweaked = type(entry)(path=entry.path, records=entry.records,
                          run={**entry.run, "env": {**entry.run["env"], "kwargs": {"uncrowded": True}}})
    assert any("change the benchmark task" in p for p in check_entry(tweaked, FAKE_REGISTRY))

    # A run evaluated on its own seeds instead of the published ones.
    copy = tmp_path / "results"
    import shutil

    shutil.copytree(results, copy)
    folder = evaluation_dir(copy, "scripted", "RandomConst", 6)
    lines = (folder / "episodes.csv").read_text().splitlines()
    lines[1] = "7" + lines[1][lines[1].index(","):]
    (folder / "episodes.csv").write_text("\n".join(lines) + "\n")
    run = json.loads((folder / "run.json").read_text())
    run["seeds"]["list"][0] = 7
    write_json_atomic(folder / "run.json", run)
    with pytest.raises(LeaderboardError, match="not the published seeds of RandomConst-N6"):
        write_leaderboard(copy, tmp_path / "out", registry=FAKE_REGISTRY)
    md = write_leaderboard(copy, tmp_path / "out", registry=FAKE_REGISTRY, skip_invalid=True)[0].read_text()
    assert "## Rejected entries" in md and "scripted/RandomConst-N6" in md


def test_cli_generators(results, tmp_path, capsys):
    from vltsafe_bench.runs.commands import main

    assert main(["table", "--results", str(results), "--out", str(tmp_path / "t")]) == 0
    assert (tmp_path / "t" / "table1.md").is_file()
    assert main(["plot", "--results", str(results), "--out", str(tmp_path / "f"), "--which", "fig4"]) == 0
    assert sorted(p.name for p in (tmp_path / "f").iterdir()) == ["fig4.pdf", "fig4.png"]
    assert main(["leaderboard", "--results", str(results), "--out", str(tmp_path / "l")]) == 2
    assert "rejected results" in capsys.readouterr().err
    assert main(["bogus"]) == 2
