"""Time every phase of single runs, and whole `picfem run` processes (medians of 5).

Writes benchmarks/results/core.{json,md}. Run: python benchmarks/bench_core.py
"""

from __future__ import annotations

import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from _util import machine, median_process_time, median_time, write

import picfem
from picfem.mesh import box_mesh
from picfem.models import build_problem, run_model
from picfem.particles import make_swarm
from picfem.recovery import recover
from picfem.stokes import discretise, solve_stokes
from picfem.measures.errors import ErrorEvaluator, compute_errors
from picfem.particles.layouts import layout_points
from picfem.fem.sparse import assemble_matrix
from picfem.stokes.assembly import viscous_local
from picfem.viscosity import project_viscosity

REPEAT = 5
PROCESS_REPEAT = 9  # whole processes vary most on a shared machine
SCHEMES = ["Direct", "Node", "Element", "Gauss-Hm0.5", "Gauss-Hm1", "Gauss-Hm2", "Gauss-Hm4",
           "Gauss-Am0.5", "Gauss-Am1", "Gauss-Am2", "Gauss-Am4"]


def phases(model, element, n, viscosity="exact", recovery="nodal", param=None):
    runs = [run_model(model, element=element, n=n, viscosity=viscosity, recovery=recovery, param=param).summary
            for _ in range(REPEAT)]
    keys = runs[0]["timings"].keys()
    return {k: float(np.median([r["timings"][k] for r in runs])) for k in keys}, runs[0]


def import_times() -> dict:
    """Seconds of the top-level imports of `picfem run` (Direct, Q1 N = 33), from python -X importtime."""
    p = subprocess.run([sys.executable, "-X", "importtime", "-m", "picfem.cli", "run", "solcx", "--n", "33",
                        "--viscosity", "Direct", "--json"], capture_output=True, text=True, check=True)
    out = {}
    for line in p.stderr.splitlines():
        if not line.startswith("import time:") or "|" not in line:
            continue
        _, cum, name = line.split("|")
        if not cum.strip().isdigit() or not name.startswith(" ") or name[1] == " ":
            continue  # the header, and all but the top level
        out[name.strip()] = int(cum) / 1e6
    return dict(sorted(out.items(), key=lambda kv: -kv[1])[:8])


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

    # particles, pre-processing, recovery and errors, Q1 N = 133, 32 particles per cell
    pr = build_problem("simple-shear", element="Q1", n=133, param=0.5)
    disc = discretise(pr.mesh)
    _ = disc.qp
    t_swarm, _ = median_time(lambda: make_swarm(pr), REPEAT)
    t_layout, _ = median_time(lambda: layout_points("spacefiller", 32, pr.mesh.n_cells), REPEAT)
    sw = make_swarm(pr)
    # on a fresh swarm (what a single run pays: Direct's nearest particles, the KD-tree of the Gauss means)
    # and again on the same swarm (a study's later schemes, which share those, kept on the swarm)
    pre, pre_again = {}, {}
    for name in SCHEMES:
        fresh = []
        for _ in range(REPEAT):
            s_fresh = make_swarm(pr)
            t = time.perf_counter()
            project_viscosity(name, disc, pr, s_fresh)
            fresh.append(time.perf_counter() - t)
        pre[name] = statistics.median(fresh)
        project_viscosity(name, disc, pr, sw)
        pre_again[name], _ = median_time(lambda: project_viscosity(name, disc, pr, sw), REPEAT)
    out["swarm Q1 N=133 (566k particles)"] = t_swarm
    out["spacefiller layout Q1 N=133 (566k particles)"] = t_layout
    out["pre-processing Q1 N=133"] = pre
    out["pre-processing Q1 N=133, on a swarm used before"] = pre_again
    eta = project_viscosity("Gauss-Hm2", disc, pr, sw)
    sol = solve_stokes(disc, eta, pr.bcs)
    rec = {}
    for name in ("nodal", "l2", "spr"):
        rec[name], _ = median_time(lambda: recover(sol, name), REPEAT)
    out["recovery Q1 N=133"] = rec
    stress = recover(sol, "nodal")
    t_err_build, _ = median_time(lambda: ErrorEvaluator(pr.mesh, pr.exact), REPEAT)
    ev = ErrorEvaluator(pr.mesh, pr.exact)
    t_err, _ = median_time(lambda: ev(sol, stress), REPEAT)
    t_err_all, _ = median_time(lambda: compute_errors(sol, pr.exact, stress), REPEAT)
    out["errors Q1 N=133"] = {"rule and exact fields": t_err_build, "evaluation": t_err, "both": t_err_all}

    exe = shutil.which("picfem") or sys.executable
    entry = str(Path(sys.executable).parent / "picfem")
    exe = entry if Path(entry).exists() else exe
    direct = ["run", "solcx", "--element", "Q1", "--n", "133", "--interface", "0.50263", "--viscosity", "Direct",
              "--recovery", "nodal", "--ppc", "32", "--json"]
    procs = {
        "picfem --help": ["--help"],
        "picfem schemes": ["schemes"],
        "picfem " + " ".join(direct): direct,
        "picfem run solcx --element Q1 --n 133 --viscosity exact": ["run", "solcx", "--element", "Q1", "--n", "133",
                                                                   "--viscosity", "exact"],
        "picfem run simple-shear --n 133 --viscosity Gauss-Hm2 --recovery spr": [
            "run", "simple-shear", "--n", "133", "--viscosity", "Gauss-Hm2", "--recovery", "spr"],
    }
    # the floor under every `picfem run`: the interpreter, and NumPy with SciPy's sparse matrices (which
    # import numpy.f2py and numpy.testing through SciPy's array-API layer)
    floor = {"python -c pass": [sys.executable, "-c", "pass"],
             "python -c 'import numpy, scipy.sparse'": [sys.executable, "-c", "import numpy, scipy.sparse"]}
    # picfem byte-compiled, as pip leaves an installed package (and as an editable one is after its first
    # run wherever Python may write bytecode); this machine sets PYTHONDONTWRITEBYTECODE=1, so it is done here
    pkg = Path(picfem.__file__).parent
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    subprocess.run([sys.executable, "-m", "compileall", "-q", str(pkg)], check=True, env=env,
                   stdout=subprocess.DEVNULL)
    # and without picfem's bytecode: a copy of the source with none, first on the path, none written.
    # Every command once per round, the rounds repeated: the machine's mood shifts within minutes, and
    # the rows of one table should see the same moods
    with tempfile.TemporaryDirectory() as tmp:
        shutil.copytree(pkg, Path(tmp) / "picfem", ignore=shutil.ignore_patterns("__pycache__"))
        env_src = dict(os.environ, PYTHONDONTWRITEBYTECODE="1", PYTHONPATH=tmp)
        code = "import sys; from picfem.cli import main; sys.exit(main())"
        jobs = {("processes", k): ([exe, *v], None) for k, v in procs.items()}
        jobs.update({("floor", k): (v, None) for k, v in floor.items()})
        jobs.update({("processes_without_bytecode", k): ([sys.executable, "-c", code, *v], env_src)
                     for k, v in procs.items() if k.startswith("picfem run solcx")})
        times = {key: [] for key in jobs}
        for _ in range(PROCESS_REPEAT):
            for key, (argv, job_env) in jobs.items():
                times[key].append(median_process_time(argv, 1, env=job_env))
    for (group, k), ts in times.items():
        out.setdefault(group, {})[k] = statistics.median(ts)
    out["process_times_all"] = {f"{group}: {k}": ts for (group, k), ts in times.items()}
    out["entry point"] = exe
    out["imports"] = import_times()

    md = ["# Core timings", "", f"Machine: {out['machine']}; medians of {REPEAT} runs.", "",
          "| run | unknowns | " + " | ".join(rows[0][2].keys()) + " |",
          "|---|---|" + "---|" * len(rows[0][2]) + ""]
    for key, nd, t in rows:
        md.append(f"| {key} | {nd} | " + " | ".join(f"{v:.3f}" for v in t.values()) + " |")
    md += ["", f"Assembly of the 400 x 200 Q1 viscous matrix: {t_asm:.3f} s (target < 1 s).", "",
           f"Swarm of 566k particles (Q1 N = 133, 32 per cell): {t_swarm:.3f} s, of which the spacefiller layout "
           f"{t_layout:.3f} s (target <= 0.1 s).", "",
           f"Errors, Q1 N = 133: the rule with the exact fields at its points {t_err_build:.3f} s (built once per "
           f"model instance in a study), each evaluation {t_err:.3f} s, both {t_err_all:.3f} s.", "",
           "| pre-processing, Q1 N = 133, 32 ppc | seconds on a fresh swarm (target < 1) | on a swarm used before |",
           "|---|---|---|"]
    md += [f"| {k} | {v:.3f} | {pre_again[k]:.3f} |" for k, v in pre.items()]
    md += ["", "| recovery, Q1 N = 133 | seconds |", "|---|---|"]
    md += [f"| {k} | {v:.3f} |" for k, v in rec.items()]
    md += ["", f"| whole process (`{exe}`), median of {PROCESS_REPEAT} rounds of every command | seconds |",
           "|---|---|"]
    md += [f"| `{k}` | {v:.2f} |" for k, v in out["processes"].items()]
    md += [f"| `{k}` (the floor) | {v:.2f} |" for k, v in out["floor"].items()]
    md += ["", "picfem byte-compiled above, as `pip install` leaves a package (and an editable install is after its "
           "first run wherever Python may write bytecode). Without picfem's bytecode (a copy of the source on "
           "`PYTHONPATH`, `PYTHONDONTWRITEBYTECODE=1`, as this machine sets it for an editable install), median of "
           f"{PROCESS_REPEAT}:", "", "| whole process, no bytecode for picfem | seconds |", "|---|---|"]
    md += [f"| `{k}` | {v:.2f} |" for k, v in out["processes_without_bytecode"].items()]
    md += ["", "Imports (`python -X importtime`, whole-process seconds of the top-level modules):", ""]
    md += [f"- `{k}`: {v:.3f} s" for k, v in out["imports"].items()]
    write("core", out, "\n".join(md) + "\n")


if __name__ == "__main__":
    main()
