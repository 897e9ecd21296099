"""The paper's single-run figures (Fig. 2 and Fig. 6): maximum tau_xy errors beside the paper's.

Writes benchmarks/results/paper_figures.{json,md} and error maps in
benchmarks/results/figures/. Run: python benchmarks/paper_figures.py
"""

from __future__ import annotations

import numpy as np

from _util import RESULTS, machine, write

from picfem.models import run_model
from picfem.plot.error_map import plot_error_map

FIG2 = [("Direct", None), ("Node", 0.66), ("Element", 0.02), ("Gauss-Hm0.5", None), ("Gauss-Hm1", None),
        ("Gauss-Hm2", None), ("Gauss-Hm4", None), ("Fitted", None)]  # Fitted: beyond the paper
FIG6 = [("Element", "nodal", 0.52), ("Gauss-Hm2", "nodal", 0.41), ("Gauss-Hm2", "spr", 0.27), ("Fitted", "nodal", None)]


def nodal_errors(r):
    tau = r.problem.exact.tau
    e = np.abs(r.stress_nodes[:, 2] - tau) / tau
    return float(e.max()), float(np.quantile(e, 0.999)), float(np.quantile(e, 0.99))


def main():
    out = {"machine": machine(), "fig2": {}, "fig6": {}}
    md = ["# The paper's Fig. 2 and Fig. 6: maximum tau_xy error relative to the exact value", "",
          "Q1, N = 133, 32 particles per cell (space-filling layout), nodal averaging unless stated.", "",
          "## Fig. 2: simple shear, regular mesh, alpha = 0.5", "",
          "| scheme | ours: max | 99.9th pct of nodes | 99th pct | paper |", "|---|---|---|---|---|"]
    figs = RESULTS / "figures"
    for name, paper in FIG2:
        r = run_model("simple-shear", element="Q1", n=133, param=0.5, viscosity=name, recovery="nodal")
        mx, q999, q99 = nodal_errors(r)
        out["fig2"][name] = {"max": mx, "p999": q999, "p99": q99, "paper": paper,
                             "max_normalised_sxy": r.summary["errors"]["max_normalised"]["sxy"]}
        md.append(f"| {name} | {mx:.3f} | {q999:.3f} | {q99:.3f} | {'' if paper is None else paper} |")
        plot_error_map(r, figs / f"fig2_{name}", fields=("sxy",))
    md += ["", "## Fig. 6: simple shear, distorted mesh, beta = 0.8", "",
           "| scheme | recovery | ours: max | 99.9th pct of nodes | 99th pct | paper |", "|---|---|---|---|---|---|"]
    for name, rec, paper in FIG6:
        r = run_model("simple-shear-distorted", element="Q1", n=133, param=0.8, viscosity=name, recovery=rec)
        mx, q999, q99 = nodal_errors(r)
        out["fig6"][f"{name} {rec}"] = {"max": mx, "p999": q999, "p99": q99, "paper": paper}
        md.append(f"| {name} | {rec} | {mx:.3f} | {q999:.3f} | {q99:.3f} | {'' if paper is None else paper} |")
        plot_error_map(r, figs / f"fig6_{name}_{rec}", fields=("sxy",))
    md += ["", "## The layout's share: Fig. 2 (alpha = 0.5) with other particle layouts", "",
           "| scheme | spacefiller (default) | spacefiller-net (one net in every cell) | random, seeds 0 / 1 / 2 | "
           "paper |", "|---|---|---|---|---|"]
    out["layouts"] = {}
    for name, paper in (("Node", 0.66), ("Direct", None)):
        row = {}
        for layout, seed in (("spacefiller", 0), ("spacefiller-net", 0), ("random", 0), ("random", 1), ("random", 2)):
            r = run_model("simple-shear", element="Q1", n=133, param=0.5, viscosity=name, layout=layout, seed=seed)
            row[f"{layout} {seed}"] = r.summary["errors"]["max_normalised"]["sxy"]
        out["layouts"][name] = row
        md.append(f"| {name} | {row['spacefiller 0']:.3f} | {row['spacefiller-net 0']:.3f} | "
                  f"{row['random 0']:.3f} / {row['random 1']:.3f} / {row['random 2']:.3f} | "
                  f"{'' if paper is None else paper} |")
    md += ["", "(maximum over nodes and error-rule points, normalised: the `max_normalised` of `--json`.)"]
    write("paper_figures", out, "\n".join(md) + "\n")


if __name__ == "__main__":
    main()
