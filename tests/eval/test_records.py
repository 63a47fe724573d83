"""Episode records round-trip through CSV; writes are atomic."""
import dataclasses
import os
import platform

import pytest

from vltsafe_bench.eval import records as rec
from vltsafe_bench.eval.records import EPISODE_FIELDS, EpisodeRecord, read_episodes_csv, write_episodes_csv


def make_record(**changes):
    base = dict(seed=120600000, outcome="object_fail", length=17, violation_step=17, violation_cause="blue_mug",
                min_g_x=-0.0123456789012345, final_l_x=-0.25, episode_return=-3.5, cost=1.0, target="top_goal",
                constraint_types="no_contact;soft_contact", object_names="blue_mug;toy_sheep",
                env_id="VLTSafe/RandomConst-N2-v0", env_version="v0", package_version="0.1.0",
                mujoco_version="3.3.7", torch_version="2.13.0", gymnasium_version="1.4.0")
    base.update(changes)
    return EpisodeRecord(**base)


def test_csv_round_trip_is_exact(tmp_path):
    records = [make_record(), make_record(seed=120600001, outcome="timeout", violation_step=None,
                                          violation_cause="", min_g_x=float("inf"))]
    path = write_episodes_csv(tmp_path / "episodes.csv", records)
    assert read_episodes_csv(path) == records
    header = path.read_text().splitlines()[0].split(",")
    assert tuple(header) == EPISODE_FIELDS
    for column in ("seed", "outcome", "violation_step", "violation_cause", "min_g_x", "final_l_x", "length",
                   "package_version", "mujoco_version", "torch_version"):
        assert column in header


def test_reading_rejects_unknown_outcomes(tmp_path):
    path = write_episodes_csv(tmp_path / "episodes.csv", [make_record(outcome="exploded")])
    with pytest.raises(ValueError, match="outcome 'exploded'"):
        read_episodes_csv(path)


def test_failed_write_keeps_the_previous_file(tmp_path, monkeypatch):
    target = tmp_path / "episodes.csv"
    write_episodes_csv(target, [make_record()])
    good = target.read_text()

    def broken_replace(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(rec.os, "replace", broken_replace)
    with pytest.raises(OSError, match="disk full"):
        write_episodes_csv(target, [make_record(seed=1)])
    assert target.read_text() == good
    assert [p.name for p in tmp_path.iterdir()] == ["episodes.csv"]  # no temp file left behind


def test_written_files_get_ordinary_permissions(tmp_path):
    path = rec.write_text_atomic(tmp_path / "x.txt", "hi")
    mask = os.umask(0)
    os.umask(mask)
    assert path.stat().st_mode & 0o777 == 0o666 & ~mask


def test_cpu_model_reads_the_model_name_of_cpuinfo():
    cpuinfo = "processor\t: 0\nvendor_id\t: AuthenticAMD\nmodel name\t: AMD EPYC 7B13\nflags\t: fpu\n"
    assert rec.cpu_model(cpuinfo) == "AMD EPYC 7B13"
    assert rec.cpu_model("processor\t: 0\n") == (platform.processor() or "unknown")  # no model name there


def test_software_versions_names_the_libraries():
    versions = rec.software_versions()
    assert {"package", "mujoco", "torch", "gymnasium"} <= set(versions)
    assert dataclasses.is_dataclass(make_record())


def test_run_records_are_read_only_mappings_with_typed_parts(tmp_path):
    data = {"schema": 1, "kind": "evaluation", "policy": {"method": "scripted"}, "env": {"id": "X"},
            "seeds": {"list": [3, 1]}}
    record = rec.RunRecord(data)
    data["policy"]["method"] = "edited"  # the record holds its own copy
    assert record["policy"]["method"] == "scripted" and record.policy == {"method": "scripted"}
    assert record.seeds == [3, 1] and record.protocol == "benchmark" and record.run_id is None
    with pytest.raises(TypeError):
        record["run_id"] = "x"  # type: ignore[index]
    named = record.with_run_id("r1")
    assert named.run_id == "r1" and record.run_id is None and named == {**record.as_dict(), "run_id": "r1"}
    path = rec.write_json_atomic(tmp_path / "run.json", named.as_dict())
    assert rec.read_run_record(path) == named
    path.write_text("[1, 2]")
    with pytest.raises(ValueError, match="must be a JSON object, got list"):
        rec.read_run_record(path)
