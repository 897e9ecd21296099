"""A body-fitted solution as a field: evaluation anywhere in the box, files for ParaView, reading back.

The fields are stored per triangle at its six P2 nodes (a discontinuous ``triangle6`` mesh in
XDMF + HDF5), so that a node on an interface carries each side's own stress. A point is
located in its triangle (the nearest centroids first, then barycentric coordinates) and the
quadratic field evaluated there; a point on an interface takes the triangle found first.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .mesh import Triangulation
from .solver import P2_NODES, TriangleSolution

__all__ = ["ReferenceField", "write_field", "read_field"]


def _p2_values(lam: np.ndarray) -> np.ndarray:
    """(n, 6) the P2 shape functions at barycentric coordinates ``lam`` (n, 3), triangle6's order."""
    l0, l1, l2 = lam.T
    return np.stack([l0 * (2 * l0 - 1), l1 * (2 * l1 - 1), l2 * (2 * l2 - 1), 4 * l0 * l1, 4 * l1 * l2, 4 * l2 * l0],
                    axis=1)


@dataclass
class ReferenceField:
    """Fields per triangle at its P2 nodes, in output units.

    Attributes
    ----------
    mesh : Triangulation
    stress : (m, 6, 3) ndarray
        ``tau_xx, tau_yy, tau_xy``.
    velocity : (m, 6, 2) ndarray
    pressure : (m, 6) ndarray
    """

    mesh: Triangulation
    stress: np.ndarray
    velocity: np.ndarray
    pressure: np.ndarray

    def __post_init__(self):
        self._tree = None

    @classmethod
    def from_solution(cls, sol: TriangleSolution, *, stress_factor: float = 1.0) -> "ReferenceField":
        return cls(sol.mesh, sol.stress * stress_factor, sol.velocity, sol.pressure * stress_factor)

    def node_positions(self) -> np.ndarray:
        """(m, 6, 2) every triangle's P2 nodes."""
        a, b, c = (self.mesh.nodes[self.mesh.triangles[:, i]] for i in range(3))
        return a[:, None] + P2_NODES[0][None, :, None] * (b - a)[:, None] + P2_NODES[1][None, :, None] * (c - a)[:, None]

    def locate(self, xy: np.ndarray, *, sides: bool = False):
        """``(triangle, barycentric)`` of each point; a point in no triangle is a ``ValueError``.

        With ``sides``, also ``(n,) bool``: the point lies on an interface (in triangles of two materials, to
        a relative 1e-9), where the stress has two values.
        """
        from scipy.spatial import cKDTree

        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        tri = self.mesh.triangles
        P = self.mesh.nodes
        if self._tree is None:
            self._tree = cKDTree(P[tri].mean(axis=1))
        cell = np.full(len(xy), -1, dtype=np.int64)
        lam = np.zeros((len(xy), 3))
        two = np.zeros(len(xy), dtype=bool)
        todo = np.arange(len(xy))
        for k in (8, 32, 128):
            if len(todo) == 0:
                break
            k = min(k, len(tri))
            _, cand = self._tree.query(xy[todo], k=k)
            cand = np.asarray(cand).reshape(len(todo), k)
            a, b, c = P[tri[cand, 0]], P[tri[cand, 1]], P[tri[cand, 2]]
            p = xy[todo][:, None, :]
            det = (b[..., 0] - a[..., 0]) * (c[..., 1] - a[..., 1]) - (b[..., 1] - a[..., 1]) * (c[..., 0] - a[..., 0])
            l1 = ((p[..., 0] - a[..., 0]) * (c[..., 1] - a[..., 1]) - (p[..., 1] - a[..., 1]) * (c[..., 0] - a[..., 0])) / det
            l2 = ((b[..., 0] - a[..., 0]) * (p[..., 1] - a[..., 1]) - (b[..., 1] - a[..., 1]) * (p[..., 0] - a[..., 0])) / det
            l0 = 1.0 - l1 - l2
            tol = -1e-10
            inside = (l0 >= tol) & (l1 >= tol) & (l2 >= tol)
            found = inside.any(axis=1)
            first = inside.argmax(axis=1)
            rows = np.nonzero(found)[0]
            near = (l0 >= -1e-9) & (l1 >= -1e-9) & (l2 >= -1e-9)
            mat = self.mesh.material[cand]
            two[todo] = np.where(near, mat, np.iinfo(np.int64).max).min(axis=1) < np.where(near, mat, -1).max(axis=1)
            cell[todo[rows]] = cand[rows, first[rows]]
            lam[todo[rows]] = np.stack([l0[rows, first[rows]], l1[rows, first[rows]], l2[rows, first[rows]]], axis=1)
            todo = todo[~found]
        if len(todo):
            raise ValueError(f"{len(todo)} point(s) lie outside the reference's triangulation, e.g. "
                             f"{xy[todo[0]].tolist()}")
        return (cell, lam, two) if sides else (cell, lam)

    def at(self, xy: np.ndarray, name: str = "stress") -> np.ndarray:
        """A field (``stress``, ``velocity`` or ``pressure``) at points ``xy`` (n, 2)."""
        values = getattr(self, name)
        cell, lam = self.locate(xy)
        N = _p2_values(lam)
        return np.einsum("na,na...->n...", N, values[cell])

    def stress_at(self, xy: np.ndarray) -> np.ndarray:
        """(n, 3) ``tau_xx, tau_yy, tau_xy`` at points ``xy``."""
        return self.at(xy, "stress")

    def on_interface(self, xy: np.ndarray) -> np.ndarray:
        """(n,) bool: the points on an interface, where the stress has a value on each side."""
        return self.locate(xy, sides=True)[2]


def write_field(field: ReferenceField, path) -> list[Path]:
    """``path.xdmf`` (+ ``.h5``): the discontinuous ``triangle6`` mesh with velocity, pressure, stress, material."""
    import meshio

    from ..io.fields import second_invariant

    path = Path(path)
    m = field.mesh.n_elements
    points = field.node_positions().reshape(-1, 2)
    stress = field.stress.reshape(-1, 3)
    point_data = {"velocity": field.velocity.reshape(-1, 2), "pressure": field.pressure.reshape(-1),
                  "stress": stress, "sII": second_invariant(stress)}
    mesh = meshio.Mesh(np.column_stack([points, np.zeros(len(points))]), [("triangle6", np.arange(6 * m).reshape(m, 6))],
                       point_data=point_data, cell_data={"material": [field.mesh.material]})
    xdmf = path.with_suffix(".xdmf")
    mesh.write(xdmf)
    return [xdmf, xdmf.with_suffix(".h5")]


def read_field(path) -> ReferenceField:
    """A field written by :func:`write_field`."""
    import meshio

    xdmf = Path(path).with_suffix(".xdmf")
    if not xdmf.exists():
        raise ValueError(f"reference field {xdmf} is missing")
    m = meshio.read(xdmf)
    cells = m.cells[0]
    if cells.type != "triangle6":
        raise ValueError(f"{xdmf}: expected a triangle6 reference field, found {cells.type!r} cells")
    conn = np.asarray(cells.data)
    pts = np.asarray(m.points[:, :2])[conn]  # (m, 6, 2)
    corners = pts[:, :3].reshape(-1, 2)
    nodes, inverse = np.unique(np.round(corners, 12), axis=0, return_inverse=True)
    tri = Triangulation(nodes, inverse.reshape(-1, 3), np.asarray(m.cell_data["material"][0], dtype=np.int64))
    pd = m.point_data
    return ReferenceField(tri, np.asarray(pd["stress"])[conn], np.asarray(pd["velocity"])[conn],
                          np.asarray(pd["pressure"])[conn])
