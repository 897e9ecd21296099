"""Whole `picfem run` processes of this tree against another revision's, interleaved (A/B).

Run: python benchmarks/ab_against.py REV [ROUNDS]. REV is checked out with `git worktree` into a
temporary folder and imported through PYTHONPATH; each round runs every command once with each
tree, the order alternating. Writes benchmarks/results/ab.{json,md} (medians of the rounds).
"""

from __future__ import annotations

import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _util import machine, write

ROOT = Path(__file__).resolve().parents[1]
COMMANDS = {
    "exact run (solcx Q1 N=133)": ["run", "solcx", "--n", "133", "--viscosity", "exact"],
    "Direct run (solcx Q1 N=133)": ["run", "solcx", "--n", "133", "--viscosity", "Direct"],
    "Fitted + sides run (inclusion Q1 N=75)": ["run", "inclusion", "--n", "75", "--viscosity", "Fitted",
                                               "--recovery", "sides"],
    "Gauss-Hm1 run (solcx Q2 N=67)": ["run", "solcx", "--element", "Q2", "--n", "67", "--viscosity", "Gauss-Hm1"],
}


def main():
    if len(sys.argv) < 2:
        sys.exit("usage: python benchmarks/ab_against.py REV [ROUNDS]")
    rev, rounds = sys.argv[1], int(sys.argv[2]) if len(sys.argv) > 2 else 11
    with tempfile.TemporaryDirectory() as tmp:
        other = Path(tmp) / "other"
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "-q", "--detach", str(other), rev], check=True)
        try:
            trees = {rev: other / "src", "this tree": ROOT / "src"}
            times = {c: {t: [] for t in trees} for c in COMMANDS}
            for r in range(rounds):
                for name, argv in COMMANDS.items():
                    for t in (list(trees) if r % 2 == 0 else list(trees)[::-1]):
                        env = {"PYTHONPATH": str(trees[t]), "PATH": "/usr/bin:/bin", "HOME": tmp}
                        t0 = time.perf_counter()
                        subprocess.run([sys.executable, "-m", "picfem.cli", *argv], env=env, cwd=tmp, check=True,
                                       capture_output=True)
                        times[name][t].append(time.perf_counter() - t0)
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(other)], check=False)
    medians = {c: {t: statistics.median(v) for t, v in d.items()} for c, d in times.items()}
    md = [f"# This tree against {rev}: whole processes, interleaved", "", f"Machine: {machine()}.",
          f"{rounds} rounds; medians in seconds.", "", f"| command | {rev} | this tree | ratio |", "|---|---|---|---|"]
    for c, d in medians.items():
        md.append(f"| {c} | {d[rev]:.3f} | {d['this tree']:.3f} | {d['this tree'] / d[rev]:.3f} |")
        print(md[-1], flush=True)
    write("ab", {"machine": machine(), "against": rev, "rounds": rounds, "medians": medians, "times": times},
          "\n".join(md) + "\n")


if __name__ == "__main__":
    main()
