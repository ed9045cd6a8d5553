"""One streaming pass over a workbook's sheet XML: cached values and formula text together.

``xlsim audit`` used to read a workbook through openpyxl three times (values, formulas, and the
recalculated copy's values), about 2 s each for the model workbook. :func:`read_cells` reads each
sheet part once with ``lxml.etree.iterparse`` (the standard library's ``ElementTree.iterparse``
when lxml is missing), entities never resolved, and returns both maps. Values follow openpyxl's
read-only reading (:func:`xlsim.workbook.recalc.read_values`): numbers as int or float as their text
is written, shared and inline strings as text, ``t="b"`` as bool, errors as their text, an empty
``<v>`` as absent; one difference: no number is turned into a date (xlsim's workbooks hold none,
and both sides of a comparison are read alike). Formulas are ``"=" + text``, shared formulas
translated to each cell as openpyxl does, array formulas included.
"""

from __future__ import annotations

import zipfile
from pathlib import Path
from typing import Iterable

from ..errors import WorkbookError

NS = "{http://schemas.openxmlformats.org/spreadsheetml/2006/main}"
_ROW, _C, _V, _F, _IS, _T, _SI = (f"{NS}row", f"{NS}c", f"{NS}v", f"{NS}f", f"{NS}is", f"{NS}t",
                                  f"{NS}si")

CellMap = dict[tuple[str, str], object]


def _iterparse(fh, tag):
    """``(event, element)`` at the end of each ``tag`` element, entities never resolved."""
    try:
        from lxml import etree
    except ImportError:  # pragma: no cover - the standard library's parser: every element
        from xml.etree import ElementTree as etree

        return ((ev, el) for ev, el in etree.iterparse(fh, events=("end",)) if el.tag == tag)
    return etree.iterparse(fh, events=("end",), tag=tag, resolve_entities=False,
                           no_network=True, huge_tree=False)


def _text_of(element) -> str:
    """The text of a rich or plain string item (``<si>``, ``<is>``): its ``<t>`` runs, phonetic
    runs (``<rPh>``) left out."""
    parts = []
    for child in element:
        if child.tag == _T:
            parts.append(child.text or "")
        elif child.tag == f"{NS}r":
            for t in child.iter(_T):
                parts.append(t.text or "")
    return "".join(parts)


def _shared_strings(zf: zipfile.ZipFile) -> list[str]:
    names = set(zf.namelist())
    part = next((n for n in ("xl/sharedStrings.xml", "xl/SharedStrings.xml") if n in names), None)
    if part is None:
        return []
    out = []
    with zf.open(part) as fh:
        for _, el in _iterparse(fh, _SI):
            out.append(_text_of(el))
            el.clear()
    return out


def _cast_number(text: str):
    if "." in text or "E" in text or "e" in text:
        return float(text)
    return int(text)


def _coordinate(row: int, col: int) -> str:
    letters = ""
    while col:
        col, rem = divmod(col - 1, 26)
        letters = chr(65 + rem) + letters
    return f"{letters}{row}"


def _split_ref(ref: str) -> tuple[int, int]:
    k = 0
    while k < len(ref) and ref[k].isalpha():
        k += 1
    col = 0
    for ch in ref[:k].upper():
        col = col * 26 + ord(ch) - 64
    return int(ref[k:]), col


def _read_sheet(zf, part, sheet, strings, values, formulas, want_values, want_formulas):
    shared: dict[str, tuple[str, str]] = {}
    row_no = 0
    with zf.open(part) as fh:
        for _, row in _iterparse(fh, _ROW):
            r = row.get("r")
            row_no = int(r) if r else row_no + 1
            last_ref = None
            for el in row:
                if el.tag != _C:
                    continue
                ref = el.get("r")
                if not ref:  # a cell without its reference: the next column (as openpyxl reads it)
                    ref = _coordinate(row_no, (_split_ref(last_ref)[1] if last_ref else 0) + 1)
                last_ref = ref
                f = v = node = None
                for child in el:
                    tag = child.tag
                    if tag == _V:
                        v = child.text
                    elif tag == _F:
                        f = child
                    elif tag == _IS:
                        node = child
                key = (sheet, ref)
                if f is not None and want_formulas:
                    text = f.text
                    if f.get("t") == "shared":
                        si = f.get("si")
                        if text is not None and si is not None:
                            shared[si] = (text, ref)
                        elif si in shared:
                            from openpyxl.formula.translate import Translator

                            master, origin = shared[si]
                            text = Translator("=" + master, origin).translate_formula(ref)[1:]
                    formulas[key] = "=" + (text or "")
                if not want_values:
                    continue
                t = el.get("t", "n")
                if t == "inlineStr":
                    if node is not None:
                        values[key] = _text_of(node)
                elif v:
                    if t == "n":
                        values[key] = _cast_number(v)
                    elif t == "s":
                        values[key] = strings[int(v)]
                    elif t == "b":
                        values[key] = bool(int(v))
                    else:  # str, e (error text), d (ISO date text)
                        values[key] = v
            row.clear()
            parent = row.getparent()
            if parent is not None:  # free the rows already read (lxml)
                while row.getprevious() is not None:
                    del parent[0]


def read_cells(path: str | Path, sheets: Iterable[str] | None = None, values: bool = True,
               formulas: bool = True) -> tuple[CellMap, dict[tuple[str, str], str]]:
    """``(values, formulas)`` of the named sheets (case-insensitive; all when None), one pass
    over each sheet's XML. ``values`` holds every cell with a cached value, ``formulas`` the
    formula text of every formula cell (see the module docstring)."""
    from .recalc import check_is_xlsx, sheet_lookup, sheet_parts

    path = Path(path)
    check_is_xlsx(path)
    out_values: CellMap = {}
    out_formulas: dict[tuple[str, str], str] = {}
    try:
        with zipfile.ZipFile(path) as zf:
            parts = sheet_parts(zf)
            lookup = sheet_lookup(parts)
            wanted = list(parts) if sheets is None else list(sheets)
            strings = _shared_strings(zf) if values else []
            for name in wanted:
                real = lookup.get(name.upper())
                if real is None:
                    raise WorkbookError(f"no sheet named {name!r} (sheets: {', '.join(parts)})",
                                        where=str(path))
                _read_sheet(zf, parts[real], real, strings, out_values, out_formulas, values,
                            formulas)
    except WorkbookError:
        raise
    except (KeyError, IndexError, ValueError, SyntaxError, OSError, zipfile.BadZipFile) as exc:
        raise WorkbookError(f"cannot read the workbook's sheets: {type(exc).__name__}: {exc}",
                            where=str(path)) from None
    return out_values, out_formulas
