"""picfem in ASPECT's terms: its regression outputs reproduced, and its averaging operators measured.

1. ASPECT's tests inclusion_2/_4 and sol_kz_2/_4 (Q2-Q1, 3 x 3 Gauss points, exact
   viscosity at them; inclusion: volume normalisation, SolKz: surface), without
   averaging (the outputs ASPECT's repository stored) and with ``project-q1``
   (its current tests), against the numbers ASPECT prints.
2. The strong inclusion (contrast 1e3, centred) on Q2-Q1 with each averaging
   operator, for the exact viscosity at the quadrature points and for Direct
   (32 particles per cell): ASPECT's u_L2 and p_L2 and the paper's normalised
   maximum tau_xy (nodal averaging), at N = 16, 32, 64, 128, with the rates.

Writes benchmarks/results/aspect.{json,md}. Run: python benchmarks/aspect_comparison.py
"""

from __future__ import annotations

import numpy as np

from _util import machine, write

from picfem.analysis.aspect import ASPECT_NORMS, ASPECT_OUTPUTS, run_aspect_case
from picfem.models import run_model
from picfem.viscosity.averaging import AVERAGING

NS = (16, 32, 64, 128)


def _rate(ns, errs):
    return float(np.polyfit(np.log(2.0 / np.array(ns)), np.log(errs), 1)[0])


def regression():
    rows, md = [], ["## 1. ASPECT's regression outputs", "",
                    "| ASPECT test | averaging | norm | ASPECT | picfem | relative difference |", "|---|---|---|---|---|---|"]
    for (model, n, avg), ref in ASPECT_OUTPUTS.items():
        s = run_aspect_case(model, n, avg)
        test = f"{'inclusion' if model == 'inclusion' else 'sol_kz'}_{2 if n == 4 else 4} ({n} x {n})"
        for name, r in zip(ASPECT_NORMS, ref):
            got = s["errors"]["aspect"][name]
            rows.append({"model": model, "n": n, "averaging": avg, "norm": name, "aspect": r, "picfem": got,
                         "relative": got / r - 1})
            md.append(f"| {test} | {avg} | {name} | {r:.7g} | {got:.7g} | {got / r - 1:+.1e} |")
    worst = max(abs(r["relative"]) for r in rows)
    md += ["", f"Largest relative difference: {worst:.1e} (ASPECT's iterative solver stops at a relative "
           "residual of 1e-7 and sums its cell errors in single precision)."]
    return rows, md, worst


def averaging_study():
    out = {}
    md = ["## 2. Averaging on the strong inclusion (Q2-Q1, contrast 1e3, centred)", "",
          f"N = {', '.join(map(str, NS))}; errors at N = {NS[-1]} and the rate of each over the four N "
          "(h = 2 / N). max τxy: the paper's normalised maximum, nodal averaging.", "",
          "| viscosity | averaging | u_L2 | rate | p_L2 | rate | max τxy | rate |", "|---|---|---|---|---|---|---|---|"]
    for visc in ("exact", "Direct"):
        for avg in AVERAGING:
            e = [run_model("inclusion", element="Q2-Q1", n=n, viscosity=visc, averaging=avg).summary["errors"]
                 for n in NS]
            u = [x["aspect"]["u_L2"] for x in e]
            p = [x["aspect"]["p_L2"] for x in e]
            m = [x["max_normalised"]["sxy"] for x in e]
            out[f"{visc}/{avg}"] = {"u_L2": u, "p_L2": p, "max_sxy": m,
                                    "rates": {"u_L2": _rate(NS, u), "p_L2": _rate(NS, p), "max_sxy": _rate(NS, m)}}
            r = out[f"{visc}/{avg}"]["rates"]
            md.append(f"| {visc} | {avg} | {u[-1]:.3e} | {r['u_L2']:.2f} | {p[-1]:.3e} | {r['p_L2']:.2f} | "
                      f"{m[-1]:.3f} | {r['max_sxy']:.2f} |")
    return out, md


def main():
    rows, md1, worst = regression()
    study, md2 = averaging_study()
    out = {"machine": machine(), "regression": rows, "worst_relative": worst, "averaging": study}
    md = ["# picfem in ASPECT's terms", "", f"Machine: {out['machine']}.", ""] + md1 + [""] + md2
    write("aspect", out, "\n".join(md) + "\n")


if __name__ == "__main__":
    main()
