"""Cell-wise averaging of quadrature-point viscosities, as ASPECT's ``Material averaging`` does.

Applied after any pre-processing scheme, each operator replaces the values at
one cell's quadrature points by something computed from them alone:

``none``
    The values as they are.
``arithmetic``, ``harmonic``, ``geometric``
    The cell's mean, unweighted over its quadrature points (as ASPECT's).
``pick-largest``
    The cell's largest value.
``project-q1``
    The values' L2 projection onto the cell's bilinear functions (a
    discontinuous Q1 field), evaluated back at the quadrature points and
    clamped to the global minimum and maximum of the values before the
    projection. This is ASPECT's matrix-free Stokes solver with its default
    ``project to Q1 only viscosity``; its assembled-matrix path clamps per cell.
"""

from __future__ import annotations

import numpy as np

__all__ = ["AVERAGING", "average_viscosity"]

AVERAGING = ("none", "arithmetic", "harmonic", "geometric", "pick-largest", "project-q1")


def _project_q1(disc, eta: np.ndarray) -> np.ndarray:
    from ..fem.elements import Q1

    N = Q1.values(disc.quadrature.points)  # (q, 4), bilinear in the reference cell
    wN = disc.qp.dV[:, :, None] * N[None]  # (c, q, 4)
    M = np.swapaxes(wN, 1, 2) @ N[None]  # (c, 4, 4) the cell's Q1 mass matrix
    rhs = np.einsum("cqi,cq->ci", wN, eta)
    coef = np.linalg.solve(M, rhs[:, :, None])[:, :, 0]
    return np.clip(coef @ N.T, eta.min(), eta.max())


def average_viscosity(eta_qp: np.ndarray, disc, name: str = "none") -> np.ndarray:
    """``eta_qp`` averaged cell by cell with the operator ``name`` (a new array; see the module).

    Parameters
    ----------
    eta_qp : (n_cells, n_qp) ndarray
        Positive values.
    disc : Discretisation

    Raises
    ------
    ValueError
        For an unknown operator name (listing the valid ones).
    """
    if name not in AVERAGING:
        raise ValueError(f"unknown averaging {name!r}; expected one of {list(AVERAGING)}")
    eta = np.asarray(eta_qp, dtype=float)
    if name == "none":
        return eta
    if name == "project-q1":
        return _project_q1(disc, eta)
    if name == "arithmetic":
        cell = eta.mean(axis=1)
    elif name == "harmonic":
        cell = 1.0 / (1.0 / eta).mean(axis=1)
    elif name == "geometric":
        cell = np.exp(np.log(eta).mean(axis=1))
    else:  # pick-largest
        cell = eta.max(axis=1)
    return np.repeat(cell[:, None], eta.shape[1], axis=1)
