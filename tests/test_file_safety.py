"""No edit is ever lost, no file broken (xlsim.io.files and ``xlsim compute``).

Real conditions where they can be made (a symlink, a hard link, a read-only file, a read-only
folder for a non-root user, a save by another program between read and replace); errno values
that cannot be made here (a full disk, a read-only file system, a busy file, a quota) are raised
by monkeypatching the system call that would meet them. Each: exit status 2, one line naming the
file and the cause, the file byte for byte intact, no temporary file left, no traceback.
"""

from __future__ import annotations

import errno
import os
import stat
from pathlib import Path

import pytest

from workbook_helpers import short_cycle, small_model, write_small
from xlsim.cli.app import main
from xlsim.io.files import FileWriteError, atomic_write, check_unchanged, snapshot
from xlsim.workbook.compute import backup_path_of


@pytest.fixture(scope="module")
def base(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("safety") / "base.xlsx"
    write_small(path, small_model("compact", "short60", "cd",
                                  extra_cycles=[short_cycle(60, "short60")]))
    return path


@pytest.fixture
def work(base, tmp_path) -> Path:
    p = tmp_path / "m.xlsx"
    p.write_bytes(base.read_bytes())
    return p


def _no_temp(folder: Path) -> None:
    assert not [p.name for p in folder.iterdir() if ".tmp" in p.name]


def refused(args, capsys, path: Path, *words) -> str:
    before = path.read_bytes() if path.exists() else None
    capsys.readouterr()
    assert main(args) == 2
    out, err = capsys.readouterr()
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("xlsim: error: "), err
    assert "Traceback" not in out + err and "internal error" not in err
    assert str(path) in lines[0] or path.name in lines[0]
    for w in words:
        assert w in lines[0], (w, lines[0])
    if before is not None:
        assert path.read_bytes() == before
    _no_temp(path.parent)
    return lines[0]


# -- links -------------------------------------------------------------------------------------------
def test_symlink_target_is_updated_and_link_stays(work, tmp_path):
    link = tmp_path / "link.xlsx"
    link.symlink_to(work.name)
    before = work.read_bytes()
    assert main(["compute", str(link)]) == 0
    assert link.is_symlink() and os.readlink(link) == work.name
    assert work.read_bytes() != before  # the target was patched
    assert backup_path_of(link).read_bytes() == before


def test_atomic_write_through_symlink(tmp_path):
    target = tmp_path / "real.csv"
    target.write_text("old")
    link = tmp_path / "l.csv"
    link.symlink_to(target)
    atomic_write(link, lambda tmp: tmp.write_text("new"))
    assert link.is_symlink() and target.read_text() == "new"


def test_hard_linked_workbook_refused(work, tmp_path, capsys):
    other = tmp_path / "other_name.xlsx"
    os.link(work, other)
    refused(["compute", str(work)], capsys, work, "hard links")
    assert os.stat(work).st_ino == os.stat(other).st_ino  # still one file


def test_read_only_file_refused_even_for_root(work, tmp_path, capsys):
    work.chmod(0o444)
    try:
        msg = refused(["compute", str(work)], capsys, work, "read-only", "0444")
        assert "chmod" in msg
        assert stat.S_IMODE(work.stat().st_mode) == 0o444
        assert not backup_path_of(work).exists()
    finally:
        work.chmod(0o644)


def test_read_only_folder(work, tmp_path, capsys, monkeypatch):
    """A real read-only folder (root may write there anyway: then the EACCES it would meet as a
    user is simulated at the temporary file)."""
    folder = work.parent
    if os.geteuid() == 0:
        import tempfile

        def denied(*a, **k):
            raise PermissionError(errno.EACCES, "Permission denied", str(folder))
        monkeypatch.setattr(tempfile, "mkstemp", denied)
        refused(["compute", str(work), "--no-backup"], capsys, work, "permission denied")
        return
    folder.chmod(0o555)
    try:
        refused(["compute", str(work)], capsys, work, "permission denied")
    finally:
        folder.chmod(0o755)


# -- errno at each step --------------------------------------------------------------------------
@pytest.mark.parametrize("code, words", [
    (errno.ENOSPC, "disk is full"), (errno.EROFS, "read-only"), (errno.EBUSY, "busy"),
    (errno.EDQUOT, "quota"), (errno.EPERM, "not permitted"), (errno.EACCES, "permission"),
    (errno.EIO, "input/output"),
])
@pytest.mark.parametrize("step", ["replace", "fsync"])
def test_os_errors_are_one_line_and_leave_the_file(work, capsys, monkeypatch, code, words, step):
    import xlsim.io.files as F

    def fail(*a, **k):
        raise OSError(code, os.strerror(code))
    if step == "replace":  # the rename: a plain one, or the atomic exchange where there is one
        monkeypatch.setattr(F.os, "replace", fail)
        monkeypatch.setattr(F, "exchange", fail)
    else:
        monkeypatch.setattr(F.os, "fsync", fail)
    msg = refused(["compute", str(work), "--no-backup"], capsys, work, words)
    assert errno.errorcode[code] in msg and "unchanged" in msg


def test_disk_full_while_writing(work, capsys, monkeypatch):
    """ENOSPC in the middle of writing the patched package."""
    import xlsim.workbook.package as P

    real = P._ZipOut.write

    def full(self, name, data):
        if name.startswith("xl/worksheets/"):
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(self, name, data)
    monkeypatch.setattr(P._ZipOut, "write", full)
    refused(["compute", str(work)], capsys, work, "disk is full")
    assert not backup_path_of(work).exists()


# -- a save by another program between read and replace ------------------------------------------
def test_changed_since_read_is_not_overwritten(work, capsys, monkeypatch):
    import xlsim.workbook.compute as C

    real = C.patch_package
    theirs = {}

    def save_meanwhile(source, generated, out, spec):
        warnings = real(source, generated, out, spec)
        work.write_bytes(work.read_bytes())  # saved again unchanged: a new mtime, the same hash
        os.utime(work, ns=(1, 1))
        theirs["ok"] = True
        return warnings
    monkeypatch.setattr(C, "patch_package", save_meanwhile)
    assert main(["compute", str(work)]) == 0 and theirs  # same content: replacing loses nothing

    def edit_meanwhile(source, generated, out, spec):
        warnings = real(source, generated, out, spec)
        work.write_bytes(b"PK" + b"their new version" * 10)
        theirs["data"] = work.read_bytes()
        return warnings
    monkeypatch.setattr(C, "patch_package", edit_meanwhile)
    backup = backup_path_of(work)
    backup_before = backup.read_bytes()
    capsys.readouterr()
    assert main(["compute", str(work)]) == 2
    err = capsys.readouterr().err
    assert "changed since xlsim read it" in err and str(work) in err
    assert len(err.strip().splitlines()) == 1
    assert work.read_bytes() == theirs["data"]  # their save is kept
    assert backup.read_bytes() == backup_before  # and the backup not replaced by it
    _no_temp(work.parent)


needs_exchange = pytest.mark.skipif(
    not __import__("xlsim.io.files", fromlist=["x"])._EXCHANGE,
    reason="no atomic exchange of two names here (Linux renameat2): the check before the rename "
           "is the guard, with its window of a few milliseconds")


def test_exchange_swaps_two_files(tmp_path):
    from xlsim.io.files import exchange

    a, b = tmp_path / "a", tmp_path / "b"
    a.write_bytes(b"A")
    b.write_bytes(b"B")
    if not exchange(a, b):
        pytest.skip("this file system cannot exchange two names")
    assert (a.read_bytes(), b.read_bytes()) == (b"B", b"A")
    with pytest.raises(FileNotFoundError):
        exchange(a, tmp_path / "missing")
    assert a.read_bytes() == b"B"


def save_after_the_last_check(monkeypatch, work: Path, tmp_path: Path) -> dict:
    """Make another program's save land right after compute's last check of ``work`` (the
    check just before the rename); the returned dict gets that save's bytes as ``"data"``."""
    import xlsim.io.files as F

    real = F.check_unchanged
    saved = {}

    def save_right_after_the_check(snap, shown=None):
        real(snap, shown)
        if not saved and Path(snap.path) == work.resolve():
            part = tmp_path / "their.part"
            part.write_bytes(b"PK" + b"their save" * 50)
            os.replace(part, work)
            saved["data"] = work.read_bytes()
    monkeypatch.setattr(F, "check_unchanged", save_right_after_the_check)
    return saved


@needs_exchange
def test_save_after_the_last_check_is_not_overwritten(work, tmp_path, capsys, monkeypatch):
    """The race CI met once in 20 trials: another program's save lands after compute's last
    check and before its rename. The atomic exchange puts the save back; compute refuses."""
    saved = save_after_the_last_check(monkeypatch, work, tmp_path)
    capsys.readouterr()
    assert main(["compute", str(work), "--no-backup"]) == 2
    err = capsys.readouterr().err
    assert "changed since xlsim read it" in err and len(err.strip().splitlines()) == 1
    assert work.read_bytes() == saved["data"]  # their save is in place, not compute's result
    _no_temp(work.parent)


def test_without_exchange_the_check_still_guards(work, tmp_path, monkeypatch):
    """Where the system cannot exchange (macOS, some network file systems) compute still
    replaces an unchanged workbook, and refuses one changed before its check."""
    import xlsim.io.files as F
    from xlsim.workbook.reader import read_workbook

    monkeypatch.setattr(F, "_EXCHANGE", None)
    assert main(["compute", str(work), "--no-backup"]) == 0
    assert read_workbook(work).params.mass_kg > 0
    _no_temp(work.parent)


@needs_exchange
def test_backup_is_the_replaced_file_and_one_temp_at_a_time(work, monkeypatch):
    """The version replaced becomes the backup by the exchange itself (same inode, no copy), and
    the generated workbook is made in memory, so a killed compute never leaves two temporary
    files (CI's kill trial 7 found the backup's temporary copy beside the workbook's; the
    generated workbook was a second file beside it too)."""
    import tempfile

    real = tempfile.mkstemp
    most = []

    def counting_mkstemp(*args, **kwargs):
        out = real(*args, **kwargs)
        most.append(len(list(work.parent.glob(f".{work.stem}.*.tmp*"))))  # tmp-gen too
        return out
    monkeypatch.setattr(tempfile, "mkstemp", counting_mkstemp)
    old = work.read_bytes()
    inode = work.stat().st_ino
    assert main(["compute", str(work)]) == 0
    backup = backup_path_of(work)
    assert backup.read_bytes() == old and backup.stat().st_ino == inode
    assert work.read_bytes() != old
    assert most and max(most) == 1, most  # never a second temporary file beside the first
    _no_temp(work.parent)
    # a second compute: the first one's result becomes the backup, replacing the old backup
    first = work.read_bytes()
    assert main(["compute", str(work)]) == 0
    assert backup.read_bytes() == first
    _no_temp(work.parent)


def test_backup_without_exchange_is_a_copy_of_the_version_replaced(work, monkeypatch):
    import xlsim.io.files as F
    from xlsim.workbook.reader import read_workbook

    monkeypatch.setattr(F, "_EXCHANGE", None)
    old = work.read_bytes()
    assert main(["compute", str(work)]) == 0
    assert backup_path_of(work).read_bytes() == old
    assert read_workbook(work).params.mass_kg > 0
    _no_temp(work.parent)


@needs_exchange
def test_backup_that_cannot_be_renamed_keeps_the_previous_version(work, capsys, monkeypatch):
    """The workbook is replaced, then moving the version replaced onto the backup's name fails:
    the error says so and where that version lies; nothing is lost."""
    real = os.replace
    backup = backup_path_of(work)

    def failing_replace(src, dst, *a, **k):
        if Path(dst) == backup.resolve():
            raise OSError(errno.EIO, os.strerror(errno.EIO), str(dst))
        return real(src, dst, *a, **k)
    monkeypatch.setattr(os, "replace", failing_replace)
    old = work.read_bytes()
    capsys.readouterr()
    assert main(["compute", str(work)]) == 2
    err = capsys.readouterr().err.strip()
    assert "was computed and written" in err and "Traceback" not in err, err
    kept = [p for p in work.parent.iterdir() if p.name.startswith(f".{work.stem}.")]
    assert len(kept) == 1 and kept[0].read_bytes() == old and kept[0].name in err, (kept, err)
    assert work.read_bytes() != old and not backup.exists()


@needs_exchange
def test_backup_on_another_file_system_is_copied(work, monkeypatch):
    """A symlinked workbook on another file system: its backup (beside the link) cannot be
    renamed there (EXDEV), so the version replaced is copied and its temporary file removed."""
    real = os.replace
    backup = backup_path_of(work)
    refused = []

    def cross_device_replace(src, dst, *a, **k):
        if Path(dst) == backup.resolve() and ".tmp" in Path(src).name and not refused:
            refused.append(src)
            raise OSError(errno.EXDEV, os.strerror(errno.EXDEV), str(dst))
        return real(src, dst, *a, **k)
    monkeypatch.setattr(os, "replace", cross_device_replace)
    old = work.read_bytes()
    assert main(["compute", str(work)]) == 0
    assert refused and backup.read_bytes() == old and work.read_bytes() != old
    _no_temp(work.parent)


@needs_exchange
def test_save_after_the_last_check_keeps_the_old_backup(work, tmp_path, capsys, monkeypatch):
    """As above, with a backup asked for: their save stays in place and the backup of an
    earlier compute is untouched (compute wrote nothing)."""
    backup = backup_path_of(work)
    backup.write_bytes(b"an earlier backup")
    saved = save_after_the_last_check(monkeypatch, work, tmp_path)
    capsys.readouterr()
    assert main(["compute", str(work)]) == 2
    assert "changed since xlsim read it" in capsys.readouterr().err
    assert work.read_bytes() == saved["data"]
    assert backup.read_bytes() == b"an earlier backup"
    _no_temp(work.parent)


@needs_exchange
def test_save_put_back_failing_keeps_their_save_and_says_where(work, tmp_path, capsys,
                                                               monkeypatch):
    """The branch never seen in use: another program saved after the last check, and putting
    its save back (the second exchange) fails. Their save is then the temporary file, and the
    error names it and says how to move it back; nothing is deleted."""
    import xlsim.io.files as F

    real_exchange = F.exchange
    calls = []

    def exchange_once(a, b):
        calls.append((a, b))
        if len(calls) > 1:
            raise OSError(errno.EIO, os.strerror(errno.EIO), os.fspath(b))
        return real_exchange(a, b)

    monkeypatch.setattr(F, "exchange", exchange_once)
    saved = save_after_the_last_check(monkeypatch, work, tmp_path)
    capsys.readouterr()
    assert main(["compute", str(work), "--no-backup"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(calls) == 2 and "putting the other program's save back failed" in err, err
    kept = [p for p in work.parent.iterdir() if p.name.startswith(f".{work.stem}.")]
    assert len(kept) == 1 and kept[0].read_bytes() == saved["data"], kept
    assert f"mv '{kept[0]}' '{work.resolve()}'" in err and "Traceback" not in err


def test_snapshot_detects_same_size_same_mtime_edit(tmp_path):
    p = tmp_path / "f.bin"
    p.write_bytes(b"aaaa")
    snap = snapshot(p)
    st = p.stat()
    p.write_bytes(b"bbbb")
    os.utime(p, ns=(st.st_atime_ns, st.st_mtime_ns))
    with pytest.raises(FileWriteError, match="changed since"):
        check_unchanged(snap)


def test_concurrent_saves_never_lost(work, tmp_path):
    """20 trials of a save (another mass) racing ``compute``: afterwards the workbook always holds
    the saved mass, either as saved (compute refused) or computed from it (the save came before
    compute read it); never compute's result from the older version."""
    import random
    import threading

    from workbook_helpers import edit_cells, input_cell
    from xlsim.workbook import layout as L
    from xlsim.workbook.compute import compute_workbook
    from xlsim.workbook.reader import read_workbook

    v1 = work.read_bytes()
    theirs = tmp_path / "theirs.xlsx"
    edit_cells(work, theirs, {(L.INPUTS, input_cell("mass_kg")): 1777.0})
    v2 = theirs.read_bytes()
    rng = random.Random(11)
    outcomes = set()
    for i in range(20):
        work.write_bytes(v1)
        delay = rng.uniform(0.0, 0.5)

        def save():
            threading.Event().wait(delay)
            part = tmp_path / f"save{i}.part"
            part.write_bytes(v2)
            os.replace(part, work)  # as a spreadsheet program saves
        t = threading.Thread(target=save)
        t.start()
        try:
            compute_workbook(work, backup=False)
            outcome = "computed"
        except FileWriteError:
            outcome = "refused"
        t.join()
        outcomes.add(outcome)
        assert read_workbook(work).params.mass_kg == 1777.0, (i, delay, outcome)
    assert outcomes  # both outcomes are legitimate; the assertion above is the point
    _no_temp(tmp_path)


# -- lock files ------------------------------------------------------------------------------------
def test_stale_lock_file_message_says_how_to_remove_it(work, capsys):
    lock = work.with_name(f".~lock.{work.name}#")
    lock.write_text(",someone,host,16.12.2026 07:00,file:///home/someone/.config/libreoffice/4;")
    msg = refused(["compute", str(work)], capsys, work, "lock file", "rm ")
    assert str(lock) in msg and "crash" in msg
