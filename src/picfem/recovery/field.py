"""The recovered stress as one type with its two forms behind it."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["StressField"]


@dataclass(frozen=True, eq=False)
class StressField:
    """A recovered stress ``[tau_xx, tau_yy, tau_xy]`` on a mesh.

    Two forms: one value per degree-of-freedom node, ``(n_dof_nodes, 3)``, or one per cell's node,
    ``(n_cells, n_cell_nodes, 3)``, two-valued where an interface separates the cells (the ``sides``
    recovery). Callers ask for the form they need; only this class looks at which one it holds.

    Attributes
    ----------
    values : (n_dof_nodes, 3) or (n_cells, n_cell_nodes, 3) ndarray
    mesh : Mesh
    """

    values: np.ndarray
    mesh: object

    def __post_init__(self):
        v, m = self.values, self.mesh
        if v.shape not in ((m.n_dof_nodes, 3), (m.n_cells, m.cells.shape[1], 3)):
            raise ValueError(f"a stress field on this mesh has shape ({m.n_dof_nodes}, 3) or "
                             f"({m.n_cells}, {m.cells.shape[1]}, 3), got {v.shape}")

    @classmethod
    def of(cls, values, mesh) -> "StressField | None":
        """``values`` as a field on ``mesh``: a field as it is, an array wrapped, ``None`` left as ``None``."""
        if values is None or isinstance(values, cls):
            return values
        return cls(np.asarray(values), mesh)

    @property
    def two_valued(self) -> bool:
        """Whether the field is held per cell's node (and may jump across cell edges)."""
        return self.values.ndim == 3

    def at_cell_nodes(self, cells=None) -> np.ndarray:
        """(n_cells, n_cell_nodes, 3), or for ``cells`` only: each cell's own values at its nodes."""
        if self.two_valued:
            return self.values if cells is None else self.values[cells]
        nodes = self.mesh.cell_dof_nodes if cells is None else self.mesh.cell_dof_nodes[cells]
        return np.take(self.values, nodes, axis=0)

    def at_dof_nodes(self) -> np.ndarray:
        """(n_dof_nodes, 3): one value per node; a two-valued field is averaged over each node's cells.

        For output that holds one value per node (ParaView's point data, error maps); a two-valued
        field loses its jump there, and its per-cell values go out beside it.
        """
        if not self.two_valued:
            return self.values
        mesh = self.mesh
        nodes = mesh.cell_dof_nodes.ravel()
        count = np.bincount(nodes, minlength=mesh.n_dof_nodes)
        flat = self.values.reshape(-1, 3)
        return np.stack([np.bincount(nodes, weights=flat[:, k], minlength=mesh.n_dof_nodes) for k in range(3)],
                        axis=-1) / np.maximum(count, 1)[:, None]

    def at_mesh_nodes(self) -> np.ndarray:
        """(n_nodes, 3) at every mesh node (periodic twins repeat their node's value)."""
        return self.at_dof_nodes()[self.mesh.node_dof]
