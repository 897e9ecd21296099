"""picfem's space filler beside Underworld2 2.17.3's PerCellSpaceFillerLayout.

Reads Underworld2's particles (the JSON files described in benchmarks/data/underworld2/README.md:
cells of unit squares, positions in [0, 1]^2 in creation order) and reports, for
them and for picfem's ``spacefiller`` on the same cells and particles per cell:
whether every cell's pattern differs, how many particles each quarter of a cell
holds, the smallest distance between two particles of a cell, and the share of
sequence points skipped. It also checks that every one of Underworld2's points
lies on picfem's Sobol sequence, in order, with single skips.

Writes benchmarks/results/layout.{json,md}.
Run: python benchmarks/layout_vs_underworld.py [DATA_DIR]   (default benchmarks/data/underworld2)
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from _util import machine, write

from picfem.particles.layouts import layout_points, sobol_points


def stats(cells: np.ndarray) -> dict:
    """cells: (n_cells, ppc, 2) in [0, 1]^2."""
    q = (cells[..., 0] > 0.5) * 2 + (cells[..., 1] > 0.5)
    quarters = np.stack([(q == k).sum(axis=1) for k in range(4)], axis=1)
    d = np.linalg.norm(cells[:, :, None, :] - cells[:, None, :, :], axis=-1)
    d[:, np.arange(cells.shape[1]), np.arange(cells.shape[1])] = np.inf
    return {
        "distinct_cells": int(len(np.unique(np.round(cells.reshape(len(cells), -1), 12), axis=0))),
        "cells": int(len(cells)),
        "quarter_min": int(quarters.min()), "quarter_max": int(quarters.max()),
        "quarter_std": float(quarters.std()),
        "min_distance_min": float(d.min(axis=(1, 2)).min()),
        "min_distance_median": float(np.median(d.min(axis=(1, 2)))),
    }


def positions_on_sequence(points: np.ndarray) -> np.ndarray | None:
    seq = sobol_points(np.arange(0, 4 * len(points) + 16))
    pos = []
    for p in points:
        hit = np.nonzero(np.all(np.abs(seq - p) < 1e-12, axis=1))[0]
        if len(hit) == 0:
            return None
        pos.append(int(hit[0]))
    return np.array(pos)


def main():
    peer = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).resolve().parent / "data" / "underworld2"
    out = {"machine": machine(), "files": {}}
    table = ["| cells x ppc | code | distinct cells | particles per quarter (min-max, std) | "
             "nearest pair in a cell (min, median) | sequence points skipped |", "|---|---|---|---|---|---|"]
    notes = []
    for path in sorted(peer.glob("underworld2_spacefiller_*.json")):
        d = json.loads(path.read_text())
        uw = np.array(d["cells"], dtype=float)
        ours = (layout_points("spacefiller", d["ppc"], d["nx"] * d["ny"], seed=0) + 1) / 2
        pos = positions_on_sequence(uw.reshape(-1, 2))
        steps = None if pos is None else np.diff(pos)
        row = {"underworld2": stats(uw), "picfem": stats(ours),
               "underworld2_on_picfem_sequence": pos is not None and bool(np.all(steps >= 1) and np.all(steps <= 2)),
               "underworld2_skip_share": None if steps is None else float(np.mean(steps == 2)),
               "picfem_skip_share": float(np.mean(np.diff(positions_on_sequence(ours.reshape(-1, 2))) == 2))}
        out["files"][path.name] = row
        label = f"{d['nx']} x {d['ny']} x {d['ppc']}"
        for code in ("underworld2", "picfem"):
            s = row[code]
            skip = row[code + "_skip_share"]
            table.append(f"| {label} | {code} | {s['distinct_cells']} of {s['cells']} | {s['quarter_min']}-"
                         f"{s['quarter_max']}, {s['quarter_std']:.2f} | {s['min_distance_min']:.4f}, "
                         f"{s['min_distance_median']:.4f} | {'-' if skip is None else f'{skip:.3f}'} |")
        notes.append(f"- {label}: every Underworld2 particle lies on picfem's sequence, in order, with single "
                     f"skips: {'yes' if row['underworld2_on_picfem_sequence'] else 'no'}.")
    md = ["# Space filler: picfem beside Underworld2 2.17.3", "", f"Machine: {out['machine']}.", "", *table, "",
          *notes]
    write("layout", out, "\n".join(md) + "\n")

if __name__ == "__main__":
    main()
