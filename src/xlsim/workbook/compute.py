"""``xlsim new`` and ``xlsim compute``: read -> (resize) -> simulate -> write, atomically.

The user's workbook is their data: it is replaced only by a complete new file (written beside it,
flushed to disk, then renamed over it), after a backup copy, and only when it holds nothing xlsim
would not write again; otherwise compute refuses and says to use ``-o``.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

from ..cycles import Cycle, bundled_cycles, load_cycle
from ..errors import WorkbookError
from ..presets import get_preset
from ..result import Result
from ..simulate import Resizing, VehicleData, acceleration_for, resize_motor, simulate
from .model import WorkbookModel
from .reader import lock_file_of, read_workbook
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


def atomic_write(target: Path, write, suffix: str = ".xlsx") -> None:
    """Call ``write(tmp_path)`` for a temporary file beside ``target``, fsync it, rename it over
    ``target``. On any error the temporary file is removed and ``target`` is untouched."""
    target = Path(target)
    folder = target.parent if str(target.parent) else Path(".")
    if not folder.is_dir():
        raise WorkbookError("the folder does not exist", where=str(folder))
    fd, tmp = tempfile.mkstemp(prefix=f".{target.stem}.", suffix=".tmp" + suffix, dir=folder)
    os.close(fd)
    try:
        write(Path(tmp))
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
        try:
            dfd = os.open(folder, os.O_RDONLY)
            try:
                os.fsync(dfd)
            finally:
                os.close(dfd)
        except OSError:
            pass
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


def _check_output_path(out: Path) -> Path:
    out = Path(out)
    if out.suffix.lower() not in WORKBOOK_SUFFIXES:
        raise WorkbookError(f"the output must be an .xlsx (or .xlsm) file, got {out.name!r}",
                            where=str(out))
    if out.is_dir():
        raise WorkbookError("is a folder, expected a file name", where=str(out))
    return out


def build_model(preset: str = "compact", cycle: str = "udds", mode: str = "cd",
                extra_cycles: list[Cycle] | None = None,
                data: VehicleData | None = None, overrides: dict | None = None) -> WorkbookModel:
    """A new model: a preset, all bundled cycles (and ``extra_cycles``), the chosen cycle."""
    pre = get_preset(preset)
    params = pre.parameters(**(overrides or {}))
    cycles = {name: load_cycle(name) for name in bundled_cycles()}
    for c in extra_cycles or []:
        cycles[c.name] = c
    if cycle not in cycles:
        chosen = load_cycle(cycle)
        cycles[chosen.name] = chosen
        cycle = chosen.name
    if data is None:
        data = VehicleData.load(None, None, pre.battery_table)
    sources = {"motor_map_source": data.motor.name, "generator_map_source": data.generator.name,
               "battery_table_source": data.battery.name}
    return WorkbookModel(params, cycle, mode, cycles, data, sources=sources)


def evaluate(model: WorkbookModel, resize: bool = True) -> tuple[WorkbookModel, Result,
                                                                   Resizing | None]:
    """Resize the motor if the model asks for it, then run the engine on the chosen cycle."""
    resizing = None
    if resize and model.wants_resizing:
        changed = model.params
        resizing = resize_motor(changed, model.data.motor, baseline=model.baseline_params(),
                                target_t_0_60_s=model.target_t_0_60_s)
        old = changed.motor_torque_scale
        if abs(resizing.torque_scale - old) > 1e-12 * max(1.0, abs(old)):
            model.motor_torque_scale_before_resize = old
        model.params = changed.replace(motor_torque_scale=resizing.torque_scale)
    result = simulate(model.params, model.cycle, model.data, model.mode)
    return model, result, resizing


def write_model(model: WorkbookModel, result: Result, target: Path,
                vba_project: bytes | None = None) -> None:
    """Write ``model`` and its ``result`` to ``target`` atomically (with macros, for an .xlsm)."""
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


def new_workbook(path: str | Path, preset: str = "compact", cycle: str = "udds", mode: str = "cd",
                 force: bool = False, **kw) -> ComputeReport:
    """``xlsim new``: a ready model workbook for a preset and cycle."""
    path = _check_output_path(Path(path))
    if path.exists() and not force:
        raise WorkbookError("exists already: xlsim new does not overwrite a workbook",
                            where=str(path), hint="choose another name, or pass --force")
    model = build_model(preset, cycle, mode, **kw)
    model, result, _ = evaluate(model, resize=False)
    write_model(model, result, path)
    return ComputeReport(model, result, path, warnings=list(result.warnings))


def backup_path_of(path: Path) -> Path:
    """Where compute keeps the previous version: ``<stem>.backup<suffix>`` beside it."""
    return path.with_name(f"{path.stem}.backup{path.suffix}")


def compute_workbook(path: str | Path, out: str | Path | None = None, backup: bool = True,
                     resize: bool = True) -> ComputeReport:
    """``xlsim compute``: read the workbook's inputs, resize if asked, recompute, rewrite.

    In place (``out`` None) only when the workbook holds nothing xlsim would drop; the previous
    version is kept as ``<name>.backup.xlsx`` unless ``backup`` is False.
    """
    path = Path(path)
    model = read_workbook(path)
    target = _check_output_path(Path(out)) if out is not None else path
    in_place = target.resolve() == path.resolve()
    vba = _vba_project(path) if path.suffix.lower() == ".xlsm" else None
    warnings = []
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
    elif target.exists() and target.suffix.lower() != ".xlsx":
        raise WorkbookError("exists and is not an .xlsx file", where=str(target))
    model, result, resizing = evaluate(model, resize=resize)
    saved = None
    if in_place and backup:
        saved = backup_path_of(path)
        atomic_write(saved, lambda tmp: shutil.copyfile(path, tmp), suffix=path.suffix.lower())
    write_model(model, result, target, vba)
    return ComputeReport(model, result, target, resizing, saved, warnings + list(result.warnings))
