"""The Rayleigh-Taylor benchmark of van Keken et al. (1997) with `picfem evolve`.

For each scheme, element and resolution: the whole process's wall time, the first vrms peak and its time
against the published 0.00309 at t = 209, the initial growth rate (the slope of log vrms over t <= 60)
against linear theory's 0.01094, the share of the step time spent on the particles, and each material's
area drift at the end and its largest over the run (the end's is one snapshot of a quantity that wanders
as the layers overturn). Then Direct and Cut at twice the finest Q1 resolution, to t = 400 (the first
peak and the growth rate). Writes benchmarks/results/evolve.{json,md}.
Run: python benchmarks/bench_evolve.py [--quick] [--schemes A,B]
(--quick: the 64-cell Q1 Direct run only, five times, medians; --schemes: re-run only those schemes' cases and
keep the others' recorded rows from benchmarks/results/evolve.json; each finished case is kept in
benchmarks/results/evolve.progress.json until the end, and a run interrupted at the same commit resumes)
"""

from __future__ import annotations

import csv
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from _util import machine, write

PEAK, PEAK_T, GROWTH = 0.00309, 209.0, 0.01094
SCHEMES = ("Direct", "Element", "Gauss-Hm2", "Fitted", "Cut")  # beyond the paper: Fitted (the mesh follows the
# interface), Cut (the cut finite element method)
CASES = [(v, "Q1", n, 1.0) for v in SCHEMES for n in (32, 64)] + \
        [(v, "Q2", n, 1.0) for v in SCHEMES for n in (16, 32)] + \
        [(v, "Q1", 64, 10.0) for v in SCHEMES]  # a viscosity contrast: the schemes differ
# the first peak at twice the finest resolution, to t = 400 (past the peak; the drift is the table's)
FINER = [(v, "Q1", 128, 1.0) for v in ("Direct", "Cut")]
FINER_T_END = 400.0


def run(viscosity, element, n, ratio, t_end=2000.0):
    out = Path(tempfile.mkdtemp(prefix="picfem-rt-"))
    t = time.perf_counter()
    p = subprocess.run([sys.executable, "-m", "picfem.cli", "evolve", "rayleigh-taylor", "--element", element,
                        "--n", str(n), "--viscosity", viscosity, "--t-end", f"{t_end:g}", "--every", "100000",
                        "--checkpoint-every", "100000", "--viscosity-ratio", str(ratio), "--out", str(out), "--json"],
                       capture_output=True, text=True, check=True)
    wall = time.perf_counter() - t
    s = json.loads(p.stdout)
    rows = list(csv.DictReader(open(out / "history.csv")))
    tt = np.array([float(r["time"]) for r in rows])
    v = np.array([float(r["vrms"]) for r in rows])
    early = tt <= 60
    growth = float(np.polyfit(tt[early], np.log(v[early]), 1)[0]) if early.sum() >= 2 else None
    # the light material's area relative to its first, at every step: the end's value is one snapshot of a
    # quantity that wanders as the layers overturn; the largest excursion over the run says more
    light = np.array([float(r["area_0"]) for r in rows])
    excursion = float(np.abs(light / light[0] - 1.0).max())
    return {"wall": wall, "steps": s["steps"], "peak": s["first_vrms_peak"], "peak_time": s["first_vrms_peak_time"],
            "growth": growth, "particle_share": s["particle_share_of_step_time"], "area_drift": s["area_drift"],
            "area_excursion": excursion,
            "added": s["particles_added"], "removed": s["particles_removed"]}


def _excursion(r):
    return "-" if r.get("area_excursion") is None else f"{r['area_excursion']:.2e}"


def row(key, r):
    v, el, n, _, ratio = key.split()[:5]
    n, ratio = int(n), float(ratio)
    d = r["area_drift"]
    iso = ratio == 1  # the published figures are for the isoviscous case

    def vs(x, ref):
        return f" ({100 * (x / ref - 1):+.1f} %)" if iso else ""
    g = "-" if r["growth"] is None else f"{r['growth']:.5f}{vs(r['growth'], GROWTH)}"
    return (f"| {v} | {el} | {n} x {round(n / 0.9142)} | {ratio:g} | {r['steps']} | {r['peak']:.5f}"
            f"{vs(r['peak'], PEAK)} | {r['peak_time']:.1f}{vs(r['peak_time'], PEAK_T)} "
            f"| {g} | {d.get('area_0', 0):+.2e}, {d.get('area_1', 0):+.2e} | {_excursion(r)} "
            f"| {r['particle_share']:.0%} "
            f"| {r['wall']:.1f} s |")


def finer_row(key, r):
    v, el, n = key.split()[:3]
    n = int(n)

    def vs(x, ref):
        return f"{x:.5g} ({100 * (x / ref - 1):+.1f} %)"
    return (f"| {v} | {el} | {n} x {round(n / 0.9142)} | {r['steps']} | {vs(r['peak'], PEAK)} "
            f"| {vs(r['peak_time'], PEAK_T)} | {vs(r['growth'], GROWTH)} | {r['wall']:.1f} s |")


def main():
    quick = "--quick" in sys.argv
    only = None
    if "--schemes" in sys.argv:
        only = set(sys.argv[sys.argv.index("--schemes") + 1].split(","))
    cases = [("Direct", "Q1", 64, 1.0)] if quick else CASES
    out = {"machine": machine(), "cases": {}}
    recorded = {}
    if only is not None:
        recorded = json.loads((Path(__file__).parent / "results" / "evolve.json").read_text())["cases"]
    md = ["# Rayleigh-Taylor (van Keken et al. 1997), `picfem evolve rayleigh-taylor --t-end 2000`", "",
          f"Machine: {out['machine']}." + (f" Re-run here: {', '.join(sorted(only))}; the other rows as recorded "
                                           "before." if only else ""), "",
          "(The peak, time and growth rate published are for the isoviscous case, viscosity ratio 1.)", "",
          "| scheme | element | cells | viscosity ratio | steps | first vrms peak (vs 0.00309) | at t (vs 209) | growth rate (vs 0.01094) "
          "| area drift at the end (light, dense) | largest drift over the run (light) | particle share of step time "
          "| wall |", "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    # each finished case is kept at once: an interrupted run resumes from it (at the same commit)
    progress_file = Path(__file__).parent / "results" / f"{'evolve_quick' if quick else 'evolve'}.progress.json"
    commit = _commit()
    progress = {}
    if progress_file.exists():
        saved = json.loads(progress_file.read_text())
        progress = saved["cases"] if commit is not None and saved.get("commit") == commit else {}
    finer = [] if quick else [c + (FINER_T_END,) for c in FINER]
    for v, el, n, ratio, *t_end in cases + finer:
        key = f"{v} {el} {n} ratio {ratio:g}" + (f" to {t_end[0]:g}" if t_end else "")
        if only is not None and v not in only and key in recorded:
            r = recorded[key]
        elif key in progress:
            r = progress[key]
        elif quick:
            runs = [run(v, el, n, ratio) for _ in range(5)]
            r = dict(runs[0])
            for k in ("wall", "particle_share"):
                r[k] = float(np.median([x[k] for x in runs]))
                r[k + "_all"] = [x[k] for x in runs]
        else:
            r = run(v, el, n, ratio, *t_end)
        out["cases"][key] = r
        progress[key] = r
        progress_file.parent.mkdir(parents=True, exist_ok=True)
        progress_file.write_text(json.dumps({"commit": commit, "cases": progress}))
        if t_end and (v, el, n, ratio) == FINER[0]:
            md += ["", f"The first peak at twice the resolution (isoviscous, to t = {FINER_T_END:g}):", "",
                   "| scheme | element | cells | steps | first vrms peak (vs 0.00309) | at t (vs 209) "
                   "| growth rate (vs 0.01094) | wall |", "|---|---|---|---|---|---|---|---|"]
        md.append(finer_row(key, r) if t_end else row(key, r))
        print(md[-1], flush=True)
    write("evolve_quick" if quick else "evolve", out, "\n".join(md) + "\n")
    progress_file.unlink(missing_ok=True)


def _commit() -> str | None:
    """The source's git commit (a resumed run must be of the same code), ``None`` outside a repository."""
    try:
        return subprocess.run(["git", "rev-parse", "HEAD"], cwd=Path(__file__).parent, capture_output=True,
                              text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return None


if __name__ == "__main__":
    main()
