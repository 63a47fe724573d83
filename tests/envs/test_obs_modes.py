"""Observation modes: tokens (default), state (flat, finite bounds), rgb (image + one-hots)."""
import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import vltsafe_bench  # noqa: F401 - registers the ids
from vltsafe_bench.core import features as F
from vltsafe_bench.core.observations import (
    FEATURE_HIGH,
    FEATURE_LOW,
    STATE_HIGH,
    STATE_LOW,
    STATE_SIZE,
    state_vector,
    token_one_hots,
)

SMALL = dict(width=40, height=32)  # rgb: small pictures keep software rendering quick
ACTIONS = np.random.default_rng(0).uniform(-1, 1, (25, 3)).astype(np.float32)


def make(obs_mode, n=5, **kwargs):
    return gym.make("VLTSafe/PullFromStack-v0", n_objects=n, obs_mode=obs_mode, **kwargs)


def trace(env, seed=4):
    obs, info = env.reset(seed=seed)
    out = [(obs, info)]
    for action in ACTIONS:
        obs, _, terminated, truncated, info = env.step(action)
        out.append((obs, info))
        if terminated or truncated:
            break
    env.close()
    return out


@pytest.mark.parametrize("obs_mode, kwargs", [("tokens", {}), ("state", {}), ("rgb", SMALL)])
def test_every_mode_passes_check_env(obs_mode, kwargs):
    env = make(obs_mode, **kwargs)
    check_env(env.unwrapped, skip_render_check=True)
    env.close()


def test_state_space_is_finite_and_holds_every_observation():
    env = make("state")
    space = env.observation_space
    assert isinstance(space, gym.spaces.Box) and space.shape == (STATE_SIZE,) == (17 * 18 + 17,)
    assert space.dtype == np.float32 and np.isfinite(space.low).all() and np.isfinite(space.high).all()
    for obs, _ in trace(env):
        assert space.contains(obs)


def test_state_is_the_clipped_tokens_then_the_mask():
    tokens_trace, state_trace = trace(make("tokens")), trace(make("state"))
    assert len(tokens_trace) == len(state_trace)
    for (tok, info_t), (state, info_s) in zip(tokens_trace, state_trace):
        np.testing.assert_array_equal(state, state_vector(tok["tokens"], tok["token_mask"]))
        np.testing.assert_array_equal(state[:-17].reshape(17, 18),
                                      np.clip(tok["tokens"], FEATURE_LOW, FEATURE_HIGH))
        np.testing.assert_array_equal(state[-17:], tok["token_mask"])
        assert info_t["g_x"] == info_s["g_x"]


def test_state_vector_clips_to_the_documented_bounds():
    tokens = np.zeros((F.N_TOKENS, F.N_FEATURES), np.float32)
    tokens[0, F.POSITION] = (9.0, -9.0, -9.0)
    tokens[1, F.VELOCITY] = (-30.0, 30.0, 0.5)
    tokens[2, F.HALF_EXTENTS] = (1.0, 0.1, -0.1)
    state = state_vector(tokens, np.ones(F.N_TOKENS))
    rows = state[:-F.N_TOKENS].reshape(F.N_TOKENS, F.N_FEATURES)
    np.testing.assert_array_equal(rows[0, F.POSITION], np.float32([1.5, -0.8, -1.0]))
    np.testing.assert_array_equal(rows[1, F.VELOCITY], np.float32([-5.0, 5.0, 0.5]))
    np.testing.assert_allclose(rows[2, F.HALF_EXTENTS], [0.25, 0.1, 0.0])
    assert (STATE_LOW <= state).all() and (state <= STATE_HIGH).all()


def test_rgb_shows_the_picture_and_every_token_one_hot():
    rgb_trace = trace(make("rgb", camera_name="side", **SMALL))
    tokens_env = make("tokens", render_mode="rgb_array", camera_name="side", **SMALL)
    obs, _ = tokens_env.reset(seed=4)
    first = rgb_trace[0][0]
    assert set(first) == {"image", "one_hots", "token_mask"}
    assert first["image"].shape == (32, 40, 3) and first["image"].dtype == np.uint8
    np.testing.assert_array_equal(first["image"], tokens_env.render())
    np.testing.assert_array_equal(first["one_hots"], obs["tokens"][:, F.ROLE.start:F.TARGET.stop])
    np.testing.assert_array_equal(first["token_mask"], obs["token_mask"])
    tokens_env.close()
    # the constraints shown are the observed types, on the object rows
    info = rgb_trace[0][1]
    for row, kind in enumerate(info["observed_constraint_types"], start=F.FIRST_OBJECT_ROW):
        assert first["one_hots"][row, F.ROLES.index(kind)] == 1.0
    assert first["one_hots"][F.FIRST_OBJECT_ROW + 5:].sum() == 0  # padding
    assert not np.array_equal(rgb_trace[0][0]["image"], rgb_trace[-1][0]["image"])  # the scene moved


def test_token_one_hots_batches_and_copies():
    tokens = np.random.default_rng(1).random((2, F.N_TOKENS, F.N_FEATURES)).astype(np.float32)
    one_hots = token_one_hots(tokens)
    assert one_hots.shape == (2, F.N_TOKENS, len(F.ROLES) + len(F.TARGETS))
    one_hots[...] = -1
    assert (tokens >= 0).all()


def test_default_mode_is_tokens():
    env = gym.make("VLTSafe/RandomConst-N6-v0")
    assert env.unwrapped.obs_mode == "tokens" and set(env.observation_space.spaces) == {"tokens", "token_mask"}
    env.close()


def test_unknown_obs_mode_names_the_choices():
    with pytest.raises(ValueError, match=r"unknown obs_mode 'pixels'; valid choices: tokens, state, rgb"):
        make("pixels")
