"""The augmented-Lagrangian solve of Q1/dQ0 and Q2/dPc1 (see :mod:`picfem.stokes.solve`).

The pressure spaces are discontinuous, so the penalty term ``lambda B^T M_p^{-1} B`` is assembled
cell by cell (``lambda`` proportional to each cell's viscosity and aspect ratio), and one factorisation
of ``A = K + lambda B^T M_p^{-1} B`` serves a conjugate-gradient iteration on the pressure Schur
complement ``B A^{-1} B^T``, preconditioned by ``lambda M_p^{-1}``. Rounds of iterative refinement on
the true saddle-point residuals drive the divergence to rounding.

Steps, each a method of :class:`AugmentedSystem` or a function below: assemble and factorise; take the
boundary data's share along the pressure modes out of the target divergence; refine (each round a
preconditioned CG on the Schur complement); release the factor; report the modes.
"""

from __future__ import annotations

import logging
import time

import numpy as np

from ..fem.mapping import jacobian
from ..fem.sparse import assemble_vector
from .assembly import divergence_local, load_local, pressure_mass_local, viscous_apply, viscous_local
from .bc import constrained_dofs
from .linsolve import SingularSystemError, factorize, symmetric_matvec
from .modes import check_volume_conserved, find_pressure_modes, mode_components
from .norms import data_velocity, divergence_scale

__all__ = ["AugmentedSystem", "solve_augmented", "KEEP_CELL_MATRICES_BYTES"]

log = logging.getLogger(__name__)

#: Cell matrices up to this size are kept for the residuals (above it, K u is applied cell by cell).
KEEP_CELL_MATRICES_BYTES = 256 * 2**20


def _aspect_ratio(disc) -> np.ndarray:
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


class AugmentedSystem:
    """The penalised velocity block of one Stokes problem, factorised, and the operators its iteration needs.

    Parameters
    ----------
    disc : Discretisation
    eta : (n_cells, n_qp) ndarray
    bcs : sequence of Dirichlet
    f_qp : (n_cells, n_qp, 2) ndarray or None
    solver, penalty, one_off
        As for :func:`picfem.stokes.solve_stokes`.
    """

    def __init__(self, disc, eta, bcs, f_qp, *, solver: str, penalty: float, one_off: bool):
        self.disc, self.eta, self.f_qp = disc, eta, f_qp
        self.dofs = dofs = disc.velocity_dofs
        self.n = n = disc.n_velocity_dofs
        A_local = viscous_local(disc, eta)
        # the unpenalised cell matrices, for the residuals; on big meshes they are
        # gigabytes, and K u is applied cell by cell from the strain rate instead
        self.K = A_local.copy() if A_local.nbytes <= KEEP_CELL_MATRICES_BYTES else None
        self.B = B = divergence_local(disc)
        self.Mp = pressure_mass_local(disc)
        self.Mp_inv = Mp_inv = np.linalg.inv(self.Mp)
        self.lam = lam = penalty * eta.max(axis=1) * _aspect_ratio(disc)
        self.F = np.zeros(n) if f_qp is None else assemble_vector(dofs, load_local(disc, f_qp), n)
        self.fixed, self.fixed_val = constrained_dofs(disc.mesh, bcs)
        self.free = free = np.ones(n, dtype=bool)
        free[self.fixed] = False
        absB = np.abs(B)
        self.modes = find_pressure_modes(disc, B, absB, self.Mp, free)
        u0 = np.zeros(n)
        u0[self.fixed] = self.fixed_val
        # |B| |u_0|: the prescribed velocities' divergence without cancellation, the scale of the modes' shares
        self.bound = (absB @ np.abs(u0[dofs])[:, :, None])[:, :, 0]
        del absB
        # the upper triangle of the free block, through the pattern kept on disc
        penalty_local = B.transpose(0, 2, 1) @ (Mp_inv @ B)
        penalty_local *= lam[:, None, None]
        A_local += penalty_local
        del penalty_local
        self.A_ff = disc.assemble_velocity(free, A_local, one_off=one_off)
        del A_local
        self.assembled = time.perf_counter()
        try:
            self.factor = factorize(self.A_ff, solver, upper=True, one_off=one_off,
                                    ordering=disc.velocity_ordering(free))
        except SingularSystemError as exc:
            raise SingularSystemError(f"{exc}; the Stokes system is singular - are enough velocities prescribed?") \
                from exc
        self._checked = False

    # ------------------------------------------------------------------ operators

    def scatter(self, local):
        """Cell vectors (c, m) -> the global velocity vector."""
        return assemble_vector(self.dofs, local, self.n)

    def Bu(self, uvec):
        """(c, n_p): ``-int q div u`` per cell."""
        return (self.B @ uvec[self.dofs][:, :, None])[:, :, 0]

    def Bt(self, q):
        """``B^T q`` on the free unknowns."""
        return self.scatter((q[:, None, :] @ self.B)[:, 0, :])[self.free]

    def Mp_apply(self, r):
        return (self.Mp_inv @ r[:, :, None])[:, :, 0]

    def inner(self, a, b) -> float:
        return float(np.einsum("cm,cm->", a, b))

    def back_solve(self, rhs):
        """``A^-1 rhs`` on the free unknowns; the first solve's residual is checked (a singular matrix factorises)."""
        x = self.factor.solve(rhs)
        if not np.all(np.isfinite(x)):
            raise SingularSystemError(
                "the linear solve returned non-finite values; the Stokes system is singular - "
                "are enough velocities prescribed?"
            )
        if not self._checked:
            rel = np.linalg.norm(symmetric_matvec(self.A_ff, x) - rhs) / max(np.linalg.norm(rhs), 1e-300)
            if not rel < 1e-6:
                raise SingularSystemError(
                    f"the linear solve left a relative residual of {rel:.2e}; the Stokes system is "
                    "singular or too ill-conditioned - are enough velocities prescribed?"
                )
            self._checked = True
        return x

    def momentum_residual(self, u, p):
        """``F - K u - B^T p`` on the free unknowns, with the unpenalised ``K``."""
        dofs = self.dofs
        Ku = viscous_apply(self.disc, self.eta, u[dofs]) if self.K is None else (self.K @ u[dofs][:, :, None])[:, :, 0]
        return (self.F - self.scatter(Ku + (p[:, None, :] @ self.B)[:, 0, :]))[self.free]

    def release(self) -> dict:
        """Free the factor (the largest thing in memory); returns its timings."""
        timings = self.factor.timings
        self.factor.release()
        del self.factor
        return timings

    # ------------------------------------------------------------------ the pressure iteration

    def correction(self, r_mom, r_div, stop, max_iterations: int):
        """Solve ``K du + B^T dp = r_mom``, ``B du = -r_div`` on the free unknowns.

        Conjugate gradients on the Schur complement ``S = B A^-1 B^T`` of the augmented system,
        preconditioned by ``lam M_p^-1``: the iterated-penalty update accelerated, one back-solve
        per iteration. ``stop(du)`` says whether the divergence is small enough, and how large it is.
        """
        n, free, lam = self.n, self.free, self.lam
        du = np.zeros(n)
        du[free] = self.back_solve(r_mom - self.Bt(lam[:, None] * self.Mp_apply(r_div)))
        dp = np.zeros_like(r_div)
        r = self.Bu(du) + r_div  # continuity residual of du; CG drives it to zero
        z = lam[:, None] * self.Mp_apply(r)
        d = z.copy()
        rz = self.inner(r, z)
        it, since_best, restarts = 0, 0, 0
        done, best = stop(du)
        while not done and it < max_iterations and restarts < 4:
            it += 1
            w = np.zeros(n)
            w[free] = self.back_solve(self.Bt(d))  # A^-1 B^T d
            q = self.Bu(w)  # S d
            dq = self.inner(d, q)
            if dq <= 0:
                break  # what is left lies in the null space of S
            alpha = rz / dq
            dp += alpha * d
            du -= alpha * w
            r -= alpha * q
            done, res = stop(du)
            log.debug("Stokes CG iteration %d: divergence residual %.3e", it, res)
            best, since_best = (res, 0) if res < 0.5 * best else (best, since_best + 1)
            z = lam[:, None] * self.Mp_apply(r)
            rz_new = self.inner(r, z)
            if since_best >= 25:
                # rounding has cost the directions their conjugacy: restart from the
                # true residual, a few times at most
                r = self.Bu(du) + r_div
                z = lam[:, None] * self.Mp_apply(r)
                rz_new = self.inner(r, z)
                d, since_best, restarts = z.copy(), 0, restarts + 1
            else:
                d = z + (rz_new / rz) * d
            rz = rz_new
        # A du + B^T dp = rhs means K du + B^T (dp + W rho) = r_mom exactly, rho the
        # continuity residual: the multiplier that goes with du is dp + W rho
        dp += lam[:, None] * self.Mp_apply(self.Bu(du) + r_div)
        return du, dp, it


class _Divergence:
    """``||P (B u - target)|| / divergence_scale``, the scale fixed by the first velocity measured."""

    def __init__(self, system: AugmentedSystem, target: np.ndarray, tol: float):
        self.system, self.target, self.tol, self.scale = system, target, tol, None

    def residual(self, uvec):
        return self.system.Bu(uvec) - self.target

    def __call__(self, uvec):
        sys_ = self.system
        if self.scale is None:
            self.scale = divergence_scale(sys_.disc, uvec, data_velocity(sys_.disc, sys_.fixed_val, sys_.f_qp, sys_.eta))
        r = self.residual(uvec)
        res = np.sqrt(max(sys_.inner(r, sys_.Mp_apply(r)), 0.0)) / self.scale
        return res < self.tol, res


def _refine(system: AugmentedSystem, divergence: _Divergence, u, p, *, tol: float, max_iterations: int):
    """Outer iterative refinement on the true saddle-point residuals: the digits that the penalty's
    conditioning costs each inner solve come back. It stops below 1e-12, about this system's rounding
    floor (a few 1e-13 on SolCx), or once a round gains less than a factor 10. Returns the divergence
    residual and the pressure iterations taken; ``u`` and ``p`` are updated in place."""
    div_res, total_it, prev_mom = np.inf, 0, np.inf
    r_mom = system.momentum_residual(u, p)
    scale = max(np.linalg.norm(system.F[system.free]), np.linalg.norm(r_mom), 1e-300)  # one scale, so rounds compare
    for outer in range(4):
        r_div = divergence.residual(u)
        u0 = u.copy()
        du, dp, it = system.correction(r_mom, r_div, lambda du: divergence(u0 + du), max_iterations)
        total_it += it
        u += du
        p += dp
        _, div_res = divergence(u)
        r_mom = system.momentum_residual(u, p)  # the next round's right-hand side
        mom = np.linalg.norm(r_mom) / scale
        log.debug("Stokes refinement %d: momentum residual %.2e, divergence residual %.2e", outer, mom, div_res)
        if div_res < max(tol, 1e-12) and (mom < 1e-12 or mom > 0.1 * prev_mom):
            break
        prev_mom = mom
    return div_res, total_it


def _report_modes(system: AugmentedSystem, report, parts, p, scale):
    """Each mode's divergence left in the solution; the pressure taken orthogonal to every mode but the constant."""
    for mode, entry, part in zip(system.modes, report, parts):
        entry["removed_divergence"] = float(np.sqrt(max(system.inner(part, system.Mp_apply(part)), 0.0)))
        entry["removed_divergence"] /= scale
        if mode.name != "constant":  # the pressure along it is arbitrary: the one orthogonal to it is reported
            Mq = (system.Mp @ mode.q[:, :, None])[:, :, 0]
            p = p - (system.inner(p, Mq) / system.inner(mode.q, Mq)) * mode.q
            log.info("Stokes: the %s pressure mode's share of the boundary data (%.2e) removed", mode.name,
                     entry["fraction"])
    return p


def solve_augmented(disc, eta, bcs, f_qp, *, solver: str, penalty: float, tol: float, max_iterations: int,
                    one_off: bool, started: float, check_converged):
    """Velocity, cell pressure, divergence residual, iterations, timings and pressure modes of one solve.

    ``check_converged(div_res, tol, iterations)`` raises where the iteration stopped short.
    """
    system = AugmentedSystem(disc, eta, bcs, f_qp, solver=solver, penalty=penalty, one_off=one_off)
    t1 = system.assembled
    u = np.zeros(system.n)
    u[system.fixed] = system.fixed_val
    p = np.zeros((disc.mesh.n_cells, disc.n_p))
    # the divergence the modes make unreachable is the target instead of zero (B u = d)
    target, report, parts = mode_components(system.modes, system.Bu(u), system.Mp, system.bound)
    check_volume_conserved(report)
    divergence = _Divergence(system, target, tol)
    div_res, it = _refine(system, divergence, u, p, tol=tol, max_iterations=max_iterations)
    factor_timings = system.release()
    check_converged(div_res, tol, it)
    p = _report_modes(system, report, parts, p, divergence.scale)
    t2 = time.perf_counter()
    return u, p, div_res, it, {"assemble": t1 - started, "solve": t2 - t1, **factor_timings}, report
