"""`vltsafe-bench train`: presets, errors, checkpoints and --resume (on the fast toy env)."""
import dataclasses
import json
from pathlib import Path

import gymnasium as gym
import pytest
from stable_baselines3.common.callbacks import BaseCallback

from vltsafe_bench.training import METHODS, CosineSchedule, TrainConfig, get_preset, load_presets, train
from vltsafe_bench.training.callbacks import actor_snapshot
from vltsafe_bench.training.cli import main
from vltsafe_bench.training.run import make_model

TOY_ID = "VLTSafeTest/Point-v0"
if TOY_ID not in gym.registry:
    gym.register(TOY_ID, entry_point="tests.toy_reach_avoid:PointReachAvoidEnv", max_episode_steps=20)

TOY = TrainConfig(policy="MlpPolicy", env_id=TOY_ID, total_steps=400, batch_size=16, start_steps=50,
                  update_after=50, update_every=50, updates_per_round=5, buffer_size=1000, eval_every=100,
                  eval_episodes=2, checkpoint_every=100, mlp_hidden=(16, 16), device="cpu", n_threads=1)


def test_every_method_has_the_named_presets_and_the_paper_recipe():
    for method in METHODS:
        presets = load_presets(method)
        assert {"paper", "cpu", "smoke"} <= set(presets)
        paper = presets["paper"]
        assert (paper.batch_size, paper.learning_rate, paper.weight_decay, paper.adam_eps) == (200, 1e-4, 0.01, 1e-8)
        assert (paper.max_grad_norm, paper.polyak, paper.action_noise, paper.gamma) == (5.0, 0.995, 0.1, 0.99)
        assert (paper.total_steps, paper.start_steps, paper.update_after) == (3_000_000, 10_000, 1_000)
        assert (paper.update_every, paper.updates_per_round, paper.buffer_size) == (50, 50, 1_000_000)
        assert (paper.margin_scale, paper.q_loss_scale, paper.device) == (1000.0, 1000.0, "auto")
        assert presets["cpu"].device == "auto"  # CPU presets run unchanged on a GPU
    assert load_presets("vltsafe")["paper"].transformer.attention == "knn"
    assert load_presets("nomask")["paper"].transformer.attention == "full"
    assert load_presets("mlp")["paper"].policy == "MlpPolicy"


def test_configs_are_frozen_and_checked():
    with pytest.raises(dataclasses.FrozenInstanceError):
        TOY.batch_size = 3
    with pytest.raises(ValueError, match="attention"):
        TrainConfig(policy="NoMaskPolicy")  # default transformer is the masked one
    with pytest.raises(ValueError, match="unknown policy 'Foo'.*VLTSafePolicy"):
        TrainConfig(policy="Foo")
    with pytest.raises(ValueError, match="polyak"):
        TrainConfig(polyak=1.5)


def test_unknown_method_or_preset_names_the_valid_choices(capsys):
    with pytest.raises(ValueError, match=r"unknown method 'sac'.*'mlp', 'nomask', 'vltsafe'"):
        load_presets("sac")
    with pytest.raises(ValueError, match=r"unknown preset 'fast' for method 'mlp'.*'cpu'.*'paper'.*'smoke'"):
        get_preset("mlp", "fast")
    assert main(["--method", "mlp", "--preset", "fast", "--out", "unused"]) == 2
    assert "unknown preset 'fast'" in capsys.readouterr().err


def test_cosine_schedule_ends():
    schedule = CosineSchedule(1e-4, 1e-5)
    assert schedule(1.0) == pytest.approx(1e-4)
    assert schedule(0.0) == pytest.approx(1e-5)
    assert schedule(0.5) == pytest.approx(5.5e-5)


class Interrupt(BaseCallback):
    def __init__(self, at: int):
        super().__init__()
        self.at = at

    def _on_step(self) -> bool:
        if self.num_timesteps >= self.at:
            raise KeyboardInterrupt
        return True


class ThreadsAtStart(BaseCallback):
    """Records torch's thread count where the demonstration pre-training runs."""

    def _on_training_start(self) -> None:
        import torch

        self.threads = torch.get_num_threads()

    def _on_step(self) -> bool:
        return True


def _state(path):
    return json.loads((path / "checkpoint" / "state.json").read_text())


def test_resume_continues_from_the_last_checkpoint_with_nothing_lost(tmp_path):
    straight = tmp_path / "straight"
    train(TOY, straight, progress_bar=False)
    reference = json.loads((straight / "train.json").read_text())

    broken = tmp_path / "broken"
    with pytest.raises(KeyboardInterrupt):
        train(TOY, broken, progress_bar=False, extra_callbacks=[Interrupt(at=260)])
    state = _state(broken)
    assert state["num_timesteps"] == 200 and state["buffer_transitions"] == 200  # steps 201-260 are redone
    assert not (broken / "model.zip").exists()
    with pytest.raises(FileExistsError, match="--resume"):
        train(TOY, broken, progress_bar=False)

    path = train(TOY, broken, resume=True, progress_bar=False)
    record = json.loads((broken / "train.json").read_text())
    assert record["resumed_from"] == 200
    assert record["num_timesteps"] == reference["num_timesteps"] == 400
    assert record["n_updates"] == reference["n_updates"]  # no gradient step lost or repeated
    assert _state(broken)["buffer_transitions"] == 400  # every collected transition kept
    steps = [e["step"] for e in json.loads((broken / "evaluations.json").read_text())]
    assert steps == [100, 200, 300, 400]
    assert (broken / "best.zip").is_file() and path == broken / "model.zip"
    # a finished run is returned as it is
    mtime = path.stat().st_mtime_ns
    assert train(TOY, broken, resume=True, progress_bar=False) == path
    assert path.stat().st_mtime_ns == mtime


def test_training_uses_the_configured_threads_from_its_start_pre_training_included(tmp_path):
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        recorder = ThreadsAtStart()
        train(TOY, tmp_path / "run", progress_bar=False, extra_callbacks=[recorder])
    finally:
        torch.set_num_threads(before)
    assert recorder.threads == TOY.n_threads == 1


def test_stop_at_ends_a_run_early_records_it_and_resumes_to_the_planned_total(tmp_path):
    from vltsafe_bench.eval.policies import training_info

    run = tmp_path / "run"
    path = train(TOY, run, progress_bar=False, stop_at=200, method="mlp", preset_name="toy")
    record = json.loads((run / "train.json").read_text())
    assert (record["num_timesteps"], record["planned_steps"], record["stopped_at"]) == (200, 400, 200)
    from vltsafe_bench.eval.records import cpu_model

    assert record["cpu"] == cpu_model()  # runs are comparable number for number on one CPU model only
    from vltsafe_bench.eval.policies import recipe_fingerprint

    label = f"toy-{recipe_fingerprint(record['config'])}@200-of-400"
    assert training_info(path)["preset"] == label  # never mistaken for the full preset
    # the learning rate followed the 400-step schedule, not a 200-step one
    halfway = CosineSchedule(TOY.learning_rate, TOY.min_learning_rate)(0.5)  # the end would be min_learning_rate
    assert record["final_learning_rate"] == pytest.approx(halfway, rel=0.05)
    assert train(TOY, run, resume=True, progress_bar=False, stop_at=200) == path  # already there
    train(TOY, run, resume=True, progress_bar=False)
    record = json.loads((run / "train.json").read_text())
    assert (record["num_timesteps"], record["stopped_at"], record["resumed_from"]) == (400, None, 200)
    with pytest.raises(ValueError, match="stop_at must lie in 1..total_steps \\(400\\), got 500"):
        train(TOY, tmp_path / "other", progress_bar=False, stop_at=500)


def test_resume_refuses_a_changed_config(tmp_path):
    with pytest.raises(KeyboardInterrupt):
        train(TOY, tmp_path, progress_bar=False, extra_callbacks=[Interrupt(at=150)])
    changed = dataclasses.replace(TOY, learning_rate=5e-4)
    with pytest.raises(ValueError, match="another config \\(learning_rate: run 0.0001, now 0.0005\\)"):
        train(changed, tmp_path, resume=True, progress_bar=False)


def test_a_run_recorded_before_an_option_existed_resumes_unless_the_option_is_switched_on(tmp_path):
    from vltsafe_bench.training.checkpoints import CONFIG_FILE

    with pytest.raises(KeyboardInterrupt):
        train(TOY, tmp_path, progress_bar=False, extra_callbacks=[Interrupt(at=150)])
    recorded = json.loads((tmp_path / CONFIG_FILE).read_text())
    del recorded["mode_choice_weight"], recorded["transformer"]["box_relative"]  # as written before they existed
    (tmp_path / CONFIG_FILE).write_text(json.dumps(recorded))
    with pytest.raises(ValueError, match="another config \\(mode_choice_weight: run 0.1, now 1.0\\)"):
        train(dataclasses.replace(TOY, mode_choice_weight=1.0), tmp_path, resume=True, progress_bar=False)
    train(TOY, tmp_path, resume=True, progress_bar=False)
    assert json.loads((tmp_path / "train.json").read_text())["num_timesteps"] == TOY.total_steps


def test_periodic_check_rolls_the_same_episodes_as_the_evaluation_loop(tmp_path):
    from tests.toy_reach_avoid import PointReachAvoidEnv
    from vltsafe_bench.eval.periodic import PeriodicChecker
    from vltsafe_bench.eval.rollout import run_episode

    model = make_model(TOY, PointReachAvoidEnv())
    checker = PeriodicChecker(TOY_ID, episodes=20, seed_base=900_000, workers=2)
    try:
        result = checker.check(actor_snapshot(model))
    finally:
        checker.close()
    env = gym.make(TOY_ID)
    records = [run_episode(env, model, 900_000 + i) for i in range(20)]
    expected = {o: sum(r.outcome == o for r in records) for o in result["counts"]}
    assert result["counts"] == expected
    assert result["episodes"] == 20
    assert result["mean_length"] == pytest.approx(sum(r.length for r in records) / 20)
    assert sum(result["rates"].values()) == pytest.approx(1.0)
    low, high = result["intervals"]["success"]
    assert low <= result["rates"]["success"] <= high
    assert set(result["rates"]) == {"success", "stack_fail", "object_fail", "out_of_bounds", "sim_unstable", "timeout"}


def test_progress_line_for_runs_without_a_terminal():
    from vltsafe_bench.training.callbacks import progress_line

    line = progress_line(25_000, 250_000, 600.0, 24_000)
    assert line == "train: 25,000/250,000 steps (10%), 40.0 steps/s, 1h34m left"
    assert progress_line(0, 100, 0.0, 0) == "train: 0/100 steps (0%), 0.0 steps/s, time left unknown"


def test_an_interrupted_checkpoint_swap_still_resumes_from_a_complete_checkpoint(tmp_path):
    import shutil

    from vltsafe_bench.training.checkpoints import complete_checkpoint

    with pytest.raises(KeyboardInterrupt):
        train(TOY, tmp_path, progress_bar=False, extra_callbacks=[Interrupt(at=250)])
    checkpoint = tmp_path / "checkpoint"
    saved = _state(tmp_path)["num_timesteps"]
    # killed after the old checkpoint was moved aside and before the new one took its place
    shutil.copytree(checkpoint, tmp_path / "checkpoint.new")
    previous = checkpoint.rename(tmp_path / "checkpoint.old")
    assert complete_checkpoint(checkpoint) == tmp_path / "checkpoint.new"
    # killed while the new checkpoint was being written: it has no state.json yet
    (tmp_path / "checkpoint.new" / "state.json").unlink()
    assert complete_checkpoint(checkpoint) == previous
    train(TOY, tmp_path, resume=True, progress_bar=False)
    assert _state(tmp_path)["num_timesteps"] == TOY.total_steps > saved
    assert not (tmp_path / "checkpoint.new").exists() and not (tmp_path / "checkpoint.old").exists()


def test_a_recipe_fingerprint_changes_with_the_recipe_not_with_the_seed_or_cell():
    from vltsafe_bench.eval.policies import recipe_fingerprint

    base = dataclasses.asdict(TOY)
    same = dataclasses.asdict(dataclasses.replace(TOY, seed=7, domain="AllFragileConst", n_objects=10))
    other = dataclasses.asdict(dataclasses.replace(TOY, learning_rate=5e-4))
    assert recipe_fingerprint(base) == recipe_fingerprint(same) != recipe_fingerprint(other)
    assert len(recipe_fingerprint(base)) == 6



@pytest.mark.parametrize("option, switched_on_value", [("box_relative", True), ("readout", "stack")])
def test_a_new_option_at_its_neutral_value_keeps_the_fingerprint_of_a_config_written_before_it(
        option, switched_on_value):
    from vltsafe_bench.eval.policies import recipe_fingerprint
    from vltsafe_bench.policies.transformer import TransformerConfig

    now = dataclasses.asdict(TOY)
    before = {**now, "transformer": {k: v for k, v in now["transformer"].items() if k != option}}
    switched_on = dataclasses.asdict(dataclasses.replace(
        TOY, transformer=TransformerConfig(**{option: switched_on_value})))
    assert recipe_fingerprint(now) == recipe_fingerprint(before) != recipe_fingerprint(switched_on)


@pytest.mark.parametrize("option, switched_on_value", [("dagger_retry_share", 0.5), ("mode_choice_weight", 1.0)])
def test_a_new_top_level_option_at_its_neutral_value_keeps_the_fingerprint_and_the_config_intact(
        option, switched_on_value):
    from vltsafe_bench.eval.policies import recipe_fingerprint

    now = dataclasses.asdict(TOY)
    before = {k: v for k, v in now.items() if k != option}
    switched_on = dataclasses.asdict(dataclasses.replace(TOY, **{option: switched_on_value}))
    assert recipe_fingerprint(now) == recipe_fingerprint(before) != recipe_fingerprint(switched_on)
    assert option in now and "box_relative" in now["transformer"]  # read, never edited


def test_averaging_no_rounds_keeps_the_fingerprint_of_recipes_written_before_the_option():
    from vltsafe_bench.eval.policies import recipe_fingerprint

    rounds = dataclasses.replace(TOY, demo_episodes=3, dagger_rounds=3)
    now = dataclasses.asdict(rounds)
    before = {k: v for k, v in now.items() if k != "dagger_average_rounds"}
    averaged = dataclasses.asdict(dataclasses.replace(rounds, dagger_average_rounds=2))
    assert recipe_fingerprint(now) == recipe_fingerprint(before) != recipe_fingerprint(averaged)


def test_the_mode_choice_weight_defaults_to_the_loss_constant_and_reaches_the_model():
    from tests.toy_reach_avoid import PointReachAvoidEnv
    from vltsafe_bench.algos.demo_losses import MODE_CHOICE_WEIGHT
    from vltsafe_bench.eval.policies import NEUTRAL_OPTIONS

    assert TrainConfig().mode_choice_weight == MODE_CHOICE_WEIGHT == NEUTRAL_OPTIONS[("mode_choice_weight",)]
    assert make_model(dataclasses.replace(TOY, mode_choice_weight=1.0), PointReachAvoidEnv()).mode_choice_weight == 1.0
    with pytest.raises(ValueError, match="mode_choice_weight must be >= 0, got -1.0"):
        dataclasses.replace(TOY, mode_choice_weight=-1.0)


def test_an_unknown_domain_is_refused_before_the_run_folder_is_written(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["--method", "mlp", "--preset", "smoke", "--domain", "Foo", "--out", str(out)]) == 2
    assert "unknown domain 'Foo'" in capsys.readouterr().err and not out.exists()


def test_a_truncated_replay_buffer_is_a_clear_error(tmp_path):
    with pytest.raises(KeyboardInterrupt):
        train(TOY, tmp_path, progress_bar=False, extra_callbacks=[Interrupt(at=150)])
    buffer = tmp_path / "checkpoint" / "replay_buffer.pkl"
    buffer.write_bytes(buffer.read_bytes()[:100])
    with pytest.raises(RuntimeError, match="replay buffer of checkpoint .* cannot be read.*damaged"):
        train(TOY, tmp_path, resume=True, progress_bar=False)


def test_the_train_module_still_exports_the_training_names():
    import importlib

    from vltsafe_bench import train as compat

    homes = [importlib.import_module(f"vltsafe_bench.training.{m}")
             for m in ("config", "presets", "checkpoints", "callbacks", "run", "cli")]
    for name in compat.__all__:
        assert any(getattr(home, name, None) is getattr(compat, name) for home in homes), name


@pytest.mark.parametrize("method", METHODS)
def test_a_baseline_file_runs_the_package_presets(method, monkeypatch, capsys):
    import runpy
    import sys
    from pathlib import Path

    path = str(Path(__file__).resolve().parents[2] / "baselines" / f"{method}.py")
    assert runpy.run_path(path)["PRESETS"] == load_presets(method)  # not as __main__: only its imports
    monkeypatch.setattr(sys, "argv", [path, "--list"])
    with pytest.raises(SystemExit) as stopped:
        runpy.run_path(path, run_name="__main__")
    assert stopped.value.code == 0
    listed = capsys.readouterr().out
    assert all(f"{name}: {config}" in listed for name, config in load_presets(method).items())


@pytest.mark.parametrize("with_best", [True, False])
def test_a_sweep_evaluates_the_runs_best_checkpoint(tmp_path, monkeypatch, with_best):
    """train_run (the sweep's trainer) hands over best.zip, the checkpoint rule of the benchmark,
    and the final model.zip only for a run that made no periodic check."""
    from vltsafe_bench.training import run as training_run

    def fake_train(config, out_dir, **_kwargs):
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        (out / "model.zip").write_bytes(b"final")
        if with_best:
            (out / "best.zip").write_bytes(b"best")
        return out / "model.zip"

    monkeypatch.setattr(training_run, "train", fake_train)
    path, config = training_run.train_run("vltsafe", "AllFragileConst", 6, 0, "smoke", str(tmp_path / "run"))
    assert Path(path).name == ("best.zip" if with_best else "model.zip")
    assert config["method"] == "vltsafe" and config["preset"] == "smoke" and config["domain"] == "AllFragileConst"


def test_the_runs_of_a_sweep_share_one_dataset_cache_beside_their_run_folders(tmp_path, monkeypatch):
    from vltsafe_bench.runs import execution
    from vltsafe_bench.runs.sweep_file import TrainRequest
    from vltsafe_bench.training import run as training_run

    seen = []

    def fake_train(config, out_dir, **kwargs):
        seen.append(kwargs["dataset_cache"])
        (Path(out_dir) / "model.zip").parent.mkdir(parents=True, exist_ok=True)
        (Path(out_dir) / "model.zip").write_bytes(b"final")
        return Path(out_dir) / "model.zip"

    monkeypatch.setattr(training_run, "train", fake_train)
    for seed in (0, 1):
        request = TrainRequest(method="vltsafe", domain="AllFragileConst", n_objects=6, seed=seed, preset="smoke",
                               out_dir=str(tmp_path / "checkpoints" / f"run-s{seed}"), resume=True)
        execution.default_train(request)
    assert seen == [str(tmp_path / "checkpoints" / execution.DATASET_CACHE_DIR)] * 2
