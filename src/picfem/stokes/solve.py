"""The Stokes solve: augmented Lagrangian with one direct factorisation.

The pressure spaces (dQ0, dPc1) are discontinuous, so the penalty term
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

from .assembly import (
    assemble_matrix,
    assemble_vector,
    divergence_local,
    load_local,
    pressure_mass_local,
    viscous_local,
)
from .bc import constrained_dofs
from .discretisation import Discretisation
from .linsolve import SingularSystemError, factorize

__all__ = ["StokesSolution", "solve_stokes", "check_viscosity"]

log = logging.getLogger(__name__)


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
    J = np.einsum("cai,qaj->cqij", disc.mesh.cell_coords, disc.mesh.element.gradients(disc.quadrature.points))
    sv = np.linalg.svd(J, compute_uv=False)  # (c, q, 2)
    return (sv[..., 0] / sv[..., 1]).max(axis=1)


@dataclass
class StokesSolution:
    """Discrete velocity and pressure.

    Attributes
    ----------
    disc : Discretisation
    velocity : (n_dof_nodes, 2) ndarray
        Nodal velocity per degree-of-freedom node (periodic twins share one).
    pressure : (n_cells, n_p) ndarray
        Coefficients of the discontinuous pressure basis per cell.
    eta_qp : (n_cells, n_qp) ndarray
        The viscosity used.
    div_residual : float
        ``||P div u|| / ||grad u||`` (L2 norms; ``P`` the projection onto the
        pressure space): the discrete incompressibility error.
    iterations : int
        Pressure (conjugate-gradient) iterations taken.
    timings : dict
        Seconds spent in ``assemble`` and ``solve``.
    """

    disc: Discretisation
    velocity: np.ndarray
    pressure: np.ndarray
    eta_qp: np.ndarray
    div_residual: float
    iterations: int
    timings: dict = field(default_factory=dict)

    @property
    def node_velocity(self) -> np.ndarray:
        """(n_nodes, 2) velocity at every mesh node."""
        return self.velocity[self.disc.mesh.node_dof]

    def cell_velocity(self) -> np.ndarray:
        """(n_cells, n_basis, 2) nodal velocity per cell."""
        return self.velocity[self.disc.mesh.cell_dof_nodes]

    def velocity_gradient_qp(self) -> np.ndarray:
        """(n_cells, n_qp, 2, 2) ``d v_i / d x_j`` at the quadrature points."""
        return np.einsum("cai,cqaj->cqij", self.cell_velocity(), self.disc.qp.dN)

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
    penalty: float = 1e3,
    tol: float = 1e-13,
    max_iterations: int = 300,
    normalise_pressure: bool = True,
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
        Linear solver back-end, see :func:`picfem.stokes.linsolve.factorize`.
    penalty : float
        Penalty factor relative to each cell's largest viscosity. It sets
        how fast the iteration converges, not the answer.
    tol : float
        Stop when the relative divergence residual falls below this (or when
        rounding stops it falling; a residual above 1e-9 is logged as a warning).
    max_iterations : int
    normalise_pressure : bool
        Shift the pressure to zero mean (for problems where it is defined
        up to a constant only).

    Raises
    ------
    ValueError
        For a viscosity or body force of the wrong shape or value.
    SingularSystemError
        When the system is singular (for instance too few boundary conditions).
    """
    t0 = time.perf_counter()
    mesh = disc.mesh
    n_cells, n_qp = mesh.n_cells, disc.n_qp
    eta = check_viscosity(eta_qp, (n_cells, n_qp))
    if body_force_qp is None:
        f_qp = np.zeros((n_cells, n_qp, 2))
    else:
        f_qp = np.asarray(body_force_qp, dtype=float)
        if f_qp.shape != (n_cells, n_qp, 2):
            raise ValueError(f"body_force_qp must have shape {(n_cells, n_qp, 2)}, got {f_qp.shape}")
        if not np.all(np.isfinite(f_qp)):
            raise ValueError("body_force_qp must be finite")
    if not (np.isfinite(penalty) and penalty > 0):
        raise ValueError(f"penalty must be positive and finite, got {penalty!r}")

    dofs = disc.velocity_dofs
    n = disc.n_velocity_dofs
    K = viscous_local(disc, eta)
    B = divergence_local(disc)
    Mp = pressure_mass_local(disc)
    Mp_inv = np.linalg.inv(Mp)
    lam = penalty * eta.max(axis=1) * _aspect_ratio(disc)
    MB = np.matmul(Mp_inv, B)  # (c, n_p, m)
    A_loc = K + lam[:, None, None] * np.matmul(B.transpose(0, 2, 1), MB)
    A = assemble_matrix(dofs, A_loc, n)
    F = assemble_vector(dofs, load_local(disc, f_qp), n)

    fixed, fixed_val = constrained_dofs(mesh, bcs)
    free = np.ones(n, dtype=bool)
    free[fixed] = False
    u = np.zeros(n)
    u[fixed] = fixed_val
    A_ff = A[free][:, free]
    rhs0 = F[free] - A[free][:, fixed] @ fixed_val
    t1 = time.perf_counter()

    try:
        factor = factorize(A_ff, solver)
    except SingularSystemError as exc:
        raise SingularSystemError(f"{exc}; the Stokes system is singular - are enough velocities prescribed?") from exc
    # Conjugate gradients on the pressure Schur complement S = B A^-1 B^T of the
    # augmented system, preconditioned by lam M_p^-1: the iterated-penalty
    # (Uzawa) update accelerated by Krylov, one back-solve per iteration.
    Bt = lambda q: assemble_vector(dofs, np.einsum("cmx,cm->cx", B, q), n)[free]  # noqa: E731
    Mp_apply = lambda r: np.einsum("cmn,cn->cm", Mp_inv, r)  # noqa: E731

    def back_solve(rhs):
        x = factor.solve(rhs)
        if not np.all(np.isfinite(x)):
            raise SingularSystemError(
                "the linear solve returned non-finite values; the Stokes system is singular - "
                "are enough velocities prescribed?"
            )
        return x

    u_f = back_solve(rhs0)
    resid = A_ff @ u_f - rhs0
    rel = np.linalg.norm(resid) / max(np.linalg.norm(rhs0), 1e-300)
    if not rel < 1e-6:
        raise SingularSystemError(
            f"the linear solve left a relative residual of {rel:.2e}; the Stokes system is "
            "singular or too ill-conditioned - are enough velocities prescribed?"
        )
    u[free] = u_f
    ue = u[dofs]
    L = np.einsum("cai,cqaj->cqij", ue.reshape(n_cells, -1, 2), disc.qp.dN)
    grad_norm = np.sqrt(float(np.einsum("cq,cqij,cqij->", disc.qp.dV, L, L))) or 1.0

    def divergence(uvec):
        r = np.einsum("cmx,cx->cm", B, uvec[dofs])  # B u = -int q div u
        return r, np.sqrt(max(float(np.einsum("cm,cm->", r, Mp_apply(r))), 0.0)) / grad_norm

    p = np.zeros((n_cells, disc.n_p))
    r, div_res = divergence(u)
    z = lam[:, None] * Mp_apply(r)
    d = z.copy()
    rz = float(np.einsum("cm,cm->", r, z))
    it = 0
    best, since_best, restarts = div_res, 0, 0
    while div_res >= tol and it < max_iterations and restarts < 4:
        it += 1
        w = back_solve(Bt(d))  # A^-1 B^T d
        wu = np.zeros(n)
        wu[free] = w
        q = np.einsum("cmx,cx->cm", B, wu[dofs])  # S d
        dq = float(np.einsum("cm,cm->", d, q))
        if dq <= 0:
            break  # the residual lies in the null space of S: nothing left to correct
        alpha = rz / dq
        p += alpha * d
        u[free] -= alpha * w
        r, div_res = divergence(u)
        log.debug("Stokes CG iteration %d: divergence residual %.3e", it, div_res)
        best, since_best = (div_res, 0) if div_res < 0.5 * best else (best, since_best + 1)
        z = lam[:, None] * Mp_apply(r)
        rz_new = float(np.einsum("cm,cm->", r, z))
        if since_best >= 25:
            # rounding has cost the search directions their conjugacy: restart from the
            # true residual; stop after a few restarts that do not help
            d, since_best, restarts = z.copy(), 0, restarts + 1
        else:
            d = z + (rz_new / rz) * d
        rz = rz_new
    if div_res >= 1e-9:
        log.warning("Stokes iteration stopped after %d updates at divergence residual %.2e", it, div_res)
    if normalise_pressure:
        area = disc.qp.dV.sum()
        mean = np.einsum("cq,cqm,cm->", disc.qp.dV, disc.psi_qp, p) / area
        p = p.copy()
        p[:, 0] -= mean
    t2 = time.perf_counter()
    return StokesSolution(
        disc=disc,
        velocity=u.reshape(-1, 2),
        pressure=p,
        eta_qp=eta,
        div_residual=float(div_res),
        iterations=it,
        timings={"assemble": t1 - t0, "solve": t2 - t1},
    )
