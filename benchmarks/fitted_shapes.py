"""``Fitted`` on geometries of one's own: which of its rules follows each, and how many cells stay cut.

A stiff body (1e3) in a weak box [-1, 1]^2 under a shear lid, Q1 N = 64 and Q2 N = 32, 32 particles per cell.
For each shape: the fit's vertices moved and cells still cut, and why the closed-interface rule did not run
(from the fit's debug log). Writes benchmarks/results/fitted_shapes.{json,md}.
Run: python benchmarks/fitted_shapes.py
"""

from __future__ import annotations

import logging

import numpy as np

from _util import machine, write

from picfem.models import define_model, run_model

SHAPES = {
    "disc r = 0.25": lambda x, y: np.hypot(x - 0.03, y + 0.02) < 0.25,
    "ellipse 0.35 x 0.18": lambda x, y: ((x - 0.1) / 0.35) ** 2 + ((y + 0.05) / 0.18) ** 2 < 1,
    "ellipse 0.35 x 0.15, rotated 37 degrees": lambda x, y: ((x * 0.8 + y * 0.6) / 0.35) ** 2
    + ((-x * 0.6 + y * 0.8) / 0.15) ** 2 < 1,
    "square 0.5 x 0.5 on cell edges": lambda x, y: (np.abs(x) < 0.25) & (np.abs(y) < 0.25),
    "crescent": lambda x, y: (np.hypot(x, y) < 0.35) & (np.hypot(x - 0.15, y) > 0.3),
    "disc r = 0.15 near the side": lambda x, y: np.hypot(x - 0.8, y) < 0.15,
    "two discs r = 0.15": lambda x, y: (np.hypot(x - 0.4, y) < 0.15) | (np.hypot(x + 0.4, y) < 0.15),
}


class _Reasons(logging.Handler):
    def __init__(self):
        super().__init__(logging.DEBUG)
        self.messages = []

    def emit(self, record):
        msg = record.getMessage()
        if msg.startswith("closed fit") or "closed loop" in msg or "closed interface" in msg:
            self.messages.append(msg)


def main():
    log = logging.getLogger("picfem.mesh.fit")
    log.setLevel(logging.DEBUG)
    out = {"machine": machine(), "shapes": {}}
    md = ["# Fitted on shapes of one's own", "", f"Machine: {out['machine']}.", "",
          "| shape | element | N | vertices moved | cells still cut | the closed rule |", "|---|---|---|---|---|---|"]
    for name, f in SHAPES.items():
        for element, n in (("Q1", 64), ("Q2", 32)):
            problem = define_model("shape", box=(-1.0, 1.0, -1.0, 1.0), n=n, element=element,
                                   boundary={"left": "free-slip", "right": "free-slip", "bottom": "no-slip",
                                             "top": {"vx": 1.0, "vy": 0.0}},
                                   materials=lambda xy, f=f: f(np.asarray(xy)[:, 0], np.asarray(xy)[:, 1]).astype(
                                       np.int64),
                                   material_viscosity=[1.0, 1e3])
            reasons = _Reasons()
            log.addHandler(reasons)
            try:
                s = run_model(problem, viscosity="Fitted", recovery="sides").summary
            finally:
                log.removeHandler(reasons)
            fit = s.get("fit") or {"vertices_moved": 0, "cut_cells": 0}
            why = "; ".join(dict.fromkeys(m.replace("closed fit: ", "") for m in reasons.messages)) or \
                ("no cell mixes materials: nothing to fit" if not s.get("fit") else "")
            out["shapes"][f"{name} {element}"] = {"fit": fit, "closed": why, "n_mixed_cells": s["n_mixed_cells"]}
            md.append(f"| {name} | {element} | {n} | {fit['vertices_moved']} | {fit['cut_cells']} | {why} |")
            print(md[-1], flush=True)
    write("fitted_shapes", out, "\n".join(md) + "\n")


if __name__ == "__main__":
    main()
