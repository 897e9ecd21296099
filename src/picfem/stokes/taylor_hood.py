"""The Q2-Q1 (Taylor-Hood) Stokes solve: the saddle point factorised as it stands.

The pressure is continuous, so the penalty of the augmented-Lagrangian solve
(which inverts the pressure mass matrix cell by cell) does not apply. The
symmetric indefinite system

.. math::

    \\begin{pmatrix} K & B^T \\\\ B & 0 \\end{pmatrix}
    \\begin{pmatrix} u \\\\ p \\end{pmatrix} =
    \\begin{pmatrix} F \\\\ 0 \\end{pmatrix}

is factorised once (PARDISO with pivoting, or SuperLU) and its solve refined
on the true residual. Where the boundary conditions leave the pressure free
up to a constant, one pressure unknown is held at zero during the solve and the
constant is fixed afterwards by the normalisation.
"""

from __future__ import annotations

import logging
import time

import numpy as np
import scipy.sparse as sp

from ..fem.sparse import assemble_matrix, assemble_vector
from .assembly import divergence_local, load_local, pressure_mass_local, viscous_local
from .bc import constrained_dofs
from .discretisation import Discretisation
from .linsolve import SingularSystemError, factorize, symmetric_matvec
from .norms import data_velocity, divergence_scale
from .modes import check_volume_conserved, report_entry, unseen

__all__ = ["solve_taylor_hood"]

log = logging.getLogger(__name__)


def _pressure_mass(disc: Discretisation) -> sp.csr_matrix:
    return assemble_matrix(disc.pressure_dofs, pressure_mass_local(disc), disc.n_pressure_dofs)


def _constant_mode(B: sp.csr_matrix, u0: np.ndarray, free: np.ndarray) -> list[dict]:
    """The constant pressure's report (:func:`picfem.stokes.modes.mode_components`) where the free velocities
    cannot see it (every normal velocity prescribed), else an empty list."""
    ones = np.ones(B.shape[0])
    absB = abs(B)
    if not unseen((B.T @ ones)[free], (absB.T @ ones)[free]):
        return []
    entry = report_entry("constant", (B @ u0).sum(), (absB @ np.abs(u0)).sum())
    return [{**entry, "removed_divergence": 0.0}]


def solve_taylor_hood(disc: Discretisation, eta: np.ndarray, bcs, f_qp, *, solver: str, tol: float,
                      one_off: bool = False):
    """Velocity, pressure, divergence residual, refinement steps, timings and pressure modes (see ``solve_stokes``).

    The constant pressure is held at zero in one unknown during the solve where the boundary
    conditions cannot see it (the caller's normalisation fixes it afterwards).
    """
    t0 = time.perf_counter()
    mesh = disc.mesh
    n = disc.n_velocity_dofs
    n_pd = disc.n_pressure_dofs
    dofs = disc.velocity_dofs
    fixed, fixed_val = constrained_dofs(mesh, bcs)
    free = np.ones(n, dtype=bool)
    free[fixed] = False
    u = np.zeros(n)
    u[fixed] = fixed_val

    K_local = viscous_local(disc, eta)
    K_ff = disc.assemble_velocity(free, K_local, one_off=one_off)  # upper triangle of the free block
    B_local = divergence_local(disc)  # (c, 4, 2 a): -int q div v
    pd = disc.pressure_dofs
    rows = np.broadcast_to(pd[:, :, None], B_local.shape).ravel()
    cols = np.broadcast_to(dofs[:, None, :], B_local.shape).ravel()
    B = sp.csr_matrix((B_local.ravel(), (rows, cols)), shape=(n_pd, n))
    F = np.zeros(n) if f_qp is None else assemble_vector(dofs, load_local(disc, f_qp), n)
    # the known velocities move to the right-hand side
    Ku_fixed = assemble_vector(dofs, (K_local @ u[dofs][:, :, None])[:, :, 0], n)
    rhs_u = (F - Ku_fixed)[free]
    rhs_p = -(B @ u)
    del K_local

    modes = _constant_mode(B, u, free)
    check_volume_conserved(modes)
    keep_p = np.ones(n_pd, dtype=bool)
    if modes:
        keep_p[0] = False  # the constant goes to the normalisation
    B_f = B[keep_p][:, free]
    n_f, n_k = int(free.sum()), int(keep_p.sum())
    zero_diag = sp.csr_matrix((np.zeros(n_k), (np.arange(n_k), np.arange(n_k))), shape=(n_k, n_k))
    A = sp.bmat([[K_ff, B_f.T], [None, zero_diag]], format="csr")
    A.sort_indices()
    b = np.concatenate([rhs_u, rhs_p[keep_p]])
    t1 = time.perf_counter()

    try:
        factor = factorize(A, solver, upper=True, indefinite=True, one_off=one_off)
    except SingularSystemError as exc:
        raise SingularSystemError(f"{exc}; the Stokes system is singular - are enough velocities prescribed?") from exc
    x = factor.solve(b)
    scale = max(np.linalg.norm(b), 1e-300)
    rel = np.inf
    steps = 0
    for steps in range(1, 6):  # refinement on the true residual: pivot perturbation costs digits
        if not np.all(np.isfinite(x)):
            break
        r = b - symmetric_matvec(A, x)
        new = np.linalg.norm(r) / scale
        if new < 1e-15 or new > 0.5 * rel:
            rel = min(rel, new)
            break
        rel = new
        x += factor.solve(r)
    if not (np.all(np.isfinite(x)) and rel < 1e-8):
        raise SingularSystemError(
            f"the saddle-point solve left a relative residual of {rel:.2e}; the Stokes system is singular - "
            "are enough velocities prescribed?")
    timings = dict(factor.timings)
    factor.release()
    del factor

    u[free] = x[:n_f]
    p_vec = np.zeros(n_pd)
    p_vec[keep_p] = x[n_f:]

    # ||P div u|| / divergence_scale, P the L2 projection onto the continuous pressure space
    r_div = B @ u
    Mp = _pressure_mass(disc)
    from scipy.sparse.linalg import splu

    proj = splu(Mp.tocsc()).solve(r_div)
    div_res = float(np.sqrt(max(float(r_div @ proj), 0.0)) / divergence_scale(disc, u, data_velocity(disc, fixed_val, f_qp, eta)))
    t2 = time.perf_counter()
    return u, p_vec, div_res, steps, {"assemble": t1 - t0, "solve": t2 - t1, **timings}, modes
