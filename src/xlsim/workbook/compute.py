"""``xlsim new`` and ``xlsim compute``: read -> (resize) -> simulate -> write, atomically.

The user's workbook is their data. ``new`` writes a fresh file with XlsxWriter; ``compute``
patches only xlsim's own cells into the user's package (:mod:`xlsim.workbook.package`), so their
sheets, charts, comments, formats and macros stay. The result is written beside the file, flushed
to disk and renamed over it (:mod:`xlsim.io.files`: never over a save made meanwhile, never through a
hard link or a read-only file), the version it replaces kept as the backup.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from .. import powertrain as powertrain_registry
from ..core.cycles import Cycle
from ..core.errors import WorkbookError
from ..io.files import Snapshot, atomic_path, snapshot, writable_target
from ..core.result import Result
from ..runs.simulate import Resizing
from .bev_book import build_model, evaluate, write_model  # noqa: F401 - part of compute's API
from .building import apply_resizing, workbook_cycles  # noqa: F401 - part of compute's API
from .model import WorkbookModel
from .package import PatchSpec, SheetPrefetch, patch_package
from .reader import MAX_WORKBOOK_CYCLE_S, lock_file_of
from .writer import uncompressed_xlsxwriter

WORKBOOK_SUFFIXES = (".xlsx", ".xlsm")
MACROS = "macros (VBA project)"


@dataclass
class ComputeReport:
    """What compute did: the result, the resizing (if asked for), where it wrote, warnings."""

    model: WorkbookModel
    result: Result
    output: Path
    resizing: Resizing | None = None
    backup: Path | None = None
    warnings: list[str] = field(default_factory=list)


def _check_output_path(out: Path) -> Path:
    out = Path(out)
    if out.suffix.lower() not in WORKBOOK_SUFFIXES:
        raise WorkbookError(f"the output must be an .xlsx (or .xlsm) file, got {out.name!r}",
                            where=str(out))
    if out.is_dir():
        raise WorkbookError("is a folder, expected a file name", where=str(out))
    return out


def _vba_project(path: Path) -> bytes | None:
    import zipfile

    with zipfile.ZipFile(path) as z:
        try:
            return z.read("xl/vbaProject.bin")
        except KeyError:
            return None


def new_workbook(path: str | Path, preset: str = "compact", cycle: "str | Cycle" = "udds",
                 mode: str = "cd",
                 force: bool = False, powertrain: str = "bev", **kw) -> ComputeReport:
    """``xlsim new``: a ready model workbook for a preset and cycle (``powertrain`` "icv": an ICV
    workbook for an ICV preset, :mod:`xlsim.workbook.icv_book`; ``mode`` is then unused)."""
    path = _check_output_path(Path(path))
    if path.suffix.lower() == ".xlsm":
        raise WorkbookError("xlsim new writes .xlsx: an .xlsm is a workbook with macros, and a new "
                            "one has none (Excel refuses an .xlsm without them)", where=str(path),
                            hint="name it .xlsx; save it as .xlsm from Excel once it has macros, "
                                 "and xlsim compute keeps them")
    if path.exists() and not force:
        raise WorkbookError("exists already: xlsim new does not overwrite a workbook",
                            where=str(path), hint="choose another name, or pass --force")
    pt = powertrain_registry.get(powertrain)
    book = pt.workbook()
    model = book.build(preset, cycle, powertrain_registry.check_mode(pt, mode) if pt.modes
                       else None, **kw)
    model, result, _ = book.evaluate(model, resize=False)
    book.write(model, result, path)
    return ComputeReport(model, result, path, warnings=list(result.warnings))


def powertrain_functions(path: Path):
    """(read, evaluate, write) of the workbook's powertrain (BEV, or ICV with an EngineMap).

    Only the package checks run here (:func:`~xlsim.workbook.reader.workbook_powertrain` with
    ``scan_parts=False``: workbook.xml's size and prolog): ``read`` makes the bounded streaming
    scan of every part before it parses any (one scan per compute, not three)."""
    from .reader import workbook_powertrain

    book = powertrain_registry.get(workbook_powertrain(path, scan_parts=False)).workbook()
    return book.read, book.evaluate, book.write


STALE_TEMP_S = 3600.0
"""Age after which a temporary file of an interrupted write is reported."""


def stale_temp_files(target: Path) -> list[str]:
    """Warnings for temporary files that an interrupted xlsim left beside ``target``."""
    folder = target.parent if str(target.parent) else Path(".")
    out = []
    try:
        import time

        now = time.time()
        for tmp in folder.glob(f".{target.stem}.*.tmp*"):
            if now - tmp.stat().st_mtime > STALE_TEMP_S:
                out.append(f"{tmp.name} is left from an interrupted xlsim run: it is safe to "
                           f"delete")
    except OSError:
        pass
    return out


def backup_path_of(path: Path) -> Path:
    """Where compute keeps the previous version: ``<stem>.backup<suffix>`` beside it."""
    return path.with_name(f"{path.stem}.backup{path.suffix}")


def compute_workbook(path: str | Path, out: str | Path | None = None, backup: bool = True,
                     resize: bool = True, calibration=None) -> ComputeReport:
    """``xlsim compute``: read the workbook's inputs, resize if asked, recompute, patch.

    The result is the workbook itself (or, with ``out``, a copy of it) with only xlsim's cells
    changed (:mod:`xlsim.workbook.package`): everything else the user added stays. The file that
    is replaced (the workbook itself, or an existing ``out``) is kept as ``<name>.backup.xlsx``
    unless ``backup`` is False; a file another program saved meanwhile is never replaced.
    ``calibration`` (:class:`xlsim.calibration.file.Calibration`) is applied to the inputs read,
    before resizing: its values are written onto Inputs and its maps onto MotorMap and
    GeneratorMap (those cells become xlsim's for this compute).
    """
    path = Path(path)
    read, evaluate_model, _write = powertrain_functions(path)
    source = snapshot(path)
    model = read(path)
    if calibration is not None:
        model = calibration.apply_to_model(model, str(path))
    target = _check_output_path(Path(out)) if out is not None else path
    in_place = target.resolve() == path.resolve()
    warnings = list(model.notes) + _macro_warnings(path, target)  # notes: numeric text read
    _refuse_locked(target)
    before = source if in_place else (snapshot(target) if target.exists() else None)
    if before is not None:
        writable_target(target)  # hard-linked or read-only: refused before the work
    warnings += stale_temp_files(target)
    model, result, resizing = evaluate_model(model, resize=resize)
    saved = backup_path_of(target) if backup and target.exists() else None
    names, sheets = calibrated_cells(calibration)
    names += tuple(getattr(model, "text_numbers", ()))  # numbers typed as text: written as numbers
    warnings += patch_into(path, target, model, result, resizing, before, saved,
                           calibrated=(names, sheets))
    return ComputeReport(model, result, target, resizing, saved, warnings + list(result.warnings))


def _macro_warnings(path: Path, target: Path) -> list[str]:
    """An .xlsx cannot become an .xlsm (no macros to write); an .xlsm written as .xlsx loses its
    macros (one warning line)."""
    vba = _vba_project(path) if path.suffix.lower() == ".xlsm" else None
    if vba is None and target.suffix.lower() == ".xlsm":
        raise WorkbookError("an .xlsm holds macros, and this workbook has none to write into it "
                            "(Excel refuses an .xlsm without them)", where=str(target),
                            hint="write an .xlsx (-o NAME.xlsx)")
    if vba is not None and target.suffix.lower() != ".xlsm":
        return [f"the macros of {path.name} are not copied into {target.name} (an .xlsx holds "
                f"no macros)"]
    return []


def _refuse_locked(target: Path) -> None:
    """A workbook open in a spreadsheet program (its lock file beside it) is not replaced."""
    if not target.exists():
        return
    lock = lock_file_of(target)
    if lock is not None:
        raise WorkbookError(
            f"is open in a spreadsheet program (lock file {lock.name})", where=str(target),
            hint=f"save and close it there first; if no program has it open (a lock left by a "
                 f"crash), delete the lock file: rm '{lock}'")


def generator_of(model):
    """``generate(model, result, path, blocks=None)``: write the whole workbook xlsim would write
    for ``model`` (BEV or ICV: its powertrain's, :mod:`xlsim.powertrain`) to a new file ``path``
    (XlsxWriter); with ``blocks`` (a dict), the computed sheets' formula blocks are left out of
    the file and put there (:func:`xlsim.workbook.writer.new_xlsx`)."""
    return powertrain_registry.of_mode(model.mode).workbook().generate


def calibrated_cells(calibration) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """(Inputs names, whole sheets) that applying ``calibration`` sets in a workbook: its
    parameter values (and step rule), and with a map the map sheets and their sources of its
    powertrain's workbook (``WorkbookSide.map_sources``, ``map_sheets``)."""
    if calibration is None:
        return (), ()
    names = tuple(calibration.overrides())
    if calibration.map_model is None:
        return names, ()
    book = powertrain_registry.get(calibration.powertrain).workbook()
    return names + tuple(book.map_sources), tuple(book.map_sheets)


def patch_spec(model, resizing: Resizing | None, target: Path, source: Path,
               calibrated: tuple = ((), ())) -> PatchSpec:
    """What of the generated workbook is xlsim's (:class:`~xlsim.workbook.package.PatchSpec`):
    the computed sheets, Inputs' formula cells, the machine scale resizing set, and what a
    calibration set (``calibrated``: Inputs names, whole sheets; :func:`calibrated_cells`)."""
    lay = model.layout  # the declaration of the model's workbook (BEV or ICV)
    sheets, inputs = lay.computed_sheets, lay.inputs_sheet
    names = (model.SCALE, f"{model.SCALE}_before_resize") if resizing is not None else ()
    names += tuple(n for n in calibrated[0] if n not in names)
    spec = PatchSpec(tuple(sheets) + tuple(calibrated[1]), inputs, names,
                     drop_macros=source.suffix.lower() == ".xlsm"
                     and target.suffix.lower() != ".xlsm")
    spec.blocks.sheets = frozenset(spec.computed_sheets + (inputs,))  # the rest stays unwritten
    return spec


def patch_into(source: Path, target: Path, model, result: Result, resizing: Resizing | None,
               before: Snapshot | None, backup: Path | None,
               calibrated: tuple = ((), ())) -> list[str]:
    """Replace ``target`` by ``source`` with xlsim's cells for ``model`` and ``result`` patched in.

    ``before``: the snapshot of ``target`` taken before reading (it is replaced only if still the
    same); ``backup``: where to keep ``target``'s current version (the very file replaced, moved
    there by the replacement: :func:`xlsim.io.files.atomic_path`). Returns the patcher's warnings.
    """
    import io

    if model.cycle.duration_s > MAX_WORKBOOK_CYCLE_S:  # the reader refuses it earlier
        raise WorkbookError(f"the cycle {model.cycle_name!r} has {model.cycle.duration_s} points, "
                            f"more than a workbook holds ({MAX_WORKBOOK_CYCLE_S})",
                            where=str(target))
    spec = patch_spec(model, resizing, target, source, calibrated)
    warnings: list[str] = []
    keep = backup if before is not None else None
    with atomic_path(target, suffix=target.suffix.lower(), expect=before, backup=keep) as tmp:
        # the generated workbook (xlsim's sheets without their formula blocks: tens of kB) is
        # written in memory, so a killed run leaves at most the one temporary file ``tmp``
        generated = io.BytesIO()
        spec.prefetch = SheetPrefetch(source, spec.computed_sheets)  # parsed meanwhile
        with uncompressed_xlsxwriter():  # read once, right away
            generator_of(model)(model, result, generated, blocks=spec.blocks)
        warnings += patch_package(source, generated, tmp, spec)
    return warnings
