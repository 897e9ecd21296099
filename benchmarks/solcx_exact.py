"""SolCx with the exact viscosity sampled at the quadrature points: errors and rates.

The jump at x_c = 0.5 + (gamma - 0.5) dx lies inside the middle column of cells
(gamma = 0.35), or on a cell edge (x_c = 0.5, even N) for comparison.
Writes benchmarks/results/solcx_exact.{json,md}. Run: python benchmarks/solcx_exact.py
"""

from __future__ import annotations

from _util import machine, write

from picfem.measures.rates import convergence_rate
from picfem.models import run_model

FIELDS = ("vx", "vy", "p", "sxx", "syy", "sxy")
CASES = {
    "jump inside cells, gamma = 0.35": {"Q1": (15, 33, 75, 133), "Q2": (7, 17, 37, 67)},
    "jump on a cell edge, x_c = 0.5": {"Q1": (16, 32, 64, 128), "Q2": (8, 16, 32, 64)},
}


def main():
    out = {"machine": machine()}
    md = ["# SolCx with exact viscosity at the quadrature points", "",
          "Relative RMS errors (eq. 22), nodal averaging of the stress; rate = slope of log error against log h.", ""]
    for title, sizes in CASES.items():
        md += [f"## {title}", "", "| element | N | " + " | ".join(FIELDS) + " | div residual |",
               "|---|---|" + "---|" * (len(FIELDS) + 1)]
        out[title] = {}
        for element, ns in sizes.items():
            errs = []
            for n in ns:
                kw = {"param": 0.35} if "gamma" in title else {"interface": 0.5}
                s = run_model("solcx", element=element, n=n, **kw).summary
                errs.append(s["errors"]["rms"])
                md.append(f"| {element} | {n} | " + " | ".join(f"{s['errors']['rms'][f]:.3e}" for f in FIELDS)
                          + f" | {s['div_residual']:.1e} |")
            rates = {f: convergence_rate([1 / n for n in ns], [e[f] for e in errs]) for f in FIELDS}
            md.append(f"| {element} | rate | " + " | ".join(f"{rates[f]:.2f}" for f in FIELDS) + " | |")
            out[title][element] = {"n": list(ns), "rms": errs, "rates": rates}
        md.append("")
    write("solcx_exact", out, "\n".join(md) + "\n")


if __name__ == "__main__":
    main()
