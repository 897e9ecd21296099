"""Nested dissection of a structured mesh's node lattice: a fill-reducing elimination order.

The lattice is cut in two by a line of nodes across its longer side, each half
likewise, and so on down to boxes of a few cells; a box's own nodes come first,
then its two halves' (each ordered the same way), its cutting line last. On a
structured mesh the cuts are known from the shape alone, so the order costs a
few milliseconds, where a graph partitioner (METIS inside PARDISO) takes longer
than the factorisation it orders and leaves more fill (``benchmarks/solvers.py``).

The cuts run along lattice lines that lie on cell edges (every ``degree``-th
line), the only lines that separate: nodes of one cell are coupled.
"""

from __future__ import annotations

import numpy as np

__all__ = ["nested_dissection"]

# Boxes up to this many cells across are not cut further.
_LEAF_CELLS = 4
_NEVER = np.iinfo(np.int64).max


def _bisect(n: int, step: int, levels: int, first: int = 0):
    """Cut the nodes ``first .. n - 1`` of one axis ``levels`` times.

    Returns the (levels, n) digits of each node (0: lower half, 1: upper half,
    2: on the cut; 0 once cut or too short to cut) and the level at which
    each node lies on a cut (``_NEVER`` for none).
    """
    idx = np.arange(n)
    lo, hi = np.full(n, first), np.full(n, n - 1)
    digits = np.zeros((levels, n), dtype=np.int64)
    cut_at = np.full(n, _NEVER)
    for level in range(levels):
        live = (cut_at == _NEVER) & (hi - lo >= 2 * step) & (idx >= first)
        mid = step * ((lo + hi) // (2 * step))  # a cell edge strictly inside the interval
        d = np.where(idx < mid, 0, np.where(idx > mid, 1, 2))
        digits[level] = np.where(live, d, 0)
        cut_at = np.where(live & (d == 2), level, cut_at)
        hi = np.where(live & (d == 0), mid - 1, hi)
        lo = np.where(live & (d == 1), mid + 1, lo)
    return digits, cut_at


def nested_dissection(mx: int, my: int, degree: int = 1, periodic_x: bool = False) -> np.ndarray:
    """Elimination order of the nodes of an ``mx`` x ``my`` lattice, numbered ``j * mx + i``.

    Parameters
    ----------
    mx, my : int
        Nodes per row and per column (for a periodic lattice, the distinct columns).
    degree : {1, 2}
        Lattice lines per cell: cuts lie on every ``degree``-th line.
    periodic_x : bool
        Column ``mx - 1`` neighbours column 0: column 0 is cut first, which opens
        the ring into a strip.

    Returns
    -------
    (mx * my,) ndarray of int
        Node numbers in the order they are to be eliminated.
    """
    # the axis of each cut, the longer side of the (nearly equal) boxes of that level
    w, h = (mx if periodic_x else mx - 1) // degree, (my - 1) // degree  # cells across
    axes = []
    if periodic_x:
        axes.append(0)
        w -= 1
    while max(w, h) > _LEAF_CELLS:
        if w >= h:
            axes.append(0)
            w = (w - 1) // 2
        else:
            axes.append(1)
            h = (h - 1) // 2
    n_levels = len(axes)
    # each node's key: its digits, one base-3 digit per level, with those after its own cut zero
    weight = 3 ** np.arange(n_levels, -1, -1, dtype=np.int64)  # weight[k + 1]: level k's digit
    keys, cuts = [], []
    for axis, n in ((0, mx), (1, my)):
        levels = np.flatnonzero(np.asarray(axes, dtype=int) == axis)
        if axis == 0 and periodic_x:  # column 0 is the first cut; the strip 1 .. mx - 1 is cut as usual
            digits, cut_at = _bisect(n, degree, len(levels) - 1, first=1)
            on_zero = np.arange(n) == 0
            digits = np.vstack([np.where(on_zero, 2, 0)[None], digits])
            cut_at = np.where(on_zero, 0, np.where(cut_at == _NEVER, _NEVER, cut_at + 1))
        else:
            digits, cut_at = _bisect(n, degree, len(levels))
        keys.append((digits * weight[levels + 1][:, None]).sum(axis=0))
        # the position (in weight) of each node's last digit that counts: its cut's, or the last level's
        last = np.full(n, n_levels)
        cut = cut_at != _NEVER
        last[cut] = levels[cut_at[cut]] + 1
        cuts.append(last)
    (kx, ky), (cx, cy) = keys, cuts
    last = weight[np.minimum(cy[:, None], cx[None, :])]  # the weight of a node's last digit that counts
    key = (ky[:, None] + kx[None, :]) // last * last
    return np.argsort(key.ravel(), kind="stable")
