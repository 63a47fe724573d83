"""Kill training with SIGKILL at each stage of a checkpoint write, resume, and lose nothing.

A child process trains the toy env; a patched writer kills it (``os._exit``, no clean-up) the
moment the chosen file of the second checkpoint is half written. The run must then resume from
the newest complete checkpoint and end exactly like an uninterrupted run.
"""
import json
import subprocess
import sys
import textwrap

import pytest

pytestmark = pytest.mark.slow

CHILD = textwrap.dedent('''
    import os, sys
    import gymnasium as gym
    from vltsafe_bench import files
    from vltsafe_bench import training as t
    from vltsafe_bench.training import checkpoints
    TOY_ID = "VLTSafeTest/Point-v0"
    gym.register(TOY_ID, entry_point="tests.toy_reach_avoid:PointReachAvoidEnv", max_episode_steps=20)
    CONFIG = t.TrainConfig(policy="MlpPolicy", env_id=TOY_ID, total_steps=400, batch_size=16, start_steps=50,
                           update_after=50, update_every=50, updates_per_round=5, buffer_size=1000,
                           eval_every=100, eval_episodes=2, eval_workers=1, checkpoint_every=100,
                           mlp_hidden=(16, 16), device="cpu", n_threads=1)
    out, stage = sys.argv[1], sys.argv[2]
    if stage != "none":
        seen = {"n": 0}
        real = files.write_atomic

        def dying_write(path, write):
            if path.name == stage and path.parent.name == "checkpoint.new":
                seen["n"] += 1
                if seen["n"] == 2:  # the second checkpoint: the first one is complete on disk
                    with open(str(path) + ".partial", "wb") as handle:
                        handle.write(b"half a file")
                    os._exit(9)
            return real(path, write)

        files.write_atomic = dying_write  # state.json (through write_json_atomic)
        checkpoints.write_atomic = dying_write  # model.zip, replay_buffer.pkl
    t.train(CONFIG, out, resume=stage == "none" and os.path.exists(out), progress_bar=False)
''')


def _train(out, stage):
    return subprocess.run([sys.executable, "-c", CHILD, str(out), stage], capture_output=True, text=True, timeout=300)


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    out = tmp_path_factory.mktemp("straight") / "run"
    assert _train(out, "none").returncode == 0
    return json.loads((out / "train.json").read_text())


@pytest.mark.parametrize("stage", ["model.zip", "replay_buffer.pkl", "state.json"])
def test_a_kill_during_a_checkpoint_write_resumes_with_nothing_lost(tmp_path, reference, stage):
    out = tmp_path / "run"
    killed = _train(out, stage)
    assert killed.returncode == 9, killed.stderr
    state = json.loads((out / "checkpoint" / "state.json").read_text())
    assert state["num_timesteps"] == 100  # the first checkpoint survived the kill whole
    resumed = _train(out, "none")
    assert resumed.returncode == 0, resumed.stderr
    record = json.loads((out / "train.json").read_text())
    assert record["resumed_from"] == 100
    assert (record["num_timesteps"], record["n_updates"]) == (reference["num_timesteps"], reference["n_updates"])
    assert json.loads((out / "checkpoint" / "state.json").read_text())["buffer_transitions"] == 400
    assert not (out / "checkpoint.new").exists() and not (out / "checkpoint.old").exists()
    steps = [e["step"] for e in json.loads((out / "evaluations.json").read_text())]
    assert steps == [100, 200, 300, 400]


SWEEP_CHILD = textwrap.dedent('''
    import sys
    from vltsafe_bench.runs.sweep import expand, run_sweep
    spec = {"name": "kill", "env_id": "tests.fakes:VLTSafeFake/{domain}-N{n}-v0", "grid": [
        {"kind": "evaluate", "methods": ["scripted"], "domains": ["RandomConst"], "n_objects": [6], "episodes": 6}]}
    statuses = run_sweep(expand(spec), jobs=1, policy_loader="tests.fakes:load_fake_policy_that_may_die",
                         progress=False, results=sys.argv[1], checkpoints=sys.argv[1] + "-ckpt")
    assert statuses[0]["status"] == "done", statuses
''')


def _sweep(results, die_after=None):
    import os

    env = dict(os.environ, **({"VLTSAFE_TEST_DIE_AFTER": str(die_after)} if die_after else {}))
    return subprocess.run([sys.executable, "-c", SWEEP_CHILD, str(results)], capture_output=True, text=True,
                          timeout=300, env=env)


def test_a_sweep_killed_mid_cell_reruns_to_the_uninterrupted_result(tmp_path):
    from vltsafe_bench.eval.records import read_run_record

    assert _sweep(tmp_path / "straight").returncode == 0
    killed = _sweep(tmp_path / "killed", die_after=45)  # a few episodes in (the fake episodes are short)
    assert killed.returncode == 9, killed.stderr
    cell = "raw/scripted/RandomConst-N6"
    partial = tmp_path / "killed" / cell / "episodes.partial.csv"
    assert partial.is_file() and not (tmp_path / "killed" / cell / "run.json").exists()
    finished = len(partial.read_text().splitlines()) - 1
    assert 0 < finished < 6
    assert _sweep(tmp_path / "killed").returncode == 0
    assert read_run_record(tmp_path / "killed" / cell / "run.json")["resumed_episodes"] == finished
    for name in ("episodes.csv",):
        assert (tmp_path / "killed" / cell / name).read_text() == (tmp_path / "straight" / cell / name).read_text()
