"""Compiled scenes are shared by the envs of a process, in a cache bounded by bytes."""
import os

import numpy as np
import pytest

from vltsafe_bench.envs.pull_from_stack import PullFromStackEnv
from vltsafe_bench.sim.scene import MODEL_CACHE, ModelCache, build_scene

# Scenes of two clutter objects, each its own multiset (each compiles its own model).
PAIRS = [("porcelain_mug", "toy_sheep"), ("blue_mug", "red_mug"), ("supplement0", "supplement2"),
         ("porcelain_mug", "blue_mug")]


@pytest.fixture
def budget():
    """Set MODEL_CACHE's budget for one test (in models of the first pair's size); the test
    starts with an empty cache (earlier tests of the session leave models in it)."""
    old = MODEL_CACHE.budget_bytes
    size = build_scene(tuple(sorted(PAIRS[0]))).nbuffer
    MODEL_CACHE.clear()

    def set_budget(models: float) -> int:
        MODEL_CACHE.set_budget(int(models * size))
        return MODEL_CACHE.budget_bytes

    yield set_budget
    MODEL_CACHE.set_budget(old)


def test_the_model_cache_keeps_within_its_budget_least_recently_used_out(budget):
    limit = budget(2.5)
    models = []
    for kinds in PAIRS:
        models.append(build_scene(tuple(sorted(kinds))))
        assert MODEL_CACHE.nbytes <= limit and len(MODEL_CACHE) <= 2
        assert MODEL_CACHE.nbytes == sum(m.nbuffer for m in models[-len(MODEL_CACHE):])
    assert MODEL_CACHE.holds(models[-1]) and MODEL_CACHE.holds(models[-2])
    assert not MODEL_CACHE.holds(models[0])
    assert build_scene(tuple(sorted(PAIRS[-1]))) is models[-1]  # a hit is the same object
    budget(0)  # smaller than any model: only the newest stays (it is in use)
    assert len(MODEL_CACHE) == 1 and MODEL_CACHE.holds(models[-1])


def test_the_budget_is_checked():
    with pytest.raises(ValueError, match="budget must be a number of bytes >= 0, got -1"):
        ModelCache(-1)
    with pytest.raises(ValueError, match="got '1GB'"):
        MODEL_CACHE.set_budget("1GB")


def episode(env, seed, objects, steps=15):
    obs, info = env.reset(seed=seed, options={"objects": list(objects)})
    out = [obs["tokens"].copy(), info["g_x"]]
    rng = np.random.default_rng(seed)
    for _ in range(steps):
        obs, reward, terminated, truncated, info = env.step(rng.uniform(-1, 1, 3))
        out += [obs["tokens"].copy(), reward, terminated]
        if terminated:
            break
    return out


def test_an_env_keeps_no_simulator_whose_model_left_the_cache_and_results_do_not_move(budget):
    reference = PullFromStackEnv("RandomConst", 2)
    wanted = [episode(reference, seed, PAIRS[seed % 3]) for seed in range(4)]
    budget(1.5)  # one model: every change of multiset evicts, and the env must let go of the old
    env = PullFromStackEnv("RandomConst", 2)
    for seed in range(4):
        got = episode(env, seed, PAIRS[seed % 3])
        assert len(got) == len(wanted[seed])
        for a, b in zip(got, wanted[seed]):
            np.testing.assert_array_equal(a, b)
        kept = env._simulators.values()
        assert all(MODEL_CACHE.holds(sim.compiled) for sim in kept) and len(kept) == 1
        assert env.sim.compiled is build_scene(tuple(sorted(PAIRS[seed % 3])))


def test_editing_one_envs_model_leaves_the_others_alone():
    objects = {"objects": list(PAIRS[0])}
    first, second = PullFromStackEnv("RandomConst", 2), PullFromStackEnv("RandomConst", 2)
    first.reset(seed=0, options=objects)
    second.reset(seed=0, options=objects)
    assert first.sim.compiled is second.sim.compiled  # one compiled model for both
    friction = second.model.geom_friction.copy()
    first.model.geom_friction[:] = 0.0  # the handle is this env's own copy
    np.testing.assert_array_equal(second.model.geom_friction, friction)
    np.testing.assert_array_equal(first.sim.compiled.geom_friction, friction)
    assert first.sim.model is first.model and np.all(first.sim.model.geom_friction == 0.0)
    first.step(np.zeros(3))  # it steps its edited copy


def rss_bytes() -> int:
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


@pytest.mark.slow
@pytest.mark.skipif(not os.path.exists("/proc/self/statm"), reason="needs Linux /proc")
def test_memory_of_many_multisets_stays_near_the_budget(budget):
    """The issue's case: an N=14 env grew from 365 MB to 1.6 GB over 40 resets (16 simulators,
    each with its own copy of a ~43 MB model, plus a second, shared cache of 64 models)."""
    limit = budget(3.0)
    env = PullFromStackEnv("RandomConst", 14)
    env.reset(seed=0)
    start = rss_bytes()
    for seed in range(1, 13):  # N=14 draws one of 15 multisets: most of these are new
        env.reset(seed=seed)
    grown = rss_bytes() - start
    assert MODEL_CACHE.nbytes <= limit
    # the cache's models, the env's current one beyond it, and MjData (arenas touched lazily)
    assert grown < limit + 150 * 2**20, f"grew {grown / 2**20:.0f} MB for a {limit / 2**20:.0f} MB budget"
