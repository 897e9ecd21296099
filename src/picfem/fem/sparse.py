"""Global assembly: cell matrices and vectors summed into sparse matrices and vectors, and kept patterns.

Independent of what the cells hold: the Stokes system (:mod:`picfem.stokes.assembly`), the L2 projection
of a recovery and the pressure mass matrix all sum through these.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

__all__ = ["assemble_matrix", "assemble_vector", "MatrixPattern", "matrix_pattern", "assemble_kept"]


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
