"""``Fitted`` against the targets set for an accurate method, from the recorded studies' runs.

Reads docs/table_a1/ and docs/beyond/ (``runs.csv``, ``rates.csv``, written by ``picfem study table-a1 --methods
...,Fitted`` and ``picfem study beyond --methods ...,Fitted``) and writes, per benchmark and element, the rate of the
ensemble-mean maximum tau_xy error of ``Fitted`` (nodal averaging, and per material side: ``sides``), and the
ensemble-mean errors at the finest N against the best of Table A1's 11 methods there (nodal averaging, as in
the paper), and the cost of a run at the finest N (in process, medians of 3, member 0.35; distorted: 0.8).
Writes benchmarks/results/fitted_targets.{json,md}. Run: python benchmarks/fitted_targets.py
"""

from __future__ import annotations

import csv
from collections import defaultdict
from pathlib import Path

import numpy as np

from _util import machine, write

from picfem.analysis.study import TABLE_METHODS

ROOT = Path(__file__).resolve().parent.parent / "docs"
BENCHMARKS = (("simple-shear", "simple shear"), ("simple-shear-distorted", "distorted mesh"), ("solcx", "SolCx"),
              ("inclusion", "strong inclusion"), ("inclusion-weak", "weak inclusion"))
MEASURES = (("max_normalised_sxy", "max τxy"), ("rms_vx", "RMS Vx"), ("rms_sxy", "RMS τxy"),
            ("band_1h_max_normalised_sxy", "max τxy a cell away"), ("band_2h_max_normalised_sxy", "two cells away"),
            ("per_side_max_normalised_sxy", "max τxy per side"))


def load():
    runs, rates = [], {}
    for d in ("table_a1", "beyond"):
        with open(ROOT / d / "runs.csv") as f:
            runs += list(csv.DictReader(f))
        with open(ROOT / d / "rates.csv") as f:
            for r in csv.DictReader(f):
                rates[(r["model"], r["element"], r["method"], r["recovery"], r["norm"], r["field"])] = \
                    float(r["rate"]) if r["rate"] not in ("", "None") else None
    return runs, rates


def finest_means(runs, model, element):
    """(method, recovery) -> {measure: ensemble mean at the finest N}."""
    rows = [r for r in runs if r["model"] == model and r["element"] == element and r["ppc"] == "32"]
    n_max = max(int(r["n"]) for r in rows)
    acc = defaultdict(lambda: defaultdict(list))
    for r in rows:
        if int(r["n"]) == n_max:
            for key, _ in MEASURES:
                if r.get(key) not in (None, ""):
                    acc[(r["viscosity"], r["recovery"])][key].append(float(r[key]))
    return n_max, {k: {m: float(np.mean(v)) for m, v in d.items()} for k, d in acc.items()}


def rate_without_coarsest(runs, model, element, method, recovery):
    """The max tau_xy rate over the three finest N (the coarsest is where a fit may fall back)."""
    by_n = defaultdict(list)
    for r in runs:
        if (r["model"], r["element"], r["viscosity"], r["recovery"], r["ppc"]) == (model, element, method, recovery,
                                                                                 "32"):
            by_n[int(r["n"])].append(float(r["max_normalised_sxy"]))
    ns = sorted(by_n)[1:]
    width = 1.0 if model == "solcx" else 2.0
    return float(np.polyfit(np.log([width / n for n in ns]), np.log([np.mean(by_n[n]) for n in ns]), 1)[0])


def cost(model, element, n, repeats=3):
    """Median wall seconds of a Fitted + sides run and of a Gauss-Hm2 run, in process."""
    import time

    from picfem.models import run_model

    out = {}
    for method, recovery in (("Fitted", "sides"), ("Gauss-Hm2", "nodal")):
        t = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            run_model(model, element=element, n=n, param=0.35 if model != "simple-shear-distorted" else 0.8,
                      viscosity=method, recovery=recovery)
            t.append(time.perf_counter() - t0)
        out[method] = float(np.median(t))
    return out


def maps():
    """tau_xy error maps of the strong inclusion (Q1, N = 133, delta = 0.35), zoomed on the disc."""
    from _util import RESULTS

    from picfem.models import run_model
    from picfem.plot.error_map import plot_error_map

    out = {}
    for method, recovery in (("Element", "nodal"), ("Gauss-Hm2", "nodal"), ("Fitted", "nodal"), ("Fitted", "sides")):
        r = run_model("inclusion", n=133, param=0.35, viscosity=method, recovery=recovery)
        plot_error_map(r, RESULTS / "figures" / f"inclusion_{method}_{recovery}", fields=("sxy",),
                       window=(-0.45, 0.45, -0.45, 0.45))
        out[f"{method} {recovery}"] = r.summary["errors"]["max_normalised"]["sxy"]
    return out


def main():
    runs, rates = load()
    out = {"machine": machine(), "rows": []}
    md = ["# Fitted against the converging-method targets", "",
          "From docs/table_a1/ and docs/beyond/ (full ensembles, the paper's N, 32 ppc). Rates: slope of the "
          "ensemble-mean error against h. Errors: ensemble means at the finest N; *best* is the lowest of Table "
          "A1's 11 methods with nodal averaging. `Fitted + sides`: per-side recovery. Every figure of this first "
          "table is the standard measure (every point against its true material); the next table adds the bands "
          "and the per-side measure.", "",
          "| benchmark | element | N | max τxy rate: Fitted / + sides (+ sides, 3 finest N) | "
          "max τxy: Fitted / + sides / best | RMS Vx: + sides / best | RMS τxy: Fitted / + sides / best | "
          "cost: + sides / Gauss-Hm2 [s] |", "|---|---|---|---|---|---|---|---|"]
    for model, label in BENCHMARKS:
        for element in ("Q1", "Q2"):
            n, means = finest_means(runs, model, element)
            best = {}
            for key, _ in MEASURES:
                cands = [(means[(m, "nodal")][key], m) for m in TABLE_METHODS
                         if key in means.get((m, "nodal"), {})]
                best[key] = min(cands) if cands else (float("nan"), "-")
            fn, fs = means.get(("Fitted", "nodal"), {}), means.get(("Fitted", "sides"), {})
            rn = rates.get((model, element, "Fitted", "nodal", "max", "sxy"))
            rs = rates.get((model, element, "Fitted", "sides", "max", "sxy"))
            r3 = rate_without_coarsest(runs, model, element, "Fitted", "sides")
            c = cost(model, element, n)
            row = {"model": model, "element": element, "n": n, "rate_nodal": rn, "rate_sides": rs,
                   "rate_sides_3_finest": r3, "cost_seconds": c,
                   "fitted_nodal": fn, "fitted_sides": fs, "best": {k: {"value": v, "method": m}
                                                                    for k, (v, m) in best.items()}}
            out["rows"].append(row)

            def g(d, k):
                return f"{d[k]:.2g}" if k in d else "-"
            md.append(f"| {label} | {element} | {n} | {rn:.2f} / {rs:.2f} ({r3:.2f}) | {g(fn, 'max_normalised_sxy')} / "
                      f"{g(fs, 'max_normalised_sxy')} / {best['max_normalised_sxy'][0]:.2g} "
                      f"({best['max_normalised_sxy'][1]}) | {g(fs, 'rms_vx')} / {best['rms_vx'][0]:.2g} "
                      f"({best['rms_vx'][1]}) | {g(fn, 'rms_sxy')} / {g(fs, 'rms_sxy')} / "
                      f"{best['rms_sxy'][0]:.2g} ({best['rms_sxy'][1]}) | {c['Fitted']:.2f} / {c['Gauss-Hm2']:.2f} "
                      f"({c['Fitted'] / c['Gauss-Hm2']:.1f}x) |")
    md += ["", "## One yardstick", "",
           "Max τxy (normalised by the largest exact |τxy|) at the finest N, ensemble means, under the three "
           "measures: *standard*, every point against the exact field of its true material (every method); "
           "*a cell away*, the same over points farther than one cell from the true interface (every method); "
           "*per side*, each cell against its own side's formula (Fitted only). Rate: over the paper's N.", "",
           "| benchmark | element | N | standard: + sides / best | a cell away: + sides / best (rate + sides) | "
           "two cells away: + sides / best | per side: + sides (rate) |", "|---|---|---|---|---|---|---|"]
    for row in out["rows"]:
        fs, best = row["fitted_sides"], row["best"]
        model, element = row["model"], row["element"]
        rb = rates.get((model, element, "Fitted", "sides", "band_1h.max", "sxy"))
        rp = rates.get((model, element, "Fitted", "sides", "per_side.max", "sxy"))

        def g(d, k):
            return f"{d[k]:.2g}" if k in d else "-"

        def b(k):
            return f"{best[k]['value']:.2g} ({best[k]['method']})"

        def r(x):
            return "-" if x is None else f"{x:.2f}"
        label = dict(BENCHMARKS)[model]
        md.append(f"| {label} | {element} | {row['n']} | {g(fs, 'max_normalised_sxy')} / {b('max_normalised_sxy')} | "
                  f"{g(fs, 'band_1h_max_normalised_sxy')} / {b('band_1h_max_normalised_sxy')} ({r(rb)}) | "
                  f"{g(fs, 'band_2h_max_normalised_sxy')} / {b('band_2h_max_normalised_sxy')} | "
                  f"{g(fs, 'per_side_max_normalised_sxy')} ({r(rp)}) |")
    out["maps"] = maps()
    md += ["", "Maps of the strong inclusion's tau_xy error (Q1, N = 133, delta = 0.35; "
           "benchmarks/results/figures/inclusion_*.png), max normalised error: "
           + ", ".join(f"{k} {v:.3f}" for k, v in out["maps"].items()) + "."]
    write("fitted_targets", out, "\n".join(md) + "\n")


if __name__ == "__main__":
    main()
