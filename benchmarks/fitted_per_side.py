"""A first look at per-side errors for Fitted on the inclusions (not yet a picfem error measure).

Each uncut cell of the fitted mesh is of one material; its raw stress ``2 eta edot`` at 4 x 4 Gauss points is
compared with the exact tau_xy of its own material's formula (inside or outside the disc, extended across the
circle), normalised by max |exact tau_xy|. Cut cells are left out and counted. Members 0.1, 0.35, 0.9; N = 15,
33, 75, 133. Writes benchmarks/results/fitted_per_side.{json,md}. Run: python benchmarks/fitted_per_side.py
"""

from __future__ import annotations

import numpy as np

from _util import machine, write

from picfem.fem.mapping import cell_values, gradient
from picfem.fem.quadrature import gauss_legendre
from picfem.models import run_model

NS = (15, 33, 75, 133)
MEMBERS = (0.1, 0.35, 0.9)


def own_side_sxy(ex, xy, inside: bool) -> np.ndarray:
    """The exact tau_xy of one region's formula at any points: zero inside (uniform pure shear), else outside's."""
    if inside:
        return np.zeros(len(xy))
    z = (xy[:, 0] - ex.centre[0]) + 1j * (xy[:, 1] - ex.centre[1])
    return ex._stress_complex(z).imag


def member(model, n, p):
    r = run_model(model, n=n, param=p, viscosity="Fitted", recovery="none")
    sol, mesh, ex = r.solution, r.problem.mesh, r.problem.exact
    eta = sol.eta_qp
    uniform = eta.min(axis=1) == eta.max(axis=1)
    inside = eta[:, 0] == ex.eta_c
    rule = gauss_legendre(4)
    cv = cell_values(mesh.cell_coords, mesh.element, rule.points)
    L = gradient(sol.cell_velocity(), cv.dN)
    sxy = eta[:, :1] * (L[..., 0, 1] + L[..., 1, 0])
    worst = 0.0
    for side in (False, True):
        c = np.nonzero(uniform & (inside == side))[0]
        if len(c):
            e = own_side_sxy(ex, cv.x[c].reshape(-1, 2), side).reshape(len(c), -1)
            worst = max(worst, float(np.abs(sxy[c] - e).max()))
    amax = float(np.abs(ex.fields(cv.x.reshape(-1, 2))[:, 5]).max())
    return worst / amax, int(np.count_nonzero(~uniform))


def main():
    res = {"machine": machine()}
    md = ["# Fitted on the inclusions: the maximum tau_xy error measured per material side (uncut cells)", "",
          f"Machine: {res['machine']}.", "", "| model | N | per-side max (ensemble mean) | cut cells per member |",
          "|---|---|---|---|"]
    for model in ("inclusion", "inclusion-weak"):
        rows = []
        for n in NS:
            m = [member(model, n, p) for p in MEMBERS]
            rows.append({"n": n, "max": float(np.mean([x[0] for x in m])), "cut": [x[1] for x in m]})
            md.append(f"| {model} | {n} | {rows[-1]['max']:.3f} | {rows[-1]['cut']} |")
        rate = float(np.polyfit(np.log(2.0 / np.array(NS)), np.log([r["max"] for r in rows]), 1)[0])
        res[model] = {"rows": rows, "rate": rate}
        md.append(f"| {model} | rate | {rate:.2f} | |")
    write("fitted_per_side", res, "\n".join(md) + "\n")


if __name__ == "__main__":
    main()
