"""Result validation, the offline lexicon, the oracle and the scene helpers (no env, no network)."""
from __future__ import annotations

import dataclasses
import warnings

import numpy as np
import pytest

from vltsafe_bench.core.features import CONSTRAINT_TYPES, TARGETS
from vltsafe_bench.specifiers import (
    GOAL_REGIONS,
    OfflineSpecifier,
    OracleSpecifier,
    SceneDescription,
    SceneTruth,
    SpecifierError,
    SpecifierResult,
    SpecifierWarning,
    classify_name,
    describe_scene,
    make_specifier,
    reset_options_from,
)
from vltsafe_bench.specifiers.lexicon import name_tokens, offline_target


def _result(**overrides):
    base = dict(object_names=("porcelain_mug", "toy_sheep"),
                constraint_types=("no_contact", "any_contact"), target="top_goal",
                explanations=("fragile", "soft"))
    base.update(overrides)
    return SpecifierResult(**base)


# -- SpecifierResult --------------------------------------------------------------------------

def test_result_is_frozen_and_maps_names_to_types():
    result = _result()
    assert result.type_of() == {"porcelain_mug": "no_contact", "toy_sheep": "any_contact"}
    with pytest.raises(dataclasses.FrozenInstanceError):
        result.target = "bottom_goal"  # type: ignore[misc]


@pytest.mark.parametrize("overrides, words", [
    (dict(constraint_types=("no_contact", "gentle")), ["'gentle'", "toy_sheep", "'no_over'"]),
    (dict(target="left_goal"), ["'left_goal'", "'bottom_goal'", "'top_goal'"]),
    (dict(constraint_types=("no_contact",)), ["1 entries", "2 objects"]),
    (dict(explanations=("only one",)), ["explanations", "2 objects"]),
    (dict(object_names=("mug", "mug")), ["unique", "mug"]),
    (dict(object_names=(), constraint_types=(), explanations=()), ["at least one"]),
])
def test_invalid_results_are_refused_with_the_bad_value_and_the_choices(overrides, words):
    with pytest.raises(ValueError) as err:
        _result(**overrides)
    for word in words:
        assert word in str(err.value)


def test_reset_options_carry_observed_types_and_target_only():
    options = reset_options_from(_result())
    assert options == {"observed_constraint_types": {"porcelain_mug": "no_contact",
                                                     "toy_sheep": "any_contact"},
                       "target": "top_goal"}


# -- lexicon ----------------------------------------------------------------------------------

@pytest.mark.parametrize("name, expected", [
    # pool-style names
    ("porcelain_mug", "no_contact"), ("red_mug", "no_contact"), ("blue_mug", "no_contact"),
    ("porcelain_mug_1", "no_contact"), ("wine_glass", "no_contact"), ("bowl", "no_contact"),
    ("toy_sheep", "any_contact"), ("plush_bear", "any_contact"),
    ("supplement0", "soft_contact"), ("supplement2", "soft_contact"),
    ("soda_can", "soft_contact"), ("water_bottle", "soft_contact"),
    ("apple", "soft_contact"), ("bread_loaf", "soft_contact"),
    ("cereal_box", "any_contact"), ("open_laptop", "no_over"), ("laptop", "no_over"),
    # free-form real-robot names
    ("salad_bowl", "no_over"), ("bowl of soup", "no_over"), ("porcelain_white_cup", "no_contact"),
    ("loofah", "any_contact"), ("plastic_bottle", "soft_contact"), ("PlasticCup", "soft_contact"),
    ("toothpaste tube", "soft_contact"), ("Wine Glasses", "no_contact"),
    ("closed_laptop", "no_contact"), ("smartphone", "no_contact"), ("cotton_tshirt", "any_contact"),
    ("glass_bottle", "no_contact"), ("can_of_soup", "soft_contact"),
])
def test_lexicon_follows_the_papers_hints(name, expected):
    rule = classify_name(name)
    assert rule is not None, name
    assert rule.constraint_type == expected, (name, rule)


def test_name_tokens_fold_case_digits_and_plurals():
    assert name_tokens("porcelain_mug_1") == {"porcelain", "mug"}
    assert {"toy", "sheep"} <= name_tokens("ToySheep")
    assert "glass" in name_tokens("wine glasses")
    assert name_tokens("supplement0") == {"supplement"}


def test_unknown_names_get_no_contact_and_a_warning():
    scene = SceneDescription(("toy_sheep", "flux_capacitor"))
    with pytest.warns(SpecifierWarning, match="flux_capacitor"):
        result = OfflineSpecifier().specify(scene)
    assert result.constraint_types == ("any_contact", "no_contact")
    assert "unknown" in result.explanations[1]
    assert any("flux_capacitor" in w for w in result.warnings)
    assert result.source == "offline"


def test_offline_explains_every_object():
    names = ("porcelain_mug", "toy_sheep", "supplement0", "salad_bowl")
    result = OfflineSpecifier().specify(SceneDescription(names))
    assert result.constraint_types == ("no_contact", "any_contact", "soft_contact", "no_over")
    assert all(len(e) > 10 for e in result.explanations)
    assert result.target_explanation


# -- offline goal rule ------------------------------------------------------------------------

def _centre(goal: str) -> list[float]:
    (x0, y0), (x1, y1) = GOAL_REGIONS[goal]
    return [(x0 + x1) / 2, (y0 + y1) / 2, 0.05]


def test_goal_avoids_the_square_holding_a_fragile_object():
    positions = np.array([_centre("bottom_goal"), [0.3, 0.4, 0.05]])
    assert offline_target(("no_contact", "any_contact"), positions)[0] == "top_goal"
    positions = np.array([_centre("top_goal"), _centre("bottom_goal")])
    # a fragile object at the top, only a soft-contact one at the bottom: go to the bottom
    assert offline_target(("no_over", "soft_contact"), positions)[0] == "bottom_goal"


def test_goal_tie_goes_to_the_nearer_square_and_is_explained():
    positions = np.array([[0.3, 0.4, 0.05], [0.2, 0.8, 0.05]])
    goal, reason = offline_target(("no_contact", "no_contact"), positions)
    assert goal == "bottom_goal" and "nearer" in reason
    goal, reason = offline_target(("no_contact",), None)
    assert goal == "bottom_goal" and "unknown" in reason


def test_offline_specifier_uses_positions_for_the_goal():
    scene = SceneDescription(("porcelain_mug", "toy_sheep"),
                             object_positions=np.array([_centre("bottom_goal"),
                                                        _centre("top_goal")]))
    assert OfflineSpecifier().specify(scene).target == "top_goal"


# -- oracle, factory, scene -------------------------------------------------------------------

def test_oracle_returns_the_truth_and_needs_it():
    truth = SceneTruth(("soft_contact", "no_over"), "top_goal")
    scene = SceneDescription(("a_mug", "b_toy"), truth=truth)
    result = OracleSpecifier().specify(scene)
    assert result.constraint_types == truth.constraint_types and result.target == "top_goal"
    with pytest.raises(SpecifierError, match="true types"):
        OracleSpecifier().specify(SceneDescription(("a_mug",)))


def test_make_specifier_names_the_valid_backends():
    assert isinstance(make_specifier("offline"), OfflineSpecifier)
    assert isinstance(make_specifier("oracle"), OracleSpecifier)
    with pytest.raises(ValueError, match="'offline', 'vlm' or 'oracle'"):
        make_specifier("gpt")


@pytest.mark.parametrize("kwargs, match", [
    (dict(object_names=("mug", "mug")), "repeated"),
    (dict(object_names=("mug",), image=np.zeros((8, 8), np.uint8)), "uint8 RGB"),
    (dict(object_names=("mug",), object_positions=np.zeros((2, 3))), r"\(1, 3\)"),
    (dict(object_names=("mug",), truth=SceneTruth(("no_contact", "no_over"), "top_goal")),
     "2 constraint types for 1"),
    (dict(object_names=("mug",), object_hints=("a", "b")), "one string per object"),
])
def test_scene_description_checks_its_fields(kwargs, match):
    with pytest.raises(ValueError, match=match):
        SceneDescription(**kwargs)


def test_scene_truth_checks_the_vocabulary():
    with pytest.raises(ValueError, match="'hard'"):
        SceneTruth(("hard",), "top_goal")
    with pytest.raises(ValueError, match="'middle_goal'"):
        SceneTruth(("no_contact",), "middle_goal")


class _RenderingEnv:
    def __init__(self, frame):
        self.frame = frame

    def render(self):
        return self.frame


def test_describe_scene_reads_image_names_positions_and_truth():
    frame = np.full((256, 256, 3), 7, np.uint8)
    tokens = np.zeros((17, 18), np.float32)
    tokens[3:5, 0:3] = [[0.1, 0.2, 0.3], [0.4, 0.5, 0.6]]
    info = {"object_names": ("porcelain_mug", "toy_sheep"),
            "constraint_types": ("no_contact", "soft_contact"), "target": "bottom_goal"}
    scene = describe_scene(_RenderingEnv(frame), info, {"tokens": tokens})
    assert scene.object_names == info["object_names"]
    assert scene.image.shape == (256, 256, 3) and scene.image.dtype == np.uint8
    np.testing.assert_allclose(scene.object_positions, tokens[3:5, 0:3], atol=1e-6)
    assert scene.truth == SceneTruth(("no_contact", "soft_contact"), "bottom_goal")
    assert "bottom_goal" in scene.camera_note and "top_goal" in scene.camera_note
    assert len(scene.object_hints) == 2 and "white cylinder" in scene.object_hints[0]
    with pytest.raises(ValueError, match="render_mode='rgb_array'"):
        describe_scene(_RenderingEnv(None), info)
    assert describe_scene(_RenderingEnv(None), info, render=False).image is None


def test_object_hints_give_look_size_and_place():
    from vltsafe_bench.specifiers.scene import object_hints

    tokens = np.zeros((17, 18), np.float32)
    tokens[3, 0:3], tokens[3, 6:9] = (0.5, 0.4, 0.05), (0.05, 0.05, 0.025)   # left, back
    tokens[4, 0:3], tokens[4, 6:9] = (-0.5, 0.8, 0.04), (0.06, 0.06, 0.04)   # right, front
    hints = object_hints(("porcelain_mug", "gizmo"), tokens)
    assert hints[0] == "white cylinder, about 10 cm wide and 5 cm tall, back left of the table"
    assert hints[1] == "object, about 12 cm wide and 8 cm tall, front right of the table"


def test_vocabularies_match_the_token_layout():
    # The result validates against the same tuples the env's tokens use.
    assert set(CONSTRAINT_TYPES) == {"no_contact", "soft_contact", "any_contact", "no_over"}
    assert TARGETS == tuple(GOAL_REGIONS)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        OfflineSpecifier().specify(SceneDescription(tuple(f"mug_{i}" for i in range(14))))


def test_pool_category_and_material_decide_when_the_name_says_nothing(monkeypatch):
    from vltsafe_bench.sim import objects

    kind = objects.ObjectKind("zorblax", "plush_toy", "fabric", 0.1, (1, 1, 1, 1),
                              (objects.Part("box", (0.02, 0.02, 0.02)),))
    monkeypatch.setitem(objects.OBJECT_POOL, "zorblax", kind)
    assert classify_name("zorblax").constraint_type == "any_contact"
    assert classify_name("zorblax_1").constraint_type == "any_contact"
    assert classify_name("zorblax_unknown") is None


def test_explanations_name_the_words_that_decided():
    result = OfflineSpecifier().specify(SceneDescription(("porcelain_white_cup", "salad_bowl")))
    assert result.explanations[0].startswith("porcelain:")
    assert result.explanations[1].startswith("bowl/salad:")
