"""The files of a run folder: where they may go and how they are written.

Every file is written to a temporary name beside its target and renamed onto it, so a reader
(another process, a resumed sweep, a crash) sees the old file or the whole new one, never a
part. An output folder is checked before anything is solved: not under a file, not on a
read-only or pseudo file system (/proc, /sys, /dev), writable.
"""

from __future__ import annotations

import contextlib
import json
import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from climbopt.errors import SpecError

PSEUDO = ("/proc", "/sys", "/dev")


def check_writable(out: Path, field: str = "--out") -> Path:
    """Raise a SpecError naming ``field`` unless ``out`` (a folder, existing or not) could be
    created and written; nothing is created."""
    out = Path(out)
    full = Path(os.path.abspath(out))
    for root in PSEUDO:
        if full == Path(root) or Path(root) in full.parents:
            raise SpecError(field, f"{str(out)!r} is on the pseudo file system {root}")
    probe = full
    while not probe.exists():
        if probe.is_symlink():  # a dangling link: nothing can be created through it
            raise SpecError(field, f"{str(probe)!r} is a dangling symbolic link")
        probe = probe.parent
    if not probe.is_dir():
        what = "exists and is not a folder" if probe == full else \
            f"is under {str(probe)!r}, which is a file"
        raise SpecError(field, f"{str(out)!r} {what}")
    try:
        readonly = bool(os.statvfs(probe).f_flag & os.ST_RDONLY)
    except OSError:
        readonly = False
    if readonly:
        raise SpecError(field, f"{str(out)!r} is on a read-only file system")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise SpecError(field, f"{str(out)!r}: no permission to write in {str(probe)!r}")
    return out


def confined(root: Path, *parts: str) -> Path:
    """``root / parts`` if it stays under ``root``; a ValueError otherwise."""
    root_abs = Path(os.path.abspath(root))
    p = Path(os.path.abspath(root_abs.joinpath(*parts)))
    if p != root_abs and root_abs not in p.parents:
        raise ValueError(f"{p} is outside {root_abs}")
    return p


@contextlib.contextmanager
def atomic(path: Path) -> Iterator[Path]:
    """A temporary path beside ``path`` (same suffix) to write; renamed onto ``path`` when the
    block ends without an exception, removed otherwise."""
    path = Path(path)
    tmp = path.with_name(f".{path.stem}.tmp{os.getpid()}{path.suffix}")
    try:
        yield tmp
        with contextlib.suppress(OSError):
            fd = os.open(tmp, os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)
        if tmp.exists():  # a writer may decide to write nothing
            os.replace(tmp, path)
    finally:
        with contextlib.suppress(OSError):
            tmp.unlink()


def write_text(path: Path, text: str) -> Path:
    with atomic(path) as tmp:
        with open(tmp, "w") as f:
            f.write(text)
            f.flush()
    return Path(path)


def write_json(path: Path, data: Any) -> Path:
    return write_text(path, json.dumps(data, indent=2))
