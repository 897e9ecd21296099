"""The body-fitted references: time, peak memory, estimate and convergence, as whole processes.

For the shear zone and the fault network, ``picfem reference MODEL --json`` at its defaults (three
levels): wall time, the process's maximum resident set, the memory estimate of the finest level,
and each level's RMS difference from the next away from the tips. For SolCx, the strong
inclusion and the laminate (exact solutions), the same command's errors per level.
``--repeat K`` times the physical models K times (median). Writes
benchmarks/results/reference.{json,md}. Run: python benchmarks/bench_reference.py [--repeat 3]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

from _util import machine, write

PHYSICAL = [("shear-zone", [], "< 120 s, < 8 GiB, < 1 MPa"), ("fault-network", [], "< 300 s, < 8 GiB, < 1 MPa")]
EXACT = [("solcx", ["--n", "16"]), ("inclusion", ["--n", "16"]), ("laminate", ["--n", "8"])]


def measure(model, args):
    out = tempfile.mkdtemp(prefix="picfem-reference-")
    t = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-m", "picfem.cli", "reference", model, *args, "--out", out, "--json"],
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    text = proc.stdout.read()
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t
    if status != 0:
        raise RuntimeError(f"picfem reference {model} {' '.join(args)} failed (status {status})")
    return wall, usage.ru_maxrss / 2**20, json.loads(text)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeat", type=int, default=1)
    opts = ap.parse_args()
    data = {"machine": machine(), "physical": [], "exact": []}
    lines = ["# Body-fitted references", "",
             f"{data['machine']['cpus']} cores, {data['machine']['date']}; `picfem reference MODEL` at its defaults "
             f"(3 levels, every size halved per level); median of {opts.repeat} for the physical models.", "",
             "| model | level | triangles | unknowns | seconds | RMS diff. from next, away from tips: σxy / σII (MPa) "
             "| at the tips (MPa) | max away (MPa) |", "|---|---|---|---|---|---|---|---|"]
    for model, args, target in PHYSICAL:
        runs = [measure(model, args) for _ in range(opts.repeat)]
        walls = [r[0] for r in runs]
        peak = max(r[1] for r in runs)
        rec = runs[0][2]
        data["physical"].append({"model": model, "seconds": walls, "median_seconds": statistics.median(walls),
                                 "peak_GiB": peak, "record": rec, "target": target})
        for lv, c in zip(rec["levels"], rec["convergence"]):
            d, t, m = c["rms_diff"], c["rms_diff_tips"], c["max_diff"]
            lines.append(f"| {model} | {lv['level']} | {lv['n_elements']} | {lv['n_unknowns']} | {lv['seconds']:.1f} | "
                         + ("-" if d is None else f"{d['sxy']:.3f} / {d['sII']:.3f}") + " | "
                         + ("-" if t is None else f"{t['sxy']:.2f} / {t['sII']:.2f}") + " | "
                         + ("-" if m is None else f"{m['sxy']:.1f} / {m['sII']:.1f}") + " |")
    lines += ["", "| model | whole command (median) | peak memory | estimate, finest level | rates (σxy) | "
              "uncertainty σxy / σII (MPa) | target |", "|---|---|---|---|---|---|---|"]
    for p in data["physical"]:
        rec = p["record"]
        u = rec["uncertainty"]
        lines.append(f"| {p['model']} | {p['median_seconds']:.1f} s | {p['peak_GiB']:.2f} GiB | "
                     f"{rec['levels'][-1]['memory_estimate_GiB']:.2f} GiB | "
                     + ", ".join(f"{r['sxy']:.2f}" for r in rec["rates"]) + f" | {u['sxy']:.3f} / {u['sII']:.3f} | "
                     f"{p['target']} |")
    lines += ["", "Models with exact solutions (the same solver on body-fitted meshes of their exact geometry; "
              "errors as `picfem run` reports them, at a degree-4 rule on every triangle, each point against its "
              "own triangle's material):", "",
              "| model | level | triangles | seconds | rms vx | rms σxy | max/|exact| vx | max/|exact| σxy |",
              "|---|---|---|---|---|---|---|---|"]
    for model, args in EXACT:
        wall, peak, rec = measure(model, args)
        data["exact"].append({"model": model, "args": args, "seconds": wall, "peak_GiB": peak, "record": rec})
        for lv in rec["levels"]:
            e = lv["errors"]
            lines.append(f"| {model} | {lv['level']} | {lv['n_elements']} | {lv['seconds']:.1f} | "
                         f"{e['rms']['vx']:.2e} | {e['rms']['sxy']:.2e} | {e['max_normalised']['vx']:.2e} | "
                         f"{e['max_normalised']['sxy']:.2e} |")
    lines += ["", "A laminate's velocity is piecewise linear: in the element's space, so exact to rounding. SolCx's "
              "interface is straight: velocity O(h^3), stress O(h^2). The inclusion's circle is followed by quadratic "
              "(isoparametric) triangles: the same rates.", ""]
    write("reference", data, "\n".join(lines) + "\n")


if __name__ == "__main__":
    sys.exit(main())
