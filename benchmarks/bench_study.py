"""Time `picfem study table-a1`: --quick (median of 3) and the full study (once), each in a fresh store.

Also reports the share of run time spent in the linear solves (from the
stored per-run timings). Writes benchmarks/results/study.{json,md}.
Run: python benchmarks/bench_study.py [--skip-full]
"""

from __future__ import annotations

import json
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
    return {"wall": wall, "runs": len(runs), "run_seconds": total,
            "solve_share": sum(r["solve"] for r in runs) / total,
            "phase_share": {k: sum(r[k] for r in runs) / total for k in runs[0] if k != "total"}}


def main():
    out = {"machine": machine()}
    quick = [timed_study(["--quick"]) for _ in range(3)]
    out["quick"] = {"wall_median": statistics.median(q["wall"] for q in quick), "runs": quick[0]["runs"],
                    "walls": [q["wall"] for q in quick], "solve_share": quick[0]["solve_share"]}
    md = ["# Study timings (2 workers)", "", f"Machine: {out['machine']}.", "",
          "| study | runs | wall time | share of run time in linear solves | target |", "|---|---|---|---|---|",
          f"| table-a1 --quick (median of 3) | {quick[0]['runs']} | {out['quick']['wall_median']:.1f} s | "
          f"{quick[0]['solve_share']:.0%} | < 60 s |"]
    if "--skip-full" not in sys.argv:
        full = timed_study([])
        out["full"] = full
        md.append(f"| table-a1 (full, once) | {full['runs']} | {full['wall']:.1f} s | {full['solve_share']:.0%} "
                  "| < 600 s |")
        md += ["", "Share of the summed run time by phase (full study): "
               + ", ".join(f"{k} {v:.0%}" for k, v in full["phase_share"].items()) + "."]
    md += ["", "Wall time includes writing runs.csv, rates.csv, Table A1 and the 12 convergence figures."]
    write("study", out, "\n".join(md) + "\n")


if __name__ == "__main__":
    main()
