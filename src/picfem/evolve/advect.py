"""Moving particles with the solved velocity: interpolation, Runge-Kutta stages, the box's walls.

Each stage locates the particles in the mesh (vectorised; a binary search per
axis on a tensor grid), evaluates the velocity with the element's shape
functions, wraps positions across a periodic side and clamps any that would
leave a closed box back inside (and counts them).
"""

from __future__ import annotations

import numpy as np

from ..mesh.locate import locate_inside

__all__ = ["INTEGRATORS", "VelocityField", "velocity_at", "advect", "keep_inside"]

INTEGRATORS = ("rk2", "rk4")


class VelocityField:
    """The finite-element velocity as one polynomial per cell, ready to evaluate at many points.

    Each cell's nodal velocity (both components as one complex number) is turned
    into the coefficients of its monomials ``xi^i eta^j`` once; a point then
    costs one gather per coefficient and a Horner evaluation, instead of
    gathering the cell's nodes, their values and the shape functions.
    """

    def __init__(self, mesh, velocity_dof: np.ndarray):
        el = mesh.element
        p = el.degree
        ij = np.array(el._ij)  # (a, 2) the 1-D node indices of each local node
        nodes1 = np.linspace(-1.0, 1.0, p + 1)
        xi_a, eta_a = nodes1[ij[:, 0]], nodes1[ij[:, 1]]
        powers = [(i, j) for i in range(p + 1) for j in range(p + 1)]
        V = np.stack([xi_a**i * eta_a**j for i, j in powers], axis=1)  # (a, m): monomials at the nodes
        vc = np.ascontiguousarray(velocity_dof, dtype=float).view(np.complex128).reshape(-1)
        coef = np.take(vc, mesh.cell_dof_nodes) @ np.linalg.inv(V).T  # (c, m)
        self._p = p
        # one contiguous array per monomial: 1-D gathers are the fast ones
        self._coef = {ij_: np.ascontiguousarray(coef[:, k]) for k, ij_ in enumerate(powers)}
        self.mesh = mesh

    def __call__(self, xy: np.ndarray, located=None) -> np.ndarray:
        """(n, 2) velocity at points inside the mesh (``located`` = ``(cell, xi)`` where known)."""
        cell, xi = located if located is not None else locate_inside(self.mesh, xy)
        x, y = xi[:, 0], xi[:, 1]
        p = self._p
        out = None
        for i in range(p, -1, -1):  # Horner in xi of polynomials in eta (Horner too)
            row = np.take(self._coef[(i, p)], cell)
            for j in range(p - 1, -1, -1):
                row = row * y + np.take(self._coef[(i, j)], cell)
            out = row if out is None else out * x + row
        return out.view(np.float64).reshape(-1, 2)


def velocity_at(mesh, velocity_dof: np.ndarray, xy: np.ndarray, located=None) -> np.ndarray:
    """(n, 2) finite-element velocity at points inside the mesh, from the nodal values per degree-of-freedom node.

    ``located`` is ``(cell, xi)`` where the caller has it; otherwise the points are located (clamped into the
    box first by the caller: on a tensor grid they are not checked). Many calls on one velocity: use
    :class:`VelocityField`.
    """
    return VelocityField(mesh, velocity_dof)(xy, located)


def keep_inside(mesh, xy: np.ndarray, *, in_place: bool = False) -> tuple[np.ndarray, int]:
    """Positions wrapped across a periodic side and clamped into a closed box; and how many were clamped."""
    xmin, xmax, ymin, ymax = mesh.bounds
    out = xy if in_place else xy.copy()
    eps = 1e-12 * max(xmax - xmin, ymax - ymin)
    x, y = out[:, 0], out[:, 1]  # column reductions: an axis-0 reduction of (n, 2) is ten times slower
    if x.min() >= xmin + eps and x.max() <= xmax - eps and y.min() >= ymin + eps and y.max() <= ymax - eps:
        return out, 0  # every point well inside (most stages): nothing to wrap or clamp
    if mesh.periodic_x:
        out[:, 0] = xmin + np.mod(out[:, 0] - xmin, xmax - xmin)
        clamp_x = np.zeros(len(out), dtype=bool)
    else:
        clamp_x = (out[:, 0] < xmin) | (out[:, 0] > xmax)
        out[:, 0] = np.clip(out[:, 0], xmin + eps, xmax - eps)
    clamp_y = (out[:, 1] < ymin) | (out[:, 1] > ymax)
    out[:, 1] = np.clip(out[:, 1], ymin + eps, ymax - eps)
    return out, int(np.count_nonzero(clamp_x | clamp_y))


def advect(mesh, velocity_dof: np.ndarray, xy: np.ndarray, dt: float, integrator: str = "rk2", *, located=None):
    """Particle positions after one step of ``dt``.

    Parameters
    ----------
    velocity_dof : (n_dof_nodes, 2) ndarray
        The solved velocity (frozen over the step).
    integrator : {"rk2", "rk4"}
        Midpoint rule (second order) or the classical fourth-order Runge-Kutta.
    located : (cell, xi), optional
        Where ``xy`` already lies in the mesh (saves the first stage's location).

    Returns
    -------
    xy : (n, 2) ndarray
    clamped : int
        Stage positions that left a closed box and were put back (summed over stages).
    """
    if integrator not in INTEGRATORS:
        raise ValueError(f"unknown integrator {integrator!r}; expected one of {list(INTEGRATORS)}")
    clamped = 0
    field = VelocityField(mesh, velocity_dof)

    def v(p):  # p is always a temporary of this step
        nonlocal clamped
        p, k = keep_inside(mesh, p, in_place=True)
        clamped += k
        return field(p)

    k1 = field(xy, located) if located is not None else v(xy)
    if integrator == "rk2":
        new = xy + dt * v(xy + 0.5 * dt * k1)
    else:
        k2 = v(xy + 0.5 * dt * k1)
        k3 = v(xy + 0.5 * dt * k2)
        k4 = v(xy + dt * k3)
        new = xy + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    new, k = keep_inside(mesh, new, in_place=True)
    return new, clamped + k
