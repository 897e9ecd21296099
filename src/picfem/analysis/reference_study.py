"""Studies of the models without exact solutions: runs against a reference (paper 4.2).

By default every run, and the paper's own reference (the aligned shear-zone mesh, the
1600 x 800 fault-network run), is compared with a converged body-fitted reference
(:mod:`picfem.reference`), built once in ``OUT/body-fitted``; a difference is called an
error only where it exceeds that reference's own uncertainty. ``body_fitted=False``
compares with the paper's reference instead. Each run writes its fields the moment it
finishes and is skipped when its files are there, so an interrupted study resumes with
the same command.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path

from .compare import compare_and_plot, load_run

__all__ = ["REFERENCE_STUDIES", "run_reference_study"]

log = logging.getLogger(__name__)

# (label, viscosity, mesh, model options); the first entry is the reference
REFERENCE_STUDIES = {
    "fault-network": {
        "model": "fault-network",
        "runs": [("reference", "exact", (1600, 800), {}),
                 ("Direct", "Direct", (400, 200), {}), ("Node", "Node", (400, 200), {}),
                 ("Element", "Element", (400, 200), {}), ("Gauss-Hm2", "Gauss-Hm2", (400, 200), {}),
                 ("Fitted", "Fitted", (400, 200), {}), ("Cut", "Cut", (400, 200), {}),
                 ("Direct2", "Direct", (800, 400), {})],
        "quick": {(1600, 800): (800, 400), (800, 400): (400, 200), (400, 200): (200, 100)},
    },
    "shear-zone": {
        "model": "shear-zone",
        "runs": [("reference", "Direct", (300, 150), {"reference": True}),
                 ("Direct", "Direct", (300, 150), {}), ("Node", "Node", (300, 150), {}),
                 ("Element", "Element", (300, 150), {}), ("Gauss-Hm2", "Gauss-Hm2", (300, 150), {}),
                 ("Fitted", "Fitted", (300, 150), {}), ("Cut", "Cut", (300, 150), {})],
        "quick": {(300, 150): (150, 75)},
    },
}


def _body_fitted(spec, out: Path, model_options: dict, quick: bool, force: bool):
    """The study's body-fitted reference: built in ``out/body-fitted`` unless its record is there."""
    from ..models.run import build_problem
    from ..reference import build_reference, load_reference

    folder = out / "body-fitted"
    levels = 2 if quick else 3
    problem = build_problem(spec["model"], **model_options)
    record = folder / "reference.json"
    if record.exists():  # the same model and parameters, as many levels: reused
        done = json.loads(record.read_text())
        if len(done.get("levels", [])) == levels and done.get("parameters") == json.loads(
                json.dumps(problem.parameters)):
            log.info("%s: body-fitted reference already built", spec["model"])
            return load_reference(folder)
    log.info("%s: building the body-fitted reference (%d levels)", spec["model"], levels)
    build_reference(problem, folder, levels=levels, force=force)
    return load_reference(folder)


def run_reference_study(name: str, out_dir, *, quick: bool = False, model_options: dict | None = None,
                        tip_radius: float | None = None, figures: bool = True, body_fitted: bool = True,
                        force: bool = False) -> dict:
    """Run every case of the named study (skipping finished ones), then compare them with the reference.

    With ``body_fitted`` (the default) the reference is the body-fitted one, and the paper's
    reference run is compared with it as one more row.

    Returns
    -------
    dict
        ``{"runs": [...comparison summaries...], "files": [...]}``.
    """
    from ..io import write_run
    from ..models import run_model

    spec = REFERENCE_STUDIES[name]
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {}
    for label, visc, shape, opts in spec["runs"]:
        if quick:
            shape = spec["quick"].get(shape, shape)
        stem = f"{label}_{shape[0]}x{shape[1]}"
        folder = out / "reference" if label == "reference" else out
        path = folder / f"{stem}.json"
        paths[label] = path
        if path.exists() and path.with_suffix(".xdmf").exists():
            log.info("%s: %s already done", name, stem)
            continue
        log.info("%s: running %s (%s, %d x %d)", name, label, visc, *shape)
        result = run_model(spec["model"], n=shape, viscosity=visc,
                           model_options={**opts, **(model_options or {})})
        write_run(result, folder, stem=stem, particles=False)
        log.info("%s: %s took %.1f s", name, stem, result.summary["timings"]["total"])
    paper_reference = load_run(paths["reference"])
    if body_fitted:
        reference = _body_fitted(spec, out, model_options or {}, quick, force)
        labels = [label for label, *_ in spec["runs"]]
    else:
        reference = paper_reference
        labels = [label for label, *_ in spec["runs"][1:]]
    rows, files = [], []
    for label in labels:
        test = load_run(paths[label])
        res, figs = compare_and_plot(test, reference, out / "figures", label=label, tip_radius=tip_radius,
                                     figures=figures)
        files += figs
        used = test.summary.get("viscosity_used", test.summary.get("viscosity"))
        shown = label if used == test.summary.get("viscosity") else f"{label} (ran {used})"  # a fallback, named
        rows.append({**res, "label": shown, "n_mixed_cells": test.summary.get("n_mixed_cells"),
                     "seconds": test.summary["timings"]["total"]})
    summary = {"study": name, "quick": quick, "reference": reference.name,
               "reference_n_mixed_cells": reference.summary.get("n_mixed_cells"),
               "reference_seconds": (sum(r["seconds"] for r in reference.summary["levels"]) if body_fitted else
                                     reference.summary["timings"]["total"]),
               "reference_uncertainty": reference.summary.get("uncertainty"), "runs": rows}
    (out / "comparison.json").write_text(json.dumps(summary, indent=2))
    (out / "comparison.md").write_text(_markdown(summary))
    files += [out / "comparison.json", out / "comparison.md"]
    return {**summary, "files": [str(f) for f in files]}


def _markdown(summary) -> str:
    u = summary.get("reference_uncertainty")
    about = (f"Reference: body-fitted, its uncertainty (RMS difference of its two finest levels away from the tips) "
             f"{u['sxy']:.2f} MPa in σxy, {u['sII']:.2f} MPa in σII; built in {summary['reference_seconds']:.1f} s."
             if u else f"Reference: {summary['reference_n_mixed_cells']} mixed cells, "
                       f"{summary['reference_seconds']:.1f} s.")
    lines = [f"# {summary['study']}: difference from the reference ({summary['reference']})", "",
             about + (" Quick sizes." if summary["quick"] else ""), "",
             "| run | mesh | mixed cells | field | RMS | median | 99th pct | max | RMS away from tips | RMS away from "
             f"tips and corners | nodes > {summary['runs'][0]['threshold']:g} MPa | seconds |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in summary["runs"]:
        d = r["difference"]
        for f, lab in (("sxy", "σxy"), ("sII", "σII")):
            cells = []
            for key in ("rms_away_from_tips", "rms_away_from_tips_and_corners"):
                away = d.get(key, {}).get(f)
                within = " (within the reference's uncertainty)" if u and away is not None and away <= u[f] else ""
                cells.append(f"{'' if away is None else f'{away:.2f}'}{within}")
            lines.append(f"| {r['label']} | {r['shape'][0]} x {r['shape'][1]} | {r['n_mixed_cells']} | {lab} | "
                         f"{d['rms'][f]:.2f} | {d['p50'][f]:.2f} | {d['p99'][f]:.2f} | {d['max'][f]:.1f} | "
                         f"{' | '.join(cells)} | {d['n_nodes_above_threshold'][f]} | {r['seconds']:.1f} |")
    lines += ["", "The row 'reference' is the paper's reference run (the aligned mesh, or the 1600 x 800 run), compared "
              "with the body-fitted one." if u else "",
              "Differences in MPa at the test mesh's nodes; tips: nodes within "
              f"{summary['runs'][0]['tip_radius']:.1f} km of a fault tip are left out of the 'away' columns, and "
              "nodes as close to a corner of the box out of the last of them (a corner where the sides' conditions "
              "meet is singular too)."]
    return "\n".join(lines) + "\n"
