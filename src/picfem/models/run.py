"""One model run, end to end: build, project viscosity, solve, recover stress, measure errors."""

from __future__ import annotations

import contextlib
import os
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np

from .. import __version__
from ..cut.scores import ReconstructionError
from ..measures.errors import ErrorEvaluator, ErrorRule
from ..recovery import StressField, recover
from ..stokes import discretise
from ..stokes.discretisation import DEFAULT_QUADRATURE, PAIRS, pair_name
from ..stokes.errors import SolveNotConvergedError
from ..stokes.linsolve import warm_up
from ..stokes.modes import IncompatibleBoundaryError
from .memory import check_memory, estimate_peak_bytes
from .base import ENSEMBLE_PARAMETERS, Problem, get_model
from .pipeline import Pipeline, check_names, interface_error

__all__ = ["RunResult", "RunContext", "run_model", "build_problem", "prepare_run", "run_prepared",
           "run_recoveries", "FAILURES"]

#: The errors that make one run fail without making its inputs wrong: the solve did not converge, the
#: boundary data are incompatible, or the Cut scheme's reconstruction loses a material thinner than it
#: resolves. They carry ``summary``, the failed run's report (``converged: false``).
FAILURES = (SolveNotConvergedError, IncompatibleBoundaryError, ReconstructionError)


@dataclass
class RunResult:
    """What a run produced.

    Attributes
    ----------
    summary : dict
        The JSON-ready report (``picfem run ... --json`` prints it).
    problem : Problem
    solution : StokesSolution
    stress : StressField or None
        Recovered ``[tau_xx, tau_yy, tau_xy]`` (:class:`~picfem.recovery.StressField`): per node, or per
        cell's node for ``recovery="sides"`` (two-valued on an interface); ``None`` for ``recovery="none"``.
    swarm : Swarm or None
    """

    summary: dict
    problem: object
    solution: object
    stress: StressField | None
    swarm: object = None
    extra: dict = field(default_factory=dict)

    @property
    def stress_nodes(self) -> np.ndarray | None:
        """The recovered stress's values: ``(n_dof_nodes, 3)``, or ``(n_cells, n_cell_nodes, 3)`` per side."""
        return None if self.stress is None else self.stress.values


def build_problem(model: str, *, element: str = "Q1", n=None, param: float | None = None,
                  interface: float | None = None, **model_options):
    """The :class:`~picfem.models.base.Problem` of a named model.

    ``model_options`` go to the model's builder (``reference=True`` for the
    shear zone, ``faults=path`` for the fault network).
    """
    spec = get_model(model)
    if n is None:
        from ..fem.elements import element_by_name

        n = spec.default_n.get(element, spec.default_n.get(element_by_name(element).name))
    kwargs = {"element": element, "n": n, "interface": interface, **model_options}
    if spec.param is not None:
        kwargs[spec.param] = param
    elif param is not None:
        raise ValueError(f"model {model!r} has no ensemble parameter")
    return spec.build(**kwargs)


@dataclass(eq=False)
class RunContext:
    """What the runs of one model instance share, built once for all of them.

    A study runs every scheme and recovery on the same model instance (model,
    element, N, ensemble member, particles); the mesh, its quadrature
    geometry and matrix pattern, the swarm and the error rule with its exact
    fields are the same for all of those runs. :func:`prepare_run` makes one,
    :func:`run_prepared` runs on it; :func:`run_model` is the two in one.

    Attributes
    ----------
    problem : Problem
    disc : Discretisation
    ppc, layout, seed
        The swarm's particles per cell, layout and seed.
    error_rule : ErrorRule
    memory_estimate : int or None
        Estimated peak memory of a run, bytes (:mod:`picfem.models.memory`).
    """

    problem: object
    disc: object
    ppc: int = 32
    layout: str = "spacefiller"
    seed: int = 0
    error_rule: ErrorRule = field(default_factory=ErrorRule)
    memory_estimate: int | None = None
    _swarm: object = None
    _errors: object = None

    def swarm(self):
        """The swarm, made on first use."""
        if self._swarm is None:
            from ..particles import make_swarm

            self._swarm = make_swarm(self.problem, ppc=self.ppc, layout=self.layout, seed=self.seed)
        return self._swarm

    def error_evaluator(self):
        """The error rule with the exact fields at its points (``None`` without an exact solution)."""
        if self._errors is None and self.problem.exact is not None:
            self._errors = ErrorEvaluator(self.problem.mesh, self.problem.exact, self.error_rule,
                                          refine=self.problem.viscosity_at is None)
        return self._errors


def prepare_run(model, *, element: str | None = None, n=None, param: float | None = None,
                interface: float | None = None, ppc: int = 32, layout: str = "spacefiller", seed: int = 0,
                quadrature: int | None = None, error_rule: ErrorRule | None = None,
                model_options: dict | None = None, discretisations: dict | None = None,
                particles: bool = True, force: bool = False) -> RunContext:
    """The :class:`RunContext` of one model instance (arguments as for :func:`run_model`).

    ``discretisations``, a dict the caller keeps, lets instances whose meshes
    are identical (ensemble members that move only the interface) share one
    discretisation, with its quadrature geometry and matrix patterns.
    ``particles`` says whether the runs will need the swarm (for the memory
    estimate, checked before anything large is built unless ``force``).

    Raises
    ------
    ValueError
        For particles per cell that are not a whole number >= 1, an unknown layout or a negative seed.
    MemoryError
        When the estimated peak memory exceeds the memory available.
    """
    check_particle_options(ppc, layout, seed)
    if isinstance(model, Problem):
        if n is not None or param is not None or interface is not None or model_options:
            raise ValueError("a model given as a Problem carries its own mesh and parameters: "
                             "pass neither n, param, interface nor model options")
        problem = model
    else:
        # a first estimate from the cells asked for, before the mesh is made: a mesh too big to run is
        # refused before it takes the memory (the estimate of the mesh as built follows below)
        shape = _requested_shape(model, element or "Q1", n)
        if shape is not None:
            degree = PAIRS[element or "Q1"][0] if (element or "Q1") in PAIRS else 1
            q0 = quadrature or DEFAULT_QUADRATURE[degree]
            check_memory(estimate_peak_bytes(shape[0] * shape[1], degree, n_qp=q0 * q0, ppc=ppc if particles else 0),
                         what=f"{model} on {shape[0]} x {shape[1]} {'Q1' if degree == 1 else 'Q2'} cells", force=force)
        problem = build_problem(model, element=element or "Q1", n=n, param=param, interface=interface,
                                **(model_options or {}))
    mesh = problem.mesh
    q = quadrature or DEFAULT_QUADRATURE[mesh.degree]
    pair = element_pair(problem, element)
    # Q2-Q1 factorises the pressure too: about one unknown per cell corner
    n_unknowns = 2 * mesh.n_dof_nodes + (mesh.n_dof_nodes // 4 if PAIRS[pair][1] == "Q1" else 0)
    estimate = estimate_peak_bytes(mesh.n_cells, mesh.degree, n_qp=q * q, ppc=ppc if particles else 0,
                                   n_unknowns=n_unknowns, uniform=mesh.uniform_cells)
    check_memory(estimate, what=f"{model} on {mesh.shape[0]} x {mesh.shape[1]} {mesh.element.name} cells",
                 force=force)
    disc = None
    if discretisations is not None:
        key = (pair, *_mesh_key(problem.mesh, quadrature))
        disc = discretisations.get(key)
    if disc is None:
        disc = discretise(problem.mesh, quadrature=quadrature, element=pair)
        if discretisations is not None:
            discretisations.clear()  # one mesh at a time: a study sends cases grouped by mesh
            discretisations[key] = disc
    return RunContext(problem, disc, ppc, layout, seed, error_rule or ErrorRule(), estimate)


def check_particle_options(ppc, layout, seed) -> None:
    """Refuse particles per cell below 1 (or not whole), an unknown layout and a seed that is not a whole number >= 0."""
    from ..particles.layouts import LAYOUTS

    if isinstance(ppc, bool) or not isinstance(ppc, (int, np.integer)) or ppc < 1:
        raise ValueError(f"particles per cell (ppc) must be a whole number >= 1, got {ppc!r}")
    if layout not in LAYOUTS:
        raise ValueError(f"unknown particle layout {layout!r}; expected one of {list(LAYOUTS)}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"the seed must be a whole number >= 0, got {seed!r}")


def check_features_resolved(problem: Problem, disc, swarm=None) -> None:
    """Refuse a geometry whose feature (``problem.extra["features"]``, 1, 2, ... as ``extra["feature_at"]``
    numbers them, else as materials) no particle sees.

    Without particles (the ``exact`` scheme) the quadrature points are what must see it.
    """
    names = problem.extra.get("features")
    if not names:
        return
    # the feature painted last at each particle (or point): features may share a material
    feature_at = problem.extra.get("feature_at", problem.material_at)
    if swarm is not None:
        where, what = swarm.positions, "particle"
    else:
        where, what = disc.qp.x.reshape(-1, 2), "quadrature point"
    seen = np.bincount(np.asarray(feature_at(where), dtype=np.int64), minlength=len(names) + 1)
    for k, name in enumerate(names, start=1):
        if seen[k] == 0:
            dx, dy = problem.mesh.cell_size
            more = "more cells or particles per cell (--ppc)" if swarm is not None else "more cells"
            raise ValueError(f"{name} holds no {what}: it is thinner than the {what}s resolve (cells of "
                             f"{dx:.3g} x {dy:.3g}), lies outside the box, or later features paint over it; "
                             f"use {more}, or leave it out")


def _requested_shape(model: str, element: str, n) -> tuple[int, int] | None:
    """The ``(nx, ny)`` cells that ``n`` asks of a named model, as its builder will read it (``None``: unknown)."""
    from .base import mesh_shape

    spec = get_model(model)
    default = spec.default_n.get(element, spec.default_n.get("Q1"))
    if default is None:
        return None
    default = tuple(default) if isinstance(default, (tuple, list)) else (int(default), int(default))
    try:
        return mesh_shape(n, default)
    except (ValueError, TypeError):
        return None  # the builder says what is wrong with it


def element_pair(problem: Problem, element: str | None) -> str:
    """The element pair a run of ``problem`` uses: the one asked for, which must agree with the model's.

    Raises
    ------
    ValueError
        For an unknown pair, one that conflicts with the pair the model was defined with, or one
        whose velocity degree is not the mesh's.
    """
    if element is not None and element not in PAIRS:
        raise ValueError(f"unknown element {element!r}; expected one of {list(PAIRS)}")
    own = problem.element
    if element is None:
        return own or pair_name(None, problem.mesh.degree)
    if own is not None and own != element:
        raise ValueError(f"model {problem.model!r} was defined with element {own!r}, and the run asks for "
                         f"{element!r}: define the model with element={element!r}, or leave the run's element out")
    if PAIRS[element][0] != problem.mesh.degree:
        raise ValueError(f"element {element!r} needs a mesh of degree {PAIRS[element][0]}; model "
                         f"{problem.model!r} has a mesh of degree {problem.mesh.degree}")
    return element


def _mesh_key(mesh, quadrature) -> tuple:
    import hashlib

    h = hashlib.blake2b(mesh.nodes.tobytes(), digest_size=16)
    h.update(mesh.cells.tobytes())
    return (mesh.degree, mesh.n_cells, bool(mesh.periodic_x), quadrature, h.hexdigest())


def run_model(
    model,
    *,
    element: str | None = None,
    n: int | None = None,
    param: float | None = None,
    interface: float | None = None,
    viscosity: str = "exact",
    recovery: str = "nodal",
    ppc: int = 32,
    layout: str = "spacefiller",
    seed: int = 0,
    quadrature: int | None = None,
    solver: str = "auto",
    error_rule: ErrorRule | None = None,
    scheme_options: dict | None = None,
    model_options: dict | None = None,
    averaging: str = "none",
    pressure_normalisation: str | None = None,
    force: bool = False,
) -> RunResult:
    """Run one model.

    Parameters
    ----------
    model : str or Problem
        A registered model's name (``simple-shear``, ``simple-shear-distorted``,
        ``solcx``, ``inclusion``, ``inclusion-weak``, ``solkz``, ``shear-zone``,
        ``fault-network``, ``geometry`` or one of your own: see
        :func:`picfem.models.model_names`), or a model defined with
        :func:`picfem.models.define_model`.
    element : {"Q1", "Q2", "Q2-Q1"}, optional
        The element pair: Q1/dQ0, Q2/dPc1 (the paper's) or Q2-Q1 Taylor-Hood
        (continuous bilinear pressure, ASPECT's default). ``Q1`` for a named model by
        default; a Problem runs with the pair it was defined with, and asking for another
        is an error.
    n : int, optional
        Cells per side; 33 (Q1) or 17 (Q2, Q2-Q1) by default.
    param : float, optional
        The model's ensemble parameter (alpha, beta or gamma).
    interface : float, optional
        The interface position itself, overriding ``param``.
    viscosity : str
        Pre-processing scheme by the paper's name (``exact``, ``Direct``,
        ``Node``, ``Element``, ``Gauss-Hm2``, ...).
    recovery : {"nodal", "l2", "spr", "sides", "none"}
        Stress recovery; ``sides`` averages per material side (two values on an interface).
    ppc, layout, seed
        Particles per cell, their layout in each cell and the random seed
        (particle schemes only).
    quadrature : int, optional
        Gauss points per axis (3 for Q1, 5 for Q2 by default).
    solver : str
        Linear solver back-end.
    error_rule : ErrorRule, optional
    scheme_options : dict, optional
        Extra options for the viscosity scheme.
    model_options : dict, optional
        Extra options for the model (``reference``, ``faults``).
    averaging : str
        Cell-wise averaging of the scheme's quadrature-point viscosity, as
        ASPECT's material averaging: ``none`` (default), ``arithmetic``,
        ``harmonic``, ``geometric``, ``pick-largest`` or ``project-q1`` (see
        :mod:`picfem.viscosity.averaging`).
    pressure_normalisation : {"volume", "surface"}, optional
        Where the model fixes the pressure only up to a constant: zero mean
        over the domain (``volume``, the default) or over the top boundary
        (``surface``, ASPECT's default). An error on a model whose boundaries
        fix the pressure.
    force : bool
        Run even where the estimated peak memory exceeds the memory available.

    Raises
    ------
    MemoryError
        When the estimated peak memory exceeds the memory available (and not ``force``).
    """
    t0 = time.perf_counter()
    spec = check_names(viscosity, recovery, averaging)
    with numpy_blas_on_one_thread():
        ctx = prepare_run(model, element=element, n=n, param=param, interface=interface, ppc=ppc, layout=layout,
                          seed=seed, quadrature=quadrature, error_rule=error_rule, model_options=model_options,
                          particles=spec.needs_particles, force=force)
        return run_prepared(ctx, viscosity=viscosity, recovery=recovery, solver=solver,
                            scheme_options=scheme_options, averaging=averaging,
                            pressure_normalisation=pressure_normalisation, started=t0, single=True)


@contextlib.contextmanager
def numpy_blas_on_one_thread():
    """NumPy's OpenBLAS on one thread for what runs inside (unless ``OPENBLAS_NUM_THREADS`` says otherwise).

    OpenBLAS's idle threads spin after every call, on the core that a single run gives to its
    error rule's thread and to PARDISO (MKL, whose threads this leaves alone); the matrix products
    here are small. Measured on the 2-core machine, ``picfem run solcx --n 133 --viscosity exact``
    took 1.10 s of CPU time and 0.67 s of wall time with OpenBLAS's two threads, 0.74 s and 0.61 s
    with one (medians of 15 alternating pairs).
    """
    if os.environ.get("OPENBLAS_NUM_THREADS"):  # the user's choice, or the command line's (set before NumPy loaded)
        yield
        return
    from threadpoolctl import ThreadpoolController

    with ThreadpoolController().select(internal_api="openblas").limit(limits=1):
        yield


def run_prepared(ctx: RunContext, *, viscosity: str = "exact", recovery: str = "nodal", solver: str = "auto",
                 scheme_options: dict | None = None, averaging: str = "none",
                 pressure_normalisation: str | None = None, started: float | None = None,
                 single: bool = False) -> RunResult:
    """Run one scheme and recovery on a prepared model instance (see :class:`RunContext`).

    ``single``: the only run on this instance (what :func:`run_model` does). The error rule is then
    built on a second thread while the particles are made and the system solved (a single run has
    the cores to itself; a study's workers share them already), and the system is assembled and
    factorised the quicker way for one solve (``solve_stokes(..., one_off=True)``).
    """
    return run_recoveries(ctx, viscosity=viscosity, recoveries=[recovery], solver=solver,
                          scheme_options=scheme_options, averaging=averaging,
                          pressure_normalisation=pressure_normalisation, started=started, single=single)[0]


def run_recoveries(ctx: RunContext, *, viscosity: str = "exact", recoveries=("nodal",), solver: str = "auto",
                   scheme_options: dict | None = None, averaging: str = "none",
                   pressure_normalisation: str | None = None, started: float | None = None,
                   single: bool = False) -> list[RunResult]:
    """One scheme on a prepared model instance, its solution recovered each way in ``recoveries``.

    The solution does not depend on the recovery: the particles' projection (or the mesh's fit) and
    the solve are done once and shared (one :class:`~picfem.models.pipeline.Pipeline` solve); the first
    result carries their timings, the others zeros there and ``"solve_shared": true``. Arguments as for
    :func:`run_prepared`.
    """
    recoveries = list(recoveries)
    if not recoveries:
        raise ValueError("run_recoveries needs at least one recovery")
    t0 = time.perf_counter() if started is None else started
    for r in recoveries:
        check_names(viscosity, r, averaging)
    pipe = Pipeline(ctx, viscosity=viscosity, scheme_options=scheme_options, averaging=averaging, solver=solver,
                    pressure_normalisation=pressure_normalisation, one_off=single)
    problem = ctx.problem
    pool, done = None, False

    def aside(build):
        # the error rule (the exact fields at its points) needs nothing of the solve: built on a
        # second thread meanwhile (NumPy and PARDISO release the GIL; the solve's PARDISO runs on
        # one thread below 10^5 unknowns); the returned callable waits for it
        nonlocal pool
        pool = ThreadPoolExecutor(1, thread_name_prefix="picfem-errors")
        return pool.submit(build).result

    try:
        evaluate = ctx.error_evaluator
        if single and not pipe.moves_mesh and ctx._errors is None and problem.exact is not None:
            def build():
                warm_up(solver)  # MKL's kernels load here, not in the solve's first factorisation
                return ctx.error_evaluator()

            evaluate = aside(build)
        _ = ctx.disc.qp
        swarm = ctx.swarm() if pipe.needs_particles else None
        check_features_resolved(problem, ctx.disc, swarm)
        placement = pipe.place(swarm)  # Fitted: the solve's mesh follows the particles' interface
        if placement.fit is not None:
            evaluate = placement.error_evaluator(ctx)
            if single and problem.exact is not None:
                evaluate = aside(evaluate)
        results = _solve_recover_measure(ctx, pipe, placement, evaluate, t0, recoveries)
        done = True
        return results
    finally:
        if pool is not None:  # its thread has finished unless the run failed first: then not waited for
            pool.shutdown(wait=done, cancel_futures=True)


def _ranges(sol, stress) -> dict:
    """The fields' sizes, in model units: the largest speed, the cell pressures' range, the largest second
    invariant ``sqrt(tau_xx^2/2 + tau_yy^2/2 + tau_xy^2)`` of the recovered stress (of the raw one without)."""
    if stress is not None:
        s = stress.at_dof_nodes()
        s_ii = np.sqrt(0.5 * (s[:, 0] ** 2 + s[:, 1] ** 2) + s[:, 2] ** 2)
    else:
        t = sol.stress_qp()
        s_ii = np.sqrt(0.5 * (t[..., 0, 0] ** 2 + t[..., 1, 1] ** 2) + t[..., 0, 1] ** 2)
    p = sol.cell_pressure()
    return {"speed_max": float(np.linalg.norm(sol.velocity, axis=1).max()), "pressure_min": float(p.min()),
            "pressure_max": float(p.max()), "stress_II_max": float(s_ii.max())}


def _identity(ctx, pipe, placement, recovery) -> dict:
    """What names a run, in every report of it, failed or not."""
    problem, disc, swarm = placement.problem, placement.disc, placement.swarm
    return {
        "model": problem.model,
        "element": disc.element_name,
        "n": int(problem.mesh.shape[0]),
        **({"reference": True} if problem.parameters.get("reference") else {}),
        "shape": list(problem.mesh.shape),
        **{k: float(v) for k, v in problem.parameters.items() if k in ENSEMBLE_PARAMETERS + ("contrast", "B")},
        "interface": problem.interface,
        "viscosity": pipe.viscosity,
        "viscosity_used": "Direct" if placement.fallback is not None else pipe.viscosity,
        "scheme_options": dict(pipe.scheme_options) or None,  # as given (--scheme-option): what ran
        "averaging": pipe.averaging,
        "recovery": recovery,
        "pressure_normalisation": pipe.how or None,
        "quadrature": int(round(np.sqrt(disc.n_qp))),
        "n_dofs": int(disc.n_dofs),
        "ppc": ctx.ppc if swarm is not None else None,
        "layout": ctx.layout if swarm is not None else None,
        "seed": ctx.seed if swarm is not None else None,
    }


def _solve_recover_measure(ctx, pipe, placement, evaluate, t0, recoveries) -> list[RunResult]:
    t1 = time.perf_counter()
    try:
        solved = pipe.solve(placement)
    except FAILURES as exc:
        exc.summaries = [{**_identity(ctx, pipe, placement, r), "converged": False, "failure": str(exc),
                          "div_residual": getattr(exc, "div_residual", None),
                          "solver_iterations": getattr(exc, "iterations", None), "errors": None,
                          "timings": {"total": time.perf_counter() - t0}, "version": __version__}
                         for r in recoveries]
        exc.summary = exc.summaries[0]
        raise
    t3 = time.perf_counter()
    sol, fit, swarm, problem = solved.solution, placement.fit, placement.swarm, placement.problem
    mixed = solved.n_mixed_cells
    results = []
    for i, recovery in enumerate(recoveries):
        first = i == 0
        t3 = t3 if first else time.perf_counter()
        if placement.cut is not None:  # Cut: its own pieces' stress, raw or averaged per (node, material)
            stress = None if recovery == "none" else sol.recover_nodal()
        else:
            stress = StressField.of(recover(sol, recovery), sol.disc.mesh)
        t4 = time.perf_counter()
        if first:  # built (or waited for) once: the later recoveries use the same rule
            evaluator = evaluate()
        errors = None if evaluator is None else evaluator(sol, stress)
        t5 = time.perf_counter()
        summary = {
            **_identity(ctx, pipe, placement, recovery),
            "converged": True,
            "div_residual": sol.div_residual,
            "solver_iterations": sol.iterations,
            "pressure_modes": sol.pressure_modes,
            "n_particles": int(swarm.n_particles) if swarm is not None else None,
            "n_mixed_cells": mixed,
            "memory_estimate_bytes": ctx.memory_estimate,
            **({"fit": {"vertices_moved": fit.n_moved, "moves_undone": fit.n_undone, "cut_cells": int(len(fit.cut_cells))}}
               if fit is not None else {}),
            **({"fit": {"fallback": placement.fallback}} if placement.fallback is not None else {}),
            **({"cut": {"cut_cells": sol.info["cut_cells"], "pieces": sol.info["pieces"],
                        "unknowns": sol.info["velocity_unknowns"] + sol.info["pressure_unknowns"],
                        "solver": sol.info["solver"], "iterations": sol.info["iterations"],
                        **placement.cut.reconstruction}}
               if placement.cut is not None else {}),
            **({"interface_error": interface_error(placement)} if fit is not None or placement.cut is not None
               else {}),
            "ranges": _ranges(sol, stress),
            "errors": errors,
            "error_measure": "per-side" if getattr(evaluator, "cell_region", None) is not None else "standard",
            "units": {k: v for k, v in problem.units.items() if isinstance(v, str)} or None,
            "tips": None if problem.tips is None else problem.tips.tolist(),
            **({} if first else {"solve_shared": True}),
            "timings": {
                "setup": t1 - t0 if first else 0.0,
                "project": solved.timings["project"] if first else 0.0,
                "assemble": sol.timings["assemble"] if first else 0.0,
                "solve": sol.timings["solve"] if first else 0.0,
                "analyse": sol.timings.get("analyse", 0.0) if first else 0.0,
                "factorise": sol.timings.get("factorise", 0.0) if first else 0.0,
                "recover": t4 - t3,
                "errors": t5 - t4,
                "total": t5 - (t0 if first else t3),
            },
            "version": __version__,
        }
        results.append(RunResult(summary=summary, problem=problem, solution=sol, stress=stress, swarm=swarm))
    return results
