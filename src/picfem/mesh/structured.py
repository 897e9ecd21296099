"""Structured quadrilateral meshes on a box, with Q1 or Q2 geometry."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from ..fem.elements import ReferenceElement, lagrange_element

__all__ = ["Mesh", "box_mesh", "graded_box_mesh"]


@dataclass(frozen=True, eq=False)
class Mesh:
    """A structured ``nx`` x ``ny`` quadrilateral mesh.

    Attributes
    ----------
    nodes : (n_nodes, 2) ndarray
        Node coordinates. Moving nodes (see :mod:`picfem.mesh.distort`) gives
        skewed or curved isoparametric cells.
    cells : (n_cells, 4 | 9) ndarray of int
        Node indices per cell in the local order of :mod:`picfem.fem.elements`.
        Cell ``(i, j)`` (``i`` along x) has index ``j * nx + i``.
    degree : int
        1 (Q1 geometry) or 2 (Q2 geometry).
    shape : (int, int)
        ``(nx, ny)``.
    bounds : (float, float, float, float)
        ``(xmin, xmax, ymin, ymax)`` of the undistorted box.
    periodic_x : bool
        Whether the nodes on ``x = xmax`` are the same degrees of freedom as
        those on ``x = xmin``.
    boundaries : dict of str to ndarray
        Node indices on ``left``, ``right``, ``bottom`` and ``top``.
    """

    nodes: np.ndarray
    cells: np.ndarray
    degree: int
    shape: tuple[int, int]
    bounds: tuple[float, float, float, float]
    periodic_x: bool = False
    boundaries: dict = field(default_factory=dict)

    @property
    def n_cells(self) -> int:
        return len(self.cells)

    @property
    def n_nodes(self) -> int:
        return len(self.nodes)

    @property
    def element(self) -> ReferenceElement:
        return lagrange_element(self.degree)

    @property
    def lattice_shape(self) -> tuple[int, int]:
        """Nodes per row and per column of the node lattice."""
        nx, ny = self.shape
        return (self.degree * nx + 1, self.degree * ny + 1)

    @property
    def cell_size(self) -> tuple[float, float]:
        """``(dx, dy)`` of the undistorted mesh."""
        xmin, xmax, ymin, ymax = self.bounds
        return ((xmax - xmin) / self.shape[0], (ymax - ymin) / self.shape[1])

    @property
    def h(self) -> float:
        """Mesh size used for convergence rates: box width over ``nx``."""
        return self.cell_size[0]

    @cached_property
    def node_dof(self) -> np.ndarray:
        """Index of each node's degree of freedom, identifying periodic twins.

        (n_nodes,) ndarray of int, values in ``range(n_dof_nodes)``.
        """
        mx, my = self.lattice_shape
        ii = np.tile(np.arange(mx), my)
        jj = np.repeat(np.arange(my), mx)
        if self.periodic_x:
            ii = np.where(ii == mx - 1, 0, ii)
            return jj * (mx - 1) + ii
        return jj * mx + ii

    @cached_property
    def n_dof_nodes(self) -> int:
        mx, my = self.lattice_shape
        return (mx - 1) * my if self.periodic_x else mx * my

    @cached_property
    def dissection_order(self) -> np.ndarray:
        """(n_dof_nodes,) the degree-of-freedom nodes in a fill-reducing elimination order
        (:func:`picfem.mesh.dissection.nested_dissection` of the lattice), read-only."""
        from .dissection import nested_dissection

        mx, my = self.lattice_shape
        order = nested_dissection(mx - 1 if self.periodic_x else mx, my, self.degree, self.periodic_x)
        order.flags.writeable = False
        return order

    @cached_property
    def cell_dof_nodes(self) -> np.ndarray:
        """(n_cells, n_basis) degree-of-freedom node index per local node."""
        return self.node_dof[self.cells]

    @cached_property
    def cell_coords(self) -> np.ndarray:
        """(n_cells, n_basis, 2) node coordinates per cell."""
        return self.nodes[self.cells]

    @cached_property
    def uniform_cells(self) -> bool:
        """Every cell is a translate of the first (a uniform, undistorted box mesh)."""
        rel = self.cell_coords - self.cell_coords[:, :1]
        scale = max(1.0, float(np.abs(self.cell_coords).max()))
        return bool(np.all(np.abs(rel - rel[:1]) <= 1e-12 * scale))

    @cached_property
    def tensor_lines(self):
        """``(x_lines, y_lines)`` when every cell is an axis-aligned rectangle of one tensor grid, else ``None``.

        Point location on such a mesh is a binary search per axis.
        """
        nx, ny = self.shape
        corners = self.cell_coords[:, :4]  # counter-clockwise from (-1, -1)
        xl = np.concatenate([corners[:nx, 0, 0], [corners[nx - 1, 1, 0]]])
        yl = np.concatenate([corners[::nx, 0, 1], [corners[-1, 3, 1]]])
        ci, cj = np.arange(self.n_cells) % nx, np.arange(self.n_cells) // nx
        want = np.stack([np.column_stack([xl[ci], yl[cj]]), np.column_stack([xl[ci + 1], yl[cj]]),
                         np.column_stack([xl[ci + 1], yl[cj + 1]]), np.column_stack([xl[ci], yl[cj + 1]])], axis=1)
        if np.any(np.diff(xl) <= 0) or np.any(np.diff(yl) <= 0) or not np.array_equal(corners, want):
            return None
        if self.degree == 2:  # mid-side and centre nodes halfway: the map is affine
            mid = 0.5 * (corners + np.roll(corners, -1, axis=1))
            if not np.allclose(self.cell_coords[:, 4:8], mid, rtol=0, atol=1e-12 * max(1.0, np.abs(xl).max())):
                return None
        return xl, yl

    @cached_property
    def cell_centres(self) -> np.ndarray:
        """(n_cells, 2) mean of each cell's corner nodes."""
        return self.cell_coords[:, :4].mean(axis=1)

    def with_nodes(self, nodes: np.ndarray) -> "Mesh":
        """A new mesh with the same topology and moved nodes."""
        nodes = np.asarray(nodes, dtype=float)
        if nodes.shape != self.nodes.shape:
            raise ValueError(f"nodes must have shape {self.nodes.shape}, got {nodes.shape}")
        return dataclasses.replace(self, nodes=nodes)


def _check_count(name, n):
    if isinstance(n, bool) or int(n) != n or n < 1:
        raise ValueError(f"{name} must be a positive integer number of cells, got {n!r}")
    return int(n)


def graded_box_mesh(x_lines, y_lines, *, degree: int = 1, periodic_x: bool = False) -> Mesh:
    """A tensor-product mesh through given grid lines.

    Parameters
    ----------
    x_lines : (nx + 1,) array_like
        Strictly increasing x of the vertical cell edges.
    y_lines : (ny + 1,) array_like
        Strictly increasing y of the horizontal cell edges.
    degree : {1, 2}
        Geometry and velocity degree; Q2 mid-side and centre nodes sit halfway.
    periodic_x : bool
        Identify the ``x = x_lines[-1]`` nodes with the ``x = x_lines[0]`` ones.
    """
    xl = np.asarray(x_lines, dtype=float)
    yl = np.asarray(y_lines, dtype=float)
    for name, lines in (("x_lines", xl), ("y_lines", yl)):
        if lines.ndim != 1 or len(lines) < 2 or not np.all(np.isfinite(lines)):
            raise ValueError(f"{name} must be at least two finite numbers")
        if np.any(np.diff(lines) <= 0):
            raise ValueError(f"{name} must be strictly increasing")
    element = lagrange_element(degree)
    nx, ny = len(xl) - 1, len(yl) - 1
    p = degree

    def refine(lines):
        if p == 1:
            return lines
        out = np.empty(2 * len(lines) - 1)
        out[0::2] = lines
        out[1::2] = 0.5 * (lines[:-1] + lines[1:])
        return out

    gx, gy = refine(xl), refine(yl)
    mx, my = len(gx), len(gy)
    X, Y = np.meshgrid(gx, gy, indexing="xy")
    nodes = np.column_stack([X.ravel(), Y.ravel()])

    ci = np.tile(np.arange(nx), ny)
    cj = np.repeat(np.arange(ny), nx)
    ij = np.array(element._ij)
    cells = (p * cj[:, None] + ij[None, :, 1]) * mx + (p * ci[:, None] + ij[None, :, 0])

    lattice = np.arange(mx * my).reshape(my, mx)
    boundaries = {
        "left": lattice[:, 0].copy(),
        "right": lattice[:, -1].copy(),
        "bottom": lattice[0, :].copy(),
        "top": lattice[-1, :].copy(),
    }
    return Mesh(
        nodes=nodes,
        cells=cells,
        degree=p,
        shape=(nx, ny),
        bounds=(float(xl[0]), float(xl[-1]), float(yl[0]), float(yl[-1])),
        periodic_x=bool(periodic_x),
        boundaries=boundaries,
    )


def box_mesh(
    nx: int,
    ny: int,
    *,
    bounds=(0.0, 1.0, 0.0, 1.0),
    degree: int = 1,
    periodic_x: bool = False,
) -> Mesh:
    """A uniform ``nx`` x ``ny`` mesh of the box ``bounds = (xmin, xmax, ymin, ymax)``."""
    nx = _check_count("nx", nx)
    ny = _check_count("ny", ny)
    xmin, xmax, ymin, ymax = (float(b) for b in bounds)
    if not (xmax > xmin and ymax > ymin):
        raise ValueError(f"bounds must satisfy xmin < xmax and ymin < ymax, got {bounds!r}")
    return graded_box_mesh(
        np.linspace(xmin, xmax, nx + 1),
        np.linspace(ymin, ymax, ny + 1),
        degree=degree,
        periodic_x=periodic_x,
    )
