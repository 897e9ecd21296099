"""``Fitted + sides`` on the strong inclusion past the paper's N: does the maximum keep converging?

Q1, members 0.1, 0.35, 0.9, N = 75 to 401 (the paper stops at 133), 32 particles per cell: ensemble-mean
normalised max tau_xy (per side), cut cells, the band the closed fit took, and the wall time of a run.
Writes benchmarks/results/fitted_large_n.{json,md}. Run: python benchmarks/fitted_large_n.py
"""

from __future__ import annotations

import logging
import time

import numpy as np

from _util import machine, write

from picfem.models import run_model

NS = (75, 133, 201, 265, 401)
MEMBERS = (0.1, 0.35, 0.9)


class _Band(logging.Handler):
    def __init__(self):
        super().__init__(logging.DEBUG)
        self.folds = 0

    def emit(self, record):
        if "fold a cell (band" in record.getMessage():
            self.folds += 1


def main():
    log = logging.getLogger("picfem.mesh.fit")
    log.setLevel(logging.DEBUG)
    out = {"machine": machine(), "rows": []}
    md = ["# Fitted + sides on the strong inclusion past the paper's N (Q1)", "", f"Machine: {out['machine']}.", "",
          "| N | max tau_xy (ensemble mean) | members | cut cells | narrower bands that folded | seconds per run |",
          "|---|---|---|---|---|---|"]
    for n in NS:
        errs, cuts, secs = [], [], []
        h = _Band()
        log.addHandler(h)
        try:
            for p in MEMBERS:
                t = time.perf_counter()
                s = run_model("inclusion", n=n, param=p, viscosity="Fitted", recovery="sides").summary
                secs.append(time.perf_counter() - t)
                errs.append(s["errors"]["max_normalised"]["sxy"])
                cuts.append(s["fit"]["cut_cells"])
        finally:
            log.removeHandler(h)
        row = {"n": n, "max_sxy": errs, "mean": float(np.mean(errs)), "cut": cuts, "folds": h.folds,
               "seconds": float(np.median(secs))}
        out["rows"].append(row)
        md.append(f"| {n} | {row['mean']:.4f} | {', '.join(f'{e:.3f}' for e in errs)} | {cuts} | {h.folds} | "
                  f"{row['seconds']:.1f} |")
        print(md[-1], flush=True)
    ns = np.array(NS, dtype=float)
    rate = float(np.polyfit(np.log(2.0 / ns), np.log([r["mean"] for r in out["rows"]]), 1)[0])
    out["rate"] = rate
    md += ["", f"Rate of the ensemble-mean maximum over N = {NS[0]}-{NS[-1]}: {rate:.2f}."]
    write("fitted_large_n", out, "\n".join(md) + "\n")


if __name__ == "__main__":
    main()
