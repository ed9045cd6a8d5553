"""The long fault and fuzz run (docs/reliability.md): the CI fuzz and property tests with every case
count multiplied, and many more SIGKILLs of `xlsim compute`.

Run from the repository root:  python benchmarks/fuzz_long.py [SCALE] [--kills N] [--out DIR]
SCALE multiplies the fuzz and property counts (default 20: ~22,000 fuzz and ~21,000 property
cases, about 10 minutes on one core); --kills is the number of SIGKILL trials (default 200).
Prints and writes (DIR/fuzz_stats.json, DIR/kill_stats.json) the outcome counts per target: "ok"
or the XlsimError subclass; a "BUG ..." entry (any other exception) fails the run.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scale", nargs="?", type=float, default=20.0)
    ap.add_argument("--kills", type=int, default=200)
    ap.add_argument("--out", default=None, help="folder for the JSON outcome counts")
    args = ap.parse_args()
    out = Path(args.out or tempfile.mkdtemp(prefix="xlsim-fuzz-"))
    out.mkdir(parents=True, exist_ok=True)
    env = dict(os.environ, PYTHONPATH=str(ROOT / "src") + os.pathsep + os.environ.get(
        "PYTHONPATH", ""), XLSIM_FUZZ_SCALE=str(args.scale),
        XLSIM_FUZZ_STATS=str(out / "fuzz_stats.json"), XLSIM_KILL_TRIALS=str(args.kills),
        XLSIM_KILL_STATS=str(out / "kill_stats.json"), XLSIM_KILL_SEED=str(int(time.time())))
    print(f"xlsim long fuzz run: scale {args.scale:g}, {args.kills} kills; {platform.platform()}, "
          f"Python {platform.python_version()}, {os.cpu_count()} cores")
    t0 = time.perf_counter()
    rc = subprocess.call([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                          "-W", "ignore::DeprecationWarning", "tests/test_fuzz.py",
                          "tests/test_properties.py",
                          "tests/test_reliability.py::"
                          "test_sigkill_during_compute_leaves_old_or_new"],
                         cwd=ROOT, env=env)
    seconds = time.perf_counter() - t0
    for name in ("fuzz_stats.json", "kill_stats.json"):
        p = out / name
        if p.exists():
            data = json.loads(p.read_text())
            print(f"{name}: {json.dumps(data)}")
    fuzz = json.loads((out / "fuzz_stats.json").read_text()) if (out / "fuzz_stats.json").exists() \
        else {}
    total = sum(sum(v.values()) for v in fuzz.values())
    bugs = {t: {k: n for k, n in v.items() if k.startswith("BUG")} for t, v in fuzz.items()}
    bugs = {t: v for t, v in bugs.items() if v}
    print(f"fuzz cases: {total}; bugs: {bugs or 'none'}; pytest exit {rc}; {seconds:.0f} s")
    return 1 if (rc or bugs) else 0


if __name__ == "__main__":
    sys.exit(main())
