"""Evaluation on the real env: the scripted controller and a smoke-trained ReachAvoidDDPG checkpoint."""
import csv
import dataclasses
import json

import pytest

pytest.importorskip("mujoco")

from vltsafe_bench.eval.policies import PolicySpec, load_policy  # noqa: E402
from vltsafe_bench.eval.records import EPISODE_OUTCOMES, read_episodes_csv  # noqa: E402
from vltsafe_bench.eval.rollout import evaluate  # noqa: E402
from vltsafe_bench.eval.seeds import eval_seeds  # noqa: E402
from vltsafe_bench.runs.commands import main  # noqa: E402

ENV = "VLTSafe/AllFragileConst-N2-v0"


def test_scripted_records_match_between_pool_and_serial():
    spec = PolicySpec("scripted")
    serial = evaluate(spec, ENV, episodes=4, workers=1)
    pooled = evaluate(spec, ENV, episodes=4, workers=2)
    assert pooled.records == serial.records
    for record in serial.records:
        assert record.outcome in EPISODE_OUTCOMES
        assert record.env_version == "v0" and record.mujoco_version.startswith("3.")
        assert 1 <= record.length <= 300
        if record.outcome in ("stack_fail", "object_fail"):
            assert record.violation_step == record.length and record.min_g_x < 0
            assert record.violation_cause == "stack" or record.violation_cause in record.object_names.split(";")
        if record.outcome == "success":
            assert record.final_l_x > 0 and record.violation_step is None
    assert serial.run["seeds"]["list"] == eval_seeds("AllFragileConst", 2, 4)


def test_cli_evaluate_then_leaderboard_accepts_it(tmp_path, capsys):
    results = tmp_path / "results"
    assert main(["evaluate", "--method", "scripted", "--domain", "RandomConst", "--n-objects", "2",
                 "--episodes", "3", "--workers", "1", "--results", str(results), "--no-progress"]) == 0
    folder = results / "raw" / "scripted" / "RandomConst-N2"
    assert len(read_episodes_csv(folder / "episodes.csv")) == 3
    assert main(["leaderboard", "--results", str(results), "--out", str(tmp_path / "lb")]) == 0
    with (tmp_path / "lb" / "leaderboard.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    assert [(r["cell"], r["method"], r["episodes"]) for r in rows] == [("RandomConst-N2", "scripted", "3")]
    capsys.readouterr()
    # Clear errors for what a user gets wrong.
    assert main(["evaluate", "--method", "vltsafe", "--checkpoint", str(tmp_path / "nope.zip"),
                 "--env", ENV]) == 2
    assert "checkpoint for method 'vltsafe' not found" in capsys.readouterr().err
    assert main(["evaluate", "--method", "sac", "--env", ENV]) == 2
    assert "unknown method 'sac'" in capsys.readouterr().err
    assert main(["evaluate", "--method", "scripted", "--env", "VLTSafe/AllFragileConst-N2-v3"]) == 2
    assert "registered version: VLTSafe/AllFragileConst-N2-v0" in capsys.readouterr().err


@pytest.mark.slow
def test_record_a_gif_of_the_scripted_controller(tmp_path):
    imageio = pytest.importorskip("imageio.v3")
    from vltsafe_bench.eval.video import record_rollout

    seed = eval_seeds("AllFragileConst", 2)[0]
    # Five steps: CPU rendering costs ~0.5 s a frame here (the full-episode equality with
    # evaluate() is tested on the fake env).
    path, record = record_rollout(PolicySpec("scripted"), ENV, seed, tmp_path / "scripted.gif", max_steps=5)
    frames = imageio.imread(path, index=None)
    assert frames.shape == (record.length + 1, 256, 256, 3) and record.length <= 5
    assert len({frame.tobytes() for frame in frames}) > 1  # the scene moves


@pytest.mark.slow
def test_sweep_trains_a_smoke_checkpoint_with_vltsafe_bench_train_and_evaluates_it(tmp_path):
    pytest.importorskip("vltsafe_bench.training")
    from vltsafe_bench.report.results import load_evaluations
    from vltsafe_bench.runs.sweep import expand, run_sweep

    spec = {"name": "smoke", "grid": [{"methods": ["mlp"], "domains": ["AllFragileConst"], "n_objects": [2],
                                       "seeds": [0], "presets": ["smoke"], "episodes": 2}]}
    statuses = run_sweep(expand(spec), jobs=1, progress=False, results=str(tmp_path / "results"),
                         checkpoints=str(tmp_path / "ckpt"))
    assert statuses[0]["status"] == "done", statuses[0]["error"]
    (entry,) = load_evaluations(tmp_path / "results")
    from vltsafe_bench.eval.policies import recipe_fingerprint
    from vltsafe_bench.training.presets import load_presets

    smoke = load_presets("mlp")["smoke"]
    label = f"smoke-{recipe_fingerprint(json.loads(json.dumps(dataclasses.asdict(smoke))))}"
    assert entry.train == {"domain": "AllFragileConst", "n_objects": 2, "seed": 0, "preset": label}
    assert entry.run["policy"]["train_config"]["policy"] == "MlpPolicy"
    checkpoint = entry.run["policy"]["checkpoint"]
    assert list(entry.records) == evaluate(PolicySpec("mlp", checkpoint), ENV, episodes=2, workers=1).records
    # The command reads the training record beside the checkpoint (train.json of vltsafe_bench.training).
    assert main(["evaluate", "--method", "mlp", "--checkpoint", checkpoint, "--env", ENV, "--episodes", "2",
                 "--workers", "1", "--results", str(tmp_path / "cli"), "--no-progress"]) == 0
    (again,) = load_evaluations(tmp_path / "cli")
    assert again.train == entry.train and list(again.records) == list(entry.records)
    # The loader accepts SB3's name without .zip, and refuses a checkpoint of another method.
    assert checkpoint.endswith(".zip")
    assert type(load_policy("mlp", checkpoint[: -len(".zip")]).policy).__name__ == "MlpPolicy"
    with pytest.raises(ValueError, match="holds a MlpPolicy, but method 'vltsafe' expects a VLTSafePolicy"):
        load_policy("vltsafe", checkpoint)
