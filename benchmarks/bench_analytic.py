"""Time the exact solutions at 10^6 points (median of 5).

Writes benchmarks/results/analytic.{json,md}. Run: python benchmarks/bench_analytic.py
"""

from __future__ import annotations

import numpy as np

from _util import machine, median_time, write

from picfem.analytic import SimpleShear, SolCx


def main():
    xy = np.random.default_rng(0).uniform(0, 1, (1_000_000, 2))
    out = {"machine": machine()}
    md = ["# Exact solutions at 10^6 points", "", f"Machine: {out['machine']}; medians of 5.", "",
          "| solution | call | seconds |", "|---|---|---|"]
    for name, sol in (("SolCx", SolCx(x_c=0.43)), ("SimpleShear", SimpleShear(y_i=0.1))):
        for call in ("velocity", "pressure", "strain_rate", "stress", "fields"):
            t, _ = median_time(lambda: getattr(sol, call)(xy), 5)
            out[f"{name}.{call}"] = t
            md.append(f"| {name} | `{call}` | {t:.3f} |")
    write("analytic", out, "\n".join(md) + "\n")


if __name__ == "__main__":
    main()
