"""Action chunks of the multi-mode actor: the head, the labels of later steps, their cloning."""
import numpy as np
import pytest
import torch

from tests.policies.test_modes import ACT_SPACE, OBS_SPACE, _two_choice_demonstrations
from vltsafe_bench.algos.buffer import ReachAvoidReplayBuffer, later_labels
from vltsafe_bench.algos.demo_losses import chunk_error, mode_cloning_loss
from vltsafe_bench.policies import TransformerConfig, VLTSafePolicy
from vltsafe_bench.policies.modes import ModeHead

NAN = float("nan")


def test_a_chunk_head_acts_with_the_first_step_of_its_best_scored_candidate():
    torch.manual_seed(0)
    head = ModeHead(8, 3, [16], modes=4, activation=torch.nn.SiLU, horizon=3)
    features = torch.randn(5, 8)
    chunks, scores = head.chunks(features)
    assert chunks.shape == (5, 4, 3, 3) and scores.shape == (5, 4)
    first, same_scores = head.candidates(features)
    torch.testing.assert_close(first, chunks[:, :, 0])
    torch.testing.assert_close(same_scores, scores)
    torch.testing.assert_close(head(features), torch.tanh(chunks[torch.arange(5), scores.argmax(1), 0]))
    with pytest.raises(ValueError, match="horizon >= 1"):
        ModeHead(8, 3, [16], modes=4, activation=torch.nn.SiLU, horizon=0)


def test_the_config_refuses_a_horizon_without_a_mode_head_and_the_policy_builds_it():
    with pytest.raises(ValueError, match="actor_horizon must be >= 1, got 0"):
        TransformerConfig(actor_modes=4, actor_horizon=0)
    with pytest.raises(ValueError, match="needs a mode head"):
        TransformerConfig(actor_horizon=3)
    policy = VLTSafePolicy(OBS_SPACE, ACT_SPACE, lambda _: 1e-4,
                           transformer=TransformerConfig(actor_modes=4, actor_horizon=3))
    assert policy.actor.mu.horizon == 3 and policy.actor_target.mu.horizon == 3


def test_later_labels_stop_at_each_episodes_end():
    labels = np.arange(5, dtype=np.float32)[:, None]  # two episodes: rows 0-2 and 3-4
    later = later_labels(labels, [3, 2], steps=2)[..., 0]
    np.testing.assert_array_equal(later, [[1, 2], [2, NAN], [NAN, NAN], [4, NAN], [NAN, NAN]])
    with pytest.raises(ValueError, match="add up to 4 rows, but 5"):
        later_labels(labels, [3, 1], steps=2)


def test_chunk_error_averages_over_the_labelled_steps_only():
    chunks = torch.tensor([[[[1.0], [3.0]], [[0.0], [0.0]]]])  # (1, 2 candidates, 2 steps, 1)
    labels = torch.tensor([[[0.0], [NAN]]])
    torch.testing.assert_close(chunk_error(chunks, labels), torch.tensor([[1.0, 0.0]]))
    torch.testing.assert_close(chunk_error(chunks, torch.full((1, 2, 1), NAN)), torch.zeros(1, 2))


def test_the_later_labels_decide_which_candidate_a_label_pulls():
    # two candidates with the same first step; only their later steps tell the manoeuvres apart
    first = torch.tensor([[[0.5, 0.0], [0.5, 0.0]]])  # (1, 2, 2)
    later = torch.tensor([[[[0.9, 0.0]], [[-0.9, 0.0]]]], requires_grad=True)  # (1, 2, 1, 2)
    scores = torch.zeros(1, 2, requires_grad=True)
    label, keep = torch.tensor([[0.5, 0.0]]), torch.ones(1, 1)
    loss = mode_cloning_loss(first, scores, label, keep, spread_weight=0.0, later_steps=later,
                             later_labels=torch.tensor([[[-1.0, 0.0]]]))
    loss.backward()
    assert scores.grad[0, 1] < 0 < scores.grad[0, 0]  # the second candidate's score rises
    assert torch.count_nonzero(later.grad[0, 0]) == 0 and later.grad[0, 1, 0, 0] > 0
    # without later labels (the episode ended) the loss is the one-step loss
    for none_later in (torch.full((1, 1, 2), NAN), torch.zeros(1, 0, 2)):
        unlabelled = mode_cloning_loss(first, scores, label, keep, later_steps=later[:, :, : none_later.shape[1]],
                                       later_labels=none_later)
        assert unlabelled.item() == pytest.approx(mode_cloning_loss(first, scores, label, keep).item())


def test_the_buffer_keeps_the_later_labels_through_sampling_and_pickling():
    import pickle

    obs, one_step = _two_choice_demonstrations(8)
    actions = one_step.actions[:, 0]
    later = later_labels(actions, [4, 4], steps=2)
    zeros = np.zeros(8, np.float32)
    buffer = ReachAvoidReplayBuffer.from_transitions(OBS_SPACE, ACT_SPACE, obs, obs, actions, zeros - 0.1,
                                                     zeros + 0.1, zeros, device="cpu", later_actions=later)
    assert buffer.label_horizon == 3 and one_step.label_horizon == 1
    sample = buffer._get_samples(np.array([0, 3]))
    np.testing.assert_array_equal(sample.expert_future.numpy(), later[[0, 3]])
    assert one_step._get_samples(np.array([0])).expert_future.shape == (1, 0, 3)
    copy = pickle.loads(pickle.dumps(buffer))
    np.testing.assert_array_equal(copy.expert_future, buffer.expert_future)
    # a buffer pickled before chunks existed loads as a one-step one
    state = one_step.__getstate__()
    del state["expert_future"], state["label_horizon"]
    old = ReachAvoidReplayBuffer.__new__(ReachAvoidReplayBuffer)
    old.__setstate__(state)
    assert old.label_horizon == 1 and old.expert_future.shape == (8, 1, 0, 3)


def test_a_chunk_actor_clones_the_demonstrated_later_steps_and_refuses_one_step_demonstrations(tmp_path):
    from tests.policies.test_modes import _model
    from vltsafe_bench.algos import ReachAvoidDDPG

    model = _model(3, horizon=2)
    assert model.replay_buffer.label_horizon == 2
    obs, one_step = _two_choice_demonstrations(64)
    with pytest.raises(ValueError, match="chunks of 1 steps, the replay buffer for 2"):
        model.set_demonstrations(one_step)
    actions = one_step.actions[:, 0]
    later = -actions[:, None]  # each manoeuvre turns back on its next step: +0.8 then -0.8, or the reverse
    zeros = np.zeros(64, np.float32)
    demos = ReachAvoidReplayBuffer.from_transitions(OBS_SPACE, ACT_SPACE, obs, obs, actions, zeros - 0.1,
                                                    zeros + 0.1, zeros, device="cpu", later_actions=later)
    model.set_demonstrations(demos)
    model.pretrain_actor(steps=150, batch_size=32)
    one = {k: torch.as_tensor(v[:1]) for k, v in obs.items()}
    with torch.no_grad():
        chunks, scores = model.actor_chunks(one)
    best = torch.tanh(chunks[0, scores[0].argmax()])  # (2 steps, 3)
    assert abs(best[0, 0].item()) > 0.6 and best[1, 0].item() == pytest.approx(-best[0, 0].item(), abs=0.25)
    model.save(tmp_path / "m.zip")
    loaded = ReachAvoidDDPG.load(tmp_path / "m.zip", device="cpu")
    assert loaded.actor.mu.horizon == 2
