"""Peak-memory estimate of a run, checked before anything large is built.

The estimate adds what a run holds (quadrature geometry, particles, the
assembled matrix and its pattern) to the larger of its two transient peaks:
the cell matrices while assembling, and the sparse factorisation while
solving. The factor of a 2-D nested-dissection ordering has about
``6 n log2 n`` entries for ``n`` unknowns, at about 12 bytes each in
PARDISO's supernodal storage (both read off PARDISO's own statistics on the
fault-network meshes). With many particles per cell a third transient
dominates: the nearest particle of every quadrature point is found among its
cell's particles, in blocks of cells, about 16 bytes per (quadrature point,
particle) pair of a block, plus about 16 bytes a particle for making and locating the swarm
(fitted to whole runs at 500 to 10,000 particles per cell, Q1 and Q2).
``benchmarks/bench_memory.py`` compares the estimate with measured peaks.
"""

from __future__ import annotations

import math

__all__ = ["estimate_peak_bytes", "available_bytes", "check_memory", "format_bytes"]

_BASE = 0.15 * 2**30  # interpreter, NumPy, SciPy, MKL (measured: 0.15-0.2 GiB for a small run)
_FLOAT = 8
_PARTICLE_HELD = 2 * 8 + 2 * 8 + 8 + 8 + 24  # positions, local coordinates, cell, material, sort keys
_PARTICLE_TRANSIENT = 16  # making and locating the swarm, per particle (see the module's docstring)
_PAIR_TRANSIENT = 16  # the nearest-particle search, per (quadrature point, particle of its cell) pair


def estimate_peak_bytes(n_cells: int, degree: int, *, n_qp: int | None = None, ppc: int = 0,
                        n_unknowns: int | None = None, uniform: bool = False) -> int:
    """Estimated peak resident memory of one run, in bytes.

    Parameters
    ----------
    n_cells : int
    degree : {1, 2}
        Velocity degree (Q1, Q2).
    n_qp : int, optional
        Quadrature points per cell (9 for Q1, 25 for Q2 by default).
    ppc : int
        Particles per cell (0 for a run without particles).
    n_unknowns : int, optional
        Velocity unknowns; about ``2 (degree sqrt(n_cells) + 1)^2`` by default.
    uniform : bool
        Every cell a translate of the first: the quadrature geometry is held for one cell only.
    """
    n_basis = (degree + 1) ** 2
    n_qp = n_qp or (3 if degree == 1 else 5) ** 2
    if n_unknowns is None:
        side = degree * math.sqrt(n_cells) + 1
        n_unknowns = int(2 * side * side)
    m = 2 * n_basis
    # held: shape-function gradients, points, Jacobians, weights at the quadrature
    # points; viscosity and body force there; the free block's matrix and pattern
    held_cell = _FLOAT * n_qp * ((0 if uniform else 2 * n_basis + 2) + 2 + 3)
    nnz_upper = n_cells * m * (m + 1) / 2 * 0.3  # shared entries summed: about 0.3 of the cell entries
    held = n_cells * held_cell + nnz_upper * (8 + 4) + n_cells * m * m * 0.55 * 8  # data+indices, entry+slot
    # particles: positions, local coordinates, cell and material indices, and the
    # layout's sequence while it is made
    n_particles = n_cells * ppc
    held += n_particles * _PARTICLE_HELD
    from ..viscosity.direct import NEAREST_BLOCK_CELLS

    pairs = min(n_cells, NEAREST_BLOCK_CELLS) * n_qp * ppc
    particles = n_particles * _PARTICLE_TRANSIENT + pairs * _PAIR_TRANSIENT
    assembly = n_cells * m * m * _FLOAT * 5  # cell matrices, their transposed copy, penalty, sum
    factor_entries = 6.0 * n_unknowns * math.log2(max(n_unknowns, 2))
    factor = factor_entries * 12 + n_unknowns * 520  # supernodes; the analysis' own peak per unknown
    solve = factor + n_cells * 5 * n_qp * 4 * _FLOAT  # plus the cell-by-cell residuals, in blocks
    return int(_BASE + held + max(assembly, solve, particles))


def available_bytes() -> int | None:
    """Memory available for a new process (psutil's ``available``), or ``None`` where unknown."""
    try:
        import psutil

        return int(psutil.virtual_memory().available)
    except (ImportError, OSError, RuntimeError):
        return None


def format_bytes(b: float) -> str:
    return f"{b / 2**30:.1f} GiB"


def check_memory(estimate: float, *, what: str = "this run", force: bool = False, processes: int = 1) -> None:
    """Raise ``MemoryError`` if ``processes`` runs of ``estimate`` bytes do not fit in the available memory.

    ``force`` skips the check (the run may then be killed by the system).
    """
    if force:
        return
    avail = available_bytes()
    need = estimate * processes
    if avail is not None and need > avail:
        per = f" ({processes} worker processes of {format_bytes(estimate)} each)" if processes > 1 else ""
        raise MemoryError(
            f"{what} needs an estimated {format_bytes(need)} of memory at its peak{per}, but only "
            f"{format_bytes(avail)} is available; use a smaller mesh or fewer particles per cell"
            + (" or fewer --workers" if processes > 1 else "") + ", or --force to try anyway"
        )
