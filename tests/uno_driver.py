"""Drive LibreOffice Calc through UNO like a user (run by tests/test_uno.py with /usr/bin/python3).

    python3 uno_driver.py PROFILE_DIR SPEC.json

SPEC: {"action": "edit", "path": ..., "out": ..., "inputs": {"cycle_name": "hwfet",
"mass_kg": 1500}} opens the workbook, sets the input cells (found by their defined names, as a
user picks from the list or types), adds a chart over a Results range, a sheet "My notes" with
text, a comment on Results!A5, a red background on Results!B5, recalculates and saves as .xlsx
(filter "Calc MS Excel 2007 XML").
{"action": "read", "path": ...} opens it, recalculates every formula (calculateAll) and prints
JSON: the values of Calc and Results, and what of the user's additions it finds.

Only the standard library and LibreOffice's own ``uno`` module: this runs under the system Python.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
import uuid


def _connect(profile: str, timeout_s: float = 60.0):
    import uno

    pipe = "xlsim_" + uuid.uuid4().hex[:12]
    proc = subprocess.Popen(
        ["soffice", f"-env:UserInstallation=file://{os.path.abspath(profile)}", "--headless",
         "--invisible", "--norestore", "--nologo", "--nodefault",
         f"--accept=pipe,name={pipe};urp;StarOffice.ComponentContext"],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    local = uno.getComponentContext()
    resolver = local.ServiceManager.createInstanceWithContext(
        "com.sun.star.bridge.UnoUrlResolver", local)
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            ctx = resolver.resolve(f"uno:pipe,name={pipe};urp;StarOffice.ComponentContext")
            break
        except Exception:  # noqa: BLE001 - not up yet
            if time.monotonic() > deadline or proc.poll() is not None:
                proc.kill()
                raise SystemExit("LibreOffice did not start")
            time.sleep(0.3)
    desktop = ctx.ServiceManager.createInstanceWithContext("com.sun.star.frame.Desktop", ctx)
    return proc, desktop


def _props(**kw):
    from com.sun.star.beans import PropertyValue

    out = []
    for k, v in kw.items():
        p = PropertyValue()
        p.Name, p.Value = k, v
        out.append(p)
    return tuple(out)


def _url(path: str) -> str:
    import uno

    return uno.systemPathToFileUrl(os.path.abspath(path))


def _named_cell(doc, name: str):
    return doc.NamedRanges.getByName(name).getReferredCells().getCellByPosition(0, 0)


def edit(doc, spec: dict) -> None:
    from com.sun.star.awt import Rectangle
    from com.sun.star.table import CellAddress, CellRangeAddress

    for name, value in spec.get("inputs", {}).items():
        cell = _named_cell(doc, name)
        if isinstance(value, str):
            cell.setString(value)  # what picking from the drop-down list does
        else:
            cell.setValue(float(value))
    sheets = doc.Sheets
    results = sheets.getByName("Results")
    idx = next(i for i in range(sheets.Count) if sheets.getByIndex(i).Name == "Results")
    rng = CellRangeAddress()
    rng.Sheet, rng.StartColumn, rng.StartRow, rng.EndColumn, rng.EndRow = idx, 0, 3, 1, 9
    rect = Rectangle()
    rect.X, rect.Y, rect.Width, rect.Height = 12000, 1000, 12000, 8000
    results.Charts.addNewByName("MyChart", rect, (rng,), False, True)
    sheets.insertNewByName("My notes", sheets.Count)
    sheets.getByName("My notes").getCellByPosition(0, 0).setString("ask about the motor map")
    addr = CellAddress()
    addr.Sheet, addr.Column, addr.Row = idx, 0, 4
    results.Annotations.insertNew(addr, "my comment on this row")
    results.getCellByPosition(1, 4).CellBackColor = 0xFF0000
    doc.calculateAll()
    doc.storeToURL(_url(spec["out"]), _props(FilterName="Calc MS Excel 2007 XML",
                                             Overwrite=True))


def _values(sheet) -> dict:
    cursor = sheet.createCursor()
    cursor.gotoEndOfUsedArea(False)
    n_rows, n_cols = cursor.RangeAddress.EndRow + 1, cursor.RangeAddress.EndColumn + 1
    out = {}
    data = sheet.getCellRangeByPosition(0, 0, n_cols - 1, n_rows - 1).getDataArray()
    for r, row in enumerate(data):
        for c, v in enumerate(row):
            if v != "":
                out[f"{_col(c)}{r + 1}"] = v
    return out


def _col(c: int) -> str:
    s, n = "", c + 1
    while n:
        n, k = divmod(n - 1, 26)
        s = chr(65 + k) + s
    return s


def read(doc, spec: dict) -> dict:
    doc.calculateAll()  # LibreOffice's own recalculation of every formula
    sheets = doc.Sheets
    names = [sheets.getByIndex(i).Name for i in range(sheets.Count)]
    results = sheets.getByName("Results")
    notes = sheets.getByName("My notes").getCellByPosition(0, 0).String \
        if "My notes" in names else None
    comments = [results.Annotations.getByIndex(i).String
                for i in range(results.Annotations.Count)]
    return {
        "sheets": names,
        "charts": list(results.Charts.ElementNames),
        "notes": notes,
        "comments": comments,
        "back_color_B5": results.getCellByPosition(1, 4).CellBackColor,
        "values": {s: _values(sheets.getByName(s)) for s in ("Calc", "Results")},
        "inputs": {n: _named_cell(doc, n).getString() or _named_cell(doc, n).getValue()
                   for n in spec.get("names", [])},
    }


def main() -> None:
    profile, spec_path = sys.argv[1], sys.argv[2]
    with open(spec_path) as fh:
        spec = json.load(fh)
    proc, desktop = _connect(profile)
    try:
        doc = desktop.loadComponentFromURL(_url(spec["path"]), "_blank", 0, _props(Hidden=True))
        try:
            out = edit(doc, spec) if spec["action"] == "edit" else read(doc, spec)
        finally:
            doc.close(True)
        print(json.dumps(out or {}))
    finally:
        try:
            desktop.terminate()
        except Exception:  # noqa: BLE001 - the bridge goes down with it
            pass
        try:
            proc.wait(20)
        except subprocess.TimeoutExpired:
            proc.kill()


if __name__ == "__main__":
    main()
