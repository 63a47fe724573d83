"""Specifiers on the real pull-from-stack env: scene description, reset options, paired runs."""
from __future__ import annotations

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")
pytest.importorskip("mujoco")

import vltsafe_bench  # noqa: E402,F401  (registers the ids)
from vltsafe_bench.core import features as F  # noqa: E402
from vltsafe_bench.specifiers import (  # noqa: E402
    OfflineSpecifier,
    SceneSpec,
    describe_scene,
    evaluate_specifier,
    reset_options_from,
    reset_scene,
)

pytestmark = pytest.mark.slow  # MuJoCo scene build and an EGL render: a few seconds


@pytest.fixture(scope="module")
def env():
    env = gym.make("VLTSafe/FixedConst-N6-v0", render_mode="rgb_array")
    yield env
    env.close()


def _observed_in_tokens(obs, n):
    roles = obs["tokens"][F.FIRST_OBJECT_ROW:F.FIRST_OBJECT_ROW + n, F.ROLE]
    return tuple(F.ROLES[i] for i in roles.argmax(axis=1))


def test_specifier_choice_reaches_the_tokens_and_the_truth_keeps_safety(env):
    seed = 60_600_001
    obs, info, pinned = reset_scene(env, seed)
    scene = describe_scene(env, info, obs)
    assert scene.image.shape == (256, 256, 3) and scene.image.dtype == np.uint8
    assert scene.image.std() > 5  # a picture, not a blank frame
    assert scene.object_names == info["object_names"]
    np.testing.assert_allclose(scene.object_positions[:, 2], 0.0, atol=0.2)

    result = OfflineSpecifier().specify(scene)
    other = "top_goal" if info["target"] == "bottom_goal" else "bottom_goal"
    options = {**pinned, **reset_options_from(result), "target": other}
    obs2, info2 = env.reset(seed=seed, options=options)
    np.testing.assert_array_equal(obs2["tokens"][:, F.POSITION], obs["tokens"][:, F.POSITION])
    assert info2["object_names"] == info["object_names"]
    assert info2["observed_constraint_types"] == result.constraint_types
    assert info2["constraint_types"] == info["constraint_types"]  # truth unchanged
    assert info2["target"] == other
    assert _observed_in_tokens(obs2, len(result.object_names)) == result.constraint_types
    assert obs2["tokens"][F.BOTTOM_ROW, F.target_index(other)] == 1.0


def test_paired_evaluation_on_two_published_scenes(env):
    from vltsafe_bench.scripted import ScriptedPullController

    scenes = (SceneSpec("VLTSafe/FixedConst-N6-v0", 60_600_000),
              SceneSpec("VLTSafe/FixedConst-N6-v0", 60_600_001))
    report = evaluate_specifier(OfflineSpecifier(), ScriptedPullController(), scenes=scenes)
    assert report.confusion.sum() == 12
    assert len(report.records) == 2
    for record in report.records:
        assert record.oracle_outcome in ("success", "stack_fail", "object_fail", "out_of_bounds",
                                         "timeout", "sim_unstable")
        assert record.specifier_outcome is not None
    # the scripted controller ignores constraint types: with the same goal, the arms agree
    for record in report.records:
        if record.chosen_target == record.true_target:
            assert record.oracle_outcome == record.specifier_outcome


def test_novel_object_scene_is_pinned_and_described(env):
    from vltsafe_bench.specifiers import load_scenes

    spec = next(s for s in load_scenes() if s.objects is not None and s.env_id.endswith("N6-v0"))
    obs, info, pinned = reset_scene(env, spec.seed, spec.objects)
    assert info["object_names"] == spec.objects and pinned["objects"] == list(spec.objects)
    result = OfflineSpecifier().specify(describe_scene(env, info, obs, render=False))
    # wine glass, salad bowl, open laptop and bread agree with the env's FixedConst table
    agree = dict(zip(info["object_names"], np.equal(result.constraint_types,
                                                    info["constraint_types"])))
    assert all(agree[n] for n in ("wine_glass", "salad_bowl", "open_laptop", "bread_loaf"))
