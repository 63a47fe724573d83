"""Checkpoints are pickles: shipped ones are verified against SHA256SUMS, others get a warning."""
import hashlib

import pytest

from vltsafe_bench.eval.policies import SHIPPED_MANIFEST, check_trusted, shipped_sha256


def _shipped(tmp_path, content=b"policy"):
    path = tmp_path / "checkpoints" / "run-a" / "best.zip"
    path.parent.mkdir(parents=True)
    path.write_bytes(content)
    digest = hashlib.sha256(content).hexdigest()
    (tmp_path / "checkpoints" / SHIPPED_MANIFEST).write_text(f"{digest}  run-a/best.zip\n")
    return path, digest


def test_a_shipped_checkpoint_is_verified_before_loading(tmp_path, capsys):
    path, digest = _shipped(tmp_path)
    assert shipped_sha256(path) == digest
    check_trusted(path)
    assert capsys.readouterr().err == ""
    path.write_bytes(b"a crafted file")
    with pytest.raises(ValueError, match="does not match its sha256 in SHA256SUMS"):
        check_trusted(path)


def test_any_other_checkpoint_is_loaded_with_one_warning(tmp_path, capsys):
    other = tmp_path / "mine.zip"
    other.write_bytes(b"x")
    assert shipped_sha256(other) is None
    check_trusted(other)
    check_trusted(other)
    assert capsys.readouterr().err.count("can run any code") == 1


def test_the_committed_checkpoints_match_their_manifest():
    from pathlib import Path

    root = Path(__file__).parents[2] / "results" / "checkpoints"
    listed = (root / SHIPPED_MANIFEST).read_text().splitlines()
    assert len(listed) == len(list(root.glob("*/best.zip"))) > 0
    for line in listed:
        digest, name = line.split("  ")
        assert hashlib.sha256((root / name).read_bytes()).hexdigest() == digest, name
