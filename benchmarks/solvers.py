"""Compare the sparse direct solvers, and PARDISO's fill-reducing orderings, on Q1/dQ0 penalty (SPD) systems of SolCx.

Orderings: METIS (PARDISO's default), minimum degree, and the mesh lattice's nested dissection
(``picfem.mesh.dissection``, what picfem gives PARDISO): analysis and factorisation seconds and
the factor's entries. Writes benchmarks/results/solvers.{json,md}. Run: python benchmarks/solvers.py
SuperLU is tried only on the smallest system (it ran for minutes on larger ones).
"""

from __future__ import annotations

import statistics
import time

import numpy as np

from _util import machine, write

from picfem.models import build_problem
from picfem.stokes import available_solvers, discretise, factorize
from picfem.stokes import linsolve
from picfem.fem.sparse import assemble_matrix
from picfem.stokes.assembly import divergence_local, pressure_mass_local, viscous_local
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
    free = np.ones(A.shape[0], dtype=bool)
    free[fixed] = False
    return A[free][:, free].tocsr(), disc.velocity_ordering(free)


def orderings(A, lattice_order):
    """PARDISO's analysis and factorisation seconds (medians) and factor entries for each ordering."""
    out = {}
    for name in ("METIS", "minimum degree", "nested dissection (lattice)"):
        rows = []
        for _ in range(REPEAT):
            linsolve.release_analyses()  # every repeat analyses afresh
            saved = linsolve._MINIMUM_DEGREE_BELOW
            linsolve._MINIMUM_DEGREE_BELOW = np.inf if name == "minimum degree" else 0
            try:
                f = factorize(A, "pardiso", one_off=name == "minimum degree",
                              ordering=lattice_order if name.startswith("nested") else None)
            finally:
                linsolve._MINIMUM_DEGREE_BELOW = saved
            rows.append((f.timings["analyse"], f.timings["factorise"], int(f._solver.get_iparm(18))))
            del f
        out[name] = {"analyse": statistics.median(r[0] for r in rows),
                     "factorise": statistics.median(r[1] for r in rows), "factor_entries": rows[0][2]}
        print(A.shape[0], name, out[name], flush=True)
    linsolve.release_analyses()
    return out


def main():
    names = available_solvers()
    out = {"machine": machine(), "repeat": REPEAT, "systems": []}
    for n in SIZES:
        A, lattice_order = penalty_system(n)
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
        if "pardiso" in names:
            row["orderings"] = orderings(A, lattice_order)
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
    md += ["", "`auto` uses the first installed of pardiso, cholmod, superlu: the fastest here.", "",
           f"PARDISO's orderings (one MKL thread below 10^5 unknowns, all above; median of {REPEAT}):", "",
           "| unknowns | ordering | analyse | factorise | factor entries |", "|---|---|---|---|---|"]
    for r in out["systems"]:
        for name, v in r.get("orderings", {}).items():
            md.append(f"| {r['unknowns']} | {name} | {v['analyse']:.3f} s | {v['factorise']:.3f} s | "
                      f"{v['factor_entries'] / 1e6:.2f} M |")
    write("solvers", out, "\n".join(md) + "\n")


if __name__ == "__main__":
    main()
