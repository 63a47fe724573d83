"""ReachAvoidDDPG against ground truth: the toy reach-avoid problem solved by value iteration."""
import numpy as np
import pytest
import torch
from stable_baselines3.common.noise import NormalActionNoise

from tests.toy_reach_avoid import (
    PointReachAvoidEnv,
    reach_avoid_value_iteration,
    safety_margin,
    target_margin,
)
from vltsafe_bench.algos import ReachAvoidDDPG, state_value

GAMMA = 0.99


@pytest.fixture(scope="module")
def ground_truth():
    value, points = reach_avoid_value_iteration(gamma=1.0)
    l, g = target_margin(points), safety_margin(points)
    running = (l <= 0) & (g >= 0)  # the states where the critic matters (others are decided by l, g)
    return points, l, g, running, value > 0


def test_ground_truth_set_is_a_nontrivial_part_of_the_free_space(ground_truth):
    points, l, g, running, in_set = ground_truth
    frac = in_set[running].mean()
    assert 0.5 < frac < 0.8
    # "safe now" is a poor predictor here, so the learned check below has teeth
    assert ((g[running] > 0) == in_set[running]).mean() < 0.75
    # the discounted problem the learner solves has (nearly) the same zero level set
    discounted, _ = reach_avoid_value_iteration(gamma=GAMMA)
    assert ((discounted[running] > 0) == in_set[running]).mean() > 0.98


def test_env_reports_margins_of_the_returned_state_and_terminates_on_them():
    env = PointReachAvoidEnv()
    obs, info = env.reset(seed=0)
    p = obs["state"].astype(np.float64)
    assert info["l_x"] == pytest.approx(target_margin(p), abs=1e-6)
    for _ in range(100):
        obs, reward, terminated, truncated, info = env.step(np.array([0.0], np.float32))
        p = obs["state"].astype(np.float64)
        assert info["g_x"] == pytest.approx(safety_margin(p), abs=1e-6)
        assert reward == min(info["l_x"], info["g_x"])
        if terminated or truncated:
            assert terminated == (info["l_x"] > 0 or info["g_x"] < 0)
            break
    assert terminated or truncated


@pytest.mark.slow
def test_learned_value_sign_matches_the_reach_avoid_set(ground_truth):
    points, l, g, running, in_set = ground_truth
    torch.set_num_threads(1)
    model = ReachAvoidDDPG(
        "MultiInputPolicy", PointReachAvoidEnv(), learning_rate=1e-3, buffer_size=50_000, learning_starts=1000,
        batch_size=256, gamma=GAMMA, tau=0.05, train_freq=10, gradient_steps=10,
        action_noise=NormalActionNoise(np.zeros(1), 0.3 * np.ones(1)),
        margin_scale=1.0, q_loss_scale=1.0, max_grad_norm=None, policy_kwargs=dict(net_arch=[64, 64]),
        seed=0, device="cpu",
    )
    model.learn(4000)
    obs = {"state": torch.as_tensor(points.reshape(-1, 2), dtype=torch.float32)}
    with torch.no_grad():
        q = model.critic.q1_forward(obs, model.actor(obs)).double().reshape(l.shape)  # Q(s, mu(s)) = V(s')
    value = state_value(torch.as_tensor(l), torch.as_tensor(g), q, GAMMA).numpy()  # V(s), one backup away
    agreement = ((value[running] > 0) == in_set[running]).mean()
    print(f"\nsign agreement with the reach-avoid set on {running.sum()} non-terminal grid states: {agreement:.3f}")
    assert agreement >= 0.90
