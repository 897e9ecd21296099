"""Global L2 projection with the consistent mass matrix (paper eq. 9-10)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from .base import register, stress_components_qp

if TYPE_CHECKING:
    from ..stokes.solve import StokesSolution

__all__ = ["l2_projection", "l2_project_values"]


def l2_project_values(disc, values_qp: np.ndarray, *, solver: str = "auto") -> np.ndarray:
    """Solve ``X s = P`` with ``X_ab = int N_a N_b`` and ``P_a = int N_a v``.

    Parameters
    ----------
    values_qp : (n_cells, n_qp, k) ndarray

    Returns
    -------
    (n_dof_nodes, k) ndarray
    """
    from ..fem.sparse import assemble_matrix
    from ..stokes.assembly import cell_moments
    from ..stokes.linsolve import factorize

    nodes = disc.mesh.cell_dof_nodes
    n = disc.mesh.n_dof_nodes
    wN = disc.qp.dV[:, :, None] * disc.qp.N[None]
    X = assemble_matrix(nodes, np.einsum("cqa,qb->cab", wN, disc.qp.N), n)
    rhs = cell_moments(disc, values_qp)
    factor = factorize(X, solver, ordering=disc.mesh.dissection_order)
    cols = []
    for k in range(values_qp.shape[-1]):
        P = np.bincount(nodes.ravel(), weights=rhs[..., k].ravel(), minlength=n)
        cols.append(factor.solve(P))
    return np.stack(cols, axis=-1)


@register("l2")
def l2_projection(sol: StokesSolution, *, solver: str = "auto") -> np.ndarray:
    """Stress projected onto the nodal space in L2, ``(n_dof_nodes, 3)``."""
    return l2_project_values(sol.disc, stress_components_qp(sol), solver=solver)
