"""Compare the sparse direct solvers on Q1/dQ0 penalty (SPD) systems of SolCx.

Writes benchmarks/results/solvers.{json,md}. Run: python benchmarks/solvers.py
SuperLU is tried only on the smallest system (it ran for minutes on larger ones).
"""

from __future__ import annotations

import statistics
import time

import numpy as np

from _util import machine, write

from picfem.models import build_problem
from picfem.stokes import available_solvers, discretise, factorize
from picfem.stokes.assembly import assemble_matrix, divergence_local, pressure_mass_local, viscous_local
from picfem.stokes.bc import constrained_dofs

SIZES = [132, 283, 566]  # about 35k, 160k and 640k velocity unknowns
REPEAT = 3


def penalty_system(n):
    pr = build_problem("solcx", element="Q1", n=n, param=0.35)
    disc = discretise(pr.mesh)
    eta = pr.material_viscosity[pr.material_at(disc.qp.x.reshape(-1, 2))].reshape(pr.mesh.n_cells, -1)
    B = divergence_local(disc)
    Minv = np.linalg.inv(pressure_mass_local(disc))
    lam = 1e3 * eta.max(axis=1)
    loc = viscous_local(disc, eta) + lam[:, None, None] * (B.transpose(0, 2, 1) @ Minv @ B)
    A = assemble_matrix(disc.velocity_dofs, loc, disc.n_velocity_dofs)
    fixed, _ = constrained_dofs(pr.mesh, pr.bcs)
    free = np.setdiff1d(np.arange(A.shape[0]), fixed)
    return A[free][:, free].tocsr()


def main():
    names = available_solvers()
    out = {"machine": machine(), "repeat": REPEAT, "systems": []}
    for n in SIZES:
        A = penalty_system(n)
        b = np.random.default_rng(0).normal(size=A.shape[0])
        row = {"n": n, "unknowns": A.shape[0], "nnz": A.nnz}
        for name in names:
            if name == "superlu" and n != SIZES[0]:
                row[name] = None
                continue
            times = []
            for _ in range(REPEAT):
                t = time.perf_counter()
                f = factorize(A, name)
                x = f.solve(b)
                times.append(time.perf_counter() - t)
                del f
            resid = float(np.linalg.norm(A @ x - b) / np.linalg.norm(b))
            row[name] = {"seconds": statistics.median(times), "residual": resid}
            print(n, name, row[name], flush=True)
        out["systems"].append(row)
    md = ["# Sparse direct solvers on Q1/dQ0 penalty systems (SolCx, viscosity jump 1e3)", "",
          f"Machine: {out['machine']}. Factorise + one solve, median of {REPEAT}.", "",
          "| unknowns | nonzeros | " + " | ".join(names) + " |", "|---|---|" + "---|" * len(names)]
    for r in out["systems"]:
        cells = []
        for name in names:
            v = r.get(name)
            cells.append("not tried" if v is None else f"{v['seconds']:.2f} s")
        md.append(f"| {r['unknowns']} | {r['nnz']} | " + " | ".join(cells) + " |")
    md += ["", "`auto` uses the first installed of pardiso, cholmod, superlu: the fastest here."]
    write("solvers", out, "\n".join(md) + "\n")


if __name__ == "__main__":
    main()
