"""Memory of a streamed `xlsim batch` (issue 13 point 4): peak RSS against the number of variants.

For each size, a parameter CSV of that many rows (a label column and five varied parameters,
seeded) is written to a temporary folder, and the command line

    python -m xlsim batch params.csv --cycle udds --out results.csv

runs in a child process. Its wall time and its own peak resident set size (``ru_maxrss`` of that
child, from ``os.wait4``: the same figure as ``getrusage(RUSAGE_CHILDREN)`` for a single child)
are printed, with vehicle-seconds per second and the output's size. The target is a peak RSS of at
most 1 GB for 1,000,000 variants x UDDS, and a peak that does not grow with the variants.

    PYTHONPATH=src python benchmarks/bench_batch_memory.py                 # 10,000 and 1,000,000
    PYTHONPATH=src python benchmarks/bench_batch_memory.py --rows 10000,100000,200000
    PYTHONPATH=src python benchmarks/bench_batch_memory.py --src /path/to/other/src   # compare
    ... --no-jit (XLSIM_JIT=0: the numpy path), --format parquet, --chunk-size K

One run per size (the 1e6 run takes minutes); the CSV is generated outside the timed child.
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
UDDS_S = 1370  # samples of the bundled UDDS (seconds 0 .. 1369)


def write_params(path: Path, n: int, seed: int = 1) -> None:
    """``n`` variants: name, mass, frontal area, drag coefficient, battery, motor scale."""
    rng = np.random.default_rng(seed)
    step = 100_000
    with open(path, "w", encoding="utf-8") as fh:
        fh.write("name,mass_kg,frontal_area_m2,drag_coefficient,battery_capacity_Ah,"
                 "motor_torque_scale\n")
        for s in range(0, n, step):
            k = min(step, n - s)
            cols = [np.char.add("v", np.arange(s, s + k).astype(str)),
                    np.char.mod("%.1f", rng.uniform(1000, 2500, k)),
                    np.char.mod("%.3f", rng.uniform(1.9, 2.9, k)),
                    np.char.mod("%.3f", rng.uniform(0.22, 0.4, k)),
                    np.char.mod("%.1f", rng.uniform(40, 150, k)),
                    np.char.mod("%.3f", rng.uniform(0.7, 1.5, k))]
            rows = cols[0]
            for c in cols[1:]:
                rows = np.char.add(np.char.add(rows, ","), c)
            fh.write("\n".join(rows.tolist()) + "\n")


def measure(n: int, folder: Path, src: Path, jit: bool, fmt: str, chunk: int | None) -> dict:
    params = folder / f"params_{n}.csv"
    write_params(params, n)
    out = folder / f"results_{n}.{fmt}"
    cmd = [sys.executable, "-m", "xlsim", "batch", str(params), "--cycle", "udds", "--out",
           str(out), "--no-progress"]
    if chunk:
        cmd += ["--chunk-size", str(chunk)]
    env = dict(os.environ, PYTHONPATH=str(src), XLSIM_JIT="1" if jit else "0")
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    err = proc.stderr.read().decode(errors="replace")
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode != 0:
        raise SystemExit(f"xlsim batch failed ({proc.returncode}) for {n} rows:\n{err[-2000:]}")
    size = out.stat().st_size
    params.unlink()
    out.unlink()
    return {"rows": n, "wall_s": wall, "rss_MB": usage.ru_maxrss / 1024.0,
            "vs_per_s": n * UDDS_S / wall, "out_MB": size / 2**20, "stderr": err.strip()}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rows", default="10000,1000000",
                    help="comma-separated table sizes (default 10000,1000000)")
    ap.add_argument("--src", default=str(ROOT / "src"),
                    help="the xlsim source tree to run (default: this checkout's src)")
    ap.add_argument("--no-jit", action="store_true", help="XLSIM_JIT=0: the numpy path")
    ap.add_argument("--format", choices=["csv", "parquet"], default="csv")
    ap.add_argument("--chunk-size", type=int, default=None)
    args = ap.parse_args(argv)
    sizes = [int(x.replace("_", "")) for x in args.rows.split(",") if x.strip()]
    print(f"machine: {platform.platform()}, {os.cpu_count()} cores, "
          f"{platform.processor() or platform.machine()}, Python {platform.python_version()}, "
          f"numpy {np.__version__}; load average {os.getloadavg()[0]:.2f}")
    print(f"source: {args.src}; path: {'numpy' if args.no_jit else 'jit (numba)'}; output: "
          f".{args.format}; chunk: {args.chunk_size or 'default'}")
    print(f"{'variants':>10} {'wall s':>9} {'peak RSS MB':>12} {'vehicle-s/s':>12} "
          f"{'output MB':>10}")
    with tempfile.TemporaryDirectory(prefix="xlsim-mem-") as tmp:
        for n in sizes:
            r = measure(n, Path(tmp), Path(args.src), not args.no_jit, args.format,
                        args.chunk_size)
            print(f"{r['rows']:>10,} {r['wall_s']:>9.1f} {r['rss_MB']:>12.0f} "
                  f"{r['vs_per_s']:>12.3g} {r['out_MB']:>10.1f}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
