"""Relabelling rounds (DAgger) between cloning and the critic's pre-training, and their resumption."""
import dataclasses
import json

import gymnasium as gym
import numpy as np
import pytest
import torch

from tests.toy_reach_avoid import PointReachAvoidEnv
from tests.training.test_demonstrations import (
    ENV_ID,
    TOY,
    _toy_buffer,
    _toy_model,
    dataset,  # noqa: F401  (the module's dataset fixture)
)
from vltsafe_bench.training import dagger as dagger_module
from vltsafe_bench.training import train
from vltsafe_bench.training.dagger import (
    DAGGER_SEED_RANGE,
    JOINT_DRAW_ROUNDS,
    dagger_round,
    dagger_seeds,
    failed_fresh_seeds,
    label_rollouts,
    round_seeds,
    unused_draw,
)


class Constant:
    """An expert (or policy) that answers every observation with the same 1-D action: ``(1,)`` for
    one observation, ``(B, 1)`` for a batch."""

    def __init__(self, value: float):
        self.value = value

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        batched = np.ndim(observation["state"]) == 2
        shape = (len(observation["state"]), 1) if batched else (1,)
        return np.full(shape, self.value, dtype=np.float32), state


def _scripted_run(path, **changes):
    """A short RandomConst-N2 run on the scripted demonstrations at ``path``, without checks or periodic checkpoints."""
    return dataclasses.replace(TOY, env_id=ENV_ID, demonstrations=str(path), demo_method="scripted", demo_share=0.25,
                               pretrain_batch_size=16, total_steps=100, eval_every=0, checkpoint_every=0, **changes)


def test_rollout_seeds_are_distinct_training_range_seeds_drawn_by_the_run_seed():
    seeds = dagger_seeds(0, rounds=4, episodes=50)
    assert seeds.shape == (4, 50) and len(np.unique(seeds)) == 200
    assert DAGGER_SEED_RANGE[0] <= seeds.min() and seeds.max() < DAGGER_SEED_RANGE[1]
    np.testing.assert_array_equal(seeds, dagger_seeds(0, rounds=4, episodes=50))
    assert not set(seeds.flat) & set(dagger_seeds(1, rounds=4, episodes=50).flat)
    with pytest.raises(ValueError, match="need more seeds"):
        dagger_seeds(0, rounds=1_000, episodes=1_000)


def test_a_longer_run_repeats_the_scenes_of_the_first_twelve_rounds_and_draws_distinct_ones_after_them():
    twelve, sixteen = dagger_seeds(0, rounds=JOINT_DRAW_ROUNDS, episodes=50), dagger_seeds(0, rounds=16, episodes=50)
    np.testing.assert_array_equal(sixteen[:JOINT_DRAW_ROUNDS], twelve)
    np.testing.assert_array_equal(dagger_seeds(0, rounds=14, episodes=50), sixteen[:14])
    assert len(np.unique(sixteen)) == sixteen.size
    assert DAGGER_SEED_RANGE[0] <= sixteen.min() and sixteen.max() < DAGGER_SEED_RANGE[1]
    # the scenes of the published 12-round runs (and of shorter ones) are those they were trained on
    assert dagger_seeds(0, rounds=4, episodes=50)[0, :3].tolist() == [524258, 879631, 521991]


def test_an_unused_draw_skips_the_used_values_and_keeps_its_draw_order():
    drawn = unused_draw(np.random.default_rng(3), 10, 6, used={0, 1, 2, 3})
    assert sorted(drawn.tolist()) == [4, 5, 6, 7, 8, 9]
    assert drawn.tolist() == unused_draw(np.random.default_rng(3), 10, 6, used={0, 1, 2, 3}).tolist()
    first = np.random.default_rng(3).choice(10, size=6, replace=False)
    assert drawn[0] == next(value for value in first if value > 3)


def test_rollouts_store_every_transition_with_the_experts_label_and_its_margins():
    model, env = _toy_model(demo_share=0.25, demo_episodes=1)
    outcomes, stored = label_rollouts(env, model.policy, Constant(0.3), [5, 6], noise=0.0,
                                      rng=np.random.default_rng(0), buffer=model.replay_buffer)
    buffer = model.replay_buffer
    assert len(outcomes) == 2 and stored == buffer.size() > 2
    np.testing.assert_array_equal(buffer.expert_actions[:stored, 0, 0], np.float32(0.3))
    ends = np.flatnonzero(buffer.dones[:stored, 0])
    assert len(ends) == 2 and ends[-1] == stored - 1  # one done per episode, at its last transition
    # the stored margins are the env's for the next state: an episode ends exactly where they say so
    l_next, g_next = buffer.margins[:stored, 0, 0], buffer.margins[:stored, 0, 1]
    terminal = (l_next > 0) | (g_next < 0)
    timeouts = buffer.timeouts[:stored, 0].astype(bool)
    np.testing.assert_array_equal(terminal | timeouts, buffer.dones[:stored, 0].astype(bool))


def test_rollouts_on_several_envs_store_the_same_episodes_as_on_one():
    def rolled(envs):
        model, _ = _toy_model(demo_share=0.25, demo_episodes=1)
        outcomes, stored = label_rollouts(envs, Constant(-0.2), Constant(0.3), range(10, 17), noise=0.0,
                                          rng=np.random.default_rng(0), buffer=model.replay_buffer)
        buffer = model.replay_buffer
        rows = np.column_stack([buffer.observations["state"][:stored, 0], buffer.actions[:stored, 0],
                                buffer.dones[:stored]])
        return outcomes, stored, rows[np.lexsort(rows.T[::-1])]

    _, env = _toy_model(demo_share=0.25, demo_episodes=1)
    one = rolled(env)
    several = rolled([PointReachAvoidEnv() for _ in range(3)])
    assert one[0] == several[0] and len(one[0]) == 7  # outcomes in the order of the seeds
    assert one[1] == several[1]
    np.testing.assert_allclose(one[2], several[2], atol=1e-6)  # the same transitions, interleaved


class StateX:
    """An expert whose label is the state's x: the labels tell the states apart."""

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        return np.asarray(observation["state"], np.float32)[..., :1], state


def test_rollouts_for_a_chunk_actor_store_each_states_later_labels_from_its_own_episode():
    from vltsafe_bench.algos import ReachAvoidReplayBuffer

    env = PointReachAvoidEnv()
    buffer = ReachAvoidReplayBuffer(500, env.observation_space, env.action_space, device="cpu", label_horizon=3)
    _, stored = label_rollouts([PointReachAvoidEnv() for _ in range(3)], Constant(-0.2), StateX(), range(10, 17),
                               noise=0.0, rng=np.random.default_rng(0), buffer=buffer)
    states, following = buffer.observations["state"][:stored, 0], buffer.next_observations["state"][:stored, 0]
    done = buffer.dones[:stored, 0].astype(bool)
    later = buffer.expert_future[:stored, 0, :, 0]  # (rows, 2)
    assert np.isnan(later[done]).all()
    np.testing.assert_array_equal(later[~done, 0], following[~done, 0])  # one step on: the next state's x
    for row in np.flatnonzero(~done):  # two steps on: the x of the state after the next, in that episode
        (step,) = np.flatnonzero((states == following[row]).all(axis=1))
        expected = np.nan if done[step] else following[step, 0]
        np.testing.assert_array_equal(later[row, 1], expected)


class SteerToAxis:
    """A policy that steers the toy point toward y = 0: it reaches the target from some starts and
    runs into the obstacle from others."""

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        y = np.asarray(observation["state"], np.float32)[..., 1:2]
        return np.clip(-y / 0.2, -1.0, 1.0), state


def _episodes(buffer, stored: int) -> list[np.ndarray]:
    """The rows of each episode of a one-env buffer filled by one env, in order."""
    ends = np.flatnonzero(buffer.dones[:stored, 0])
    return np.split(np.arange(stored), ends[:-1] + 1)


def test_success_labels_give_a_successful_rollout_its_own_actions_and_a_failed_one_the_experts():
    model, env = _toy_model(demo_share=0.25, demo_episodes=1)
    outcomes, stored = label_rollouts(env, SteerToAxis(), Constant(0.9), range(30), noise=0.3,
                                      rng=np.random.default_rng(0), buffer=model.replay_buffer, success_labels=True)
    buffer = model.replay_buffer
    episodes = _episodes(buffer, stored)
    assert len(episodes) == 30 and 0 < outcomes.count("success") < 30
    for rows, outcome in zip(episodes, outcomes):
        labels, actions = buffer.expert_actions[rows, 0, 0], buffer.actions[rows, 0, 0]
        reached = buffer.margins[rows[-1], 0, 0] > 0
        assert reached == (outcome == "success")
        if reached:  # the noisy actions that were taken, not the deterministic ones nor the expert's
            np.testing.assert_array_equal(labels, actions)
            assert not np.allclose(labels, np.float32(0.9))
        else:
            np.testing.assert_array_equal(labels, np.float32(0.9))


def test_success_labels_follow_each_episode_when_several_envs_run_in_lockstep():
    def rolled(envs):
        model, _ = _toy_model(demo_share=0.25, demo_episodes=1)
        outcomes, stored = label_rollouts(envs, SteerToAxis(), Constant(0.9), range(40, 52), noise=0.0,
                                          rng=np.random.default_rng(0), buffer=model.replay_buffer,
                                          success_labels=True)
        buffer = model.replay_buffer
        rows = np.column_stack([buffer.observations["state"][:stored, 0], buffer.expert_actions[:stored, 0]])
        return outcomes, rows[np.lexsort(rows.T[::-1])]

    _, env = _toy_model(demo_share=0.25, demo_episodes=1)
    one, several = rolled(env), rolled([PointReachAvoidEnv() for _ in range(4)])
    assert one[0] == several[0] and 0 < one[0].count("success") < 12
    np.testing.assert_allclose(one[1], several[1], atol=1e-6)


def test_success_labels_are_refused_for_action_chunks_and_without_rounds():
    from vltsafe_bench.algos import ReachAvoidReplayBuffer

    env = PointReachAvoidEnv()
    buffer = ReachAvoidReplayBuffer(50, env.observation_space, env.action_space, device="cpu", label_horizon=3)
    with pytest.raises(ValueError, match="label_horizon is 3"):
        label_rollouts(env, SteerToAxis(), Constant(0.9), [1], noise=0.0, rng=np.random.default_rng(0),
                       buffer=buffer, success_labels=True)
    with pytest.raises(ValueError, match="dagger_success_labels needs dagger_rounds > 0"):
        dataclasses.replace(TOY, demo_share=0.25, demo_episodes=3, dagger_success_labels=True)
    with pytest.raises(ValueError, match="actor_horizon=4"):
        dataclasses.replace(TOY, demo_share=0.25, demo_episodes=3, dagger_rounds=1, dagger_success_labels=True,
                            transformer=dataclasses.replace(TOY.transformer, actor_modes=2, actor_horizon=4))


def test_a_time_limit_end_is_stored_as_a_timeout_not_a_termination():
    model, _ = _toy_model(demo_share=0.25, demo_episodes=1)
    env = gym.wrappers.TimeLimit(PointReachAvoidEnv(), max_episode_steps=1)
    still = Constant(0.0)
    _, stored = label_rollouts(env, still, still, range(8), noise=0.0, rng=np.random.default_rng(0),
                               buffer=model.replay_buffer)
    buffer = model.replay_buffer
    assert stored == 8 and buffer.dones[:8, 0].all()
    terminal = (buffer.margins[:8, 0, 0] > 0) | (buffer.margins[:8, 0, 1] < 0)
    np.testing.assert_array_equal(buffer.timeouts[:8, 0].astype(bool), ~terminal)
    assert (~terminal).any()


def test_a_round_clones_the_labels_of_the_states_the_actor_visits():
    model, env = _toy_model(demo_share=0.25, demo_episodes=1, learning_rate=3e-3, min_learning_rate=None)
    model.set_demonstrations(_toy_buffer(env, 64, -0.6))
    obs = {"state": torch.zeros(8, 2)}
    before = model.actor(obs).detach()
    result = dagger_round(model, env, Constant(0.6), 0, seeds=[1, 2, 3], cloning_steps=300, batch_size=32,
                          demo_share=0.0, noise=0.05, rng=np.random.default_rng(0))
    after = model.actor(obs).detach()
    assert result.round == 0 and result.episodes == 3 and result.states == model.replay_buffer.size()
    assert (after - 0.6).abs().max() < 0.1 < (before - 0.6).abs().max()
    # a share of 1 clones the demonstrations alone
    dagger_round(model, env, Constant(0.6), 1, seeds=[4], cloning_steps=300, batch_size=32, demo_share=1.0,
                 noise=0.0, rng=np.random.default_rng(1))
    assert (model.actor(obs).detach() + 0.6).abs().max() < 0.1


def test_a_round_re_rolls_the_previous_rounds_failed_scenes_first_up_to_its_share():
    fresh = np.array([10, 11, 12, 13, 14, 15, 16, 17])
    seeds, retried = round_seeds(fresh, [3, 5, 7], retry_share=0.5)
    assert retried == 3 and seeds.tolist() == [3, 5, 7, 10, 11, 12, 13, 14]
    seeds, retried = round_seeds(fresh, [1, 2, 3, 4, 5, 6], retry_share=0.25)  # capped at 2 of 8
    assert retried == 2 and seeds.tolist() == [1, 2, 10, 11, 12, 13, 14, 15]
    seeds, retried = round_seeds(fresh, [1, 2], retry_share=0.0)
    assert retried == 0 and seeds.tolist() == fresh.tolist()


def test_only_the_failed_fresh_scenes_are_retried_and_each_only_once():
    seeds = [3, 5, 10, 11, 12]
    outcomes = ["object_fail", "success", "success", "timeout", "object_fail"]
    assert failed_fresh_seeds(seeds, outcomes, retried=2) == (11, 12)  # 3 failed again: not retried twice
    assert failed_fresh_seeds(seeds, outcomes, retried=0) == (3, 11, 12)


def test_a_round_records_its_retries_and_the_fresh_scenes_it_failed():
    model, env = _toy_model(demo_share=0.25, demo_episodes=1)
    model.set_demonstrations(_toy_buffer(env, 64, -0.6))
    result = dagger_round(model, env, Constant(0.6), 0, seeds=[7, 1, 2], cloning_steps=2, batch_size=8,
                          demo_share=0.5, noise=0.0, rng=np.random.default_rng(0), retried=1)
    assert result.retried == 1 and result.episodes == 3
    assert set(result.failed_fresh) <= {1, 2}  # the retried scene 7 is never listed for another retry


def test_the_relabelling_settings_are_checked():
    with pytest.raises(ValueError, match="dagger_demo_share must lie in \\[0, 1\\], got 1.5"):
        dataclasses.replace(TOY, demo_share=0.25, demo_episodes=3, dagger_rounds=1, dagger_demo_share=1.5)
    with pytest.raises(ValueError, match="dagger_rounds or pre-training steps need demonstrations"):
        dataclasses.replace(TOY, dagger_rounds=2)
    with pytest.raises(ValueError, match="dagger_episodes must be >= 1"):
        dataclasses.replace(TOY, demo_episodes=3, dagger_rounds=1, dagger_episodes=0)
    with pytest.raises(ValueError, match="dagger_retry_share must lie in \\[0, 1\\], got -0.5"):
        dataclasses.replace(TOY, demo_episodes=3, dagger_rounds=1, dagger_retry_share=-0.5)
    with pytest.raises(ValueError, match="dagger_noise must be >= 0"):
        dataclasses.replace(TOY, demo_episodes=3, dagger_rounds=1, dagger_noise=-0.1)


def test_interrupted_relabelling_resumes_at_the_next_round_without_cloning_or_collecting_again(
        dataset, tmp_path, monkeypatch):  # noqa: F811
    path, _ = dataset  # scripted episodes of RandomConst-N2
    config = dataclasses.replace(
        TOY, env_id=ENV_ID, demonstrations=str(path), demo_method="scripted", demo_share=0.25,
        bc_pretrain_steps=5, critic_pretrain_steps=3, pretrain_batch_size=16, dagger_rounds=3, dagger_episodes=1,
        dagger_cloning_steps=4, total_steps=100, eval_every=0, checkpoint_every=0, opening_states=3)
    out = tmp_path / "run"
    calls = {"clone": 0, "rounds": [], "openings": 0}
    from vltsafe_bench import demonstrations
    real_openings = demonstrations.collect_openings

    def counting_openings(*args, **kwargs):
        calls["openings"] += 1
        return real_openings(*args, **kwargs)

    monkeypatch.setattr(demonstrations, "collect_openings", counting_openings)
    real_round = dagger_module.dagger_round

    def counting_round(model, env, expert, index, *args, **kwargs):
        if index == 1 and calls["interrupt"]:
            raise KeyboardInterrupt
        calls["rounds"].append(index)
        return real_round(model, env, expert, index, *args, **kwargs)

    from vltsafe_bench.algos import ReachAvoidDDPG
    real_clone = ReachAvoidDDPG.pretrain_actor

    def counting_clone(self, *args, **kwargs):
        calls["clone"] += 1
        return real_clone(self, *args, **kwargs)

    monkeypatch.setattr(dagger_module, "dagger_round", counting_round)
    monkeypatch.setattr(ReachAvoidDDPG, "pretrain_actor", counting_clone)
    calls["interrupt"] = True
    with pytest.raises(KeyboardInterrupt):
        train(config, out, progress_bar=False)
    state = json.loads((out / "checkpoint" / "state.json").read_text())
    assert state["pretraining"] == {"done": False, "cloning_steps": 5, "cloned": True, "dagger_rounds": 1}
    assert state["num_timesteps"] == 0 and state["buffer_transitions"] > 0
    calls["interrupt"] = False
    train(config, out, resume=True, progress_bar=False)
    assert calls["clone"] == 1 and calls["rounds"] == [0, 1, 2]
    assert calls["openings"] == 1  # collected before the interruption, loaded on the resume
    record = json.loads((out / "train.json").read_text())
    assert record["num_timesteps"] == 100
    assert record["demonstrations"]["openings"]["states"] == 3
    rounds = json.loads((out / "relabelling.json").read_text())
    assert [r["round"] for r in rounds] == [0, 1, 2] and all(r["episodes"] == 1 for r in rounds)
    assert rounds[0]["wall_seconds"] <= rounds[1]["wall_seconds"] <= rounds[2]["wall_seconds"]


def test_interrupted_cloning_resumes_after_its_last_finished_chunk(dataset, tmp_path, monkeypatch):  # noqa: F811
    from vltsafe_bench.algos import ReachAvoidDDPG
    from vltsafe_bench.training import callbacks

    path, _ = dataset
    config = dataclasses.replace(
        TOY, env_id=ENV_ID, demonstrations=str(path), demo_method="scripted", demo_share=0.25,
        bc_pretrain_steps=5, critic_pretrain_steps=3, pretrain_batch_size=16, total_steps=100, eval_every=0,
        checkpoint_every=0)
    monkeypatch.setattr(callbacks, "CLONING_CHUNK", 2)
    real_clone, calls = ReachAvoidDDPG.pretrain_actor, []

    def counting_clone(self, steps, *args, **kwargs):
        if len(calls) == 1 and interrupt:
            raise KeyboardInterrupt
        calls.append(steps)
        return real_clone(self, steps, *args, **kwargs)

    monkeypatch.setattr(ReachAvoidDDPG, "pretrain_actor", counting_clone)
    interrupt, out = True, tmp_path / "run"
    with pytest.raises(KeyboardInterrupt):
        train(config, out, progress_bar=False)
    state = json.loads((out / "checkpoint" / "state.json").read_text())
    assert state["pretraining"] == {"done": False, "cloning_steps": 2} and calls == [2]
    interrupt = False
    train(config, out, resume=True, progress_bar=False)
    assert calls == [2, 2, 1]  # the 2 steps of the first chunk are not cloned again
    assert json.loads((out / "train.json").read_text())["num_timesteps"] == 100


def test_a_run_interrupted_before_its_first_checkpoint_keeps_its_collection_time(
        dataset, tmp_path, monkeypatch):  # noqa: F811
    path, _ = dataset
    config = _scripted_run(path, bc_pretrain_steps=5, opening_states=3)
    out = tmp_path / "run"
    from vltsafe_bench.algos import ReachAvoidDDPG

    def interrupted(self, *args, **kwargs):
        raise KeyboardInterrupt

    with monkeypatch.context() as patched:
        patched.setattr(ReachAvoidDDPG, "pretrain_actor", interrupted)
        with pytest.raises(KeyboardInterrupt):
            train(config, out, progress_bar=False)
    assert not (out / "checkpoint" / "state.json").exists()
    meta_file = out / "openings" / "dataset.json"
    meta = json.loads(meta_file.read_text())
    assert meta["collection_seconds"] >= 0
    meta_file.write_text(json.dumps({**meta, "collection_seconds": 1e6}))  # as if it had taken that long
    train(config, out, resume=True, progress_bar=False)
    assert json.loads((out / "train.json").read_text())["wall_seconds"] >= 1e6


def test_states_an_abstaining_expert_leaves_unlabelled_are_not_cloned():
    model, env = _toy_model(demo_share=0.25, demo_episodes=1, learning_rate=3e-3, min_learning_rate=None)
    model.set_demonstrations(_toy_buffer(env, 64, -0.6))
    obs = {"state": torch.zeros(8, 2)}
    result = dagger_round(model, env, Constant(float("nan")), 0, seeds=[1, 2, 3], cloning_steps=300,
                          batch_size=32, demo_share=0.5, noise=0.05, rng=np.random.default_rng(0))
    assert np.isnan(model.replay_buffer.expert_actions[:result.states]).all()
    # only the demonstrations were cloned: the actor follows them, and the loss is a number
    assert np.isfinite(result.cloning_loss) and (model.actor(obs).detach() + 0.6).abs().max() < 0.1


def test_a_run_with_action_chunks_keeps_the_later_labels_through_an_interruption(dataset, tmp_path, monkeypatch):  # noqa: F811
    import pickle

    from vltsafe_bench.policies import TransformerConfig

    path, _ = dataset  # scripted episodes of RandomConst-N2
    chunks = TransformerConfig(n_embd=16, ff_hidden=32, actor_modes=2, actor_horizon=3)
    config = dataclasses.replace(
        TOY, policy="VLTSafePolicy", transformer=chunks,
        env_id=ENV_ID, demonstrations=str(path), demo_method="scripted", demo_share=0.25, bc_pretrain_steps=5,
        critic_pretrain_steps=3, pretrain_batch_size=16, dagger_rounds=2, dagger_episodes=1, dagger_cloning_steps=4,
        total_steps=100, eval_every=0, checkpoint_every=0)
    out = tmp_path / "run"
    real_round = dagger_module.dagger_round

    def interrupted_round(model, env, expert, index, *args, **kwargs):
        if index == 1:
            raise KeyboardInterrupt
        return real_round(model, env, expert, index, *args, **kwargs)

    monkeypatch.setattr(dagger_module, "dagger_round", interrupted_round)
    with pytest.raises(KeyboardInterrupt):
        train(config, out, progress_bar=False)
    buffer = pickle.loads((out / "checkpoint" / "replay_buffer.pkl").read_bytes())
    stored = buffer.size()
    assert buffer.label_horizon == 3 and stored > 2
    # every rollout row but the last two of its episode has both later labels, the episode's next ones
    later = buffer.expert_future[:stored, 0]
    np.testing.assert_array_equal(later[: stored - 2, 0], buffer.expert_actions[1 : stored - 1, 0])
    np.testing.assert_array_equal(later[: stored - 2, 1], buffer.expert_actions[2:stored, 0])
    assert np.isnan(later[stored - 1]).all()
    monkeypatch.setattr(dagger_module, "dagger_round", real_round)
    train(config, out, resume=True, progress_bar=False)
    assert json.loads((out / "train.json").read_text())["num_timesteps"] == 100


def test_the_mean_of_state_dicts_averages_each_parameter_and_keeps_counters():
    from vltsafe_bench.training.dagger import mean_parameters

    first = {"w": torch.tensor([1.0, 2.0]), "steps": torch.tensor(3)}
    second = {"w": torch.tensor([3.0, 6.0]), "steps": torch.tensor(9)}
    mean = mean_parameters([first, second])
    torch.testing.assert_close(mean["w"], torch.tensor([2.0, 4.0]))
    assert mean["steps"].item() == 3
    with pytest.raises(ValueError, match="different entries: \\['b'\\]"):
        mean_parameters([first, {**second, "b": torch.zeros(1)}])
    with pytest.raises(ValueError, match="at least one"):
        mean_parameters([])


def test_the_number_of_averaged_rounds_is_checked():
    with pytest.raises(ValueError, match="dagger_average_rounds must lie in 0..dagger_rounds \\(2\\), got 3"):
        dataclasses.replace(TOY, demo_episodes=3, dagger_rounds=2, dagger_average_rounds=3)


def test_the_actor_leaving_the_rounds_is_the_mean_of_the_last_rounds_actors_also_after_a_resume(
        dataset, tmp_path, monkeypatch):  # noqa: F811
    from stable_baselines3.common.save_util import load_from_zip_file

    from vltsafe_bench.algos import ReachAvoidDDPG
    from vltsafe_bench.training.callbacks import round_model_path

    path, _ = dataset
    config = _scripted_run(path, bc_pretrain_steps=5, critic_pretrain_steps=3, dagger_rounds=3, dagger_episodes=1,
                           dagger_cloning_steps=20, dagger_average_rounds=2, learning_rate=3e-3,
                           min_learning_rate=None)
    out = tmp_path / "run"
    seen = []
    real_pretrain = ReachAvoidDDPG.pretrain_critic

    def interrupted_pretrain(self, *args, **kwargs):
        seen.append({k: v.clone() for k, v in self.actor.state_dict().items()})
        if len(seen) == 1:
            raise KeyboardInterrupt  # after the rounds, before the critic's pre-training is recorded
        return real_pretrain(self, *args, **kwargs)

    monkeypatch.setattr(ReachAvoidDDPG, "pretrain_critic", interrupted_pretrain)
    with pytest.raises(KeyboardInterrupt):
        train(config, out, progress_bar=False)
    train(config, out, resume=True, progress_bar=False)

    def actor_of(number):
        _, params, _ = load_from_zip_file(round_model_path(out, number), device="cpu")
        return {k[len("actor."):]: v for k, v in params["policy"].items() if k.startswith("actor.")}

    rounds = [actor_of(number) for number in (1, 2, 3)]
    assert len(seen) == 2
    for key in seen[0]:
        if seen[0][key].is_floating_point():
            torch.testing.assert_close(seen[0][key], (rounds[1][key] + rounds[2][key]) / 2)
            torch.testing.assert_close(seen[1][key], seen[0][key])  # the resume averages the same files
    assert any(not torch.equal(rounds[1][k], rounds[2][k]) for k in rounds[1])  # the rounds moved the actor
