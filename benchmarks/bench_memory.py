"""The peak-memory estimate against the measured peak of whole `picfem run` processes.

The estimate (picfem.models.memory, printed as memory_estimate_bytes by
--json) must lie within a factor of 1.5 of the measured maximum resident set.
Writes benchmarks/results/memory.{json,md}. Run: python benchmarks/bench_memory.py [--skip-big]
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

from _util import machine, write

CASES = [
    ["solcx", "--element", "Q1", "--n", "133", "--viscosity", "Direct"],
    ["solcx", "--element", "Q2", "--n", "67", "--viscosity", "Gauss-Hm1"],
    ["simple-shear", "--element", "Q1", "--n", "133", "--viscosity", "exact"],
    ["fault-network", "--n", "400x200", "--viscosity", "Element"],
    ["fault-network", "--n", "800x400", "--viscosity", "exact"],
    ["shear-zone", "--viscosity", "Gauss-Hm2"],
    # many particles per cell: the swarm's making and projection dominate the peak
    ["solcx", "--n", "33", "--viscosity", "Direct", "--ppc", "500"],
    ["solcx", "--n", "33", "--viscosity", "Direct", "--ppc", "2000"],
    ["solcx", "--n", "33", "--viscosity", "Gauss-Hm2", "--ppc", "2000"],
    ["solcx", "--n", "33", "--viscosity", "Node", "--ppc", "2000"],
    ["solcx", "--n", "33", "--viscosity", "Direct", "--ppc", "10000"],
    ["solcx", "--n", "75", "--viscosity", "Gauss-Hm2", "--ppc", "1000"],
    ["solcx", "--element", "Q2", "--n", "37", "--viscosity", "Element", "--ppc", "2000"],
    ["solcx", "--n", "400", "--viscosity", "Direct", "--ppc", "32"],
    ["fault-network", "--n", "1600x800", "--viscosity", "exact"],
]


def measure(args):
    proc = subprocess.Popen([sys.executable, "-m", "picfem.cli", "run", *args, "--json"], stdout=subprocess.PIPE,
                            stderr=subprocess.DEVNULL, text=True)
    text = proc.stdout.read()
    _, status, usage = os.wait4(proc.pid, 0)
    if status != 0:
        raise RuntimeError(f"picfem run {' '.join(args)} failed")
    return json.loads(text)["memory_estimate_bytes"], usage.ru_maxrss * 1024


# runs that must be refused before anything large is made: the exit status, time and peak of the refusal
REFUSED = [
    ["solcx", "--n", "5000"],
    ["solcx", "--n", "20000"],
    ["solcx", "--n", "100000"],
    ["solcx", "--viscosity", "Direct", "--ppc", "100000"],
    ["fault-network", "--n", "20000x10000"],
]


def refusal(args):
    import time

    t = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-m", "picfem.cli", "run", *args], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)
    err = proc.stderr.read()
    _, status, usage = os.wait4(proc.pid, 0)
    return os.waitstatus_to_exitcode(status), time.perf_counter() - t, usage.ru_maxrss * 1024, err.strip()


def main():
    cases = CASES[:-1] if "--skip-big" in sys.argv else CASES
    out = {"machine": machine(), "cases": {}}
    md = ["# Peak memory: estimate against measurement", "", f"Machine: {out['machine']}.", "",
          "| run | estimate | measured peak | estimate / measured | within 1.5x |", "|---|---|---|---|---|"]
    for args in cases:
        est, peak = measure(args)
        name = "picfem run " + " ".join(args)
        ratio = est / peak
        out["cases"][name] = {"estimate_bytes": est, "peak_bytes": peak, "ratio": ratio}
        md.append(f"| `{name}` | {est / 2**30:.2f} GiB | {peak / 2**30:.2f} GiB | {ratio:.2f} | "
                  f"{'yes' if 1 / 1.5 <= ratio <= 1.5 else 'NO'} |")
        print(md[-1], flush=True)
    md += ["", "Runs refused before anything large is made (the estimate against the memory available):", "",
           "| run | exit | seconds | peak | message |", "|---|---|---|---|---|"]
    out["refused"] = {}
    for args in REFUSED:
        code, secs, peak, err = refusal(args)
        name = "picfem run " + " ".join(args)
        out["refused"][name] = {"exit": code, "seconds": secs, "peak_bytes": peak, "message": err}
        md.append(f"| `{name}` | {code} | {secs:.2f} | {peak / 2**20:.0f} MiB | {err.replace('|', '/')} |")
        print(md[-1], flush=True)
    write("memory", out, "\n".join(md) + "\n")


if __name__ == "__main__":
    main()
