"""Time stepping: solve, record, move the particles, control their number, checkpoint; repeat.

Each step solves the Stokes problem with the viscosity from the particles
(any scheme of :mod:`picfem.viscosity`) and the body force ``rho g`` with the
particles' densities at the quadrature points (Direct, or another particle
scheme), records the
step in the history, moves the particles through the frozen velocity field
(:func:`~picfem.evolve.advect.advect`) and keeps every cell's population in
range (:mod:`~picfem.evolve.population`). The time step is ``courant`` times
the smallest cell size over the largest velocity, or fixed, bounded by ``max_dt`` and, if given, by
``max_change`` over vrms's rate of change over the last steps (the particles move in the flow of the step's
start: a step in which the flow grows much lags it), and never passes the end time.

A checkpoint (particles, time, step, history) is written atomically every
``checkpoint_every`` steps; the same call resumes from the last one, and
gives the same history as a run that was never interrupted.
"""

from __future__ import annotations

import csv
import json
import logging
import math
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..mesh.locate import locate_inside
from ..particles.swarm import Swarm, swarm_from_located
from .advect import INTEGRATORS, VelocityField, advect
from .population import control_population, material_areas

__all__ = ["EvolveSettings", "evolve", "density_qp", "CHECKPOINT", "HISTORY"]

#: The first step's share of the Courant step where ``max_change`` bounds the steps (no change to judge by yet),
#: and the steps over which vrms's rate of change is taken.
FIRST_STEP, RATE_STEPS = 0.1, 5

log = logging.getLogger(__name__)

CHECKPOINT = "checkpoint.npz"
HISTORY = "history.csv"


@dataclass
class EvolveSettings:
    """How a model runs forward in time (see :func:`evolve`)."""

    t0: float = 0.0
    t_end: float | None = None
    steps: int | None = None
    courant: float = 0.5
    dt: float | None = None
    integrator: str = "rk2"
    min_ppc: int | None = None
    max_ppc: int | None = None
    every: int = 10
    checkpoint_every: int = 10
    max_dt: float | None = None
    max_change: float | None = None

    def check(self, ppc: int) -> None:
        if self.t_end is None and self.steps is None:
            raise ValueError("give an end time (--t-end) or a number of steps (--steps)")
        for name in ("t0", "t_end"):
            v = getattr(self, name)
            if v is not None and not math.isfinite(v):
                raise ValueError(f"{name} must be finite, got {v!r}")
        if self.t_end is not None and not self.t_end > self.t0:
            raise ValueError(f"the end time {self.t_end!r} must lie after the start time {self.t0!r}")
        if self.steps is not None and (int(self.steps) != self.steps or self.steps < 1):
            raise ValueError(f"steps must be a whole number >= 1, got {self.steps!r}")
        if not (math.isfinite(self.courant) and self.courant > 0):
            raise ValueError(f"the Courant number must be positive and finite, got {self.courant!r}")
        for name in ("dt", "max_dt", "max_change"):
            v = getattr(self, name)
            if v is not None and not (math.isfinite(v) and v > 0):
                raise ValueError(f"the time step ({name}) must be positive and finite, got {v!r}")
        if self.integrator not in INTEGRATORS:
            raise ValueError(f"unknown integrator {self.integrator!r}; expected one of {list(INTEGRATORS)}")
        self.min_ppc = max(1, ppc // 2) if self.min_ppc is None else int(self.min_ppc)
        self.max_ppc = 2 * ppc if self.max_ppc is None else int(self.max_ppc)
        if self.min_ppc < 1:
            raise ValueError(f"--min-ppc must be at least 1, got {self.min_ppc}")
        if self.min_ppc > self.max_ppc:
            raise ValueError(f"--min-ppc ({self.min_ppc}) must not exceed --max-ppc ({self.max_ppc})")
        for name in ("every", "checkpoint_every"):
            v = getattr(self, name)
            if int(v) != v or v < 1:
                raise ValueError(f"{name} must be a whole number >= 1, got {v!r}")


def _swarm(mesh, positions, material, viscosity, table, located=None) -> Swarm:
    cell, local = located if located is not None else locate_inside(mesh, positions)
    return swarm_from_located(mesh, positions, cell, local, material, table, viscosity)


def density_qp(disc, problem, swarm, scheme: str = "Direct", fit=None):
    """``rho`` at the quadrature points from the particles, by a pre-processing scheme (Direct by default).

    The schemes run on a swarm that carries the densities in place of the viscosities, so that
    ``Gauss-Am2`` is an inverse-distance-weighted arithmetic mean of the densities, and so on. With a
    mesh ``fit`` the densities follow the fitted cells, as ``Fitted``'s viscosities do.
    """
    import dataclasses

    from ..viscosity import project_viscosity
    from ..viscosity.direct import nearest_particle_in_cell

    if fit is None and scheme == "Direct":
        return problem.material_density[swarm.material[nearest_particle_in_cell(disc, swarm)]]
    dens = dataclasses.replace(swarm, material_viscosity=problem.material_density, particle_viscosity=None)
    if fit is not None:
        return project_viscosity("Fitted", disc, problem, dens, fit=fit)
    return project_viscosity(scheme, disc, problem, dens)


def _atomic_write_npz(path: Path, **arrays) -> None:
    tmp = path.with_suffix(".tmp.npz")
    with open(tmp, "wb") as fh:
        np.savez(fh, **arrays)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def _write_history(path: Path, rows: list[dict]) -> None:
    if not rows:
        return
    tmp = path.with_suffix(".tmp")
    with open(tmp, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    os.replace(tmp, path)


def _identity(problem, disc, *, viscosity, recovery, ppc, layout, seed, settings, density, averaging, how,
              model_options, param, scheme_options) -> dict:
    """What defines an evolution, as a checkpoint records it: resuming with any of it changed is refused."""
    from .. import __version__

    def plain(v):
        return v if isinstance(v, (str, int, float, bool, type(None))) else str(v)

    return {
        "model": problem.model,
        "parameters": {k: plain(v) for k, v in sorted(problem.parameters.items())},
        "param": param,
        "model_options": {k: plain(v) for k, v in sorted((model_options or {}).items())},
        "element": disc.element_name,
        "shape": list(problem.mesh.shape),
        "n_cells": int(problem.mesh.n_cells),
        "mesh_bounds": list(problem.mesh.bounds),
        "viscosity": viscosity,
        "scheme_options": {k: plain(v) for k, v in sorted((scheme_options or {}).items())},
        "averaging": averaging,
        "pressure_normalisation": how or None,
        "density_scheme": density,
        "ppc": ppc,
        "layout": layout,
        "seed": seed,
        "integrator": settings.integrator,
        "courant": settings.courant,
        "dt": settings.dt,
        "max_dt": settings.max_dt,
        **({"max_change": settings.max_change} if settings.max_change is not None else {}),
        "min_ppc": settings.min_ppc,
        "max_ppc": settings.max_ppc,
        "t0": settings.t0,
        "version": __version__,
    }


def _check_identity(path: Path, recorded: dict, now: dict) -> None:
    if "identity" not in recorded:
        raise ValueError(f"{path} was written by an older picfem and does not record what defines its run; "
                         "choose another --out (or remove the checkpoint to start again)")
    was = recorded["identity"]
    diff = [f"{k}: {was.get(k)!r} in the checkpoint, {now.get(k)!r} now" for k in now if was.get(k) != now.get(k)]
    if diff:
        raise ValueError(f"{path} belongs to another run; resuming would continue it with other settings. "
                         "Differences: " + "; ".join(diff) + ". Choose another --out, or repeat the run's own options")


def evolve(model, *, element=None, n=None, param=None, model_options=None, viscosity="Direct", recovery="nodal",
           ppc=32, layout="spacefiller", seed=0, settings: EvolveSettings | None = None, out=None,
           progress: bool | None = None, solver="auto", density: str = "Direct", averaging: str = "none",
           pressure_normalisation: str | None = None, scheme_options: dict | None = None) -> dict:
    """Run a model forward in time.

    Parameters
    ----------
    model : str or Problem
        As for :func:`picfem.models.run_model`.
    viscosity : str
        The pre-processing scheme, applied every step.
    density : str
        The scheme that takes the particles' densities to the quadrature points (``Direct``; any particle
        scheme, e.g. ``Gauss-Am2``, for positive densities).
    recovery : str
        Stress recovery for the written fields.
    averaging, pressure_normalisation : str
        As for :func:`picfem.models.run_model`, applied every step.
    scheme_options : dict, optional
        The viscosity scheme's options (``--scheme-option``), as for :func:`picfem.models.run_model`.
    settings : EvolveSettings
        Times, time step, integrator, population bounds, output and checkpoint intervals.
    out : path, optional
        Folder for ``history.csv``, the checkpoint, the field time series (XDMF, one file per output
        step) and ``vrms.png``; a run in a folder with a checkpoint resumes from it.
    progress : bool, optional
        A progress bar with the model time (default: on a terminal).

    Returns
    -------
    dict
        ``history`` (one dict per step), ``out``, ``resumed_from`` (a step, or ``None``), ``seconds``.
    """
    evolution = _Evolution(model, element=element, n=n, param=param, model_options=model_options,
                           viscosity=viscosity, recovery=recovery, ppc=ppc, layout=layout, seed=seed,
                           settings=settings or EvolveSettings(), out=out, solver=solver, density=density,
                           averaging=averaging, pressure_normalisation=pressure_normalisation,
                           scheme_options=scheme_options)
    return evolution.run(progress if progress is not None else sys.stderr.isatty())


def _check_densities(problem, density: str) -> None:
    """Densities finite and not negative; positive where the density scheme averages them."""
    from ..viscosity import resolve_scheme

    dspec, _ = resolve_scheme(density)
    if not dspec.needs_particles:
        raise ValueError(f"the density scheme must use particles, not {density!r}")
    if problem.material_density is not None:
        rho = problem.material_density
        if not np.all(np.isfinite(rho)) or np.any(rho < 0):
            raise ValueError(f"material densities must be finite and not negative, got {rho.tolist()}")
        if density != "Direct" and np.any(rho <= 0):
            raise ValueError(f"density scheme {density!r} averages densities: they must be positive, got "
                             f"{rho.tolist()}")


class _Evolution:
    """One evolution's state and its steps: start or resume, step (solve, measure, advect, control the
    population), checkpoint; :meth:`run` repeats them to the end. Arguments as for :func:`evolve`."""

    def __init__(self, model, *, element, n, param, model_options, viscosity, recovery, ppc, layout, seed,
                 settings: EvolveSettings, out, solver, density, averaging, pressure_normalisation,
                 scheme_options=None):
        from ..models.pipeline import Pipeline, check_names
        from ..models.run import prepare_run
        from ..viscosity import resolve_scheme

        settings.check(ppc)
        spec, _ = resolve_scheme(viscosity)
        if not spec.needs_particles:
            raise ValueError(f"evolve moves particles: choose a particle scheme, not {viscosity!r}")
        check_names(viscosity, recovery, averaging)
        self.ctx = ctx = prepare_run(model, element=element, n=n, param=param, ppc=ppc, layout=layout, seed=seed,
                                     model_options=model_options)
        self.problem, self.disc, self.mesh = ctx.problem, ctx.disc, ctx.problem.mesh
        # a time step is a run's solve: the same pipeline, with the step's swarm and the densities it carries
        self.pipe = Pipeline(ctx, viscosity=viscosity, averaging=averaging, solver=solver,
                             pressure_normalisation=pressure_normalisation, scheme_options=scheme_options)
        if self.pipe.scheme_options.get("exact_shapes"):
            raise ValueError("Cut's exact_shapes=1 cuts along the model's shapes at the start, which do not move with "
                             "the flow: evolve reconstructs the particles' interfaces (leave exact_shapes 0)")
        _check_densities(self.problem, density)
        self.settings, self.recovery, self.density, self.seed = settings, recovery, density, seed
        problem = self.problem
        self.table = problem.material_viscosity
        self.rho_ref = float(np.min(problem.material_density)) if problem.material_density is not None else 0.0
        self.cell_area = self.disc.qp.dV.sum(axis=1)
        self.area = float(self.cell_area.sum())
        self.h = min(self.mesh.cell_size)
        self.out_dir = Path(out) if out is not None else None
        self.identity = _identity(problem, self.disc, viscosity=viscosity, recovery=recovery, ppc=ppc, layout=layout,
                                  seed=seed, settings=settings, density=density, averaging=averaging,
                                  how=self.pipe.how, model_options=model_options, param=param,
                                  scheme_options=scheme_options)
        if self.out_dir is not None:
            from ..io import check_out_dir

            check_out_dir(self.out_dir)
        self._start_or_resume()
        self.located = None

    # ------------------------------------------------------------------ state

    def _start_or_resume(self) -> None:
        out_dir, settings = self.out_dir, self.settings
        self.history: list[dict] = []
        self.resumed = None
        if out_dir is not None and (out_dir / CHECKPOINT).exists():
            ck = np.load(out_dir / CHECKPOINT, allow_pickle=False)
            meta = json.loads(str(ck["meta"]))
            _check_identity(out_dir / CHECKPOINT, meta, self.identity)
            self.positions, self.material = ck["positions"], ck["material"].astype(np.int64)
            self.pvisc = ck["viscosity"] if ck["viscosity"].size else None
            self.t, self.step = float(meta["time"]), int(meta["step"])
            self.history = json.loads(str(ck["history"]))
            self.resumed = self.step
            log.info("resuming from step %d, t = %g", self.step, self.t)
        else:
            sw0 = self.ctx.swarm()
            self.positions, self.material, self.pvisc = sw0.positions.copy(), sw0.material.copy(), \
                sw0.particle_viscosity
            self.t, self.step = float(settings.t0), 0
        if out_dir is not None:
            out_dir.mkdir(parents=True, exist_ok=True)

    def done(self) -> bool:
        settings = self.settings
        if settings.steps is not None and self.step >= settings.steps:
            return True
        return settings.t_end is not None and self.t >= settings.t_end * (1 - 1e-12)

    # ------------------------------------------------------------------ one step

    def _solve(self, swarm):
        """The step's solve: the pipeline on this step's swarm, buoyancy from its densities."""
        from ..models.run import FAILURES
        from ..stokes.errors import SolveNotConvergedError

        problem = self.problem
        # Fitted solves on the mesh moved onto this step's interface; everything else on the mesh itself
        placement = self.pipe.place(swarm)
        f_qp = None  # the model's own body force, where it has one
        if problem.material_density is not None and problem.gravity is not None:
            rho_qp = density_qp(placement.disc, placement.problem, placement.swarm, self.density, placement.fit)
            # buoyancy relative to the lightest material: the same flow, without a hydrostatic load that a
            # moved mesh's discrete pressure cannot balance exactly (the pressure is then the dynamic one)
            f_qp = (rho_qp - self.rho_ref)[:, :, None] * problem.gravity[None, None, :]
        try:
            return placement, self.pipe.solve(placement, body_force_qp=f_qp).solution
        except FAILURES as exc:
            out_dir = self.out_dir
            kept = "" if out_dir is None or not (out_dir / CHECKPOINT).exists() else \
                f"; the last checkpoint in {out_dir} is kept as it was"
            raise type(exc)(f"time step {self.step} (t = {self.t:.6g}) failed: {exc}{kept}",
                            **({"div_residual": exc.div_residual, "iterations": exc.iterations}
                               if isinstance(exc, SolveNotConvergedError) else {})) from exc

    def _dt(self, vmax: float, vrms: float) -> float:
        settings = self.settings
        if settings.dt is not None:
            dt = settings.dt
        else:
            dt = settings.courant * self.h / vmax if vmax > 0 else (settings.t_end or 1.0) - settings.t0
            if settings.max_dt is not None:
                dt = min(dt, settings.max_dt)
            if settings.max_change is not None and vmax > 0:
                # each step moves the particles in the flow of its start: where the flow grows, a step it grows
                # much in lags it. vrms's rate of change over the last RATE_STEPS steps (one step's is the
                # particles' jitter as much as the flow's trend) bounds the next step, which is at most twice
                # the last; the first, with nothing to go by, takes a tenth of the Courant step
                if self.history:
                    back = self.history[-min(RATE_STEPS, len(self.history))]
                    span = self.t - back["time"]
                    rate = abs(math.log(vrms / back["vrms"])) / span if vrms > 0 and back["vrms"] > 0 else 0.0
                    dt = min(dt, 2.0 * self.history[-1]["dt"], settings.max_change / rate if rate > 0 else math.inf)
                else:
                    dt = FIRST_STEP * dt
        if settings.t_end is not None:
            dt = min(dt, settings.t_end - self.t)
        return dt

    def advance(self) -> dict:
        """One time step; returns its history row."""
        settings, mesh, disc = self.settings, self.mesh, self.disc
        ts = time.perf_counter()
        swarm = _swarm(mesh, self.positions, self.material, self.pvisc, self.table, self.located)
        swarm.require_every_cell("evolve")
        placement, sol = self._solve(swarm)
        s_disc = placement.disc
        t_solve = time.perf_counter() - ts
        v_qp = s_disc.qp.N[None] @ sol.cell_velocity()  # (c, q, 2)
        vrms = math.sqrt(float((s_disc.qp.dV[:, :, None] * v_qp**2).sum()) / self.area)
        vmax = float(np.abs(sol.velocity).max())
        # the particles move on the unmoved mesh (fast location): the fitted velocity at its nodes
        u_nodes = sol.velocity if s_disc is disc else _velocity_at_nodes(mesh, sol)
        dt = self._dt(vmax, vrms)
        areas = material_areas(mesh, swarm.cell, swarm.material, len(self.table), self.cell_area)
        if self.out_dir is not None and self.step % settings.every == 0:
            _write_fields(placement.problem, sol, placement.swarm, self.recovery, self.out_dir, self.step, self.t)
        tp = time.perf_counter()
        new_xy, clamped = advect(mesh, u_nodes, swarm.positions, dt, settings.integrator,
                                 located=(swarm.cell, swarm.local))
        self.located = locate_inside(mesh, new_xy)  # advect has kept every particle inside the box
        self.positions, self.material, self.pvisc, _, added, removed = control_population(
            mesh, new_xy, swarm.material, swarm.particle_viscosity, self.located[0], min_ppc=settings.min_ppc,
            max_ppc=settings.max_ppc, seed=self.seed + self.step + 1)
        if added or removed:
            self.located = None  # the next step locates the new population
        t_particles = time.perf_counter() - tp
        row = {"time": self.t, "step": self.step, "dt": dt, "vrms": vrms, "vmax": vmax,
               **{f"area_{m}": float(a) for m, a in enumerate(areas)},
               "particles": int(len(swarm.material)), "added": added, "removed": removed, "clamped": clamped,
               "solve_seconds": t_solve, "particle_seconds": t_particles,
               "step_seconds": time.perf_counter() - ts}
        self.history.append(row)
        self.t += dt
        self.step += 1
        return row

    def checkpoint(self) -> None:
        """The particles, time, step, history and the run's identity, written atomically."""
        meta = {"model": self.problem.model, "n_cells": self.mesh.n_cells, "time": self.t, "step": self.step,
                "identity": self.identity}
        _atomic_write_npz(self.out_dir / CHECKPOINT, positions=self.positions, material=self.material,
                          viscosity=np.zeros(0) if self.pvisc is None else self.pvisc, meta=json.dumps(meta),
                          history=json.dumps(self.history))
        _write_history(self.out_dir / HISTORY, self.history)

    # ------------------------------------------------------------------ to the end

    def run(self, progress: bool) -> dict:
        settings, out_dir = self.settings, self.out_dir
        bar = None
        if progress:
            from tqdm import tqdm

            total = settings.t_end - settings.t0 if settings.t_end is not None else settings.steps
            bar = tqdm(total=total, desc=f"evolve {self.problem.model}", unit="time" if settings.t_end else "step",
                       initial=(self.t - settings.t0) if settings.t_end else self.step,
                       bar_format="{l_bar}{bar}| t={postfix} [{elapsed}<{remaining}]")
        started = time.perf_counter()
        while not self.done():
            row = self.advance()
            if bar is not None:
                bar.postfix = f"{self.t:.4g}"
                bar.update(row["dt"] if settings.t_end is not None else 1)
            if out_dir is not None and (self.step % settings.checkpoint_every == 0 or self.done()):
                self.checkpoint()
        if bar is not None:
            bar.close()
        if out_dir is not None:
            _write_history(out_dir / HISTORY, self.history)
            _plot_vrms(self.history, out_dir / "vrms")
        return {"history": self.history, "out": None if out_dir is None else str(out_dir), "resumed_from": self.resumed,
                "seconds": time.perf_counter() - started, "model": self.problem.model}


def _velocity_at_nodes(mesh, sol) -> np.ndarray:
    """(n_dof_nodes, 2) the velocity solved on a moved mesh of the same topology, at ``mesh``'s own nodes."""
    from ..mesh.locate import locate_points

    moved = sol.disc.mesh
    out = sol.velocity.copy()
    same = np.all(moved.nodes == mesh.nodes, axis=1)  # nodes that did not move keep their value
    idx = np.nonzero(~same)[0]
    if len(idx):
        dof = mesh.node_dof[idx]
        out[dof] = VelocityField(moved, sol.velocity)(mesh.nodes[idx], locate_points(moved, mesh.nodes[idx]))
    return out


def _write_fields(problem, sol, swarm, recovery, out_dir: Path, step: int, t: float) -> None:
    from ..io import write_run
    from ..models.run import RunResult
    from ..recovery import StressField, recover

    stress = recover(sol, recovery)
    summary = {"model": problem.model, "element": sol.disc.element_name, "n": int(problem.mesh.shape[0]),
               "shape": list(problem.mesh.shape),
               "viscosity": "evolve", "recovery": recovery, "time": t, "step": step}
    result = RunResult(summary=summary, problem=problem, solution=sol, stress=StressField.of(stress, sol.disc.mesh),
                       swarm=swarm)
    write_run(result, out_dir / "fields", stem=f"step_{step:06d}")


def _plot_vrms(history, stem: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = [r["time"] for r in history]
    v = [r["vrms"] for r in history]
    fig, ax = plt.subplots(figsize=(6, 3.5), constrained_layout=True)
    ax.plot(t, v)
    ax.set_xlabel("time")
    ax.set_ylabel("vrms")
    fig.savefig(f"{stem}.png", dpi=120)
    plt.close(fig)
