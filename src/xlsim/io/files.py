"""Writing files safely: every file xlsim writes is written whole or not at all, and never over an
edit it has not seen.

A file is written to a temporary file in the target's folder, flushed to disk, given the mode of
the file it replaces (else the umask's default) and renamed over the target; on any error the
temporary file is removed and the target is untouched. A process killed in between can leave a
``.NAME.*.tmp*`` file beside the target, never a half-written target.

The rules (docs/reliability.md):

- a symbolic link is followed: its target is replaced, the link stays a link;
- a file with several hard links, or a read-only file (no write bit in its mode; checked on the
  mode bits, so root is refused too), is not replaced;
- a file read earlier (:func:`snapshot`: size, mtime and SHA-256 at read time) is replaced only if
  it still is what was read: checked just before the rename, and again on the file the rename
  took out, which is put back if it was not the one read (an atomic exchange of the two names,
  Linux ``renameat2``): a save from another program in the meantime is never overwritten;
- an operating-system error (disk full, read-only file system, permission denied, busy, quota ...)
  is one line naming the file and the cause (:class:`FileWriteError`, exit status 2), the file
  intact and no temporary file left.
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import os
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterator

from ..core.errors import XlsimError


class FileWriteError(XlsimError):
    """A file cannot be (or must not be) replaced: changed since read, read-only, hard-linked, an
    operating-system error. The file is left as it was."""


ERRNO_CAUSES = {
    errno.ENOSPC: "the disk is full (no space left on device)",
    errno.EDQUOT: "the disk quota is exceeded",
    errno.EACCES: "permission denied (the folder or the file is not writable for you)",
    errno.EPERM: "the operation is not permitted (the folder or the file is protected)",
    errno.EROFS: "the file system is read-only",
    errno.EBUSY: "the file is busy (in use by another program or a mount point)",
    errno.ETXTBSY: "the file is busy (in use by another program)",
    errno.EIO: "an input/output error of the disk",
    errno.ENAMETOOLONG: "the file name is too long",
    errno.EFBIG: "the file is too large for the file system",
    errno.EXDEV: "the temporary file and the target are on different file systems",
    errno.ENOENT: "the folder does not exist (any more)",
}


def os_error_cause(exc: OSError) -> str:
    """One phrase saying what an OSError means, with its errno name."""
    cause = ERRNO_CAUSES.get(exc.errno) or (exc.strerror or str(exc)).lower()
    name = errno.errorcode.get(exc.errno or 0)
    return f"{cause} [{name}]" if name else cause


@dataclass(frozen=True)
class Snapshot:
    """A file as it was read: its real path, size, mtime (ns) and SHA-256."""

    path: Path
    size: int
    mtime_ns: int
    sha256: str


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def snapshot(path: str | os.PathLike) -> Snapshot:
    """Record ``path`` (followed through symlinks) before reading it; see :func:`atomic_path`."""
    real = Path(os.path.realpath(path))
    try:
        st = real.stat()
        return Snapshot(real, st.st_size, st.st_mtime_ns, _sha256(real))
    except OSError as exc:
        raise FileWriteError(f"cannot read the file: {os_error_cause(exc)}", where=str(path)) \
            from None


def check_unchanged(snap: Snapshot, shown: str | os.PathLike | None = None) -> None:
    """FileWriteError unless the file is still what :func:`snapshot` recorded."""
    where = str(shown or snap.path)
    try:
        st = snap.path.stat()
    except FileNotFoundError:
        raise FileWriteError("was removed or renamed since xlsim read it: nothing was written",
                             where=where) from None
    # a new size is a change; otherwise the content decides (the same mtime does not prove the
    # same content, and a save of the same bytes with a new mtime loses nothing)
    same = st.st_size == snap.size and _sha256(snap.path) == snap.sha256
    if not same:
        raise FileWriteError(
            "changed since xlsim read it (another program saved it meanwhile): it was not "
            "replaced, your version is kept as it is", where=where,
            hint="save and close it in the spreadsheet program, then run the command again")


def writable_target(target: str | os.PathLike) -> Path:
    """The path a write to ``target`` replaces: a symlink's target (the link stays); refused with
    FileWriteError when it is hard-linked or read-only (mode bits, so for root too)."""
    target = Path(target)
    real = Path(os.path.realpath(target)) if target.is_symlink() else target
    try:
        st = real.stat()
    except FileNotFoundError:
        return real
    except OSError as exc:
        raise FileWriteError(f"cannot examine the file: {os_error_cause(exc)}",
                             where=str(target)) from None
    if st.st_nlink > 1:
        raise FileWriteError(
            f"has {st.st_nlink} hard links (other names of the same file): replacing it would "
            f"leave them on the old version, so xlsim does not", where=str(target),
            hint="write elsewhere (-o NEW.xlsx), or make it a file of its own first "
                 "(cp FILE COPY && mv COPY FILE)")
    if not st.st_mode & 0o222:
        raise FileWriteError(
            f"is read-only (mode {st.st_mode & 0o777:04o}): xlsim does not replace it",
            where=str(target), hint=f"chmod u+w '{target}' to allow it, or write elsewhere")
    return real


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
def atomic_path(target: str | os.PathLike, suffix: str | None = None,
                expect: Snapshot | None = None,
                backup: str | os.PathLike | None = None) -> Iterator[Path]:
    """``with atomic_path(p) as tmp: <write tmp>``: on success ``tmp`` replaces ``p`` atomically.

    ``p`` may be a symlink (its target is replaced); a hard-linked or read-only ``p`` is refused;
    with ``expect`` (a :func:`snapshot` of ``p``) ``p`` is replaced only if it is unchanged. With
    ``backup`` (needs ``expect``), the version replaced becomes that file (see
    :func:`_replace_if_unchanged`). An OSError becomes a :class:`FileWriteError` naming ``p`` and
    the cause."""
    shown = Path(target)
    target = writable_target(check_output_file(target))
    if backup is not None:
        if expect is None:
            raise ValueError("atomic_path: a backup needs the snapshot (expect) it keeps")
        backup = writable_target(check_output_file(backup))  # refused before any work
    folder = target.parent if str(target.parent) else Path(".")
    suffix = target.suffix.lower() if suffix is None else suffix
    tmp = None
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{target.stem}.", suffix=".tmp" + suffix, dir=folder)
        os.close(fd)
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
        if expect is None:
            os.replace(tmp, target)
        else:
            check_unchanged(expect, shown)  # the cheap refusal, before touching the target
            _replace_if_unchanged(Path(tmp), target, expect, shown, backup)
        with contextlib.suppress(OSError):
            dfd = os.open(folder, os.O_RDONLY)
            try:
                os.fsync(dfd)
            finally:
                os.close(dfd)
    except BaseException as exc:
        if tmp is not None and not getattr(exc, "keep_temp", False):
            with contextlib.suppress(OSError):
                os.unlink(tmp)
        if isinstance(exc, OSError) and _about_target(exc, target, tmp):
            raise FileWriteError(f"cannot write the file: {os_error_cause(exc)}; it is "
                                 f"unchanged", where=str(shown)) from None
        raise


RENAME_EXCHANGE = 2  # linux/fs.h: renameat2 swaps the two names atomically
_AT_FDCWD = -100


def _renameat2_exchange():
    """The C function ``renameat2`` (Linux, glibc 2.28+), or None where there is none."""
    import sys

    if not sys.platform.startswith("linux"):
        return None
    import ctypes

    try:
        func = ctypes.CDLL(None, use_errno=True).renameat2
    except (OSError, AttributeError):
        return None
    func.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    func.restype = ctypes.c_int
    return func


_EXCHANGE = _renameat2_exchange()


def exchange(a: str | os.PathLike, b: str | os.PathLike) -> bool:
    """Swap the files named ``a`` and ``b`` in one atomic step (Linux ``renameat2`` with
    ``RENAME_EXCHANGE``): True when done; False where the system or the file system cannot
    (then nothing changed). Another OSError (e.g. ``b`` does not exist: ENOENT) is raised."""
    if _EXCHANGE is None:
        return False
    import ctypes

    if _EXCHANGE(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), RENAME_EXCHANGE) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.ENOSYS, errno.EINVAL, errno.EOPNOTSUPP, errno.ENOTSUP):
        return False
    raise OSError(err, os.strerror(err), os.fspath(b))


def _replace_if_unchanged(tmp: Path, target: Path, expect: Snapshot, shown: Path,
                          backup: Path | None = None) -> None:
    """Rename ``tmp`` over ``target`` only if ``target`` is still what ``expect`` recorded, with
    no window in which another program's save can be lost: the two files are exchanged
    atomically (:func:`exchange`), and the one taken out (now at ``tmp``) is checked; if it is
    not the expected one, it is exchanged back, so the other save stays in place, and
    FileWriteError says so (``tmp``, now ours again, is removed by the caller). Where the system
    cannot exchange, the check just before the rename (:func:`atomic_path`) is the guard: a save
    in the few milliseconds between that check and the rename would be lost there.

    ``backup``: where the version replaced is kept. After an exchange it is that very file,
    renamed (no copy, and no second temporary file: a killed run leaves at most ``tmp``, which
    then holds the version read); where the system cannot exchange, a copy of ``target`` written
    (atomically) just before the rename."""
    try:
        swapped = exchange(tmp, target)
    except FileNotFoundError:
        raise FileWriteError("was removed or renamed since xlsim read it: nothing was written",
                             where=str(shown)) from None
    if not swapped:
        if backup is not None:
            atomic_write(backup, lambda b: shutil.copyfile(target, b), suffix=backup.suffix.lower())
        os.replace(tmp, target)
        return
    try:
        check_unchanged(Snapshot(tmp, expect.size, expect.mtime_ns, expect.sha256), shown)
    except FileWriteError:
        try:  # their save back in its place; ours (then at tmp) is removed by the caller
            if not exchange(tmp, target):
                os.replace(tmp, target)
        except OSError as exc:  # never seen: then their save is kept where it lies now
            raise _kept_at(tmp, target, shown, f"changed since xlsim read it, and putting the "
                           f"other program's save back failed ({os_error_cause(exc)}): that "
                           f"save", "move it back") from None
        raise
    if backup is None:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)  # the version that was read: replaced, as on a plain rename
        return
    try:
        try:
            os.replace(tmp, backup)  # the version that was read becomes the backup
        except OSError as exc:
            if exc.errno != errno.EXDEV:
                raise
            # another file system (a symlinked workbook whose backup lies beside the link): copied
            atomic_write(backup, lambda b: shutil.copyfile(tmp, b), suffix=backup.suffix.lower())
            os.unlink(tmp)
    except OSError as exc:
        raise _kept_at(tmp, backup, shown, f"was computed and written, but its previous version "
                       f"could not be kept as {backup.name} ({os_error_cause(exc)}): it",
                       "move it where you want it") from None


def _kept_at(tmp: Path, where_to: Path, shown: Path, what: str, how: str) -> FileWriteError:
    """The error for a file xlsim leaves at ``tmp`` on purpose (the caller does not remove it):
    ``what`` "is kept as" ``tmp``, and the hint ``how``: the ``mv`` to ``where_to``."""
    err = FileWriteError(f"{what} is kept as {tmp}", where=str(shown),
                         hint=f"{how}: mv '{tmp}' '{where_to}'")
    err.keep_temp = True
    return err


def _about_target(exc: OSError, target: Path, tmp: str | None) -> bool:
    """Whether an OSError concerns writing ``target`` (its folder, its temporary file), not some
    other file the writer reads."""
    name = exc.filename
    if name is None:
        return True
    name = os.path.abspath(os.fsdecode(name))
    folder = os.path.abspath(target.parent if str(target.parent) else ".")
    ours = os.path.dirname(name) == folder and os.path.basename(name).startswith(
        f".{target.stem}.")  # a temporary file of this write
    return name in (os.path.abspath(target), folder) or ours or (
        tmp is not None and name == os.path.abspath(tmp))


def atomic_write(target: str | os.PathLike, write: Callable[[Path], object],
                 suffix: str | None = None, expect: Snapshot | None = None) -> None:
    """Call ``write(tmp_path)`` for a temporary file beside ``target``, then replace ``target``
    (see :func:`atomic_path`)."""
    with atomic_path(target, suffix, expect) as tmp:
        write(tmp)
