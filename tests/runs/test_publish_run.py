"""scripts/publish_run.py: cell lists and the learning times read from evaluations.json."""
import importlib.util
from pathlib import Path

import pytest

_spec = importlib.util.spec_from_file_location("publish_run", Path(__file__).parents[2] / "scripts" / "publish_run.py")
publish_run = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(publish_run)


def test_cells_are_parsed_per_domain():
    assert publish_run.parse_cells("RandomConst:6,8;FixedConst:6") == [
        ("RandomConst", 6), ("RandomConst", 8), ("FixedConst", 6)]
    with pytest.raises(ValueError, match="Domain:n"):
        publish_run.parse_cells("RandomConst")


def test_paper_cells_are_evaluated_once_more_under_the_paper_protocol():
    cells = publish_run.parse_cells("AllFragileConst:6,8")
    assert publish_run.evaluation_jobs(cells, publish_run.parse_cells("AllFragileConst:6")) == [
        ("AllFragileConst", 6, "benchmark"), ("AllFragileConst", 8, "benchmark"), ("AllFragileConst", 6, "paper")]
    assert publish_run.evaluation_jobs(cells, []) == [
        ("AllFragileConst", 6, "benchmark"), ("AllFragileConst", 8, "benchmark")]


def test_learning_times_take_the_first_check_at_the_level_and_the_earlier_best():
    history = [{"step": 0, "wall_seconds": 500.0, "rates": {"success": 0.1}},
               {"step": 15_000, "wall_seconds": 1000.0, "rates": {"success": 0.55}},
               {"step": 30_000, "wall_seconds": 1500.0, "rates": {"success": 0.55}}]
    assert publish_run.learning_times(history) == {"time_to_level": 1000.0, "time_to_best": 1000.0,
                                                   "best_safe_succ": 0.55, "best_step": 15_000}
    assert publish_run.learning_times(history[:1])["time_to_level"] is None


def test_an_unfinished_run_is_not_published(tmp_path):
    (tmp_path / "best.zip").write_bytes(b"x")
    with pytest.raises(ValueError, match="no train.json"):
        publish_run.publish(tmp_path, "vltsafe", tmp_path / "results")


def test_the_manifest_lists_every_checkpoint_and_waits_for_a_publication_beside_it(tmp_path):
    import fcntl
    import threading

    for name in ("a-run", "b-run"):
        (tmp_path / name).mkdir()
        (tmp_path / name / "best.zip").write_bytes(name.encode())
    manifest = tmp_path / publish_run.SHIPPED_MANIFEST
    with open(tmp_path / f".{publish_run.SHIPPED_MANIFEST}.lock", "w") as held:
        fcntl.flock(held, fcntl.LOCK_EX)  # another publication is writing the manifest
        writer = threading.Thread(target=publish_run.update_manifest, args=(tmp_path,))
        writer.start()
        writer.join(timeout=0.5)
        assert writer.is_alive() and not manifest.exists()
    writer.join(timeout=10)
    assert [line.split("  ")[1] for line in manifest.read_text().splitlines()] == ["a-run/best.zip", "b-run/best.zip"]


def _training_run(run_dir: Path, **overrides) -> dict:
    """A run folder as training leaves it before it finishes: config.json, a check, the dataset record."""
    import dataclasses
    import json

    from vltsafe_bench.training.presets import get_preset

    config = json.loads(json.dumps(dataclasses.asdict(get_preset("vltsafe", "cpu", **overrides))))
    (run_dir / "demonstrations").mkdir(parents=True)
    (run_dir / "config.json").write_text(json.dumps(config))
    (run_dir / "evaluations.json").write_text('[{"step": 0}]')
    (run_dir / "demonstrations" / "dataset.json").write_text('{"episodes": 3}')
    return config


def test_a_run_in_progress_is_recorded_under_its_preset_and_removed_when_published(tmp_path):
    import json

    run, results = tmp_path / "run", tmp_path / "results"
    config = _training_run(run, seed=1, domain="RandomConst")
    target = publish_run.record_in_progress(run, "vltsafe", results)
    assert target.name == f"vltsafe-RandomConst-N6-s1-cpu-{publish_run.recipe_fingerprint(config)}"
    assert sorted(p.name for p in target.iterdir()) == ["config.json", "demonstrations.json", "evaluations.json"]
    assert (target / "demonstrations.json").read_text() == '{"episodes": 3}'

    (run / "best.zip").write_bytes(b"policy")
    (run / "train.json").write_text(json.dumps({"preset": "cpu", "config": config}))
    with pytest.raises(ValueError, match="publish it instead"):
        publish_run.record_in_progress(run, "vltsafe", results)
    run_id, best = publish_run.publish(run, "vltsafe", results)
    assert run_id == target.name and best.read_bytes() == b"policy"
    assert not target.exists()


def test_a_run_of_no_preset_needs_its_preset_named(tmp_path):
    config = _training_run(tmp_path / "run", batch_size=7)
    with pytest.raises(ValueError, match="none of the vltsafe presets .*--preset"):
        publish_run.record_in_progress(tmp_path / "run", "vltsafe", tmp_path / "results")
    target = publish_run.record_in_progress(tmp_path / "run", "vltsafe", tmp_path / "results", preset="mine")
    assert target.name.endswith(f"-mine-{publish_run.recipe_fingerprint(config)}")
    with pytest.raises(FileNotFoundError, match="no config.json"):
        publish_run.record_in_progress(tmp_path, "vltsafe", tmp_path / "results")
