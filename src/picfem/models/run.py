"""One model run, end to end: build, project viscosity, solve, recover stress, measure errors."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from .. import __version__
from ..analysis.errors import ErrorRule, compute_errors
from ..recovery import recover
from ..stokes import discretise, solve_stokes
from ..viscosity import project_viscosity, resolve_scheme
from .base import get_model

__all__ = ["RunResult", "run_model", "build_problem"]


@dataclass
class RunResult:
    """What a run produced.

    Attributes
    ----------
    summary : dict
        The JSON-ready report (``picfem run ... --json`` prints it).
    problem : Problem
    solution : StokesSolution
    stress_nodes : (n_dof_nodes, 3) ndarray or None
        Recovered ``[tau_xx, tau_yy, tau_xy]``; ``None`` for ``recovery="none"``.
    swarm : Swarm or None
    """

    summary: dict
    problem: object
    solution: object
    stress_nodes: np.ndarray | None
    swarm: object = None
    extra: dict = field(default_factory=dict)


def build_problem(model: str, *, element: str = "Q1", n=None, param: float | None = None,
                  interface: float | None = None, **model_options):
    """The :class:`~picfem.models.base.Problem` of a named model.

    ``model_options`` go to the model's builder (``reference=True`` for the
    shear zone, ``faults=path`` for the fault network).
    """
    spec = get_model(model)
    if n is None:
        n = spec.default_n.get(element)
    kwargs = {"element": element, "n": n, "interface": interface, **model_options}
    if spec.param is not None:
        kwargs[spec.param] = param
    elif param is not None:
        raise ValueError(f"model {model!r} has no ensemble parameter")
    return spec.build(**kwargs)


def run_model(
    model: str,
    *,
    element: str = "Q1",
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
) -> RunResult:
    """Run one model.

    Parameters
    ----------
    model : str
        ``simple-shear``, ``simple-shear-distorted``, ``solcx`` (see
        :func:`picfem.models.model_names`).
    element : {"Q1", "Q2"}
    n : int, optional
        Cells per side; 33 (Q1) or 17 (Q2) by default.
    param : float, optional
        The model's ensemble parameter (alpha, beta or gamma).
    interface : float, optional
        The interface position itself, overriding ``param``.
    viscosity : str
        Pre-processing scheme by the paper's name (``exact``, ``Direct``,
        ``Node``, ``Element``, ``Gauss-Hm2``, ...).
    recovery : {"nodal", "l2", "spr", "none"}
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
    """
    t0 = time.perf_counter()
    spec_v, _ = resolve_scheme(viscosity)
    from ..recovery import recovery_names

    if recovery not in recovery_names():
        raise ValueError(f"unknown recovery {recovery!r}; expected one of {recovery_names()}")
    problem = build_problem(model, element=element, n=n, param=param, interface=interface, **(model_options or {}))
    disc = discretise(problem.mesh, quadrature=quadrature)
    _ = disc.qp
    swarm = None
    if spec_v.needs_particles:
        from ..particles import make_swarm

        swarm = make_swarm(problem, ppc=ppc, layout=layout, seed=seed)
    t1 = time.perf_counter()
    eta_qp = project_viscosity(viscosity, disc, problem, swarm, **(scheme_options or {}))
    t2 = time.perf_counter()
    f_qp = None
    if problem.body_force is not None:
        f_qp = problem.body_force(disc.qp.x.reshape(-1, 2)).reshape(disc.mesh.n_cells, disc.n_qp, 2)
    sol = solve_stokes(disc, eta_qp, problem.bcs, body_force_qp=f_qp, solver=solver,
                       normalise_pressure=problem.normalise_pressure)
    t3 = time.perf_counter()
    stress = recover(sol, recovery)
    t4 = time.perf_counter()
    errors = None
    if problem.exact is not None:
        errors = compute_errors(sol, problem.exact, stress, rule=error_rule or ErrorRule())
    t5 = time.perf_counter()

    if swarm is not None:
        mixed = int(swarm.mixed_cells().sum())
    else:  # cells whose quadrature points see more than one viscosity
        mixed = int(np.count_nonzero(eta_qp.min(axis=1) != eta_qp.max(axis=1)))
    summary = {
        "model": problem.model,
        "element": disc.element_name,
        "n": int(problem.mesh.shape[0]),
        **({"reference": True} if problem.parameters.get("reference") else {}),
        "shape": list(problem.mesh.shape),
        **{k: float(v) for k, v in problem.parameters.items() if k in ("alpha", "beta", "gamma")},
        "interface": problem.interface,
        "viscosity": viscosity,
        "recovery": recovery,
        "quadrature": int(round(np.sqrt(disc.n_qp))),
        "n_dofs": int(disc.n_dofs),
        "div_residual": sol.div_residual,
        "solver_iterations": sol.iterations,
        "ppc": ppc if swarm is not None else None,
        "layout": layout if swarm is not None else None,
        "seed": seed if swarm is not None else None,
        "n_particles": int(swarm.n_particles) if swarm is not None else None,
        "n_mixed_cells": mixed,
        "errors": errors,
        "units": {k: v for k, v in problem.units.items() if isinstance(v, str)} or None,
        "tips": None if problem.tips is None else problem.tips.tolist(),
        "timings": {
            "setup": t1 - t0,
            "project": t2 - t1,
            "assemble": sol.timings["assemble"],
            "solve": sol.timings["solve"],
            "recover": t4 - t3,
            "errors": t5 - t4,
            "total": t5 - t0,
        },
        "version": __version__,
    }
    return RunResult(summary=summary, problem=problem, solution=sol, stress_nodes=stress, swarm=swarm)
