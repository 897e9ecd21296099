"""Isoparametric maps: physical points, Jacobians and gradients per cell and point."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .elements import ReferenceElement

__all__ = ["CellValues", "cell_values", "map_points", "map_cell_points", "jacobian", "gradient"]


@dataclass(frozen=True)
class CellValues:
    """Shape functions mapped to every cell at a set of reference points.

    Attributes
    ----------
    N : (n_qp, n_basis) ndarray
        Shape function values (the same for every cell).
    dN : (n_cells, n_qp, n_basis, 2) ndarray
        Physical gradients.
    x : (n_cells, n_qp, 2) ndarray
        Physical points.
    detJ : (n_cells, n_qp) ndarray
        Jacobian determinants (positive).
    dV : (n_cells, n_qp) ndarray
        ``weights * detJ``, the integration weights in physical space.
    """

    N: np.ndarray
    dN: np.ndarray
    x: np.ndarray
    detJ: np.ndarray
    dV: np.ndarray


def jacobian(coords: np.ndarray, dN_ref: np.ndarray) -> np.ndarray:
    """(n_cells, n_qp, 2, 2) ``d x_i / d xi_j`` from node coordinates and reference gradients (n_qp, n_basis, 2)."""
    # batched matmul beats einsum here by 5x (numpy 2): (c, 1, i, a) @ (1, q, a, j)
    return np.swapaxes(coords, 1, 2)[:, None] @ dN_ref[None]


def gradient(nodal: np.ndarray, dN: np.ndarray) -> np.ndarray:
    """(n_cells, n_qp, k, 2) gradient ``d f_k / d x_j`` of nodal values ``(n_cells, n_basis, k)``.

    ``dN`` is ``(n_cells, n_qp, n_basis, 2)``, the physical gradients.
    """
    if dN.strides[0] == 0 and len(dN) > 1:
        # a uniform mesh's broadcast gradients (cell_values(..., uniform=True)): one matrix
        # product for all cells instead of a small one per cell and point (3-10x quicker)
        c, a, k = nodal.shape
        q = dN.shape[1]
        L = np.swapaxes(nodal, 1, 2).reshape(c * k, a) @ dN[0].transpose(1, 0, 2).reshape(a, 2 * q)
        return L.reshape(c, k, q, 2).transpose(0, 2, 1, 3)
    return np.swapaxes(nodal, 1, 2)[:, None] @ dN


def cell_values(
    coords: np.ndarray, element: ReferenceElement, points: np.ndarray, weights=None, *, gradients: bool = True,
    uniform: bool = False,
) -> CellValues:
    """Map ``element`` on every cell.

    Parameters
    ----------
    coords : (n_cells, n_basis, 2) ndarray
        Node coordinates per cell, in the element's local order.
    element : ReferenceElement
    points : (n_qp, 2) ndarray
        Reference points.
    weights : (n_qp,) ndarray, optional
        Quadrature weights; ``dV`` is zero without them.
    gradients : bool
        Compute the physical gradients ``dN`` (``None`` otherwise).
    uniform : bool
        Every cell is a translate of the first (a uniform box mesh): the gradients, Jacobian
        determinants and weights of the first cell serve all, as read-only broadcast views
        (on a 1600 x 800 mesh that is 0.9 GB not held).
    """
    if uniform and len(coords) > 1:
        one = cell_values(coords[:1], element, points, weights, gradients=gradients)
        c = len(coords)
        x = element.values(points)[None] @ coords
        return CellValues(N=one.N, dN=None if one.dN is None else np.broadcast_to(one.dN, (c,) + one.dN.shape[1:]),
                          x=x, detJ=np.broadcast_to(one.detJ, (c,) + one.detJ.shape[1:]),
                          dV=np.broadcast_to(one.dV, (c,) + one.dV.shape[1:]))
    N = element.values(points)
    dN_ref = element.gradients(points)
    J = jacobian(coords, dN_ref)
    detJ = J[..., 0, 0] * J[..., 1, 1] - J[..., 0, 1] * J[..., 1, 0]
    if np.any(detJ <= 0):
        bad = np.unique(np.nonzero(detJ <= 0)[0])
        raise ValueError(
            f"{len(bad)} cell(s) are inverted or degenerate (Jacobian determinant <= 0), "
            f"first cell {bad[0]}; expected counter-clockwise, non-folded cells"
        )
    dN = None
    if gradients:
        inv = np.empty_like(J)
        inv[..., 0, 0] = J[..., 1, 1]
        inv[..., 1, 1] = J[..., 0, 0]
        inv[..., 0, 1] = -J[..., 0, 1]
        inv[..., 1, 0] = -J[..., 1, 0]
        inv /= detJ[..., None, None]
        # dN/dx_k = dN/dxi_j * dxi_j/dx_k
        dN = dN_ref[None] @ inv
    x = N[None] @ coords
    w = np.zeros(len(points)) if weights is None else np.asarray(weights)
    return CellValues(N=N, dN=dN, x=x, detJ=detJ, dV=detJ * w[None, :])


def map_points(coords: np.ndarray, element: ReferenceElement, xi: np.ndarray) -> np.ndarray:
    """Physical position of one reference point per cell.

    Parameters
    ----------
    coords : (n, n_basis, 2) ndarray
        Node coordinates of the cell holding each point.
    xi : (n, 2) ndarray
        Reference coordinates.

    Returns
    -------
    (n, 2) ndarray
    """
    N = element.values(xi)
    return (N[:, None, :] @ coords)[:, 0, :]


def map_cell_points(coords: np.ndarray, element: ReferenceElement, xi: np.ndarray) -> np.ndarray:
    """Physical positions of ``k`` reference points in each cell.

    Parameters
    ----------
    coords : (n_cells, n_basis, 2) ndarray
    xi : (n_cells, k, 2) ndarray

    Returns
    -------
    (n_cells, k, 2) ndarray
    """
    c, k, _ = xi.shape
    N = element.values(xi.reshape(-1, 2)).reshape(c, k, -1)
    return N @ coords
