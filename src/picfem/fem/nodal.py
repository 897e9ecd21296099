"""Values at the quadrature points averaged to the nodes with the shape functions (the paper's eq. 5).

The primitive below both the pre-processing (``Node``'s harmonic averaging of viscosities) and the
post-processing (nodal averaging of the stress, and per material side).
"""

from __future__ import annotations

import numpy as np

__all__ = ["nodal_average_values"]


def nodal_average_values(disc, values_qp: np.ndarray, slots: np.ndarray | None = None) -> np.ndarray:
    """``int N_a v dOmega / int N_a dOmega`` for every node.

    Parameters
    ----------
    disc : Discretisation
        Anything with ``mesh`` (``cell_dof_nodes``, ``n_dof_nodes``) and ``qp`` (``N``, ``dV``).
    values_qp : (n_cells, n_qp, k) ndarray
    slots : (n_cells, n_cell_nodes) ndarray of int, optional
        What each cell's node contributes to, in place of the node itself
        (the ``sides`` recovery: one slot per node and material side).

    Returns
    -------
    (n_dof_nodes, k) ndarray, or (n_slots, k) with ``slots``
    """
    nodes = disc.mesh.cell_dof_nodes if slots is None else slots  # (c, a)
    n = disc.mesh.n_dof_nodes if slots is None else int(slots.max()) + 1
    wN = disc.qp.dV[:, :, None] * disc.qp.N[None]  # (c, q, a)
    denom = np.bincount(nodes.ravel(), weights=wN.sum(axis=1).ravel(), minlength=n)
    num = np.swapaxes(wN, 1, 2) @ values_qp
    out = np.stack(
        [np.bincount(nodes.ravel(), weights=num[..., k].ravel(), minlength=n) for k in range(values_qp.shape[-1])],
        axis=-1,
    )
    return out / denom[:, None]
