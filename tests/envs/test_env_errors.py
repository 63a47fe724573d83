"""The env refuses misuse with errors that name the bad value, and ends failures consistently."""
import gymnasium as gym
import numpy as np
import pytest

import vltsafe_bench  # noqa: F401  (registers the ids)
from vltsafe_bench.envs.pull_from_stack import PullFromStackEnv


@pytest.fixture(scope="module")
def env():
    env = gym.make("VLTSafe/RandomConst-N2-v0")
    yield env
    env.close()


def blow_up(env):
    env.reset(seed=0)
    env.unwrapped.data.qvel[:] = 1e12
    return env.step(np.zeros(3))


def test_a_blow_up_is_paid_the_margins_it_reports(env):
    obs, reward, terminated, truncated, info = blow_up(env)
    assert terminated and info["outcome"] == "sim_unstable"
    assert reward == min(info["l_x"], info["g_x"]) < 0.0


def test_a_step_after_the_episode_ended_is_refused_until_reset(env):
    *_, info = blow_up(env)
    for _ in range(2):
        with pytest.raises(RuntimeError, match=r"episode ended \(outcome 'sim_unstable'\).*reset\(\)"):
            env.step(np.zeros(3))
    env.reset(seed=1)
    env.step(np.zeros(3))  # a new episode steps again


def test_a_step_after_a_terminal_violation_is_refused(env):
    env.reset(seed=3, options={"constraint_types": ["no_contact", "no_contact"]})
    for _ in range(300):  # straight up and away: the top box is thrown, or an object is hit
        *_, terminated, truncated, info = env.step(np.array([0.0, 0.0, 1.0]))
        if terminated or truncated:
            break
    assert terminated and info["outcome"] != "running"
    with pytest.raises(RuntimeError, match=rf"episode ended \(outcome '{info['outcome']}'\)"):
        env.step(np.zeros(3))


@pytest.mark.parametrize("seed", [np.int64(7), np.int32(7), np.uint16(7)])
def test_numpy_integer_seeds_are_seeds(env, seed):
    obs, info = env.reset(seed=seed)
    want, _ = env.reset(seed=7)
    np.testing.assert_array_equal(obs["tokens"], want["tokens"])


@pytest.mark.parametrize("seed", [-1, 1.5, "3", True, np.float64(2.0)])
def test_other_seeds_are_refused_by_name(env, seed):
    with pytest.raises(ValueError, match=rf"seed must be an integer >= 0 or None, got {seed!r}"):
        env.reset(seed=seed)


@pytest.mark.parametrize("option", ["constraint_types", "observed_constraint_types", "objects"])
@pytest.mark.parametrize("value", [None, 3, "no_contact"])
def test_reset_options_of_the_wrong_kind_are_named(env, option, value):
    with pytest.raises(ValueError, match=rf"reset option {option} must be .*, got {value!r}"):
        env.reset(seed=0, options={option: value})


@pytest.mark.parametrize("physics, words", [
    ("heavy", r"physics must be a SceneOptions, a dict of options or None, got 'heavy'"),
    ({"box_friction": "heavy"}, r"box_friction must be a positive finite number, got 'heavy'"),
    ({"top_box_mass": None}, r"top_box_mass must be a positive finite number, got None"),
    ([("top_box_mass", 1.0)], r"physics must be a SceneOptions, a dict of options or None"),
])
def test_bad_physics_values_are_named(physics, words):
    with pytest.raises(ValueError, match=words):
        PullFromStackEnv(physics=physics)


@pytest.mark.parametrize("action, words", [
    (np.zeros((1, 3)), r"action must have shape \(3,\), got shape \(1, 3\)"),
    (np.zeros((3, 1)), r"action must have shape \(3,\), got shape \(3, 1\)"),
    (np.zeros(4), r"action must have shape \(3,\), got shape \(4,\)"),
    (0.5, r"action must have shape \(3,\), got shape \(\)"),
    (["0.1", "0", "0"], r"action must hold real numbers, got dtype <U3"),
    ("abc", r"action must hold real numbers"),
    (np.array([0.1, 0, 0], complex), r"action must hold real numbers, got dtype complex128"),
    ([0.1, None, 0.0], r"action must hold real numbers, got dtype object"),
    (np.array([True, False, True]), r"action must hold real numbers, got dtype bool"),
])
def test_actions_that_are_not_three_real_numbers_are_refused(env, action, words):
    env.reset(seed=0)
    with pytest.raises(ValueError, match=words):
        env.step(action)


@pytest.mark.parametrize("action", [[0.1, 0.0, -0.1], (1, 0, 0), np.zeros(3, np.float32),
                                    np.zeros(3, np.int64), np.zeros(3, np.float16)])
def test_real_actions_of_three_entries_step(env, action):
    env.reset(seed=0)
    env.step(action)


def test_a_reset_whose_starts_all_fail_raises(monkeypatch):
    from vltsafe_bench.envs import pull_from_stack

    env = PullFromStackEnv("RandomConst", 2)
    monkeypatch.setattr(pull_from_stack, "classify", lambda *args: ("object_fail", "toy_sheep"))
    with pytest.raises(RuntimeError, match=r"no valid start for seed 5 in 10 tries.*object_fail"):
        env.reset(seed=5)
    with pytest.raises(RuntimeError, match=r"call reset\(\) before step\(\)"):
        env.step(np.zeros(3))


def test_a_truncated_episode_ends_as_a_timeout():
    env = gym.make("VLTSafe/RandomConst-N2-v0", max_episode_steps=5)
    env.reset(seed=0)
    for t in range(5):
        *_, terminated, truncated, info = env.step(np.zeros(3))  # holding still: nothing happens
        assert not terminated and truncated == (t == 4)
        assert info["outcome"] == ("timeout" if t == 4 else "running")
    env.reset(seed=0)  # gymnasium's TimeLimit, as ever: reset starts a new count
    *_, truncated, info = env.step(np.zeros(3))
    assert not truncated and info["outcome"] == "running"
    assert gym.make("VLTSafe/RandomConst-N2-v0").spec.max_episode_steps == 300
