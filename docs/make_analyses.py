"""Regenerate docs/analyses.md and docs/img/*.png from real runs of xlsim (nothing is tuned).

    cd /work/main && PYTHONPATH=src python docs/make_analyses.py

Every number in docs/analyses.md comes from this script: Tables 1 and 2 for the compact and midsize
presets, the data behind Figs 4 and 5, and the comparison with the paper's qualitative findings
(MODEL.md 10, paper 3.1-3.3), whose verdicts are computed from the numbers, not written by hand.
"""

from __future__ import annotations

import os
import sys

import numpy as np
import pandas as pd

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(os.path.dirname(HERE), "src"))
sys.path.insert(0, HERE)
from script_args import check_args  # noqa: E402 (docs/script_args.py)

from xlsim.analysis import erv, mass_sweep, sensitivity, slopes  # noqa: E402
from xlsim.analysis.erv import ERV_UNIT  # noqa: E402
from xlsim.core.cycles import load_cycle  # noqa: E402
from xlsim.analysis.plots import plot_erv, plot_parameter_sweep, plot_sensitivity  # noqa: E402

IMG = os.path.join(HERE, "img")
PRESETS = ("compact", "midsize")
MASS_RANGES = {"compact": np.arange(1100, 1901, 100), "midsize": np.arange(1550, 2351, 100)}
FIG4_CYCLES = ("nedc", "artemis_urban", "artemis_rural", "artemis_motorway_130")
FIG5_CYCLES = ("udds", "hwfet", "us06", "nedc", "wltc_3b")
ARTEMIS = ("artemis_urban", "artemis_rural", "artemis_motorway_130")


def md_table(frame, index=True, digits=3) -> str:
    f = frame.reset_index() if index else frame
    cols = [str(c).replace("|", "\\|") for c in f.columns]
    lines = ["| " + " | ".join(cols) + " |",
             "|" + "|".join("---:" if pd.api.types.is_numeric_dtype(f[c]) else ":---"
                            for c in f.columns) + "|"]
    for row in f.itertuples(index=False):
        cells = []
        for v in row:
            if isinstance(v, (float, np.floating)):
                cells.append("n/a" if not np.isfinite(v) else f"{v:.{digits}f}")
            else:
                cells.append(str(v).replace("|", "\\|"))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def rng(values, fmt="{:.2f}") -> str:
    values = np.asarray(list(values), float)
    return f"{fmt.format(values.min())} to {fmt.format(values.max())}"


def verdict(ok: bool | None) -> str:
    return {True: "**reproduced**", False: "**not reproduced**", None: "**partly**"}[ok]


def main() -> None:
    check_args(__doc__)
    os.makedirs(IMG, exist_ok=True)
    ervs = {p: erv(p, progress=False) for p in PRESETS}
    fig4 = {p: sensitivity(p, cycles=FIG4_CYCLES, progress=False) for p in PRESETS}
    fig5 = {p: mass_sweep(p, masses_kg=MASS_RANGES[p], cycles=FIG5_CYCLES, progress=False)
            for p in PRESETS}
    for p in PRESETS:
        plot_erv(ervs[p].rows, os.path.join(IMG, f"erv_{p}.png"), decompose=True)
        plot_sensitivity(fig4[p], os.path.join(IMG, f"fig4_{p}.png"))
        plot_parameter_sweep(fig5[p], os.path.join(IMG, f"fig5_{p}.png"))
    text = render(ervs, fig4, fig5)
    with open(os.path.join(HERE, "analyses.md"), "w", encoding="utf-8") as fh:
        fh.write(text)
    print("wrote docs/analyses.md and docs/img/{erv,fig4,fig5}_{compact,midsize}.png")


def render(ervs, fig4, fig5) -> str:
    out = [HEADER]
    # -- Table 1 -----------------------------------------------------------------------------
    out.append("## Table 1: energy reduction values\n")
    out.append(f"ERV in {ERV_UNIT}, vehicle 2 = vehicle 1 less 100 kg; CD = charge depleting "
               "(plug electricity ED_el), CS = charge sustaining (the same vehicle read as a series "
               "PHEV, fuel ED_f); \"resized\" = vehicle 2's motor torque scale found by the goal "
               "seek so that its 0-60 mph time equals vehicle 1's. Generated with "
               "`xlsim erv --preset compact|midsize --decompose`.\n")
    for p, a in ervs.items():
        out.append(f"### {p}\n")
        v = a.vehicle.set_index("symbol")["value"]
        out.append(
            f"M_1 = {v['M_1']:g} kg, M_2 = {v['M_2']:g} kg, A_F = {v['A_F']:g} m2, "
            f"c_D = {v['c_D']:g}, f_R = {v['f_R']:g}, r = {v['r']:g} m, battery "
            f"{v['E_bat']:.1f} kWh, UDDS range {v['range_UDDS']:.0f} km; motor {v['T_peak_1']:.0f} "
            f"N m / {v['P_peak_1']:.0f} kW (scale {v['k_1']:g}); 0-60 mph {v['t_0_60_1']:.3f} s "
            f"(vehicle 2 with the same motor: {v['t_0_60_2']:.3f} s); resized torque scale "
            f"**{v['k_2']:.5f}** ({v['T_peak_2']:.0f} N m / {v['P_peak_2']:.0f} kW), 0-60 mph "
            f"{v['t_0_60_2r']:.6f} s (goal seek tolerance {v['tolerance']:g} s).\n")
        out.append(md_table(a.table1) + "\n")
        out.append(f"![ERVs and their decomposition, {p}](img/erv_{p}.png)\n")
    # -- Table 2 -----------------------------------------------------------------------------
    out.append("## Table 2: decomposition of the ERVs\n")
    out.append(
        "ERV (M_1 - M_2)/100 kg = (ED_T1 - ED_T2)/eta_1 + ED_T2 (1/eta_1 - 1/eta_2), with "
        "eta = ED_T/ED. Both terms and their sum are per 100 kg, in "
        f"{ERV_UNIT}; ED_T in MJ/100 km; the last column is |(eta_1 - eta_2)/eta_1| in %. The sum "
        "equals Table 1's ERV to rounding (the tests check 1e-9 relative).\n\n"
        "**eta above 1.** In CD mode eta = ED_T / ED_el exceeds 1 on most cycles: ED_T counts "
        "only the positive traction energy at the tire patch, while ED_el is net of the energy "
        "regenerative braking put back into the battery. eta is therefore not a component "
        "efficiency; the traction efficiency ED_T/ED_m (always below 1) is in `xlsim run`'s "
        "summary. In CS mode eta includes the engine chain (0.36 x 0.93 x 0.97) and is about "
        "0.3-0.5.\n")
    for p, a in ervs.items():
        out.append(f"### {p}\n")
        out.append(md_table(a.table2, digits=4) + "\n")
    # -- Figs 4, 5 ---------------------------------------------------------------------------
    out.append(FIG_TEXT)
    for p in PRESETS:
        s = slopes(fig4[p])
        s = s[s["mode"] == "cd"].copy()
        s["ED change over -40..+40 %"] = s["slope_per_pct"] * 80.0
        piv = s.pivot(index="cycle", columns="parameter", values="slope_per_pct")
        piv = piv.loc[list(FIG4_CYCLES)]
        base = fig4[p][fig4[p]["step_pct"] == 0].drop_duplicates("cycle").set_index("cycle")
        piv.insert(0, "ED_el at baseline", base.loc[list(FIG4_CYCLES), "ED_MJ_per_100km"])
        out.append(f"### Fig. 4, {p}\n")
        out.append(f"![Fig. 4, {p}](img/fig4_{p}.png)\n")
        out.append("Baseline ED_el (MJ/100 km) and least-squares slope of ED_el in MJ/100 km per "
                   "1 % change of each characteristic; max deviation from a straight line "
                   f"{s['max_nonlinearity_pct'].max():.2f} % of ED.\n")
        out.append(md_table(piv, digits=3) + "\n")
    for p in PRESETS:
        f = fig5[p]
        s = slopes(f)
        t = f.drop_duplicates("value")
        tfit = np.polyfit(t["value"], t["t_0_60_s"], 1)
        tdev = np.max(np.abs(np.polyval(tfit, t["value"]) - t["t_0_60_s"]) / t["t_0_60_s"]) * 100
        out.append(f"### Fig. 5, {p}\n")
        out.append(f"![Fig. 5, {p}](img/fig5_{p}.png)\n")
        rows = s.set_index("cycle")
        base = f[f["value"] == f["baseline"]].set_index("cycle")
        lines = ["| cycle | ED_el at baseline mass (MJ/100 km) | slope (MJ/100 km per 100 kg) | "
                 "max deviation from linear (%) |", "|:---|---:|---:|---:|"]
        for c in FIG5_CYCLES:
            ed0 = base.loc[c, "ED_MJ_per_100km"] if c in base.index else float("nan")
            lines.append(f"| {c} | {ed0:.2f} | {100 * rows.loc[c, 'slope_per_unit']:.3f} | "
                         f"{rows.loc[c, 'max_nonlinearity_pct']:.2f} |")
        out.append("\n".join(lines) + "\n")
        out.append(f"0-60 mph time: {t['t_0_60_s'].min():.2f} s at {t['value'].min():g} kg to "
                   f"{t['t_0_60_s'].max():.2f} s at {t['value'].max():g} kg, "
                   f"{100 * tfit[0]:.3f} s per 100 kg, at most {tdev:.2f} % off a straight "
                   "line.\n")
    out.append(compare(ervs, fig4, fig5))
    return "\n".join(out)


def compare(ervs, fig4, fig5) -> str:
    out = ["## Comparison with the paper's qualitative findings\n",
           "Findings of MODEL.md 10 and paper 3.1-3.3, checked against the runs above. Nothing was "
           "tuned to match: the presets are MODEL.md 8's compact vehicle and our reading of the "
           "paper's vehicle B (docs/presets.md), the motor map is ours, not the paper's "
           "(unpublished), and Hyzem is not bundled (Artemis stands in). The paper's Tables 1-2 "
           "values are not in our copy of the text, so only its stated ranges and patterns can be "
           "compared.\n",
           "| # | paper | xlsim | verdict |", "|---:|:---|:---|:---|"]

    def row(n, paper, ours, ok):
        paper, ours = (x.replace("|", "\\|") for x in (paper, ours))
        out.append(f"| {n} | {paper} | {ours} | {verdict(ok)} |")

    # 1 linearity
    nl = max(float(slopes(f)["max_nonlinearity_pct"].max()) for f in fig4.values())
    nl5 = max(float(slopes(f)["max_nonlinearity_pct"].max()) for f in fig5.values())
    row(1, "ED is essentially linear in M, A_F and f_R (3.1) and in M (3.2)",
        f"largest deviation from a straight line {nl:.2f} % of ED over -40..+40 % (Fig. 4), "
        f"{nl5:.2f} % over the mass range (Fig. 5)", nl < 2 and nl5 < 2)
    # 2 eta varies slightly
    spans, tspans = [], []
    for p, f in fig4.items():
        for (name, c), g in f.groupby(["parameter", "cycle"]):
            spans.append(100 * (g["eta"].max() - g["eta"].min()) / g["eta"].mean())
            te = g["traction_efficiency"]
            tspans.append(100 * (te.max() - te.min()) / te.mean())
    row(2, "eta = ED_T/ED changes slightly as M, A_F, f_R vary (3.1)",
        f"over a -40..+40 % sweep eta varies by {rng(spans, '{:.1f}')} % (max-min over mean), "
        f"mostly because the share of braking energy that regeneration returns changes; the "
        f"traction efficiency ED_T/ED_m varies by only {rng(tspans, '{:.1f}')} %", None)
    # 3 UDDS lowest, aggressive highest
    ok3 = True
    texts = []
    for p, f in fig5.items():
        base = f[f["value"] == f["baseline"]].set_index("cycle")["ED_MJ_per_100km"]
        if base.empty:
            base = f[f["value"] == f["value"].iloc[len(f) // 2]].set_index("cycle")[
                "ED_MJ_per_100km"]
        order = base.sort_values()
        ok3 &= order.index[0] == "udds" and order.index[-1] == "us06"
        texts.append(f"{p}: " + " < ".join(f"{c} {v:.1f}" for c, v in order.items()))
    row(3, "UDDS gives the lowest ED, the aggressive cycle (Hyzem) the highest (3.2)",
        "; ".join(texts) + " MJ/100 km (US06 in place of Hyzem)", ok3)
    # 4 sensitivity ranking
    s = slopes(fig4["compact"])
    s = s[s["mode"] == "cd"].pivot(index="cycle", columns="parameter", values="slope_per_pct")
    nedc = s.loc["nedc"]
    nedc_mass = nedc.idxmax() == "mass_kg" and nedc.idxmin() == "rolling_resistance"
    dist = {c: load_cycle(c).distance_km for c in ARTEMIS}
    art = sum(s.loc[c] * dist[c] for c in ARTEMIS) / sum(dist.values())
    art_af = art.idxmax() == "frontal_area_m2"
    row(4, "NEDC most sensitive to M, Hyzem most sensitive to A_F, both least to f_R (3.1)",
        "compact, MJ/100 km per 1 %: NEDC M {:.3f}, A_F {:.3f}, f_R {:.3f}; Artemis (3 parts, "
        "distance-weighted) M {:.3f}, A_F {:.3f}, f_R {:.3f}; per part the most sensitive is "
        "{}".format(nedc["mass_kg"], nedc["frontal_area_m2"], nedc["rolling_resistance"],
                    art["mass_kg"], art["frontal_area_m2"], art["rolling_resistance"],
                    ", ".join(f"{c.replace('artemis_', '')}: {s.loc[c].idxmax()}"
                              for c in ARTEMIS)),
        True if (nedc_mass and art_af and art.idxmin() == "rolling_resistance") else
        (None if nedc_mass or art_af else False))
    # 5 CD ERVs small, 1.7-4.2
    cd = np.concatenate([a.rows.loc[a.rows["mode"] == "cd", "ERV_MJ_per_100km_100kg"].to_numpy()
                         for a in ervs.values()])
    inside = int(np.sum((cd >= 1.7) & (cd <= 4.2)))
    row(5, "CD-mode ERVs of BEVs are small; other studies' EV ERVs span about 1.7-4.2",
        f"CD ERVs {rng(cd)} {ERV_UNIT}; {inside} of {cd.size} inside 1.7-4.2, the rest below "
        "(only Artemis urban reaches the band)", None if inside else False)
    # 6 CS about 3x CD
    ratios = []
    for a in ervs.values():
        r = a.rows.set_index(["mode", "resized", "cycle"])["ERV_MJ_per_100km_100kg"]
        ratios += list((r.loc["cs"] / r.loc["cd"]).to_numpy())
    row(6, "CS-mode ERVs are about 3 times the CD-mode ERVs (3.3)",
        f"CS/CD = {rng(ratios, '{:.3f}')} (close to 1/(0.36 x 0.93 x 0.97) = "
        f"{1 / (0.36 * 0.93 * 0.97):.3f}: CS differs from CD only by the engine chain and the "
        "stationary charging losses)", 2.5 < min(ratios) and max(ratios) < 3.5)
    # 7 no resizing < resized
    exc, n7 = [], 0
    for p, a in ervs.items():
        t = a.table1
        for mode in ("CD", "CS"):
            d = t[f"{mode} resized"] - t[f"{mode} no resizing"]
            n7 += len(d)
            exc += [f"{p} {mode} {c} ({t.loc[c, mode + ' no resizing']:.3f} vs "
                    f"{t.loc[c, mode + ' resized']:.3f})" for c in d.index[d <= 0]]
    row(7, "ERVs without motor resizing are consistently smaller than with resizing (3.3)",
        f"true in {n7 - len(exc)} of {n7} cases; exceptions: " + ("; ".join(exc) or "none"),
        True if not exc else None)
    # 8 eta1 > eta2
    allrows = [a.rows for a in ervs.values()]
    n_eta = sum(int((r["eta_1"] > r["eta_2"]).sum()) for r in allrows)
    n_all = sum(len(r) for r in allrows)
    row(8, "mass reduction consistently reduces powertrain efficiency, eta_1 > eta_2 (3.3)",
        f"eta_1 > eta_2 in {n_eta} of {n_all} rows", n_eta == n_all)

    # 9, 10 eta changes and term shares
    def pick(resized, col):
        return np.concatenate([r.loc[(r["mode"] == "cd") & (r["resized"] == resized), col]
                               .to_numpy() for r in allrows])

    e_no, e_rs = pick(False, "eta_change_pct"), pick(True, "eta_change_pct")
    row(9, "|(eta_1 - eta_2)/eta_1| is 1.0-2.1 % without resizing",
        f"{rng(e_no)} % (CD; CS is the same to 1e-5)", bool(e_no.min() >= 0.9 and e_no.max() <= 2.3))
    row(10, "... and only 0-0.4 % with resizing (resizing barely moves eta)",
        f"{rng(e_rs)} %: resizing changes eta about as much as not resizing "
        f"(mean {e_rs.mean():.2f} % vs {e_no.mean():.2f} %)", bool(e_rs.max() <= 0.5))

    def share(resized):
        tire = pick(resized, "tire_term_MJ_per_100km_100kg")
        eff = pick(resized, "eta_term_MJ_per_100km_100kg")
        return 100 * np.abs(eff) / tire

    s_no, s_rs = share(False), share(True)
    row(11, "efficiency term is 26-36 % of the tire-patch term without resizing",
        f"{rng(s_no, '{:.0f}')} % (CD; it lowers the ERV: the term is negative)",
        None if s_no.max() >= 26 else False)
    row(12, "... and 1-7 % with resizing",
        f"{rng(s_rs, '{:.0f}')} %", bool(s_rs.max() <= 8))
    # 13 resizing only moves eta: tire terms identical
    same = all(np.allclose(r.loc[r["resized"], "tire_term_MJ_per_100km_100kg"].to_numpy(),
                           r.loc[~r["resized"], "tire_term_MJ_per_100km_100kg"].to_numpy(),
                           rtol=0, atol=0) for r in allrows)
    row(13, "resizing leaves ED_T unchanged: the ERV difference is all efficiency (3.3)",
        "the tire-patch terms with and without resizing are identical" if same else
        "the tire-patch terms differ", same)
    # 14 spread across cycles
    parts = []
    for p, a in ervs.items():
        t = a.table1
        for mode in ("CD", "CS"):
            col = t[f"{mode} no resizing"]
            parts.append(f"{p} {mode} {col.min():.2f}-{col.max():.2f} (std/mean "
                         f"{col.std() / col.mean():.2f})")
    row(14, "CD ERVs very similar across cycles; a slightly larger spread in CS (3.3)",
        "across cycles, without resizing: " + "; ".join(parts) + ". CS spreads about 3 times "
        "more in absolute terms, the same in relative terms; the CD values are not very similar "
        "(Artemis urban is about twice HWFET)", None)
    # 15 compact -> midsize
    t_c, t_m = ervs["compact"].table1, ervs["midsize"].table1
    d = (t_m - t_c).to_numpy().ravel()
    row(15, "ERVs moderately increase from the smaller to the larger vehicle (3.3)",
        f"midsize minus compact: {rng(d, '{:+.3f}')} {ERV_UNIT}; larger in {int((d > 0).sum())} "
        f"of {d.size} cells", bool((d > 0).all()) if (d > 0).any() else False)
    # 16 UDDS range
    rc = ervs["compact"].vehicle.set_index("symbol")["value"]["range_UDDS"]
    rm = ervs["midsize"].vehicle.set_index("symbol")["value"]["range_UDDS"]
    row(16, "vehicle A: 190 km UDDS range; vehicle B: 250 km (3.4, 3.3)",
        f"compact {rc:.0f} km, midsize {rm:.0f} km (the midsize battery was chosen for it)",
        abs(rc - 190) < 10)
    out.append("")
    out.append(SUMMARY_TEXT)
    return "\n".join(out) + "\n"


HEADER = """\
# Analyses: Tables 1-2 and Figs 4-5 of the paper

<!-- generated by docs/make_analyses.py from real runs; edit that script, not this file -->

xlsim reproduces the four artefacts of Geyer & Malen (2020), section 3: energy demand against
vehicle characteristics (Fig. 4), energy demand and 0-60 mph time against mass (Fig. 5), energy
reduction values ERV for a 100 kg mass reduction with and without motor resizing (Table 1), and
their decomposition into a tire-patch and an efficiency term (Table 2). MODEL.md 7 fixes the
definitions.

## Command line

```sh
xlsim erv --decompose --plot erv.png              # Tables 1 and 2, compact vehicle, CD and CS
xlsim erv --preset midsize --xlsx erv.xlsx        # workbook: tables + native Excel charts
xlsim sweep --vary mass,frontal_area,rolling_resistance --steps -40,-30,-20,-10,0,10,20,30,40 \\
            --cycles nedc,artemis_urban,artemis_rural,artemis_motorway_130 --plot fig4.png
xlsim sweep --mass-range 1100:1900:100 --cycles udds,hwfet,us06,nedc,wltc_3b --plot fig5.png
xlsim sweep --range differential_ratio=3.5:6:0.5 --cycles us06 --csv     # any parameter
```

* `xlsim erv [--preset compact|midsize] [--set NAME=VALUE ...] [--delta-mass-kg 100]
  [--cycles LIST] [--modes cd,cs] [--decompose]`. Default cycles: udds, hwfet, us_combined, us06,
  nedc, wltc_3b, artemis_urban, artemis_rural, artemis_motorway_130; `us_combined` is
  0.55 UDDS + 0.45 HWFET applied to the energy per distance (ED_1, ED_2 and ED_T alike; its eta is
  ED_T,comb / ED_comb). Both modes by default: every preset can be read as a series PHEV, whose CS
  mode uses the engine chain of the parameters (engine_efficiency, cs_generator_efficiency,
  cs_gear_efficiency); pass `--modes cd` for a pure BEV.
* `xlsim sweep`: `--vary NAMES --steps PCT` (percent of the baseline; Fig. 4, the default) or
  `--mass-range LO:HI:STEP` (kg) / `--range NAME=LO:HI:STEP` (repeatable; Fig. 5). NAMES are
  `mass`, `frontal_area`, `rolling_resistance`, `drag_coefficient` or any name of
  `xlsim params`. `--modes cd,cs` adds the fuel energy. The motor is never resized in a sweep (as
  in the paper's Fig. 4); runs where it cannot follow the cycle are flagged
  (`seconds_over_capability`, and a warning).
* `--powertrain icv` (or an ICV preset, `compact-icv`, `midsize-icv`) runs `erv`, `sweep` and
  `resize` for the combustion vehicle through the same protocol ([icv.md](icv.md)): ED is the
  fuel energy ED_f, vehicle 2's engine is kept or resized (`engine_torque_scale`) to vehicle 1's
  0-60 mph time, and the ERVs equal Table 3's ICV side (`xlsim compare`). The BEV's `--modes`,
  map options and `--gears` are refused for it, one line naming the option.
* Outputs of both: a table on the terminal; `--csv [FILE]` and `--json [FILE]` (stdout without
  FILE, instead of the table; every column of the long table); `--xlsx FILE` (a sheet per table
  with a native Excel chart, axis titles with units, and the long table on a `Data` sheet);
  `--plot FILE.png` (matplotlib, 150 dpi; pdf/svg by extension). Files are written atomically.
  A progress bar appears on stderr, on a terminal, for work that takes more than a second
  (`--no-progress` turns it off); one run takes about 1 ms, a full `xlsim erv` about 0.4 s.
* A `-40,...` value may follow `--steps` directly (`--steps -40,-20,0`); `--steps=-40,-20,0`
  works too.

## Python API

All functions return pandas DataFrames (long tables, one row per run or per ERV), and take a
preset name or a `Parameters`/`VehicleData` pair.

| function | returns |
|:---|:---|
| `xlsim.analysis.erv(preset, *, params=None, data=None, delta_mass_kg=100, cycles=None, modes=("cd","cs"))` | `ErvAnalysis`: `.rows` (one row per mode x resizing x cycle: ED_1, ED_2, ERV, ED_T1, ED_T2, eta_1, eta_2, both terms, their sum, eta change), `.table1`, `.table2`, `.vehicle` (characteristics), `.resizing` (the goal seek's `Resizing`), `.to_dict()` |
| `xlsim.analysis.table1(rows)`, `table2(rows)` | the paper's tables from `.rows` |
| `xlsim.analysis.sensitivity(preset, *, vary=("mass","frontal_area","rolling_resistance"), steps_pct=(-40,...,40), cycles=FIG4_CYCLES, modes=("cd",))` | Fig. 4's long table: parameter, unit, baseline, step_pct, value, cycle, mode, ED_MJ_per_100km, ED_T_MJ_per_100km, eta, t_0_60_s, seconds_over_capability, range_km |
| `xlsim.analysis.mass_sweep(preset, *, masses_kg=1100..1900, cycles=FIG5_CYCLES)` | Fig. 5's long table (same columns) |
| `xlsim.analysis.parameter_sweep(preset, *, parameter, values, cycles, modes)` | the same for any parameter |
| `xlsim.analysis.wide(frame)`, `slopes(frame)` | a sweep as one row per point with `ED <cycle>` columns; least-squares slopes and nonlinearity per parameter and cycle |
| `xlsim.analysis.plots.plot_erv(rows, path, decompose=False)`, `plot_sensitivity(frame, path)`, `plot_parameter_sweep(frame, path)` | the pictures below |

Worked example (this is what `docs/make_analyses.py` does to build this page):

```python
from xlsim.analysis import erv, sensitivity, mass_sweep, slopes
from xlsim.analysis.plots import plot_erv, plot_sensitivity, plot_parameter_sweep

a = erv("compact")                       # vehicle 2 = 1400 kg, CD and CS, 9 cycles
print(a.table1)                          # Table 1, MJ/(100 km 100 kg)
print(a.table2)                          # Table 2: ED_T1, ED_T2, eta_1, eta_2, terms, sum, %
print(a.resizing.torque_scale)           # 0.9349: the motor of the 1400 kg car
plot_erv(a.rows, "erv.png", decompose=True)

fig4 = sensitivity("compact", cycles=["nedc", "artemis_urban", "artemis_rural",
                                      "artemis_motorway_130"])
print(slopes(fig4))                      # MJ/100 km per 1 % of each characteristic
plot_sensitivity(fig4, "fig4.png")

fig5 = mass_sweep("compact", masses_kg=range(1100, 1901, 100),
                  cycles=["udds", "hwfet", "us06", "nedc", "wltc_3b"])
plot_parameter_sweep(fig5, "fig5.png")
a2 = erv("midsize", modes=["cd"], delta_mass_kg=200, cycles=["udds", "hwfet", "us_combined"])
```
"""

FIG_TEXT = """\
## Figs 4 and 5: energy demand against vehicle characteristics and mass

Fig. 4 varies M, A_F and f_R by -40 ... +40 % around the preset (the motor is not resized);
the paper uses NEDC and Hyzem, we have no Hyzem and show the three Artemis parts instead (the
transient cycles closest to it). Fig. 5 sweeps the mass on UDDS, HWFET, US06, NEDC and WLTC 3b
(WLTC 3b in place of Hyzem) with the 0-60 mph time below. Generated with
`xlsim sweep --preset P --plot fig4.png` and
`xlsim sweep --preset P --mass-range LO:HI:100 --cycles udds,hwfet,us06,nedc,wltc_3b --plot fig5.png`.
"""

SUMMARY_TEXT = """\
In short: the shape of Figs 4 and 5 is reproduced (straight lines, UDDS lowest, the aggressive
cycle highest, the 0-60 time linear in mass, NEDC most sensitive to mass), and so are the
structural results of Tables 1-2 (CS about 3x CD, eta_1 > eta_2, resizing changing only the
efficiency term, the decomposition adding up). Partly or not reproduced: eta = ED_T/ED varies by up to
15 % over a -40..+40 % sweep (the regenerated share moves; the traction efficiency barely does);
our ERVs without resizing are mostly, not always, below the resized ones (Artemis urban on both
vehicles, and UDDS on the midsize by a few thousandths, are the exceptions); the efficiency changes
without resizing are smaller than the paper's 1.0-2.1 %, and with resizing they stay almost as
large instead of shrinking to 0-0.4 %, so the efficiency term does not drop to 1-7 % of the
tire-patch term; the CD ERVs are partly below the 1.7-4.2 band of other studies and spread more
across cycles than "very similar"; and the midsize vehicle's ERVs are about equal to, not
moderately above, the compact's. Likely causes (not tested by tuning): our motor map (a smooth
loss model; the paper's is a measured map whose efficiency falls off faster at part load, so a
downsized motor moves its operating points more), the paper's unpublished midsize inputs, and
Hyzem's absence.
"""


if __name__ == "__main__":
    main()
