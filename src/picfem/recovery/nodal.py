"""Nodal averaging with the shape functions (paper eq. 5)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from .base import register, stress_components_qp

if TYPE_CHECKING:
    from ..stokes.solve import StokesSolution

__all__ = ["nodal_average", "nodal_average_values"]


def nodal_average_values(disc, values_qp: np.ndarray) -> np.ndarray:
    """``int N_a v dOmega / int N_a dOmega`` for every node.

    Parameters
    ----------
    values_qp : (n_cells, n_qp, k) ndarray

    Returns
    -------
    (n_dof_nodes, k) ndarray
    """
    nodes = disc.mesh.cell_dof_nodes  # (c, a)
    n = disc.mesh.n_dof_nodes
    wN = disc.qp.dV[:, :, None] * disc.qp.N[None]  # (c, q, a)
    denom = np.bincount(nodes.ravel(), weights=wN.sum(axis=1).ravel(), minlength=n)
    num = np.swapaxes(wN, 1, 2) @ values_qp
    out = np.stack(
        [np.bincount(nodes.ravel(), weights=num[..., k].ravel(), minlength=n) for k in range(values_qp.shape[-1])],
        axis=-1,
    )
    return out / denom[:, None]


@register("nodal")
def nodal_average(sol: StokesSolution) -> np.ndarray:
    """Stress averaged to the nodes with the shape functions, ``(n_dof_nodes, 3)``."""
    return nodal_average_values(sol.disc, stress_components_qp(sol))
