"""What Cut's boundary rule gives, and what the same rule gives the paper's schemes.

Cut's recovered stress takes sigma_xy = 0 on the sides whose tangential velocity is free (their natural
condition, which the discrete stress only tends to). This script measures that rule on its own, on every
scheme it can apply to:

1. SolCx (free slip on every side), one member the constants were not chosen on (gamma 0.33), Q1 and Q2 at
   three N: the max tau_xy error a cell away and the standard RMS tau_xy of Cut without and with the rule,
   and of Element and Gauss-Hm2 (nodal averaging) without and with it (their recovered sigma_xy set to zero
   at the same nodes).
2. The shear zone and the fault network against their body-fitted references (the reference studies):
   RMS sigma_xy / sigma_II away from the tips, and away from the tips and the box's corners, likewise; and
   Cut on the models' exact shapes (``exact_shapes=1``): what is left without the reconstruction's error.

Writes benchmarks/results/shear_free_sides.{json,md}. Run: python benchmarks/shear_free_sides.py [STUDY_DIR]
(STUDY_DIR: a folder holding shear-zone/ and fault-network/ reference studies to reuse, as
``picfem study shear-zone --out STUDY_DIR/shear-zone`` leaves them; by default they are made in a temporary
folder, a few minutes).
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import numpy as np

from _util import machine, write

SOLCX_N = {"Q1": (33, 75, 133), "Q2": (17, 37, 67)}
SOLCX_MEMBER = 0.33
SCHEMES = ("Element", "Gauss-Hm2")
FIELD_STUDIES = {"shear-zone": (300, 150), "fault-network": (400, 200)}


def _free_nodes(problem):
    """The mesh's velocity nodes whose sigma_xy the rule sets to zero (the Cut solve's own selection)."""
    from picfem.stokes.bc import shear_free_nodes

    return shear_free_nodes(problem.mesh, problem.bcs)


def _with_rule(stress, nodes):
    """A nodal-averaged stress (one value per velocity node) with sigma_xy = 0 at ``nodes``."""
    from picfem.recovery.field import StressField

    v = np.array(stress.values, dtype=float)
    v[nodes, 2] = 0.0
    return StressField(v, stress.mesh)


def solcx():
    from picfem.measures.errors import ErrorEvaluator
    from picfem.models import run_model

    rows = []
    for element, ns in SOLCX_N.items():
        res = {k: [] for k in ("Cut", "Cut without", *SCHEMES, *(f"{m} with" for m in SCHEMES))}
        for n in ns:
            kw = dict(element=element, n=n, param=SOLCX_MEMBER, recovery="nodal")
            for label, opts in (("Cut", {}), ("Cut without", {"shear_free": 0})):
                e = run_model("solcx", viscosity="Cut", scheme_options=opts, **kw).summary["errors"]
                res[label].append(_measures(e))
            for m in SCHEMES:
                r = run_model("solcx", viscosity=m, **kw)
                res[m].append(_measures(r.summary["errors"]))
                ev = ErrorEvaluator(r.problem.mesh, r.problem.exact)
                again = ev(r.solution, r.stress)
                assert np.isclose(_measures(again)["band"], res[m][-1]["band"], rtol=1e-9), "not run_model's rule"
                res[f"{m} with"].append(_measures(ev(r.solution, _with_rule(r.stress, _free_nodes(r.problem)))))
        rows.append({"element": element, "n": list(ns), "runs": res})
    return rows


def _measures(e):
    return {"band": e["band_1h"]["max_normalised"]["sxy"], "rms_sxy": e["rms"]["sxy"]}


def fields(study_dir: Path):
    from picfem.analysis.compare import compare, load_run
    from picfem.analysis.reference_study import run_reference_study
    from picfem.io import write_run
    from picfem.models import build_problem, run_model
    from picfem.reference import load_reference

    rows = []
    for name, shape in FIELD_STUDIES.items():
        out = study_dir / name
        run_reference_study(name, out, figures=False)
        reference = load_reference(out / "body-fitted")
        free = _free_nodes(build_problem(name, n=shape))
        for variant, options in (("Cut-without", {"shear_free": 0}), ("Cut-exact", {"exact_shapes": 1})):
            stem = f"{variant}_{shape[0]}x{shape[1]}"
            if not (out / f"{stem}.json").exists():
                result = run_model(name, n=shape, viscosity="Cut", scheme_options=options)
                write_run(result, out, stem=stem, particles=False)
        res = {}
        for label, stem_, rule in (("Cut", "Cut", False), ("Cut without", "Cut-without", False),
                                   ("Cut, exact shapes", "Cut-exact", False),
                                   *((m, m, False) for m in SCHEMES), *((f"{m} with", m, True) for m in SCHEMES)):
            run = load_run(out / f"{stem_}_{shape[0]}x{shape[1]}.json")
            if rule:
                run.stress = run.stress.copy()
                run.stress[free, 2] = 0.0  # the stored nodal stress is per mesh node, as the model's mesh numbers them
            d = compare(run, reference)["difference"]
            res[label] = {k: [d[k]["sxy"], d[k]["sII"]]
                          for k in ("rms_away_from_tips", "rms_away_from_tips_and_corners")}
        rows.append({"study": name, "shape": list(shape), "runs": res})
    return rows


def main():
    study_dir = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(tempfile.mkdtemp(prefix="picfem-shear-free-"))
    out = {"machine": machine(), "solcx": solcx(), "fields": fields(study_dir)}
    g = lambda x: f"{x:.2g}"  # noqa: E731
    md = ["# Cut's boundary rule, and the same rule on the paper's schemes", "",
          "The rule: the recovered sigma_xy is zero on the sides whose tangential velocity is free (their natural "
          "condition). Cut applies it by default (`--scheme-option shear_free=0`: not); for Element and Gauss-Hm2 "
          "it is applied here, to their nodal averaging, at the same nodes.", "",
          f"SolCx, gamma {SOLCX_MEMBER} (a member the constants were not chosen on): the max τxy error a cell away "
          "(over the largest exact |τxy|), then the standard RMS τxy, at each N.", "",
          "| element | N | Cut | Cut without the rule | " + " | ".join(f"{m} | {m} with the rule" for m in SCHEMES)
          + " |", "|---|---|---|---|" + "---|---|" * len(SCHEMES)]
    for r in out["solcx"]:
        for i, n in enumerate(r["n"]):
            cells = [f"{g(r['runs'][k][i]['band'])} / {g(r['runs'][k][i]['rms_sxy'])}"
                     for k in ("Cut", "Cut without", *(x for m in SCHEMES for x in (m, f"{m} with")))]
            md.append(f"| {r['element']} | {n} | " + " | ".join(cells) + " |")
    md += ["", "Against the body-fitted references: RMS σxy / σII difference (MPa) away from the tips, then away "
           "from the tips and the box's corners. *Cut, exact shapes*: cut along the model's own shapes "
           "(`--scheme-option exact_shapes=1`), not the particles' reconstruction.", "",
           "| study | mesh | run | away from the tips | and from the corners |", "|---|---|---|---|---|"]
    for r in out["fields"]:
        for label, v in r["runs"].items():
            a, c = v["rms_away_from_tips"], v["rms_away_from_tips_and_corners"]
            md.append(f"| {r['study']} | {r['shape'][0]} x {r['shape'][1]} | {label} | {a[0]:.2f} / {a[1]:.2f} "
                      f"| {c[0]:.2f} / {c[1]:.2f} |")
    write("shear_free_sides", out, "\n".join(md) + "\n")
    print("\n".join(md))


if __name__ == "__main__":
    main()
