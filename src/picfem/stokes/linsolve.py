"""Sparse direct solvers for symmetric positive definite systems, behind one interface.

Each back-end takes a SciPy CSR matrix and returns a :class:`Factor` whose
``solve(b)`` may be called many times. ``"auto"`` picks the first installed of
:data:`PREFERENCE` (measured on the reference machine, see
``benchmarks/README.md``).
"""

from __future__ import annotations

import glob
import importlib.util
import logging
import os
import sys
from typing import Callable, Protocol

import numpy as np
import scipy.sparse as sp

from .errors import SingularSystemError

__all__ = ["Factor", "factorize", "available_solvers", "SOLVERS", "PREFERENCE", "SingularSystemError"]

log = logging.getLogger(__name__)


class Factor(Protocol):
    def solve(self, b: np.ndarray) -> np.ndarray: ...


_PARDISO_POOL: list = []


def _point_pypardiso_at_mkl() -> None:
    # pypardiso falls back to a recursive search of sys.prefix when
    # find_library fails, as it does for pip's MKL; name the library instead.
    if os.environ.get("PYPARDISO_MKL_RT"):
        return
    found = sorted(glob.glob(os.path.join(sys.prefix, "lib", "libmkl_rt.so*")), key=len)
    if found:
        os.environ["PYPARDISO_MKL_RT"] = found[0]


class _Pardiso:
    # Creating a PyPardisoSolver searches the file system for MKL (~0.4 s), so
    # solver handles are pooled and handed back when a factor is released.
    def __init__(self, A: sp.csr_matrix):
        _point_pypardiso_at_mkl()
        from pypardiso import PyPardisoSolver

        self._A = sp.triu(A, format="csr")
        self._A.sort_indices()
        self._solver = _PARDISO_POOL.pop() if _PARDISO_POOL else PyPardisoSolver(mtype=2)
        self._solver.set_matrix_type(2)  # real symmetric positive definite
        try:
            self._solver.factorize(self._A)
        except Exception as exc:  # PyPardisoError carries MKL's error code
            raise SingularSystemError(f"PARDISO could not factorise the matrix: {exc}") from exc

    def solve(self, b):
        return self._solver.solve(self._A, np.asarray(b, dtype=float))

    def __del__(self):
        solver = getattr(self, "_solver", None)
        if solver is not None:
            try:
                solver.free_memory(everything=True)
            except Exception:  # interpreter shutting down
                return
            _PARDISO_POOL.append(solver)


class _Cholmod:
    def __init__(self, A: sp.csr_matrix):
        from cholespy import CholeskySolverD, MatrixType

        A = A.tocsr()
        A.sort_indices()
        self._n = A.shape[0]
        self._solver = CholeskySolverD(
            self._n, A.indptr.astype(np.int32), A.indices.astype(np.int32), A.data, MatrixType.CSR
        )

    def solve(self, b):
        b = np.ascontiguousarray(b, dtype=float)
        x = np.zeros_like(b)
        self._solver.solve(b, x)
        return x


class _SuperLU:
    def __init__(self, A: sp.csr_matrix):
        import scipy.sparse.linalg as spla

        try:
            self._lu = spla.splu(A.tocsc(), permc_spec="MMD_AT_PLUS_A")
        except RuntimeError as exc:
            raise SingularSystemError(f"SuperLU could not factorise the matrix: {exc}") from exc

    def solve(self, b):
        return self._lu.solve(np.asarray(b, dtype=float))


SOLVERS: dict[str, tuple[str | None, Callable]] = {
    "pardiso": ("pypardiso", _Pardiso),
    "cholmod": ("cholespy", _Cholmod),
    "superlu": (None, _SuperLU),
}

# Fastest first, by benchmarks/solvers.py on the 2-core reference machine.
PREFERENCE = ("pardiso", "cholmod", "superlu")


def available_solvers() -> list[str]:
    """Names of the back-ends whose Python package is installed."""
    return [n for n, (mod, _) in SOLVERS.items() if mod is None or importlib.util.find_spec(mod) is not None]


def factorize(A: sp.spmatrix, solver: str = "auto") -> Factor:
    """Factorise the SPD matrix ``A`` with the named back-end.

    Parameters
    ----------
    A : (n, n) sparse matrix
        Symmetric positive definite.
    solver : {"auto", "pardiso", "cholmod", "superlu"}

    Raises
    ------
    ValueError
        For an unknown or uninstalled back-end.
    SingularSystemError
        When the back-end reports the matrix singular.
    """
    avail = available_solvers()
    if solver == "auto":
        solver = next(n for n in PREFERENCE if n in avail)
    if solver not in SOLVERS:
        raise ValueError(f"unknown linear solver {solver!r}; expected 'auto' or one of {sorted(SOLVERS)}")
    if solver not in avail:
        raise ValueError(f"linear solver {solver!r} needs the package {SOLVERS[solver][0]!r}, which is not installed")
    log.debug("factorising %d x %d matrix (%d nonzeros) with %s", A.shape[0], A.shape[1], A.nnz, solver)
    return SOLVERS[solver][1](sp.csr_matrix(A))
