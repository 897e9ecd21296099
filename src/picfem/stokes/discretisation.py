"""The Stokes element pairs Q1/dQ0 and Q2/dPc1 on a mesh, with their per-cell values."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from ..fem.mapping import CellValues, cell_values
from ..fem.quadrature import QuadratureRule, gauss_legendre
from ..mesh.structured import Mesh

__all__ = ["Discretisation", "discretise", "DEFAULT_QUADRATURE", "pressure_basis"]

# Patterns with more cell-matrix entries than this are not kept between solves.
_KEEP_PATTERN_ENTRIES = 20_000_000

# Gauss points per axis, as in the paper's code.
DEFAULT_QUADRATURE = {1: 3, 2: 5}


def pressure_basis(mesh: Mesh, x: np.ndarray, cells: np.ndarray | None = None) -> np.ndarray:
    """Discontinuous pressure basis of each cell at physical points.

    Q1 meshes carry a constant per cell (dQ0); Q2 meshes ``1, x, y`` (dPc1),
    written about the cell centre and scaled by the cell size for conditioning.

    Parameters
    ----------
    x : (n, n_points, 2) ndarray
        Points in each of the cells ``cells`` (all cells when omitted).
    cells : (n,) ndarray of int, optional

    Returns
    -------
    (n, n_points, 1 | 3) ndarray
        Read-only for Q1 (a broadcast of one constant).
    """
    if mesh.degree == 1:
        return np.broadcast_to(1.0, x.shape[:2] + (1,))
    ones = np.ones(x.shape[:2] + (1,))
    dx, dy = mesh.cell_size
    centres = mesh.cell_centres if cells is None else mesh.cell_centres[cells]
    rel = (x - centres[:, None, :]) / np.array([0.5 * dx, 0.5 * dy])
    return np.concatenate([ones, rel], axis=-1)


@dataclass(frozen=True, eq=False)
class Discretisation:
    """A mesh with its Stokes element pair and quadrature rule.

    Attributes
    ----------
    mesh : Mesh
    quadrature : QuadratureRule
    """

    mesh: Mesh
    quadrature: QuadratureRule

    @property
    def element_name(self) -> str:
        return f"Q{self.mesh.degree}"

    @property
    def n_qp(self) -> int:
        return self.quadrature.n_qp

    @property
    def n_p(self) -> int:
        """Pressure unknowns per cell."""
        return 1 if self.mesh.degree == 1 else 3

    @cached_property
    def qp(self) -> CellValues:
        """Shape functions, gradients and weights at the quadrature points."""
        return cell_values(self.mesh.cell_coords, self.mesh.element, self.quadrature.points, self.quadrature.weights,
                           uniform=self.mesh.uniform_cells)

    @cached_property
    def psi_qp(self) -> np.ndarray:
        """(n_cells, n_qp, n_p) pressure basis at the quadrature points."""
        return pressure_basis(self.mesh, self.qp.x)

    @cached_property
    def velocity_dofs(self) -> np.ndarray:
        """(n_cells, 2 n_basis) global velocity unknowns per cell, ordered (node, component)."""
        nd = self.mesh.cell_dof_nodes
        return (2 * nd[:, :, None] + np.arange(2)).reshape(len(nd), -1)

    @cached_property
    def _patterns(self) -> dict:
        return {}

    def velocity_pattern(self, free: np.ndarray):
        """The :class:`~picfem.stokes.assembly.MatrixPattern` of the free velocity block (upper triangle).

        Kept for the last few sets of free unknowns, so that runs on one
        discretisation assemble with one ``bincount``.
        """
        from .assembly import matrix_pattern

        key = np.packbits(free).tobytes()
        pattern = self._patterns.pop(key, None)
        if pattern is None:
            pattern = matrix_pattern(self.velocity_dofs, self.n_velocity_dofs, free, upper=True)
        if len(pattern.entry) > _KEEP_PATTERN_ENTRIES:
            return pattern  # a one-off on a big mesh: its hundreds of MB go with the assembly
        self._patterns[key] = pattern
        while len(self._patterns) > 2:
            self._patterns.pop(next(iter(self._patterns)))
        return pattern

    @property
    def n_velocity_dofs(self) -> int:
        return 2 * self.mesh.n_dof_nodes

    @property
    def n_pressure_dofs(self) -> int:
        return self.n_p * self.mesh.n_cells

    @property
    def n_dofs(self) -> int:
        return self.n_velocity_dofs + self.n_pressure_dofs


def discretise(mesh: Mesh, *, quadrature: int | None = None) -> Discretisation:
    """Pair ``mesh`` with its element (Q1/dQ0 on a Q1 mesh, Q2/dPc1 on a Q2 mesh).

    Parameters
    ----------
    quadrature : int, optional
        Gauss points per axis; 3 for Q1 and 5 for Q2 by default (the paper's).
    """
    n = DEFAULT_QUADRATURE[mesh.degree] if quadrature is None else quadrature
    return Discretisation(mesh, gauss_legendre(n))
