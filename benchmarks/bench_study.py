"""Time `picfem study table-a1 --workers 2`: --quick and the full study, medians of 5, each in a fresh store.

Also reports, from the stored per-run timings, the share of run time spent in
the linear solves and the summed numeric-factorisation time, with the ratio of
the wall time to that sum divided by the cores. Writes
benchmarks/results/study.{json,md}.
Run: python benchmarks/bench_study.py [--skip-full] [--repeat K]
"""

from __future__ import annotations

import json
import os
import shutil
import sqlite3
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _util import machine, write


def timed_study(extra):
    out = Path(tempfile.mkdtemp(prefix="picfem-study-"))
    t = time.perf_counter()
    subprocess.run([sys.executable, "-m", "picfem.cli", "study", "table-a1", "--out", str(out), "--workers", "2",
                    *extra], check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    wall = time.perf_counter() - t
    db = sqlite3.connect(out / "picfem.sqlite")
    runs = [json.loads(r[0])["timings"] for r in db.execute("SELECT summary FROM runs")]
    db.close()
    shutil.rmtree(out)
    total = sum(r["total"] for r in runs)
    factorise = sum(r.get("factorise", 0.0) for r in runs)
    cores = os.cpu_count() or 1
    return {"wall": wall, "runs": len(runs), "run_seconds": total,
            "solve_share": sum(r["solve"] for r in runs) / total,
            "factorise_seconds": factorise, "analyse_seconds": sum(r.get("analyse", 0.0) for r in runs),
            "wall_over_factorise_per_core": wall / (factorise / cores) if factorise else None,
            "phase_share": {k: sum(r[k] for r in runs) / total for k in runs[0] if k not in ("total",)}}


def _summary(results):
    walls = [r["wall"] for r in results]
    mid = sorted(results, key=lambda r: r["wall"])[len(results) // 2]
    return {"wall_median": statistics.median(walls), "walls": walls, "runs": mid["runs"], "median_run": mid}


def main():
    repeat = int(sys.argv[sys.argv.index("--repeat") + 1]) if "--repeat" in sys.argv else 5
    out = {"machine": machine(), "repeat": repeat}
    md = ["# Study timings (`--workers 2`)", "", f"Machine: {out['machine']}; medians of {repeat}.", "",
          "| study | runs | wall time (median) | all walls | share of run time in linear solves | "
          "summed numeric factorisations | wall / (factorisations / cores) | target |",
          "|---|---|---|---|---|---|---|---|"]
    studies = [("quick", ["--quick"], "<= 25 s")]
    if "--skip-full" not in sys.argv:
        studies.append(("full", [], "<= 150 s"))
    for name, extra, target in studies:
        res = _summary([timed_study(extra) for _ in range(repeat)])
        out[name] = res
        m = res["median_run"]
        ratio = m["wall_over_factorise_per_core"]
        md.append(f"| table-a1 {' '.join(extra) or '(full)'} | {res['runs']} | {res['wall_median']:.1f} s | "
                  + ", ".join(f"{w:.1f}" for w in res["walls"]) + f" | {m['solve_share']:.0%} | "
                  f"{m['factorise_seconds']:.1f} s (+ {m['analyse_seconds']:.1f} s analysis) | "
                  f"{'-' if ratio is None else f'{ratio:.1f}'} | {target} |")
        print(md[-1], flush=True)
        md_share = ", ".join(f"{k} {v:.0%}" for k, v in m["phase_share"].items())
        out[name]["share_text"] = md_share
    for name, _, _ in studies:
        md += ["", f"Share of the summed run time by phase ({name}, median run): {out[name]['share_text']}."]
    md += ["", "Wall time includes writing runs.csv, rates.csv, Table A1 and the 12 convergence figures. Phases "
           "overlap: `analyse` and `factorise` are parts of `solve`."]
    write("study", out, "\n".join(md) + "\n")

if __name__ == "__main__":
    main()
