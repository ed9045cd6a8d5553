"""``xlsim compute`` in place: patch xlsim's own cells into the user's .xlsx/.xlsm package.

The workbook is the user's document. ``compute`` therefore never rewrites it whole: it writes
xlsim's cells for the new model (a *generated* package: XlsxWriter, in memory, with
the computed sheets' formula blocks beside it as sheet XML text, :class:`~xlsim.workbook.writer.
BlockCells`, and the input sheets left empty) and then moves only those cells into the *user's*
package:

- on every computed sheet (Calc, Accel, Results): every cell the generated sheet holds (formula,
  cached value, header and label texts) and every cell of its formula block (spliced into the
  serialised sheet as text, :func:`_splice_block`: ~10**5 cells cost too much as elements); the
  cells of xlsim's previous block that the new block lacks (a shorter Calc, an ICV gearbox with
  fewer gears) are removed;
- on Inputs: the formula cells xlsim writes (the derived rows, found through their defined names)
  and the values compute sets (``motor_torque_scale`` after resizing ...), also by defined name;
- xlsim's defined names (ranges on Cycles and the map sheets, the Results names); a name on Inputs
  keeps the user's reference (the reader read it there).

Everything else is copied unchanged: every other part byte for byte (its compressed bytes are
copied as they are), and in the patched parts every element that is not one of those cells (the
user's cells beside or below xlsim's blocks, styles of cells they coloured, column widths, merged
cells, conditional formats, data validation, protection, views ...). New cells get xlsim's styles,
merged into the user's styles.xml. Texts are written as inline strings, so the shared-string table
is not touched. ``calcChain.xml`` (the order of a previous calculation) is dropped and
``fullCalcOnLoad`` set, since formulas changed.

Where xlsim's block lies is recorded in hidden defined names ``_xlsim_block_<n>`` (one per computed
sheet); a workbook without them (written before they existed) has its previous block found by its
formula cells (:func:`_old_block`).
"""

from __future__ import annotations

import copy
import gc
import re
import secrets
import zipfile
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath

from lxml import etree

from ..core.errors import WorkbookError
from .zipfast import FAST_BYTES, deflate_raw, raw_entry, read_member

NS = "http://schemas.openxmlformats.org/spreadsheetml/2006/main"
R_NS = "http://schemas.openxmlformats.org/officeDocument/2006/relationships"
PKG_REL_NS = "http://schemas.openxmlformats.org/package/2006/relationships"
CT_NS = "http://schemas.openxmlformats.org/package/2006/content-types"
_Q = "{%s}" % NS
ROW, CELL, SHEET_DATA = _Q + "row", _Q + "c", _Q + "sheetData"
CALC_CHAIN_TYPE = R_NS + "/calcChain"
VBA_TYPE = "http://schemas.microsoft.com/office/2006/relationships/vbaProject"
MACRO_MAIN = "application/vnd.ms-excel.sheet.macroEnabled.main+xml"
XLSX_MAIN = "application/vnd.openxmlformats-officedocument.spreadsheetml.sheet.main+xml"
BLOCK_NAME = "_xlsim_block_{}"
"""Hidden defined name holding the range of xlsim's block on a computed sheet."""

def _new_parser():
    return etree.XMLParser(resolve_entities=False, no_network=True, huge_tree=True,
                           remove_blank_text=False)


_PARSER = _new_parser()
"""The main thread's parser (an lxml parser is used by one thread at a time: a thread parsing
with it holds it, and another waits; :class:`SheetPrefetch` has its own)."""
_REF = re.compile(r"^\$?([A-Za-z]{1,3})\$?(\d+)$")
_COL_CACHE: dict[str, int] = {}


# -- cell references ------------------------------------------------------------------------------
def col_index(letters: str) -> int:
    """0-based column of ``letters`` ("A" -> 0)."""
    try:
        return _COL_CACHE[letters]
    except KeyError:
        n = 0
        for ch in letters.upper():
            n = n * 26 + ord(ch) - 64
        _COL_CACHE[letters] = n - 1
        return n - 1


_DIGITS = "0123456789"


def _ref_col(ref: str) -> int:
    """0-based column of a cell reference without ``$`` ("BX12" -> 75)."""
    try:
        return _COL_CACHE[ref.rstrip(_DIGITS)]
    except KeyError:
        return col_index(ref.rstrip(_DIGITS))


def col_letters(index0: int) -> str:
    s, n = "", index0 + 1
    while n:
        n, r = divmod(n - 1, 26)
        s = chr(65 + r) + s
    return s


def split_ref(ref: str) -> tuple[int, int]:
    """(row0, col0) of an A1 reference (``$`` allowed)."""
    m = _REF.match(ref)
    if not m:
        raise ValueError(ref)
    return int(m.group(2)) - 1, col_index(m.group(1))


@dataclass(frozen=True)
class Rect:
    """Rows r0..r1 and columns c0..c1, 0-based, inclusive."""

    r0: int
    c0: int
    r1: int
    c1: int

    def has(self, r: int, c: int) -> bool:
        return self.r0 <= r <= self.r1 and self.c0 <= c <= self.c1

    def a1(self) -> str:
        return (f"${col_letters(self.c0)}${self.r0 + 1}:${col_letters(self.c1)}${self.r1 + 1}")


def _parse_area(text: str) -> tuple[str, Rect] | None:
    """``Sheet!$A$1:$B$2`` (or one cell) as (sheet, Rect); None for anything else."""
    m = re.match(r"^(?:'((?:[^']|'')+)'|([^'!]+))!(\$?[A-Za-z]+\$?\d+)(?::(\$?[A-Za-z]+\$?\d+))?$",
                 text.strip())
    if not m:
        return None
    sheet = (m.group(1) or "").replace("''", "'") or m.group(2)
    a = split_ref(m.group(3))
    b = split_ref(m.group(4)) if m.group(4) else a
    return sheet, Rect(min(a[0], b[0]), min(a[1], b[1]), max(a[0], b[0]), max(a[1], b[1]))


def quote_sheet(name: str) -> str:
    return name if re.fullmatch(r"[A-Za-z_][A-Za-z0-9_.]*", name) else \
        "'" + name.replace("'", "''") + "'"


# -- the package ---------------------------------------------------------------------------------
class Package:
    """An open .xlsx/.xlsm package: its parts, and where each sheet lies."""

    def __init__(self, path, parser=None):
        self.path = Path(path) if isinstance(path, (str, Path)) else path  # or an open file
        self.parser = parser if parser is not None else _PARSER
        self.zip = zipfile.ZipFile(self.path)
        self.infos = {i.filename: i for i in self.zip.infolist()}
        self.workbook_part = self._main_part()
        self.workbook = self.xml(self.workbook_part)
        self.rels_part = _rels_of(self.workbook_part)
        self.rels = self.xml(self.rels_part)
        self.sheet_parts: dict[str, str] = {}
        targets = {r.get("Id"): r for r in self.rels}
        for s in self.workbook.iter(_Q + "sheet"):
            rel = targets.get(s.get("{%s}id" % R_NS))
            if rel is not None and rel.get("Type", "").endswith("/worksheet"):
                self.sheet_parts[s.get("name")] = _resolve(self.workbook_part, rel.get("Target"))

    def _main_part(self) -> str:
        rels = self.xml("_rels/.rels")
        for r in rels:
            if r.get("Type", "").endswith("/officeDocument"):
                return _resolve("", r.get("Target"))
        return "xl/workbook.xml"

    def read(self, name: str) -> bytes:
        return read_member(self.zip, self.infos[name])

    def xml(self, name: str):
        return etree.fromstring(self.read(name), self.parser)

    def close(self) -> None:
        self.zip.close()


def _rels_of(part: str) -> str:
    p = PurePosixPath(part)
    return str(p.parent / "_rels" / (p.name + ".rels"))


def _resolve(base_part: str, target: str) -> str:
    if target.startswith("/"):
        return target.lstrip("/")
    parts = list(PurePosixPath(base_part).parent.parts) if base_part else []
    for seg in target.split("/"):
        if seg == "..":
            if parts:
                parts.pop()
        elif seg and seg != ".":
            parts.append(seg)
    return "/".join(parts)


class _ZipOut:
    """A zip written entry by entry: parts copied raw (compressed bytes unchanged) or new."""

    def __init__(self, path: Path):
        self.z = zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED)

    def copy_raw(self, src: zipfile.ZipFile, info: zipfile.ZipInfo) -> None:
        if info.flag_bits & 0x1 or info.file_size >= 0xFFFFFFFF:  # encrypted or zip64: recompress
            self.write(info.filename, src.read(info))
            return
        raw = raw_entry(src, info)
        zi = zipfile.ZipInfo(info.filename, date_time=info.date_time)
        zi.compress_type = info.compress_type
        zi.CRC, zi.compress_size, zi.file_size = info.CRC, info.compress_size, info.file_size
        zi.external_attr, zi.create_system = info.external_attr, info.create_system
        zi.flag_bits = info.flag_bits & ~0x08
        self._append_raw(zi, raw)

    def _append_raw(self, zi: zipfile.ZipInfo, raw: bytes) -> None:
        """An entry whose compressed bytes ``raw`` (and CRC and sizes, in ``zi``) are known."""
        z = self.z
        zi.header_offset = z.fp.tell()
        z.fp.write(zi.FileHeader(zip64=False))
        z.fp.write(raw)
        z.filelist.append(zi)
        z.NameToInfo[zi.filename] = zi
        z.start_dir = z.fp.tell()
        z._didModify = True

    def write(self, name: str, data: bytes, date_time=(1980, 1, 1, 0, 0, 0)) -> None:
        """A new part: deflated at level 6, or at level 1 when it is large
        (:data:`~xlsim.workbook.zipfast.FAST_BYTES`: by :func:`~xlsim.workbook.zipfast.
        deflate_raw`, ISA-L's when installed)."""
        zi = zipfile.ZipInfo(name, date_time=date_time)
        zi.compress_type = zipfile.ZIP_DEFLATED
        if len(data) < FAST_BYTES:
            self.z.writestr(zi, data, compresslevel=6)
            return
        zi.CRC, raw = deflate_raw(data)
        zi.compress_size, zi.file_size = len(raw), len(data)
        self._append_raw(zi, raw)

    def write_deflated(self, name: str, part: "_Deflated") -> None:
        """A part :class:`_Deflated` in the background: its compressed bytes as they are."""
        done = part.result()
        if done is None:  # the thread failed (memory): compress it here
            self.write(name, part.data)
            return
        crc, raw = done
        zi = zipfile.ZipInfo(name, date_time=(1980, 1, 1, 0, 0, 0))
        zi.compress_type = zipfile.ZIP_DEFLATED
        zi.CRC, zi.compress_size, zi.file_size = crc, len(raw), part.size
        self._append_raw(zi, raw)

    def close(self) -> None:
        self.z.close()


class _Deflated:
    """A large patched part deflated (level 1, as :meth:`_ZipOut.write` would) in a background
    thread while the other parts are patched (zlib and ISA-L release the GIL)."""

    def __init__(self, data: bytes):
        import threading

        self.data, self.size, self._done = data, len(data), None
        self._thread = threading.Thread(target=self._run, name="xlsim-deflate", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        try:
            self._done = deflate_raw(self.data)
        except MemoryError:  # pragma: no cover - written by the main thread then
            self._done = None

    def result(self) -> tuple[int, bytes] | None:
        """(CRC-32, raw deflated bytes), or None if the thread could not make them."""
        self._thread.join()
        return self._done


def _serialize(root) -> bytes:
    return etree.tostring(root, xml_declaration=True, encoding="UTF-8", standalone=True)


# -- styles ----------------------------------------------------------------------------------------
class StyleMerger:
    """Copies xlsim's cell formats (generated styles.xml) into the user's styles.xml on demand."""

    def __init__(self, user: Package, gen: Package):
        self.user_part = _styles_part(user)
        self.u = user.xml(self.user_part) if self.user_part else None
        gp = _styles_part(gen)
        self.g = gen.xml(gp) if gp else None
        self.map: dict[str, str] = {}
        self.changed = False
        self._index: dict[str, dict[bytes, int]] = {}

    def _list(self, root, tag):
        el = root.find(_Q + tag)
        if el is None and root is self.u:
            el = etree.SubElement(root, _Q + tag)
            _reorder_styles(root)
        return el

    def _find_or_add(self, tag: str, elem) -> int:
        lst = self._list(self.u, tag)
        key = etree.tostring(elem, method="c14n")
        index = self._index.get(tag)
        if index is None:
            index = {}
            for i, e in enumerate(lst):
                index.setdefault(etree.tostring(e, method="c14n"), i)
            self._index[tag] = index
        if key in index:
            return index[key]
        lst.append(copy.deepcopy(elem))
        index[key] = len(lst) - 1
        lst.set("count", str(len(lst)))
        self.changed = True
        return len(lst) - 1

    def user_style(self, g_style: str | None) -> str | None:
        """The user's cellXfs index equal to the generated workbook's ``g_style``."""
        if not g_style or g_style == "0" or self.u is None or self.g is None:
            return None
        if g_style in self.map:
            return self.map[g_style]
        g_xfs = self.g.find(_Q + "cellXfs")
        xf = copy.deepcopy(g_xfs[int(g_style)])
        for attr, tag in (("fontId", "fonts"), ("fillId", "fills"), ("borderId", "borders")):
            if xf.get(attr) is not None:
                src = self.g.find(_Q + tag)[int(xf.get(attr))]
                xf.set(attr, str(self._find_or_add(tag, src)))
        num = int(xf.get("numFmtId", "0"))
        if num >= 164:
            code = next((n.get("formatCode") for n in self.g.iter(_Q + "numFmt")
                         if n.get("numFmtId") == str(num)), None)
            xf.set("numFmtId", str(self._num_fmt(code)) if code is not None else "0")
        xf.set("xfId", "0")
        out = str(self._find_or_add("cellXfs", xf))
        self.map[g_style] = out
        return out

    def _num_fmt(self, code: str) -> int:
        fmts = self._list(self.u, "numFmts")
        for n in fmts:
            if n.get("formatCode") == code:
                return int(n.get("numFmtId"))
        new_id = max([163] + [int(n.get("numFmtId")) for n in fmts]) + 1
        etree.SubElement(fmts, _Q + "numFmt", numFmtId=str(new_id), formatCode=code)
        fmts.set("count", str(len(fmts)))
        self.changed = True
        return new_id


_STYLE_ORDER = ("numFmts", "fonts", "fills", "borders", "cellStyleXfs", "cellXfs", "cellStyles",
                "dxfs", "tableStyles", "colors", "extLst")


def _reorder_styles(root) -> None:
    rank = {_Q + t: i for i, t in enumerate(_STYLE_ORDER)}
    kids = sorted(root, key=lambda e: rank.get(e.tag, len(rank)))
    root[:] = kids


def _styles_part(pkg: Package) -> str | None:
    for r in pkg.rels:
        if r.get("Type", "").endswith("/styles"):
            return _resolve(pkg.workbook_part, r.get("Target"))
    return None


# -- cells -----------------------------------------------------------------------------------------
def _shared_strings(pkg: Package) -> list[str]:
    for r in pkg.rels:
        if r.get("Type", "").endswith("/sharedStrings"):
            root = pkg.xml(_resolve(pkg.workbook_part, r.get("Target")))
            return ["".join(si.itertext()) for si in root.iter(_Q + "si")]
    return []


class _Cells:
    """The rows of a sheet part, cells indexed by column (positions filled in where omitted)."""

    def __init__(self, root):
        self.root = root
        self.data = root.find(SHEET_DATA)
        if self.data is None:
            self.data = etree.SubElement(root, SHEET_DATA)
        self.rows: dict[int, object] = {}
        prev = -1
        for row in self.data.iter(ROW):
            ref = row.get("r")
            if ref:
                r = int(ref) - 1
            else:
                r = prev + 1
                row.set("r", str(r + 1))
            self.rows[r] = row
            prev = r
        self.last = max(self.rows, default=-1)

    @staticmethod
    def cells(row) -> dict[int, object]:
        """The row's cells by 0-based column (references filled in where omitted)."""
        out, prev = {}, -1
        for c in row.iterchildren(CELL):
            ref = c.get("r")
            if ref:
                col = _ref_col(ref)
            else:
                col = prev + 1
                c.set("r", f"{col_letters(col)}{row.get('r')}")
            out[col] = c
            prev = col
        return out

    def row(self, r: int, template=None):
        """The row element of 0-based row ``r``, made (in order) when missing."""
        row = self.rows.get(r)
        if row is not None:
            return row
        row = etree.Element(ROW, r=str(r + 1))
        if template is not None:
            for a in ("ht", "customHeight", "hidden"):
                if template.get(a) is not None:
                    row.set(a, template.get(a))
        later = [k for k in self.rows if k > r] if r < self.last else []
        if later:
            self.rows[min(later)].addprevious(row)
        else:
            self.data.append(row)
            self.last = r
        self.rows[r] = row
        return row


def _plain_cell(c, sst: list[str]):
    """A generated cell as the user's package can hold it: shared strings made inline."""
    if c.get("t") == "s":
        _inline(c, sst, _Q + "v")
    return c


def _inline(c, sst: list[str], v_tag: str) -> None:
    v = c.find(v_tag)
    text = sst[int(v.text)] if v is not None and v.text else ""
    if v is not None:
        c.remove(v)
    c.set("t", "inlineStr")
    is_ = etree.SubElement(c, _Q + "is")
    t = etree.SubElement(is_, _Q + "t")
    t.text = text
    if text != text.strip():
        t.set("{http://www.w3.org/XML/1998/namespace}space", "preserve")


def _is_formula(c) -> bool:
    return c.find(_Q + "f") is not None


@dataclass
class _SheetPatch:
    """What happened to one sheet: the new block, warnings, and the rows of formula cells that
    :meth:`fill` splices into the serialised sheet (as text: ~10**5 cells would cost more as
    elements)."""

    block: Rect | None = None
    warnings: list[str] = field(default_factory=list)
    segments: list[str] = field(default_factory=list)
    token: str = field(default_factory=lambda: "xlsim-splice-" + secrets.token_hex(8) + "-")

    def marker(self, text: str) -> str:
        """A place holder for ``text`` (unique in the sheet), set as an element's text or tail."""
        self.segments.append(text)
        return f"{self.token}{len(self.segments) - 1}!"

    def fill(self, data: bytes) -> bytes:
        """``data`` (the serialised sheet) with each place holder replaced by its text."""
        if not self.segments:
            return data
        segs = [t.encode("utf-8") for t in self.segments]
        pattern = re.compile(re.escape(self.token.encode()) + rb"(\d+)!")
        return pattern.sub(lambda m: segs[int(m.group(1))], data)


def _splice_block(u: "_Cells", block, old: Rect, new: Rect, rep: _SheetPatch,
                  touched: set) -> None:
    """The formula cells of ``block`` (:class:`xlsim.workbook.writer.BlockCells`) into the user's
    rows: each replaces the user's cell at its place, keeping its style (``s``); the user's
    other cells stay, except old-block cells outside the new block. The cells go in as text
    (:meth:`_SheetPatch.marker`), between the user's cells kept in the row."""
    for r, cols, letters, rests in block.iter_rows():
        rn = str(r + 1)
        touched.add(r)
        u_row = u.rows.get(r)
        style_of: dict = {}
        kept = []
        if u_row is None:
            u_row = u.row(r, None)
        if len(u_row) == len(rests):
            # the usual case: the user's row holds exactly the block's cells (~10**5 cells)
            text = []
            for uc, letter, rest in zip(u_row, letters, rests):
                ref = letter + rn
                if uc.get("r") != ref:
                    break
                st = uc.get("s")
                text.append(f'<c r="{ref}"{rest}' if st is None else
                            f'<c r="{ref}" s="{st}"{rest}')
            else:
                del u_row[:]
                u_row.attrib.pop("spans", None)
                u_row.text = rep.marker("".join(text))
                continue
        if len(u_row):
            in_block = set(cols)
            others = [e for e in u_row if e.tag != CELL]  # a row's extLst, if any, stays last
            for col, el in u.cells(u_row).items():
                if col in in_block:
                    style_of[col] = el.get("s")
                elif not (old.has(r, col) and not new.has(r, col)):
                    kept.append((col, el))
            u_row[:] = [el for _, el in kept] + others
        u_row.attrib.pop("spans", None)
        bounds = [col for col, _ in kept] + [1 << 30]
        k, text = 0, []
        for col, letter, rest in zip(cols, letters, rests):
            while col > bounds[k]:
                _flush(rep, u_row, kept, k, text)
                k, text = k + 1, []
            style = style_of.get(col)
            text.append(f'<c r="{letter}{rn}"{rest}' if style is None else
                        f'<c r="{letter}{rn}" s="{style}"{rest}')
        _flush(rep, u_row, kept, k, text)


def _flush(rep: _SheetPatch, u_row, kept: list, k: int, text: list) -> None:
    """Cells ``text`` placed before the user's kept cell ``k`` of the row (after the last one
    when ``k`` is past them): the row's text, or the previous kept cell's tail."""
    if not text:
        return
    mark = rep.marker("".join(text))
    if k == 0:
        u_row.text = mark
    else:
        kept[k - 1][1].tail = mark


def _block_of(cells: _Cells) -> Rect | None:
    """The rectangle the sheet's cells span (cells lie in column order within a row)."""
    r0 = c0 = 10 ** 9
    r1 = c1 = -1
    for r, row in cells.rows.items():
        first = next(row.iterchildren(CELL), None)
        if first is None:
            continue
        last = row[-1]
        if last.tag != CELL:
            last = row.findall(CELL)[-1]
        if first.get("r") is None or last.get("r") is None:
            cs = cells.cells(row)
            lo, hi = min(cs), max(cs)
        else:
            lo, hi = _ref_col(first.get("r")), _ref_col(last.get("r"))
        r0, r1 = min(r0, r), max(r1, r)
        c0, c1 = min(c0, lo), max(c1, hi)
    return None if r1 < 0 else Rect(r0, c0, r1, c1)


def _dimension_of(root) -> Rect | None:
    dim = root.find(_Q + "dimension")
    if dim is None or not dim.get("ref"):
        return None
    parts = dim.get("ref").split(":")
    try:
        a = split_ref(parts[0])
        b = split_ref(parts[-1])
    except ValueError:
        return None
    return Rect(a[0], a[1], b[0], b[1])


def _old_block(u: _Cells, new: Rect) -> Rect:
    """xlsim's previous block on a sheet without a ``_xlsim_block_`` name: the new block, grown
    by the rows below and the columns to the right that hold formulas within it (a longer Calc
    of a previous cycle, an ICV gearbox's extra gear columns). Cells that are not formulas
    there, or formulas not touching the block, are the user's."""
    r1, c1 = new.r1, new.c1
    rows_with_formula = {}
    for r, row in u.rows.items():
        last = row[-1] if len(row) else None
        if last is not None and last.tag != CELL:
            last = (row.findall(CELL) or [None])[-1]
        if last is None or (r <= new.r1 and last.get("r") and _ref_col(last.get("r")) <= new.c1):
            continue  # nothing outside the new block in this row
        cols = [c for c, cell in u.cells(row).items() if _is_formula(cell)
                and (r > new.r1 or c > new.c1)]
        if cols:
            rows_with_formula[r] = cols
    while any(new.c0 <= c <= c1 for c in rows_with_formula.get(r1 + 1, ())):
        r1 += 1
    grown = True
    while grown:
        grown = any(c == c1 + 1 for r, cols in rows_with_formula.items() if new.r0 <= r <= r1
                    for c in cols)
        c1 += grown
    return Rect(new.r0, new.c0, r1, c1)


_M = {"m": NS}


def patch_sheet(u_root, g_root, sst: list[str], styles: StyleMerger,
                old_block: Rect | None, block=None, shared: bool = True) -> _SheetPatch:
    """Move every cell of the generated sheet ``g_root`` (and of its formula ``block``, a
    :class:`xlsim.workbook.writer.BlockCells`) into the user's sheet ``u_root``; the block's cells
    are spliced in as text when the sheet is serialised (:meth:`_SheetPatch.fill`).

    A user's cell at a generated cell's place keeps its style (``s``: a cell they coloured stays
    coloured); a new one gets xlsim's. Cells of ``old_block`` outside the new block are removed;
    every other cell of the user's stays as it is. ``shared``: False if the user's sheet holds
    no shared formula (its XML does not say "shared"), so none need looking for.
    """
    u, g = _Cells(u_root), _Cells(g_root)
    rep = _SheetPatch()
    new = _dimension_of(g_root) or _block_of(g)  # XlsxWriter's dimension is exact
    if block is not None and block.columns:
        box = Rect(block.r0, block.c0, block.r1, block.c1)
        new = box if new is None else _union(new, box)
    if new is None or not (g.rows or (block is not None and block.columns)):
        return rep
    rep.block = new
    old = old_block if old_block is not None else _old_block(u, new)
    masters = {f.get("si"): f for f in u_root.xpath("//m:f[@t='shared'][@ref]", namespaces=_M)
               } if shared else {}
    touched = set()
    for r, g_row in g.rows.items():
        g_list = list(g_row.iterchildren(CELL))
        if g_list:
            _patch_row(u, r, g_row, g_list, sst, styles, old, new)
            touched.add(r)
    if block is not None:
        _splice_block(u, block, old, new, rep, touched)
    for r, u_row in list(u.rows.items()):  # old block rows the new block lacks
        if r in touched or not (old.r0 <= r <= old.r1):
            continue
        cells = u.cells(u_row)
        kept = [cell for col, cell in cells.items() if not (old.has(r, col)
                                                             and not new.has(r, col))]
        if len(kept) != len(cells):
            u_row[:] = kept
            u_row.attrib.pop("spans", None)
            if not kept and set(u_row.attrib) <= {"r", "spans"}:
                u.data.remove(u_row)
                del u.rows[r]
    if masters:
        _orphaned_shared_formulas(u_root, masters, rep)
    _fix_dimension(u_root, u, new if block is not None and block.columns else None)
    _merge_cols(u_root, g_root)
    return rep


def _union(a: Rect, b: Rect) -> Rect:
    return Rect(min(a.r0, b.r0), min(a.c0, b.c0), max(a.r1, b.r1), max(a.c1, b.c1))


def _patch_row(u: _Cells, r: int, g_row, g_list, sst, styles: StyleMerger, old: Rect,
               new: Rect) -> None:
    """Row ``r``: the generated cells ``g_list`` replace the user's at their places (keeping
    their style); the user's other cells stay, except old-block cells outside the new block."""
    u_row = u.rows.get(r)
    s_attr, v_tag = "s", _Q + "v"
    if u_row is not None and len(u_row) == len(g_list):
        styles_ = []
        for uc, gc in zip(u_row, g_list):  # the usual case: the same cells, one for one
            if uc.get("r") != gc.get("r"):
                break
            styles_.append(uc.get(s_attr))
        else:
            for style, gc in zip(styles_, g_list):  # _styled, inlined: ~10**5 cells
                if style is None:
                    gc.attrib.pop(s_attr, None)
                else:
                    gc.set(s_attr, style)
                if gc.get("t") == "s":
                    _inline(gc, sst, v_tag)
            u_row[:] = g_list
            u_row.attrib.pop("spans", None)
            return
    if u_row is None:
        u_row, u_cells = u.row(r, g_row), {}
    else:
        u_cells = u.cells(u_row)
    merged = {col: cell for col, cell in u_cells.items()
              if not (old.has(r, col) and not new.has(r, col))}
    for gc in g_list:
        col = _ref_col(gc.get("r"))
        uc = u_cells.get(col)
        _styled(gc, uc.get(s_attr) if uc is not None else styles.user_style(gc.get(s_attr)),
                sst, v_tag)
        merged[col] = gc
    others = [e for e in u_row if e.tag != CELL]  # a row's extLst, if any, stays last
    u_row[:] = [merged[c] for c in sorted(merged)] + others
    u_row.attrib.pop("spans", None)


def _styled(gc, style: str | None, sst: list[str], v_tag: str) -> None:
    """A generated cell with the user's style index ``style`` (None: the default) and its text
    inline."""
    if style is None:
        gc.attrib.pop("s", None)
    else:
        gc.set("s", style)
    if gc.get("t") == "s":
        _inline(gc, sst, v_tag)


def _orphaned_shared_formulas(u_root, masters: dict, rep: _SheetPatch) -> None:
    """A cell of the user's that shared the formula of a cell compute replaced keeps its value
    but loses the formula (one warning line): its master formula is gone."""
    gone = {si for si, f in masters.items() if f.getroottree() is not u_root.getroottree()
            or not _in_tree(f, u_root)}
    if not gone:
        return
    orphans = [f for f in u_root.xpath("//m:f[@t='shared']", namespaces=_M)
               if f.get("si") in gone]
    if orphans:
        first = orphans[0].getparent().get("r")
        rep.warnings.append(f"{len(orphans)} cell(s) of yours (first {first}) shared a formula "
                            f"with a cell of xlsim's block that compute replaced: they keep "
                            f"their last value but lost the formula")
        for f in orphans:
            f.getparent().remove(f)


def _in_tree(el, root) -> bool:
    while el is not None:
        if el is root:
            return True
        el = el.getparent()
    return False


def _fix_dimension(root, cells: _Cells, extra: Rect | None = None) -> None:
    """The sheet's ``<dimension>``: the box of its cells (and ``extra``, cells spliced in as
    text)."""
    box = _block_of(cells)
    if extra is not None:
        box = extra if box is None else _union(box, extra)
    dim = root.find(_Q + "dimension")
    ref = "A1" if box is None else (
        f"{col_letters(box.c0)}{box.r0 + 1}" if (box.r0, box.c0) == (box.r1, box.c1)
        else f"{col_letters(box.c0)}{box.r0 + 1}:{col_letters(box.c1)}{box.r1 + 1}")
    if dim is None:
        dim = etree.Element(_Q + "dimension")
        sp = root.find(_Q + "sheetPr")
        if sp is not None:
            sp.addnext(dim)
        else:
            root.insert(0, dim)
    dim.set("ref", ref)


def _merge_cols(u_root, g_root) -> None:
    """Column widths of the generated sheet for columns the user's sheet sets none for."""
    g_cols = g_root.find(_Q + "cols")
    if g_cols is None:
        return
    u_cols = u_root.find(_Q + "cols")
    spans = [] if u_cols is None else [(int(c.get("min")), int(c.get("max"))) for c in u_cols]
    add = []
    for c in g_cols:
        lo, hi = int(c.get("min")), int(c.get("max"))
        free, x = [], lo
        for a, b in sorted(spans):
            if b < x or a > hi:
                continue
            if a > x:
                free.append((x, a - 1))
            x = max(x, b + 1)
        if x <= hi:
            free.append((x, hi))
        for a, b in free:
            e = copy.deepcopy(c)
            e.set("min", str(a))
            e.set("max", str(b))
            e.attrib.pop("style", None)
            add.append(e)
    if not add:
        return
    if u_cols is None:
        u_cols = etree.Element(_Q + "cols")
        u_root.find(SHEET_DATA).addprevious(u_cols)
    kids = list(u_cols) + add
    u_cols[:] = sorted(kids, key=lambda e: int(e.get("min")))


def _cell_at(cells: _Cells, r: int, c: int):
    row = cells.rows.get(r)
    return None if row is None else cells.cells(row).get(c)


# -- the workbook part -----------------------------------------------------------------------------
def _defined_names(root) -> dict[str, object]:
    """Global defined names of a workbook.xml: name -> element."""
    dn = root.find(_Q + "definedNames")
    if dn is None:
        return {}
    return {e.get("name"): e for e in dn if e.get("localSheetId") is None}


def _set_name(root, name: str, text: str, hidden: bool = False) -> None:
    dn = root.find(_Q + "definedNames")
    if dn is None:
        dn = etree.Element(_Q + "definedNames")
        anchor = root.find(_Q + "sheets")
        anchor.addnext(dn)
    for e in dn:
        if e.get("name") == name and e.get("localSheetId") is None:
            e.text = text
            return
    e = etree.Element(_Q + "definedName", name=name)
    if hidden:
        e.set("hidden", "1")
    e.text = text
    later = [x for x in dn if x.get("name", "").lower() > name.lower()]
    if later:
        later[0].addprevious(e)
    else:
        dn.append(e)


def _full_calc_on_load(root) -> None:
    calc = root.find(_Q + "calcPr")
    if calc is None:
        calc = etree.Element(_Q + "calcPr")
        after = None
        for tag in ("definedNames", "sheets"):
            after = root.find(_Q + tag)
            if after is not None:
                break
        after.addnext(calc)
    calc.set("fullCalcOnLoad", "1")


# -- the whole package -----------------------------------------------------------------------------
@dataclass
class PatchSpec:
    """What of the generated workbook is xlsim's: its computed sheets (every cell), the Inputs
    sheet (formula cells and ``set_names``, by defined name)."""

    computed_sheets: tuple[str, ...]
    inputs_sheet: str
    set_names: tuple[str, ...] = ()
    drop_macros: bool = False
    blocks: dict = field(default_factory=lambda: GeneratedBlocks())
    """The computed sheets' formula blocks, by sheet (:class:`xlsim.workbook.writer.BlockCells`):
    the generated workbook leaves them out (:func:`xlsim.workbook.writer.new_xlsx`)."""
    prefetch: "SheetPrefetch | None" = None
    """The user's computed sheets, parsed while the generated workbook was written."""


class GeneratedBlocks(dict):
    """Formula blocks by sheet (:class:`xlsim.workbook.writer.BlockCells`), and ``sheets``: the
    sheets whose cells the patch takes from the generated workbook (None: all)."""

    sheets: "frozenset[str] | None" = None


class SheetPrefetch:
    """The user's computed sheets (``sheets`` of the package at ``path``) unpacked and parsed in a
    background thread, while ``compute`` runs the engine and writes xlsim's cells: zlib and lxml
    release the GIL, so on two cores the ~10**5-cell Calc costs little wall time. Whatever fails
    here is read again by :func:`patch_package`, which reports it."""

    def __init__(self, path: Path, sheets):
        import threading

        self._parts: dict[str, tuple] = {}
        self._thread = threading.Thread(target=self._run, args=(Path(path), tuple(sheets)),
                                        name="xlsim-prefetch", daemon=True)
        self._thread.start()

    def _run(self, path: Path, sheets) -> None:
        try:
            parser = _new_parser()  # not the main thread's: both parse at once
            pkg = Package(path, parser)
            try:
                for sheet in sheets:
                    part = pkg.sheet_parts.get(sheet)
                    if part is not None:
                        raw = pkg.read(part)
                        self._parts[part] = (b"shared" in raw, etree.fromstring(raw, parser))
                        del raw
            finally:
                pkg.close()
        except Exception:  # noqa: BLE001 - patch_package reads it again and says what is wrong
            self._parts.clear()

    def take(self, part: str) -> tuple | None:
        """(the sheet's XML says "shared", its parsed root) of ``part``, or None."""
        self._thread.join()
        return self._parts.pop(part, None)


def patch_package(user_path: Path, generated_path, out_path: Path,
                  spec: PatchSpec) -> list[str]:
    """Write ``out_path``: the user's package with xlsim's cells taken from the generated one
    (``generated_path``: a path, or an open binary file such as compute's in-memory one).

    Returns warnings (one line each) for anything of the user's that could not be kept.
    """
    collect = gc.isenabled()
    gc.disable()  # ~10**5 element proxies, no cycles: the collector's passes would double the time
    user = gen = None
    try:
        user, gen = Package(user_path), Package(generated_path)
        return _patch(user, gen, Path(out_path), spec)
    except (etree.XMLSyntaxError, zipfile.BadZipFile, KeyError, ValueError, IndexError,
            AttributeError) as exc:  # a part missing or malformed (the reader accepted the rest)
        raise WorkbookError(f"cannot patch xlsim's cells into the workbook: a part of it is "
                            f"damaged or not as Excel and LibreOffice write it "
                            f"({type(exc).__name__}: {exc})", where=str(user_path),
                            hint="open it in Excel or LibreOffice and save it again, or write "
                                 "the model to a new workbook with xlsim new") from None
    finally:
        if collect:
            gc.enable()
        for pkg in (user, gen):
            if pkg is not None:
                pkg.close()


def _patch(user: Package, gen: Package, out_path: Path, spec: PatchSpec) -> list[str]:
    warnings: list[str] = []
    sst = _shared_strings(gen)
    styles = StyleMerger(user, gen)
    changed: dict[str, bytes] = {}
    dropped: set[str] = set()
    u_names = _defined_names(user.workbook)
    g_names = _defined_names(gen.workbook)
    blocks: dict[str, Rect] = {}

    for sheet in spec.computed_sheets:
        g_part = gen.sheet_parts.get(sheet)
        if g_part is None:
            continue
        u_part = user.sheet_parts.get(sheet)
        shared = False
        if u_part is None:
            u_part = _add_sheet(user, sheet, changed)
            u_root = etree.fromstring(
                f'<worksheet xmlns="{NS}" xmlns:r="{R_NS}"><sheetData/></worksheet>'.encode())
        else:
            got = spec.prefetch.take(u_part) if spec.prefetch is not None else None
            if got is None:
                raw = user.read(u_part)
                got = (b"shared" in raw, etree.fromstring(raw, _PARSER))
                del raw
            shared, u_root = got
        marker = u_names.get(BLOCK_NAME.format(sheet))
        old = None
        if marker is not None and marker.text:
            parsed = _parse_area(marker.text)
            if parsed and parsed[0] == sheet:
                old = parsed[1]
        rep = patch_sheet(u_root, gen.xml(g_part), sst, styles, old, spec.blocks.get(sheet),
                          shared)
        warnings += [f"{sheet}: {w}" for w in rep.warnings]
        if rep.block is not None:
            blocks[sheet] = rep.block
        data = rep.fill(_serialize(u_root))
        del u_root
        changed[u_part] = _Deflated(data) if len(data) >= (1 << 22) else data

    _patch_inputs(user, gen, spec, u_names, g_names, sst, styles, changed, warnings)

    wb = user.workbook
    for name, e in g_names.items():
        if name.startswith("_xlnm.") or not e.text:
            continue
        area = _parse_area(e.text)
        if name in u_names and area is not None and area[0] == spec.inputs_sheet:
            continue  # the user's reference: the reader read the value there
        _set_name(wb, name, e.text, hidden=e.get("hidden") == "1")
    for sheet, rect in blocks.items():
        _set_name(wb, BLOCK_NAME.format(sheet), f"{quote_sheet(sheet)}!{rect.a1()}", hidden=True)
    _full_calc_on_load(wb)
    _drop_calc_chain(user, dropped, changed)
    if spec.drop_macros:
        _drop_macros(user, dropped, changed)
    changed[user.workbook_part] = _serialize(wb)
    if styles.changed:
        changed[styles.user_part] = _serialize(styles.u)

    out = _ZipOut(out_path)
    try:
        for name, info in user.infos.items():
            if name in dropped:
                continue
            if name in changed:
                data = changed.pop(name)
                if isinstance(data, _Deflated):
                    out.write_deflated(name, data)
                else:
                    out.write(name, data)
            else:
                out.copy_raw(user.zip, info)
        for name, data in changed.items():  # parts the user's package did not have
            if isinstance(data, _Deflated):
                out.write_deflated(name, data)
            else:
                out.write(name, data)
    finally:
        out.close()
    return warnings


def _patch_inputs(user, gen, spec, u_names, g_names, sst, styles, changed, warnings) -> None:
    """xlsim's Inputs cells: the generated formula cells and ``spec.set_names``, by name."""
    g_part = gen.sheet_parts.get(spec.inputs_sheet)
    u_part = user.sheet_parts.get(spec.inputs_sheet)
    if g_part is None or u_part is None:
        return
    g_cells = _Cells(gen.xml(g_part))
    u_root = user.xml(u_part)
    u_cells = _Cells(u_root)
    n = 0
    missing: list[str] = []
    for name, e in g_names.items():
        ga = _parse_area(e.text or "")
        if ga is None or ga[0] != spec.inputs_sheet or (ga[1].r0, ga[1].c0) != (ga[1].r1,
                                                                               ga[1].c1):
            continue
        g_cell = _cell_at(g_cells, ga[1].r0, ga[1].c0)
        if g_cell is None or not (_is_formula(g_cell) or name in spec.set_names):
            continue
        ue = u_names.get(name)
        ua = _parse_area(ue.text or "") if ue is not None else None
        if ua is None:
            missing.append(name)
            continue
        if ua[0] != spec.inputs_sheet:
            continue
        r, c = ua[1].r0, ua[1].c0
        row = u_cells.row(r, None)
        cells = u_cells.cells(row)
        old = cells.get(c)
        cell = _plain_cell(copy.deepcopy(g_cell), sst)
        cell.set("r", f"{col_letters(c)}{r + 1}")
        style = old.get("s") if old is not None else styles.user_style(g_cell.get("s"))
        cell.attrib.pop("s", None)
        if style is not None:
            cell.set("s", style)
        cells[c] = cell
        row[:] = [cells[k] for k in sorted(cells)]
        row.attrib.pop("spans", None)
        n += 1
    if missing:
        warnings.append(f"{spec.inputs_sheet}: the defined name(s) {', '.join(missing)} are "
                        f"missing, so compute did not write their cells (define them again, "
                        f"or restore the backup)")
    if n:
        _fix_dimension(u_root, u_cells)
        changed[u_part] = _serialize(u_root)


def _add_sheet(user: Package, sheet: str, changed: dict) -> str:
    """A new worksheet part for a computed sheet the user's package lacks (appended last)."""
    n = 1
    while f"xl/worksheets/sheet{n}.xml" in user.infos or f"xl/worksheets/sheet{n}.xml" in changed:
        n += 1
    part = f"xl/worksheets/sheet{n}.xml"
    ids = {r.get("Id") for r in user.rels}
    k = 1
    while f"rId{k}" in ids:
        k += 1
    rel = etree.SubElement(user.rels, "{%s}Relationship" % PKG_REL_NS, Id=f"rId{k}",
                           Type=R_NS + "/worksheet",
                           Target=str(PurePosixPath(part).relative_to(
                               PurePosixPath(user.workbook_part).parent)))
    _ = rel
    sheets = user.workbook.find(_Q + "sheets")
    sid = max([0] + [int(s.get("sheetId", "0")) for s in sheets]) + 1
    etree.SubElement(sheets, _Q + "sheet", name=sheet, sheetId=str(sid),
                     attrib={"{%s}id" % R_NS: f"rId{k}"})
    ct = _content_types(user, changed)
    etree.SubElement(ct, "{%s}Override" % CT_NS, PartName="/" + part,
                     ContentType="application/vnd.openxmlformats-officedocument."
                                 "spreadsheetml.worksheet+xml")
    changed["[Content_Types].xml"] = ct
    changed[user.rels_part] = user.rels
    user.sheet_parts[sheet] = part
    return part


def _content_types(user: Package, changed: dict):
    ct = changed.get("[Content_Types].xml")
    if ct is None or isinstance(ct, bytes):
        ct = user.xml("[Content_Types].xml") if ct is None else etree.fromstring(ct, _PARSER)
    return ct


def _finish_xml_parts(changed: dict) -> None:
    for k, v in list(changed.items()):
        if not isinstance(v, (bytes, _Deflated)):
            changed[k] = _serialize(v)


def _drop_related(user: Package, rel_type: str, dropped: set, changed: dict) -> None:
    for r in list(user.rels):
        if r.get("Type") == rel_type or r.get("Type", "").endswith("/" + rel_type.rsplit(
                "/", 1)[-1]):
            part = _resolve(user.workbook_part, r.get("Target"))
            user.rels.remove(r)
            dropped.add(part)
            dropped.add(_rels_of(part))
            ct = _content_types(user, changed)
            for o in list(ct):
                if o.get("PartName", "").lstrip("/") == part:
                    ct.remove(o)
            changed["[Content_Types].xml"] = ct
            changed[user.rels_part] = user.rels


def _drop_calc_chain(user: Package, dropped: set, changed: dict) -> None:
    _drop_related(user, CALC_CHAIN_TYPE, dropped, changed)
    _finish_xml_parts(changed)


def _drop_macros(user: Package, dropped: set, changed: dict) -> None:
    _drop_related(user, VBA_TYPE, dropped, changed)
    ct = _content_types(user, changed)
    for o in ct:
        if o.get("ContentType") == MACRO_MAIN:
            o.set("ContentType", XLSX_MAIN)
    for d in list(ct):
        if d.get("Extension") == "bin" and "vbaProject" in d.get("ContentType", ""):
            ct.remove(d)
    changed["[Content_Types].xml"] = ct
    _finish_xml_parts(changed)


def splice_blocks(source, out_path: Path, blocks: dict) -> None:
    """Write ``out_path``: the package ``source`` (a path or an open file: a workbook XlsxWriter
    just wrote) with the formula ``blocks`` (by sheet, :class:`xlsim.workbook.writer.BlockCells`)
    spliced into their sheets, every part compressed."""
    collect = gc.isenabled()
    gc.disable()
    pkg = Package(source)
    try:
        changed: dict[str, bytes] = {}
        for sheet, block in blocks.items():
            part = pkg.sheet_parts[sheet]
            root = pkg.xml(part)
            rep = _SheetPatch()
            box = Rect(block.r0, block.c0, block.r1, block.c1)
            _splice_block(_Cells(root), block, box, box, rep, set())
            changed[part] = rep.fill(_serialize(root))
        out = _ZipOut(Path(out_path))
        try:
            for name, info in pkg.infos.items():
                data = changed.pop(name, None)
                out.write(name, pkg.read(name) if data is None else data,
                          info.date_time)
        finally:
            out.close()
    finally:
        pkg.close()
        if collect:
            gc.enable()


__all__ = ["PatchSpec", "SheetPrefetch", "patch_package", "patch_sheet", "splice_blocks",
           "BLOCK_NAME", "Rect", "WorkbookError"]
