"""Vectorised cell kernels of the Stokes system (the global sums are :mod:`picfem.fem.sparse`'s)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from .discretisation import Discretisation

__all__ = [
    "viscous_local",
    "viscous_apply",
    "divergence_local",
    "pressure_mass_local",
    "load_local",
    "cell_moments",
]


def viscous_local(disc: Discretisation, eta_qp: np.ndarray) -> np.ndarray:
    """Cell matrices of ``int 2 eta edot(u) : edot(v)``.

    Returns
    -------
    (n_cells, 2 n_basis, 2 n_basis) ndarray, unknowns ordered (node, component).
    """
    G = disc.qp.dN  # (c, q, a, 2)
    c, q, a, _ = G.shape
    w = eta_qp * disc.qp.dV
    if disc.mesh.uniform_cells and c > 1:
        # every cell has the first one's gradients: the matrices are the weights times one (2a, 2a)
        # matrix per quadrature point, a single (c, q) x (q, 4a^2) product
        per_point = _viscous_kernel(G[0][:, None], np.ones((q, 1)))  # (q, 2a, 2a)
        return (w @ per_point.reshape(q, -1)).reshape(c, 2 * a, 2 * a)
    return _viscous_kernel(G, w)


def _viscous_kernel(G: np.ndarray, w: np.ndarray) -> np.ndarray:
    """``sum_q w 2 edot(N_b) : edot(N_a)`` per cell from the gradients ``G (c, q, a, 2)`` and weights ``w (c, q)``."""
    c, q, a, _ = G.shape
    wG = w[:, :, None, None] * G
    # M[c, (a, j), (b, i)] = sum_q w dN_a/dx_j dN_b/dx_i
    M = np.matmul(wG.reshape(c, q, 2 * a).transpose(0, 2, 1), G.reshape(c, q, 2 * a)).reshape(c, a, 2, a, 2)
    # 2 edot(u):edot(v) = grad u : grad v + grad u : grad v^T
    K = M.transpose(0, 1, 4, 3, 2).copy()  # [c, a, i, b, j] = w dN_a/dx_j dN_b/dx_i
    lap = M[:, :, 0, :, 0] + M[:, :, 1, :, 1]
    K[:, :, 0, :, 0] += lap
    K[:, :, 1, :, 1] += lap
    return K.reshape(c, 2 * a, 2 * a)


def viscous_apply(disc: Discretisation, eta_qp: np.ndarray, u_cells: np.ndarray) -> np.ndarray:
    """Cell vectors of ``K u`` without the cell matrices: ``int 2 eta edot(u) : grad v``.

    Parameters
    ----------
    u_cells : (n_cells, 2 n_basis) ndarray
        Velocity unknowns per cell, ordered (node, component).

    Returns
    -------
    (n_cells, 2 n_basis) ndarray
    """
    c, q, a, _ = disc.qp.dN.shape
    out = np.empty((c, 2 * a))
    # in blocks of cells: this runs while a factorisation holds most of the memory
    for s in range(0, c, _APPLY_BLOCK):
        G = disc.qp.dN[s:s + _APPLY_BLOCK]  # (b, q, a, 2)
        b = len(G)
        L = np.swapaxes(u_cells[s:s + b].reshape(b, a, 2), 1, 2)[:, None] @ G  # (b, q, i, j) = d u_i / d x_j
        tau = L + np.swapaxes(L, -1, -2)
        tau *= (eta_qp[s:s + b] * disc.qp.dV[s:s + b])[:, :, None, None]
        # f[c, a, i] = sum_q sum_j w tau_ij dN_a/dx_j (tau symmetric)
        out[s:s + b] = (np.swapaxes(G, 1, 2).reshape(b, a, 2 * q) @ tau.reshape(b, 2 * q, 2)).reshape(b, 2 * a)
    return out


_APPLY_BLOCK = 1 << 16


def divergence_local(disc: Discretisation) -> np.ndarray:
    """Cell matrices of ``-int q div u``: (n_cells, n_p, 2 n_basis)."""
    G = disc.qp.dN
    c, q, a, _ = G.shape
    wpsi = disc.qp.dV[:, :, None] * disc.psi_qp  # (c, q, m)
    return -(np.swapaxes(wpsi, 1, 2) @ G.reshape(c, q, 2 * a))


def pressure_mass_local(disc: Discretisation) -> np.ndarray:
    """Cell pressure mass matrices ``int p q``: (n_cells, n_p, n_p)."""
    return np.swapaxes(disc.qp.dV[:, :, None] * disc.psi_qp, 1, 2) @ disc.psi_qp


def load_local(disc: Discretisation, f_qp: np.ndarray) -> np.ndarray:
    """Cell vectors of ``int f . v`` for a body force at the quadrature points.

    Parameters
    ----------
    f_qp : (n_cells, n_qp, 2) ndarray

    Returns
    -------
    (n_cells, 2 n_basis) ndarray
    """
    return cell_moments(disc, f_qp).reshape(disc.mesh.n_cells, -1)


def cell_moments(disc: Discretisation, values_qp: np.ndarray) -> np.ndarray:
    """``int N_a v_k`` per cell of values at the quadrature points ``(n_cells, n_qp, k)``: ``(n_cells, n_basis, k)``."""
    c = disc.mesh.n_cells
    dV = disc.qp.dV
    if dV.strides[0] == 0 and c > 1:  # a uniform mesh: one (q, a) weight matrix for all cells
        q, a = disc.qp.N.shape
        k = values_qp.shape[-1]
        wN = dV[0][:, None] * disc.qp.N
        out = (np.swapaxes(values_qp, 1, 2).reshape(k * c, q) @ wN).reshape(c, k, a)
        return np.swapaxes(out, 1, 2)
    wN = dV[:, :, None] * disc.qp.N[None]  # (c, q, a)
    return np.swapaxes(wN, 1, 2) @ values_qp


