"""Time every phase of single runs, and whole `picfem run` processes (medians of 5).

Writes benchmarks/results/core.{json,md}. Run: python benchmarks/bench_core.py
"""

from __future__ import annotations

import shutil
import sys

import numpy as np

from _util import machine, median_process_time, median_time, write

from picfem.mesh import box_mesh
from picfem.models import build_problem, run_model
from picfem.particles import make_swarm
from picfem.recovery import recover
from picfem.stokes import discretise, solve_stokes
from picfem.stokes.assembly import assemble_matrix, viscous_local
from picfem.viscosity import project_viscosity

REPEAT = 5
SCHEMES = ["Direct", "Node", "Element", "Gauss-Hm0.5", "Gauss-Hm1", "Gauss-Hm2", "Gauss-Hm4",
           "Gauss-Am0.5", "Gauss-Am1", "Gauss-Am2", "Gauss-Am4"]


def phases(model, element, n, viscosity="exact", recovery="nodal", param=None):
    runs = [run_model(model, element=element, n=n, viscosity=viscosity, recovery=recovery, param=param).summary
            for _ in range(REPEAT)]
    keys = runs[0]["timings"].keys()
    return {k: float(np.median([r["timings"][k] for r in runs])) for k in keys}, runs[0]


def main():
    run_model("solcx", element="Q1", n=7)  # warm up imports and the solver library
    out = {"machine": machine(), "repeat": REPEAT}
    rows = []
    for model, element, n, visc, rec in [
        ("solcx", "Q1", 133, "exact", "nodal"),
        ("solcx", "Q2", 67, "exact", "nodal"),
        ("simple-shear", "Q1", 133, "Gauss-Hm2", "spr"),
    ]:
        t, s = phases(model, element, n, visc, rec, param=0.35 if model == "solcx" else None)
        key = f"{model} {element} N={n} {visc} {rec}"
        out[key] = {"timings": t, "n_dofs": s["n_dofs"]}
        rows.append((key, s["n_dofs"], t))

    # assembly of a 400 x 200 Q1 system
    mesh = box_mesh(400, 200, bounds=(0, 1110, 0, 484))
    disc = discretise(mesh)
    _ = disc.qp
    eta = np.ones((mesh.n_cells, disc.n_qp))

    def assemble():
        assemble_matrix(disc.velocity_dofs, viscous_local(disc, eta), disc.n_velocity_dofs)

    t_asm, _ = median_time(assemble, REPEAT)
    out["assemble Q1 400x200 viscous matrix"] = t_asm

    # pre-processing and recovery, Q1 N = 133, 32 particles per cell
    pr = build_problem("simple-shear", element="Q1", n=133, param=0.5)
    disc = discretise(pr.mesh)
    _ = disc.qp
    t_swarm, _ = median_time(lambda: make_swarm(pr), REPEAT)
    sw = make_swarm(pr)
    pre = {}
    for name in SCHEMES:
        pre[name], _ = median_time(lambda: project_viscosity(name, disc, pr, sw), REPEAT)
    out["swarm Q1 N=133 (566k particles)"] = t_swarm
    out["pre-processing Q1 N=133"] = pre
    eta = project_viscosity("Gauss-Hm2", disc, pr, sw)
    sol = solve_stokes(disc, eta, pr.bcs)
    rec = {}
    for name in ("nodal", "l2", "spr"):
        rec[name], _ = median_time(lambda: recover(sol, name), REPEAT)
    out["recovery Q1 N=133"] = rec

    exe = shutil.which("picfem") or sys.executable
    procs = {
        "picfem run solcx --element Q1 --n 133 --viscosity exact": ["run", "solcx", "--element", "Q1", "--n", "133",
                                                                   "--viscosity", "exact"],
        "picfem run simple-shear --n 133 --viscosity Gauss-Hm2 --recovery spr": [
            "run", "simple-shear", "--n", "133", "--viscosity", "Gauss-Hm2", "--recovery", "spr"],
    }
    out["processes"] = {k: median_process_time([exe, *v], REPEAT) for k, v in procs.items()}

    md = ["# Core timings", "", f"Machine: {out['machine']}; medians of {REPEAT} runs.", "",
          "| run | unknowns | " + " | ".join(rows[0][2].keys()) + " |",
          "|---|---|" + "---|" * len(rows[0][2]) + ""]
    for key, nd, t in rows:
        md.append(f"| {key} | {nd} | " + " | ".join(f"{v:.3f}" for v in t.values()) + " |")
    md += ["", f"Assembly of the 400 x 200 Q1 viscous matrix: {t_asm:.3f} s (target < 1 s).", "",
           f"Swarm of 566k particles (Q1 N = 133, 32 per cell): {t_swarm:.3f} s.", "",
           "| pre-processing, Q1 N = 133, 32 ppc | seconds (target < 1) |", "|---|---|"]
    md += [f"| {k} | {v:.3f} |" for k, v in pre.items()]
    md += ["", "| recovery, Q1 N = 133 | seconds |", "|---|---|"]
    md += [f"| {k} | {v:.3f} |" for k, v in rec.items()]
    md += ["", "| whole process | seconds |", "|---|---|"]
    md += [f"| `{k}` | {v:.2f} |" for k, v in out["processes"].items()]
    write("core", out, "\n".join(md) + "\n")


if __name__ == "__main__":
    main()
