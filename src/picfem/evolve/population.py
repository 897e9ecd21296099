"""Population control: every cell keeps between ``min_ppc`` and ``max_ppc`` particles.

A cell short of particles gets new ones on the space filler's points of that
cell, each of the material (and viscosity) of the nearest existing particle:
material is never made from nothing. A crowded cell loses, first, the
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
        _, near = cKDTree(positions).query(new_xy)
        positions = np.concatenate([positions, new_xy])
        material = np.concatenate([material, material[near]])
        if viscosity is not None:
            viscosity = np.concatenate([viscosity, viscosity[near]])
        cell = np.concatenate([cell, new_cell])
        added = int(need.sum())
    return positions, material, viscosity, cell, added, removed
