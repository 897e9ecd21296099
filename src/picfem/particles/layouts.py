"""Particle layouts in a cell's reference coordinates [-1, 1]^2."""

from __future__ import annotations

import numpy as np
from scipy.stats import qmc

__all__ = ["LAYOUTS", "layout_points"]

LAYOUTS = ("spacefiller", "random", "regular")


def _spacefiller(ppc: int, n_cells: int, rng) -> np.ndarray:
    # The first ppc points of the unscrambled Sobol sequence, moved off the
    # cell edges by half a stratum; with ppc = 2^m every row and column
    # stratum of width 1/ppc holds exactly one particle. A non-zero seed
    # shifts the net on the torus (a Cranley-Patterson rotation).
    with np.errstate(all="ignore"):
        u = qmc.Sobol(d=2, scramble=False).random(ppc)
    u = (u + 0.5 / ppc) % 1.0
    if rng is not None:
        u = (u + rng.uniform(0, 1, 2)) % 1.0
    return np.broadcast_to(2 * u - 1, (n_cells, ppc, 2))


def _random(ppc: int, n_cells: int, rng) -> np.ndarray:
    return rng.uniform(-1.0, 1.0, (n_cells, ppc, 2))


def _regular(ppc: int, n_cells: int, rng) -> np.ndarray:
    side = int(round(np.sqrt(ppc)))
    if side * side != ppc:
        raise ValueError(f"the regular layout needs a square number of particles per cell (e.g. 25, 36), got {ppc}")
    g = -1 + (2 * np.arange(side) + 1) / side
    X, Y = np.meshgrid(g, g, indexing="xy")
    return np.broadcast_to(np.column_stack([X.ravel(), Y.ravel()]), (n_cells, ppc, 2))


def layout_points(layout: str, ppc: int, n_cells: int, seed: int = 0) -> np.ndarray:
    """Reference coordinates of ``ppc`` particles in each of ``n_cells`` cells.

    Parameters
    ----------
    layout : {"spacefiller", "random", "regular"}
        ``spacefiller``: a Sobol net, the same in every cell (the default of
        the paper's code); ``random``: independent uniform points per cell;
        ``regular``: a ``sqrt(ppc)`` x ``sqrt(ppc)`` sub-grid.
    ppc : int
        Particles per cell, at least 1.
    seed : int
        Seeds ``random``; for ``spacefiller`` a non-zero seed shifts the net.

    Returns
    -------
    (n_cells, ppc, 2) ndarray
    """
    if isinstance(ppc, bool) or int(ppc) != ppc or ppc < 1:
        raise ValueError(f"particles per cell (ppc) must be a whole number >= 1, got {ppc!r}")
    ppc = int(ppc)
    if layout == "spacefiller":
        return _spacefiller(ppc, n_cells, np.random.default_rng(seed) if seed else None)
    if layout == "random":
        return _random(ppc, n_cells, np.random.default_rng(seed))
    if layout == "regular":
        return _regular(ppc, n_cells, None)
    raise ValueError(f"unknown particle layout {layout!r}; expected one of {list(LAYOUTS)}")
