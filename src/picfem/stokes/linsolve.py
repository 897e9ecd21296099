"""Sparse direct solvers for symmetric systems (positive definite, or indefinite saddle points), behind one interface.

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
import threading
import time
from typing import Callable, Protocol

import numpy as np
import scipy.sparse as sp

from .errors import SingularSystemError

__all__ = ["Factor", "factorize", "symmetric_matvec", "available_solvers", "SOLVERS", "PREFERENCE",
           "SingularSystemError", "release_analyses", "kept_state", "warm_up", "ANALYSES_KEPT"]

log = logging.getLogger(__name__)


class Factor(Protocol):
    """A factorised matrix; ``timings`` holds the seconds of its ``analyse`` and ``factorise`` phases.

    ``release()`` frees the factor (a PARDISO handle keeps its analysis for the next matrix of the
    same pattern); a factor is also released when it is collected.
    """

    timings: dict

    def solve(self, b: np.ndarray) -> np.ndarray: ...

    def release(self) -> None: ...


_PARDISO_POOL: list = []  # blank solver handles
# Handles that hold the symbolic analysis (reordering, elimination tree) of a
# sparsity pattern, keyed by the pattern: a study solves many matrices of one
# pattern (one per scheme and ensemble member), and the analysis is the
# larger part of a factorisation (PARDISO phase 11 is ~2x phase 22 here).
_ANALYSED: dict = {}
ANALYSES_KEPT = 4  #: how many patterns' analyses are kept at most (the oldest goes first)
_ANALYSED_MAX = ANALYSES_KEPT
# The pool and the kept analyses are shared by every thread of the process (a single run factorises on
# one thread while its error rule's thread warms MKL up; a user may solve from several): every read and
# change of either holds this lock. A handle taken out belongs to one factor, and no lock is held while
# PARDISO works on it.
_STATE_LOCK = threading.Lock()
# Patterns this large are analysed afresh each time: holding their analysis
# would hold gigabytes.
_REUSE_MAX_NNZ = 5_000_000
# Systems smaller than this are factorised and solved on one MKL thread.
_THREADS_FROM = 100_000
# Fill-reducing orderings (PARDISO iparm 2), for a matrix given no ordering of its own (the penalty
# systems get the mesh lattice's nested dissection, which beats both: benchmarks/solvers.py). METIS
# leaves less fill; minimum degree is analysed in half the time or less. A one-off factorisation (a
# single run) below this size is ordered by minimum degree (analysis and factorisation 0.07 s instead of
# 0.10 s at Q1 N = 133, 0.09 s instead of 0.16 s at Q2 N = 67); where the pattern recurs (a study, a
# time loop) METIS, whose factorisations are 20-30 % quicker, is analysed once and kept.
_MINIMUM_DEGREE_BELOW = 100_000
_MINIMUM_DEGREE, _NESTED_DISSECTION = 0, 2


def _pattern_key(A: sp.csr_matrix, perm: np.ndarray) -> tuple:
    """The key of an analysis: the matrix's pattern and the elimination order it was analysed with."""
    import hashlib

    h = hashlib.blake2b(A.indptr.tobytes(), digest_size=16)
    h.update(A.indices.tobytes())
    h.update(perm.tobytes())
    return (A.shape[0], A.nnz, h.hexdigest())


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
    # The phases are called one by one (pypardiso's set_phase and its call into
    # MKL): analysis (11) once per pattern, numeric factorisation (22) per
    # matrix, solve (33) per right-hand side.
    def __init__(self, A: sp.csr_matrix, upper: bool = False, indefinite: bool = False, one_off: bool = False,
                 ordering: np.ndarray | None = None, quasi_definite: bool = False):
        self._A = A if upper else sp.triu(A, format="csr")
        self._A.sort_indices()
        if not np.diff(self._A.indptr).all():
            raise SingularSystemError("PARDISO could not factorise the matrix: it has an empty row (singular)")
        self._mtype = -2 if indefinite else 2
        # an indefinite matrix's analysis depends on its values (matching, scaling): never reused
        # the user's elimination order (iparm 5), or PARDISO's own (an empty array)
        self._perm = np.zeros(0, dtype=np.int32) if ordering is None else np.ascontiguousarray(ordering, np.int32)
        self._key = (_pattern_key(self._A, self._perm)
                     if (self._A.nnz <= _REUSE_MAX_NNZ and not (indefinite or one_off)) else None)
        # the matrix's own index arrays, zero-based (iparm 35): pypardiso would make 1-based copies at every call
        self._ia = np.ascontiguousarray(self._A.indptr, dtype=np.int32)
        self._ja = np.ascontiguousarray(self._A.indices, dtype=np.int32)
        with _STATE_LOCK:
            self._solver = _ANALYSED.pop(self._key, None)
        self.timings = {"analyse": 0.0, "factorise": 0.0}
        try:
            t0 = time.perf_counter()
            if self._solver is None:
                self._solver = _blank_pardiso(self._mtype, quasi_definite=quasi_definite)
                if ordering is not None:
                    self._solver.set_iparm(5, 1)
                elif one_off and self._A.shape[0] < _MINIMUM_DEGREE_BELOW:
                    self._solver.set_iparm(2, _MINIMUM_DEGREE)
                self._phase(11)
            t1 = time.perf_counter()
            self._phase(22)
            self.timings = {"analyse": t1 - t0, "factorise": time.perf_counter() - t1}
            self.factor_entries = int(self._solver.get_iparm(18))  # the factor's nonzeros, as PARDISO reports them
            log.debug("PARDISO: %d unknowns, %d factor entries, peak %.0f MB (analysis), %.0f MB (factor)",
                      self._A.shape[0], self._solver.get_iparm(18), self._solver.get_iparm(15) / 1024,
                      (self._solver.get_iparm(16) + self._solver.get_iparm(17)) / 1024)
        except OSError as exc:  # MKL's library would not load: nothing to do with the matrix
            self._release(keep=False)
            raise OSError(
                f"PARDISO's MKL library could not be loaded ({exc}); install mkl (pip install mkl), point "
                "PYPARDISO_MKL_RT at libmkl_rt, or choose another linear solver (--solver superlu)") from exc
        except Exception as exc:  # PyPardisoError carries MKL's error code
            self._release(keep=False)
            raise SingularSystemError(f"PARDISO could not factorise the matrix: {exc}") from exc

    def _phase(self, phase, b=None):
        rhs = np.zeros(self._A.shape[0]) if b is None else np.ascontiguousarray(b, dtype=float)
        # threads cost more than they give below ~10^5 unknowns (benchmarks/solvers.py)
        threads = 1 if self._A.shape[0] < _THREADS_FROM else 0
        set_local = getattr(self._solver.libmkl, "MKL_Set_Num_Threads_Local", None)
        previous = set_local(threads) if (threads and set_local is not None) else None
        try:
            return self._call(phase, rhs)
        finally:
            if previous is not None:
                set_local(previous)

    def _call(self, phase: int, b: np.ndarray) -> np.ndarray:
        # MKL's pardiso through pypardiso's loaded library and handle (pt, iparm), with our index arrays
        import ctypes

        s = self._solver
        x = np.zeros_like(b)
        err = ctypes.c_int32(0)
        i32 = ctypes.POINTER(ctypes.c_int32)
        f64 = ctypes.POINTER(ctypes.c_double)
        s.iparm[11] = 0  # CSR, not transposed
        s.iparm[34] = 1  # zero-based indices
        s._mkl_pardiso(s.pt.ctypes.data_as(ctypes.POINTER(s._pt_type[0])), ctypes.byref(ctypes.c_int32(1)),
                       ctypes.byref(ctypes.c_int32(1)), ctypes.byref(ctypes.c_int32(s.mtype)),
                       ctypes.byref(ctypes.c_int32(phase)), ctypes.byref(ctypes.c_int32(self._A.shape[0])),
                       self._A.data.ctypes.data_as(f64), self._ia.ctypes.data_as(i32), self._ja.ctypes.data_as(i32),
                       self._perm.ctypes.data_as(i32), ctypes.byref(ctypes.c_int32(1)), s.iparm.ctypes.data_as(i32),
                       ctypes.byref(ctypes.c_int32(0)), b.ctypes.data_as(f64), x.ctypes.data_as(f64), ctypes.byref(err))
        if err.value != 0:
            raise RuntimeError(f"PARDISO phase {phase} failed with error code {err.value}")
        return x

    def solve(self, b):
        if self._solver is None:
            raise RuntimeError("this factor has been released")
        return self._phase(33, np.asarray(b, dtype=float))

    def release(self) -> None:
        """Free the numeric factor now; the analysis is kept for the next matrix of this pattern."""
        self._release(keep=True)

    def _release(self, keep: bool):
        solver, self._solver = self._solver, None
        if solver is None:
            return
        if keep and self._key is not None:
            solver.free_memory(everything=False)  # the numeric factor goes; the analysis stays
            with _STATE_LOCK:
                if self._key in _ANALYSED:  # another thread kept this pattern's analysis meanwhile
                    spare = solver
                else:
                    _ANALYSED[self._key] = solver
                    spare = None
                old = []
                while len(_ANALYSED) > _ANALYSED_MAX:  # the oldest pattern goes first
                    old.append(_ANALYSED.pop(next(iter(_ANALYSED))))
            for h in old + ([spare] if spare is not None else []):
                h.free_memory(everything=True)
            with _STATE_LOCK:
                _PARDISO_POOL.extend(old + ([spare] if spare is not None else []))
        else:
            solver.free_memory(everything=True)
            with _STATE_LOCK:
                _PARDISO_POOL.append(solver)

    def __del__(self):
        try:
            self._release(keep=True)
        except Exception:  # interpreter shutting down
            return


def _blank_pardiso(mtype: int = 2, *, quasi_definite: bool = False):
    _point_pypardiso_at_mkl()
    from pypardiso import PyPardisoSolver

    with _STATE_LOCK:
        solver = _PARDISO_POOL.pop() if _PARDISO_POOL else None
    if solver is None:
        solver = PyPardisoSolver(mtype=mtype)
    solver.set_matrix_type(mtype)  # 2: real symmetric positive definite; -2: real symmetric indefinite
    # Our own parameters instead of PARDISO's defaults, which refine every
    # solve twice (three times the cost of a back-solve); the Stokes solve
    # refines on the true residuals of the saddle point itself.
    solver.set_iparm(1, 1)
    solver.set_iparm(2, _NESTED_DISSECTION)  # METIS (a one-off below 10^5 unknowns: minimum degree)
    solver.set_iparm(5, 0)  # PARDISO's ordering, unless the caller gives one
    solver.set_iparm(8, 0)  # no iterative refinement inside PARDISO
    indefinite = mtype == -2
    # saddle points (zero pressure block): tiny pivots perturbed to 1e-13, with
    # symmetric scaling and weighted matching, as PARDISO advises for them
    solver.set_iparm(10, 13 if indefinite else 8)
    # (a quasi-definite matrix has an LDL^T in any order: neither, at half the time)
    solver.set_iparm(11, 1 if indefinite and not quasi_definite else 0)
    solver.set_iparm(13, 1 if indefinite and not quasi_definite else 0)
    solver.set_iparm(18, -1)  # report the factor's entries
    return solver


def release_analyses(*, handles: bool = False) -> None:
    """Free every kept symbolic analysis; ``handles``: drop the pool of blank handles too (the next
    factorisation then makes a new one, loading MKL's solver afresh)."""
    with _STATE_LOCK:
        kept = list(_ANALYSED.values())
        _ANALYSED.clear()
    for solver in kept:
        solver.free_memory(everything=True)
    with _STATE_LOCK:
        _PARDISO_POOL.extend(kept)
        if handles:
            _PARDISO_POOL.clear()


def kept_state() -> dict:
    """``{"blank_handles", "kept_analyses"}``: how many PARDISO handles the process holds, and how many
    of them keep an analysis (for tests and diagnostics)."""
    with _STATE_LOCK:
        return {"blank_handles": len(_PARDISO_POOL), "kept_analyses": len(_ANALYSED)}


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

    def release(self) -> None:
        self._solver = None


class _SuperLU:
    def __init__(self, A: sp.csr_matrix):
        import scipy.sparse.linalg as spla

        try:
            self._lu = spla.splu(A.tocsc(), permc_spec="MMD_AT_PLUS_A")
        except RuntimeError as exc:
            raise SingularSystemError(f"SuperLU could not factorise the matrix: {exc}") from exc

    def solve(self, b):
        return self._lu.solve(np.asarray(b, dtype=float))

    def release(self) -> None:
        self._lu = None


SOLVERS: dict[str, tuple[str | None, Callable]] = {
    "pardiso": ("pypardiso", _Pardiso),
    "cholmod": ("cholespy", _Cholmod),
    "superlu": (None, _SuperLU),
}

# Fastest first, by benchmarks/solvers.py on the 2-core reference machine.
PREFERENCE = ("pardiso", "cholmod", "superlu")


_ANNOUNCED: set = set()


def _announce_fallback(solver: str) -> None:
    """Say once per process that ``auto`` runs without PARDISO (pypardiso has wheels for x86-64 only)."""
    if solver != "pardiso" and solver not in _ANNOUNCED:
        _ANNOUNCED.add(solver)
        log.warning("pypardiso (MKL PARDISO) is not installed here (its wheels are for x86-64 only): the linear "
                    "systems are factorised with %s, more slowly", "CHOLMOD" if solver == "cholmod" else "SuperLU")


def available_solvers() -> list[str]:
    """Names of the back-ends whose Python package is installed."""
    return [n for n, (mod, _) in SOLVERS.items() if mod is None or importlib.util.find_spec(mod) is not None]


def warm_up(solver: str = "auto") -> None:
    """Load the back-end's libraries now: MKL loads its PARDISO kernels at the first factorisation
    (~15 ms), which a single run can pay on a second thread while it assembles. No error: a back-end
    that does not load says so when the real factorisation is made."""
    if solver not in ("auto", "pardiso") or "pardiso" not in available_solvers():
        return
    try:
        _Pardiso(sp.csr_matrix(np.ones((1, 1))), upper=True, one_off=True)._release(keep=False)
    except (OSError, SingularSystemError):
        return


def symmetric_matvec(U: sp.csr_matrix, x: np.ndarray) -> np.ndarray:
    """``A x`` for the symmetric matrix ``A`` whose upper triangle is ``U``."""
    return U @ x + U.T @ x - U.diagonal() * x


def factorize(A: sp.spmatrix, solver: str = "auto", *, upper: bool = False, indefinite: bool = False,
              one_off: bool = False, ordering: np.ndarray | None = None, quasi_definite: bool = False) -> Factor:
    """Factorise the symmetric matrix ``A`` with the named back-end.

    Parameters
    ----------
    A : (n, n) sparse matrix
        Symmetric; positive definite unless ``indefinite``.
    solver : {"auto", "pardiso", "cholmod", "superlu"}
        ``cholmod`` (a Cholesky factorisation) takes positive definite matrices only.
    upper : bool
        ``A`` holds only the upper triangle (CSR, sorted) of the matrix.
    indefinite : bool
        ``A`` is indefinite (a saddle point): PARDISO with pivoting (``mtype -2``)
        or SuperLU.
    quasi_definite : bool
        With ``indefinite``: ``A`` is ``[[H, B^T], [B, -G]]`` with ``H`` and ``G`` positive definite, whose
        ``LDL^T`` exists in any elimination order; PARDISO then skips the scaling and weighted matching that
        a zero pressure block needs (the factorisation in about half the time).
    one_off : bool
        No other matrix of this pattern will follow (a single run): PARDISO keeps no analysis and,
        given no ``ordering``, orders it for the quickest analysis (minimum degree, below 10^5 unknowns).
    ordering : (n,) array_like of int, optional
        A fill-reducing elimination order of the unknowns (``ordering[k]`` is eliminated k-th),
        such as :func:`picfem.mesh.dissection.nested_dissection` gives; PARDISO then skips its
        own ordering. The other back-ends order for themselves and ignore it.

    Raises
    ------
    ValueError
        For an unknown or uninstalled back-end, or an ``ordering`` that is no permutation of the unknowns.
    SingularSystemError
        When the back-end reports the matrix singular.
    """
    avail = available_solvers()
    if solver == "auto":
        solver = next(n for n in PREFERENCE if n in avail and not (indefinite and n == "cholmod"))
        _announce_fallback(solver)
    if solver not in SOLVERS:
        raise ValueError(f"unknown linear solver {solver!r}; expected 'auto' or one of {sorted(SOLVERS)}")
    if indefinite and solver == "cholmod":
        raise ValueError("linear solver 'cholmod' factorises positive definite matrices only; this system is a "
                         "saddle point (Q2-Q1): use 'pardiso', 'superlu' or 'auto'")
    if solver not in avail:
        raise ValueError(f"linear solver {solver!r} needs the package {SOLVERS[solver][0]!r}, which is not installed")
    if ordering is not None:
        ordering = np.asarray(ordering)
        n = A.shape[0]
        if (ordering.shape != (n,) or ordering.dtype.kind not in "iu" or ordering.min(initial=0) < 0
                or ordering.max(initial=0) >= n or not np.bincount(ordering, minlength=n).all()):
            raise ValueError(f"ordering must be a permutation of the {A.shape[0]} unknowns")
    log.debug("factorising %d x %d matrix (%d nonzeros) with %s", A.shape[0], A.shape[1], A.nnz, solver)
    if solver == "pardiso":
        return _Pardiso(sp.csr_matrix(A), upper=upper, indefinite=indefinite, one_off=one_off, ordering=ordering,
                        quasi_definite=quasi_definite and indefinite)
    if upper:
        A = A + sp.triu(A, k=1, format="csr").T
    t0 = time.perf_counter()
    factor = SOLVERS[solver][1](sp.csr_matrix(A))
    factor.timings = {"analyse": 0.0, "factorise": time.perf_counter() - t0}  # one phase for these back-ends
    return factor
