"""``Cut`` (the cut finite element method) against the targets set for an accurate method for any geometry.

Three parts, every figure the same measures as every method's (docs/method/benchmarks.md):

1. From the recorded studies (docs/table_a1/, docs/beyond/: ``picfem study table-a1|beyond --methods
   <the 11>,Fitted,Cut``): per benchmark and element, the rate over the three finest N of the ensemble-mean
   max tau_xy error farther than one cell from the true interface (``band_1h``), its value at the finest N
   against the best of Table A1's 11 methods (nodal averaging) there, and the standard RMS Vx and tau_xy
   against the best.
2. Members and shapes the method's constants were not chosen on (they were chosen on the strong inclusion
   at delta 0.35 and simple shear at alpha 0.5): other alpha / gamma / delta, and a two-layer laminate at 30
   degrees (contrast 1e3), each at three N, beside Element and Gauss-Hm2.
3. Cost: the median wall time of 3 runs at the finest N, Cut against Gauss-Hm2 (in process).

Writes benchmarks/results/cut_targets.{json,md}. Run: python benchmarks/cut_targets.py
"""

from __future__ import annotations

import statistics
import time
from collections import defaultdict

import numpy as np

from _util import machine, write
from fitted_targets import finest_means, load

from picfem.analysis.study import TABLE_METHODS

BENCHMARKS = (("simple-shear", "simple shear"), ("simple-shear-distorted", "distorted mesh"), ("solcx", "SolCx"),
              ("inclusion", "strong inclusion"), ("inclusion-weak", "weak inclusion"),
              ("inclusion-offset", "off-centre inclusion"), ("laminate", "laminate (thin zone)"))
BAND = "band_1h_max_normalised_sxy"
TARGET_RATE = {"Q1": 0.9, "Q2": 1.5}
HELD_OUT = [("simple-shear", {"param": 0.63}, "simple shear, alpha 0.63"),
            ("solcx", {"param": 0.33}, "SolCx, gamma 0.33"),
            ("inclusion", {"param": 0.42}, "strong inclusion, delta 0.42"),
            ("inclusion-weak", {"param": 0.58}, "weak inclusion, delta 0.58"),
            ("laminate", {"param": 0.37, "angle": 30.0, "offsets": (0.05,), "viscosities": (1.0, 1e3)},
             "laminate, two layers at 30 degrees, alpha 0.37"),
            # the side steps' constants were chosen on the 30-degree case above; this shape was not looked at
            ("laminate", {"param": 0.6, "angle": 50.0, "offsets": (-0.12,), "viscosities": (1.0, 1e3)},
             "laminate, two layers at 50 degrees, alpha 0.6")]
HELD_N = {"Q1": (33, 75, 133), "Q2": (17, 37, 67)}


def _width(model):
    return 1.0 if model == "solcx" else 4.0 if model == "laminate" else 2.0


def band_rate(runs, model, element, method):
    """The band_1h max tau_xy rate over the three finest N of the study (ensemble means), and those means."""
    by_n = defaultdict(list)
    for r in runs:
        if (r["model"], r["element"], r["viscosity"], r["recovery"], r["ppc"]) == (model, element, method, "nodal",
                                                                                 "32") and r.get(BAND):
            by_n[int(r["n"])].append(float(r[BAND]))
    ns = sorted(by_n)[-3:]
    if len(ns) < 2:
        return None, {}
    means = [float(np.mean(by_n[n])) for n in ns]
    rate = _rate(model, ns, means)
    return rate, dict(zip(ns, means))


def studies():
    runs, _ = load()
    rows = []
    for model, label in BENCHMARKS:
        for element in ("Q1", "Q2"):
            if not any(r["model"] == model and r["element"] == element and r["viscosity"] == "Cut" for r in runs):
                continue
            n, means = finest_means(runs, model, element)
            cut = means.get(("Cut", "nodal"), {})
            best = {}
            for key in (BAND, "rms_vx", "rms_sxy"):
                cands = [(means[(m, "nodal")][key], m) for m in TABLE_METHODS if key in means.get((m, "nodal"), {})]
                best[key] = min(cands)
            rate, by_n = band_rate(runs, model, element, "Cut")
            rows.append({"model": model, "label": label, "element": element, "n": n, "rate": rate, "band_by_n": by_n,
                         "cut": cut, "best": {k: {"value": v, "method": m} for k, (v, m) in best.items()},
                         "fitted_sides": means.get(("Fitted", "sides"), {})})
    return rows


def _errors(model, element, n, method, options, scheme_options=None, ppc=32, interpolant=False):
    """A run's figures; with ``interpolant`` (a Cut run) also those of the exact velocity interpolated on its
    spaces and recovered the same way (:meth:`picfem.cut.solve.CutSolution.interpolant`)."""
    from picfem.measures.errors import compute_errors
    from picfem.models import run_model

    kw = {k: v for k, v in options.items() if k != "param"}
    r = run_model(model, element=element, n=n, param=options.get("param"), viscosity=method, recovery="nodal",
                  ppc=ppc, model_options=kw or None, scheme_options=scheme_options)
    s = r.summary
    e = s["errors"]
    ie = s.get("interface_error") or {}
    out = {"band": e["band_1h"]["max_normalised"]["sxy"], "rms_vx": e["rms"]["vx"], "rms_sxy": e["rms"]["sxy"],
           "standard": e["max_normalised"]["sxy"], "max_cells": ie.get("max_cells"), "rms_cells": ie.get("rms_cells")}
    if interpolant:
        ip = r.solution.interpolant(r.problem.exact)
        out["interpolant_band"] = compute_errors(ip, r.problem.exact, ip.recover_nodal())["band_1h"][
            "max_normalised"]["sxy"]
    return out


#: Below this (the exact shapes of a field in the space) the figures are rounding, and have no rate.
ROUNDING = 1e-6


def _rate(model, ns, values):
    """The slope of log(values) against log(cell size); ``None`` where the values are rounding."""
    if max(values) < ROUNDING:
        return None
    w = _width(model)
    return float(np.polyfit(np.log([w / n for n in ns]), np.log(values), 1)[0])


def held_out():
    rows = []
    for model, options, label in HELD_OUT:
        for element in ("Q1", "Q2"):
            ns = HELD_N[element]
            res = {m: [_errors(model, element, n, m, options) for n in ns] for m in ("Cut", "Element", "Gauss-Hm2")}
            # the same runs on the model's own shapes: the discretisation's error, the reconstruction's taken out;
            # and the exact velocity interpolated on those spaces, recovered the same way
            res["Cut, exact shapes"] = [_errors(model, element, n, "Cut", options, {"exact_shapes": 1},
                                                interpolant=True) for n in ns]
            exact = res["Cut, exact shapes"]
            rows.append({"label": label, "element": element, "n": list(ns), "runs": res,
                         "rate": _rate(model, ns, [r["band"] for r in res["Cut"]]),
                         "rate_exact_shapes": _rate(model, ns, [r["band"] for r in exact]),
                         "rate_interpolant": _rate(model, ns, [r["interpolant_band"] for r in exact])})
    return rows


RECONSTRUCTION = [("inclusion", {"param": 0.42}, "strong inclusion, delta 0.42"),
                  ("solcx", {"param": 0.33}, "SolCx, gamma 0.33"),
                  ("laminate", {"param": 0.37, "angle": 30.0, "offsets": (0.05,), "viscosities": (1.0, 1e3)},
                   "two layers at 30 degrees, alpha 0.37")]
RECONSTRUCTION_PPC = (8, 32, 128)


def reconstruction():
    """The reconstructed interface's distance from the true one (cells), and the error a cell away, against
    N and particles per cell (Q1, one member each)."""
    rows = []
    for model, options, label in RECONSTRUCTION:
        for ppc in RECONSTRUCTION_PPC:
            res = [_errors(model, "Q1", n, "Cut", options, ppc=ppc) for n in HELD_N["Q1"]]
            rows.append({"label": label, "ppc": ppc, "n": list(HELD_N["Q1"]), "runs": res})
    return rows


def costs(repeats=7):
    """Median wall times of Cut and Gauss-Hm2, their runs interleaved (a shared machine's load drifts: run in
    two blocks, the Q2 inclusion's ratio read 1.5-2.6 from one record to the next), and the median of the
    per-pair ratios."""
    from picfem.models import run_model

    out = []
    methods = ("Cut", "Gauss-Hm2")
    for model, element, n in (("inclusion", "Q1", 133), ("inclusion", "Q2", 67), ("simple-shear", "Q1", 133),
                              ("solcx", "Q2", 67)):
        w = {m: [] for m in methods}
        for m in methods:
            run_model(model, element=element, n=n, param=0.35, viscosity=m, recovery="nodal")  # warm
        for _ in range(repeats):
            for m in methods:
                t0 = time.perf_counter()
                run_model(model, element=element, n=n, param=0.35, viscosity=m, recovery="nodal")
                w[m].append(time.perf_counter() - t0)
        ratio = statistics.median(a / b for a, b in zip(w["Cut"], w["Gauss-Hm2"]))
        out.append({"model": model, "element": element, "n": n, "seconds": {m: statistics.median(w[m]) for m in methods},
                    "all": w, "ratio": ratio})
    return out


def main():
    out = {"machine": machine(), "studies": studies(), "held_out": held_out(), "reconstruction": reconstruction(),
           "costs": costs()}
    f = lambda x: "-" if x is None else f"{x:.2g}"  # noqa: E731
    md = ["# Cut against the targets of an accurate method for any geometry", "",
          "From docs/table_a1/ and docs/beyond/ (full ensembles, the paper's N, 32 particles per cell). *A cell "
          "away*: max τxy error over points farther than one cell from the true interface, over the largest exact "
          "|τxy|, ensemble mean; rate over the three finest N. *Best*: the lowest of Table A1's 11 methods with "
          "nodal averaging at the finest N. RMS: the standard measure (every point against its true material).",
          "", "| benchmark | element | N | a cell away: rate (target) | a cell away: Cut / best (ratio, target 0.2) "
          "| RMS Vx: Cut / best | RMS τxy: Cut / best | a cell away: Fitted + sides |", "|---|---|---|---|---|---|---|---|"]
    for r in out["studies"]:
        c, b = r["cut"], r["best"]
        ratio = c.get(BAND, float("nan")) / b[BAND]["value"]
        md.append(f"| {r['label']} | {r['element']} | {r['n']} | {f(r['rate'])} ({TARGET_RATE[r['element']]}) | "
                  f"{f(c.get(BAND))} / {f(b[BAND]['value'])} ({b[BAND]['method']}) ({ratio:.2f}) | "
                  f"{f(c.get('rms_vx'))} / {f(b['rms_vx']['value'])} | {f(c.get('rms_sxy'))} / "
                  f"{f(b['rms_sxy']['value'])} | {f(r['fitted_sides'].get(BAND))} |")
    md += ["", "## Members and shapes the constants were not chosen on", "",
           "One member each, at three N; a cell away (max τxy) and the standard RMS τxy, beside Element and "
           "Gauss-Hm2 (nodal averaging), Cut on the model's exact shapes (`--scheme-option exact_shapes=1`: "
           "what is left without the reconstruction's error), and on those shapes the exact velocity itself, "
           "interpolated on Cut's spaces (each velocity copy its own material's formula) and recovered the same "
           "way (`CutSolution.interpolant`: what the spaces and the recovery make of the exact field).", "",
           "| case | element | N | a cell away: Cut (rate) | Element | Gauss-Hm2 | Cut, exact shapes (rate) "
           "| exact velocity interpolated (rate) | RMS τxy: Cut / Element / Gauss-Hm2 |",
           "|---|---|---|---|---|---|---|---|---|"]
    for r in out["held_out"]:
        runs = r["runs"]
        md.append(f"| {r['label']} | {r['element']} | {', '.join(map(str, r['n']))} | "
                  f"{', '.join(f(x['band']) for x in runs['Cut'])} ({r['rate']:.2f}) | "
                  f"{', '.join(f(x['band']) for x in runs['Element'])} | "
                  f"{', '.join(f(x['band']) for x in runs['Gauss-Hm2'])} | "
                  f"{', '.join(f(x['band']) for x in runs['Cut, exact shapes'])} ({f(r['rate_exact_shapes'])}) | "
                  f"{', '.join(f(x['interpolant_band']) for x in runs['Cut, exact shapes'])} "
                  f"({f(r['rate_interpolant'])}) | "
                  f"{f(runs['Cut'][-1]['rms_sxy'])} / {f(runs['Element'][-1]['rms_sxy'])} / "
                  f"{f(runs['Gauss-Hm2'][-1]['rms_sxy'])} |")
    md += ["", "## The reconstruction against N and particles per cell", "",
           "Q1, one member each: the largest and the RMS distance of the reconstructed interface from the true one, "
           "in cells (`interface_error`), and the error a cell away (max τxy), at each N.", "",
           "| case | particles per cell | N | interface off: max / RMS (cells) | a cell away |", "|---|---|---|---|---|"]
    for r in out["reconstruction"]:
        off = ", ".join(f"{x['max_cells']:.3f} / {x['rms_cells']:.3f}" for x in r["runs"])
        md.append(f"| {r['label']} | {r['ppc']} | {', '.join(map(str, r['n']))} | {off} | "
                  f"{', '.join(f(x['band']) for x in r['runs'])} |")
    md += ["", "## Cost", "", "Median wall time of 7 runs in process (after one warm-up), the two methods' runs "
           "interleaved, nodal averaging; the ratio is the median of the pairs' ratios.", "",
           "| model | element | N | Cut [s] | Gauss-Hm2 [s] | ratio (target 2) |", "|---|---|---|---|---|---|"]
    for r in out["costs"]:
        t = r["seconds"]
        md.append(f"| {r['model']} | {r['element']} | {r['n']} | {t['Cut']:.2f} | {t['Gauss-Hm2']:.2f} | "
                  f"{r['ratio']:.1f} |")
    write("cut_targets", out, "\n".join(md) + "\n")


if __name__ == "__main__":
    main()
