"""Behaviour of the pull-from-stack env: API contract, determinism, margins, errors."""
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env

import vltsafe_bench
from vltsafe_bench.core import features as F
from vltsafe_bench.core.margins import GOAL_REGIONS, object_margins, safety_margin, stack_margin, target_margin
from vltsafe_bench.domains import FIXED_CONSTRAINT_TYPES
from vltsafe_bench.sim.objects import kind_of

INFO_TYPES = {
    "l_x": float, "g_x": float, "g_stack": float, "g_objects": np.ndarray, "constraint_types": tuple,
    "observed_constraint_types": tuple, "object_names": tuple, "target": str, "cost": float,
    "is_success": bool, "outcome": str, "violated": str, "failure_check": str, "failed": str,
}


def make(domain="RandomConst", n=6, **kwargs):
    return gym.make("VLTSafe/PullFromStack-v0", domain=domain, n_objects=n, **kwargs)


@pytest.mark.parametrize("domain", ["AllFragileConst", "FixedConst", "RandomConst"])
@pytest.mark.parametrize("n", [2, 6, 10, 14])
def test_check_env_gymnasium_and_sb3(domain, n):
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = make(domain, n)
    gym_check_env(env.unwrapped, skip_render_check=True)
    sb3_check_env(env.unwrapped, warn=False)
    env.close()


def test_registered_ids_and_make_without_import():
    assert len(vltsafe_bench.BENCHMARK_IDS) == 3 * 13
    assert "VLTSafe/RandomConst-N6-v0" in vltsafe_bench.BENCHMARK_IDS
    spec = gym.spec("VLTSafe/FixedConst-N10-v0")
    assert spec.max_episode_steps == 300 and spec.kwargs == {"domain": "FixedConst", "n_objects": 10}
    code = ("import gymnasium as gym; e = gym.make('vltsafe_bench:VLTSafe/RandomConst-N6-v0'); "
            "o, i = e.reset(seed=1); print(o['tokens'].shape, i['outcome'])")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert "(17, 18) running" in out.stdout


def test_import_is_light():
    code = "import sys, vltsafe_bench; print('mujoco' in sys.modules, 'torch' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "False"]


def rollout(env, seed, actions):
    obs, info = env.reset(seed=seed)
    trace = [(obs, info)]
    for action in actions:
        obs, reward, terminated, truncated, info = env.step(action)
        trace.append((obs, info))
        if terminated or truncated:
            break
    return trace


def test_same_seed_same_episode_different_seed_different_episode():
    actions = np.random.default_rng(0).uniform(-0.3, 0.3, size=(40, 3))
    a, b, c = (rollout(make(), seed, actions) for seed in (7, 7, 8))
    assert len(a) == len(b)
    for (obs_a, info_a), (obs_b, info_b) in zip(a, b):
        np.testing.assert_array_equal(obs_a["tokens"], obs_b["tokens"])
        assert info_a["object_names"] == info_b["object_names"]
        assert info_a["l_x"] == info_b["l_x"] and info_a["g_x"] == info_b["g_x"]
    assert not np.array_equal(a[0][0]["tokens"], c[0][0]["tokens"])


def test_resets_vary_objects_types_and_targets():
    env = make("RandomConst", 4)
    infos = [env.reset(seed=s)[1] for s in range(12)]
    assert len({i["object_names"] for i in infos}) > 1
    assert len({i["constraint_types"] for i in infos}) > 1
    assert {i["target"] for i in infos} == set(F.TARGETS)
    assert len({t for i in infos for t in i["constraint_types"]}) == 4


def test_info_keys_types_and_padding():
    env = make("RandomConst", 5)
    obs, info = env.reset(seed=3)
    step_info = env.step(np.zeros(3, np.float32))[4]
    for current in (info, step_info):
        for key, kind in INFO_TYPES.items():
            assert isinstance(current[key], kind), key
        assert current["g_objects"].dtype == np.float32 and current["g_objects"].shape == (14,)
        assert np.all(np.isinf(current["g_objects"][5:]))
        assert len(current["object_names"]) == len(current["constraint_types"]) == 5
    assert obs["token_mask"].sum() == 3 + 5
    assert np.all(obs["tokens"][3 + 5:] == 0)
    assert env.observation_space.contains(obs)


def test_info_margins_equal_margins_recomputed_from_readout():
    env = make("RandomConst", 6)
    env.reset(seed=11)
    sim = env.unwrapped.sim
    rng = np.random.default_rng(1)
    for _ in range(30):
        obs, reward, terminated, truncated, info = env.step(rng.uniform(-1, 1, 3))
        state = sim.read()
        episode = env.unwrapped._episode
        low, high = GOAL_REGIONS[info["target"]]
        l_x = target_margin(state.box_centre[0], low, high)
        g_stack = stack_margin(state.box_centre[1], episode.settled_top)
        g_objects = object_margins(info["constraint_types"], state.box_centre[0], state.box_half[0],
                                   state.box_velocity[0], state.object_centre,
                                   state.object_half, state.object_velocity)
        assert info["l_x"] == pytest.approx(l_x, abs=1e-12)
        assert info["g_stack"] == pytest.approx(g_stack, abs=1e-12)
        np.testing.assert_allclose(info["g_objects"][:6], g_objects.astype(np.float32))
        assert info["g_x"] == pytest.approx(safety_margin(g_stack, g_objects), abs=1e-12)
        assert reward == min(info["l_x"], info["g_x"])
        assert info["cost"] == float(info["g_x"] < 0)
        np.testing.assert_allclose(obs["tokens"][F.BOTTOM_ROW, F.POSITION], state.box_centre[0], atol=1e-6)
        if terminated:
            break


def test_domains_set_the_true_types():
    assert set(make("AllFragileConst", 8).reset(seed=0)[1]["constraint_types"]) == {"no_contact"}
    info = make("FixedConst", 8).reset(seed=0)[1]
    assert info["constraint_types"] == tuple(FIXED_CONSTRAINT_TYPES[kind_of(n)] for n in info["object_names"])


def test_reset_options_pin_objects_types_observation_and_target():
    env = make("RandomConst", 3)
    objects = ["red_mug", "red_mug", "toy_sheep"]
    obs, info = env.reset(seed=0, options={
        "objects": objects, "target": "bottom_goal",
        "constraint_types": ["no_contact", "no_over", "any_contact"],
        "observed_constraint_types": {"red_mug": "soft_contact", "red_mug_1": "soft_contact",
                                      "toy_sheep": "soft_contact"},
    })
    assert info["object_names"] == ("red_mug", "red_mug_1", "toy_sheep")
    assert info["constraint_types"] == ("no_contact", "no_over", "any_contact")
    assert info["observed_constraint_types"] == ("soft_contact",) * 3
    assert info["target"] == "bottom_goal"
    soft = F.role_index("soft_contact")
    assert np.all(obs["tokens"][3:6, soft] == 1.0)
    assert np.all(obs["tokens"][:6, F.target_index("bottom_goal")] == 1.0)


@pytest.mark.parametrize("kwargs, match", [
    ({"domain": "Fragile"}, "AllFragileConst"),
    ({"n_objects": 1}, "2..14"),
    ({"n_objects": 15}, "2..14"),
    ({"n_objects": 2.5}, "2..14"),
    ({"render_mode": "human"}, "rgb_array"),
])
def test_bad_constructor_arguments_raise(kwargs, match):
    from vltsafe_bench.envs import PullFromStackEnv

    with pytest.raises(ValueError, match=match):
        PullFromStackEnv(**kwargs)


@pytest.mark.parametrize("options, match", [
    ({"colour": "red"}, "valid options"),
    ({"target": "left_goal"}, "bottom_goal"),
    ({"objects": ["porcelain_mug", "teapot"]}, "unknown object 'teapot'"),
    ({"objects": ["porcelain_mug"]}, "n_objects=2"),
    ({"constraint_types": ["no_contact"]}, "2 objects"),
    ({"constraint_types": ["no_contact", "fragile"]}, "no_contact, soft_contact"),
    ({"constraint_types": {"nothing": "no_contact"}}, "unknown"),
    ({"observed_constraint_types": ["gentle", "no_contact"]}, "valid choices"),
])
def test_bad_reset_options_raise(options, match):
    env = make("RandomConst", 2)
    with pytest.raises(ValueError, match=match):
        env.reset(seed=0, options=options)


def test_non_finite_actions_raise_and_large_ones_are_clipped():
    env = make()
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"\[1, 2\]"):
        env.step(np.array([0.0, np.nan, np.inf]))
    target = env.unwrapped.sim.target.copy()
    env.step(np.array([100.0, 0.0, 0.0]))
    assert env.unwrapped.sim.target[0] - target[0] == pytest.approx(0.02)


def test_physics_blow_up_ends_with_sim_unstable():
    env = make()
    obs, _ = env.reset(seed=0)
    env.unwrapped.data.qvel[:] = 1e12
    obs, reward, terminated, truncated, info = env.step(np.zeros(3))
    assert terminated and info["outcome"] == "sim_unstable"
    assert env.observation_space.contains(obs) and np.isfinite(reward)


def test_render_front_camera():
    env = make(render_mode="rgb_array")
    env.reset(seed=0)
    image = env.render()
    env.close()
    assert image.shape == (256, 256, 3) and image.dtype == np.uint8
    assert image.std() > 10  # a real picture, not a blank frame


def test_mujoco_handles_exposed():
    env = make()
    env.reset(seed=0)
    import mujoco
    assert isinstance(env.unwrapped.model, mujoco.MjModel) and isinstance(env.unwrapped.data, mujoco.MjData)


def test_uncrowded_starts_keep_goal_and_slide_path_clear():
    from vltsafe_bench.core.placement import _crowds_the_stack, _inside_goal

    env = make("RandomConst", 8, uncrowded=True)
    for seed in range(5):
        obs, info = env.reset(seed=seed)
        tokens = obs["tokens"]
        bottom_xy, bottom_half = tokens[F.BOTTOM_ROW, :2], tokens[F.BOTTOM_ROW, F.HALF_EXTENTS]
        for row in range(F.FIRST_OBJECT_ROW, F.FIRST_OBJECT_ROW + 8):
            assert not _inside_goal(tokens[row, :2], info["target"])
            # settled bodies may shift by millimetres, so test against a slightly shrunk region
            assert not _crowds_the_stack(tokens[row, :2], tokens[row, F.HALF_EXTENTS] - 0.01,
                                         bottom_xy, bottom_half)


def test_physics_options_change_the_scene_and_are_validated():
    from vltsafe_bench.envs import PullFromStackEnv

    env = PullFromStackEnv(physics={"top_box_mass": 0.5})
    import mujoco
    top = mujoco.mj_name2id(env.model, mujoco.mjtObj.mjOBJ_BODY, "top_box")
    assert env.model.body_mass[top] == pytest.approx(0.5)
    with pytest.raises(ValueError, match="top_box_mass"):
        PullFromStackEnv(physics={"top_box_mass": -1.0})
    with pytest.raises(ValueError, match="top_mass.*bottom_box_mass"):
        PullFromStackEnv(physics={"top_mass": 1.0})


def test_pinning_one_part_keeps_the_rest_of_the_seeded_scene():
    env = make("RandomConst", 6)
    obs, info = env.reset(seed=21)
    other = "top_goal" if info["target"] == "bottom_goal" else "bottom_goal"
    pinned_obs, pinned = env.reset(seed=21, options={"target": other,
                                                     "observed_constraint_types": ["no_contact"] * 6})
    assert pinned["object_names"] == info["object_names"]
    assert pinned["constraint_types"] == info["constraint_types"]
    np.testing.assert_allclose(pinned_obs["tokens"][:, F.POSITION], obs["tokens"][:, F.POSITION], atol=1e-9)
