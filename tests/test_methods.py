"""Bring your own method: one method table, outside policies evaluated, recorded, replayed and
listed under their own label; entry points join the table; unknown names are clear errors."""
import csv
import json
from importlib.metadata import EntryPoint

import numpy as np
import pytest

from vltsafe_bench import methods
from vltsafe_bench.eval.policies import PolicySpec
from vltsafe_bench.eval.rollout import evaluate
from vltsafe_bench.methods import Method, method_named, recorded_method, registered_methods
from vltsafe_bench.report.figures import fig3_series, fig4_reference_series, write_figures
from vltsafe_bench.report.leaderboard import LeaderboardError, Registry, check_entry, write_leaderboard
from vltsafe_bench.report.results import load_evaluations
from vltsafe_bench.report.tables import table1_rows
from vltsafe_bench.runs.commands import main
from vltsafe_bench.runs.sweep import SweepError, expand, load_sweep, run_sweep

FAKE_TEMPLATE = "tests.fakes:VLTSafeFake/{domain}-N{n}-v0"
FAKE_REGISTRY = Registry(ids=frozenset(f"VLTSafeFake/{d}-N{n}-v0"
                                       for d in ("AllFragileConst", "FixedConst", "RandomConst") for n in range(2, 15)),
                         versions=frozenset({"v0"}))
OWN = "tests.test_methods:make_full_pull"


class FullPull:
    """The fake env's good action (a first coordinate >= 0.5 turns its failures into successes)."""

    def predict(self, observation, deterministic=True):
        return np.array([1.0, 0.0, 0.0], np.float32), None


def make_full_pull():
    return FullPull()


def make_nothing():
    return object()


PLUGIN_METHOD = Method("goal-plugin", "Goal plugin", factory=OWN)


def fake(domain="RandomConst", n=6):
    return FAKE_TEMPLATE.format(domain=domain, n=n)


def _evaluate(results, *how, env=None, episodes=3):
    return main(["evaluate", *how, "--env", env or fake(), "--episodes", str(episodes), "--workers", "1",
                 "--no-progress", "--results", str(results)])


def _board(results, out):
    _, board, _ = write_leaderboard(results, out, registry=FAKE_REGISTRY)
    with board.open() as handle:
        return [(r["cell"], r["policy"], r["method"], r["episodes"]) for r in csv.DictReader(handle)]


@pytest.fixture
def entry_points(monkeypatch):
    """Installs fake entry points of the methods group; discovery is redone before and after."""
    installed = []

    def fake_entry_points(**params):
        return [e for e in installed if e.group == params.get("group")]

    monkeypatch.setattr("importlib.metadata.entry_points", fake_entry_points)
    methods._discovered.cache_clear()
    yield installed
    methods._discovered.cache_clear()


def test_the_built_in_methods_are_one_table_with_the_published_labels():
    table = {m.name: (m.label, m.trainable, m.policy, m.attention) for m in methods.BUILTIN_METHODS}
    assert table == {"mlp": ("MLP", True, "MlpPolicy", None),
                     "nomask": ("VLTsafe-NoMask", True, "NoMaskPolicy", "full"),
                     "vltsafe": ("VLTsafe", True, "VLTSafePolicy", "knn"),
                     "scripted": ("Scripted controller", False, None, None),
                     "planner": ("Planner (privileged)", False, None, None)}
    assert methods.method_names(trainable=True, builtin=True) == ("mlp", "nomask", "vltsafe")
    assert methods.attention_of("VLTSafePolicy") == "knn" and methods.attention_of("MlpPolicy") is None


def test_an_outside_policy_from_the_cli_gets_its_own_rows_and_lines(tmp_path):
    results = tmp_path / "results"
    for domain in ("AllFragileConst", "RandomConst"):
        assert _evaluate(results, "--policy", OWN, "--name", "My policy", env=fake(domain)) == 0
    run = json.loads((results / "raw" / "My-policy" / "RandomConst-N6" / "run.json").read_text())
    assert {k: run["policy"][k] for k in ("method", "label", "factory")} == \
        {"method": "My-policy", "label": "My policy", "factory": OWN}

    assert sorted(_board(results, tmp_path / "lb")) == [("AllFragileConst-N6", "My policy", "My-policy", "3"),
                                                        ("RandomConst-N6", "My policy", "My-policy", "3")]
    evaluations = load_evaluations(results)
    fig3 = fig3_series(evaluations)[("My-policy", "—")]["SafeSucc"]
    fig4 = fig4_reference_series(evaluations)["My-policy"]
    for series in (fig3, fig4):
        assert (series["label"], series["n_objects"], series["episodes"]) == ("My policy", [6], [3])
    assert sorted(p.name for p in write_figures(results, tmp_path / "fig")) == \
        ["fig3.pdf", "fig3.png", "fig4.pdf", "fig4.png"]
    ours = {(r["domain"], r["metric"]): r for r in table1_rows(evaluations) if r["method"] == "My-policy"}
    assert ours[("RandomConst", "SafeSucc")]["label"] == "My policy"
    assert ours[("RandomConst", "SafeSucc")]["n"] == ours[("AllFragileConst", "SafeSucc")]["n"] == 3


def test_a_run_is_replayed_from_its_record():
    spec = PolicySpec("My-policy", factory=OWN, label="My policy")
    first = evaluate(spec, fake(), episodes=4, workers=1)
    replayed = PolicySpec.from_record(json.loads(json.dumps(first.run["policy"])))
    assert replayed == spec
    # Worker processes import the factory's module themselves.
    assert evaluate(replayed, fake(), episodes=4, workers=2).records == first.records
    # A bare policy object evaluates, but its record cannot say how to load it again.
    bare = evaluate(FullPull(), fake(), episodes=1, workers=1).run["policy"]
    assert bare["method"] == "FullPull" and recorded_method(bare) is None


def test_an_outside_policy_is_its_factory_and_label_when_pooling(tmp_path):
    results = tmp_path / "results"
    assert _evaluate(results, "--policy", OWN, "--name", "Mine", episodes=3) == 0
    # Evaluated again elsewhere: its seeds count once.
    assert _evaluate(results, "--policy", OWN, "--name", "Mine", "--run-id", "again", episodes=2) == 0
    _, board, _ = write_leaderboard(results, tmp_path / "lb", registry=FAKE_REGISTRY)
    with board.open() as handle:
        assert [(r["policy"], r["runs"], r["episodes"]) for r in csv.DictReader(handle)] == [("Mine", "1", "3")]
    # One name for another factory: neither may enter.
    assert _evaluate(results, "--policy", "tests.test_methods:FullPull", "--name", "Mine", "--run-id", "other",
                     episodes=2) == 0
    with pytest.raises(LeaderboardError, match="'Mine' stands for 2 different policies"):
        write_leaderboard(results, tmp_path / "lb", registry=FAKE_REGISTRY)


def test_entry_points_join_the_table_and_their_records_stand_alone(tmp_path, entry_points, monkeypatch):
    group = methods.ENTRY_POINT_GROUP
    entry_points += [EntryPoint("full-pull", OWN, group),
                     EntryPoint("goal-plugin", "tests.test_methods:PLUGIN_METHOD", group),
                     EntryPoint("mlp", OWN, group), EntryPoint("broken", "no_such_module_xyz:make", group)]
    with pytest.warns(UserWarning) as caught:
        registered = registered_methods()
    warned = " ".join(str(w.message) for w in caught)
    assert "method 'mlp' is already registered" in warned and "'broken'" in warned
    assert registered["full-pull"] == Method("full-pull", "full-pull", factory=OWN)
    assert registered["goal-plugin"] == PLUGIN_METHOD and method_named("mlp").trainable
    assert "broken" not in registered

    results = tmp_path / "results"
    assert _evaluate(results, "--method", "goal-plugin", episodes=2) == 0
    policy = json.loads((results / "raw" / "goal-plugin" / "RandomConst-N6" / "run.json").read_text())["policy"]
    assert (policy["factory"], policy["label"]) == (OWN, "Goal plugin")
    # Where the plugin is not installed, the record alone says what the method is.
    entry_points.clear()
    methods._discovered.cache_clear()
    assert "goal-plugin" not in registered_methods()
    assert _board(results, tmp_path / "lb") == [("RandomConst-N6", "Goal plugin", "goal-plugin", "2")]


def test_unknown_methods_and_bad_policies_are_errors_naming_the_fix(tmp_path, capsys):
    results = tmp_path / "results"
    for how, message in ((["--method", "sac"], "unknown method 'sac'; valid methods are ['mlp', 'nomask', 'vltsafe', "
                                               "'scripted', 'planner'] (or bring your own: --policy"),
                         (["--policy", OWN, "--name", "MLP"], "name 'MLP' is taken by the registered method 'mlp'"),
                         (["--policy", OWN], "--policy needs --name LABEL"),
                         (["--method", "scripted", "--policy", OWN], "choose the policy: --method NAME, or --policy"),
                         (["--policy", "no_such_module_xyz:make", "--name", "X"], "cannot resolve"),
                         (["--policy", "not a reference", "--name", "X"],
                          "is not of the form 'package.module:callable'"),
                         (["--policy", "tests.test_methods:make_nothing", "--name", "X"], "has no predict(obs")):
        assert _evaluate(results, *how, episodes=1) == 2
        assert message in capsys.readouterr().err
    with pytest.raises(SweepError, match=r"methods \['sac'\] not valid; choose from \['mlp'"):
        expand({"name": "s", "grid": [{"kind": "evaluate", "methods": ["sac"], "domains": ["RandomConst"],
                                       "n_objects": [6]}]})
    assert _evaluate(results, "--policy", OWN, "--name", "X", episodes=1) == 0
    entry = load_evaluations(results)[0]
    unknown = type(entry)(path=entry.path, records=entry.records, run={**entry.run, "policy": {"method": "sac"}})
    assert any("method 'sac' is unknown (valid: mlp, nomask, vltsafe, scripted, planner" in p
               for p in check_entry(unknown, FAKE_REGISTRY))


def test_a_sweep_grid_brings_its_own_policy_only_with_allow_imports(tmp_path):
    path = tmp_path / "byom.toml"
    path.write_text(f'name = "byom"\nenv_id = "{FAKE_TEMPLATE}"\n\n[[grid]]\nkind = "evaluate"\n'
                    f'policy = "{OWN}"\nname = "My policy"\ndomains = ["RandomConst"]\nn_objects = [6]\nepisodes = 2\n')
    with pytest.raises(SweepError, match="pass --allow-imports"):
        load_sweep(path)
    sweep = load_sweep(path, allow_imports=True)
    runs = [(r.run_id, r.method, r.factory, r.label) for r in sweep.runs]
    assert runs == [("My-policy", "My-policy", OWN, "My policy")]
    results = tmp_path / "results"
    statuses = run_sweep(sweep, jobs=1, progress=False, results=str(results))
    assert [s["status"] for s in statuses] == ["done"], statuses
    assert _board(results, tmp_path / "lb") == [("RandomConst-N6", "My policy", "My-policy", "2")]
    with pytest.raises(SweepError, match="set kind = 'evaluate'"):
        expand({"name": "s", "grid": [{"policy": OWN, "name": "X", "domains": ["RandomConst"], "n_objects": [6],
                                       "seeds": [0], "presets": ["cpu"]}]})


def test_the_readme_route_on_the_real_env_ends_in_a_leaderboard_row(tmp_path):
    results = tmp_path / "results"
    assert _evaluate(results, "--policy", OWN, "--name", "MyPolicy", env="VLTSafe/RandomConst-N2-v0",
                     episodes=2) == 0
    assert main(["leaderboard", "--results", str(results)]) == 0
    with (results / "leaderboards" / "leaderboard.csv").open() as handle:
        rows = [(r["cell"], r["policy"], r["episodes"]) for r in csv.DictReader(handle)]
    assert rows == [("RandomConst-N2", "MyPolicy", "2")]
