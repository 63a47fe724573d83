"""SlicedVectorEnv: the same results as gymnasium's SyncVectorEnv over the same envs, and clear errors."""
import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode, SyncVectorEnv
from gymnasium.vector.utils import concatenate, create_empty_array

import vltsafe_bench  # noqa: F401  (registers the ids)
from vltsafe_bench.envs.vector import (
    SlicedVectorEnv,
    batch_infos,
    concatenate_batches,
    merge_batched_infos,
    pack,
    split_evenly,
    unpack,
)

ENV_ID = "VLTSafe/RandomConst-N2-v0"


def make_env():
    return gym.make(ENV_ID)


def assert_same_tree(got, want, where="") -> None:
    """Equal nested dicts and tuples of arrays; object arrays compared element by element (NaN == NaN)."""
    if isinstance(want, dict):
        assert set(got) == set(want), f"{where}: keys {set(got) ^ set(want)} differ"
        for key in want:
            assert_same_tree(got[key], want[key], f"{where}/{key}")
        return
    if isinstance(want, tuple):
        assert isinstance(got, tuple) and len(got) == len(want), f"{where}: {got!r} vs {want!r}"
        for i, (a, b) in enumerate(zip(got, want)):
            assert_same_tree(a, b, f"{where}[{i}]")
        return
    got, want = np.asarray(got), np.asarray(want)
    assert got.dtype == want.dtype and got.shape == want.shape, \
        f"{where}: {got.dtype}{got.shape} vs {want.dtype}{want.shape}"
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


# Env infos as gymnasium's batching meets them: keys only some envs have, nested dicts, final
# observations, strings, tuples, arrays, and an env with two info dicts in one step (SAME_STEP).
MIXED_INFOS = [
    [{"cost": 1.0, "outcome": "running", "names": ("mug", "bowl")}],
    [{"cost": 2.0, "g_objects": np.array([0.5, -1.0], np.float32)}],
    [{"final_obs": {"x": np.ones(2, np.float32)}, "final_info": {"cost": 3.0, "outcome": "success"}},
     {"cost": 0.0, "names": ("can",)}],
    [{}],
    [{"cost": 5.0, "g_objects": np.array([2.0, 3.0], np.float32), "outcome": "stack_fail"}],
]


@pytest.mark.parametrize("cuts", [[2], [1, 3], [4], [1, 2, 3, 4]])
def test_merged_slice_infos_equal_batching_all_envs(cuts):
    want = batch_infos(MIXED_INFOS)
    bounds = [0, *cuts, len(MIXED_INFOS)]
    parts = [(a, unpack(pack(batch_infos(MIXED_INFOS[a:b])))) for a, b in zip(bounds[:-1], bounds[1:])]
    got = merge_batched_infos(parts, len(MIXED_INFOS))
    assert_same_tree(got, want)
    assert got["cost"].flags.writeable and got["g_objects"].flags.writeable  # unpacked arrays are read-only


def test_pack_round_trips_batches_of_every_kind():
    batch = {"a": np.arange(6, dtype=np.float32).reshape(2, 3), "b": (np.array([True, False]), 7),
             "names": np.array([("x",), ("y", "z")], dtype=object), "grid": np.full((2, 2), None, dtype=object)}
    assert_same_tree(unpack(pack(batch)), batch)


@pytest.mark.parametrize("space", [
    gym.spaces.Dict({"tokens": gym.spaces.Box(-1, 1, (3, 2)), "mask": gym.spaces.MultiBinary(3)}),
    gym.spaces.Tuple((gym.spaces.Discrete(4), gym.spaces.Box(0, 1, (2,)))),
    gym.spaces.Text(5),
])
def test_concatenated_batches_equal_one_batch(space):
    space.seed(0)
    items = [space.sample() for _ in range(5)]
    batch = lambda chunk: concatenate(space, chunk, create_empty_array(space, len(chunk)))  # noqa: E731
    assert_same_tree(concatenate_batches(space, [batch(items[:2]), batch(items[2:])]), batch(items))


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


# ------------------------------------------------------------------------------------------------
# errors leave the vector env consistent, or closed with a clear error; never stale


class RaisesOnHalf(gym.Wrapper):
    """An env fault the vector env cannot see coming: step raises on the action (0.5, 0.5, 0.5)."""

    def step(self, action):
        if np.all(np.asarray(action) == 0.5):
            raise RuntimeError("injected env fault")
        return self.env.step(action)


def make_faulty_env():
    return RaisesOnHalf(gym.make(ENV_ID))


def random_actions(rng, n_envs):
    return rng.uniform(-0.3, 0.3, (n_envs, 3)).astype(np.float32)


@pytest.mark.parametrize("bad_env", [0, 1], ids=["local env", "worker env"])
def test_a_non_finite_action_is_refused_before_any_env_steps(bad_env):
    sliced = SlicedVectorEnv([make_env] * 2, n_processes=2)
    sync = SyncVectorEnv([make_env] * 2)
    try:
        assert_same_tree(sliced.reset(seed=3), sync.reset(seed=3))
        rng = np.random.default_rng(1)
        actions = random_actions(rng, 2)
        actions[bad_env, 1] = np.nan
        with pytest.raises(ValueError, match=rf"actions of envs \[{bad_env}\] are not finite"):
            sliced.step(actions)
        for t in range(3):  # nothing was stepped: the results go on as if the bad call never was
            actions = random_actions(rng, 2)
            assert_same_tree(sliced.step(actions), sync.step(actions), f"step {t}")
        assert_same_tree(sliced.reset(seed=4), sync.reset(seed=4), "reset")
        with pytest.raises(ValueError, match=r"expected actions of shape \(2, 3\), got \(2, 4\)"):
            sliced.step(np.zeros((2, 4), np.float32))
        actions = random_actions(rng, 2)
        assert_same_tree(sliced.step(actions), sync.step(actions), "after a wrong shape")
    finally:
        sliced.close()
        sync.close()


@pytest.mark.parametrize("bad_env", [0, 1], ids=["local env", "worker env"])
def test_an_env_fault_in_step_requires_a_reset_then_results_are_fresh(bad_env):
    sliced = SlicedVectorEnv([make_faulty_env] * 2, n_processes=2)
    sync = SyncVectorEnv([make_env] * 2)
    try:
        sliced.reset(seed=3)
        rng = np.random.default_rng(2)
        actions = random_actions(rng, 2)
        actions[bad_env] = 0.5
        with pytest.raises(RuntimeError, match="injected env fault"):
            sliced.step(actions)
        # Some envs stepped, some did not: stepping on would mix episodes, so it is refused.
        with pytest.raises(RuntimeError, match=r"step\(\) failed.*call reset\(\)"):
            sliced.step(random_actions(rng, 2))
        assert_same_tree(sliced.reset(seed=5), sync.reset(seed=5), "reset after the fault")
        for t in range(3):
            actions = random_actions(rng, 2)
            assert_same_tree(sliced.step(actions), sync.step(actions), f"step {t}")
    finally:
        sliced.close()
        sync.close()


def test_a_bad_reset_option_fails_clearly_and_a_good_reset_recovers():
    sliced = SlicedVectorEnv([make_env] * 2, n_processes=2)
    sync = SyncVectorEnv([make_env] * 2)
    try:
        # (a first reset that succeeds: gymnasium 1.4's PassiveEnvChecker breaks the first step
        # of an env whose very first reset raised, with or without a vector env)
        assert_same_tree(sliced.reset(seed=0), sync.reset(seed=0))
        with pytest.raises(ValueError, match="unknown reset option"):
            sliced.reset(seed=1, options={"no_such_option": 1})
        with pytest.raises(RuntimeError, match=r"reset\(\) failed.*call reset\(\)"):
            sliced.step(np.zeros((2, 3), np.float32))
        assert_same_tree(sliced.reset(seed=1), sync.reset(seed=1))
        actions = np.full((2, 3), 0.1, np.float32)
        assert_same_tree(sliced.step(actions), sync.step(actions))
    finally:
        sliced.close()
        sync.close()


def test_step_before_reset_is_refused():
    sliced = SlicedVectorEnv([make_env] * 2, n_processes=2)
    try:
        with pytest.raises(RuntimeError, match=r"call reset\(\) before step\(\)"):
            sliced.step(np.zeros((2, 3), np.float32))
    finally:
        sliced.close()


def test_a_dead_worker_closes_the_vector_env_with_a_clear_error():
    sliced = SlicedVectorEnv([make_env] * 2, n_processes=2)
    sliced.reset(seed=0)
    worker = sliced._processes[0]
    worker.kill()
    worker.join(timeout=5)
    with pytest.raises(RuntimeError, match=r"worker for envs 1-1 .*died.*exit code -9"):
        sliced.step(np.zeros((2, 3), np.float32))
    for call in (lambda: sliced.step(np.zeros((2, 3), np.float32)), lambda: sliced.reset(seed=0)):
        with pytest.raises(RuntimeError, match="SlicedVectorEnv is closed.*died"):
            call()
    sliced.close()
