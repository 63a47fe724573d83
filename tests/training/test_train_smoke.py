"""Smoke runs of every baseline on the real env: train a few hundred steps, save, load, predict."""
import json

import gymnasium as gym
import numpy as np
import pytest

from vltsafe_bench.training import METHODS, get_preset, train


@pytest.mark.slow
@pytest.mark.parametrize("method", METHODS)
def test_smoke_preset_trains_saves_loads_and_predicts(method, tmp_path):
    from vltsafe_bench.eval.policies import load_policy

    config = get_preset(method, "smoke", domain="AllFragileConst", n_objects=2, device="cpu")
    path = train(config, tmp_path, method=method, preset_name="smoke", progress_bar=False)
    record = json.loads((tmp_path / "train.json").read_text())
    assert record["num_timesteps"] == config.total_steps and record["n_updates"] > 0
    evaluations = json.loads((tmp_path / "evaluations.json").read_text())
    assert {"success", "stack_fail", "object_fail"} <= set(evaluations[-1]["rates"])

    model = load_policy(method, path)  # checks the policy class against the method
    env = gym.make("VLTSafe/AllFragileConst-N3-v0")  # another clutter count (padded slots)
    obs, _ = env.reset(seed=1)
    action, _ = model.predict(obs, deterministic=True)
    assert action.shape == (3,) and np.all(np.abs(action) <= 1.0)
    obs, *_ = env.step(action)
    env.close()
