"""Converged references: a model solved on body-fitted meshes at several refinements, and its record.

:func:`build_reference` meshes the model's exact material regions with Gmsh at ``levels``
refinements (every size halved from one level to the next), solves each with
:func:`~picfem.reference.solver.solve_stokes`, and compares each level with the next at the
sample points (the nodes of the model's own mesh, moved strictly inside the box): RMS and
maximum differences of ``tau_xy`` and ``sigma_II`` away from the tips (beyond ``tip_radius``)
and near them. The finest level is the reference; its uncertainty is the difference of the
two finest levels. A record whose differences do not shrink is marked not converged, and
:func:`load_reference` refuses it unless asked otherwise.
"""

from __future__ import annotations

import json
import logging
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..io.fields import second_invariant
from .field import ReferenceField, read_field, write_field
from .mesh import MeshSizes, interface_distance, shapes_in_box, triangulate
from .solver import solve_stokes

__all__ = ["build_reference", "load_reference", "default_sizes", "judge_convergence", "Reference",
           "ReferenceNotConvergedError",
           "estimate_reference_bytes", "sample_points", "CONVERGED_RATIO"]

log = logging.getLogger(__name__)

#: Each level's difference from the next must be below this fraction of the previous level's.
CONVERGED_RATIO = 0.8
_VERSION = 1


class ReferenceNotConvergedError(RuntimeError):
    """A reference whose successive refinements do not approach one another."""


@dataclass
class Reference:
    """A reference read back: its finest field and its record (``reference.json``)."""

    name: str
    summary: dict
    field: ReferenceField

    def stress_at(self, xy: np.ndarray) -> np.ndarray:
        """(n, 3) ``tau_xx, tau_yy, tau_xy`` in output units at points ``xy``."""
        return self.field.stress_at(xy)

    def on_interface(self, xy: np.ndarray) -> np.ndarray:
        """(n,) bool: the points on an interface of the reference's exact geometry."""
        return self.field.on_interface(xy)

    @property
    def uncertainty(self) -> dict:
        """``{"sxy": ..., "sII": ...}``: RMS difference of the two finest levels away from the tips."""
        return self.summary["uncertainty"]


def default_sizes(problem) -> MeshSizes:
    """The coarsest level's sizes: half the thinnest feature on interfaces, a 16th of it at tips and corners,
    growing by half the distance from them, up to a 50th of the box's longer side."""
    xmin, xmax, ymin, ymax = problem.mesh.bounds
    L = max(xmax - xmin, ymax - ymin)
    thinnest = L / 25.0
    for _, shape in shapes_in_box(problem.info.regions, problem.mesh.bounds):
        if isinstance(shape, list):
            thinnest = min([thinnest] + [_thickness(poly, L) for poly in shape])
        else:  # a disc
            thinnest = min(thinnest, shape.radius)
    h_i = min(thinnest / 2.0, L / 50.0)
    return MeshSizes(h_i, L / 50.0, h_i / 8.0, grading=0.5)


def _thickness(poly, L: float) -> float:
    """A polygon's thickness: its widest inscribed circle's diameter, or twice its area over its perimeter where
    that is less (a long strip of any shape: its width), but never below a quarter of the former (a jagged
    outline has a long perimeter, not a thin body)."""
    import shapely

    widest = 2.0 * shapely.maximum_inscribed_circle(poly, tolerance=1e-4 * L).length
    return max(min(widest, 2.0 * poly.area / poly.length), 0.25 * widest)


def sample_points(problem) -> np.ndarray:
    """The model's mesh nodes, moved strictly inside the box by a millionth of it; those on an interface
    (within a millionth of the box), where the stress has two values, are left out."""
    xy = np.asarray(problem.mesh.nodes, dtype=float)
    xmin, xmax, ymin, ymax = problem.mesh.bounds
    eps = 1e-6 * np.array([xmax - xmin, ymax - ymin])
    xy = np.clip(xy, [xmin + eps[0], ymin + eps[1]], [xmax - eps[0], ymax - eps[1]])
    return xy[interface_distance(problem.info.regions, problem.mesh.bounds, xy) > eps.max()]


def estimate_reference_bytes(n_elements: int) -> float:
    """Peak memory of one level's solve, from its triangles (measured: ``benchmarks/bench_reference.py``)."""
    n = 9.0 * n_elements  # unknowns: two components at vertices, edges and bubbles, three pressures per triangle
    return 4.0e8 + 3.2e3 * n * max(np.log2(n), 1.0) / 16.0


def judge_convergence(diffs: list, floor: float = 0.0):
    """Whether successive differences (``[{"sxy": .., "sII": ..}, ...]``, coarsest first) shrink: each below
    :data:`CONVERGED_RATIO` of the one before, or at the rounding ``floor``; ``None`` for fewer than two
    (a difference, but no trend)."""
    if len(diffs) < 2:
        return None
    return all(b[f] <= max(CONVERGED_RATIO * a[f], floor) for a, b in zip(diffs, diffs[1:]) for f in a)


def _tip_mask(problem, xy, tip_radius):
    tips = problem.info.tips
    near = np.zeros(len(xy), dtype=bool)
    if tips is not None:
        for t in np.asarray(tips, dtype=float).reshape(-1, 2):
            near |= np.hypot(*(xy - t).T) <= tip_radius
    return near


def _diff(a, b, mask):
    if not mask.any():
        return None
    d = a[mask] - b[mask]
    return {"rms": float(np.sqrt(np.mean(d**2))), "max": float(np.abs(d).max())}


def _exact_errors(problem, field: ReferenceField, stress_factor: float) -> dict:
    """``rms``, ``rms_abs``, ``max``, ``max_normalised`` of vx, vy, p, sxx, syy, sxy (as ``picfem run``'s)."""
    # a degree-4 rule on every triangle (Dunavant's six points)
    a1, b1, a2, b2 = 0.445948490915965, 0.108103018168070, 0.091576213509771, 0.816847572980459
    lam = np.array([[a1, a1, b1], [a1, b1, a1], [b1, a1, a1], [a2, a2, b2], [a2, b2, a2], [b2, a2, a2]])
    w = np.array([0.223381589678011] * 3 + [0.109951743655322] * 3)
    from ..measures.errors import error_measures
    from .field import _p2_gradients, _p2_values

    tri = field.mesh
    X = field.positions  # (m, 6, 2): the quadratic map of every triangle (straight or curved)
    N = _p2_values(lam)  # (6 points, 6 nodes)
    xy = np.einsum("qa,mad->mqd", N, X).reshape(-1, 2)
    J = np.einsum("mad,qae->mqde", X, _p2_gradients(lam))
    jac = 0.5 * np.abs(J[..., 0, 0] * J[..., 1, 1] - J[..., 0, 1] * J[..., 1, 0])  # (m, q): area scale
    num = np.concatenate([np.einsum("qa,mad->mqd", N, field.velocity), np.einsum("qa,ma->mq", N, field.pressure)[..., None],
                          np.einsum("qa,mad->mqd", N, field.stress)], axis=-1).reshape(-1, 6)
    ex = problem.exact.fields(xy, region=np.repeat(tri.material, len(w)))
    ex[:, 2:] *= stress_factor
    weights = (jac * w[None, :]).reshape(-1)
    if problem.normalise_pressure:
        shift = np.sum(weights * (num[:, 2] - ex[:, 2])) / weights.sum()
        num[:, 2] -= shift
    err = num - ex  # columns in the order of measures.errors.FIELDS
    return error_measures(weights @ err**2, weights @ ex**2, np.abs(err).max(axis=0), np.abs(ex).max(axis=0),
                          weights.sum())


def build_reference(problem, out_dir=None, *, levels: int = 3, sizes: MeshSizes | None = None,
                    tip_radius: float | None = None, solver: str = "auto", force: bool = False,
                    progress: bool = False) -> dict:
    """Solve ``problem`` on ``levels`` body-fitted refinements and record how they converge.

    Parameters
    ----------
    problem : Problem
        A model with :attr:`~picfem.models.base.ModelInfo.regions` (its materials' exact shapes).
    out_dir : path, optional
        Where to write ``reference.json`` and every level's field (``level_K.xdmf`` + ``.h5``).
    levels : int
        Refinements, at least 2; the finest is the reference.
    sizes : MeshSizes, optional
        The coarsest level's sizes (:func:`default_sizes` by default).
    tip_radius : float, optional
        Sample points nearer a tip than this are "at the tips"; 10 cells of the model's mesh by default.
    force : bool
        Skip the memory check.

    Returns
    -------
    dict
        The record: ``model``, ``parameters``, ``units``, ``levels`` (each ``level``, ``n_elements``,
        ``n_unknowns``, ``seconds``, ``residual``), ``convergence`` (coarsest first: ``level``,
        ``n_elements``, ``rms_diff`` and ``max_diff`` -> ``sxy``, ``sII`` away from the tips,
        ``rms_diff_tips``; from the next finer level; ``None`` for the finest), ``rates``,
        ``uncertainty``, ``converged`` (``None`` with two levels: a difference, no trend); ``errors`` per
        level where the model has an exact solution.

    Raises
    ------
    ValueError
        For a model without regions, a periodic box, fewer than two levels, or a geometry Gmsh
        cannot mesh (naming the feature).
    MemoryError
        When the finest level's estimated memory exceeds what is available.
    """
    from ..models.memory import check_memory

    if not problem.info.regions and problem.viscosity_at is None and len(problem.material_viscosity) > 1:
        raise ValueError(f"model {problem.model!r} gives no exact shapes of its materials (regions); a body-fitted "
                         "reference needs them")
    if problem.viscosity_at is not None:
        raise ValueError(f"model {problem.model!r} has a viscosity field, not materials: a body-fitted reference "
                         "meshes material regions")
    if problem.mesh.periodic_x:
        raise ValueError(f"model {problem.model!r} is periodic in x; the body-fitted reference takes a box with "
                         "conditions on its sides")
    levels = int(levels)
    if levels < 2:
        raise ValueError(f"a reference needs at least 2 levels to show its convergence, got {levels}")
    sizes = sizes or default_sizes(problem)
    box = problem.mesh.bounds
    factor = float(problem.units.get("stress_factor", 1.0))
    xy = sample_points(problem)
    if tip_radius is None:
        tip_radius = 10.0 * (box[1] - box[0]) / max(1, problem.mesh.shape[0])
    near = _tip_mask(problem, xy, tip_radius)
    out = Path(out_dir) if out_dir is not None else None
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=levels, desc=f"reference {problem.model}", unit="level")
    # every level meshed first (seconds): the finest one's memory is checked before any solve
    all_sizes = [sizes.halved(k) for k in range(levels)]
    meshes = [triangulate(box, problem.info.regions, s, tips=problem.info.tips) for s in all_sizes]
    estimate = estimate_reference_bytes(meshes[-1].n_elements)
    check_memory(estimate, what=f"the reference's finest level ({meshes[-1].n_elements} triangles)", force=force)
    records, stresses = [], []
    try:
        for k, (s, tri) in enumerate(zip(all_sizes, meshes)):
            t0 = time.perf_counter()
            eta = problem.material_viscosity[tri.material]
            sol = solve_stokes(tri, eta, problem.bcs, box, body_force=problem.body_force, exact=problem.exact,
                               solver=solver)
            field = ReferenceField.from_solution(sol, stress_factor=factor)
            rec = {"level": k, "h_interface": s.h_interface, "h_far": s.h_far, "h_tip": s.h_tip,
                   "grading": s.grading, "n_elements": tri.n_elements, "n_unknowns": sol.n_unknowns,
                   "residual": sol.residual, "memory_estimate_GiB": estimate_reference_bytes(tri.n_elements) / 2**30,
                   "seconds": time.perf_counter() - t0}
            if problem.exact is not None:
                rec["errors"] = _exact_errors(problem, field, factor)
            if out is not None:
                write_field(field, out / f"level_{k}")
            records.append(rec)
            stresses.append(field.stress_at(xy))
            log.info("reference %s: level %d, %d triangles, %.1f s", problem.model, k, tri.n_elements, rec["seconds"])
            if bar is not None:
                bar.update(1)
    finally:
        if bar is not None:
            bar.close()
    convergence = []
    for k, rec in enumerate(records):
        entry = {"level": k, "n_elements": rec["n_elements"], "rms_diff": None, "max_diff": None, "rms_diff_tips": None}
        if k + 1 < len(records):
            a, b = stresses[k], stresses[k + 1]
            fa = {"sxy": a[:, 2], "sII": second_invariant(a)}
            fb = {"sxy": b[:, 2], "sII": second_invariant(b)}
            away = {f: _diff(fa[f], fb[f], ~near) for f in fa}
            tips = {f: _diff(fa[f], fb[f], near) for f in fa}
            entry["rms_diff"] = {f: away[f]["rms"] for f in fa}
            entry["max_diff"] = {f: away[f]["max"] for f in fa}
            entry["rms_diff_tips"] = None if tips["sxy"] is None else {f: tips[f]["rms"] for f in fa}
        convergence.append(entry)
    diffs = [c["rms_diff"] for c in convergence if c["rms_diff"] is not None]
    rates = [{f: float(np.log2(a[f] / b[f])) if b[f] > 0 else None for f in a} for a, b in zip(diffs, diffs[1:])]
    finest = stresses[-1][~near] if (~near).any() else stresses[-1]
    floor = 1e-9 * max(float(np.sqrt(np.mean(finest[:, 2] ** 2))), float(np.sqrt(np.mean(second_invariant(finest) ** 2))))
    converged = judge_convergence(diffs, floor)
    summary = {"version": _VERSION, "model": problem.model, "parameters": problem.parameters,
               "units": problem.units.get("stress", "") if problem.units else "", "box": list(box),
               "tips": None if problem.info.tips is None else np.asarray(problem.info.tips).tolist(),
               "tip_radius": tip_radius, "n_sample_points": int(len(xy)), "n_at_tips": int(near.sum()),
               "levels": records, "convergence": convergence, "rates": rates, "uncertainty": diffs[-1],
               "converged": converged, "reference_level": levels - 1}
    if problem.exact is not None:
        summary["errors"] = records[-1]["errors"]
    if out is not None:
        (out / "reference.json").write_text(json.dumps(summary, indent=2))
    return summary


def load_reference(folder, *, allow_unconverged: bool = False) -> Reference:
    """A reference written by :func:`build_reference`: its record and its finest field.

    Raises
    ------
    ValueError
        For a folder without ``reference.json`` or its field.
    ReferenceNotConvergedError
        For a record marked not converged, unless ``allow_unconverged`` (two levels, whose trend is
        unknown, are accepted).
    """
    folder = Path(folder)
    path = folder / "reference.json"
    try:
        summary = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise ValueError(f"{folder} holds no readable reference record (reference.json): {exc}") from None
    if summary.get("converged") is False and not allow_unconverged:
        raise ReferenceNotConvergedError(
            f"the reference in {folder} did not converge: its successive levels differ by "
            f"{[c['rms_diff'] for c in summary['convergence'][:-1]]}; build it with more levels or finer sizes")
    field = read_field(folder / f"level_{summary['reference_level']}")
    return Reference(f"{summary['model']} body-fitted (level {summary['reference_level']})", summary, field)
