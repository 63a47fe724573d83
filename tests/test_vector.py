"""SlicedVectorEnv: the same results as gymnasium's SyncVectorEnv over the same envs, and clear errors."""
import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode, SyncVectorEnv

import vltsafe_bench  # noqa: F401  (registers the ids)
from vltsafe_bench.envs.vector import SlicedVectorEnv, split_evenly

ENV_ID = "VLTSafe/RandomConst-N2-v0"


def make_env():
    return gym.make(ENV_ID)


def assert_same_tree(got, want, where="") -> None:
    """Equal nested dicts of arrays; object arrays compared element by element (NaN == NaN)."""
    if isinstance(want, dict):
        assert set(got) == set(want), f"{where}: keys {set(got) ^ set(want)} differ"
        for key in want:
            assert_same_tree(got[key], want[key], f"{where}/{key}")
        return
    got, want = np.asarray(got), np.asarray(want)
    assert got.dtype == want.dtype and got.shape == want.shape, f"{where}: {got.dtype}{got.shape} vs {want.dtype}{want.shape}"
    if want.dtype == object:
        for a, b in zip(got.ravel(), want.ravel()):
            if isinstance(b, (dict, np.ndarray)):
                assert_same_tree(a, b, where)
            else:
                assert a == b, f"{where}: {a!r} != {b!r}"
    else:
        np.testing.assert_array_equal(got, want, err_msg=where)


def test_split_evenly_covers_every_env_once():
    assert split_evenly(4, 2) == [slice(0, 2), slice(2, 4)]
    parts = split_evenly(7, 3)
    assert [i for p in parts for i in range(p.start, p.stop)] == list(range(7))
    assert max(p.stop - p.start for p in parts) - min(p.stop - p.start for p in parts) <= 1
    with pytest.raises(ValueError, match="n_processes must be between 1 and the number of envs \\(2\\), got 3"):
        split_evenly(2, 3)


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
def test_matches_sync_vector_env_through_autoresets(mode):
    n_envs = 3
    sliced = SlicedVectorEnv([make_env] * n_envs, n_processes=2, autoreset_mode=mode)
    sync = SyncVectorEnv([make_env] * n_envs, autoreset_mode=mode)
    assert sliced.observation_space == sync.observation_space
    assert sliced.action_space == sync.action_space
    assert sliced.metadata["autoreset_mode"] == mode
    assert_same_tree(sliced.reset(seed=11), sync.reset(seed=11), "reset")
    rng = np.random.default_rng(0)
    ended = 0
    for t in range(60):
        actions = rng.uniform(-1.0, 1.0, (n_envs, 3)).astype(np.float32)  # fast moves: episodes end soon
        got, want = sliced.step(actions), sync.step(actions)
        for i, (a, b) in enumerate(zip(got, want)):
            assert_same_tree(a, b, f"step {t} item {i}")
        ended += int(np.sum(want[2] | want[3]))
    assert ended >= 2, "the check must cross episode ends to test autoreset"
    sliced.close()
    sync.close()
    sliced.close()  # closing twice is harmless


def test_reset_takes_a_seed_list_and_options():
    sliced = SlicedVectorEnv([make_env] * 2, n_processes=2)
    sync = SyncVectorEnv([make_env] * 2)
    options = {"target": "top_goal"}
    assert_same_tree(sliced.reset(seed=[5, 9], options=options), sync.reset(seed=[5, 9], options=options))
    with pytest.raises(ValueError, match="got 3 seeds for 2 envs"):
        sliced.reset(seed=[1, 2, 3])
    with pytest.raises(ValueError, match="got 1 actions for 2 envs"):
        sliced.step(np.zeros((1, 3), np.float32))
    sliced.close()
    sync.close()


def failing_env():
    raise RuntimeError("this factory always fails")


def test_a_failing_worker_is_reported_with_its_envs():
    with pytest.raises(RuntimeError, match="worker for envs 1-1 failed:(.|\n)*this factory always fails"):
        SlicedVectorEnv([make_env, failing_env], n_processes=2)


def test_bad_arguments_are_named():
    with pytest.raises(ValueError, match="env_fns is empty"):
        SlicedVectorEnv([])
    with pytest.raises(ValueError, match="n_processes must be between 1 and the number of envs \\(1\\), got 2"):
        SlicedVectorEnv([make_env], n_processes=2)
    with pytest.raises(ValueError, match="autoreset_mode 'Disabled' is not supported; choose one of"):
        SlicedVectorEnv([make_env], n_processes=1, autoreset_mode=AutoresetMode.DISABLED)
