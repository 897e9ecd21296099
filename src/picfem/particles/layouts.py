"""Particle layouts in a cell's reference coordinates [-1, 1]^2.

``spacefiller`` is the layout of the paper's code (Underworld2's
``PerCellSpaceFillerLayout``): one two-dimensional Sobol sequence for the whole
swarm, continued from cell to cell in cell order, so that no two cells hold the
same pattern. Before each particle a seeded uniform number is drawn; where it
exceeds 0.9 one point of the sequence is skipped first, which breaks the moire
patterns a sequence of period ``2^k`` makes with a regular mesh.

The sequence is the Gray-code (Antonov-Saleev) Sobol sequence in the two
dimensions whose primitive polynomials are ``x + 1`` and ``x^2 + x + 1`` with
initial direction numbers ``m = (1)`` and ``m = (1, 1)``; its first point is
``(1/2, 1/2)`` (the centre of the first cell) and its point ``n`` is the XOR of
the direction numbers selected by the bits of ``gray(n) = n ^ (n >> 1)``. That
closed form makes it one vectorised pass over all particles.
"""

from __future__ import annotations

import numpy as np

__all__ = ["LAYOUTS", "layout_points", "sobol_points"]

LAYOUTS = ("spacefiller", "spacefiller-net", "random", "regular")

_BITS = 32
#: probability of skipping one sequence point before a particle
SKIP_PROBABILITY = 0.1


def _direction_numbers(degree: int, poly: int, m_init: tuple[int, ...]) -> np.ndarray:
    """``(_BITS,)`` direction numbers ``v_k = m_k 2^(BITS - k)`` as integers."""
    m = list(m_init)
    for k in range(degree, _BITS):
        # m_k = 2 a_1 m_{k-1} ^ 4 a_2 m_{k-2} ^ ... ^ 2^d m_{k-d} ^ m_{k-d}
        new = m[k - degree] ^ (m[k - degree] << degree)
        for j in range(1, degree):
            if (poly >> (degree - 1 - j)) & 1:
                new ^= m[k - j] << j
        m.append(new)
    return np.array([m[k] << (_BITS - 1 - k) for k in range(_BITS)], dtype=np.uint64)


# Three dimensions: van der Corput (all m_k = 1), then x + 1 (degree 1) and
# x^2 + x + 1 (degree 2, inner coefficient a_1 = 1). The space filler uses the
# last two, as the paper's code does; the net uses the first two, whose first
# 2^m points form a (0, m, 2)-net.
_V = np.stack([
    np.array([1 << (_BITS - 1 - k) for k in range(_BITS)], dtype=np.uint64),
    _direction_numbers(1, 0, (1,)),
    _direction_numbers(2, 1, (1, 1)),
])
_SPACEFILLER_DIMS = (1, 2)
_NET_DIMS = (0, 1)


def sobol_points(index, dims=_SPACEFILLER_DIMS) -> np.ndarray:
    """Points of the two-dimensional Sobol sequence in Gray-code order.

    Parameters
    ----------
    index : (n,) array_like of int
        Positions in the sequence, each in ``0 .. 2^31`` (index 0 is the
        origin, which the space filler never uses).
    dims : pair of int
        Which of the dimensions (0: van der Corput, 1: ``x + 1``, 2:
        ``x^2 + x + 1``) give the two coordinates.

    Returns
    -------
    (n, 2) ndarray
        Points in ``[0, 1)^2``.
    """
    index = np.asarray(index, dtype=np.int64)
    if len(index) == 0:
        return np.zeros((0, 2))
    if index.min() < 0 or index.max() > 1 << (_BITS - 1):
        raise ValueError(f"Sobol indices must lie in 0..2^{_BITS - 1}")
    # Consecutive Gray codes differ in the lowest set bit of k, so point n is
    # the running XOR of v[ctz(k)] for k = 1..n: one accumulate over the
    # prefix of the sequence up to the largest index asked for.
    k = np.arange(1, int(index.max()) + 1, dtype=np.int64)
    ctz = np.frexp((k & -k).astype(float))[1] - 1
    V = _V[list(dims)].T  # (_BITS, 2)
    seq = np.empty((len(k) + 1, 2), dtype=np.uint64)
    seq[0] = 0
    np.bitwise_xor.accumulate(V[ctz], axis=0, out=seq[1:])
    return seq[index].astype(float) * (1.0 / float(1 << _BITS))


def _spacefiller(ppc: int, n_cells: int, seed: int) -> np.ndarray:
    n = ppc * n_cells
    if 2 * n >= 1 << (_BITS - 1):
        raise ValueError(f"the spacefiller layout is limited to {(1 << (_BITS - 2)) - 1} particles, asked for {n}")
    skip = np.random.default_rng(seed).random(n) > 1.0 - SKIP_PROBABILITY
    index = np.arange(1, n + 1, dtype=np.int64) + np.cumsum(skip)
    return (2.0 * sobol_points(index) - 1.0).reshape(n_cells, ppc, 2)


def _spacefiller_net(ppc: int, n_cells: int, seed: int) -> np.ndarray:
    # The first ppc points of the sequence, moved off the cell edges by half a
    # stratum, the same in every cell: with ppc = 2^m every row and column
    # stratum of width 1/ppc holds exactly one particle. A non-zero seed
    # shifts the net on the torus (a Cranley-Patterson rotation).
    u = (sobol_points(np.arange(ppc), _NET_DIMS) + 0.5 / ppc) % 1.0
    if seed:
        u = (u + np.random.default_rng(seed).uniform(0, 1, 2)) % 1.0
    return np.broadcast_to(2 * u - 1, (n_cells, ppc, 2))


def _random(ppc: int, n_cells: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-1.0, 1.0, (n_cells, ppc, 2))


def _regular(ppc: int, n_cells: int, seed: int) -> np.ndarray:
    side = int(round(np.sqrt(ppc)))
    if side * side != ppc:
        raise ValueError(f"the regular layout needs a square number of particles per cell (e.g. 25, 36), got {ppc}")
    g = -1 + (2 * np.arange(side) + 1) / side
    X, Y = np.meshgrid(g, g, indexing="xy")
    return np.broadcast_to(np.column_stack([X.ravel(), Y.ravel()]), (n_cells, ppc, 2))


_MAKERS = {"spacefiller": _spacefiller, "spacefiller-net": _spacefiller_net, "random": _random, "regular": _regular}


def layout_points(layout: str, ppc: int, n_cells: int, seed: int = 0) -> np.ndarray:
    """Reference coordinates of ``ppc`` particles in each of ``n_cells`` cells.

    Parameters
    ----------
    layout : {"spacefiller", "spacefiller-net", "random", "regular"}
        ``spacefiller``: one Sobol sequence continued from cell to cell with
        random skips, as the paper's code does (no two cells alike);
        ``spacefiller-net``: the same Sobol net in every cell (every cell has
        the same luck: the typical error, not the worst);
        ``random``: independent uniform points per cell;
        ``regular``: a ``sqrt(ppc)`` x ``sqrt(ppc)`` sub-grid.
    ppc : int
        Particles per cell, at least 1.
    n_cells : int
        Cells to fill, in cell order.
    seed : int
        Seeds the skips of ``spacefiller`` and the points of ``random``; for
        ``spacefiller-net`` a non-zero seed shifts the net.

    Returns
    -------
    (n_cells, ppc, 2) ndarray
    """
    if isinstance(ppc, bool) or int(ppc) != ppc or ppc < 1:
        raise ValueError(f"particles per cell (ppc) must be a whole number >= 1, got {ppc!r}")
    if layout not in _MAKERS:
        raise ValueError(f"unknown particle layout {layout!r}; expected one of {list(LAYOUTS)}")
    return _MAKERS[layout](int(ppc), int(n_cells), int(seed))
