"""The Stokes solve: augmented Lagrangian with one direct factorisation (Q1, Q2).

Q2-Q1's continuous pressure is solved as a saddle point instead
(:mod:`picfem.stokes.taylor_hood`). The pressure spaces of Q1 and Q2 (dQ0, dPc1) are discontinuous, so the penalty term
``lambda B^T M_p^{-1} B`` is assembled cell by cell (``lambda`` proportional
to each cell's viscosity). The augmented system has the same saddle point as
the original one. One factorisation of ``A = K + lambda B^T M_p^{-1} B``
serves a conjugate-gradient iteration on the pressure Schur complement
``B A^{-1} B^T``, preconditioned by ``lambda M_p^{-1}`` (the iterated-penalty
update, accelerated), which drives the divergence to rounding: the answer is
the exact discrete saddle point, with no penalty error left.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import numpy as np

from ..fem.mapping import gradient, jacobian
from ..fem.sparse import assemble_vector
from .assembly import (
    divergence_local,
    load_local,
    pressure_mass_local,
    viscous_apply,
    viscous_local,
)
from .bc import constrained_dofs
from .discretisation import Discretisation
from .errors import SolveNotConvergedError
from .linsolve import SingularSystemError, factorize, symmetric_matvec
from .norms import data_velocity, divergence_scale
from .modes import check_volume_conserved, find_pressure_modes, mode_components
from .pressure import NORMALISATIONS, pressure_mean
from .pressure import normalise_pressure as normalise
from .taylor_hood import solve_taylor_hood

__all__ = ["StokesSolution", "solve_stokes", "check_viscosity", "CONVERGED_DIVERGENCE"]

log = logging.getLogger(__name__)

#: A solve whose relative divergence residual stays at or above this (or the ``tol`` asked for, if larger) has
#: failed: :class:`~picfem.stokes.errors.SolveNotConvergedError`, never a result.
CONVERGED_DIVERGENCE = 1e-9

#: Cell matrices up to this size are kept for the residuals (above it, K u is applied cell by cell).
KEEP_CELL_MATRICES_BYTES = 256 * 2**20


def check_viscosity(eta_qp: np.ndarray, shape: tuple[int, int], name: str = "eta_qp") -> np.ndarray:
    """Return ``eta_qp`` as a float array after checking its shape and values.

    Raises
    ------
    ValueError
        If the shape is not ``shape`` or any value is not positive and finite.
    """
    eta = np.asarray(eta_qp, dtype=float)
    if eta.shape != shape:
        raise ValueError(f"{name} must have shape (n_cells, n_qp) = {shape}, got {eta.shape}")
    bad = ~(np.isfinite(eta) & (eta > 0))
    if bad.any():
        c, q = np.argwhere(bad)[0]
        raise ValueError(
            f"{name} must be positive and finite everywhere; {int(bad.sum())} value(s) are not, "
            f"first {eta[c, q]!r} at cell {c}, quadrature point {q}"
        )
    return eta


def _aspect_ratio(disc: Discretisation) -> np.ndarray:
    """(n_cells,) ratio of the longer to the shorter side, from the Jacobian at the quadrature points.

    The inf-sup constant of thin cells is small, so the penalty there grows
    with the aspect ratio to keep the pressure iteration short.
    """
    mesh = disc.mesh
    coords = mesh.cell_coords[:1] if mesh.uniform_cells else mesh.cell_coords  # translates: one cell says it
    J = jacobian(coords, mesh.element.gradients(disc.quadrature.points))
    # singular values of 2 x 2 matrices: s1^2 + s2^2 = |J|_F^2, s1 s2 = |det J|
    fro = (J**2).sum(axis=(-1, -2))
    det = np.abs(J[..., 0, 0] * J[..., 1, 1] - J[..., 0, 1] * J[..., 1, 0])
    s1_sq = 0.5 * (fro + np.sqrt(np.maximum(fro**2 - 4 * det**2, 0.0)))
    return np.broadcast_to((s1_sq / det).max(axis=1), (mesh.n_cells,))


@dataclass
class StokesSolution:
    """Discrete velocity and pressure.

    Attributes
    ----------
    disc : Discretisation
    velocity : (n_dof_nodes, 2) ndarray
        Nodal velocity per degree-of-freedom node (periodic twins share one).
    pressure : (n_cells, n_p) ndarray
        Coefficients of each cell's pressure basis (for Q2-Q1 the values at
        the cell's corners, gathered from ``pressure_nodes``).
    eta_qp : (n_cells, n_qp) ndarray
        The viscosity used.
    div_residual : float
        ``||P div u||`` (L2 norm; ``P`` the projection onto the pressure space) relative to
        :func:`~picfem.stokes.norms.divergence_scale` (``||grad u||``, or a velocity the data
        drive for a flow at rest or in translation): the discrete incompressibility error. A solve returns only
        when it is below ``max(tol, CONVERGED_DIVERGENCE)``.
    iterations : int
        Pressure (conjugate-gradient) iterations taken; for Q2-Q1 the
        refinement steps of the saddle-point solve.
    timings : dict
        Seconds spent in ``assemble`` and ``solve``, and within ``solve`` in
        the factorisation's symbolic ``analyse`` (zero where a kept analysis
        of the same pattern was reused) and numeric ``factorise`` phases.
    """

    disc: Discretisation
    velocity: np.ndarray
    pressure: np.ndarray
    eta_qp: np.ndarray
    div_residual: float
    iterations: int
    timings: dict = field(default_factory=dict)
    pressure_nodes: np.ndarray | None = None
    """(n_pressure_dofs,) the continuous pressure's nodal values (Q2-Q1 only; see ``disc.pressure_dofs``)."""
    pressure_modes: list = field(default_factory=list)
    """Pressure modes the divergence cannot see (:mod:`picfem.stokes.modes`), one dict each: ``mode``
    (``constant`` or ``checkerboard``), ``fraction`` (the share of the boundary data's divergence along it)
    and ``removed_divergence`` (the divergence left in the solution for it, relative as ``div_residual``)."""

    @property
    def node_velocity(self) -> np.ndarray:
        """(n_nodes, 2) velocity at every mesh node."""
        return np.take(self.velocity, self.disc.mesh.node_dof, axis=0)

    def cell_pressure(self) -> np.ndarray:
        """(n_cells,) the pressure at each cell's centre (reference point (0, 0))."""
        if self.disc.continuous_pressure:
            return self.pressure.mean(axis=1)  # bilinear: the corners' mean
        return self.pressure[:, 0]  # dQ0's constant; dPc1's basis is 1, 0, 0 at the centre

    def nodal_pressure(self) -> np.ndarray | None:
        """(n_nodes,) the continuous pressure at every mesh node (Q2-Q1), else ``None``."""
        if not self.disc.continuous_pressure:
            return None
        from ..fem.elements import Q1

        mesh = self.disc.mesh
        at_nodes = self.pressure @ Q1.values(mesh.element.nodes).T  # (c, 9)
        out = np.empty(mesh.n_nodes)
        out[mesh.cells] = at_nodes
        return out

    def cell_velocity(self) -> np.ndarray:
        """(n_cells, n_basis, 2) nodal velocity per cell."""
        # np.take gathers rows ten times faster than fancy indexing here
        return np.take(self.velocity, self.disc.mesh.cell_dof_nodes, axis=0)

    def velocity_gradient_qp(self) -> np.ndarray:
        """(n_cells, n_qp, 2, 2) ``d v_i / d x_j`` at the quadrature points."""
        return gradient(self.cell_velocity(), self.disc.qp.dN)

    def strain_rate_qp(self) -> np.ndarray:
        """(n_cells, n_qp, 2, 2) strain rate at the quadrature points."""
        L = self.velocity_gradient_qp()
        return 0.5 * (L + np.swapaxes(L, -1, -2))

    def stress_qp(self) -> np.ndarray:
        """(n_cells, n_qp, 2, 2) deviatoric stress ``2 eta_qp edot`` at the quadrature points."""
        return 2.0 * self.eta_qp[:, :, None, None] * self.strain_rate_qp()


def solve_stokes(
    disc: Discretisation,
    eta_qp: np.ndarray,
    bcs,
    *,
    body_force_qp: np.ndarray | None = None,
    solver: str = "auto",
    penalty: float = 1e5,
    tol: float = 1e-13,
    max_iterations: int = 300,
    normalise_pressure: bool | str = True,
    one_off: bool = False,
) -> StokesSolution:
    """Solve ``-grad p + div(2 eta edot(v)) + f = 0``, ``div v = 0``.

    Parameters
    ----------
    disc : Discretisation
    eta_qp : (n_cells, n_qp) array_like
        Viscosity at each quadrature point; positive and finite.
    bcs : sequence of Dirichlet
        Prescribed velocity components; periodicity comes from the mesh.
    body_force_qp : (n_cells, n_qp, 2) array_like, optional
        ``f`` at the quadrature points (zero when omitted).
    solver : str
        Linear solver back-end, see :func:`picfem.stokes.linsolve.factorize`. PARDISO is given
        the mesh lattice's nested dissection (:meth:`Discretisation.velocity_ordering`) as its
        elimination order.
    penalty : float
        Penalty factor relative to each cell's largest viscosity times its
        aspect ratio. It sets how fast the iteration converges, not the answer.
    tol : float
        Stop when the relative divergence residual falls below this (or when
        rounding stops it falling; a residual above 1e-9 is logged as a warning).
    max_iterations : int
    normalise_pressure : bool or {"volume", "surface"}
        Shift the pressure to zero mean, over the domain (``True`` or
        ``"volume"``) or over the top boundary (``"surface"``, ASPECT's
        default), for problems where it is defined up to a constant only;
        ``False`` leaves it as the boundary conditions fix it.
    one_off : bool
        No solve on this discretisation follows (a single run): the matrix is summed without
        keeping a pattern and factorised without keeping an analysis, each the quicker way for one
        solve (the same solution to rounding). Studies and time loops leave it ``False``.

    Raises
    ------
    ValueError
        For a viscosity or body force of the wrong shape or value.
    SingularSystemError
        When the system is singular (for instance too few boundary conditions).
    IncompatibleBoundaryError
        When every normal velocity is prescribed and they carry a net flux (volume is not conserved).
    SolveNotConvergedError
        When the divergence residual stays at or above ``max(tol, CONVERGED_DIVERGENCE)``.
    """
    t0 = time.perf_counter()
    mesh = disc.mesh
    n_cells, n_qp = mesh.n_cells, disc.n_qp
    eta = check_viscosity(eta_qp, (n_cells, n_qp))
    if body_force_qp is None:
        f_qp = None
    else:
        f_qp = np.asarray(body_force_qp, dtype=float)
        if f_qp.shape != (n_cells, n_qp, 2):
            raise ValueError(f"body_force_qp must have shape {(n_cells, n_qp, 2)}, got {f_qp.shape}")
        if not np.all(np.isfinite(f_qp)):
            raise ValueError("body_force_qp must be finite")
    if not (np.isfinite(penalty) and penalty > 0):
        raise ValueError(f"penalty must be positive and finite, got {penalty!r}")
    how = "volume" if normalise_pressure is True else normalise_pressure
    if how not in (False, None, *NORMALISATIONS):
        raise ValueError(f"unknown pressure normalisation {normalise_pressure!r}; "
                         f"expected True, False or one of {list(NORMALISATIONS)}")
    if how == "surface":
        pressure_mean(disc, np.zeros((mesh.n_cells, disc.n_p)), "surface")  # no top boundary: an error before the solve

    if disc.continuous_pressure:
        u, p_nodes, div_res, steps, timings, modes = solve_taylor_hood(disc, eta, bcs, f_qp, solver=solver, tol=tol,
                                                                       one_off=one_off)
        _check_converged(div_res, tol, steps)
        p = p_nodes[disc.pressure_dofs]
        if how:
            mean = pressure_mean(disc, p, how)
            p, p_nodes = p - mean, p_nodes - mean
        return StokesSolution(disc=disc, velocity=u.reshape(-1, 2), pressure=p, eta_qp=eta, div_residual=div_res,
                              iterations=steps, timings=timings, pressure_nodes=p_nodes, pressure_modes=modes)

    dofs = disc.velocity_dofs
    n = disc.n_velocity_dofs
    A_local = viscous_local(disc, eta)
    # the unpenalised cell matrices, for the residuals; on big meshes they are
    # gigabytes, and K u is applied cell by cell from the strain rate instead
    K = A_local.copy() if A_local.nbytes <= KEEP_CELL_MATRICES_BYTES else None
    B = divergence_local(disc)
    Mp = pressure_mass_local(disc)
    Mp_inv = np.linalg.inv(Mp)
    lam = penalty * eta.max(axis=1) * _aspect_ratio(disc)
    F = np.zeros(n) if f_qp is None else assemble_vector(dofs, load_local(disc, f_qp), n)

    fixed, fixed_val = constrained_dofs(mesh, bcs)
    free = np.ones(n, dtype=bool)
    free[fixed] = False
    modes = find_pressure_modes(disc, B, free)
    # the upper triangle of the free block, through the pattern kept on disc
    penalty_local = B.transpose(0, 2, 1) @ (Mp_inv @ B)
    penalty_local *= lam[:, None, None]
    A_local += penalty_local
    del penalty_local
    A_ff = disc.assemble_velocity(free, A_local, one_off=one_off)
    del A_local
    t1 = time.perf_counter()

    try:
        factor = factorize(A_ff, solver, upper=True, one_off=one_off, ordering=disc.velocity_ordering(free))
    except SingularSystemError as exc:
        raise SingularSystemError(f"{exc}; the Stokes system is singular - are enough velocities prescribed?") from exc

    def scatter(local):  # cell vectors (c, m) -> global velocity vector
        return assemble_vector(dofs, local, n)

    def Bu(uvec):  # (c, n_p): -int q div u per cell
        return (B @ uvec[dofs][:, :, None])[:, :, 0]

    def Bt(q):  # B^T q on the free unknowns
        return scatter((q[:, None, :] @ B)[:, 0, :])[free]

    def Mp_apply(r):
        return (Mp_inv @ r[:, :, None])[:, :, 0]

    checked = []

    def back_solve(rhs):
        x = factor.solve(rhs)
        if not np.all(np.isfinite(x)):
            raise SingularSystemError(
                "the linear solve returned non-finite values; the Stokes system is singular - "
                "are enough velocities prescribed?"
            )
        if not checked:  # a singular matrix factorises, but its solve leaves a large residual
            rel = np.linalg.norm(symmetric_matvec(A_ff, x) - rhs) / max(np.linalg.norm(rhs), 1e-300)
            if not rel < 1e-6:
                raise SingularSystemError(
                    f"the linear solve left a relative residual of {rel:.2e}; the Stokes system is "
                    "singular or too ill-conditioned - are enough velocities prescribed?"
                )
            checked.append(rel)
        return x

    def correction(r_mom, r_div, stop):
        """Solve K du + B^T dp = r_mom, B du = -r_div on the free unknowns.

        Conjugate gradients on the Schur complement S = B A^-1 B^T of the
        augmented system, preconditioned by lam M_p^-1: the iterated-penalty
        update accelerated, one back-solve per iteration. ``stop(du)`` says
        whether the divergence is small enough.
        """
        du = np.zeros(n)
        du[free] = back_solve(r_mom - Bt(lam[:, None] * Mp_apply(r_div)))
        dp = np.zeros_like(r_div)
        r = Bu(du) + r_div  # continuity residual of du; CG drives it to zero
        z = lam[:, None] * Mp_apply(r)
        d = z.copy()
        rz = float(np.einsum("cm,cm->", r, z))
        it, since_best, restarts = 0, 0, 0
        done, best = stop(du)
        while not done and it < max_iterations and restarts < 4:
            it += 1
            w = np.zeros(n)
            w[free] = back_solve(Bt(d))  # A^-1 B^T d
            q = Bu(w)  # S d
            dq = float(np.einsum("cm,cm->", d, q))
            if dq <= 0:
                break  # what is left lies in the null space of S
            alpha = rz / dq
            dp += alpha * d
            du -= alpha * w
            r -= alpha * q
            done, res = stop(du)
            log.debug("Stokes CG iteration %d: divergence residual %.3e", it, res)
            best, since_best = (res, 0) if res < 0.5 * best else (best, since_best + 1)
            z = lam[:, None] * Mp_apply(r)
            rz_new = float(np.einsum("cm,cm->", r, z))
            if since_best >= 25:
                # rounding has cost the directions their conjugacy: restart from the
                # true residual, a few times at most
                r = Bu(du) + r_div
                z = lam[:, None] * Mp_apply(r)
                rz_new = float(np.einsum("cm,cm->", r, z))
                d, since_best, restarts = z.copy(), 0, restarts + 1
            else:
                d = z + (rz_new / rz) * d
            rz = rz_new
        # A du + B^T dp = rhs means K du + B^T (dp + W rho) = r_mom exactly, rho the
        # continuity residual: the multiplier that goes with du is dp + W rho
        dp += lam[:, None] * Mp_apply(Bu(du) + r_div)
        return du, dp, it

    u = np.zeros(n)
    u[fixed] = fixed_val
    p = np.zeros((n_cells, disc.n_p))
    # the divergence the modes make unreachable is the target instead of zero (B u = d)
    d, mode_report, mode_parts = mode_components(modes, Bu(u), Mp, (np.abs(B) @ np.abs(u[dofs])[:, :, None])[:, :, 0])
    check_volume_conserved(mode_report)

    def Bu_target(uvec):
        return Bu(uvec) - d

    def momentum_residual():  # F - K u - B^T p, free unknowns, with the unpenalised K
        Ku = viscous_apply(disc, eta, u[dofs]) if K is None else (K @ u[dofs][:, :, None])[:, :, 0]
        return (F - scatter(Ku + (p[:, None, :] @ B)[:, 0, :]))[free]

    grad_norm = None

    def divergence(uvec):  # (below tol?, ||P div u|| / divergence_scale), the scale fixed by the first call
        nonlocal grad_norm
        if grad_norm is None:
            grad_norm = divergence_scale(disc, uvec, data_velocity(disc, fixed_val, f_qp, eta))
        r = Bu_target(uvec)
        res = np.sqrt(max(float(np.einsum("cm,cm->", r, Mp_apply(r))), 0.0)) / grad_norm
        return res < tol, res

    def stop_from(u0):
        return lambda du: divergence(u0 + du)

    div_res = np.inf
    total_it = 0
    prev_mom = np.inf
    # outer iterative refinement on the true saddle-point residuals recovers the
    # digits that the penalty's conditioning costs each inner solve; it stops
    # below 1e-12, about this system's rounding floor (a few 1e-13 on SolCx),
    # or once a round gains less than a factor 10
    r_mom = momentum_residual()
    scale = max(np.linalg.norm(F[free]), np.linalg.norm(r_mom), 1e-300)  # one scale, so that rounds compare
    for outer in range(4):
        r_div = Bu_target(u)
        stop = stop_from(u.copy())
        du, dp, it = correction(r_mom, r_div, stop)
        total_it += it
        u += du
        p += dp
        _, div_res = divergence(u)
        r_mom = momentum_residual()  # the next round's right-hand side
        mom = np.linalg.norm(r_mom) / scale
        log.debug("Stokes refinement %d: momentum residual %.2e, divergence residual %.2e", outer, mom, div_res)
        if div_res < max(tol, 1e-12) and (mom < 1e-12 or mom > 0.1 * prev_mom):
            break
        prev_mom = mom
    it = total_it
    factor_timings = factor.timings
    factor.release()  # the factor is the largest thing in memory: gone before anything else is made
    del factor
    _check_converged(div_res, tol, it)
    for mode, entry, part in zip(modes, mode_report, mode_parts):
        entry["removed_divergence"] = float(np.sqrt(max(float(np.einsum("cm,cm->", part, Mp_apply(part))), 0.0)))
        entry["removed_divergence"] /= grad_norm
        if mode.name != "constant":  # the pressure along it is arbitrary: the one orthogonal to it is reported
            Mq = (Mp @ mode.q[:, :, None])[:, :, 0]
            p = p - (float(np.einsum("cm,cm->", p, Mq)) / float(np.einsum("cm,cm->", mode.q, Mq))) * mode.q
            log.info("Stokes: the %s pressure mode's share of the boundary data (%.2e) removed", mode.name,
                     entry["fraction"])
    if how:
        p = normalise(disc, p, how)
    t2 = time.perf_counter()
    return StokesSolution(
        disc=disc,
        velocity=u.reshape(-1, 2),
        pressure=p,
        eta_qp=eta,
        div_residual=float(div_res),
        iterations=it,
        timings={"assemble": t1 - t0, "solve": t2 - t1, **factor_timings},
        pressure_modes=mode_report,
    )


def _check_converged(div_res: float, tol: float, iterations: int) -> None:
    limit = max(tol, CONVERGED_DIVERGENCE)
    if not div_res < limit:
        raise SolveNotConvergedError(
            f"the Stokes solve did not converge: divergence residual {div_res:.2e} after {iterations} pressure "
            f"iterations (needs < {limit:.0e}); the result is not a solution", div_residual=div_res,
            iterations=iterations)

