"""Time and memory of the physical models' runs as whole processes.

shear-zone and fault-network 400 x 200: median of 3; the 1600 x 800 reference
once. Peak memory is the process's maximum resident set. Writes
benchmarks/results/physical.{json,md}. Run: python benchmarks/bench_physical.py
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import tempfile
import time

from _util import machine, write

CASES = [
    ("picfem run shear-zone --viscosity Gauss-Hm2", ["shear-zone", "--viscosity", "Gauss-Hm2"], 3, "< 30 s"),
    ("picfem run shear-zone --reference --viscosity Direct", ["shear-zone", "--reference", "--viscosity", "Direct"],
     3, ""),
    ("picfem run fault-network --n 400x200 --viscosity Element", ["fault-network", "--n", "400x200", "--viscosity",
                                                                  "Element"], 3, "< 30 s"),
    ("picfem run fault-network --n 1600x800 --viscosity exact (reference)",
     ["fault-network", "--n", "1600x800", "--viscosity", "exact"], 1, "< 180 s, < 10 GiB"),
]


def measure(args):
    out = tempfile.mkdtemp(prefix="picfem-bench-")
    t = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-m", "picfem.cli", "run", *args, "--out", out],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t
    if status != 0:
        raise RuntimeError(f"picfem run {' '.join(args)} failed")
    return wall, usage.ru_maxrss / 2**20  # GiB


def main():
    out = {"machine": machine(), "cases": {}}
    md = ["# Physical models: whole-process time and peak memory", "", f"Machine: {out['machine']}.", "",
          "| run (with --out) | repeats | wall time (median) | peak memory | target |", "|---|---|---|---|---|"]
    for name, args, repeat, target in CASES:
        res = [measure(args) for _ in range(repeat)]
        wall = statistics.median(r[0] for r in res)
        mem = max(r[1] for r in res)
        out["cases"][name] = {"walls": [r[0] for r in res], "peak_GiB": mem}
        md.append(f"| `{name}` | {repeat} | {wall:.1f} s | {mem:.2f} GiB | {target} |")
        print(md[-1], flush=True)
    write("physical", out, "\n".join(md) + "\n")


if __name__ == "__main__":
    main()
