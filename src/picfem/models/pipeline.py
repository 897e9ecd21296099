"""One solve, step by step: the pipeline that a single run, a study and every time step of an evolution share.

    prepare (RunContext)  ->  place (Fitted moves the mesh onto the particles' interface)
                          ->  project (the scheme's viscosity at the quadrature points, averaged)
                          ->  solve   ->  recover  ->  measure

:class:`Pipeline` holds what one scheme needs (its name and options, the averaging, the solver and
the pressure normalisation) and does the first three steps; :func:`picfem.models.run_recoveries`
recovers and measures what it solved, :func:`picfem.evolve.evolve` adds what time adds (advection,
population control, history, checkpoints) around the same :meth:`Pipeline.solve`.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from dataclasses import dataclass, field

import numpy as np

from ..measures.errors import ErrorEvaluator
from ..stokes import solve_stokes
from ..viscosity import project_viscosity, resolve_scheme
from ..viscosity.averaging import average_viscosity
from .base import Problem

__all__ = ["Pipeline", "Placement", "Solved", "check_names", "pressure_normalisation_for", "CUT_RECOVERIES"]

#: The recoveries of the Cut scheme's stress: raw, or averaged to each (node, material) pair.
CUT_RECOVERIES = ("none", "nodal", "sides")

log = logging.getLogger(__name__)


def check_names(viscosity: str, recovery: str = "nodal", averaging: str = "none"):
    """The viscosity scheme's spec, after checking the scheme, recovery and averaging names.

    Raises
    ------
    ValueError
        For a name that is none of the known ones (listing them).
    """
    from ..recovery import recovery_names
    from ..viscosity.averaging import AVERAGING

    spec, _ = resolve_scheme(viscosity)
    if recovery not in recovery_names():
        raise ValueError(f"unknown recovery {recovery!r}; expected one of {recovery_names()}")
    if spec.cut and recovery not in CUT_RECOVERIES:
        raise ValueError(f"the Cut scheme recovers its stress per material piece: recovery {recovery!r} does not "
                         f"apply; expected one of {list(CUT_RECOVERIES)} (nodal and sides are one: averaging "
                         "to each node's copy of each material)")
    if spec.cut and averaging != "none":
        raise ValueError(f"the Cut scheme takes each piece's own viscosity: averaging {averaging!r} does not apply")
    if averaging not in AVERAGING:
        raise ValueError(f"unknown averaging {averaging!r}; expected one of {list(AVERAGING)}")
    return spec


def pressure_normalisation_for(problem: Problem, how: str | None) -> str | bool:
    """The solve's normalisation: ``how`` (default ``volume``) where the model leaves a constant free, else ``False``.

    Raises
    ------
    ValueError
        For an unknown name, or a normalisation asked of a model whose boundaries fix the pressure.
    """
    from ..stokes.pressure import NORMALISATIONS

    if how is not None and how not in NORMALISATIONS:
        raise ValueError(f"unknown pressure normalisation {how!r}; expected one of {list(NORMALISATIONS)}")
    if not problem.normalise_pressure:
        if how is not None:
            raise ValueError(f"model {problem.model!r} fixes the pressure through its boundaries: "
                             f"there is no constant for pressure normalisation {how!r} to fix")
        return False
    return how or "volume"


def _check_sigma(sigma):
    if sigma is None:
        return None
    try:
        sigma = float(sigma)
    except ValueError:
        sigma = float("nan")
    if not (np.isfinite(sigma) and sigma > 0):
        raise ValueError(f"Fitted's sigma (the smoothing width, in cells) must be a positive number, got {sigma!r}")
    return sigma


@dataclass(eq=False)
class Placement:
    """Where a scheme solves: the problem, discretisation and swarm on the mesh it solves on.

    Attributes
    ----------
    problem : Problem
        On the moved mesh where ``Fitted`` moved it, else the model's own.
    disc : Discretisation
    swarm : Swarm or None
        Located in that mesh (``None`` for a scheme without particles).
    fit : MeshFit or None
        The mesh's fit to the particles' interface (``Fitted`` only, and only where it moved a node).
    fallback : str or None
        Why ``Fitted`` ran ``Direct`` on the unmoved mesh instead (one material, a fit that failed or moved
        no node); ``None`` where the scheme asked for is what ran.
    cut : CutPlacement or None
        The ``Cut`` scheme's pieces (:func:`picfem.cut.scheme.place_cut`), on the unmoved mesh.
    """

    problem: Problem
    disc: object
    swarm: object
    fit: object = None
    fallback: str | None = None
    cut: object = None

    def error_evaluator(self, ctx):
        """A callable building the error rule of the mesh solved on (``None`` without an exact solution).

        On the unmoved mesh it is the context's (built once, shared by the runs of one instance). On a
        fitted mesh every point is measured against the exact field of its true material, as for every
        other method; where the exact solution has material regions the per-side measure (each cell
        against its own side's formula) is reported beside it, as ``errors.per_side``.
        """
        if self.fit is None:
            return ctx.error_evaluator
        problem = self.problem
        if problem.exact is None:
            return lambda: None
        regions = self.fit.cell_material if getattr(problem.exact, "has_regions", False) else None

        def build():
            standard = ErrorEvaluator(problem.mesh, problem.exact, ctx.error_rule, refine=problem.viscosity_at is None)
            if regions is None:
                return standard
            return _WithPerSide(standard, ErrorEvaluator(problem.mesh, problem.exact, ctx.error_rule,
                                                         refine=problem.viscosity_at is None, cell_region=regions))

        return build


def interface_error(placement: Placement) -> dict | None:
    """How far the fitted interface lies from the true one, in cells: ``{"max_cells", "rms_cells"}``.

    The fitted interface is the chain of cell edges between cells the fit gave different materials; its
    vertices and edge midpoints are measured against the exact solution's interface. ``None`` without a fit
    or an exact solution with an interface.
    """
    fit, problem = placement.fit, placement.problem
    if problem.exact is None or not getattr(problem.exact, "has_regions", False):
        return None
    if placement.cut is not None:
        return _cut_interface_error(placement)
    if fit is None:
        return None
    mesh = fit.mesh
    nx, ny = mesh.shape
    material = np.asarray(fit.cell_material)
    corners = mesh.cells[:, :4].reshape(ny, nx, 4)
    mat = material.reshape(ny, nx)
    edges = []
    across = (mat[:, :-1] != mat[:, 1:]) & (mat[:, :-1] >= 0) & (mat[:, 1:] >= 0)  # right neighbours: corners 1, 2
    edges.append(corners[:, :-1][across][:, [1, 2]])
    up = (mat[:-1] != mat[1:]) & (mat[:-1] >= 0) & (mat[1:] >= 0)  # top neighbours: corners 3, 2
    edges.append(corners[:-1][up][:, [3, 2]])
    if mesh.periodic_x:
        seam = (mat[:, -1] != mat[:, 0]) & (mat[:, -1] >= 0) & (mat[:, 0] >= 0)
        edges.append(corners[:, -1][seam][:, [1, 2]])
    e = np.concatenate(edges)
    if len(e) == 0:
        return None
    a, b = mesh.nodes[e[:, 0]], mesh.nodes[e[:, 1]]
    return _off_in_cells(mesh, problem.exact, np.concatenate([a, b, 0.5 * (a + b)]))


def _off_in_cells(mesh, exact, pts) -> dict:
    """``{"max_cells", "rms_cells"}``: the points' distances to the exact interface, in cells of the box's lattice."""
    xmin, xmax, ymin, ymax = mesh.bounds
    cell = max((xmax - xmin) / mesh.shape[0], (ymax - ymin) / mesh.shape[1])
    d = exact.interface_distance(pts) / cell
    return {"max_cells": float(d.max()), "rms_cells": float(np.sqrt(np.mean(d**2)))}


def _cut_interface_error(placement) -> dict | None:
    """:func:`interface_error` of a cut run: its interface segments' quadrature points, against the exact one."""
    from ..cut.solve import interface_points

    problem = placement.problem
    pts = interface_points(problem.mesh, placement.cut.geometry)
    return _off_in_cells(problem.mesh, problem.exact, pts) if len(pts) else None


class _WithPerSide:
    """The standard measure, with the per-side one beside it (``errors.per_side``)."""

    cell_region = None  # the standard measure's: every point against its true material

    def __init__(self, standard: ErrorEvaluator, per_side: ErrorEvaluator):
        self.standard, self.per_side = standard, per_side

    def __call__(self, sol, stress) -> dict:
        out = self.standard(sol, stress)
        side = self.per_side(sol, stress)
        out["per_side"] = {k: side[k] for k in ("rms", "rms_abs", "max", "max_normalised")}
        return out


@dataclass(eq=False)
class Solved:
    """What one solve made: a run's, or a time step's.

    Attributes
    ----------
    placement : Placement
    eta_qp : (n_cells, n_qp) ndarray
        The viscosity the solve used.
    solution : StokesSolution
    timings : dict
        Seconds: ``project`` (the scheme and its averaging), and the solve's own.
    """

    placement: Placement
    eta_qp: np.ndarray
    solution: object
    timings: dict = field(default_factory=dict)

    @property
    def n_mixed_cells(self) -> int:
        """Cells the interface still crosses: left cut by the fit, mixing particles, or seeing two viscosities
        (none for ``Cut``, which solves each cell's material pieces apart)."""
        pl = self.placement
        if pl.fit is not None:
            return int(len(pl.fit.cut_cells))
        if pl.cut is not None:  # cut cells are solved piece by piece: none is left mixed
            return 0
        if pl.swarm is not None:
            return int(pl.swarm.mixed_cells().sum())
        return int(np.count_nonzero(self.eta_qp.min(axis=1) != self.eta_qp.max(axis=1)))


class Pipeline:
    """One viscosity scheme, with its options, on one prepared model instance (a :class:`RunContext`).

    Parameters
    ----------
    ctx : RunContext
    viscosity : str
        The pre-processing scheme, by the paper's name.
    scheme_options : dict, optional
        The scheme's options (``sigma`` for Fitted, ...).
    averaging : str
        Cell-wise averaging of the scheme's viscosity (ASPECT's material averaging).
    solver : str
        Linear solver back-end.
    pressure_normalisation : str, optional
        As for :func:`picfem.models.run_model`.
    one_off : bool
        The only solve on this discretisation (a single run): assembled and factorised the quicker way.
    """

    def __init__(self, ctx, *, viscosity: str = "exact", scheme_options: dict | None = None,
                 averaging: str = "none", solver: str = "auto", pressure_normalisation: str | None = None,
                 one_off: bool = False):
        self.ctx = ctx
        self.viscosity = viscosity
        self.spec = check_names(viscosity, averaging=averaging)
        self.averaging = averaging
        self.solver = solver
        self.one_off = one_off
        self.how = pressure_normalisation_for(ctx.problem, pressure_normalisation)
        options = dict(scheme_options or {})
        if self.spec.moves_mesh:
            if "fit" in options:
                raise ValueError(f"viscosity scheme {viscosity!r} has no option 'fit'; its options: ['sigma']")
            self.sigma = _check_sigma(options.get("sigma"))
        if self.spec.cut:
            from ..cut.scheme import check_options

            options = check_options(options)
            if self.how not in (False, "volume"):
                raise ValueError(f"the Cut scheme fixes the pressure's mean over the volume; pressure normalisation "
                                 f"{self.how!r} is not offered with it")
        self.scheme_options = options

    @property
    def moves_mesh(self) -> bool:
        return self.spec.moves_mesh

    @property
    def needs_particles(self) -> bool:
        return self.spec.needs_particles

    def place(self, swarm=None) -> Placement:
        """Where this scheme solves: the model's mesh, or for ``Fitted`` the mesh moved onto ``swarm``'s interface.

        ``swarm`` defaults to the context's (made on first use) where the scheme needs particles.
        """
        ctx = self.ctx
        if swarm is None and self.spec.needs_particles:
            swarm = ctx.swarm()
        placement = Placement(ctx.problem, ctx.disc, swarm)
        if self.spec.moves_mesh:
            placement = _fit_to_particles(placement, sigma=self.sigma)
        if self.spec.cut:
            from ..cut.scheme import place_cut
            from ..cut.scores import ReconstructionError

            try:
                placement.cut = place_cut(ctx.problem, ctx.disc, swarm, self.scheme_options)
            except ReconstructionError as exc:  # a failed run, reported as such when it is solved
                placement.cut = exc
        return placement

    def body_force_qp(self, placement: Placement) -> np.ndarray | None:
        """``f`` at the quadrature points of the mesh solved on, from the model's geometry."""
        problem, disc = placement.problem, placement.disc
        if problem.body_force is None:
            return None
        return problem.body_force(disc.qp.x.reshape(-1, 2)).reshape(disc.mesh.n_cells, disc.n_qp, 2)

    def project(self, placement: Placement) -> np.ndarray:
        """The scheme's viscosity at the quadrature points of the placement, averaged as asked."""
        options = {**self.scheme_options, "fit": placement.fit} if self.spec.moves_mesh else self.scheme_options
        eta_qp = project_viscosity(self.viscosity, placement.disc, placement.problem, placement.swarm, **options)
        if self.averaging != "none":
            eta_qp = average_viscosity(eta_qp, placement.disc, self.averaging)
        return eta_qp

    def solve(self, placement: Placement, *, body_force_qp=None) -> Solved:
        """Project and solve on ``placement``; ``body_force_qp`` replaces the model's own (a time step's densities).

        For ``Cut`` the pieces' densities (the particles' materials') drive a buoyant flow, so
        ``body_force_qp`` is not used.

        Raises
        ------
        SolveNotConvergedError, IncompatibleBoundaryError
            When the solve fails (see :data:`picfem.models.run.FAILURES`).
        """
        if self.spec.cut:
            from ..cut.scheme import solver_options
            from ..cut.solve import solve_cut

            if placement.cut is None:
                raise ValueError("a Cut solve needs the placement's pieces: place() it with this pipeline")
            if isinstance(placement.cut, Exception):
                raise placement.cut
            c = placement.cut
            sol = solve_cut(placement.problem, c.geometry, c.scores, disc=placement.disc, solver=self.solver,
                            **solver_options(self.scheme_options))
            return Solved(placement, sol.eta_qp, sol, {"project": c.seconds, **sol.timings})
        t0 = time.perf_counter()
        eta_qp = self.project(placement)
        t1 = time.perf_counter()
        f_qp = self.body_force_qp(placement) if body_force_qp is None else body_force_qp
        sol = solve_stokes(placement.disc, eta_qp, placement.problem.bcs, body_force_qp=f_qp, solver=self.solver,
                           normalise_pressure=self.how, one_off=self.one_off)
        return Solved(placement, eta_qp, sol, {"project": t1 - t0, **sol.timings})


def _fallen_back(placement: Placement, reason: str) -> Placement:
    log.warning("%s: Fitted falls back to Direct on the unmoved mesh", reason)
    return dataclasses.replace(placement, fallback=reason)


def _fit_to_particles(placement: Placement, *, sigma=None) -> Placement:
    """The placement on the mesh fitted to the swarm's interface.

    No mixed cell (the mesh follows the interface already): the unmoved mesh. A fit that fails, or that
    moves no node: a logged warning, and the unmoved mesh (``Fitted`` is then ``Direct``).
    """
    from ..mesh.fit import InterfaceFitError, fit_mesh_to_particles
    from ..particles.swarm import relocate_swarm

    problem, disc, swarm = placement.problem, placement.disc, placement.swarm
    if len(np.unique(swarm.material)) < 2:  # a viscosity field or one material: no interface to follow
        return _fallen_back(placement, "the particles carry one material: there is no interface to fit")
    if not swarm.mixed_cells().any():  # the mesh follows the interface already: nothing to move
        return placement
    try:
        area = disc.qp.dV.sum(axis=1)  # each particle stands for its cell's area over its cell's particles
        weights = (area / np.maximum(swarm.counts, 1))[swarm.cell]
        fit = fit_mesh_to_particles(problem.mesh, swarm.positions, swarm.material, weights=weights, cell=swarm.cell,
                                    sigma=sigma)
    except InterfaceFitError as exc:
        return _fallen_back(placement, str(exc))
    if fit.n_moved == 0:  # mixed cells, yet nothing could move: Direct on the unmoved mesh
        return _fallen_back(placement, f"Fitted moved no node although {int(swarm.mixed_cells().sum())} cell(s) mix "
                                       "materials (an interface thinner than its smoothing, or a fit that would fold "
                                       "a cell)")
    mesh = fit.mesh
    return Placement(dataclasses.replace(problem, mesh=mesh), disc.on_moved_mesh(mesh), relocate_swarm(swarm, mesh),
                     fit)
