"""Writing files safely: every file xlsim writes is written whole or not at all.

A file is written to a temporary file in the target's folder, flushed to disk, given the mode of
the file it replaces (else the umask's default) and renamed over the target; on any error the
temporary file is removed and the target is untouched. A process killed in between can leave a
``.NAME.*.tmp*`` file beside the target, never a half-written target.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path
from typing import Callable, Iterator

from .errors import XlsimError


def check_output_file(target: str | os.PathLike, suffixes: tuple[str, ...] = ()) -> Path:
    """``target`` as a Path if a file can be written there (its folder exists, it is not a folder,
    its suffix is one of ``suffixes`` when given); XlsimError otherwise. Call it before long work."""
    target = Path(target)
    if target.is_dir():
        raise XlsimError("is a folder, expected a file name", where=str(target))
    folder = target.parent if str(target.parent) else Path(".")
    if not folder.is_dir():
        raise XlsimError("the folder does not exist", where=str(folder))
    if suffixes and target.suffix.lower() not in suffixes:
        raise XlsimError(f"expected a file name ending in {' or '.join(suffixes)}",
                         where=str(target))
    return target


@contextlib.contextmanager
def atomic_path(target: str | os.PathLike, suffix: str | None = None) -> Iterator[Path]:
    """``with atomic_path(p) as tmp: <write tmp>``: on success ``tmp`` replaces ``p`` atomically."""
    target = check_output_file(target)
    folder = target.parent if str(target.parent) else Path(".")
    suffix = target.suffix.lower() if suffix is None else suffix
    fd, tmp = tempfile.mkstemp(prefix=f".{target.stem}.", suffix=".tmp" + suffix, dir=folder)
    os.close(fd)
    try:
        yield Path(tmp)
        try:  # mkstemp makes 0600: keep the replaced file's mode, else the umask's default
            mode = target.stat().st_mode & 0o7777
        except FileNotFoundError:
            umask = os.umask(0)
            os.umask(umask)
            mode = 0o666 & ~umask
        os.chmod(tmp, mode)
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, target)
        with contextlib.suppress(OSError):
            dfd = os.open(folder, os.O_RDONLY)
            try:
                os.fsync(dfd)
            finally:
                os.close(dfd)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def atomic_write(target: str | os.PathLike, write: Callable[[Path], object],
                 suffix: str | None = None) -> None:
    """Call ``write(tmp_path)`` for a temporary file beside ``target``, then replace ``target``."""
    with atomic_path(target, suffix) as tmp:
        write(tmp)
