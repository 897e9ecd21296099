"""A candidate accurate method for any geometry: re-meshing the particles' materials with body-fitted triangles.

The particles' materials are turned into polygons (on a grid of a quarter cell, each point takes its
nearest particle's material; each material's squares are merged, opened to take off one-square slivers
and simplified to a quarter cell, pieces smaller than a cell dropped),
meshed with Gmsh (interface size one cell of the quad mesh, twice that far off) and solved with the
body-fitted solver of ``picfem reference``. Any number of materials, thin zones, corners and crossings
are represented alike: nothing here knows the model's shapes. Graded as every method is: max |tau_xy
error| over max |tau_xy exact| at the quad mesh's nodes, *standard* (against the exact field of each
node's true material) and *a cell away* (nodes farther than one cell from the true interface), beside
`Element` and `Gauss-Hm2` with nodal averaging at the same N, and the time of each.

Writes benchmarks/results/candidate_remesh.{json,md}. Run: python benchmarks/candidate_remesh.py
"""

from __future__ import annotations

import statistics
import sys
import time

import numpy as np

from _util import machine, write

CASES = [("inclusion", {"delta": 0.35}, [33, 75, 133]), ("inclusion-offset", {"delta": 0.6}, [33, 75, 133]),
         ("laminate", {"alpha": 0.3}, [33, 75, 133]),
         ("laminate", {"alpha": 0.3, "angle": 30.0, "offsets": (0.05,), "viscosities": (1.0, 1e3)}, [33, 75, 133])]


def _node_measures(problem, stress_nodes, xy, h):
    ex = problem.exact.stress(xy)[:, 0, 1]
    err = np.abs(stress_nodes - ex)
    scale = np.abs(ex).max()
    away = problem.exact.interface_distance(xy) > h
    return {"standard": float(err.max() / scale), "cell_away": float(err[away].max() / scale)}


def reconstruct(swarm, box, h):
    """``(material, polygon)`` regions from the particles (module docstring)."""
    import shapely
    from scipy.spatial import cKDTree

    xmin, xmax, ymin, ymax = box
    g = h / 4.0
    xs = np.arange(xmin + g / 2, xmax, g)
    ys = np.arange(ymin + g / 2, ymax, g)
    X, Y = np.meshgrid(xs, ys)
    _, nearest = cKDTree(swarm.positions).query(np.column_stack([X.ravel(), Y.ravel()]))
    mat = swarm.material[nearest].reshape(X.shape)
    regions = []
    for k in range(1, int(swarm.material.max()) + 1):
        j, i = np.nonzero(mat == k)
        if len(i) == 0:
            continue
        squares = shapely.box(xs[i] - g / 2, ys[j] - g / 2, xs[i] + g / 2, ys[j] + g / 2)
        # an opening (in, then out, by 0.3 of the grid) takes off the staircase's one-square slivers
        shape = shapely.union_all(squares).buffer(-0.3 * g, join_style="mitre").buffer(0.3 * g, join_style="mitre")
        shape = shape.simplify(g, preserve_topology=True).buffer(0)
        # specks (a stray particle's squares) go: a piece must hold at least a cell's area
        pieces = [p for p in getattr(shape, "geoms", [shape]) if p.geom_type == "Polygon" and p.area >= h * h]
        if pieces:
            regions.append((k, shapely.union_all(pieces)))
    return regions


def reconstruct_smooth(problem, swarm, h):
    """``(material, polygon)`` regions: each material's zero contour of picfem's particle level set (the one
    ``Fitted`` moves its mesh to: the material's smoothed share minus a half), contoured on a quarter-cell grid."""
    import contourpy
    import shapely

    from picfem.mesh.fit import material_level_set

    xmin, xmax, ymin, ymax = problem.mesh.bounds
    g = h / 4.0
    xs = np.linspace(xmin, xmax, int(round((xmax - xmin) / g)) + 1)
    ys = np.linspace(ymin, ymax, int(round((ymax - ymin) / g)) + 1)
    X, Y = np.meshgrid(xs, ys)
    pts = np.column_stack([X.ravel(), Y.ravel()])
    regions = []
    for k in range(1, int(swarm.material.max()) + 1):
        others = (swarm.material != k).astype(np.int64)  # material k against the rest: share of "0" = k's
        phi = material_level_set(problem.mesh, swarm.positions, 1 - others, (0, 1))
        Z = phi(pts).reshape(X.shape)
        gen = contourpy.contour_generator(xs, ys, Z, fill_type=contourpy.FillType.OuterOffset)
        points, offsets = gen.filled(0.0, np.inf)
        polys = []
        for pp, oo in zip(points, offsets):
            rings = [pp[a:b] for a, b in zip(oo[:-1], oo[1:])]
            poly = shapely.Polygon(rings[0], rings[1:]).buffer(0)
            if poly.area >= h * h:
                polys.append(poly)
        if polys:
            regions.append((k, shapely.union_all(polys).simplify(0.05 * h, preserve_topology=True)))
    return regions


def candidate(problem, swarm, h, smooth=False):
    from picfem.reference import MeshSizes, ReferenceField, solve_stokes, triangulate

    box = problem.mesh.bounds
    t0 = time.perf_counter()
    regions = reconstruct_smooth(problem, swarm, h) if smooth else reconstruct(swarm, box, h)
    # a zone thinner than a cell (the laminate's) is meshed at half its thickness, never below the grid's
    # quarter cell
    from picfem.reference.build import _thickness

    thinnest = min([_thickness(p, 4 * h) for _, shape in regions for p in getattr(shape, "geoms", [shape])
                    if p.geom_type == "Polygon" and p.area > 0] + [2 * h])
    h_i = max(min(h, 0.5 * thinnest), h / 4.0)
    tri = triangulate(box, regions, MeshSizes(h_i, 2 * h, h_i, grading=0.5))
    sol = solve_stokes(tri, problem.material_viscosity[tri.material], problem.bcs, box,
                       body_force=problem.body_force)
    field = ReferenceField.from_solution(sol)
    xy = problem.mesh.nodes
    xmin, xmax, ymin, ymax = box
    eps = 1e-9 * (xmax - xmin)
    inner = np.clip(xy, [xmin + eps, ymin + eps], [xmax - eps, ymax - eps])
    s = field.stress_at(inner)[:, 2]
    return s, time.perf_counter() - t0, tri.n_elements


def main() -> None:
    from picfem.models import run_model
    from picfem.models.run import build_problem
    from picfem.particles.swarm import make_swarm

    rows = []
    for model, opts, ns in CASES:
        param = opts.get("alpha", opts.get("delta"))
        model_options = {k: v for k, v in opts.items() if k not in ("alpha", "delta")}
        for n in ns:
            problem = build_problem(model, n=n, param=param, **model_options)
            xmin, xmax = problem.mesh.bounds[:2]
            h = (xmax - xmin) / problem.mesh.shape[0]
            swarm = make_swarm(problem)
            row = {"model": model, "options": {k: v for k, v in opts.items()}, "n": n}
            for key, smooth in (("remesh", False), ("levelset", True)):
                try:
                    s, seconds, n_tri = candidate(problem, swarm, h, smooth=smooth)
                    row.update({f"{key}_triangles": n_tri, key: _node_measures(problem, s, problem.mesh.nodes, h),
                                f"{key}_seconds": seconds})
                except ValueError as exc:  # the reconstruction cannot be meshed: a measured miss
                    row.update({f"{key}_triangles": None, key: None, f"{key}_seconds": None,
                                f"{key}_failure": str(exc)})
            for scheme in ("Element", "Gauss-Hm2"):
                times = []
                for _ in range(3):
                    t = time.perf_counter()
                    r = run_model(problem, viscosity=scheme)
                    times.append(time.perf_counter() - t)
                row[scheme] = _node_measures(problem, r.stress_nodes[:problem.mesh.n_nodes, 2], problem.mesh.nodes, h)
                row[f"{scheme}_seconds"] = statistics.median(times)
            rows.append(row)
            print(row, flush=True)
    lines = ["# Candidate: re-meshing the particles' materials (body-fitted triangles)", "",
             f"{machine()['cpus']} cores, {machine()['date']}. Max |τxy error| / max |τxy exact| at the quad mesh's "
             "nodes, *standard* / *a cell away* (nodes farther than one cell from the true interface). *staircase*: "
             "nearest-particle squares of a quarter cell; *level set*: the zero contour of Fitted's particle level "
             "set. Element and Gauss-Hm2: nodal averaging, median time of 3.", "",
             "| model | N | staircase | level set | Element | Gauss-Hm2 | seconds: staircase / level set / Gauss-Hm2 |",
             "|---|---|---|---|---|---|---|"]

    def cell(r, key):
        if r[key] is None:
            return "fails: " + r[f"{key}_failure"].split(";")[0][:70]
        return f"{r[key]['standard']:.3g} / {r[key]['cell_away']:.3g}"

    for r in rows:
        label = r["model"] + ("" if r["model"] != "laminate" else
                              (" (two layers, 30°)" if "angle" in r["options"] else " (thin zone)"))
        secs = " / ".join("-" if r.get(f"{k}_seconds") is None else f"{r[f'{k}_seconds']:.2f}"
                          for k in ("remesh", "levelset", "Gauss-Hm2"))
        lines.append(f"| {label} | {r['n']} | {cell(r, 'remesh')} | {cell(r, 'levelset')} | {cell(r, 'Element')} | "
                     f"{cell(r, 'Gauss-Hm2')} | {secs} |")
    write("candidate_remesh", {"machine": machine(), "rows": rows}, "\n".join(lines) + "\n")


if __name__ == "__main__":
    sys.exit(main())
