"""The scale that makes the divergence residual relative."""

from __future__ import annotations

import numpy as np

from ..fem.mapping import gradient

__all__ = ["divergence_scale", "data_velocity"]


def data_velocity(disc, fixed_values: np.ndarray, f_qp: np.ndarray | None, eta: np.ndarray) -> float:
    """A velocity the data can drive: the largest prescribed one, or ``|f| L^2 / eta_max`` from the body force.

    ``L`` is the box's longer side. Where both are zero the flow is zero, and 1 stands in.
    """
    xmin, xmax, ymin, ymax = disc.mesh.bounds
    length = max(xmax - xmin, ymax - ymin)
    u_bc = float(np.abs(fixed_values).max()) if len(fixed_values) else 0.0
    u_f = float(np.abs(f_qp).max()) * length**2 / float(eta.max()) if f_qp is not None else 0.0
    return max(u_bc, u_f) or 1.0


def divergence_scale(disc, u: np.ndarray, u_data: float) -> float:
    """``max(||grad u||, u_data sqrt(|box|) / L)`` for a velocity vector ``u`` (L2 norms, ``L`` the longer side).

    The divergence residual ``||P div u||`` is reported relative to this. The gradient alone
    would do for most flows, but not for one that is a rigid translation or at rest (a
    hydrostatic column), whose gradient is rounding: ``u_data`` (:func:`data_velocity`)
    varying over the box is the floor.
    """
    mesh = disc.mesh
    L = gradient(u[disc.velocity_dofs].reshape(mesh.n_cells, -1, 2), disc.qp.dN)
    grad = np.sqrt(float(np.einsum("cq,cqij,cqij->", disc.qp.dV, L, L)))
    xmin, xmax, ymin, ymax = mesh.bounds
    floor = u_data * np.sqrt((xmax - xmin) * (ymax - ymin)) / max(xmax - xmin, ymax - ymin)
    return max(grad, floor)
