"""Nodal averaging per material side: a stress two-valued on the interface.

Nodal averaging (paper eq. 5) over all the cells around a node smears every
stress component that jumps at a material interface through the node. Here a
node takes one value per side: the average over the cells around it that hold
the same material (cells of one viscosity; a cell whose quadrature points see
several, one the interface still cuts, is a side of its own). The result is a
field per cell, ``(n_cells, n_cell_nodes, 3)``, continuous inside each material
and two-valued where materials meet. Beyond the paper; the companion of
``Fitted``, whose cells are each of one material.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from .base import register, stress_components_qp
from ..fem.nodal import nodal_average_values

if TYPE_CHECKING:
    from ..stokes.solve import StokesSolution

__all__ = ["cell_sides", "nodal_average_sides"]


def cell_sides(eta_qp: np.ndarray) -> np.ndarray:
    """(n_cells,) int: one label per viscosity of the cells of one viscosity; a label of its own for every other cell."""
    eta = np.asarray(eta_qp)
    uniform = eta.min(axis=1) == eta.max(axis=1)
    _, label = np.unique(eta[:, 0], return_inverse=True)
    label = label.ravel().astype(np.int64)
    mixed = np.nonzero(~uniform)[0]
    label[mixed] = label.max(initial=-1) + 1 + np.arange(len(mixed))
    return label


@register("sides")
def nodal_average_sides(sol: StokesSolution) -> np.ndarray:
    """Stress averaged to each node per material side, ``(n_cells, n_cell_nodes, 3)`` (see the module)."""
    nodes = sol.disc.mesh.cell_dof_nodes  # (c, a)
    side = cell_sides(sol.eta_qp)
    key = nodes.astype(np.int64) * (side.max() + 1) + side[:, None]
    _, slot = np.unique(key, return_inverse=True)  # one slot per (node, side)
    slot = slot.reshape(nodes.shape)
    return nodal_average_values(sol.disc, stress_components_qp(sol), slots=slot)[slot]
