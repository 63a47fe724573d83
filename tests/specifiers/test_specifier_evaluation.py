"""evaluate_specifier, the published scenes and the ``specify`` command, on a fake env."""
from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest
from PIL import Image

from vltsafe_bench.core.features import CONSTRAINT_TYPES, N_FEATURES, N_TOKENS, TARGETS
from vltsafe_bench.specifiers import (
    OfflineSpecifier,
    OracleSpecifier,
    SceneSpec,
    evaluate_specifier,
    load_scenes,
)
from vltsafe_bench.specifiers.commands import main

NAMES = ("porcelain_mug", "toy_sheep", "supplement0", "salad_bowl")
# FixedConst-like truth: the plush toy is soft_contact, where the lexicon (the paper's hint) says
# any_contact; the other three agree with the lexicon.
TRUE_TYPES = ("no_contact", "soft_contact", "soft_contact", "no_over")


class FakeEnv(gym.Env):
    """Just enough of the VLTSafe env: seeded scene, reset options, outcome after two steps.

    An episode succeeds when the observed types equal the true ones, so the oracle arm always
    succeeds and an arm shown a wrong type always fails.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 30}
    observation_space = gym.spaces.Dict({
        "tokens": gym.spaces.Box(-np.inf, np.inf, (N_TOKENS, N_FEATURES), np.float32),
        "token_mask": gym.spaces.Box(0.0, 1.0, (N_TOKENS,), np.float32)})
    action_space = gym.spaces.Box(-1.0, 1.0, (3,), np.float32)

    def __init__(self, render_mode=None, drift=False):
        self.render_mode = render_mode
        self.drift = drift
        self.resets = 0

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        options = dict(options or {})
        unknown = set(options) - {"observed_constraint_types", "target", "objects",
                                  "constraint_types"}
        if unknown:
            raise ValueError(f"unknown reset options {sorted(unknown)}")
        self.resets += 1
        rng = np.random.default_rng(seed)
        tokens = np.zeros((N_TOKENS, N_FEATURES), np.float32)
        tokens[3:3 + len(NAMES), 0:3] = rng.uniform(-0.5, 0.5, (len(NAMES), 3))
        if "objects" in options:  # like the real env, a pinned scene skips draws
            assert list(options["objects"]) == list(NAMES)
            assert list(options.get("constraint_types", TRUE_TYPES)) == list(TRUE_TYPES)
            tokens[3:3 + len(NAMES), 0:3] += 1.0
        if self.drift and "observed_constraint_types" in options:
            tokens[3, 0] += 0.01
        target = options.get("target", TARGETS[int(seed) % 2])
        observed = options.get("observed_constraint_types", dict(zip(NAMES, TRUE_TYPES)))
        assert set(observed) == set(NAMES) and target in TARGETS
        self._observed = tuple(observed[n] for n in NAMES)
        self._target, self._t = target, 0
        mask = np.zeros(N_TOKENS, np.float32)
        mask[:3 + len(NAMES)] = 1.0
        self._obs = {"tokens": tokens, "token_mask": mask}
        return self._obs, self._info("running")

    def _info(self, outcome):
        return {"object_names": NAMES, "constraint_types": TRUE_TYPES,
                "observed_constraint_types": self._observed, "target": self._target,
                "outcome": outcome, "is_success": outcome == "success"}

    def step(self, action):
        self._t += 1
        if self._t < 2:
            return self._obs, 0.0, False, False, self._info("running")
        outcome = "success" if self._observed == TRUE_TYPES else "object_fail"
        return self._obs, 0.0, True, False, self._info(outcome)

    def render(self):
        return np.full((32, 32, 3), 128, np.uint8) if self.render_mode == "rgb_array" else None


class ZeroPolicy:
    def __init__(self):
        self.calls = 0

    def predict(self, obs, deterministic=True):
        assert deterministic
        self.calls += 1
        return np.zeros(3, np.float32), None


SCENES = tuple(SceneSpec("Fake-v0", s) for s in (11, 12, 13))


def test_offline_confusion_goal_accuracy_and_paired_safe_succ():
    policy = ZeroPolicy()
    report = evaluate_specifier(OfflineSpecifier(), policy, scenes=SCENES,
                                make_env=lambda env_id, mode: FakeEnv(mode))
    expected = np.zeros((4, 4), np.int64)
    i = {c: k for k, c in enumerate(CONSTRAINT_TYPES)}
    for true, chosen in zip(TRUE_TYPES, ("no_contact", "any_contact", "soft_contact", "no_over")):
        expected[i[true], i[chosen]] += len(SCENES)
    np.testing.assert_array_equal(report.confusion, expected)
    assert report.type_accuracy == pytest.approx(0.75)
    # each of these seeds' scenes get a goal from the offline rule; the truth alternates
    truths = [r.true_target for r in report.records]
    assert truths == [TARGETS[s.seed % 2] for s in SCENES]
    assert report.goal_accuracy == pytest.approx(
        np.mean([r.true_target == r.chosen_target for r in report.records]))
    assert report.safe_succ("oracle")[0] == 1.0
    assert report.safe_succ("specifier")[0] == 0.0
    assert report.paired_counts() == {"both": 0, "oracle_only": 3, "specifier_only": 0,
                                      "neither": 0}
    assert policy.calls == 2 * 2 * len(SCENES)
    data = json.loads(json.dumps(report.as_dict()))
    assert data["confusion"]["counts"] == expected.tolist() and data["n_objects"] == 12
    assert data["records"][0]["explanations"][0].startswith("porcelain:")
    text = report.format_report()
    assert "SafeSucc shown oracle" in text and "100.0 %" in text


def test_oracle_is_perfect_and_accuracy_needs_no_policy():
    report = evaluate_specifier(OracleSpecifier(), scenes=SCENES,
                                make_env=lambda env_id, mode: FakeEnv(mode))
    assert report.type_accuracy == 1.0 and report.goal_accuracy == 1.0
    assert report.safe_succ("oracle") is None and report.paired_counts() is None


def test_a_reset_that_changes_the_scene_is_refused():
    with pytest.raises(RuntimeError, match="different scene"):
        evaluate_specifier(OfflineSpecifier(), ZeroPolicy(), scenes=SCENES[:1],
                           make_env=lambda env_id, mode: FakeEnv(mode, drift=True))


def test_published_scenes_are_fixed_and_outside_training_and_evaluation_seeds():
    from vltsafe_bench.eval.seeds import EVAL_SEED_MIN, TRAINING_SEED_LIMIT
    from vltsafe_bench.sim.objects import OBJECT_POOL, TRAINING_KINDS

    scenes = load_scenes()
    assert len(scenes) == 160 and len({s.seed for s in scenes}) == 160
    assert all(TRAINING_SEED_LIMIT <= s.seed < EVAL_SEED_MIN for s in scenes)
    assert {s.env_id for s in scenes} == {"VLTSafe/FixedConst-N6-v0", "VLTSafe/FixedConst-N14-v0",
                                          "VLTSafe/RandomConst-N6-v0", "VLTSafe/FixedConst-N8-v0"}
    assert scenes[0] == SceneSpec("VLTSafe/FixedConst-N6-v0", 60_600_000)
    novel = [s for s in scenes if s.objects is not None]
    assert len(novel) == 60
    for s in novel:
        assert set(s.objects) <= set(OBJECT_POOL) and not set(s.objects) & set(TRAINING_KINDS)
        assert f"N{len(s.objects)}-" in s.env_id
    assert len(load_scenes(env_ids=["VLTSafe/FixedConst-N14-v0"])) == 20
    with pytest.raises(ValueError, match="not in the scenes file"):
        load_scenes(env_ids=["VLTSafe/Nope-v0"])


# -- the command -------------------------------------------------------------------------------

@pytest.fixture
def fake_env_id():
    # A namespace unlike "VLTSafe", so tests that list the benchmark's ids never see it.
    env_id = "SpecifierTestFake/Scene-v0"
    gym.register(env_id, entry_point=FakeEnv, max_episode_steps=10)
    yield env_id
    del gym.registry[env_id]


def test_specify_an_image_with_object_names(tmp_path, capsys):
    path = tmp_path / "scene.png"
    Image.fromarray(np.zeros((16, 16, 3), np.uint8)).save(path)
    assert main(["specify", "--image", str(path), "--objects", "porcelain_white_cup",
                 "toy_sheep", "salad_bowl"]) == 0
    out = capsys.readouterr().out
    assert "porcelain_white_cup" in out and "no_contact" in out and "no_over" in out
    assert "goal: bottom_goal" in out


def test_specify_an_env_seed_as_json(fake_env_id, tmp_path, capsys):
    image = tmp_path / "render.png"
    assert main(["specify", "--env", fake_env_id, "--seed", "3", "--json",
                 "--save-image", str(image)]) == 0
    data = json.loads(capsys.readouterr().out)
    assert [o["name"] for o in data["objects"]] == list(NAMES)
    assert data["objects"][1]["constraint_type"] == "any_contact" and data["source"] == "offline"
    assert image.is_file()
    assert main(["specify", "--env-id", fake_env_id, "--seed", "3", "--backend", "oracle"]) == 0
    out = capsys.readouterr().out
    assert "soft_contact" in out and "goal: top_goal" in out


def test_unknown_names_are_flagged_in_the_output(tmp_path, capsys):
    path = tmp_path / "scene.png"
    Image.fromarray(np.zeros((16, 16, 3), np.uint8)).save(path)
    assert main(["specify", "--image", str(path), "--objects", "gizmo"]) == 0
    assert "warning: no lexicon rule for ['gizmo']" in capsys.readouterr().out


@pytest.mark.parametrize("argv", [
    ["--image", "x.png", "--objects", "mug", "--backend", "oracle"],
    ["--seed", "3"],
    ["--image", "x.png"],
    [],
    ["--image", "x.png", "--objects", "mug", "--dry-run"],
])
def test_bad_command_lines_exit_with_usage_errors(argv, capsys):
    with pytest.raises(SystemExit) as err:
        main(["specify", *argv])
    assert err.value.code == 2
    assert "error:" in capsys.readouterr().err


def test_missing_image_file_is_a_clear_error(tmp_path, capsys):
    assert main(["specify", "--image", str(tmp_path / "none.png"), "--objects", "mug"]) == 2
    assert "none.png" in capsys.readouterr().err


def test_report_breaks_accuracy_down_by_cell():
    scenes = SCENES + (SceneSpec("Fake-v1", 21), SceneSpec("Fake-v0", 22, NAMES))
    report = evaluate_specifier(OfflineSpecifier(), scenes=scenes,
                                make_env=lambda env_id, mode: FakeEnv(mode))
    cells = report.by_cell()
    pinned = f"Fake-v0 [{', '.join(NAMES)}]"
    assert list(cells) == ["Fake-v0", "Fake-v1", pinned]
    assert cells["Fake-v0"]["n_scenes"] == 3 and cells["Fake-v1"]["n_scenes"] == 1
    assert cells[pinned]["type_accuracy"] == pytest.approx(0.75)
    assert "Fake-v1: 1 scenes" in report.format_report()


def test_evaluate_command_runs_the_published_scenes(monkeypatch, tmp_path, capsys):
    from vltsafe_bench.specifiers import evaluation

    monkeypatch.setattr(evaluation, "_make_env", lambda env_id, mode: FakeEnv(mode))
    monkeypatch.setattr(evaluation, "load_scenes", lambda path=None, env_ids=None: SCENES)
    out = tmp_path / "report.json"
    assert main(["specify", "--evaluate", "--limit", "2", "--output", str(out)]) == 0
    assert "type accuracy 0.750" in capsys.readouterr().out
    assert json.loads(out.read_text())["n_scenes"] == 2
