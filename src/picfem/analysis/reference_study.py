"""Studies of the models without exact solutions: runs against a reference (paper 4.2).

Each run writes its fields the moment it finishes and is skipped when its
files are there, so an interrupted study resumes with the same command.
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
                 ("Fitted", "Fitted", (400, 200), {}), ("Direct2", "Direct", (800, 400), {})],
        "quick": {(1600, 800): (800, 400), (800, 400): (400, 200), (400, 200): (200, 100)},
    },
    "shear-zone": {
        "model": "shear-zone",
        "runs": [("reference", "Direct", (300, 150), {"reference": True}),
                 ("Direct", "Direct", (300, 150), {}), ("Node", "Node", (300, 150), {}),
                 ("Element", "Element", (300, 150), {}), ("Gauss-Hm2", "Gauss-Hm2", (300, 150), {}),
                 ("Fitted", "Fitted", (300, 150), {})],
        "quick": {(300, 150): (150, 75)},
    },
}


def run_reference_study(name: str, out_dir, *, quick: bool = False, model_options: dict | None = None,
                        tip_radius: float | None = None, figures: bool = True) -> dict:
    """Run every case of the named study (skipping finished ones), then compare them with the reference.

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
    reference = load_run(paths["reference"])
    rows, files = [], []
    for label, *_ in spec["runs"][1:]:
        test = load_run(paths[label])
        res, figs = compare_and_plot(test, reference, out / "figures", label=label, tip_radius=tip_radius,
                                     figures=figures)
        files += figs
        rows.append({**res, "label": label, "n_mixed_cells": test.summary.get("n_mixed_cells"),
                     "seconds": test.summary["timings"]["total"]})
    summary = {"study": name, "quick": quick, "reference": reference.name,
               "reference_n_mixed_cells": reference.summary.get("n_mixed_cells"),
               "reference_seconds": reference.summary["timings"]["total"], "runs": rows}
    (out / "comparison.json").write_text(json.dumps(summary, indent=2))
    (out / "comparison.md").write_text(_markdown(summary))
    files += [out / "comparison.json", out / "comparison.md"]
    return {**summary, "files": [str(f) for f in files]}


def _markdown(summary) -> str:
    lines = [f"# {summary['study']}: difference from the reference ({summary['reference']})", "",
             f"Reference: {summary['reference_n_mixed_cells']} mixed cells, "
             f"{summary['reference_seconds']:.1f} s." + (" Quick sizes." if summary["quick"] else ""), "",
             "| run | mesh | mixed cells | field | RMS | median | 99th pct | max | RMS away from tips | nodes > "
             f"{summary['runs'][0]['threshold']:g} MPa | seconds |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in summary["runs"]:
        d = r["difference"]
        for f, lab in (("sxy", "σxy"), ("sII", "σII")):
            away = d["rms_away_from_tips"][f]
            lines.append(f"| {r['label']} | {r['shape'][0]} x {r['shape'][1]} | {r['n_mixed_cells']} | {lab} | "
                         f"{d['rms'][f]:.2f} | {d['p50'][f]:.2f} | {d['p99'][f]:.2f} | {d['max'][f]:.1f} | "
                         f"{'' if away is None else f'{away:.2f}'} | {d['n_nodes_above_threshold'][f]} | "
                         f"{r['seconds']:.1f} |")
    lines += ["", "Differences in MPa at the test mesh's nodes; tips: nodes within "
              f"{summary['runs'][0]['tip_radius']:.1f} km of a fault tip are left out of the 'away' column."]
    return "\n".join(lines) + "\n"
