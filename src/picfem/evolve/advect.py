"""Moving particles with the solved velocity: interpolation, Runge-Kutta stages, the box's walls.

Each stage locates the particles in the mesh (vectorised; a binary search per
axis on a tensor grid), evaluates the velocity with the element's shape
functions, wraps positions across a periodic side and clamps any that would
leave a closed box back inside (and counts them).
"""

from __future__ import annotations

import numpy as np

from ..mesh.locate import locate_inside

__all__ = ["INTEGRATORS", "velocity_at", "advect", "keep_inside"]

INTEGRATORS = ("rk2", "rk4")


def velocity_at(mesh, velocity_dof: np.ndarray, xy: np.ndarray, located=None) -> np.ndarray:
    """(n, 2) finite-element velocity at points inside the mesh, from the nodal values per degree-of-freedom node.

    ``located`` is ``(cell, xi)`` where the caller has it; otherwise the points are located (clamped into the
    box first by the caller: on a tensor grid they are not checked).
    """
    cell, xi = located if located is not None else locate_inside(mesh, xy)
    N = mesh.element.values(xi)  # (n, a)
    # np.take gathers rows ten times faster than fancy indexing here
    nodes = np.take(mesh.cell_dof_nodes, cell, axis=0)  # (n, a)
    # both components at once as one complex number per node: one 1-D gather and one row-wise dot
    vc = np.ascontiguousarray(velocity_dof, dtype=float).view(np.complex128).reshape(-1)
    return np.einsum("na,na->n", N, np.take(vc, nodes)).view(np.float64).reshape(-1, 2)


def keep_inside(mesh, xy: np.ndarray, *, in_place: bool = False) -> tuple[np.ndarray, int]:
    """Positions wrapped across a periodic side and clamped into a closed box; and how many were clamped."""
    xmin, xmax, ymin, ymax = mesh.bounds
    out = xy if in_place else xy.copy()
    eps = 1e-12 * max(xmax - xmin, ymax - ymin)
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

    def v(p):  # p is always a temporary of this step
        nonlocal clamped
        p, k = keep_inside(mesh, p, in_place=True)
        clamped += k
        return velocity_at(mesh, velocity_dof, p)

    k1 = velocity_at(mesh, velocity_dof, xy, located) if located is not None else v(xy)
    if integrator == "rk2":
        new = xy + dt * v(xy + 0.5 * dt * k1)
    else:
        k2 = v(xy + 0.5 * dt * k1)
        k3 = v(xy + 0.5 * dt * k2)
        k4 = v(xy + dt * k3)
        new = xy + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    new, k = keep_inside(mesh, new, in_place=True)
    return new, clamped + k
