"""The Stokes solve: its inputs checked, the element pair's solver called, the pressure normalised.

Q1/dQ0 and Q2/dPc1 (discontinuous pressure) are solved by an augmented Lagrangian with one direct
factorisation (:mod:`picfem.stokes.augmented`): the answer is the exact discrete saddle point, with no
penalty error left. Q2-Q1's continuous pressure is solved as a saddle point
(:mod:`picfem.stokes.taylor_hood`). Either way a solve that does not reach its tolerance raises.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ..fem.mapping import gradient
from .augmented import solve_augmented
from .discretisation import Discretisation
from .errors import SolveNotConvergedError
from .pressure import NORMALISATIONS, pressure_mean
from .pressure import normalise_pressure as normalise
from .taylor_hood import solve_taylor_hood

__all__ = ["StokesSolution", "solve_stokes", "check_viscosity", "CONVERGED_DIVERGENCE"]


#: A solve whose relative divergence residual stays at or above this (or the ``tol`` asked for, if larger) has
#: failed: :class:`~picfem.stokes.errors.SolveNotConvergedError`, never a result.
CONVERGED_DIVERGENCE = 1e-9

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

    u, p, div_res, it, timings, mode_report = solve_augmented(
        disc, eta, bcs, f_qp, solver=solver, penalty=penalty, tol=tol, max_iterations=max_iterations,
        one_off=one_off, started=t0, check_converged=_check_converged)
    if how:
        p = normalise(disc, p, how)
    return StokesSolution(disc=disc, velocity=u.reshape(-1, 2), pressure=p, eta_qp=eta, div_residual=float(div_res),
                          iterations=it, timings=timings, pressure_modes=mode_report)


def _check_converged(div_res: float, tol: float, iterations: int) -> None:
    limit = max(tol, CONVERGED_DIVERGENCE)
    if not div_res < limit:
        raise SolveNotConvergedError(
            f"the Stokes solve did not converge: divergence residual {div_res:.2e} after {iterations} pressure "
            f"iterations (needs < {limit:.0e}); the result is not a solution", div_residual=div_res,
            iterations=iterations)

