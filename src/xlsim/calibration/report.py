"""Reports of a calibration: statistics table, per-vehicle residuals, the residual plot (PNG)."""

from __future__ import annotations

import math

import numpy as np


def statistics_rows(stats_by_label: dict[str, dict[str, dict]]) -> list[tuple]:
    """Rows (what, cycle, n, median |e| %, bias %, RMS %, max |e| %) of several statistics."""
    rows = []
    for what, stats in stats_by_label.items():
        for cycle, s in stats.items():
            rows.append((what, cycle, s["n"], _pct(s["median_abs_pct"]), _pct(s["bias_pct"]),
                         _pct(s["rms_pct"]), _pct(s["max_abs_pct"])))
    return rows


STATISTICS_HEADERS = ("errors", "cycle", "n", "median_|e|_%", "bias_%", "RMS_%", "max_|e|_%")


def _pct(x):
    return "n/a" if x is None else f"{x:.2f}"


def residual_columns(run) -> dict[str, list]:
    """Per-vehicle table: labels, measured and model energy (an ICV: fuel, L/100 km), in-sample
    and cross-validated error."""
    prob, res = run.problem, run.result
    v = prob.vehicles
    pred = prob.predict(res.values)
    cols: dict[str, list] = {"line": list(v.lines), "vehicle": list(v.labels),
                             "make": list(v.makes), "group": list(v.groups)}
    cv = run.cross_validations.get(run.step_rule)
    unit = "L_per_100km" if getattr(v, "powertrain", "bev") == "icv" else "kWh_per_100km"
    for c in prob.cycles:
        cols[f"{c}_measured_{unit}"] = v.measured_kWh_per_100km[c].tolist()
        cols[f"{c}_model_{unit}"] = pred[c]["energy"].tolist()
        cols[f"{c}_error_pct"] = (100 * res.errors[c]).tolist()
        if cv is not None:
            cols[f"{c}_cv_error_pct"] = (100 * cv.errors[c]).tolist()
        cols[f"{c}_uncalibrated_error_pct"] = (100 * run.uncalibrated_errors[c]).tolist()
    return cols


def by_make(makes: list[str], errors: dict[str, np.ndarray]) -> list[tuple]:
    """Rows (make, vehicles, per cycle: median |e| %, bias %) grouped by make (case-insensitive,
    shown as first spelt)."""
    shown: dict[str, str] = {}
    for m in makes:
        shown.setdefault(m.lower(), m)
    rows = []
    for key in sorted(shown):
        idx = np.array([i for i, m in enumerate(makes) if m.lower() == key])
        row = [shown[key], int(idx.size)]
        for c, e in errors.items():
            x = e[idx]
            x = x[~np.isnan(x)]
            row += [f"{100 * np.median(np.abs(x)):.1f}" if x.size else "n/a",
                    f"{100 * np.mean(x):+.1f}" if x.size else "n/a"]
        rows.append(tuple(row))
    return rows


def residual_plot(path, labels: list[str], errors: dict[str, dict[str, np.ndarray]],
                  title: str = "") -> None:
    """A PNG (or PDF/SVG by suffix) of the relative error of every vehicle, one panel per cycle.

    ``errors`` maps a series name ("in-sample", "cross-validated", "uncalibrated") to per-cycle
    arrays of relative errors (fractions) in ``labels`` order. The +-5 % band is shaded.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    series = list(errors)
    cycles = list(next(iter(errors.values())))
    n = len(labels)
    fig, axes = plt.subplots(1, len(cycles), figsize=(5.2 * len(cycles), 0.22 * n + 1.6),
                             sharey=True, squeeze=False)
    y = np.arange(n)
    markers = {"uncalibrated": ("x", "0.55"), "in-sample": ("o", "C0"),
               "cross-validated": ("D", "C3")}
    for ax, c in zip(axes[0], cycles):
        ax.axvspan(-5, 5, color="0.92", zorder=0)
        ax.axvline(0, color="0.4", lw=0.8)
        for s in series:
            mk, col = markers.get(s, ("s", None))
            e = 100 * np.asarray(errors[s][c], dtype=float)
            ax.plot(e, y, mk, color=col, ms=4, label=s, mfc="none" if s == "uncalibrated"
                    else col, ls="none")
        med = {s: np.nanmedian(np.abs(100 * np.asarray(errors[s][c]))) for s in series}
        ax.set_title(f"{c.upper()}\nmedian |error|: " +
                     ", ".join(f"{s} {m:.1f} %" for s, m in med.items() if math.isfinite(m)),
                     fontsize=8)
        ax.set_xlabel("model / measured - 1 (%)")
        ax.grid(axis="x", color="0.85", lw=0.5)
    axes[0][0].set_yticks(y)
    axes[0][0].set_yticklabels([lab[:48] for lab in labels], fontsize=6)
    axes[0][0].invert_yaxis()
    axes[0][-1].legend(fontsize=7, loc="lower right")
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
