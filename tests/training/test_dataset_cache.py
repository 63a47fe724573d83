"""Datasets shared between runs through a cache folder: keys, copies, and runs that use them."""
import dataclasses
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from tests.training.test_demonstrations import (
    ENV_ID,
    TOY,
    dataset,  # noqa: F401  (the module's dataset fixture)
)
from vltsafe_bench.demonstrations import load_demonstrations
from vltsafe_bench.training import run, train
from vltsafe_bench.training.dataset_cache import (
    COPIED_FROM,
    DATASET_SOURCES,
    cache_entry,
    copy_from_cache,
    dataset_key,
    store_in_cache,
)

KEY_ARGS = dict(kind="openings", env_id=ENV_ID, demonstrator="planner", options=(("a", 1), ("b", 2.0)), count=10,
                fingerprint="f" * 64)


def test_the_key_names_everything_the_content_depends_on_and_not_the_options_order():
    key = dataset_key(**KEY_ARGS)
    assert dataset_key(**{**KEY_ARGS, "options": (("b", 2.0), ("a", 1))}) == key
    for changed in (dict(kind="demonstrations"), dict(env_id="VLTSafe/RandomConst-N6-v0"),
                    dict(demonstrator="scripted"), dict(options=(("a", 1), ("b", 2.5))), dict(count=11),
                    dict(fingerprint="0" * 64)):
        assert dataset_key(**{**KEY_ARGS, **changed}) != key, changed
    assert cache_entry("/cache", "openings", ENV_ID, key).name == f"openings-VLTSafe-RandomConst-N2-v0-{key[:16]}"


def test_the_fingerprinted_sources_cover_everything_a_planner_episode_imports():
    script = (
        "import sys, gymnasium as gym\n"
        "from vltsafe_bench.demonstrations import make_demonstrator, record_episode\n"
        f"record_episode(gym.make({ENV_ID!r}), make_demonstrator('planner'), 100000, max_steps=3)\n"
        "print('\\n'.join(m.__file__ for n, m in sys.modules.items() if n.split('.')[0] == 'vltsafe_bench'))\n")
    files = subprocess.run([sys.executable, "-c", script], check=True, capture_output=True, text=True).stdout.split()
    root = Path(run.__file__).resolve().parents[1]
    parts = {Path(f).resolve().relative_to(root).parts[0] for f in files}
    assert parts and parts <= set(DATASET_SOURCES), parts - set(DATASET_SOURCES)


def test_a_second_run_folder_copies_what_the_first_collected_with_its_collection_time(dataset, tmp_path):  # noqa: F811
    path, _ = dataset
    demos = load_demonstrations(path, ENV_ID)
    entry = tmp_path / "cache" / "entry"
    first, second = tmp_path / "a" / "demonstrations", tmp_path / "b" / "demonstrations"
    run.collected_dataset(first, ENV_ID, collect=lambda: demos, cached=entry)
    recorded = json.loads((entry / "dataset.json").read_text())
    assert COPIED_FROM not in recorded and run.COLLECTION_SECONDS in recorded

    def never():
        raise AssertionError("collected although the cache holds the dataset")

    copied = run.collected_dataset(second, ENV_ID, collect=never, cached=entry)
    assert copied.meta["episodes_sha256"] == demos.meta["episodes_sha256"]
    assert copied.meta[COPIED_FROM] == str(entry)
    assert copied.meta[run.COLLECTION_SECONDS] == recorded[run.COLLECTION_SECONDS]
    assert (second / "episodes.npz").stat().st_ino == (entry / "episodes.npz").stat().st_ino  # linked, not copied
    assert sorted(p.name for p in entry.parent.iterdir()) == ["entry"]  # no staging folder left behind
    umask = os.umask(0)
    os.umask(umask)
    assert entry.stat().st_mode & 0o777 == 0o777 & ~umask  # the usual folder mode: other users can read it


def test_an_entry_is_never_replaced_and_a_missing_one_copies_nothing(dataset, tmp_path):  # noqa: F811
    path, _ = dataset
    entry = tmp_path / "cache" / "entry"
    store_in_cache(path, entry)
    before = (entry / "dataset.json").read_text()
    store_in_cache(Path(path), entry)  # as a run beside this one would
    assert (entry / "dataset.json").read_text() == before
    assert not copy_from_cache(tmp_path / "cache" / "missing", tmp_path / "target")
    assert not (tmp_path / "target").exists()


def test_runs_sharing_a_cache_collect_their_openings_once_and_record_the_copy(dataset, tmp_path,  # noqa: F811
                                                                               monkeypatch):
    path, _ = dataset
    config = dataclasses.replace(
        TOY, env_id=ENV_ID, demonstrations=str(path), demo_method="scripted", demo_share=0.25,
        bc_pretrain_steps=5, pretrain_batch_size=16, total_steps=100, eval_every=0, checkpoint_every=0,
        opening_states=3)
    from vltsafe_bench import demonstrations

    calls = []
    real_openings = demonstrations.collect_openings
    monkeypatch.setattr(demonstrations, "collect_openings", lambda *a, **k: calls.append(1) or real_openings(*a, **k))
    cache = tmp_path / "cache"
    train(config, tmp_path / "first", progress_bar=False, dataset_cache=cache)
    (entry,) = cache.iterdir()
    meta_file = entry / "dataset.json"
    meta_file.write_text(json.dumps({**json.loads(meta_file.read_text()), run.COLLECTION_SECONDS: 1e6}))
    train(dataclasses.replace(config, seed=1), tmp_path / "second", progress_bar=False, dataset_cache=cache)
    assert len(calls) == 1
    first, second = (json.loads((tmp_path / name / "train.json").read_text()) for name in ("first", "second"))
    assert first["demonstrations"]["openings"][COPIED_FROM] is None
    assert second["demonstrations"]["openings"][COPIED_FROM] == str(entry)
    assert second["demonstrations"]["openings"]["sha256"] == first["demonstrations"]["openings"]["sha256"]
    assert second["wall_seconds"] >= 1e6 > first["wall_seconds"]  # the copy counts the entry's collection time


def test_a_cache_path_that_is_a_file_is_refused_before_anything_is_written(tmp_path):
    not_a_folder = tmp_path / "cache"
    not_a_folder.write_text("")
    with pytest.raises(NotADirectoryError, match=str(not_a_folder)):
        train(TOY, tmp_path / "run", progress_bar=False, dataset_cache=not_a_folder)
    assert not (tmp_path / "run").exists()
