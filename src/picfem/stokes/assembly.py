"""Vectorised element kernels and global assembly for the Stokes system."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .discretisation import Discretisation

__all__ = [
    "viscous_local",
    "viscous_apply",
    "divergence_local",
    "pressure_mass_local",
    "load_local",
    "cell_moments",
    "assemble_matrix",
    "assemble_vector",
    "MatrixPattern",
    "matrix_pattern",
    "assemble_kept",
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


def assemble_matrix(dofs: np.ndarray, local: np.ndarray, n: int) -> sp.csr_matrix:
    """Sum cell matrices ``local (n_cells, m, m)`` into an ``n`` x ``n`` CSR matrix."""
    m = dofs.shape[1]
    rows = np.broadcast_to(dofs[:, :, None], (len(dofs), m, m)).ravel()
    cols = np.broadcast_to(dofs[:, None, :], (len(dofs), m, m)).ravel()
    A = sp.csr_matrix((local.ravel(), (rows, cols)), shape=(n, n))
    A.sum_duplicates()
    return A


def assemble_vector(dofs: np.ndarray, local: np.ndarray, n: int) -> np.ndarray:
    """Sum cell vectors ``local (n_cells, m)`` into a length-``n`` vector."""
    return np.bincount(dofs.ravel(), weights=local.ravel(), minlength=n)


@dataclass(frozen=True, eq=False)
class MatrixPattern:
    """The CSR structure of a matrix summed from cell matrices, with its scatter map.

    Built once per mesh and set of kept unknowns; each new set of cell
    matrices is then summed with one ``bincount`` instead of a COO-to-CSR
    conversion, a duplicate sum and a sub-matrix extraction.

    Attributes
    ----------
    n : int
        Rows (and columns) of the assembled matrix: the kept unknowns.
    indptr, indices : ndarray
        CSR structure, sorted.
    entry : (n_entries,) ndarray of int
        Indices into ``local.ravel()`` of the cell-matrix entries kept.
    slot : (n_entries,) ndarray of int
        Position of each kept entry in the CSR ``data``.
    upper : bool
        Only the upper triangle is stored (for symmetric matrices).
    """

    n: int
    indptr: np.ndarray
    indices: np.ndarray
    entry: np.ndarray
    slot: np.ndarray
    upper: bool

    def assemble(self, local: np.ndarray) -> sp.csr_matrix:
        """The matrix of cell matrices ``local (n_cells, m, m)``."""
        data = np.bincount(self.slot, weights=local.reshape(-1)[self.entry], minlength=len(self.indices))
        return sp.csr_matrix((data, self.indices, self.indptr), shape=(self.n, self.n))


def _kept_entries(dofs: np.ndarray, keep: np.ndarray, upper: bool):
    """``(entries, rows, cols)`` of the cell-matrix entries kept: their indices into ``local.ravel()``
    (32-bit where they fit) and their rows and columns in the kept numbering."""
    new = (np.cumsum(keep) - 1).astype(np.int32)
    n_cells, m = dofs.shape
    # in blocks of cells, 32-bit where it fits: on a 1600 x 800 mesh the
    # entries number 82 million
    idx = np.int32 if n_cells * m * m < 2**31 else np.int64
    block = max(1, 2**22 // (m * m))
    entries, rs, cs = [], [], []
    for s0 in range(0, n_cells, block):
        d = dofs[s0:s0 + block]
        k, nd = keep[d], new[d]  # per cell and local unknown
        mask = k[:, :, None] & k[:, None, :]
        if upper:
            mask &= nd[:, :, None] <= nd[:, None, :]
        e = np.flatnonzero(mask)
        rs.append(np.broadcast_to(nd[:, :, None], mask.shape).reshape(-1)[e])
        cs.append(np.broadcast_to(nd[:, None, :], mask.shape).reshape(-1)[e])
        entries.append((e + s0 * m * m).astype(idx))
    return np.concatenate(entries), np.concatenate(rs), np.concatenate(cs)


def assemble_kept(dofs: np.ndarray, local: np.ndarray, n: int, keep: np.ndarray | None = None, *,
                  upper: bool = False) -> sp.csr_matrix:
    """``assemble_matrix(dofs, local, n)`` restricted to the unknowns ``keep`` (and to the upper
    triangle), summed at once: the same matrix as ``matrix_pattern(...).assemble(local)``, with the
    same structure, for a pattern not worth keeping (one solve)."""
    keep = np.ones(n, dtype=bool) if keep is None else np.asarray(keep, dtype=bool)
    nk = int(keep.sum())
    entry, r, c = _kept_entries(dofs, keep, upper)
    A = sp.csr_matrix((local.reshape(-1)[entry], (r, c)), shape=(nk, nk))
    A.sum_duplicates()
    return A


def matrix_pattern(dofs: np.ndarray, n: int, keep: np.ndarray | None = None, *, upper: bool = False) -> MatrixPattern:
    """The pattern of ``assemble_matrix(dofs, local, n)``, restricted to the unknowns ``keep``.

    Parameters
    ----------
    dofs : (n_cells, m) ndarray of int
    n : int
    keep : (n,) bool ndarray, optional
        Unknowns to keep (rows and columns); all when omitted.
    upper : bool
        Keep only entries with row <= column (of the kept numbering).
    """
    keep = np.ones(n, dtype=bool) if keep is None else np.asarray(keep, dtype=bool)
    nk = int(keep.sum())
    entry, r, c = _kept_entries(dofs, keep, upper)
    # SciPy's COO-to-CSR sum gives the structure; each entry's place in it is
    # then found in the row-major keys, which CSR order sorts
    S = sp.csr_matrix((np.ones(len(entry), dtype=np.float32), (r, c)), shape=(nk, nk))
    S.sum_duplicates()
    keys = np.repeat(np.arange(nk, dtype=np.int64), np.diff(S.indptr))
    keys *= nk
    keys += S.indices
    q = r.astype(np.int64)
    del r
    q *= nk
    q += c
    del c
    slot = np.searchsorted(keys, q).astype(entry.dtype)  # 32-bit where the entries are
    del q, keys
    return MatrixPattern(nk, S.indptr.astype(np.int32), S.indices.astype(np.int32), entry, slot, upper)
