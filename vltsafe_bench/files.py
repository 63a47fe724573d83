"""Files and folders written as one unit: the package's one atomic writer.

A file is written under a temporary name in its own folder, flushed to disk, given the mode an
ordinary ``open()`` would give it, and renamed over the target with :func:`os.replace`. A reader
never sees half a file, and a failed write leaves the previous file in place (and no temporary
file behind). A folder (a checkpoint) is replaced by renames too (:func:`replace_folder`).

- :func:`write_atomic`: the content is written to a binary handle;
- :func:`write_file_atomic`: for writers that take a file name and choose the format by its
  suffix (matplotlib's ``savefig``, imageio);
- :func:`write_bytes_atomic`, :func:`write_text_atomic`, :func:`write_json_atomic`: the usual
  payloads;
- :func:`replace_folder`: a folder filled as a whole.

Standard library only, so every layer can use it.
"""
from __future__ import annotations

import json
import os
import shutil
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any, BinaryIO

__all__ = ["write_atomic", "write_file_atomic", "write_bytes_atomic", "write_text_atomic", "write_json_atomic",
           "replace_folder", "SWAP_SUFFIXES"]


def _current_umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


_UMASK = _current_umask()


def _write_via_temporary(path: str | os.PathLike, suffix: str, fill: Callable[[Path], object]) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=suffix, dir=path.parent)
    os.close(fd)
    try:
        fill(Path(tmp))
        with open(tmp, "rb") as handle:
            os.fsync(handle.fileno())
        # mkstemp creates 0600; give the file the mode an ordinary open() would.
        os.chmod(tmp, 0o666 & ~_UMASK)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    return path


def write_atomic(path: str | os.PathLike, write: Callable[[BinaryIO], object]) -> Path:
    """Create or replace ``path`` as one unit: ``write(handle)`` fills a temporary file (named
    ``.<name>.<random>.tmp``) in the same folder, which is flushed to disk and renamed over
    ``path``. On any error ``path`` is untouched and the temporary file is removed."""
    def fill(tmp: Path) -> None:
        with open(tmp, "wb") as handle:
            write(handle)

    return _write_via_temporary(path, ".tmp", fill)


def write_file_atomic(path: str | os.PathLike, write: Callable[[Path], object]) -> Path:
    """:func:`write_atomic` for writers that take a file name: ``write(tmp)`` writes the file
    ``tmp``, a temporary path in the same folder with the suffix of ``path`` (writers that choose
    the format by the suffix get the right one). The temporary file exists before ``write`` is
    called, so an unwritable folder fails before any work is done."""
    return _write_via_temporary(path, Path(path).suffix, write)


def write_bytes_atomic(path: str | os.PathLike, payload: bytes) -> Path:
    """Write ``payload`` to ``path`` atomically (:func:`write_atomic`)."""
    return write_atomic(path, lambda handle: handle.write(payload))


def write_text_atomic(path: str | os.PathLike, text: str) -> Path:
    """Write ``text`` (UTF-8, newlines as given) to ``path`` atomically (:func:`write_atomic`)."""
    return write_bytes_atomic(path, text.encode("utf-8"))


def write_json_atomic(path: str | os.PathLike, payload: Any) -> Path:
    """Write ``payload`` as indented, key-sorted JSON, atomically."""
    return write_text_atomic(path, json.dumps(payload, indent=2, sort_keys=True, allow_nan=True) + "\n")


SWAP_SUFFIXES = (".new", ".old")
"""Sibling folders of :func:`replace_folder`: the one being written and the one being replaced."""


def replace_folder(folder: str | os.PathLike, fill: Callable[[Path], None]) -> Path:
    """Create or replace ``folder`` as one unit: ``fill(path)`` writes the new content into
    ``<folder>.new``, which then takes the place of ``folder`` by renames; the previous content
    is kept as ``<folder>.old`` until the new one is in place, then removed. A kill at any
    moment leaves ``folder`` complete (old or new), or a complete ``.old``/``.new`` beside it."""
    folder = Path(folder)
    new, old = (folder.with_name(folder.name + suffix) for suffix in SWAP_SUFFIXES)
    if new.exists():
        shutil.rmtree(new)
    new.mkdir(parents=True)
    fill(new)
    if old.exists():
        shutil.rmtree(old)
    if folder.exists():
        os.replace(folder, old)
    os.replace(new, folder)
    shutil.rmtree(old, ignore_errors=True)
    return folder
