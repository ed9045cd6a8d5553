"""Workbook benchmark (issues 3, 7 and 11): whole-process time of `xlsim new` and `xlsim compute`
on a WLTC 3b workbook, BEV and ICV (6-speed), of `xlsim compute` in place on the same workbook
holding a user's additions (a sheet of notes, a hidden sheet, notes beside Calc and Results, a
colour, a comment, a defined name, data validation, a conditional format, document properties;
saved by LibreOffice when it is installed, as a user's file would be), and of LibreOffice's forced
recalculation of the same files, in one run.

Run: python benchmarks/bench_workbook.py [--repeat 5]
Prints medians (s) of separate processes, as a user would see them. Targets: compute <= 1.5 s
(BEV), compute in place with the additions <= 1.5 s (BEV) and <= 3 s (ICV).
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def timed(cmd, env) -> float:
    t = time.perf_counter()
    subprocess.run(cmd, check=True, env=env, stdout=subprocess.DEVNULL)
    return time.perf_counter() - t


def add_user_content(src: Path, dst: Path) -> None:
    """The user's additions of issue 11 (tests/workbook_helpers.add_everything), with openpyxl."""
    sys.path.insert(0, str(ROOT / "tests"))
    from workbook_helpers import add_everything, openpyxl_edit

    openpyxl_edit(src, dst, add_everything)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT / "src") + os.pathsep + env.get("PYTHONPATH", "")
    py = [sys.executable, "-m", "xlsim"]
    sys.path.insert(0, str(ROOT / "src"))
    from xlsim.workbook.recalc import find_soffice, recalc_libreoffice

    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}")
    for label, extra in (("compact BEV", []), ("compact-icv ICV, 6 gears", ["--powertrain", "icv"])):
        with tempfile.TemporaryDirectory() as tmp:
            tmp = Path(tmp)
            book = tmp / "wltc.xlsx"
            news, computes, los, mine = [], [], [], []
            for _ in range(args.repeat):
                book.unlink(missing_ok=True)
                news.append(timed(py + ["new", str(book), "--cycle", "wltc_3b", *extra], env))
                computes.append(timed(py + ["compute", str(book), "--no-backup"], env))
                if find_soffice():
                    t = time.perf_counter()
                    recalc_libreoffice(book, tmp / "lo")
                    los.append(time.perf_counter() - t)
            users = tmp / "users.xlsx"
            add_user_content(book, users)
            saved_by = "openpyxl"
            if find_soffice():  # as LibreOffice saves it (shared formulas, its own styles)
                users = recalc_libreoffice(users, tmp / "lo_users")
                saved_by = "LibreOffice"
            work = tmp / "work.xlsx"
            for _ in range(args.repeat):
                work.write_bytes(users.read_bytes())
                mine.append(timed(py + ["compute", str(work)], env))
            size = book.stat().st_size
        print(f"workbook: {label} on WLTC 3b (1801 rows in Calc), {size / 1e6:.2f} MB")
        print(f"  xlsim new      (whole process): median {statistics.median(news):.3f} s "
              f"(min {min(news):.3f}, n={len(news)})")
        target = "" if extra else (f"; target <= 1.5 s: "
                                   f"{'met' if statistics.median(computes) <= 1.5 else 'MISSED'}")
        print(f"  xlsim compute  (whole process): median {statistics.median(computes):.3f} s "
              f"(min {min(computes):.3f}, n={len(computes)}){target}")
        limit = 3.0 if extra else 1.5
        print(f"  xlsim compute in place, with a user's additions (saved by {saved_by}), "
              f"backup included: median {statistics.median(mine):.3f} s (min {min(mine):.3f}, "
              f"n={len(mine)}); target <= {limit} s: "
              f"{'met' if statistics.median(mine) <= limit else 'MISSED'}")
        if los:
            print(f"  LibreOffice forced recalculation: median {statistics.median(los):.3f} s "
                  f"(min {min(los):.3f}); compute / LibreOffice = "
                  f"{statistics.median(computes) / statistics.median(los):.2f}")
        else:
            print("  LibreOffice not installed: no recalculation timing")
    return 0


if __name__ == "__main__":
    sys.exit(main())
