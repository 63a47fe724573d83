"""Demonstration datasets, demonstration-seeded ReachAvoidDDPG, and actor saturation reports."""
import dataclasses
import json

import gymnasium as gym
import numpy as np
import pytest
import torch
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import configure

from vltsafe_bench.algos.buffer import ReachAvoidReplayBuffer
from vltsafe_bench.algos.demo_losses import (
    behaviour_cloning_loss,
    near_constraint_weights,
    preactivation_penalty,
    q_filter,
    saturation_stats,
)
from vltsafe_bench.demonstrations import (
    CUT,
    MAX_OPENINGS,
    DemonstrationError,
    _assemble,
    check_metadata,
    collect_openings,
    load_demonstrations,
    record_episode,
    save_demonstrations,
)
from vltsafe_bench.training import TrainConfig, train
from vltsafe_bench.training.cli import main
from vltsafe_bench.training.run import make_model

TOY_ID = "VLTSafeTest/Point-v0"
if TOY_ID not in gym.registry:
    gym.register(TOY_ID, entry_point="tests.toy_reach_avoid:PointReachAvoidEnv", max_episode_steps=20)

TOY = TrainConfig(policy="MlpPolicy", env_id=TOY_ID, total_steps=200, batch_size=16, start_steps=50,
                  update_after=50, update_every=50, updates_per_round=5, buffer_size=1000, eval_every=100,
                  eval_episodes=4, eval_workers=1, checkpoint_every=100, mlp_hidden=(16, 16), device="cpu",
                  n_threads=1)
ENV_ID = "VLTSafe/RandomConst-N2-v0"


# --- pure losses -------------------------------------------------------------------------------

def test_q_filter_keeps_only_rows_where_the_demonstration_is_valued_higher():
    keep = q_filter(torch.tensor([[1.0], [2.0], [3.0]]), torch.tensor([[2.0], [2.0], [1.0]]))
    assert keep.flatten().tolist() == [0.0, 0.0, 1.0]


def test_behaviour_cloning_loss_counts_kept_rows_over_the_whole_batch():
    actions = torch.tensor([[1.0, 0.0], [0.0, 0.0]])
    demo = torch.zeros(2, 2)
    assert behaviour_cloning_loss(actions, demo, torch.tensor([[1.0], [1.0]])).item() == pytest.approx(0.5)
    assert behaviour_cloning_loss(actions, demo, torch.tensor([[0.0], [1.0]])).item() == 0.0
    assert behaviour_cloning_loss(actions[:0], demo[:0], torch.ones(0, 1)).item() == 0.0


def test_rows_near_a_constraint_weigh_more_and_the_weights_keep_a_mean_of_one():
    g_next = torch.tensor([[0.001], [0.014], [0.02], [float("inf")]])
    weights = near_constraint_weights(g_next, margin=0.015, weight=4.0)
    assert weights.flatten().tolist() == pytest.approx([1.6, 1.6, 0.4, 0.4])
    assert weights.mean().item() == pytest.approx(1.0)
    assert near_constraint_weights(g_next, margin=0.015, weight=1.0).flatten().tolist() == [1.0] * 4
    # a batch with no near row stays uniform
    assert near_constraint_weights(g_next[2:], margin=0.015, weight=4.0).flatten().tolist() == [1.0, 1.0]


def test_preactivation_penalty_and_saturation_stats():
    pre = torch.tensor([[0.0, 3.0], [40.0, -1.0]])
    assert preactivation_penalty(pre).item() == pytest.approx((9 + 1600 + 1) / 4)
    stats = saturation_stats(torch.tanh(pre), pre)
    assert stats["share_at_bound"] == pytest.approx(0.5)  # tanh(3) = 0.995 and tanh(40) = 1
    assert stats["preactivation_abs_max"] == pytest.approx(40.0)
    assert stats["preactivation_abs_mean"] == pytest.approx(11.0)


# --- datasets ----------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    """Three scripted episodes of the real env, saved and loaded back."""
    from vltsafe_bench.scripted import ScriptedPullController

    env = gym.make(ENV_ID)
    episodes = [record_episode(env, ScriptedPullController(), 100_000 + i) for i in range(3)]
    # the constraints of N=2 rarely stop the scripted pull; make sure one episode succeeded
    assert any(e["outcome"] == "success" for e in episodes), [e["outcome"] for e in episodes]
    path = tmp_path_factory.mktemp("demos") / "set"
    save_demonstrations(_assemble(episodes, ENV_ID, "scripted"), path)
    return path, episodes


def test_a_saved_dataset_loads_back_with_its_episodes_and_metadata(dataset):
    path, episodes = dataset
    demos = load_demonstrations(path, ENV_ID)
    assert demos.lengths.tolist() == [len(e["actions"]) for e in episodes]
    assert demos.seeds.tolist() == [100_000, 100_001, 100_002]
    assert demos.outcomes == [e["outcome"] for e in episodes]
    assert len(demos.tokens) == sum(demos.lengths) + len(demos.lengths)  # n + 1 observations per episode
    meta = json.loads((path / "dataset.json").read_text())
    assert meta["env_id"] == ENV_ID and meta["demonstrator"] == "scripted"
    assert meta["layout"]["n_tokens"] == 17 and len(meta["layout"]["feature_names"]) == 18


def test_a_run_without_a_checkpoint_still_counts_the_collection_time_of_its_datasets(dataset, tmp_path,
                                                                                    monkeypatch):
    import types

    from vltsafe_bench.training import run

    path, _ = dataset
    demos = load_demonstrations(path, ENV_ID)
    ticks = iter([100.0, 142.5])  # the collection's start and end
    monkeypatch.setattr(run, "time", types.SimpleNamespace(perf_counter=lambda: next(ticks)))
    folder = tmp_path / "run" / run.DEMONSTRATIONS_DIR
    run.collected_dataset(folder, ENV_ID, collect=lambda: demos)
    assert json.loads((folder / "dataset.json").read_text())[run.COLLECTION_SECONDS] == 42.5
    with_demos = dataclasses.replace(TOY, demo_share=0.25, demo_episodes=1)
    assert run.earlier_collection_seconds(with_demos, tmp_path / "run") == 42.5
    # nothing to count: a dataset given by path, a run without demonstrations, an empty folder
    assert run.earlier_collection_seconds(dataclasses.replace(with_demos, demonstrations=str(path)),
                                          tmp_path / "run") == 0.0
    assert run.earlier_collection_seconds(TOY, tmp_path / "run") == 0.0
    assert run.earlier_collection_seconds(with_demos, tmp_path / "empty") == 0.0


def test_transitions_pair_each_state_with_its_successor_within_an_episode(dataset):
    path, episodes = dataset
    demos = load_demonstrations(path, ENV_ID)
    everything = demos.transitions(("success", "object_fail", "stack_fail", "timeout", "out_of_bounds"))
    first = episodes[0]
    n = len(first["actions"])
    np.testing.assert_array_equal(everything["observations"]["tokens"][:n], first["tokens"][:-1])
    np.testing.assert_array_equal(everything["next_observations"]["tokens"][:n], first["tokens"][1:])
    np.testing.assert_array_equal(everything["l_next"][:n], first["l_x"].astype(np.float32))
    assert everything["terminated"][n - 1] == float(first["terminations"][-1])
    # the next episode starts at its own reset observation, not at the previous episode's end
    np.testing.assert_array_equal(everything["observations"]["tokens"][n], episodes[1]["tokens"][0])
    successes = demos.transitions()
    assert len(successes["actions"]) == sum(len(e["actions"]) for e in episodes if e["outcome"] == "success")


def test_an_opening_is_the_first_step_of_an_episode_cut_there(dataset):
    from vltsafe_bench.scripted import ScriptedPullController

    _, episodes = dataset
    opening = record_episode(gym.make(ENV_ID), ScriptedPullController(), 100_000, max_steps=1)
    assert opening["outcome"] == CUT and len(opening["actions"]) == 1 and len(opening["tokens"]) == 2
    assert not opening["terminations"][0] and not opening["truncations"][0]
    np.testing.assert_array_equal(opening["tokens"], episodes[0]["tokens"][:2])  # same seed, same first step
    np.testing.assert_array_equal(opening["actions"], episodes[0]["actions"][:1])


def test_openings_join_the_successful_episodes_in_the_demonstration_buffer(dataset, tmp_path):
    from vltsafe_bench.scripted import ScriptedPullController
    from vltsafe_bench.training.run import demonstration_buffer

    path, episodes = dataset
    env = gym.make(ENV_ID)
    cut = [record_episode(env, ScriptedPullController(), 150_000 + i, max_steps=1) for i in range(2)]
    save_demonstrations(_assemble(cut, ENV_ID, "scripted", max_steps=1), tmp_path / "openings")
    openings = load_demonstrations(tmp_path / "openings", ENV_ID)
    assert openings.meta["max_steps"] == 1 and openings.outcomes == [CUT, CUT]
    demos = load_demonstrations(path, ENV_ID)
    successes = sum(len(e["actions"]) for e in episodes if e["outcome"] == "success")
    buffer = demonstration_buffer(demos, env, openings=openings)
    assert buffer.size() == successes + 2
    np.testing.assert_array_equal(buffer.observations["tokens"][successes:successes + 2, 0],
                                  np.stack([c["tokens"][0] for c in cut]))
    assert demonstration_buffer(demos, env).size() == successes


def test_a_chunk_actors_demonstrations_carry_the_next_actions_of_their_episode(dataset, tmp_path):
    from vltsafe_bench.scripted import ScriptedPullController
    from vltsafe_bench.training.run import demonstration_buffer

    path, episodes = dataset
    env = gym.make(ENV_ID)
    cut = [record_episode(env, ScriptedPullController(), 170_000, max_steps=1)]
    save_demonstrations(_assemble(cut, ENV_ID, "scripted", max_steps=1), tmp_path / "openings")
    openings = load_demonstrations(tmp_path / "openings", ENV_ID)
    buffer = demonstration_buffer(load_demonstrations(path, ENV_ID), env, openings=openings, horizon=3)
    assert buffer.label_horizon == 3
    row = 0
    for episode in (e for e in episodes if e["outcome"] == "success"):
        actions = np.asarray(episode["actions"], np.float32)
        for k in (1, 2):  # the action k steps on, NaN in the last k rows
            np.testing.assert_array_equal(buffer.expert_future[row : row + len(actions) - k, 0, k - 1], actions[k:])
            assert np.isnan(buffer.expert_future[row + len(actions) - k : row + len(actions), 0, k - 1]).all()
        row += len(actions)
    assert row == buffer.size() - 1 and np.isnan(buffer.expert_future[row]).all()  # the opening: none


def test_openings_where_the_planner_stays_put_are_left_out_when_labels_abstain(dataset, tmp_path):
    from vltsafe_bench.planner import NO_PULL_ACTION
    from vltsafe_bench.scripted import ScriptedPullController
    from vltsafe_bench.training.run import demonstration_buffer

    path, episodes = dataset
    env = gym.make(ENV_ID)
    cut = [record_episode(env, ScriptedPullController(), 160_000 + i, max_steps=1) for i in range(3)]
    cut[1]["actions"][0] = NO_PULL_ACTION  # as the planner answers where no pull-out frees the box
    save_demonstrations(_assemble(cut, ENV_ID, "scripted", max_steps=1), tmp_path / "openings")
    openings = load_demonstrations(tmp_path / "openings", ENV_ID)
    demos = load_demonstrations(path, ENV_ID)
    successes = sum(len(e["actions"]) for e in episodes if e["outcome"] == "success")
    assert demonstration_buffer(demos, env, openings=openings).size() == successes + 3
    kept = demonstration_buffer(demos, env, openings=openings, drop_unplanned=True)
    assert kept.size() == successes + 2
    np.testing.assert_array_equal(kept.observations["tokens"][successes:successes + 2, 0],
                                  np.stack([cut[0]["tokens"][0], cut[2]["tokens"][0]]))


def test_abstaining_labels_need_the_planner_and_reach_the_labeller():
    with pytest.raises(ValueError, match="labels_abstain needs the planner as demonstrator.*'scripted'"):
        dataclasses.replace(TOY, demo_share=0.25, demo_episodes=1, demo_method="scripted", labels_abstain=True)
    config = dataclasses.replace(TOY, demo_share=0.25, demo_episodes=1, demo_options=(("lag_feedback", 0.5),),
                                 labels_abstain=True)
    assert config.labeller_options() == (("lag_feedback", 0.5), ("abstain", True))
    assert dataclasses.replace(config, labels_abstain=False).labeller_options() == (("lag_feedback", 0.5),)


def test_an_opening_count_out_of_range_is_refused():
    with pytest.raises(ValueError, match=f"opening_states must lie in 0..{MAX_OPENINGS}, got -1"):
        dataclasses.replace(TOY, demo_share=0.25, demo_episodes=1, opening_states=-1)
    with pytest.raises(ValueError, match=f"got {MAX_OPENINGS + 1}"):
        dataclasses.replace(TOY, demo_share=0.25, demo_episodes=1, opening_states=MAX_OPENINGS + 1)
    with pytest.raises(ValueError, match="does not learn from them"):
        dataclasses.replace(TOY, opening_states=10)
    with pytest.raises(ValueError, match="openings must number 1..50000, got 0"):
        collect_openings(ENV_ID, count=0)


def _copy_with_meta(path, tmp_path, **changes):
    copy = tmp_path / "copy"
    copy.mkdir()
    (copy / "episodes.npz").write_bytes((path / "episodes.npz").read_bytes())
    meta = json.loads((path / "dataset.json").read_text())
    meta.update(changes)
    (copy / "dataset.json").write_text(json.dumps(meta))
    return copy


def test_a_dataset_of_another_env_version_or_layout_is_refused(dataset, tmp_path):
    path, _ = dataset
    with pytest.raises(DemonstrationError,
                       match="recorded on 'VLTSafe/RandomConst-N2-v0'.*'VLTSafe/RandomConst-N2-v1'"):
        load_demonstrations(path, "VLTSafe/RandomConst-N2-v1")
    other_layout = _copy_with_meta(path, tmp_path, layout={"n_tokens": 9, "n_features": 18, "feature_names": []})
    with pytest.raises(DemonstrationError, match="token layout"):
        load_demonstrations(other_layout, ENV_ID)


def test_a_changed_or_missing_dataset_is_refused(dataset, tmp_path):
    path, _ = dataset
    tampered = _copy_with_meta(path, tmp_path, episodes_sha256="0" * 64)
    with pytest.raises(DemonstrationError, match="does not match the hash"):
        load_demonstrations(tampered, ENV_ID)
    with pytest.raises(FileNotFoundError, match="nope"):
        load_demonstrations(tmp_path / "nope", ENV_ID)
    with pytest.raises(DemonstrationError, match="no dataset.json"):
        load_demonstrations(tmp_path, ENV_ID)


# --- bad input before anything is written ------------------------------------------------------

def test_a_demonstration_share_outside_the_unit_interval_is_refused():
    with pytest.raises(ValueError, match="demo_share must lie in \\[0, 1\\], got 1.5"):
        dataclasses.replace(TOY, demo_share=1.5, demo_episodes=3)
    with pytest.raises(ValueError, match="need demonstrations"):
        dataclasses.replace(TOY, demo_share=0.5)


def test_a_missing_demonstrations_folder_stops_the_run_before_it_writes(tmp_path, capsys):
    out = tmp_path / "run"
    config = dataclasses.replace(TOY, demo_share=0.25, demonstrations=str(tmp_path / "missing"))
    with pytest.raises(FileNotFoundError, match="missing"):
        train(config, out, progress_bar=False)
    assert not out.exists()
    code = main(["--method", "vltsafe", "--preset", "cpu", "--out", str(out), "--demonstrations",
                 str(tmp_path / "missing")])
    assert code == 2 and "missing" in capsys.readouterr().err
    assert not out.exists()


def test_a_dataset_of_another_env_stops_the_run_before_it_writes(dataset, tmp_path):
    path, _ = dataset
    out = tmp_path / "run"
    config = dataclasses.replace(TOY, demo_share=0.25, demonstrations=str(path))
    with pytest.raises(DemonstrationError, match="recorded on 'VLTSafe/RandomConst-N2-v0'"):
        train(config, out, progress_bar=False)
    assert not out.exists()


# --- the algorithm -----------------------------------------------------------------------------

def _toy_buffer(env, n, action):
    obs = {"state": np.random.default_rng(0).uniform(-1, 1, (n, 2)).astype(np.float32)}
    return ReachAvoidReplayBuffer.from_transitions(
        env.observation_space, env.action_space, obs, obs, np.full((n, 1), action, np.float32),
        np.full(n, -0.1, np.float32), np.full(n, 0.1, np.float32), np.zeros(n, np.float32), device="cpu")


def _toy_model(**overrides):
    from tests.toy_reach_avoid import PointReachAvoidEnv

    env = PointReachAvoidEnv()
    model = make_model(dataclasses.replace(TOY, **overrides), env)
    model.set_logger(configure(None, []))
    return model, env


def test_batches_take_the_demonstration_share_from_the_demonstrations():
    model, env = _toy_model(demo_share=0.25, demo_episodes=1)
    model.replay_buffer = _toy_buffer(env, 50, -0.5)
    model.set_demonstrations(_toy_buffer(env, 50, 0.5))
    batch, n_demo = model._sample(16)
    assert n_demo == 4
    assert batch.actions[:12].flatten().tolist() == [-0.5] * 12
    assert batch.actions[12:].flatten().tolist() == [0.5] * 4


def test_pretraining_clones_the_demonstrated_action():
    model, env = _toy_model(demo_share=0.25, demo_episodes=1, learning_rate=3e-3, min_learning_rate=None)
    model.set_demonstrations(_toy_buffer(env, 64, 0.6))
    obs = {"state": torch.zeros(8, 2)}
    before = model.actor(obs).detach()
    model.pretrain(actor_steps=300, critic_steps=10, batch_size=32)
    after = model.actor(obs).detach()
    assert (after - 0.6).abs().max() < 0.05 < (before - 0.6).abs().max()
    # the targets start from the pre-trained networks
    assert torch.equal(model.actor_target(obs), model.actor(obs))


def _conflicting_labels_buffer(env, n):
    """Half the rows near a constraint (g 0) labelled +0.6, half far from one (g 0.1) labelled
    -0.6, all in the same state: the cloned action is the rows' weighted mean."""
    obs = {"state": np.zeros((n, 2), np.float32)}
    actions = np.where(np.arange(n)[:, None] % 2 == 0, 0.6, -0.6).astype(np.float32)
    g_next = np.where(np.arange(n) % 2 == 0, 0.0, 0.1).astype(np.float32)
    return ReachAvoidReplayBuffer.from_transitions(
        env.observation_space, env.action_space, obs, obs, actions, np.full(n, -0.1, np.float32), g_next,
        np.zeros(n, np.float32), device="cpu")


@pytest.mark.parametrize("weight, expected", [(1.0, 0.0), (3.0, 0.3)])
def test_cloning_pulls_harder_towards_the_labels_near_a_constraint(weight, expected):
    model, env = _toy_model(demo_share=0.25, demo_episodes=1, learning_rate=3e-3, min_learning_rate=None,
                            near_constraint_weight=weight)
    model.set_demonstrations(_conflicting_labels_buffer(env, 64))
    model.pretrain(actor_steps=300, critic_steps=0, batch_size=64)
    action = model.actor({"state": torch.zeros(1, 2)}).detach()
    assert action.item() == pytest.approx(expected, abs=0.05)


def test_the_near_constraint_weight_reaches_the_model_and_bad_values_are_refused():
    from vltsafe_bench.eval.policies import NEUTRAL_OPTIONS, recipe_fingerprint

    config = TrainConfig()
    assert (config.near_constraint_weight, config.near_constraint_margin) == (
        NEUTRAL_OPTIONS[("near_constraint_weight",)], NEUTRAL_OPTIONS[("near_constraint_margin",)])
    now = dataclasses.asdict(TOY)
    before = {k: v for k, v in now.items() if k not in ("near_constraint_weight", "near_constraint_margin")}
    weighted = dataclasses.asdict(dataclasses.replace(TOY, near_constraint_weight=4.0))
    assert recipe_fingerprint(now) == recipe_fingerprint(before) != recipe_fingerprint(weighted)
    model, _ = _toy_model(near_constraint_weight=4.0, near_constraint_margin=0.02)
    assert (model.near_constraint_weight, model.near_constraint_margin) == (4.0, 0.02)
    with pytest.raises(ValueError, match="near_constraint_weight must be >= 1 .*got 0.5"):
        dataclasses.replace(TOY, near_constraint_weight=0.5)
    with pytest.raises(ValueError, match="near_constraint_margin must be > 0 .*got 0.0"):
        dataclasses.replace(TOY, near_constraint_margin=0.0)


class Saturate(BaseCallback):
    """Drives the actor's last layer onto the tanh plateau before training."""

    def _on_training_start(self) -> None:
        with torch.no_grad():
            self.model.actor.mu[-2].bias.fill_(50.0)

    def _on_step(self) -> bool:
        return True


def test_a_saturated_actor_is_detected_and_reported(tmp_path, capsys):
    train(TOY, tmp_path / "ok", progress_bar=False)
    healthy = json.loads((tmp_path / "ok" / "evaluations.json").read_text())
    assert healthy and not any(h["saturation"]["saturated"] for h in healthy)
    assert "saturated" not in capsys.readouterr().err

    train(TOY, tmp_path / "bad", progress_bar=False, extra_callbacks=[Saturate()])
    history = json.loads((tmp_path / "bad" / "evaluations.json").read_text())
    assert history[0]["saturation"]["saturated"]
    assert history[0]["saturation"]["share_at_bound"] == 1.0
    assert history[0]["actions_at_bound"] == 1.0
    assert "warning: the actor is saturated at step 100" in capsys.readouterr().err


class ConstantExpert:
    def __init__(self, action):
        self.action = action

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        n = len(next(iter(observation.values())))
        return np.full((n, 1), self.action, dtype=np.float32), state


def test_an_expert_labels_the_states_the_learner_visits_and_its_labels_are_cloned():
    model, env = _toy_model(demo_share=0.25, demo_episodes=1, bc_weight=1.0, expert_relabel=True)
    model.set_demonstrations(_toy_buffer(env, 50, 0.5))
    model.set_expert(ConstantExpert(-0.7))
    model.learn(total_timesteps=60)
    labels = model.replay_buffer.expert_actions[: model.replay_buffer.size(), 0, 0]
    assert np.all(labels == np.float32(-0.7))
    batch, n_demo = model._sample(16)
    assert batch.expert_actions[:12].flatten().tolist() == pytest.approx([-0.7] * 12)
    assert batch.expert_actions[12:].flatten().tolist() == [0.5] * 4
    # without an expert, own rows carry no label and only the demonstration rows are cloned
    model.set_expert(None)
    model.replay_buffer.add({"state": np.zeros((1, 2), np.float32)}, {"state": np.zeros((1, 2), np.float32)},
                            np.zeros((1, 1), np.float32), np.zeros(1), np.zeros(1), [{"l_x": -1.0, "g_x": 1.0}])
    assert np.isnan(model.replay_buffer.expert_actions[model.replay_buffer.pos - 1]).all()


def test_expert_relabelling_needs_the_cloning_term():
    with pytest.raises(ValueError, match="expert_relabel needs bc_weight > 0"):
        dataclasses.replace(TOY, demo_share=0.25, demo_episodes=1, expert_relabel=True)


# --- the demonstrator's options ---------------------------------------------------------------

def test_the_demonstrator_takes_planner_settings_and_names_unknown_ones():
    from vltsafe_bench.demonstrations import make_demonstrator
    from vltsafe_bench.planner import PlannerPolicy

    policy = make_demonstrator("planner", (("lag_feedback", 0.5),))
    assert isinstance(policy, PlannerPolicy) and policy.config.lag_feedback == 0.5
    assert make_demonstrator("planner").config == PlannerPolicy().config
    with pytest.raises(ValueError, match=r"unknown planner setting\(s\) \['lag_feedbak'\].*valid: .*lag_feedback"):
        make_demonstrator("planner", (("lag_feedbak", 0.5),))
    with pytest.raises(ValueError, match="demo_method 'scripted' takes none"):
        make_demonstrator("scripted", (("lag_feedback", 0.5),))


def test_the_labeller_takes_its_own_planner_settings_when_given():
    from vltsafe_bench.eval.policies import NEUTRAL_OPTIONS, recipe_fingerprint

    demo = (("lag_feedback", 0.5),)
    config = dataclasses.replace(TOY, demo_episodes=3, dagger_rounds=1, demo_options=demo)
    assert config.labeller_options() == demo
    relabelled = dataclasses.replace(config, label_options=(("lag_feedback", 1.0),))
    assert relabelled.labeller_options() == (("lag_feedback", 1.0),)
    assert dataclasses.replace(relabelled, labels_abstain=True).labeller_options() == (
        ("lag_feedback", 1.0), ("abstain", True))
    assert NEUTRAL_OPTIONS[("label_options",)] is None is TrainConfig().label_options
    now = dataclasses.asdict(config)
    before = {k: v for k, v in now.items() if k != "label_options"}
    assert recipe_fingerprint(now) == recipe_fingerprint(before) != recipe_fingerprint(dataclasses.asdict(relabelled))
    with pytest.raises(ValueError, match=r"unknown planner setting\(s\) \['lag'\] in label_options"):
        dataclasses.replace(config, label_options=(("lag", 1.0),))


def test_a_config_with_unknown_demonstrator_settings_is_refused_when_made():
    with pytest.raises(ValueError, match="lag_feedbak"):
        dataclasses.replace(TOY, demo_share=0.25, demo_episodes=2, demo_options=(("lag_feedbak", 0.5),))


def test_a_dataset_of_another_demonstrator_stops_the_run_before_it_writes(dataset, tmp_path):
    path, _ = dataset  # recorded by "scripted" on RandomConst-N2
    meta = json.loads((path / "dataset.json").read_text())
    check_metadata(meta, ENV_ID, "set", "scripted", ())  # the same demonstrator passes
    with pytest.raises(DemonstrationError, match="recorded by demonstrator 'scripted'.*this run's is 'planner'"):
        check_metadata(meta, ENV_ID, "set", "planner", (("lag_feedback", 0.5),))
    out = tmp_path / "run"
    config = dataclasses.replace(TOY, env_id=ENV_ID, demo_share=0.25, demonstrations=str(path))
    with pytest.raises(DemonstrationError, match="recorded by demonstrator"):
        train(config, out, progress_bar=False)
    assert not out.exists()
