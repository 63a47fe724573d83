"""Sweep files: expansion, deterministic ids, validation, resumption, atomic results, Ray."""
import json
import shutil

import pytest

from tests.fakes import ConstantPolicy, fake_cell_id
from vltsafe_bench.eval.records import read_episodes_csv, read_run_record
from vltsafe_bench.eval.rollout import evaluate
from vltsafe_bench.report.results import evaluation_dir, load_evaluations
from vltsafe_bench.runs.execution import _PartialWriter
from vltsafe_bench.runs.sweep import (
    PARTIAL_FILE,
    SweepError,
    expand,
    load_sweep,
    recipe_label,
    run_sweep,
)

FAKE_ENV = "tests.fakes:VLTSafeFake/{domain}-N{n}-v0"
TRAIN = "tests.fakes:fake_train"
LOADER = "tests.fakes:load_fake_policy"

SWEEP = {
    "name": "unit",
    "env_id": FAKE_ENV,
    "grid": [
        {"kind": "evaluate", "methods": ["scripted"], "domains": ["RandomConst"], "n_objects": [6, 8], "episodes": 4},
        {"methods": ["vltsafe", "mlp"], "domains": ["AllFragileConst"], "n_objects": [6], "seeds": [0, 1],
         "presets": ["smoke"], "eval_n_objects": [2, 6], "episodes": 4},
    ],
}


def test_expansion_gives_deterministic_ids_and_cells():
    sweep = expand(SWEEP)
    ids = [run.run_id for run in sweep.runs]
    vltsafe, mlp = recipe_label("vltsafe", "smoke"), recipe_label("mlp", "smoke")
    assert vltsafe.startswith("smoke-") and len(vltsafe) == len("smoke-") + 6  # the recipe's fingerprint
    assert ids == ["scripted", f"vltsafe-AllFragileConst-N6-s0-{vltsafe}", f"vltsafe-AllFragileConst-N6-s1-{vltsafe}",
                   f"mlp-AllFragileConst-N6-s0-{mlp}", f"mlp-AllFragileConst-N6-s1-{mlp}"]
    assert [r.run_id for r in expand(SWEEP).runs] == ids
    assert sweep.runs[0].cells == (("RandomConst", 6), ("RandomConst", 8)) and sweep.runs[0].train is None
    assert sweep.runs[1].cells == (("AllFragileConst", 2), ("AllFragileConst", 6))
    assert sweep.runs[1].train.seed == 0 and sweep.runs[1].train.preset == "smoke"


def test_toml_and_json_files_expand_alike(tmp_path):
    toml = tmp_path / "s.toml"
    toml.write_text(
        'name = "unit"\nenv_id = "' + FAKE_ENV + '"\n'
        '[[grid]]\nkind = "evaluate"\nmethods = ["scripted"]\ndomains = ["RandomConst"]\n'
        'n_objects = [6, 8]\nepisodes = 4\n'
        '[[grid]]\nmethods = ["vltsafe", "mlp"]\ndomains = ["AllFragileConst"]\nn_objects = [6]\nseeds = [0, 1]\n'
        'presets = ["smoke"]\neval_n_objects = [2, 6]\nepisodes = 4\n')
    js = tmp_path / "s.json"
    js.write_text(json.dumps(SWEEP))
    assert load_sweep(toml, allow_imports=True).runs == load_sweep(js, allow_imports=True).runs == expand(SWEEP).runs
    with pytest.raises(SweepError, match="imports the module 'tests.fakes'.*--allow-imports"):
        load_sweep(toml)


def test_shipped_sweep_files_are_valid():
    from pathlib import Path

    files = sorted(Path(__file__).resolve().parents[2].joinpath("sweeps").glob("*.toml"))
    assert files, "sweeps/ holds example sweep files"
    for path in files:
        assert load_sweep(path).runs


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"colour": "red"}, "unknown keys"),
        ({"grid": [{"methods": ["ppo"], "domains": ["RandomConst"], "n_objects": [6], "seeds": [0], "presets": ["a"]}]},
         r"methods \['ppo'\] not valid"),
        ({"grid": [{"methods": ["scripted"], "domains": ["RandomConst"], "n_objects": [6], "seeds": [0],
                    "presets": ["a"]}]}, "scripted' is not trained"),
        ({"grid": [{"methods": ["mlp"], "domains": ["RandomConst"], "n_objects": [6], "seeds": [120600000],
                    "presets": ["a"]}]}, "reserved for evaluation"),
        ({"grid": [{"kind": "evaluate", "methods": ["mlp"], "domains": ["RandomConst"], "n_objects": [6]}]},
         "need a 'checkpoint'"),
        ({"grid": [{"kind": "evaluate", "methods": ["scripted"], "domains": ["Tidy"], "n_objects": [6]}]},
         "domains"),
        ({"grid": [{"kind": "evaluate", "methods": ["scripted"], "domains": ["RandomConst"], "n_objects": [15]}]},
         "n_objects"),
        ({"grid": [{"kind": "evaluate", "methods": ["scripted"], "domains": ["RandomConst"], "n_objects": [6],
                    "episodes": 0}]}, "episodes=0"),
        ({"grid": [{"kind": "train", "methods": ["mlp"], "domains": ["RandomConst"], "n_objects": [6]}]}, "kind"),
        ({"grid": [{"kind": "evaluate", "methods": ["scripted"], "domains": ["RandomConst"], "n_objects": [6],
                    "protocol": "contact"}]},
         r"protocol \['contact'\] not valid; choose from \['benchmark', 'paper'\]"),
    ],
)
def test_invalid_sweeps_name_the_problem(change, message):
    with pytest.raises(SweepError, match=message):
        expand({**SWEEP, **change})


def run(tmp_path, spec=SWEEP, **kwargs):
    kwargs = {"backend": "local", "jobs": 1, "train_fn": TRAIN, "policy_loader": LOADER, "progress": False,
              "results": str(tmp_path / "results"), "checkpoints": str(tmp_path / "ckpt"), **kwargs}
    return run_sweep(expand(spec), **kwargs)


def test_local_sweep_runs_then_skips_what_is_complete(tmp_path):
    first = run(tmp_path, jobs=2)
    assert [s["status"] for s in first] == ["done"] * 5, [s["error"] for s in first]
    entries = load_evaluations(tmp_path / "results")
    assert len(entries) == 2 + 4 * 2
    trained = [e for e in entries if e.train]
    assert {e.train["preset"] for e in trained} == {"smoke"}
    assert all(e.run["policy"]["checkpoint_sha256"] for e in trained)
    # The training function is not called again (a failing one proves it), nothing is re-run.
    again = run(tmp_path, train_fn="tests.fakes:failing_train")
    assert [s["status"] for s in again] == ["skipped"] * 5
    assert all(v == "skipped" for s in again for v in s["cells"].values())


PAPER_GRID = {"methods": ["vltsafe"], "domains": ["AllFragileConst"], "n_objects": [6], "seeds": [0],
              "presets": ["smoke"], "episodes": 4, "protocol": "paper"}


def test_a_paper_protocol_grid_adds_its_cells_to_the_same_runs():
    sweep = expand({**SWEEP, "grid": SWEEP["grid"] + [PAPER_GRID]})
    assert len(sweep.runs) == 5  # no new run: the same training, more evaluations
    vltsafe = sweep.runs[1]
    assert vltsafe.cells == (("AllFragileConst", 2), ("AllFragileConst", 6))
    assert vltsafe.paper_cells == (("AllFragileConst", 6),)
    assert vltsafe.evaluations[-1] == ("AllFragileConst", 6, "paper")
    assert sweep.runs[2].paper_cells == ()  # seed 1 is not in the paper grid


def test_paper_protocol_cells_are_evaluated_under_it_into_their_own_folders(tmp_path):
    spec = {**SWEEP, "grid": [SWEEP["grid"][1], PAPER_GRID]}
    statuses = run(tmp_path, spec)
    run_id = f"vltsafe-AllFragileConst-N6-s0-{recipe_label('vltsafe', 'smoke')}"
    status = next(s for s in statuses if s["run_id"] == run_id)
    assert status["cells"] == {"AllFragileConst-N2": "done", "AllFragileConst-N6": "done",
                               "AllFragileConst-N6-paper": "done"}
    paper = evaluation_dir(tmp_path / "results", run_id, "AllFragileConst", 6, "paper")
    assert read_run_record(paper / "run.json")["protocol"] == "paper"
    benchmark = load_evaluations(tmp_path / "results")
    assert {e.protocol for e in benchmark} == {"benchmark"} and not any(e.path == paper for e in benchmark)
    again = next(s for s in run(tmp_path, spec) if s["run_id"] == run_id)
    assert again["status"] == "skipped" and again["cells"]["AllFragileConst-N6-paper"] == "skipped"


def test_pool_sweep_equals_serial_sweep(tmp_path):
    run(tmp_path / "a", jobs=1)
    run(tmp_path / "b", jobs=2)
    for entry in load_evaluations(tmp_path / "a" / "results"):
        twin = tmp_path / "b" / "results" / entry.path.relative_to(tmp_path / "a" / "results")
        assert read_episodes_csv(twin / "episodes.csv") == list(entry.records)


def test_interrupted_evaluation_resumes_from_its_partial_file(tmp_path):
    spec = {**SWEEP, "grid": [SWEEP["grid"][0]]}
    folder = evaluation_dir(tmp_path / "results", "scripted", "RandomConst", 6)
    done = evaluate(ConstantPolicy((1.0, 0.0, 0.0), method="scripted"), fake_cell_id("RandomConst", 6), episodes=4,
                    workers=1).records
    writer = _PartialWriter(folder / PARTIAL_FILE, {"method": "scripted", "checkpoint_sha256": None, "loader": LOADER})
    for record in done[:3]:
        writer(record)
    writer.close()
    with (folder / PARTIAL_FILE).open("a") as handle:
        handle.write("120600003,succ")  # a row cut short by the interruption
    status = run(tmp_path, spec)[0]
    assert status["status"] == "done"
    record = read_run_record(folder / "run.json")
    assert record["resumed_episodes"] == 3
    assert read_episodes_csv(folder / "episodes.csv") == done
    assert not (folder / PARTIAL_FILE).exists()


def test_a_failed_run_never_overwrites_a_good_result(tmp_path):
    spec = {**SWEEP, "grid": [SWEEP["grid"][1]]}
    assert all(s["status"] == "done" for s in run(tmp_path, spec))
    folder = evaluation_dir(tmp_path / "results", f"vltsafe-AllFragileConst-N6-s0-{recipe_label('vltsafe', 'smoke')}",
                            "AllFragileConst", 6)
    good = (folder / "episodes.csv").read_bytes(), (folder / "run.json").read_bytes()
    shutil.rmtree(tmp_path / "ckpt")  # training must run again, and it fails
    statuses = run(tmp_path, spec, force=True, train_fn="tests.fakes:failing_train")
    assert {s["status"] for s in statuses} == {"failed"}
    assert "failed on purpose" in statuses[0]["error"]
    assert ((folder / "episodes.csv").read_bytes(), (folder / "run.json").read_bytes()) == good


def test_cli_sweep_dry_run_and_exit_codes(tmp_path, capsys):
    from vltsafe_bench.runs.commands import main

    path = tmp_path / "s.json"
    path.write_text(json.dumps({**SWEEP, "grid": [SWEEP["grid"][0]]}))
    results = str(tmp_path / "results")
    assert main(["sweep", str(path), "--results", results, "--dry-run", "--allow-imports"]) == 0
    assert capsys.readouterr().out.count("pending") == 2
    assert main(["sweep", str(path), "--results", results, "--policy-loader", LOADER, "--no-progress",
                 "--allow-imports"]) == 0
    main(["sweep", str(path), "--results", results, "--dry-run", "--allow-imports"])
    assert capsys.readouterr().out.count("complete") == 2
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "x"\n[[grid]]\nmethods = ["ppo"]\n')
    assert main(["sweep", str(bad)]) == 2
    assert "methods ['ppo'] not valid" in capsys.readouterr().err


@pytest.fixture(scope="module")
def ray_instance():
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, configure_logging=False,
             object_store_memory=100 * 1024 * 1024)
    yield ray
    ray.shutdown()


@pytest.mark.slow
def test_sweep_on_ray_matches_the_local_backend(tmp_path, ray_instance):
    spec = {**SWEEP, "grid": [SWEEP["grid"][0], {**SWEEP["grid"][1], "seeds": [0]}]}
    local = run(tmp_path / "local", spec)
    ray_statuses = run(tmp_path / "ray", spec, backend="ray", jobs=2)
    assert [s["status"] for s in ray_statuses] == [s["status"] for s in local] == ["done"] * 3
    for entry in load_evaluations(tmp_path / "local" / "results"):
        twin = tmp_path / "ray" / "results" / entry.path.relative_to(tmp_path / "local" / "results")
        assert read_episodes_csv(twin / "episodes.csv") == list(entry.records)


@pytest.mark.slow
def test_ci_tiny_sweep_on_ray_with_the_real_env(tmp_path, ray_instance):
    """What CI runs: sweeps/ci-tiny.toml (scripted controller, real env) on Ray."""
    pytest.importorskip("mujoco")
    from pathlib import Path

    from vltsafe_bench.eval.policies import PolicySpec

    sweep = load_sweep(Path(__file__).resolve().parents[2] / "sweeps" / "ci-tiny.toml")
    statuses = run_sweep(sweep, backend="ray", progress=False, results=str(tmp_path / "results"),
                         checkpoints=str(tmp_path / "ckpt"))
    assert [s["status"] for s in statuses] == ["done"], [s["error"] for s in statuses]
    entries = load_evaluations(tmp_path / "results")
    assert {(e.domain, e.n_objects) for e in entries} == {("AllFragileConst", 2), ("RandomConst", 2)}
    for entry in entries:
        direct = evaluate(PolicySpec("scripted"), f"VLTSafe/{entry.domain}-N{entry.n_objects}-v0",
                          episodes=len(entry.records), workers=1)
        assert list(entry.records) == direct.records


def test_checkpoint_of_another_env_version_is_refused(tmp_path):
    spec = {**SWEEP, "grid": [{**SWEEP["grid"][1], "methods": ["vltsafe"], "seeds": [0]}]}
    assert run(tmp_path, spec)[0]["status"] == "done"
    run_id = f"vltsafe-AllFragileConst-N6-s0-{recipe_label('vltsafe', 'smoke')}"
    marker = tmp_path / "ckpt" / run_id / "sweep_train.json"
    record = json.loads(marker.read_text())
    record["env_version"] = "v-old"
    marker.write_text(json.dumps(record))
    status = run(tmp_path, spec, force=True)[0]
    assert status["status"] == "failed"
    assert "trained on env version v-old, the registered env version is v0" in status["error"]


def test_a_checkpoint_replaced_mid_sweep_is_never_mixed_and_is_evaluated_again(tmp_path):
    import pickle

    checkpoint = tmp_path / "policy.pkl"
    checkpoint.write_bytes(pickle.dumps(ConstantPolicy((1.0, 0.0, 0.0), method="vltsafe")))
    spec = {"name": "swap", "env_id": FAKE_ENV, "grid": [
        {"kind": "evaluate", "methods": ["vltsafe"], "checkpoint": str(checkpoint), "domains": ["RandomConst"],
         "n_objects": [6], "episodes": 4}]}
    sweep = expand(spec)
    [run_spec] = sweep.runs
    folder = evaluation_dir(tmp_path / "results", run_spec.run_id, "RandomConst", 6)
    # policy A was interrupted after 3 episodes
    first = evaluate(ConstantPolicy((1.0, 0.0, 0.0), method="vltsafe"), fake_cell_id("RandomConst", 6),
                     episodes=4, workers=1).records
    from vltsafe_bench.eval.records import file_sha256

    writer = _PartialWriter(folder / PARTIAL_FILE, {"method": "vltsafe", "checkpoint_sha256": file_sha256(checkpoint),
                                                    "loader": LOADER})
    for record in first[:3]:
        writer(record)
    writer.close()
    # ... then policy B took its place at the same path
    checkpoint.write_bytes(pickle.dumps(ConstantPolicy((0.0, 0.0, 0.0), method="vltsafe")))
    status = run(tmp_path, spec)[0]
    assert status["status"] == "done", status["error"]
    record = read_run_record(folder / "run.json")
    assert record["resumed_episodes"] == 0  # nothing of policy A was kept
    assert record["policy"]["checkpoint_sha256"] == file_sha256(checkpoint)
    # restoring A makes the result stale: it is evaluated again, not reported complete
    checkpoint.write_bytes(pickle.dumps(ConstantPolicy((1.0, 0.0, 0.0), method="vltsafe")))
    again = run(tmp_path, spec)[0]
    assert again["cells"] == {"RandomConst-N6": "done"}
    assert read_run_record(folder / "run.json")["policy"]["checkpoint_sha256"] == file_sha256(checkpoint)


def test_an_unregistered_env_version_or_unknown_preset_fails_before_any_run(tmp_path):
    evaluate_grid = {"kind": "evaluate", "methods": ["scripted"], "domains": ["RandomConst"], "n_objects": [6]}
    with pytest.raises(SweepError, match="env id 'VLTSafe/RandomConst-N6-v9' is not registered"):
        run_sweep(expand({"name": "v9", "env_id": "VLTSafe/{domain}-N{n}-v9", "grid": [evaluate_grid]}),
                  progress=False, results=str(tmp_path / "r"))
    train_grid = {"methods": ["mlp"], "domains": ["RandomConst"], "n_objects": [6], "seeds": [0], "presets": ["fast"]}
    with pytest.raises(SweepError, match="unknown preset 'fast' for method 'mlp'"):
        run_sweep(expand({"name": "p", "grid": [train_grid]}), progress=False, results=str(tmp_path / "r"))
    assert not (tmp_path / "r").exists()
