"""Rollouts and records on the fake env (no MuJoCo): outcomes, violation steps, pool == serial."""
import warnings

import pytest

from tests.fakes import FAKE_MAX_STEPS, ConstantPolicy, fake_cell_id
from vltsafe_bench.eval.policies import PolicySpec, load_policy, resolve_checkpoint
from vltsafe_bench.eval.records import EPISODE_OUTCOMES
from vltsafe_bench.eval.rollout import evaluate, resolve_env, run_episode
from vltsafe_bench.eval.seeds import eval_seeds

FAKE = fake_cell_id("RandomConst", 6)


def test_env_config_reads_the_cell_from_the_id_and_kwargs():
    assert (resolve_env(FAKE).domain, resolve_env(FAKE).n_objects) == ("RandomConst", 6)
    config = resolve_env({"id": "tests.fakes:VLTSafeFake/PullFromStack-v0",
                          "domain": "AllFragileConst", "n_objects": 3})
    assert config.cell == "AllFragileConst-N3"
    with pytest.raises(ValueError, match="not registered"):
        resolve_env("VLTSafe/NoSuchThing-v7")


def test_records_follow_the_env_outcomes():
    evaluation = evaluate(ConstantPolicy(), FAKE, episodes=60, workers=1)
    records = evaluation.records
    assert [r.seed for r in records] == eval_seeds("RandomConst", 6, 60)
    assert {r.outcome for r in records} <= set(EPISODE_OUTCOMES)
    for r in records:
        if r.outcome == "timeout":  # truncated by the TimeLimit while running
            assert r.length == FAKE_MAX_STEPS and r.violation_step is None
        if r.outcome in ("stack_fail", "object_fail"):
            assert r.violation_step == r.length and r.min_g_x < 0
            assert r.violation_cause == ("stack" if r.outcome == "stack_fail" else "object_0")
        else:
            assert r.violation_cause == ""
    assert {"timeout", "stack_fail", "object_fail", "success"} <= {r.outcome for r in records}
    run = evaluation.run
    assert run["seeds"]["published_prefix"] and run["seeds"]["bank"] == "vltsafe-eval-v0"
    assert run["env"]["cell"] == "RandomConst-N6" and run["policy"]["method"] == "constant"


def test_a_better_policy_scores_better():
    bad = evaluate(ConstantPolicy((0, 0, 0)), FAKE, episodes=40, workers=1).records
    good = evaluate(ConstantPolicy((1, 0, 0)), FAKE, episodes=40, workers=1).records
    assert sum(r.outcome == "success" for r in good) > sum(r.outcome == "success" for r in bad)


def test_process_pool_gives_the_serial_records():
    serial = evaluate(ConstantPolicy(), FAKE, episodes=24, workers=1)
    pooled = evaluate(ConstantPolicy(), FAKE, episodes=24, workers=2)
    assert pooled.records == serial.records
    assert pooled.run["workers"] == 2


def test_unpicklable_policy_falls_back_to_serial():
    class Local:  # defined in a function: cannot be pickled for the workers
        def predict(self, obs, deterministic=True):
            return [1.0, 0.0, 0.0], None

    with pytest.warns(RuntimeWarning, match="evaluating serially"):
        evaluation = evaluate(Local(), FAKE, episodes=3, workers=2)
    assert evaluation.run["workers"] == 1 and len(evaluation.records) == 3


def test_resume_skips_finished_seeds_and_reports_new_ones():
    first = evaluate(ConstantPolicy(), FAKE, episodes=10, workers=1)
    seen = []
    resumed = evaluate(ConstantPolicy(), FAKE, episodes=10, workers=1, skip_records=first.records[:6],
                       on_record=seen.append)
    assert resumed.records == first.records
    assert sorted(r.seed for r in seen) == [r.seed for r in first.records[6:]]
    assert resumed.run["resumed_episodes"] == 6


def test_bad_inputs_raise_clear_errors(tmp_path):
    with pytest.raises(ValueError, match="duplicates"):
        evaluate(ConstantPolicy(), FAKE, [1, 1], workers=1)
    with pytest.raises(ValueError, match="unknown method 'ppo'.*scripted"):
        load_policy("ppo")
    with pytest.raises(ValueError, match="needs a checkpoint"):
        load_policy("vltsafe")
    with pytest.raises(FileNotFoundError, match="checkpoint for method 'mlp' not found"):
        load_policy("mlp", tmp_path / "missing")
    (tmp_path / "model.zip").write_bytes(b"x")
    assert resolve_checkpoint(tmp_path / "model", "mlp") == tmp_path / "model.zip"
    with pytest.raises(ValueError, match="unknown method"):
        PolicySpec("random")


def test_terminated_running_episode_is_an_env_bug():
    class Liar:
        spec = None

        def reset(self, seed=None):
            return 0, {"g_x": 1.0, "l_x": -1.0, "violated": ""}

        def step(self, action):
            return 0, 0.0, True, False, {"g_x": 1.0, "l_x": -1.0, "outcome": "running", "violated": ""}

    with warnings.catch_warnings():
        with pytest.raises(RuntimeError, match="terminal outcome"):
            run_episode(Liar(), ConstantPolicy(), 5, versions={"package": "", "mujoco": "", "torch": "",
                                                               "gymnasium": ""})


def test_gif_of_a_rollout(tmp_path):
    imageio = pytest.importorskip("imageio.v3")
    from vltsafe_bench.eval.video import record_rollout

    seed = eval_seeds("RandomConst", 6)[0]
    path, record = record_rollout(ConstantPolicy(), FAKE, seed, tmp_path / "out.gif")
    frames = imageio.imread(path, index=None)
    assert frames.shape[0] == record.length + 1  # reset frame + one per step
    assert record == evaluate(ConstantPolicy(), FAKE, [seed], workers=1).records[0]
    with pytest.raises(ValueError, match=".gif"):
        record_rollout(ConstantPolicy(), FAKE, seed, tmp_path / "out.avi")


def test_missing_checkpoint_fails_before_any_worker_starts(tmp_path):
    spec = PolicySpec("vltsafe", str(tmp_path / "gone.zip"))
    with pytest.raises(FileNotFoundError, match="gone.zip"):
        evaluate(spec, FAKE, episodes=2, workers=2)


def test_a_worker_that_cannot_start_reports_why():
    spec = PolicySpec("scripted", loader="tests.fakes:failing_train")  # wrong arity on purpose
    with pytest.raises(RuntimeError, match="evaluation worker could not start: TypeError"):
        evaluate(spec, FAKE, episodes=2, workers=2)


def test_one_pool_serves_several_cells_with_the_serial_records():
    from vltsafe_bench.eval.rollout import EvaluationPool

    policy = ConstantPolicy()
    with EvaluationPool(policy, workers=2) as pool:
        for n in (2, 6):
            env = fake_cell_id("AllFragileConst", n)
            pooled = evaluate(policy, env, episodes=6, pool=pool)
            assert pooled.records == evaluate(policy, env, episodes=6, workers=1).records
            assert pooled.run["workers"] == 2


def test_a_serial_evaluation_acts_on_one_torch_thread_even_when_loading_imports_torch():
    # Two evaluations side by side ran 11x slower while the policy acted on torch's default
    # threads: its loader imported torch only inside the single-thread section.
    import os
    import subprocess
    import sys
    from pathlib import Path

    code = """
import sys
import tests.fakes as fakes
from vltsafe_bench.eval.policies import PolicySpec
from vltsafe_bench.eval.rollout import evaluate
assert "torch" not in sys.modules
spec = PolicySpec("scripted", loader="tests.fakes:load_torch_probe_policy")
evaluate(spec, fakes.fake_cell_id("RandomConst", 6), seeds=[11, 12], workers=1, progress=False)
import torch
print(sorted(set(fakes.THREADS_SEEN)), torch.get_num_threads())
"""
    env = {**os.environ, "OMP_NUM_THREADS": "3"}  # torch's default then is more than one thread
    seen, after = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120,
                                 cwd=Path(__file__).resolve().parents[2], check=True).stdout.splitlines()[-1].split()
    assert seen == "[1]" and int(after) > 1  # one thread while acting, the default again afterwards
