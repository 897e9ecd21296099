"""``Fitted`` on the paper's three benchmarks (Q1), as shipped and with a nearly global regression window.

Ensemble-mean normalised maximum tau_xy over members 0.1, 0.35, 0.9 (distorted: 0.3, 0.8), N = 15, 33, 75,
133, and the rate; the window variant sets ``picfem.mesh.fit.WIDTH_POWER = 1``. Writes
benchmarks/results/fitted.{json,md}. Run: python benchmarks/fitted.py
"""

from __future__ import annotations

import numpy as np

from _util import machine, write

import picfem.mesh.fit as fit
from picfem.models import run_model

NS = (15, 33, 75, 133)
CASES = (("simple-shear", (0.1, 0.35, 0.9)), ("simple-shear-distorted", (0.3, 0.8)), ("solcx", (0.1, 0.35, 0.9)))


def measure():
    out = {}
    for model, members in CASES:
        err = [float(np.mean([run_model(model, n=n, param=p, viscosity="Fitted").summary["errors"]["max_normalised"]
                              ["sxy"] for p in members])) for n in NS]
        rate = float(np.polyfit(np.log(1.0 / np.array(NS)), np.log(err), 1)[0])
        out[model] = {"max_sxy": err, "rate": rate}
    return out


def main():
    res = {"machine": machine(), "shipped": {"width_power": fit.WIDTH_POWER, **measure()}}
    shipped = fit.WIDTH_POWER
    fit.WIDTH_POWER = 1.0
    res["window_N"] = {"width_power": 1.0, **measure()}
    fit.WIDTH_POWER = shipped
    md = ["# Fitted: the regression window", "", f"Machine: {res['machine']}.", "",
          f"Ensemble-mean normalised max tau_xy (Q1) at N = {', '.join(map(str, NS))}, and the rate.", "",
          "| window | " + " | ".join(m for m, _ in CASES) + " |", "|---|---|---|---|"]
    for key, label in (("shipped", f"0.5 N^{shipped:g} (shipped)"), ("window_N", "0.5 N")):
        cells = [" ".join(f"{e:.4f}" for e in res[key][m]["max_sxy"]) + f" ({res[key][m]['rate']:.2f})"
                 for m, _ in CASES]
        md.append(f"| {label} | " + " | ".join(cells) + " |")
    write("fitted", res, "\n".join(md) + "\n")


if __name__ == "__main__":
    main()
