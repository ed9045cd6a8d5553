"""Write a model workbook with XlsxWriter: live formulas, each with the engine's value cached.

The computed sheets' formula blocks (~10**5 cells) are written as sheet XML directly
(:class:`BlockCells`), not through XlsxWriter's cell table.

One writer for every powertrain: it writes the workbook its model's declaration
(``model.layout``, a :class:`xlsim.workbook.layout.Layout`: the BEV's or the ICV's) lays out.
Knows no physics: every formula comes from the declaration, every cached value from the engine's
:class:`~xlsim.core.result.Result` through the model (:class:`xlsim.workbook.model.BookValues`;
for the lookup helper columns, the lookup arithmetic the layout declares).
"""

from __future__ import annotations

import contextlib
import math

from pathlib import Path

import numpy as np

from ..core.result import Result
from . import layout as L
from .model import BookValues, calc_rows, cycle_columns, padded_cycle  # noqa: F401 - its API


def _num(x):
    """A cached value for XlsxWriter: float, or the Excel text for undefined values."""
    if x is None:
        return None
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    x = float(x)
    return x if math.isfinite(x) else None  # never NaN or inf in a cell (MODEL.md 10)


class Formats:
    def __init__(self, wb):
        self.title = wb.add_format({"bold": True, "font_size": 13})
        self.head = wb.add_format({"bold": True, "bg_color": "#DDEBF7", "border": 1,
                                   "text_wrap": True, "valign": "top"})
        self.note = wb.add_format({"italic": True, "font_color": "#555555", "text_wrap": True,
                                   "valign": "top", "font_size": 9})
        self.group = wb.add_format({"bold": True, "bg_color": "#F2F2F2"})
        self.input = wb.add_format({"bg_color": "#FFF2CC", "border": 1})
        self.derived = wb.add_format({"bg_color": "#E2EFDA", "border": 1})
        self.num = wb.add_format({"num_format": "0.000000"})
        self.gen = wb.add_format({})
        self.bad = wb.add_format({"bg_color": "#FF7C80", "font_color": "#7F0000", "bold": True})
        """Conditional format of a failed check (red fill, dark red bold text)."""


def write_workbook(path: str | Path, model: BookValues, result: Result, baseline,
                   vba_project: bytes | None = None, blocks: dict | None = None) -> None:
    """Write the whole model workbook to ``path`` (a new file; the caller makes it atomic), as
    its declaration ``model.layout`` lays it out (BEV or ICV).

    ``result`` is the engine's run of ``model`` (its parameters, chosen cycle and mode) and
    ``baseline`` the baseline vehicle's 0-60 run (Accel's right block). ``vba_project`` is the
    ``xl/vbaProject.bin`` of an .xlsm whose macros are to be kept. ``blocks``: see
    :func:`new_xlsx` (compute's generated workbook leaves the formula blocks out).
    """
    lay = model.layout
    wb, fm = new_xlsx(path, vba_project, blocks)
    names = dict(lay.defined_names_fixed())
    n_rows = calc_rows(model)
    _write_inputs(wb, fm, lay, model)
    names.update(write_cycles_sheet(wb, fm, model))
    maps, battery = model.tables()
    for sheet, mp in zip(lay.map_sheets, maps):
        names.update(write_map_sheet(wb, fm, sheet, mp))
    if lay.battery_sheet:
        names.update(_write_battery(wb, fm, battery))
    ctx = model.context()
    _write_calc(wb, fm, lay, model.per_second(result), ctx)
    _write_accel(wb, fm, lay, result.acceleration, baseline, ctx)
    _write_results(wb, fm, lay, model, result, baseline, n_rows)
    for name, ref in names.items():
        wb.define_name(name, "=" + ref)
    wb.set_properties({"title": lay.properties[0], "comments": lay.properties[1]})
    close_xlsx(wb, fm)


def new_xlsx(path, vba_project: bytes | None = None, blocks: dict | None = None):
    """A new XlsxWriter workbook for ``path`` (texts stay texts, NaN is #N/A) with xlsim's formats,
    and the VBA project of an .xlsm whose macros are kept: ``(workbook, formats)``; finish it
    with :func:`close_xlsx`.

    The formula blocks of the computed sheets (:func:`write_block`: ~10**5 cells) do not go
    through XlsxWriter's cell table: they are written straight as sheet XML
    (:class:`BlockCells`, formula text from the layout, cached values from the engine). With
    ``blocks`` (a dict) they are left there, by sheet name, for ``xlsim compute`` to patch into
    the user's package; without, :func:`close_xlsx` splices them into the file it writes. A
    ``blocks`` with a ``sheets`` attribute (:class:`xlsim.workbook.package.GeneratedBlocks`)
    asks for the cells of those sheets only (the others are added empty).
    """
    import io

    import xlsxwriter  # here, not at the top: audit uses this module's expected cells only

    fm_blocks = {} if blocks is None else blocks  # blocks.sheets: see _unused
    if blocks is None:
        target = io.BytesIO()  # spliced, then written to ``path`` (close_xlsx)
    else:  # compute's generated workbook: a file, or an open binary file (compute: in memory)
        target = path if hasattr(path, "write") else str(path)
    wb = xlsxwriter.Workbook(target, {"strings_to_numbers": False, "strings_to_formulas": False,
                                      "strings_to_urls": False, "nan_inf_to_errors": True})
    if vba_project is not None:
        wb.add_vba_project(io.BytesIO(vba_project), is_stream=True)
    fm = Formats(wb)
    fm.blocks = fm_blocks
    fm.splice_to = None if blocks is not None else (Path(path), target)
    return wb, fm


def close_xlsx(wb, fm) -> None:
    """Close a workbook of :func:`new_xlsx`: XlsxWriter's parts, then (for a workbook written
    whole) the formula blocks spliced into their sheets (:func:`xlsim.workbook.package.
    splice_blocks`)."""
    if fm.splice_to is None:
        wb.close()
        return
    from .package import splice_blocks

    path, buffer = fm.splice_to
    with uncompressed_xlsxwriter():  # its parts are inflated once more right away
        wb.close()
    splice_blocks(buffer, path, fm.blocks)


@contextlib.contextmanager
def uncompressed_xlsxwriter():
    """XlsxWriter stores its parts without compressing them while a workbook that is read once,
    right away, is written (compute's generated workbook, a new workbook before its formula
    blocks are spliced in). Has no effect if XlsxWriter stops naming ZIP_DEFLATED in its
    module."""
    import zipfile

    import xlsxwriter.workbook as xw

    if getattr(xw, "ZIP_DEFLATED", None) != zipfile.ZIP_DEFLATED:
        yield
        return
    xw.ZIP_DEFLATED = zipfile.ZIP_STORED
    try:
        yield
    finally:
        xw.ZIP_DEFLATED = zipfile.ZIP_DEFLATED


# -- Inputs -----------------------------------------------------------------------------------------
def write_input_sheet(wb, fm, title: str, note: str, input_layout, values: dict,
                      derived: dict):
    """The Inputs sheet: one row per entry of ``input_layout`` ((heading, None) or (None,
    InputRow)); ``values[name]`` for the typed rows (param, run, resize, info: a number, a text or
    None), constants from the layout, derived rows as formulas caching ``derived[name]``."""
    ws = wb.add_worksheet(L.INPUTS)
    ws.write(0, 0, title, fm.title)
    ws.write(1, 0, note, fm.note)
    for c, h in enumerate(L.INPUTS_COLUMNS):
        ws.write(L.INPUTS_HEADER_ROW, c, h, fm.head)
    ws.set_column(0, 0, 34)
    ws.set_column(1, 1, 14)
    ws.set_column(2, 4, 10)
    ws.set_column(5, 5, 70)
    ws.set_column(6, 6, 22)
    ws.set_column(L.INPUT_CHECK_COL, L.INPUT_CHECK_COL, 8)
    r = L.INPUTS_HEADER_ROW + 1
    for heading, row in input_layout:
        if row is None:
            ws.write(r, 0, heading, fm.group)
            r += 1
            continue
        ws.write(r, 0, row.name)
        if row.check:
            write_input_check(ws, fm, r, row)
        if row.kind == "constant":
            ws.write_number(r, 1, row.default, fm.input)
        elif row.kind == "derived":
            ws.write_formula(r, 1, row.formula, fm.derived, _num(derived[row.name]))
        else:
            value = values[row.name]
            if isinstance(value, str):
                ws.write_string(r, 1, value, fm.input)
            else:
                _write_value(ws, r, 1, value, fm.input)
            if row.choices:  # a word parameter (step_rule): its words as a drop-down list
                list_validation(ws, r, row, list(row.choices))
        for c, text in ((2, row.unit), (3, row.symbol), (4, row.section), (5, row.description),
                        (6, row.valid)):
            if text:
                ws.write_string(r, c, text)
        r += 1
    ws.freeze_panes(L.INPUTS_HEADER_ROW + 1, 1)
    ws.activate()
    return ws


INPUT_CHECK_TEXT = "=IFERROR({check},FALSE)"
"""Formula of an Inputs check cell (column H): TRUE when the value on its row is valid."""


def _validation_texts(row) -> dict:
    """Input message (unit and meaning) and stop alert of a data validation, in Excel's limits
    (title 32, message 255 characters)."""
    unit = f" ({row.unit})" if row.unit and row.unit != "-" else ""
    meaning = f"{row.description}{unit}. Valid: {row.valid}."
    return {"input_title": row.name[:32], "input_message": meaning[:255],
            "error_type": "stop", "error_title": f"{row.name} not valid"[:32],
            "error_message": f"{row.name}: expected {row.valid}"[:255]}


def write_input_check(ws, fm, r: int, row) -> None:
    """The check of an Inputs value cell in row ``r`` (0-based): the check cell in column H
    (``=IFERROR(check, FALSE)``, caching TRUE: xlsim writes valid inputs), the value cell's data
    validation (``row.entry``: the cell's own number and range) with an input message and a stop
    alert, and a red fill on both cells while the check is FALSE."""
    ws.write_formula(r, L.INPUT_CHECK_COL, INPUT_CHECK_TEXT.format(check=row.check),
                     fm.derived, True)
    if row.entry:
        ref = L.cell(r, L.INPUT_VALUE_COL, True)
        ws.data_validation(r, L.INPUT_VALUE_COL, r, L.INPUT_VALUE_COL,
                           {"validate": "custom", "value": "=" + row.entry.replace("{x}", ref),
                            "ignore_blank": True, **_validation_texts(row)})
    ws.conditional_format(r, L.INPUT_VALUE_COL, r, L.INPUT_CHECK_COL, {
        "type": "formula", "criteria": f"={L.cell(r, L.INPUT_CHECK_COL, True)}=FALSE",
        "format": fm.bad, "stop_if_true": True})


def list_validation(ws, row0: int, row, source) -> None:
    """A drop-down list on an Inputs value cell (``source``: a list or a ``=range``), stop alert."""
    ws.data_validation(row0, L.INPUT_VALUE_COL, row0, L.INPUT_VALUE_COL,
                       {"validate": "list", "source": source, **_validation_texts(row)})


def cycle_name_validation(ws, lay: L.Layout, model) -> None:
    """The cycle_name cell's drop-down list: the names in Cycles row 1 (spare columns included)."""
    n_cols = len(cycle_columns(model)) + L.CYCLES_SPARE_COLUMNS
    list_validation(ws, lay.input_row_of["cycle_name"], lay.input_rows["cycle_name"], "=" + L.area(
        L.CYCLES, 0, L.CYCLES_FIRST_COL, 0, L.CYCLES_FIRST_COL + n_cols - 1))


def input_values(model, input_rows: dict) -> dict:
    """The typed Inputs cells of a workbook model (BEV or ICV): parameters from ``model.params``,
    run and resizing rows from the model's attributes of the same name (``run_mode``: its mode),
    data-table sources from ``model.sources``."""
    values = {}
    for name, row in input_rows.items():
        if row.kind == "param":
            values[name] = getattr(model.params, name)
        elif row.kind in ("run", "resize"):
            values[name] = getattr(model, "mode" if name == "run_mode" else name)
        elif row.kind == "info":
            values[name] = str(model.sources.get(name, row.default))
    return values


def _write_inputs(wb, fm, lay: L.Layout, model) -> None:
    ws = write_input_sheet(wb, fm, lay.inputs_title, lay.inputs_note, lay.input_layout,
                           input_values(model, lay.input_rows), model.derived_values())
    for name, words in lay.list_inputs:
        list_validation(ws, lay.input_row_of[name], lay.input_rows[name], list(words))
    cycle_name_validation(ws, lay, model)


def _write_value(ws, r, c, value, fmt):
    if value is None:
        ws.write_blank(r, c, None, fmt)
    else:
        ws.write_number(r, c, float(value), fmt)


# -- Cycles and data sheets --------------------------------------------------------------------
def write_cycles_sheet(wb, fm, model) -> dict[str, str]:
    ws = wb.add_worksheet(L.CYCLES)
    cols = cycle_columns(model)
    n_max = max(v.size for *_, v in cols)
    last = L.CYCLES_FIRST_COL + len(cols) + L.CYCLES_SPARE_COLUMNS - 1
    last_row = L.CYCLES_FIRST_DATA_ROW + n_max  # one row more than Calc: see cycle_length_s
    names = {"cycle_names": L.area(L.CYCLES, 0, L.CYCLES_FIRST_COL, 0, last),
             "cycle_data": L.area(L.CYCLES, L.CYCLES_FIRST_DATA_ROW, L.CYCLES_FIRST_COL,
                                  last_row, last)}
    if _unused(fm, ws):
        return names
    ws.write(L.CYCLES_NAME_ROW, 0, "t (s)", fm.head)
    ws.write(L.CYCLES_UNIT_ROW, 0, "cycle ->", fm.head)
    ws.write(L.CYCLES_SOURCE_ROW, 0, "source", fm.head)
    ws.write_column(L.CYCLES_FIRST_DATA_ROW, 0, list(range(n_max)))
    for j, (name, unit, source, values) in enumerate(cols):
        c = L.CYCLES_FIRST_COL + j
        ws.write_string(L.CYCLES_NAME_ROW, c, name, fm.head)
        ws.write_string(L.CYCLES_UNIT_ROW, c, unit, fm.head)
        ws.write_string(L.CYCLES_SOURCE_ROW, c, _short_source(source), fm.note)
        ws.write_column(L.CYCLES_FIRST_DATA_ROW, c, [float(x) for x in values])
    for c in range(L.CYCLES_FIRST_COL + len(cols), last + 1):
        ws.write_string(L.CYCLES_SOURCE_ROW, c, "(room for your own cycle: name in row 1, "
                                                "v (m/s) in row 2, speeds from row 4 at 1 s)",
                        fm.note)
    ws.set_column(0, last, 14)
    ws.freeze_panes(L.CYCLES_FIRST_DATA_ROW, 1)
    return names


def _unused(fm, ws) -> bool:
    """True if the cells of sheet ``ws`` are not wanted: compute's generated workbook (see
    :func:`new_xlsx`) needs only the sheets it patches (``blocks.sheets``); the input sheets
    stay empty there (their defined names are still written)."""
    wanted = getattr(fm.blocks, "sheets", None)
    return wanted is not None and ws.name not in wanted


def _short_source(source: str) -> str:
    source = str(source)
    return source if len(source) <= 120 else "..." + source[-117:]


def _write_matrix(ws, fm, r0: int, corner: str, col_axis, row_axis, table) -> None:
    """A table with its column axis in row ``r0`` (from column B) and row axis in column A."""
    ws.write_string(r0, 0, corner, fm.head)
    ws.write_row(r0, 1, [float(x) for x in col_axis], fm.head)
    for i, y in enumerate(row_axis):
        ws.write_number(r0 + 1 + i, 0, float(y), fm.head)
        ws.write_row(r0 + 1 + i, 1, [float(x) for x in table[i]])


def write_map_sheet(wb, fm, sheet: L.MapSheet, mp) -> dict[str, str]:
    ws = wb.add_worksheet(sheet.sheet)
    if _unused(fm, ws):
        return sheet.names(mp.torque_Nm.size, mp.speed_rpm.size, mp.max_torque_speed_rpm.size)
    ws.write(0, 0, sheet.title, fm.title)
    ws.write(1, 0, f"source: {mp.name}", fm.note)
    r0 = L.MAP_AXIS_ROW
    _write_matrix(ws, fm, r0, "T (N m) \\ n (rpm)", mp.speed_rpm, mp.torque_Nm, mp.efficiency)
    cc = 1 + mp.speed_rpm.size + L.MAP_CURVE_GAP
    ws.write_string(r0, cc, "n (rpm)", fm.head)
    ws.write_string(r0, cc + 1, "T_max (N m)", fm.head)
    ws.write_column(r0 + 1, cc, [float(x) for x in mp.max_torque_speed_rpm])
    ws.write_column(r0 + 1, cc + 1, [float(x) for x in mp.max_torque_Nm])
    ws.set_column(0, 0, 16)
    ws.freeze_panes(r0 + 1, 1)
    return sheet.names(mp.torque_Nm.size, mp.speed_rpm.size, mp.max_torque_speed_rpm.size)


def _write_battery(wb, fm, table) -> dict[str, str]:
    ws = wb.add_worksheet(L.BATTERY)
    if _unused(fm, ws):
        return L.battery_names(table.power_W.size, table.soc.size)
    ws.write(0, 0, "Battery voltage drop / over-potential dV (V) by battery power |P| (rows, W) "
                   "and state of charge (columns) (paper 2.5)", fm.title)
    ws.write(1, 0, f"source: {table.name}", fm.note)
    r0 = L.BATTERY_AXIS_ROW
    _write_matrix(ws, fm, r0, "|P| (W) \\ SOC", table.soc, table.power_W, table.voltage_drop_V)
    ws.set_column(0, 0, 16)
    return L.battery_names(table.power_W.size, table.soc.size)


# -- computed sheets -----------------------------------------------------------------------------
def column_values(columns, engine: dict, ctx) -> list[np.ndarray]:
    out = []
    for c in columns:
        if c.result_key is not None:
            out.append(np.asarray(engine[c.result_key], dtype=float))
        else:
            out.append(np.asarray(c.value(engine, ctx), dtype=float))
    return out


def write_block(ws, fm, columns, col_of, values, first_row0, n, col_offset=0, header_row0=0):
    for j, c in enumerate(columns):
        col = col_offset + j
        ws.write_string(header_row0, col, c.header, fm.head)
        ws.write_string(header_row0 + 1, col, f"{c.section} {c.description}", fm.note)
    for j, c in enumerate(columns):
        col = col_offset + j
        rest = L.compile_template(c.formula, col_of, col_offset)
        first = L.compile_template(c.first, col_of, col_offset) if c.first else rest
        # NaN (or inf, which the engine refuses to produce: MODEL.md 10) shows #N/A
        arr = np.asarray(values[j])
        vals = arr.tolist()
        if arr.dtype.kind == "f":
            for i in np.flatnonzero(~np.isfinite(arr)).tolist():
                vals[i] = "#N/A"
        else:
            vals = ["#N/A" if isinstance(v, float) and not math.isfinite(v) else v for v in vals]
        _write_formula_column(ws, col, first_row0, n, first, rest, vals,
                              getattr(fm, "blocks", None), arr if arr.dtype.kind == "f" else None)


def _write_formula_column(ws, col, first_row0, n, first, rest, vals, blocks=None, floats=None):
    """Write one column of formulas (no format) with cached values.

    Fast path: XlsxWriter's ``write_formula`` re-scans every formula for Excel 2010+ "future"
    functions; a column's formulas differ only in row numbers, so the scan is done once per
    template, and the cells go straight into ``blocks[sheet]`` (:class:`BlockCells`, sheet XML
    text) with the sheet's dimension extended over them. Falls back to ``write_formula`` if
    XlsxWriter's internals differ or the template would be rewritten (a future function).
    """
    from xlsxwriter import worksheet as xw_ws

    fast = blocks is not None and hasattr(ws, "_check_dimensions")
    if fast:
        for fn in {first, rest}:
            sample = fn(first_row0 + 1)
            if (xw_ws._has_dynamic_function(sample) or ws._prepare_formula(sample) != sample[1:]):
                fast = False
    if not fast:
        for i in range(n):
            row0 = first_row0 + i
            ws.write_formula(row0, col, (first if i == 0 else rest)(row0), None, vals[i])
        return
    ws._check_dimensions(first_row0, col)
    ws._check_dimensions(first_row0 + n - 1, col)
    block = blocks.get(ws.name)
    if block is None:
        block = blocks[ws.name] = BlockCells()
    block.add_column(col, first_row0, n, first, rest, vals, floats)


_FORMULA_ERRORS = frozenset(("#DIV/0!", "#N/A", "#NAME?", "#NULL!", "#NUM!", "#REF!", "#VALUE!"))


def _xml_text(text: str) -> str:
    return text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")


def _xml_format(fn) -> str | None:
    """The formula text (without ``=``) of a :func:`layout.compile_template` function as XML
    text for ``str.format(row0 + 1, row0)``; None if ``fn`` carries no parts."""
    parts = getattr(fn, "parts", None)
    if parts is None or any(not isinstance(p, str) and p[1] not in (0, -1) for p in parts):
        return None
    text = "".join(_xml_text(p).replace("{", "{{").replace("}", "}}") if isinstance(p, str)
                   else p[0] + ("{0}" if p[1] == 0 else "{1}") for p in parts)
    return text[1:] if text.startswith("=") else None


class BlockCells:
    """Formula cells of a computed sheet's block as sheet XML, by column: ``columns`` holds
    ``(col0, first_row0, letters, rests)``, the cell of row ``first_row0 + i`` being
    ``'<c r="' + letters + str(first_row0 + i + 1) + '"' + style + rests[i]`` (``style`` the
    `` s="..."`` attribute, empty for none). The XML is what XlsxWriter writes for the same
    formula and cached value (a number; ``t="e"`` for an error text, ``t="b"``, ``t="str"``)."""

    def __init__(self):
        self.columns: list[tuple] = []
        self.r0 = self.c0 = 10 ** 9
        self.r1 = self.c1 = -1

    def add_column(self, col: int, first_row0: int, n: int, first, rest, vals,
                   floats=None) -> None:
        """Column ``col`` from row ``first_row0``: ``n`` formulas (``first`` for the first row,
        then ``rest``: :func:`layout.compile_template` functions) caching ``vals``; ``floats``:
        ``vals`` as a float64 array, if they came from one (their text is then made once per
        distinct value)."""
        fmt = _xml_format(rest)
        rows = range(first_row0, first_row0 + n)
        if fmt is not None:  # the formula and its (float) value, joined from the column's pieces
            rests = _column_rests("><f>" + fmt + "</f><v>{2}</v></c>", first_row0, n, vals,
                                  floats)
            redo = [i for i, v in enumerate(vals[:n]) if i == 0 or v.__class__ is not float]
        else:
            rests, redo = [None] * n, range(n)
        for i in redo:  # the first row (its own template), values that are not floats
            r = rows[i]
            text = (fmt.format(r + 1, r) if fmt is not None and i else
                    _xml_text((rest if i else first)(r)[1:]))
            rests[i] = _cell_rest(text, vals[i])
        self.columns.append((col, first_row0, L.col_letter(col), rests))
        self.r0, self.r1 = min(self.r0, first_row0), max(self.r1, first_row0 + n - 1)
        self.c0, self.c1 = min(self.c0, col), max(self.c1, col)

    def iter_rows(self):
        """``(row0, cols, letters, rests)`` of each row, in order: the row's columns (left to
        right), their letters and the rest of each cell's XML."""
        bands: dict = {}
        for col, r0, letters, rests in sorted(self.columns, key=lambda t: t[0]):
            bands.setdefault((r0, len(rests)), []).append((col, letters, rests))
        if len(bands) == 1:  # every column over the same rows (Calc; Accel's two blocks)
            (r0, _n), band = next(iter(bands.items()))
            cols = [b[0] for b in band]
            letters = [b[1] for b in band]
            for i, rests in enumerate(zip(*[b[2] for b in band])):
                yield r0 + i, cols, letters, rests
            return
        rows: dict[int, list] = {}
        for (r0, _n), band in bands.items():
            for col, letters, rests in band:
                for i, rest in enumerate(rests):
                    rows.setdefault(r0 + i, []).append((col, letters, rest))
        for r in sorted(rows):
            cells = sorted(rows[r], key=lambda t: t[0])
            yield r, [c[0] for c in cells], [c[1] for c in cells], tuple(c[2] for c in cells)


_ROW_TEXT: list[str] = []
"""``str(k)`` for k = 0, 1, ...: the row numbers' text, shared by every column."""


def _row_texts(stop: int) -> list[str]:
    if len(_ROW_TEXT) < stop:
        _ROW_TEXT.extend(map(str, range(len(_ROW_TEXT), stop)))
    return _ROW_TEXT


def float_texts(vals, floats=None) -> list[str]:
    """``repr(v)`` of each float ``v`` of ``vals`` (what the sheet caches: the shortest text that
    reads back as the same double), made once per distinct value: a Calc column holds a value
    about three times on average (standstill, constant parameters). ``floats``: ``vals`` as a
    float64 array, whose bit patterns are the distinct values (0.0 and -0.0 apart); without it,
    or for values that are not floats (their text is made by the caller), each value's own."""
    if floats is None or floats.dtype != np.float64 or floats.shape != (len(vals),):
        return [v.__repr__() if v.__class__ is float else "" for v in vals]
    bits, where = np.unique(np.ascontiguousarray(floats).view(np.uint64), return_inverse=True)
    texts = np.array(list(map(float.__repr__, bits.view(np.float64).tolist())), dtype=object)
    return texts[where.reshape(-1)].tolist()


def _column_rests(whole: str, first_row0: int, n: int, vals, floats=None) -> list[str]:
    """``whole.format(r + 1, r, text(v))`` for each row ``r`` from ``first_row0`` and its value
    ``v`` (``text``: :func:`float_texts`), without a format call per cell: the template's literal
    pieces and the columns of row numbers and values are zipped and joined."""
    import itertools
    from string import Formatter

    rows = _row_texts(first_row0 + n + 1)
    fields = {"0": rows[first_row0 + 1:first_row0 + n + 1], "1": rows[first_row0:first_row0 + n],
              "2": float_texts(vals[:n], None if floats is None else floats[:n])}
    pieces = []
    for literal, name, spec, conversion in Formatter().parse(whole):
        if literal:
            pieces.append(itertools.repeat(literal, n))
        if name is not None:
            if name not in fields or spec or conversion:
                raise ValueError(f"unexpected field {{{name}}} in a cell template")
            pieces.append(fields[name])
    return list(map("".join, zip(*pieces)))


def _cell_rest(text: str, v) -> str:
    """The rest of a formula cell's XML after its reference and style (XlsxWriter's types)."""
    if v.__class__ is float:
        return f"><f>{text}</f><v>{v!r}</v></c>"
    if isinstance(v, bool):
        return f' t="b"><f>{text}</f><v>{int(v)}</v></c>'
    if isinstance(v, str) and v:
        t = "e" if v in _FORMULA_ERRORS else "str"
        return f' t="{t}"><f>{text}</f><v>{_xml_text(v)}</v></c>'
    return f"><f>{text}</f><v>{'' if v is None else v}</v></c>"


def _write_calc(wb, fm, lay: L.Layout, per_second: dict, ctx):
    ws = wb.add_worksheet(L.CALC)
    values = column_values(lay.calc_columns, per_second, ctx)
    write_block(ws, fm, lay.calc_columns, lay.calc_col_of, values, L.CALC_FIRST_ROW,
                per_second["t_s"].size)
    ws.set_row(1, 60)
    ws.set_column(0, len(lay.calc_columns) - 1, lay.calc_width)
    ws.freeze_panes(L.CALC_FIRST_ROW, 2)


def _acc_dict(lay: L.Layout, acc) -> dict[str, np.ndarray]:
    return {f: getattr(acc, f) for f in lay.accel_keys}


def _accel_blocks(lay: L.Layout, acc, baseline):
    """(columns, the run's fields, first column) of Accel's two blocks."""
    return ((lay.accel_columns, _acc_dict(lay, acc), 0),
            (lay.base_columns, _acc_dict(lay, baseline), lay.base_first_col))


def _write_accel(wb, fm, lay: L.Layout, acc, baseline, ctx):
    ws = wb.add_worksheet(L.ACCEL)
    ws.write(0, 0, lay.accel_titles[0], fm.title)
    ws.write(0, lay.base_first_col, lay.accel_titles[1], fm.title)
    for cols, a, off in _accel_blocks(lay, acc, baseline):
        write_block(ws, fm, cols, lay.accel_col_of, column_values(cols, a, ctx),
                    L.ACCEL_FIRST_ROW, L.ACCEL_ROWS, off, header_row0=1)
    ws.set_row(2, 45)
    ws.set_column(0, lay.base_first_col + len(lay.base_columns), lay.accel_width)
    ws.freeze_panes(L.ACCEL_FIRST_ROW, 1)


def write_results_sheet(wb, fm, title: tuple[str, str], rows, col_of: dict, ranges: dict,
                        value_of) -> None:
    """The Results sheet: ``title`` (formula, the text it shows), ``rows`` ((heading, None) or
    (None, ResultRow)), each a formula over ``ranges`` (gated by ``r_results_ok``:
    :func:`layout.result_formula`) caching ``value_of(row)`` (a number, a bool or the text the
    formula shows). A failed check is red: the message, the check cells and every #N/A."""
    ws = wb.add_worksheet(L.RESULTS)
    ws.write_formula(0, 0, title[0], fm.title, title[1])
    for c, h in enumerate(L.RESULTS_COLUMNS):
        ws.write(L.RESULTS_HEADER_ROW, c, h, fm.head)
    r = L.RESULTS_HEADER_ROW + 1
    for heading, row in rows:
        if row is None:
            if heading:
                ws.write(r, 0, heading, fm.group)
            r += 1
            continue
        value = value_of(row)
        formula = L.result_formula(row, col_of, ranges)
        ws.write_string(r, 0, row.key)
        ws.write_formula(r, 1, formula, fm.derived, _num(value) if not isinstance(value, str)
                         else value)
        if row.key == "message":
            bad = f'={L.cell(r, 1, True)}<>"ok"'
        elif row.key.endswith("_ok"):
            bad = f"={L.cell(r, 1, True)}=FALSE"
        else:
            bad = f"=ISNA({L.cell(r, 1, True)})"
        ws.conditional_format(r, 0, r, 1, {"type": "formula", "criteria": bad, "format": fm.bad})
        for c, text in ((2, row.unit), (3, row.symbol), (4, row.section), (5, row.description)):
            if text:
                ws.write_string(r, c, text)
        r += 1
    ws.set_column(0, 0, 28)
    ws.set_column(1, 1, 16)
    ws.set_column(5, 5, 80)


def _result_value(row, result: Result, helpers: dict):
    """The engine's value of a Results row (summary key, or helper), or the text shown for None."""
    v = result.summary[row.result_key] if row.result_key else helpers[row.key]
    return row.none_text if v is None else v


def _write_results(wb, fm, lay: L.Layout, model, result: Result, baseline, n_rows: int):
    helpers = model.result_helpers(result, baseline)
    write_results_sheet(
        wb, fm, (lay.results_title, model.results_title_text()), lay.results_rows(),
        lay.calc_col_of, lay.result_ranges(n_rows),
        lambda row: _result_value(row, result, helpers))


def expected_block(out: dict, sheet: str, values, first_row0: int, rows: int, off: int) -> None:
    """Cells of a block of columns (one array per column) into ``out``; NaN is "#N/A"."""
    for j, vals in enumerate(values):
        for i in range(rows):
            v = float(vals[i])
            out[(sheet, L.cell(first_row0 + i, off + j))] = "#N/A" if v != v else v


def expected_inputs(out: dict, input_rows: dict, row_of: dict, derived: dict) -> None:
    """The Inputs formula cells into ``out``: derived values, and TRUE in every check cell."""
    for name, row in input_rows.items():
        r = row_of[name]
        if row.kind == "derived":
            out[(L.INPUTS, L.cell(r, L.INPUT_VALUE_COL))] = derived[name]
        if row.check:
            out[(L.INPUTS, L.cell(r, L.INPUT_CHECK_COL))] = True


def expected_cells(model: BookValues, result: Result, baseline) -> dict[tuple[str, str], object]:
    """Every formula cell xlsim writes (BEV or ICV: ``model.layout``), with the value the engine
    says it must have.

    The same values the writer caches; the audit compares an independent recalculation with them.
    Undefined values are the text the formula shows ("n/a", "not reached", "#N/A").
    """
    lay = model.layout
    out: dict[tuple[str, str], object] = {}
    expected_inputs(out, lay.input_rows, lay.input_row_of, model.derived_values())
    ctx = model.context()
    per_second = model.per_second(result)
    expected_block(out, L.CALC, column_values(lay.calc_columns, per_second, ctx),
                   L.CALC_FIRST_ROW, per_second["t_s"].size, 0)
    for cols, a, off in _accel_blocks(lay, result.acceleration, baseline):
        expected_block(out, L.ACCEL, column_values(cols, a, ctx), L.ACCEL_FIRST_ROW,
                       L.ACCEL_ROWS, off)
    helpers = model.result_helpers(result, baseline)
    out[(L.RESULTS, "A1")] = model.results_title_text()
    rows = {r.key: r for _, r in lay.results_rows() if r is not None}
    for key, row0 in lay.result_row_of.items():
        out[(L.RESULTS, L.cell(row0, L.RESULT_VALUE_COL))] = _result_value(rows[key], result,
                                                                           helpers)
    return out
