"""The one atomic writer: whole files or none, ordinary modes, no temporary file left behind."""
import os

import pytest

from vltsafe_bench import files
from vltsafe_bench.eval import records


def _ordinary_mode() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


def test_a_writer_that_takes_a_file_name_gets_the_target_suffix_in_the_same_folder(tmp_path):
    seen = []

    def write(tmp):
        seen.append(tmp)
        tmp.write_text("picture")

    path = files.write_file_atomic(tmp_path / "sub" / "fig.png", write)
    assert path.read_text() == "picture" and path.stat().st_mode & 0o777 == _ordinary_mode()
    assert seen[0].parent == path.parent and seen[0].suffix == ".png" and seen[0] != path
    assert sorted(p.name for p in path.parent.iterdir()) == ["fig.png"]


def _half_a_file(tmp):
    tmp.write_text("ne")
    raise RuntimeError("killed")


def _half_a_handle(handle):
    handle.write(b"ne")
    raise RuntimeError("killed")


def test_a_failed_write_keeps_the_previous_file_and_leaves_no_temporary_file(tmp_path):
    target = files.write_text_atomic(tmp_path / "a.json", "old")
    for write, fill in ((files.write_file_atomic, _half_a_file), (files.write_atomic, _half_a_handle)):
        with pytest.raises(RuntimeError, match="killed"):
            write(target, fill)
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["a.json"]


def test_records_re_exports_the_writers():
    for name in ("write_atomic", "write_file_atomic", "write_bytes_atomic", "write_text_atomic", "write_json_atomic",
                 "replace_folder", "SWAP_SUFFIXES"):
        assert getattr(records, name) is getattr(files, name)
