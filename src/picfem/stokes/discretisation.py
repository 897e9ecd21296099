"""The Stokes element pairs Q1/dQ0, Q2/dPc1 and Q2-Q1 (Taylor-Hood) on a mesh, with their per-cell values."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from ..fem.mapping import CellValues, cell_values
from ..fem.quadrature import QuadratureRule, gauss_legendre
from ..mesh.structured import Mesh

__all__ = ["Discretisation", "discretise", "DEFAULT_QUADRATURE", "pressure_basis", "PAIRS", "pair_name"]

# Patterns with more cell-matrix entries than this are not kept between solves.
_KEEP_PATTERN_ENTRIES = 20_000_000

# Gauss points per axis, as in the paper's code.
DEFAULT_QUADRATURE = {1: 3, 2: 5}

#: Element pair name -> (velocity degree, pressure space). ``dQ0``: a constant per
#: cell; ``dPc1``: ``1, x, y`` per cell; ``Q1``: continuous bilinear (Taylor-Hood).
PAIRS = {"Q1": (1, "dQ0"), "Q2": (2, "dPc1"), "Q2-Q1": (2, "Q1")}
_DEFAULT_PAIR = {1: "Q1", 2: "Q2"}


def pair_name(element: str | None, degree: int) -> str:
    """The element pair to use on a mesh of ``degree``: ``element`` where it fits, else the mesh's default pair.

    Raises
    ------
    ValueError
        For a name that is no element pair.
    """
    if element is None:
        return _DEFAULT_PAIR[degree]
    if element not in PAIRS:
        raise ValueError(f"unknown element {element!r}; expected one of {list(PAIRS)}")
    return element if PAIRS[element][0] == degree else _DEFAULT_PAIR[degree]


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
    element_name: str = ""

    def __post_init__(self):
        name = self.element_name or _DEFAULT_PAIR[self.mesh.degree]
        if name not in PAIRS:
            raise ValueError(f"unknown element {name!r}; expected one of {list(PAIRS)}")
        if PAIRS[name][0] != self.mesh.degree:
            raise ValueError(f"element {name!r} needs a mesh of degree {PAIRS[name][0]}, got {self.mesh.degree}")
        object.__setattr__(self, "element_name", name)

    @property
    def pressure_space(self) -> str:
        """``"dQ0"``, ``"dPc1"`` or ``"Q1"`` (continuous)."""
        return PAIRS[self.element_name][1]

    @property
    def continuous_pressure(self) -> bool:
        return self.pressure_space == "Q1"

    @property
    def n_qp(self) -> int:
        return self.quadrature.n_qp

    @property
    def n_p(self) -> int:
        """Pressure basis functions per cell."""
        return {"dQ0": 1, "dPc1": 3, "Q1": 4}[self.pressure_space]

    @cached_property
    def _pressure_numbering(self) -> tuple[np.ndarray, int]:
        corners = self.mesh.cell_dof_nodes[:, :4]  # periodic twins already share one
        uniq, inverse = np.unique(corners, return_inverse=True)
        return inverse.reshape(corners.shape), len(uniq)

    @property
    def pressure_dofs(self) -> np.ndarray:
        """(n_cells, 4) global pressure unknowns of each cell's corners (continuous pressure only)."""
        if not self.continuous_pressure:
            raise ValueError(f"element {self.element_name} has a discontinuous pressure: no global pressure nodes")
        return self._pressure_numbering[0]

    def pressure_basis_at(self, ref_points: np.ndarray, x: np.ndarray, cells: np.ndarray | None = None) -> np.ndarray:
        """(n, n_points, n_p) pressure basis at points given both ways, reference and physical.

        The discontinuous spaces are polynomials in physical coordinates
        (``x``, (n, n_points, 2)); the continuous bilinear one is mapped from
        the reference cell (``ref_points``, (n_points, 2)).
        """
        if self.continuous_pressure:
            from ..fem.elements import Q1

            return np.broadcast_to(Q1.values(ref_points)[None], x.shape[:2] + (4,))
        return pressure_basis(self.mesh, x, cells)

    @cached_property
    def qp(self) -> CellValues:
        """Shape functions, gradients and weights at the quadrature points."""
        return cell_values(self.mesh.cell_coords, self.mesh.element, self.quadrature.points, self.quadrature.weights,
                           uniform=self.mesh.uniform_cells)

    @cached_property
    def psi_qp(self) -> np.ndarray:
        """(n_cells, n_qp, n_p) pressure basis at the quadrature points."""
        return self.pressure_basis_at(self.quadrature.points, self.qp.x)

    @cached_property
    def velocity_dofs(self) -> np.ndarray:
        """(n_cells, 2 n_basis) global velocity unknowns per cell, ordered (node, component)."""
        nd = self.mesh.cell_dof_nodes
        return (2 * nd[:, :, None] + np.arange(2)).reshape(len(nd), -1)

    @cached_property
    def _patterns(self) -> dict:
        return {}

    def velocity_pattern(self, free: np.ndarray):
        """The :class:`~picfem.fem.sparse.MatrixPattern` of the free velocity block (upper triangle).

        Kept for the last few sets of free unknowns, so that runs on one
        discretisation assemble with one ``bincount``.
        """
        from ..fem.sparse import matrix_pattern

        key = _free_key(free)
        pattern = self._patterns.pop(key, None)
        if pattern is None:
            pattern = matrix_pattern(self.velocity_dofs, self.n_velocity_dofs, free, upper=True)
        if len(pattern.entry) > _KEEP_PATTERN_ENTRIES:
            return pattern  # a one-off on a big mesh: its hundreds of MB go with the assembly
        return _keep_recent(self._patterns, key, pattern)

    def assemble_velocity(self, free: np.ndarray, local: np.ndarray, *, one_off: bool = False):
        """The upper triangle (CSR) of the free velocity block summed from the cell matrices ``local``.

        Through the kept :meth:`velocity_pattern` (one ``bincount``), or, ``one_off`` (a single
        solve), summed at once without building a pattern: the same matrix and structure either way.
        """
        if one_off and _free_key(free) not in self._patterns:
            from ..fem.sparse import assemble_kept

            return assemble_kept(self.velocity_dofs, local, self.n_velocity_dofs, free, upper=True)
        return self.velocity_pattern(free).assemble(local)

    def velocity_ordering(self, free: np.ndarray) -> np.ndarray:
        """A fill-reducing elimination order of the free velocity unknowns (indices among them).

        The mesh's :attr:`~picfem.mesh.structured.Mesh.dissection_order`, both components of a
        node together; kept for the last few sets of free unknowns.
        """
        key = _free_key(free)
        order = self._orderings.pop(key, None)
        if order is None:
            nodes = self.mesh.dissection_order
            rank = np.empty(len(nodes), dtype=np.int64)
            rank[nodes] = np.arange(len(nodes))
            dof = np.flatnonzero(free)
            order = np.argsort(2 * rank[dof // 2] + dof % 2).astype(np.int32)
            order.flags.writeable = False
        return _keep_recent(self._orderings, key, order)

    @cached_property
    def _orderings(self) -> dict:
        return {}

    def on_moved_mesh(self, mesh: Mesh) -> "Discretisation":
        """The same pair and rule on ``mesh``, a moved copy of this one (same topology, nodes elsewhere).

        The degree-of-freedom maps and the matrix patterns (and with them the
        solver's analysis of each pattern) depend on the topology only: the
        new discretisation shares them.
        """
        if mesh.cells.shape != self.mesh.cells.shape or not np.array_equal(mesh.cells, self.mesh.cells):
            raise ValueError("on_moved_mesh needs a mesh with the same cells (a moved copy)")
        new = Discretisation(mesh, self.quadrature, self.element_name)
        for name in ("_patterns", "_orderings", "velocity_dofs", "_pressure_numbering"):
            if name in self.__dict__:
                new.__dict__[name] = self.__dict__[name]
        new.__dict__.setdefault("_patterns", self._patterns)
        new.__dict__.setdefault("_orderings", self._orderings)
        return new

    @property
    def n_velocity_dofs(self) -> int:
        return 2 * self.mesh.n_dof_nodes

    @property
    def n_pressure_dofs(self) -> int:
        if self.continuous_pressure:
            return self._pressure_numbering[1]
        return self.n_p * self.mesh.n_cells

    @property
    def n_dofs(self) -> int:
        return self.n_velocity_dofs + self.n_pressure_dofs


def _keep_recent(cache: dict, key, value, keep: int = 2):
    """Store ``value`` as the newest entry of ``cache`` (callers pop it first), dropping the oldest beyond ``keep``."""
    cache[key] = value
    while len(cache) > keep:
        cache.pop(next(iter(cache)))
    return value


def _free_key(free: np.ndarray) -> bytes:
    """The key of a set of free unknowns among the kept patterns."""
    return np.packbits(free).tobytes()


def discretise(mesh: Mesh, *, quadrature: int | None = None, element: str | None = None) -> Discretisation:
    """Pair ``mesh`` with an element (by default Q1/dQ0 on a Q1 mesh, Q2/dPc1 on a Q2 mesh).

    Parameters
    ----------
    quadrature : int, optional
        Gauss points per axis; 3 for Q1 and 5 for Q2 and Q2-Q1 by default (the paper's).
    element : {"Q1", "Q2", "Q2-Q1"}, optional
        The pair; it must fit the mesh's degree (Q2-Q1 lives on a Q2 mesh).
    """
    n = DEFAULT_QUADRATURE[mesh.degree] if quadrature is None else quadrature
    return Discretisation(mesh, gauss_legendre(n), element or "")
