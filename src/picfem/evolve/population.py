"""Population control: every cell keeps between ``min_ppc`` and ``max_ppc`` particles.

A cell short of particles gets new ones on the space filler's points of that
cell, each of the material (and viscosity) of the nearest existing particle of
that cell (of the nearest anywhere where the cell is empty): material is never
made from nothing. A crowded cell loses, first, the
particles closest to another particle of the cell (where they are most
redundant). The area of each material is its particle share of each cell times
the cell's area, summed.
"""

from __future__ import annotations

import numpy as np

from ..fem.mapping import map_cell_points
from ..particles.layouts import layout_points

__all__ = ["control_population", "material_areas"]


def material_areas(mesh, cell: np.ndarray, material: np.ndarray, n_materials: int, cell_area: np.ndarray):
    """(n_materials,) area of each material from the particles' shares of their cells."""
    counts = np.bincount(cell * n_materials + material, minlength=mesh.n_cells * n_materials)
    counts = counts.reshape(mesh.n_cells, n_materials).astype(float)
    total = counts.sum(axis=1, keepdims=True)
    share = np.divide(counts, total, out=np.zeros_like(counts), where=total > 0)
    return share.T @ cell_area


def control_population(mesh, positions, material, viscosity, cell, *, min_ppc: int, max_ppc: int, seed: int = 0):
    """Add particles to sparse cells and remove them from crowded ones.

    Parameters
    ----------
    positions : (n, 2) ndarray
    material : (n,) ndarray of int
    viscosity : (n,) ndarray or None
        Per-particle viscosity (a viscosity field), carried like the material.
    cell : (n,) ndarray of int
        Each particle's cell.

    Returns
    -------
    positions, material, viscosity, cell : ndarrays
        The new population (unsorted).
    added, removed : int
    """
    from scipy.spatial import cKDTree

    counts = np.bincount(cell, minlength=mesh.n_cells)
    added = removed = 0
    # crowded cells: drop the particles nearest to a neighbour of their own cell
    over = counts > max_ppc
    if over.any():
        idx = np.nonzero(over[cell])[0]
        tree = cKDTree(positions[idx])
        d, j = tree.query(positions[idx], k=2)
        same = cell[idx[j[:, 1]]] == cell[idx]
        nn = np.where(same, d[:, 1], np.inf)
        # rank inside each cell by nearest-neighbour distance, smallest first
        order = np.lexsort((nn, cell[idx]))
        ranked_cells = cell[idx][order]
        start = np.searchsorted(ranked_cells, ranked_cells, side="left")
        rank = np.arange(len(order)) - start
        drop = order[rank < (counts[ranked_cells] - max_ppc)]
        keep = np.ones(len(positions), dtype=bool)
        keep[idx[drop]] = False
        removed = int(len(drop))
        positions, material, cell = positions[keep], material[keep], cell[keep]
        viscosity = None if viscosity is None else viscosity[keep]
        counts = np.bincount(cell, minlength=mesh.n_cells)
    # sparse cells: new particles on the space filler's points, material from the nearest particle
    short = np.nonzero(counts < min_ppc)[0]
    if len(short):
        need = min_ppc - counts[short]
        local = layout_points("spacefiller", min_ppc, len(short), seed=seed)
        take = np.arange(min_ppc)[None, :] < need[:, None]
        new_xy = map_cell_points(mesh.cell_coords[short], mesh.element, local)[take]
        new_cell = np.repeat(short, need)
        if len(positions) == 0:
            raise ValueError("population control: no particle left to take a material from")
        near = _nearest_in_own_cell(positions, cell, short, counts[short], new_xy, need)
        empty = near < 0  # a cell with no particle left: the nearest anywhere
        if empty.any():
            _, near[empty] = cKDTree(positions).query(new_xy[empty])
        positions = np.concatenate([positions, new_xy])
        material = np.concatenate([material, material[near]])
        if viscosity is not None:
            viscosity = np.concatenate([viscosity, viscosity[near]])
        cell = np.concatenate([cell, new_cell])
        added = int(need.sum())
    return positions, material, viscosity, cell, added, removed


def _nearest_in_own_cell(positions, cell, short, have, new_xy, need) -> np.ndarray:
    """Index of the nearest existing particle of the same cell for each new point (-1 where the cell is empty)."""
    width = int(have.max()) if len(have) else 0
    out = np.full(len(new_xy), -1, dtype=np.int64)
    if width == 0:
        return out
    slot = np.full(cell.max() + 1 if len(cell) else 0, -1, dtype=np.int64)
    slot[short] = np.arange(len(short))
    mine = np.nonzero(slot[cell] >= 0)[0] if len(slot) else np.zeros(0, dtype=np.int64)
    mine = mine[np.argsort(cell[mine], kind="stable")]
    s = slot[cell[mine]]
    start = np.searchsorted(s, np.arange(len(short)))
    pad = np.full((len(short), width), -1, dtype=np.int64)
    pad[s, np.arange(len(mine)) - start[s]] = mine
    rows = np.repeat(np.arange(len(short)), need)  # the short cell of each new point
    cand = pad[rows]  # (n_new, width)
    d2 = ((positions[np.maximum(cand, 0)] - new_xy[:, None, :]) ** 2).sum(axis=-1)
    d2[cand < 0] = np.inf
    best = np.argmin(d2, axis=1)
    found = np.isfinite(d2[np.arange(len(new_xy)), best])
    out[found] = cand[found, best[found]]
    return out
