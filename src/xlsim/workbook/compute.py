"""``xlsim new`` and ``xlsim compute``: read -> (resize) -> simulate -> write, atomically.

The user's workbook is their data. ``new`` writes a fresh file with XlsxWriter; ``compute``
patches only xlsim's own cells into the user's package (:mod:`xlsim.workbook.package`), so their
sheets, charts, comments, formats and macros stay. The result is written beside the file, flushed
to disk and renamed over it (:mod:`xlsim.files`: never over a save made meanwhile, never through a
hard link or a read-only file), after a backup copy of the version it replaces.
"""

from __future__ import annotations

import contextlib
import shutil
from dataclasses import dataclass, field
from pathlib import Path

from ..cycles import Cycle, bundled_cycles, load_cycle
from ..errors import PerformanceError, WorkbookError
from ..files import (Snapshot, atomic_path, atomic_write, check_unchanged, snapshot,
                     writable_target)
from ..presets import get_preset
from ..result import Result
from ..simulate import Resizing, VehicleData, acceleration_for, resize_motor, simulate
from .model import WorkbookModel
from .package import PatchSpec, SheetPrefetch, patch_package
from .reader import MAX_WORKBOOK_CYCLE_S, check_cycle_name, lock_file_of, read_workbook
from .writer import uncompressed_xlsxwriter, write_workbook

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


def build_model(preset: str = "compact", cycle: "str | Cycle" = "udds", mode: str = "cd",
                extra_cycles: list[Cycle] | None = None,
                data: VehicleData | None = None, overrides: dict | None = None) -> WorkbookModel:
    """A new model: a preset, all bundled cycles (and ``extra_cycles``), the chosen cycle
    (a bundled name, a CSV path, or a loaded :class:`~xlsim.cycles.Cycle`)."""
    from .reader import check_one_gear

    pre = get_preset(preset)
    params = pre.parameters(**(overrides or {}))
    check_one_gear(params, "--set transmission_ratio_2")
    cycles, cycle = workbook_cycles(cycle, extra_cycles)
    if data is None:
        data = VehicleData.load(None, None, pre.battery_table)
    sources = {"motor_map_source": data.motor.name, "generator_map_source": data.generator.name,
               "battery_table_source": data.battery.name}
    return WorkbookModel(params, cycle, mode, cycles, data, sources=sources)


def workbook_cycles(cycle: "str | Cycle", extra_cycles: list[Cycle] | None = None
                    ) -> tuple[dict[str, Cycle], str]:
    """The Cycles sheet of a new workbook: every bundled cycle, ``extra_cycles`` and the chosen
    one (a bundled name, a CSV path or a Cycle), each checked to fit a workbook; and the chosen
    cycle's name."""
    cycles = {name: load_cycle(name) for name in bundled_cycles()}
    for c in extra_cycles or []:
        cycles[c.name] = c
    if isinstance(cycle, Cycle):
        cycles[cycle.name] = cycle
        cycle = cycle.name
    if cycle not in cycles:
        chosen = load_cycle(cycle)
        cycles[chosen.name] = chosen
        cycle = chosen.name
    for c in cycles.values():
        _check_workbook_cycle(c)
    return cycles, cycle


def _check_workbook_cycle(c: Cycle) -> None:
    """A cycle must fit a workbook: a name the reader accepts back, at most MAX_WORKBOOK_CYCLE_S
    points (so that `xlsim new` never writes a workbook `xlsim compute` refuses)."""
    where = c.source or c.name
    check_cycle_name(c.name, where, hint="the cycle is named after its file: rename the file "
                                         "(letters, digits, spaces, _ . -, at most 64)")
    if c.duration_s > MAX_WORKBOOK_CYCLE_S:
        raise WorkbookError(f"the cycle {c.name!r} has {c.duration_s} points, more than a "
                            f"workbook holds ({MAX_WORKBOOK_CYCLE_S}: one Calc row per second)",
                            where=where,
                            hint="run it with the engine: xlsim run --cycle FILE.csv")


def apply_resizing(model, resize, row_of: dict, value_col: int) -> Resizing:
    """Resize the machine as Inputs asks (paper 2.6) and set it in ``model`` (BEV or ICV).

    ``resize(params, baseline=, target_t_0_60_s=)`` is the powertrain's goal seek; the scale it
    sets is ``model.SCALE`` (motor_torque_scale or engine_torque_scale), and the scale before it is
    recorded in ``<SCALE>_before_resize`` when it changed. Errors name the resizing input that
    asked (``row_of[name]``, 0-based, column ``value_col`` of Inputs), never the scale, which the
    user never typed.
    """
    from ..errors import ParameterError
    from . import layout as L

    name = "target_t_0_60_s" if model.target_t_0_60_s is not None else "baseline_mass_kg"
    where = f"{L.INPUTS}!{L.cell(row_of[name], value_col)} ({name})"
    hint = "change or empty the resizing inputs, or run compute with --no-resize"
    try:
        resizing = resize(model.params, baseline=model.baseline_params(),
                          target_t_0_60_s=model.target_t_0_60_s)
    except PerformanceError as exc:
        raise PerformanceError(exc.message, where=where, hint=hint) from None
    old = getattr(model.params, model.SCALE)
    if abs(resizing.torque_scale - old) > 1e-12 * max(1.0, abs(old)):
        setattr(model, f"{model.SCALE}_before_resize", old)
    try:
        model.params = model.params.replace(**{model.SCALE: resizing.torque_scale})
    except ParameterError as exc:
        raise PerformanceError(
            f"restoring a 0-60 mph time of {resizing.target_t_0_60_s:.6g} s needs "
            f"{model.SCALE} = {resizing.torque_scale:.6g}: {exc.message}", where=where,
            hint=hint) from None
    return resizing


def evaluate(model: WorkbookModel, resize: bool = True) -> tuple[WorkbookModel, Result,
                                                                   Resizing | None]:
    """Resize the motor if the model asks for it, then run the engine on the chosen cycle."""
    from . import layout as L

    resizing = None
    if resize and model.wants_resizing:
        resizing = apply_resizing(
            model, lambda p, **kw: resize_motor(p, model.data.motor, **kw), L.INPUT_ROW_OF,
            L.INPUT_VALUE_COL)
    result = simulate(model.params, model.cycle, model.data, model.mode)
    return model, result, resizing


def write_model(model: WorkbookModel, result: Result, target: Path,
                vba_project: bytes | None = None) -> None:
    """Write ``model`` and its ``result`` to ``target`` atomically (with macros, for an .xlsm)."""
    if model.cycle.duration_s > MAX_WORKBOOK_CYCLE_S:  # the reader and new refuse it earlier
        raise WorkbookError(f"the cycle {model.cycle_name!r} has {model.cycle.duration_s} points, "
                            f"more than a workbook holds ({MAX_WORKBOOK_CYCLE_S})",
                            where=str(target))
    baseline = acceleration_for(model.baseline_params(), model.data.motor)
    target = Path(target)
    if target.suffix.lower() != ".xlsm":
        vba_project = None
    atomic_write(target, lambda tmp: write_workbook(tmp, model, result, baseline, vba_project),
                 suffix=target.suffix.lower())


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
    if powertrain == "icv":
        from .icv_book import build_icv_model, evaluate_icv, write_icv_model

        model = build_icv_model(preset, cycle, **kw)
        model, result, _ = evaluate_icv(model, resize=False)
        write_icv_model(model, result, path)
        return ComputeReport(model, result, path, warnings=list(result.warnings))
    model = build_model(preset, cycle, mode, **kw)
    model, result, _ = evaluate(model, resize=False)
    write_model(model, result, path)
    return ComputeReport(model, result, path, warnings=list(result.warnings))


def powertrain_functions(path: Path):
    """(read, evaluate, write) of the workbook's powertrain (BEV, or ICV with an EngineMap)."""
    from .reader import workbook_powertrain

    if workbook_powertrain(path) == "icv":
        from .icv_book import evaluate_icv, read_icv_workbook, write_icv_model

        return read_icv_workbook, evaluate_icv, write_icv_model
    return read_workbook, evaluate, write_model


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
    for ``model`` (BEV or ICV) to a new file ``path`` (XlsxWriter); with ``blocks`` (a dict), the
    computed sheets' formula blocks are left out of the file and put there
    (:func:`xlsim.workbook.writer.new_xlsx`)."""
    if getattr(model, "mode", None) == "icv":
        from ..icv.simulate import acceleration_for as icv_acceleration_for
        from .icv_book import write_icv_workbook

        return lambda m, r, p, blocks=None: write_icv_workbook(
            p, m, r, icv_acceleration_for(m.baseline_params(), m.engine), blocks=blocks)
    return lambda m, r, p, blocks=None: write_workbook(
        p, m, r, acceleration_for(m.baseline_params(), m.data.motor), blocks=blocks)


def calibrated_cells(calibration) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """(Inputs names, whole sheets) that applying ``calibration`` sets in a workbook: its
    parameter values (and step rule), and with a map the two map sheets and their sources."""
    if calibration is None:
        return (), ()
    from . import layout as L

    names = tuple(calibration.overrides())
    if calibration.map_model is None:
        return names, ()
    return names + ("motor_map_source", "generator_map_source"), (L.MOTOR, L.GENERATOR)


def patch_spec(model, resizing: Resizing | None, target: Path, source: Path,
               calibrated: tuple = ((), ())) -> PatchSpec:
    """What of the generated workbook is xlsim's (:class:`~xlsim.workbook.package.PatchSpec`):
    the computed sheets, Inputs' formula cells, the machine scale resizing set, and what a
    calibration set (``calibrated``: Inputs names, whole sheets; :func:`calibrated_cells`)."""
    if getattr(model, "mode", None) == "icv":
        from . import icv_layout as IL

        sheets, inputs = IL.COMPUTED_SHEETS, IL.INPUTS
    else:
        from . import layout as L

        sheets, inputs = L.COMPUTED_SHEETS, L.INPUTS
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
    same); ``backup``: where to keep ``target``'s current version, written last, just before the
    replacement. Returns the patcher's warnings.
    """
    import os
    import tempfile

    if model.cycle.duration_s > MAX_WORKBOOK_CYCLE_S:  # the reader refuses it earlier
        raise WorkbookError(f"the cycle {model.cycle_name!r} has {model.cycle.duration_s} points, "
                            f"more than a workbook holds ({MAX_WORKBOOK_CYCLE_S})",
                            where=str(target))
    spec = patch_spec(model, resizing, target, source, calibrated)
    warnings: list[str] = []
    with atomic_path(target, suffix=target.suffix.lower(), expect=before) as tmp:
        # the generated workbook lies beside the target too (named like the temporary file,
        # so that one left by a killed run is reported by stale_temp_files)
        fd, generated = tempfile.mkstemp(prefix=f".{target.stem}.", suffix=".tmp-gen.xlsx",
                                         dir=tmp.parent)
        os.close(fd)
        spec.prefetch = SheetPrefetch(source, spec.computed_sheets)  # parsed meanwhile
        try:
            with uncompressed_xlsxwriter():  # read once, right away, then deleted
                generator_of(model)(model, result, generated, blocks=spec.blocks)
            warnings += patch_package(source, Path(generated), tmp, spec)
        finally:
            with contextlib.suppress(OSError):
                os.unlink(generated)
        if backup is not None and before is not None:
            check_unchanged(before, target)
            atomic_write(backup, lambda b: shutil.copyfile(before.path, b),
                         suffix=target.suffix.lower())
    return warnings
