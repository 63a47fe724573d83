"""ReachAvoidDDPG and its replay buffer: which margins are stored, episode ends, the update."""
import numpy as np
import pytest
import torch
from gymnasium.wrappers import TimeLimit

import vltsafe_bench.algos.ddpg as ddpg_module
from tests.toy_reach_avoid import PointReachAvoidEnv, safety_margin, target_margin
from vltsafe_bench.algos import ReachAvoidDDPG, ReachAvoidReplayBuffer
from vltsafe_bench.algos.buffer import margins_from_infos


def make_model(env=None, **kwargs):
    defaults = dict(learning_starts=50, batch_size=32, buffer_size=2000, train_freq=10, gradient_steps=2,
                    policy_kwargs=dict(net_arch=[16, 16]), seed=0, device="cpu")
    defaults.update(kwargs)
    return ReachAvoidDDPG("MultiInputPolicy", env or PointReachAvoidEnv(), **defaults)


def test_buffer_stores_the_margins_of_the_returned_state():
    """The decision under test: each transition (s, a, s') carries l and g of s' (info of the step),
    also at episode ends, where s' is the terminal observation and not the next reset."""
    model = make_model()
    model.learn(300)
    buf = model.replay_buffer
    n = buf.pos
    nxt = buf.next_observations["state"][:n, 0].astype(np.float64)
    cur = buf.observations["state"][:n, 0].astype(np.float64)
    np.testing.assert_allclose(buf.margins[:n, 0, 0], target_margin(nxt), atol=1e-5)
    np.testing.assert_allclose(buf.margins[:n, 0, 1], safety_margin(nxt), atol=1e-5)
    assert not np.allclose(buf.margins[:n, 0, 0], target_margin(cur), atol=1e-3)
    ends = buf.dones[:n, 0] > 0
    assert ends.sum() >= 5
    # a terminated s' sits on the far side of a margin's zero; the next start is non-terminal
    l_end, g_end = buf.margins[:n, 0, 0][ends], buf.margins[:n, 0, 1][ends]
    assert np.all((l_end > 0) | (g_end < 0))


def test_truncated_transitions_are_not_terminal_in_samples():
    env = TimeLimit(PointReachAvoidEnv(), max_episode_steps=3)  # truncates long before the drift ends
    model = make_model(env, learning_starts=10_000)  # collect only
    model.learn(200)
    buf = model.replay_buffer
    n = buf.pos
    truncated = buf.timeouts[:n, 0] > 0
    terminated = (buf.dones[:n, 0] > 0) & ~truncated
    assert truncated.any() and terminated.any()
    samples = buf._get_samples(np.arange(n))
    np.testing.assert_array_equal(samples.dones[:, 0].numpy(), terminated.astype(np.float32))
    np.testing.assert_allclose(samples.l_next[:, 0].numpy(), buf.margins[:n, 0, 0])
    np.testing.assert_allclose(samples.g_next[:, 0].numpy(), buf.margins[:n, 0, 1])


def test_missing_or_nan_margins_are_rejected():
    with pytest.raises(ValueError, match="g_x"):
        margins_from_infos([{"l_x": 0.1}])
    with pytest.raises(ValueError, match="NaN"):
        margins_from_infos([{"l_x": float("nan"), "g_x": 0.0}])
    out = margins_from_infos([{"l_x": -0.2, "g_x": float("inf")}])
    assert out.tolist() == [[pytest.approx(-0.2), float("inf")]]


def test_train_feeds_scaled_margins_of_s_prime_and_termination_to_the_backup(monkeypatch):
    model = make_model(margin_scale=1000.0, learning_starts=10_000)
    model.learn(200)
    seen = {}
    original = ddpg_module.reach_avoid_target

    def spy(l_next, g_next, q_next, terminated, gamma):
        seen.update(l=l_next.clone(), g=g_next.clone(), done=terminated.clone(), gamma=gamma)
        return original(l_next, g_next, q_next, terminated, gamma)

    monkeypatch.setattr(ddpg_module, "reach_avoid_target", spy)
    buf = model.replay_buffer
    inds = np.arange(buf.pos)
    monkeypatch.setattr(buf, "sample", lambda batch_size, env=None: buf._get_samples(inds))
    model.train(gradient_steps=1, batch_size=buf.pos)
    np.testing.assert_allclose(seen["l"][:, 0].numpy(), 1000.0 * buf.margins[: buf.pos, 0, 0], rtol=1e-6)
    np.testing.assert_allclose(seen["g"][:, 0].numpy(), 1000.0 * buf.margins[: buf.pos, 0, 1], rtol=1e-6)
    np.testing.assert_array_equal(seen["done"][:, 0].numpy(), buf.dones[: buf.pos, 0])
    assert seen["gamma"] == model.gamma


def test_one_update_moves_the_critic_towards_the_target():
    torch.manual_seed(0)
    model = make_model(learning_starts=10_000, learning_rate=1e-2, margin_scale=1.0, q_loss_scale=1.0,
                       max_grad_norm=None, tau=1.0)
    model.learn(300)
    buf = model.replay_buffer
    data = buf._get_samples(np.arange(buf.pos))

    def loss():
        with torch.no_grad():
            q_next = model.critic_target.q1_forward(data.next_observations, model.actor_target(data.next_observations))
            y = ddpg_module.reach_avoid_target(data.l_next, data.g_next, q_next, data.dones, model.gamma)
            return float(((model.critic.q1_forward(data.observations, data.actions) - y) ** 2).mean())

    before = loss()
    model.replay_buffer.sample = lambda batch_size, env=None: data
    model.train(gradient_steps=20, batch_size=buf.pos)
    assert loss() < before


def test_start_steps_are_random_and_independent_of_learning_starts():
    model = make_model(learning_starts=5, start_steps=100, action_noise=None)
    model._setup_learn(200)
    model.num_timesteps = 50
    a1, _ = model._sample_action(model.learning_starts)
    a2, _ = model._sample_action(model.learning_starts)
    assert not np.allclose(a1, a2)  # uniform draws
    model.num_timesteps = 150
    a3, _ = model._sample_action(model.learning_starts)
    a4, _ = model._sample_action(model.learning_starts)
    np.testing.assert_allclose(a3, a4)  # the deterministic policy, no noise
    assert make_model(learning_starts=77).start_steps == 77


@pytest.mark.parametrize("kwargs, match", [
    (dict(margin_scale=0.0), "margin_scale"),
    (dict(q_loss_scale=-1.0), "q_loss_scale"),
    (dict(max_grad_norm=0.0), "max_grad_norm"),
    (dict(replay_buffer_class=object), "replay_buffer_class"),
])
def test_bad_hyperparameters_are_rejected(kwargs, match):
    with pytest.raises(ValueError, match=match):
        make_model(**kwargs)


def test_save_and_load_keep_hyperparameters_and_predictions(tmp_path):
    model = make_model(margin_scale=1000.0, q_loss_scale=1000.0, start_steps=30)
    model.learn(120)
    model.save(tmp_path / "m")
    model.save_replay_buffer(tmp_path / "buf")
    loaded = ReachAvoidDDPG.load(tmp_path / "m", env=PointReachAvoidEnv(), device="cpu")
    loaded.load_replay_buffer(tmp_path / "buf")
    assert (loaded.margin_scale, loaded.q_loss_scale, loaded.start_steps) == (1000.0, 1000.0, 30)
    assert isinstance(loaded.replay_buffer, ReachAvoidReplayBuffer)
    np.testing.assert_array_equal(loaded.replay_buffer.margins, model.replay_buffer.margins)
    obs = {"state": np.array([[-0.5, 0.2]], np.float32)}
    np.testing.assert_allclose(loaded.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0])


@pytest.mark.parametrize("steps", [150, 2500])  # partly filled; full and wrapped around (capacity 2000)
def test_buffer_pickles_its_filled_rows_and_restores_them(steps, tmp_path):
    import pickle

    model = make_model(learning_starts=10_000)
    model.learn(steps)
    buf = model.replay_buffer
    data = pickle.dumps(buf)
    copy = pickle.loads(data)
    assert (copy.pos, copy.full, copy.buffer_size) == (buf.pos, buf.full, buf.buffer_size)
    for key in ("actions", "rewards", "dones", "timeouts", "margins"):
        np.testing.assert_array_equal(getattr(copy, key), getattr(buf, key))
    for key in ("observations", "next_observations"):
        for k in buf.observations:
            np.testing.assert_array_equal(getattr(copy, key)[k], getattr(buf, key)[k])
    if not buf.full:
        assert len(data) < 0.2 * len(pickle.dumps(buf.__dict__))
    copy.add({"state": np.zeros((1, 2), np.float32)}, {"state": np.ones((1, 2), np.float32)},
             np.zeros((1, 1), np.float32), np.zeros(1), np.zeros(1), [{"l_x": -0.1, "g_x": 0.2}])


def test_polyak_average_matches_sb3_polyak_update():
    import torch
    from stable_baselines3.common.utils import polyak_update

    from vltsafe_bench.algos.ddpg import polyak_average

    gen = torch.Generator().manual_seed(1)
    online = [torch.randn(3, 4, generator=gen), torch.randn(7, generator=gen)]
    target = [torch.randn(3, 4, generator=gen), torch.randn(7, generator=gen)]
    expected = [t.clone() for t in target]
    polyak_update(online, expected, 0.005)
    polyak_average(online, target, 0.005)
    for got, want in zip(target, expected):
        torch.testing.assert_close(got, want)
