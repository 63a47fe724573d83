"""The multi-mode actor head: selection, its place in the SB3 policy, and its cloning loss."""
import math

import numpy as np
import pytest
import torch
from gymnasium import spaces

from vltsafe_bench.algos.demo_losses import behaviour_cloning_loss, mode_cloning_loss
from vltsafe_bench.core.features import N_FEATURES, N_TOKENS
from vltsafe_bench.policies import TransformerConfig, VLTSafePolicy
from vltsafe_bench.policies.modes import ModeHead, selected

OBS_SPACE = spaces.Dict({
    "tokens": spaces.Box(-np.inf, np.inf, (N_TOKENS, N_FEATURES), np.float32),
    "token_mask": spaces.Box(0.0, 1.0, (N_TOKENS,), np.float32),
})
ACT_SPACE = spaces.Box(-1.0, 1.0, (3,), np.float32)


def test_selected_takes_the_best_scored_candidate_of_each_row():
    values = torch.arange(2 * 3 * 2, dtype=torch.float32).view(2, 3, 2)
    scores = torch.tensor([[0.1, 2.0, -1.0], [5.0, 0.0, 4.9]])
    torch.testing.assert_close(selected(values, scores), torch.stack([values[0, 1], values[1, 0]]))


def test_mode_head_acts_with_its_best_scored_candidate():
    torch.manual_seed(0)
    head = ModeHead(8, 3, [16], modes=4, activation=torch.nn.SiLU)
    features = torch.randn(5, 8)
    pre_tanh, scores = head.candidates(features)
    assert pre_tanh.shape == (5, 4, 3) and scores.shape == (5, 4)
    torch.testing.assert_close(head(features), torch.tanh(pre_tanh[torch.arange(5), scores.argmax(1)]))
    with pytest.raises(ValueError, match="modes >= 2"):
        ModeHead(8, 3, [16], modes=1, activation=torch.nn.SiLU)


def test_policy_builds_a_mode_head_only_when_asked():
    plain = VLTSafePolicy(OBS_SPACE, ACT_SPACE, lambda _: 1e-4)
    moded = VLTSafePolicy(OBS_SPACE, ACT_SPACE, lambda _: 1e-4, transformer=TransformerConfig(actor_modes=4))
    assert not isinstance(plain.actor.mu, ModeHead)
    assert isinstance(moded.actor.mu, ModeHead) and isinstance(moded.actor_target.mu, ModeHead)
    assert moded.actor.mu.modes == 4
    # the optimiser trains the mode head, not a discarded tanh head
    optimised = {id(p) for group in moded.actor.optimizer.param_groups for p in group["params"]}
    assert {id(p) for p in moded.actor.mu.parameters()} <= optimised
    with pytest.raises(ValueError, match="actor_modes"):
        TransformerConfig(actor_modes=0)


def test_mode_loss_pulls_only_the_nearest_candidate_and_teaches_its_score():
    candidates = torch.tensor([[[0.9, 0.0], [-0.9, 0.0]]], requires_grad=True)  # (1, 2, 2)
    scores = torch.zeros(1, 2, requires_grad=True)
    loss = mode_cloning_loss(candidates, scores, torch.tensor([[1.0, 0.0]]), torch.ones(1, 1), spread_weight=0.0)
    loss.backward()
    assert candidates.grad[0, 0, 0] < 0 and torch.count_nonzero(candidates.grad[0, 1]) == 0
    assert scores.grad[0, 0] < 0 < scores.grad[0, 1]  # raise the nearest candidate's score
    # a row the Q-filter drops contributes nothing
    zero = mode_cloning_loss(candidates, scores, torch.tensor([[1.0, 0.0]]), torch.zeros(1, 1))
    assert zero.item() == 0.0


def test_the_choice_weight_scales_only_the_scores_term():
    candidates = torch.tensor([[[0.9, 0.0], [-0.9, 0.0]]])
    scores, label, keep = torch.zeros(1, 2), torch.tensor([[1.0, 0.0]]), torch.ones(1, 1)
    loss = {w: mode_cloning_loss(candidates, scores, label, keep, choice_weight=w, spread_weight=0.0).item()
            for w in (0.0, 0.1, 1.0)}
    # nearest error 0.01; the cross-entropy of two equal scores is log 2
    assert loss[0.0] == pytest.approx(0.01)
    assert loss[1.0] - loss[0.0] == pytest.approx(10 * (loss[0.1] - loss[0.0])) == pytest.approx(math.log(2))


def _fit(modes: int, steps: int = 300) -> torch.Tensor:
    """Clone, on one state, a demonstrator that answers -1 or +1 in x half the time each."""
    torch.manual_seed(0)
    features = torch.randn(1, 8).repeat(64, 1)
    labels = torch.zeros(64, 2)
    labels[:32, 0], labels[32:, 0] = 1.0, -1.0
    keep = torch.ones(64, 1)
    net = (torch.nn.Sequential(torch.nn.Linear(8, 16), torch.nn.SiLU(), torch.nn.Linear(16, 2)) if modes == 1
           else ModeHead(8, 2, [16], modes, torch.nn.SiLU))

    def act(f):
        return torch.tanh(net(f)) if modes == 1 else net(f)

    def loss_of(f):
        if modes == 1:
            return behaviour_cloning_loss(act(f), labels, keep)
        pre_tanh, scores = net.candidates(f)
        return mode_cloning_loss(torch.tanh(pre_tanh), scores, labels, keep)
    optimiser = torch.optim.Adam(net.parameters(), lr=1e-2)
    for _ in range(steps):
        optimiser.zero_grad()
        loss_of(features).backward()
        optimiser.step()
    with torch.no_grad():
        return act(features[:1])[0]


def test_single_head_averages_two_demonstrated_choices_and_the_mode_head_commits_to_one():
    assert abs(float(_fit(modes=1)[0])) < 0.1  # the average of left and right: straight on
    assert abs(float(_fit(modes=4)[0])) > 0.9  # one of the two choices


def _model(modes: int, horizon: int = 1):
    import gymnasium as gym
    from stable_baselines3.common.logger import configure

    from vltsafe_bench.algos import ReachAvoidDDPG

    class Spaces(gym.Env):  # only the spaces: the model learns from a buffer, never steps
        observation_space, action_space = OBS_SPACE, ACT_SPACE

    small = TransformerConfig(n_embd=16, ff_hidden=32, actor_modes=modes, actor_horizon=horizon)
    model = ReachAvoidDDPG(VLTSafePolicy, Spaces(), buffer_size=10, learning_rate=3e-3, device="cpu", seed=0,
                           policy_kwargs=dict(transformer=small))
    model.set_logger(configure(None, []))
    return model


def _two_choice_demonstrations(n: int = 64):
    """One scene, demonstrated half the time with x = +0.8 and half with x = -0.8."""
    from vltsafe_bench.algos import ReachAvoidReplayBuffer

    rng = np.random.default_rng(0)
    tokens = np.repeat(rng.normal(0, 0.2, (1, N_TOKENS, N_FEATURES)).astype(np.float32), n, axis=0)
    mask = np.zeros((n, N_TOKENS), np.float32)
    mask[:, :9] = 1.0
    obs = {"tokens": tokens, "token_mask": mask}
    actions = np.zeros((n, 3), np.float32)
    actions[: n // 2, 0], actions[n // 2 :, 0] = 0.8, -0.8
    zeros = np.zeros(n, np.float32)
    return obs, ReachAvoidReplayBuffer.from_transitions(OBS_SPACE, ACT_SPACE, obs, obs, actions, zeros - 0.1,
                                                        zeros + 0.1, zeros, device="cpu")


@pytest.mark.parametrize("modes", [1, 3])
def test_cloning_through_ddpg_commits_to_one_choice_only_with_modes(modes, tmp_path):
    model = _model(modes)
    obs, demos = _two_choice_demonstrations()
    model.set_demonstrations(demos)
    model.pretrain_actor(steps=150, batch_size=32)
    one = {k: torch.as_tensor(v[:1]) for k, v in obs.items()}
    x = model.actor(one)[0, 0].item()
    assert (abs(x) > 0.7) if modes > 1 else (abs(x) < 0.2)
    # saving and loading keep the head and its answers
    from vltsafe_bench.algos import ReachAvoidDDPG

    model.save(tmp_path / "m.zip")
    loaded = ReachAvoidDDPG.load(tmp_path / "m.zip", device="cpu")
    assert isinstance(loaded.actor.mu, ModeHead) == (modes > 1)
    numpy_obs = {k: v[0] for k, v in obs.items()}
    np.testing.assert_allclose(loaded.predict(numpy_obs, deterministic=True)[0],
                               model.predict(numpy_obs, deterministic=True)[0], atol=1e-6)


def test_the_critics_choice_is_the_candidate_it_values_most_not_the_best_scored():
    model = _model(modes=4)
    obs, _ = _two_choice_demonstrations(n=5)
    batch = {k: torch.as_tensor(v) for k, v in obs.items()}
    pre_tanh, scores = model.actor_candidates(batch)
    candidates = torch.tanh(pre_tanh)  # (5, 4, 3)
    wanted = (scores.argmax(dim=1) + 1) % 4  # never the candidate the scores choose
    values = torch.zeros(5 * 4)
    values[torch.arange(5) * 4 + wanted] = 1.0  # rows are scored candidate by candidate
    model.critic.q1_forward = lambda _obs, actions: values[:, None]
    torch.testing.assert_close(model.critic_choice(batch), candidates[torch.arange(5), wanted])
