"""``Cut``, the cut finite element method as a run's scheme: the particles' materials, reconstructed, cut the
unmoved mesh's cells into pieces, and :func:`picfem.cut.solve_cut` solves on them.

Named among the viscosity schemes (``--viscosity Cut``, :mod:`picfem.viscosity.cut`) so that it runs, and
is measured, beside them; its options (``--scheme-option NAME=VALUE``) are :data:`OPTIONS`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from .geometry import CutGeometry, cut_geometry
from .scores import particle_scores, region_scores

__all__ = ["OPTIONS", "CutPlacement", "place_cut", "check_options"]

#: The scheme's options: name -> (description, kind).
OPTIONS = {
    "sigma": ("the reconstruction's smoothing width in cells (default max(1, N^(1/3) / 2))", float),
    "curvature": ("1 to correct the smoothed interface for its curvature (default), 0 not to", int),
    "k": ("sub-squares per axis of a cut cell (default 4; 8 where the reconstruction takes quarter-cell bins "
          "for a material thinner than its smoothing, and with exact_shapes)", int),
    "penalty": ("Nitsche's penalty, times the degree squared (default 8)", float),
    "gamma_u": ("the velocity's ghost penalty (default 0.05)", float),
    "gamma_p": ("the pressure's ghost penalty (default 0.05)", float),
    "exact_shapes": ("1 to cut along the model's own shapes (its regions) instead of the particles' "
                     "reconstruction: the discretisation's error alone, the reconstruction's share of a run's "
                     "taken out (not in evolve, where the shapes do not move); 0, the default, reconstructs", int),
    "shear_free": ("1 for the recovered stress to take the zero tangential traction of the sides whose "
                   "tangential velocity is free (sigma_xy = 0 there: the default), 0 not to", int),
}
_GEOMETRY = ("sigma", "curvature", "k", "exact_shapes")
#: Sub-squares per axis of a cut cell: the default, and where a zone may be thinner than half a cell (the
#: reconstruction's quarter-cell bins, or the exact shapes). The sub-grid's linear triangles interpolate the
#: scores, so a zone a sub-square or two thick loses its shape in them: the paper's zone (0.43 cells thick at
#: 134 x 33, member 0.1) on its exact shapes was 0.012 (Q1) and 0.054 (Q2) a cell away with 4, 2e-9 and 5e-9
#: with 8; from the particles 7.3 -> 2.9 (Q1) and 30 -> 13 (Q2), 16 no better, each doubling the geometry's
#: time.
SUB_SQUARES, SUB_SQUARES_THIN = 4, 8


def check_options(options: dict) -> dict:
    """The options as numbers, after checking their names and values.

    Raises
    ------
    ValueError
        For an unknown option, or a value that is not a positive number (``curvature``, ``shear_free``,
        ``exact_shapes``: 0 or 1; ``gamma_*`` may be 0); ``sigma`` or ``curvature`` with ``exact_shapes``.
    """
    out = {}
    for name, value in (options or {}).items():
        if name not in OPTIONS:
            raise ValueError(f"viscosity scheme 'Cut' has no option {name!r}; its options: {sorted(OPTIONS)}")
        kind = OPTIONS[name][1]
        try:
            v = kind(float(value)) if kind is int else float(value)
        except (TypeError, ValueError):
            raise ValueError(f"Cut's option {name}={value!r} is not a number") from None
        if kind is int and float(value) != v:
            raise ValueError(f"Cut's option {name}={value!r} must be a whole number")
        switch = name in ("curvature", "shear_free", "exact_shapes")
        ok = (v in (0, 1)) if switch else (v >= 0 if name.startswith("gamma") else v > 0)
        if not (np.isfinite(v) and ok):
            expected = "0 or 1" if switch else "a number >= 0" if name.startswith("gamma") else \
                "a positive number"
            raise ValueError(f"Cut's option {name}={value!r}: expected {expected}")
        out[name] = v
    unused = sorted(k for k in ("sigma", "curvature") if k in out)
    if out.get("exact_shapes") and unused:
        raise ValueError(f"Cut's option(s) {unused} shape the particles' reconstruction, which exact_shapes=1 "
                         "replaces: give one or the other")
    return out


@dataclass(eq=False)
class CutPlacement:
    """The pieces a cut run solves on: the geometry, the scores it was cut with, its timing, and what the
    reconstruction did (``bins_per_cell``, ``thin_materials``: see :func:`picfem.cut.particle_scores`)."""

    geometry: CutGeometry
    scores: object
    seconds: float
    reconstruction: dict


def place_cut(problem, disc, swarm, options: dict) -> CutPlacement:
    """The particles' materials reconstructed (:func:`picfem.cut.particle_scores`) and the mesh's cells cut.

    Raises
    ------
    ValueError
        For a model with a viscosity field instead of materials (there is no interface to cut along).
    ReconstructionError
        For a material thinner than the reconstruction resolves.
    ValueError
        With ``exact_shapes``, for a model without shapes of its materials.
    """
    if problem.viscosity_at is not None:
        raise ValueError(f"model {problem.model!r} has a viscosity field, not materials: the Cut scheme needs "
                         "materials with interfaces between them (use Direct or a Gauss scheme)")
    t0 = time.perf_counter()
    if options.get("exact_shapes") and not problem.info.regions:
        raise ValueError(f"model {problem.model!r} has no shapes of its materials (regions): Cut's exact_shapes=1 "
                         "needs them; leave it 0 to reconstruct the particles' interfaces")
    n_materials = max(len(problem.material_viscosity), int(swarm.material.max()) + 1)
    if options.get("exact_shapes"):
        scores = region_scores(problem.info.regions, problem.mesh.bounds, n_materials)
        report = {"shapes": "exact"}
    else:
        area = disc.qp.dV.sum(axis=1)  # each particle stands for its cell's area over its cell's particles
        weights = (area / np.maximum(swarm.counts, 1))[swarm.cell]
        report = {}
        scores = particle_scores(problem.mesh, swarm.positions, swarm.material, n_materials,
                                 sigma=options.get("sigma"), weights=weights,
                                 curvature=bool(options.get("curvature", 1)), report=report)
    k = options.get("k")
    if k is None:
        k = SUB_SQUARES_THIN if options.get("exact_shapes") or report.get("bins_per_cell", 1) > 1 else SUB_SQUARES
    report["sub_squares"] = int(k)
    geometry = cut_geometry(problem.mesh, scores, k=int(k))
    return CutPlacement(geometry, scores, time.perf_counter() - t0, report)


def solver_options(options: dict) -> dict:
    """The options that go to :func:`picfem.cut.solve_cut`."""
    return {k: v for k, v in options.items() if k not in _GEOMETRY}
