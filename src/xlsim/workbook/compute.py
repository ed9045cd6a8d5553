"""``xlsim new`` and ``xlsim compute``: read -> (resize) -> simulate -> write, atomically.

The user's workbook is their data: it is replaced only by a complete new file (written beside it,
flushed to disk, then renamed over it), after a backup copy, and only when it holds nothing xlsim
would not write again; otherwise compute refuses and says to use ``-o``.
"""

from __future__ import annotations

import shutil
from dataclasses import dataclass, field
from pathlib import Path

from ..cycles import Cycle, bundled_cycles, load_cycle
from ..errors import PerformanceError, WorkbookError
from ..files import atomic_write
from ..presets import get_preset
from ..result import Result
from ..simulate import Resizing, VehicleData, acceleration_for, resize_motor, simulate
from .model import WorkbookModel
from .reader import MAX_WORKBOOK_CYCLE_S, check_cycle_name, lock_file_of, read_workbook
from .writer import write_workbook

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
    """``xlsim compute``: read the workbook's inputs, resize if asked, recompute, rewrite.

    In place (``out`` None) only when the workbook holds nothing xlsim would drop. The file that
    is replaced (the workbook itself, or an existing ``out``) is kept as ``<name>.backup.xlsx``
    unless ``backup`` is False. ``calibration`` (:class:`xlsim.calibration.file.Calibration`)
    is applied to the inputs read, before resizing: its values are written onto Inputs and its
    maps onto MotorMap and GeneratorMap.
    """
    path = Path(path)
    read, evaluate_model, write = powertrain_functions(path)
    model = read(path)
    if calibration is not None:
        model = calibration.apply_to_model(model, str(path))
    target = _check_output_path(Path(out)) if out is not None else path
    in_place = target.resolve() == path.resolve()
    vba = _vba_project(path) if path.suffix.lower() == ".xlsm" else None
    warnings = []
    if vba is None and target.suffix.lower() == ".xlsm":
        raise WorkbookError("an .xlsm holds macros, and this workbook has none to write into it "
                            "(Excel refuses an .xlsm without them)", where=str(target),
                            hint="write an .xlsx (-o NAME.xlsx)")
    if vba is not None and target.suffix.lower() != ".xlsm":
        warnings.append(f"the macros of {path.name} are not copied into {target.name} (an .xlsx "
                        f"holds no macros)")
    if in_place:
        foreign = [f for f in model.foreign if not (f == MACROS and vba is not None)]
        if foreign:
            raise WorkbookError(
                "holds things xlsim would not write again: " + "; ".join(foreign),
                where=str(path), hint="use -o OUT.xlsx to write the computed model to a new "
                                      "file and keep this one as it is")
        lock = lock_file_of(path)
        if lock is not None:
            raise WorkbookError(f"is open in a spreadsheet program (lock file {lock.name})",
                                where=str(path), hint="close it there first, or use -o OUT.xlsx")
    elif target.exists():
        lock = lock_file_of(target)
        if lock is not None:
            raise WorkbookError(f"is open in a spreadsheet program (lock file {lock.name})",
                                where=str(target), hint="close it there first")
    warnings += stale_temp_files(target)
    model, result, resizing = evaluate_model(model, resize=resize)
    saved = None
    if backup and target.exists():  # the file about to be replaced, in place or at -o
        saved = backup_path_of(target)
        atomic_write(saved, lambda tmp: shutil.copyfile(target, tmp),
                     suffix=target.suffix.lower())
    write(model, result, target, vba)
    return ComputeReport(model, result, target, resizing, saved, warnings + list(result.warnings))
