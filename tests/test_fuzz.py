"""Fuzzing the readers and ``compute`` with hypothesis: mutated cycle CSVs, map CSVs, workbook zip
parts and workbook cells. The only acceptable outcomes are success or a clean one-line error of
xlsim's own type (:class:`xlsim.core.errors.XlsimError`); anything else is a bug.

CI runs ~1,100 cases (about 13 s on one core), the same ones every time. The longer run
multiplies every count and draws them at random:
``python benchmarks/fuzz_long.py 20`` (or
``XLSIM_FUZZ_SCALE=20 python -m pytest tests/test_fuzz.py``);
``XLSIM_FUZZ_STATS=out.json`` writes the outcome counts (docs/reliability.md quotes a real run).
"""

from __future__ import annotations

import atexit
import dataclasses
import io
import json
import math
import os
import re
import sys
import time
import zipfile
from collections import Counter
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from xlsim.core.cycles import load_cycle
from xlsim.core.errors import XlsimError
from xlsim.runs.simulate import simulate
from xlsim.io.tables import load_machine_map
from xlsim.workbook import layout as L
from xlsim.workbook.compute import compute_workbook
from xlsim.workbook.reader import read_workbook

sys.path.insert(0, os.path.dirname(__file__))
from workbook_helpers import SHORT_PAIR, edit_cells, short_pair_workbook  # noqa: E402

SCALE = float(os.environ.get("XLSIM_FUZZ_SCALE", "1"))
CASE_SECONDS = 20.0
"""Most CPU time a single case may take, s (bounded time; CPU time, so a loaded machine does not
make it fail)."""

STATS: dict[str, Counter] = {}
"""Outcome counts per target: "ok" or the error's class name (and "BUG ..." for anything else)."""


def _dump_stats():
    out = os.environ.get("XLSIM_FUZZ_STATS")
    if out and STATS:
        Path(out).write_text(json.dumps({k: dict(v) for k, v in STATS.items()}, indent=1))


atexit.register(_dump_stats)


def n(count: int) -> int:
    return max(1, int(count * SCALE))


def fuzz_settings(count: int):
    """``count`` cases (times XLSIM_FUZZ_SCALE). At the default scale they are derandomized, so
    CI runs the same cases every time and its verdict does not depend on chance (as in
    tests/test_properties.py and tests/test_finite.py); a longer run (scale > 1) searches at
    random, which is where new bugs are to be found."""
    return settings(max_examples=n(count), deadline=None, database=None, print_blob=True,
                    derandomize=SCALE <= 1,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                           HealthCheck.function_scoped_fixture,
                                           HealthCheck.filter_too_much])


def outcome(target: str, fn):
    """Run ``fn``; record and return its outcome; fail on anything but success or XlsimError."""
    t0 = time.process_time()
    counter = STATS.setdefault(target, Counter())
    try:
        value = fn()
    except XlsimError as exc:
        counter[type(exc).__name__] += 1
        text = str(exc)
        assert text and "\n" not in text, f"not one line: {text!r}"
        assert "Traceback" not in text
        value = exc
    except BaseException as exc:
        counter[f"BUG {type(exc).__name__}"] += 1
        raise
    else:
        counter["ok"] += 1
    assert time.process_time() - t0 < CASE_SECONDS, "a case took too long"
    return value


# -- mutation strategies --------------------------------------------------------------------------
NASTY_TOKENS = ["nan", "NaN", "inf", "-inf", "1e309", "-1", "-0", "0", "1e308", "4e6", "2e7",
                "", " ", "abc", "1,5", "0x10", "1_000", "=cmd|' /C calc'!A0",
                "=HYPERLINK(\"http://x\")", "\"", "\"\"", "'", "\x00", "\u00e9", "\ufeff",
                "9" * 400, "1e-320", "+5", ".", "e", "#N/A", "TRUE"]
NASTY_BYTES = [b"\x00", b"\xff", b"\xfe\xff", b"\r", b"\n", b"\r\n", b",", b",,", b"#", b"\"",
               b"\xe9", b"\xc3", b"<", b"&", b"]]>", b"<!DOCTYPE x [<!ENTITY a \"b\">]>",
               b"&a;", b"\t", b" " * 50]


@st.composite
def text_mutations(draw, data: bytes, tokens=True):
    """A byte string derived from ``data`` by 1-6 random edits."""
    out = bytearray(data)
    for _ in range(draw(st.integers(1, 3))):
        op = draw(st.sampled_from(["insert", "delete", "replace", "token", "dupline", "dropline",
                                   "truncate", "swap"] if tokens else
                                  ["insert", "delete", "replace", "truncate"]))
        pos = draw(st.integers(0, max(0, len(out))))
        if op == "insert":
            out[pos:pos] = draw(st.one_of(st.sampled_from(NASTY_BYTES),
                                          st.binary(min_size=1, max_size=8)))
        elif op == "delete":
            del out[pos:pos + draw(st.integers(1, 20))]
        elif op == "replace" and out:
            pos = min(pos, len(out) - 1)
            out[pos] = draw(st.integers(0, 255))
        elif op == "truncate":
            del out[pos:]
        elif op in ("token", "dupline", "dropline", "swap"):
            text = out.decode("utf-8", errors="surrogateescape")
            lines = text.split("\n")
            k = draw(st.integers(0, max(0, len(lines) - 1)))
            if op == "token":
                cells = lines[k].split(",")
                j = draw(st.integers(0, max(0, len(cells) - 1)))
                cells[j] = draw(st.one_of(
                    st.sampled_from(NASTY_TOKENS),
                    st.floats(allow_nan=True, allow_infinity=True).map(repr),
                    st.integers(-10**12, 10**12).map(str)))
                lines[k] = ",".join(cells)
            elif op == "dupline":
                lines.insert(k, lines[k])
            elif op == "dropline":
                del lines[k]
            else:
                j = draw(st.integers(0, max(0, len(lines) - 1)))
                lines[k], lines[j] = lines[j], lines[k]
            out = bytearray("\n".join(lines).encode("utf-8", errors="surrogateescape"))
    return bytes(out)


BASE_CYCLES = [
    "time_s,speed_mps\n" + "".join(f"{t},{max(0.0, 8 * math.sin(t / 4)):.3f}\n"
                                   for t in range(25)),
    "# comment\ntime,speed_kmh,grade_percent\n" + "".join(
        f"{t / 2},{20 + t % 7},{(t % 5) - 2}\n" for t in range(30)),
    "t,speed_mph\n0,0\n1,3\n2.5,6\n4,9\n7,4\n9,0\n",
    "time_s,speed\n0,0\n1,1\n2,2\n",
]
BASE_MAP = ("torque_Nm\\speed_rpm,0,1000,2000,4000\n0,0.7,0.8,0.85,0.8\n100,0.8,0.9,0.92,0.9\n"
            "200,0.75,0.88,0.91,0.89\n")
BASE_CURVE = "speed_rpm,max_torque_Nm\n0,200\n2000,200\n4000,100\n"


# -- (a) cycle CSVs -------------------------------------------------------------------------------
@fuzz_settings(500)
@given(base=st.sampled_from(range(len(BASE_CYCLES))), data=st.data(),
       unit=st.sampled_from([None, None, "km/h", "mph", "m/s"]))
def test_fuzz_cycle_csv(tmp_path_factory, base, data, unit):
    blob = data.draw(text_mutations(BASE_CYCLES[base].encode()))
    path = tmp_path_factory.getbasetemp() / "fuzz_cycle.csv"
    path.write_bytes(blob)

    def run():
        c = load_cycle(path, speed_unit=unit)
        assert c.duration_s >= 1 and c.speed_mps.min() >= 0
        if c.duration_s <= 20_000:
            r = simulate(_params(), c)
            for key, v in r.summary.items():
                if isinstance(v, float):
                    assert math.isfinite(v), (key, v)
        return c

    outcome("cycle_csv", run)


def _params():
    from xlsim.powertrain.presets import get_preset

    return get_preset("compact").parameters()


# -- (a') map CSVs --------------------------------------------------------------------------------
@fuzz_settings(150)
@given(data=st.data(), which=st.sampled_from(["map", "curve", "both"]))
def test_fuzz_map_csv(tmp_path_factory, data, which):
    d = tmp_path_factory.getbasetemp()
    m, c = BASE_MAP.encode(), BASE_CURVE.encode()
    if which in ("map", "both"):
        m = data.draw(text_mutations(m))
    if which in ("curve", "both"):
        c = data.draw(text_mutations(c))
    (d / "fz.csv").write_bytes(m)
    (d / "fz_max_torque.csv").write_bytes(c)
    outcome("map_csv", lambda: load_machine_map(d / "fz.csv", kind="motor"))


# -- (b) workbook zip parts -----------------------------------------------------------------------
_BASE: dict = {}


def base_workbook(tmp_path_factory) -> Path:
    """A small valid workbook (a 30 s cycle chosen, a 45 s one beside it: short_pair_workbook),
    written once per session."""
    if "path" not in _BASE:
        path = short_pair_workbook(tmp_path_factory.mktemp("fuzzbase") / "base.xlsx")
        with zipfile.ZipFile(path) as z:
            _BASE["parts"] = [(i, z.read(i.filename)) for i in z.infolist()]
        _BASE["path"] = path
    return _BASE["path"]


ZIP_OPS = ["flip", "flip", "value", "value", "splice", "truncate_part", "delete_part",
           "raw_truncate", "raw_flip", "dimension", "rename_part"]


def _mutated_zip(draw, parts) -> bytes:
    parts = [(i.filename, bytearray(d)) for i, d in parts]
    names = [p for p, _ in parts]
    sheets = [k for k, p in enumerate(names) if p.startswith("xl/worksheets/sheet")]
    xml = [k for k, p in enumerate(names) if p.endswith((".xml", ".rels"))]
    raw_ops = []
    for _ in range(draw(st.integers(1, 3))):
        op = draw(st.sampled_from(ZIP_OPS))
        if op.startswith("raw_"):
            raw_ops.append(op)
            continue
        k = draw(st.sampled_from(sheets if op in ("value", "dimension") else xml))
        name, blob = parts[k]
        if blob is None:  # deleted by an earlier edit
            continue
        if op == "flip" and blob:
            for _ in range(draw(st.integers(1, 8))):
                pos = draw(st.integers(0, len(blob) - 1))
                blob[pos] ^= draw(st.integers(1, 255))
        elif op == "value":
            text = blob.decode("utf-8", errors="surrogateescape")
            hits = list(re.finditer(r"<v>[^<]*</v>", text))
            if hits:
                h = hits[draw(st.integers(0, len(hits) - 1))]
                new = draw(st.one_of(st.sampled_from(NASTY_TOKENS), st.floats().map(repr),
                                     st.text(max_size=20)))
                new = new.replace("&", "&amp;").replace("<", "&lt;")
                text = text[:h.start()] + f"<v>{new}</v>" + text[h.end():]
                blob = bytearray(text.encode("utf-8", errors="surrogateescape"))
        elif op == "splice":
            pos = draw(st.integers(0, len(blob)))
            blob[pos:pos] = draw(st.sampled_from(NASTY_BYTES + [
                b'<c r="XFD1048576"><v>1</v></c>', b'<row r="1048576">', b"</row>",
                b'<c r="B4" t="s"><v>99999</v></c>', b'<f>1/0</f>']))
        elif op == "truncate_part":
            del blob[draw(st.integers(0, len(blob))):]
        elif op == "delete_part":
            blob = None
        elif op == "dimension":
            text = blob.decode("utf-8", errors="surrogateescape")
            text = re.sub(r'<dimension ref="[^"]*"/>',
                          '<dimension ref="' + draw(st.sampled_from(
                              ["A1:XFD1048576", "A1", "ZZZZ0", "", "B2:A1"])) + '"/>', text)
            blob = bytearray(text.encode("utf-8", errors="surrogateescape"))
        elif op == "rename_part":
            name = draw(st.sampled_from(["../evil.xml", "xl/../../x.xml", "/abs.xml",
                                         name + ".bak", name.upper()]))
        parts[k] = (name, blob)
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as z:
        for name, blob in parts:
            if blob is not None:
                z.writestr(name, bytes(blob))
    raw = bytearray(out.getvalue())
    for op in raw_ops:
        if op == "raw_truncate":
            del raw[draw(st.integers(0, len(raw))):]
        elif raw:
            for _ in range(draw(st.integers(1, 6))):
                pos = draw(st.integers(0, len(raw) - 1))
                raw[pos] ^= draw(st.integers(1, 255))
    return bytes(raw)


@fuzz_settings(350)
@given(data=st.data())
def test_fuzz_workbook_parts(tmp_path_factory, data):
    base_workbook(tmp_path_factory)
    blob = _mutated_zip(data.draw, _BASE["parts"])
    path = tmp_path_factory.getbasetemp() / "fuzz_parts.xlsx"
    path.write_bytes(blob)
    outcome("workbook_parts", lambda: read_workbook(path))


# -- (c) workbook cells, through compute ----------------------------------------------------------
CELL_VALUES = st.one_of(
    st.sampled_from([1500.0, 0.3, 0.9, 0.95, 1.0, 2.0, 10.0, 100.0]),  # mostly plausible
    st.floats(0.01, 5000.0),
    st.none(),
    st.floats(allow_nan=False, allow_infinity=False),  # NaN/inf cannot be stored in a cell
    st.integers(-10**15, 10**15),
    st.sampled_from([0, -1, 1e-300, 1e300, 0.5, 1, 2, 1e6]),
    st.sampled_from(["cd", "cs", *SHORT_PAIR, "udds", "", " ", "=cmd|' /C calc'!A0",
                     "=HYPERLINK(\"http://x\",\"y\")", "=1/0", "=B5", "1.5", "../../etc/passwd",
                     "x" * 32767, "\u00e9\u00e8", "=SUM(A1:A3)"]),
    st.text(max_size=30),
)


def _target_cells():
    out = [(L.INPUTS, L.cell(L.INPUT_ROW_OF[name], L.INPUT_VALUE_COL)) for name in L.INPUT_ROW_OF
           if L.INPUT_ROWS[name].kind in ("param", "run", "resize", "info")]
    out += [(L.CYCLES, f"B{r}") for r in (1, 2, 3, 4, 5, 20, 33)]
    r0 = L.MAP_AXIS_ROW
    out += [(L.MOTOR, L.cell(r0, 1)), (L.MOTOR, L.cell(r0, 2)), (L.MOTOR, L.cell(r0 + 1, 0)),
            (L.MOTOR, L.cell(r0 + 2, 3)), (L.GENERATOR, L.cell(r0 + 3, 3)),
            (L.BATTERY, L.cell(L.BATTERY_AXIS_ROW, 1)),
            (L.BATTERY, L.cell(L.BATTERY_AXIS_ROW + 1, 0)),
            (L.BATTERY, L.cell(L.BATTERY_AXIS_ROW + 2, 2))]
    return out


TARGETS = _target_cells()


@fuzz_settings(120)
@given(edits=st.dictionaries(st.sampled_from(TARGETS), CELL_VALUES, min_size=1, max_size=3))
def test_fuzz_compute_cells(tmp_path_factory, edits):
    d = tmp_path_factory.getbasetemp()
    src, out = d / "fuzz_cells.xlsx", d / "fuzz_cells_out.xlsx"
    try:
        edit_cells(base_workbook(tmp_path_factory), src, edits)
    except AssertionError:  # the cell is not in the sheet XML (an empty cell xlsim never wrote)
        return
    out.unlink(missing_ok=True)

    def run():
        rep = compute_workbook(src, out=out, backup=False)
        # whatever compute writes, the reader reads back, with the same inputs
        back = read_workbook(out)
        assert back.cycle_name == rep.model.cycle_name and back.mode == rep.model.mode
        for f in dataclasses.fields(back.params):
            a, b = getattr(back.params, f.name), getattr(rep.model.params, f.name)
            # XlsxWriter writes numbers with 16 significant digits ("%.16g"), not 17: a value may
            # come back 1 ulp off (a resized motor_torque_scale of 1.0000000000000002 reads as 1)
            if isinstance(a, str) or isinstance(b, str):  # a word parameter (step_rule)
                assert a == b, (f.name, a, b)
                continue
            assert (a is None and b is None) or math.isclose(a, b, rel_tol=1e-15), (f.name, a, b)
        return rep

    got = outcome("compute_cells", run)
    if isinstance(got, XlsimError):
        assert not out.exists(), "a refused compute must not write its output"


def test_fuzz_case_count():
    """CI's budget: at least 1,000 fuzz cases in all (when the whole module ran)."""
    targets = ("cycle_csv", "map_csv", "workbook_parts", "compute_cells")
    if not all(t in STATS for t in targets):
        pytest.skip("not every fuzz target ran in this session")
    total = sum(sum(STATS[t].values()) for t in targets)
    assert total >= min(1000, n(1000)), STATS
    assert not any(k.startswith("BUG") for t in targets for k in STATS[t])
