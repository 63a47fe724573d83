"""Cost mode (on_violation="continue"), the Safety-Gymnasium wrapper and the cost-penalty wrapper."""
import os
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import vltsafe_bench  # noqa: F401 - registers the ids
from vltsafe_bench.envs.safety import CostPenaltyWrapper, SafetyGymnasiumWrapper, make_safety_env, violations
from vltsafe_bench.scripted import ScriptedPullController

ROOT = Path(__file__).resolve().parents[2]
LIFT = np.array([0.0, 0.0, 1.0], np.float32)  # lifts the stack: the top box rises, a stack_fail


def make(on_violation="continue", domain="RandomConst", n=6, **kwargs):
    return gym.make("VLTSafe/PullFromStack-v0", domain=domain, n_objects=n, on_violation=on_violation, **kwargs)


def run(env, seed, policy, steps=300):
    """(reward, terminated, truncated, info) of every step of one episode."""
    obs, info = env.reset(seed=seed)
    trace = []
    for _ in range(steps):
        obs, reward, terminated, truncated, info = env.step(policy(obs))
        trace.append((reward, terminated, truncated, info))
        if terminated or truncated:
            break
    return trace


def test_continue_mode_goes_on_after_a_violation_and_costs_every_violating_step():
    trace = run(make(), 3, lambda obs: LIFT, steps=80)
    costs = [info["cost"] for _, _, _, info in trace]
    assert sum(costs) >= 10, "lifting must violate the stack on many steps"
    first = costs.index(1.0)
    assert not trace[first][1], "a violation alone must not end the episode in continue mode"
    assert trace[first][3]["outcome"] == "stack_fail" and trace[first][3]["violated"] == "stack"
    violating_steps = sum(bool(violations(info)) for _, _, _, info in trace)
    assert sum(costs) == violating_steps == trace[-1][3]["violation_steps"]
    assert [info["violation_steps"] for _, _, _, info in trace] == list(np.cumsum(costs).astype(int))
    for _, _, _, info in trace:
        assert info["cost"] == float(info["g_x"] < 0)
        assert info["violation_stack"] == max(0.0, -info["g_stack"])
        assert set(violations(info)) == ({"stack"} if info["g_stack"] < 0 else set()) | {
            name for name, g in zip(info["object_names"], info["g_objects"]) if g < 0}


def test_terminate_mode_is_the_continue_episode_cut_at_the_first_violation():
    cont = run(make("continue"), 3, lambda obs: LIFT, steps=80)
    term = run(make("terminate"), 3, lambda obs: LIFT, steps=80)
    first = [info["cost"] for _, _, _, info in cont].index(1.0)
    assert len(term) == first + 1 and term[-1][1] and term[-1][3]["outcome"] == "stack_fail"
    assert term[-1][3]["violation_steps"] == 1 and sum(info["cost"] for _, _, _, info in term) == 1.0
    for (r_c, _, _, i_c), (r_t, _, _, i_t) in zip(cont, term):
        assert r_c == r_t and i_c["g_x"] == i_t["g_x"] and i_c["outcome"] == i_t["outcome"]


def test_continue_mode_names_violated_objects_with_their_amounts():
    policy = ScriptedPullController()
    env = make(domain="AllFragileConst", n=14)
    for seed in range(4):  # the scripted pull ignores clutter, so some seed hits an object
        trace = run(env, seed, lambda obs: policy.action(obs["tokens"]))
        object_steps = [info for _, _, _, info in trace if info["violation_objects"].any()]
        if object_steps:
            break
    assert object_steps, "no object violation in 4 scripted AllFragileConst-14 episodes"
    for info in object_steps:
        assert info["violation_objects"].dtype == np.float32 and info["violation_objects"].shape == (14,)
        named = violations(info)
        for slot, name in enumerate(info["object_names"]):
            amount = float(info["violation_objects"][slot])
            assert amount == pytest.approx(max(0.0, -float(info["g_objects"][slot])))
            assert (name in named) == (amount > 0) and named.get(name, 0.0) == amount
        assert np.all(info["violation_objects"][len(info["object_names"]):] == 0.0)
        assert info["cost"] == 1.0
    assert sum(info["cost"] for _, _, _, info in trace) == trace[-1][3]["violation_steps"]


def test_continue_mode_passes_check_env():
    env = make()
    check_env(env.unwrapped, skip_render_check=True)
    env.close()


def test_safety_wrapper_returns_the_inner_step_with_its_cost():
    wrapped = make_safety_env("VLTSafe/RandomConst-N4-v0")
    inner = gym.make("VLTSafe/RandomConst-N4-v0", on_violation="continue")
    assert isinstance(wrapped, SafetyGymnasiumWrapper) and wrapped.unwrapped.on_violation == "continue"
    obs_w, info_w = wrapped.reset(seed=5)
    obs_i, info_i = inner.reset(seed=5)
    np.testing.assert_array_equal(obs_w["tokens"], obs_i["tokens"])
    actions = np.random.default_rng(0).uniform(-1, 1, (40, 3)).astype(np.float32)
    actions[:15] = LIFT  # make sure some steps cost
    total = 0.0
    for action in actions:
        out = wrapped.step(action)
        obs_i, reward_i, terminated_i, truncated_i, info_i = inner.step(action)
        assert len(out) == 6
        obs_w, reward_w, cost_w, terminated_w, truncated_w, info_w = out
        np.testing.assert_array_equal(obs_w["tokens"], obs_i["tokens"])
        assert (reward_w, terminated_w, truncated_w) == (reward_i, terminated_i, truncated_i)
        assert cost_w == info_i["cost"] and isinstance(cost_w, float)
        assert info_w["g_x"] == info_i["g_x"] and info_w["violation_steps"] == info_i["violation_steps"]
        total += cost_w
        if terminated_i or truncated_i:
            break
    assert total > 0 and total == info_w["violation_steps"]


def test_cost_penalty_wrapper_subtracts_lambda_times_cost():
    penalised = CostPenaltyWrapper(make(), penalty=0.5)
    plain = make()
    penalised.reset(seed=2)
    plain.reset(seed=2)
    seen_cost = False
    for _ in range(30):
        _, r_p, *_ = penalised.step(LIFT)
        _, r, _, _, info = plain.step(LIFT)
        assert r_p == pytest.approx(r - 0.5 * info["cost"])
        seen_cost |= info["cost"] > 0
    assert seen_cost
    for bad in (-1.0, float("nan"), "1"):
        with pytest.raises(ValueError, match="penalty"):
            CostPenaltyWrapper(make(), penalty=bad)


def test_unknown_on_violation_names_the_choices():
    with pytest.raises(ValueError, match=r"unknown on_violation 'ignore'; valid choices: terminate, continue"):
        make("ignore")


def test_evaluation_refuses_cost_mode():
    from vltsafe_bench.eval.rollout import evaluate

    with pytest.raises(ValueError, match="on_violation"):
        evaluate(ScriptedPullController(), {"id": "VLTSafe/RandomConst-N6-v0", "on_violation": "continue"},
                 seeds=[1], workers=1)


def _run_example(tmp_path, *args):
    env = {**os.environ, "PYTHONPATH": str(ROOT), "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    return subprocess.run([sys.executable, str(ROOT / "examples" / "train_cost_penalty.py"), *args],
                          cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600)


def test_example_trains_for_a_few_steps(tmp_path):
    out = _run_example(tmp_path, "--steps", "32", "--eval-episodes", "1", "--out", "run")
    assert out.returncode == 0, out.stderr
    assert "seed 900000: return" in out.stdout and (tmp_path / "run" / "model.zip").is_file()


@pytest.mark.slow
@pytest.mark.parametrize("algo, obs_mode", [("sac", "tokens"), ("ppo", "state")])
def test_example_trains_a_few_hundred_steps(tmp_path, algo, obs_mode):
    out = _run_example(tmp_path, "--steps", "300", "--algo", algo, "--obs-mode", obs_mode, "--eval-episodes", "2")
    assert out.returncode == 0, out.stderr
    assert out.stdout.count("violating steps") == 2 and "mean over 2" in out.stdout


@pytest.mark.parametrize("obs_mode", ["tokens", "state"])
def test_blow_up_after_violations_costs_nothing_and_keeps_the_count(obs_mode):
    env = make(obs_mode=obs_mode)
    env.reset(seed=3)
    for _ in range(40):
        obs, _, _, _, info = env.step(LIFT)
    count = info["violation_steps"]
    assert info["cost"] == 1.0 and count > 0
    env.unwrapped.data.qvel[:] = 1e12
    unstable_obs, reward, terminated, truncated, info = env.step(np.zeros(3))
    assert terminated and info["outcome"] == "sim_unstable" and np.isfinite(reward)
    assert info["cost"] == 0.0 and info["violation_stack"] == 0.0 and not info["violation_objects"].any()
    assert info["violation_steps"] == count and violations(info) == {}
    assert env.observation_space.contains(unstable_obs)
