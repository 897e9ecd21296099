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
from .solver import TriangleSolution

__all__ = ["ReferenceField", "write_field", "read_field"]


def _p2_values(lam: np.ndarray) -> np.ndarray:
    """(n, 6) the P2 shape functions at barycentric coordinates ``lam`` (n, 3), triangle6's order."""
    l0, l1, l2 = lam.T
    return np.stack([l0 * (2 * l0 - 1), l1 * (2 * l1 - 1), l2 * (2 * l2 - 1), 4 * l0 * l1, 4 * l1 * l2, 4 * l2 * l0],
                    axis=1)


def _p2_gradients(lam: np.ndarray) -> np.ndarray:
    """(..., 6, 2) the P2 shape functions' derivatives along (lambda_1, lambda_2) at ``lam`` (..., 3)."""
    l0, l1, l2 = lam[..., 0], lam[..., 1], lam[..., 2]
    z = np.zeros_like(l0)
    d1 = np.stack([1 - 4 * l0, 4 * l1 - 1, z, 4 * (l0 - l1), 4 * l2, -4 * l2], axis=-1)
    d2 = np.stack([1 - 4 * l0, z, 4 * l2 - 1, -4 * l1, 4 * l1, 4 * (l0 - l2)], axis=-1)
    return np.stack([d1, d2], axis=-1)


@dataclass
class ReferenceField:
    """Fields per triangle at its P2 nodes, in output units.

    Attributes
    ----------
    mesh : Triangulation
    positions : (m, 6, 2) ndarray
        Every triangle's six nodes; a triangle is the quadratic map of them (curved where a region is a disc).
    stress : (m, 6, 3) ndarray
        ``tau_xx, tau_yy, tau_xy``.
    velocity : (m, 6, 2) ndarray
    pressure : (m, 6) ndarray
    """

    mesh: Triangulation
    positions: np.ndarray
    stress: np.ndarray
    velocity: np.ndarray
    pressure: np.ndarray

    def __post_init__(self):
        self._tree = None
        corners = self.positions[:, :3]
        straight = 0.5 * (corners + np.roll(corners, -1, axis=1))  # midpoints of edges 01, 12, 20
        size = np.abs(corners - corners.mean(axis=1, keepdims=True)).max()
        self._curved = np.abs(self.positions[:, 3:] - straight).max(axis=(1, 2)) > 1e-12 * max(size, 1e-300)

    @classmethod
    def from_solution(cls, sol: TriangleSolution, *, stress_factor: float = 1.0) -> "ReferenceField":
        return cls(sol.mesh, sol.positions, sol.stress * stress_factor, sol.velocity, sol.pressure * stress_factor)

    def node_positions(self) -> np.ndarray:
        """(m, 6, 2) every triangle's P2 nodes."""
        return self.positions

    def _coordinates(self, p: np.ndarray, cand: np.ndarray) -> np.ndarray:
        """(n, k, 3) barycentric coordinates of points ``p`` (n, 2) in candidate triangles ``cand`` (n, k):
        of the straight triangle, then, in a curved one, Newton steps on its quadratic map."""
        X = self.positions[cand]  # (n, k, 6, 2)
        a, b, c = X[..., 0, :], X[..., 1, :], X[..., 2, :]
        q = p[:, None, :]
        det = (b[..., 0] - a[..., 0]) * (c[..., 1] - a[..., 1]) - (b[..., 1] - a[..., 1]) * (c[..., 0] - a[..., 0])
        l1 = ((q[..., 0] - a[..., 0]) * (c[..., 1] - a[..., 1]) - (q[..., 1] - a[..., 1]) * (c[..., 0] - a[..., 0])) / det
        l2 = ((b[..., 0] - a[..., 0]) * (q[..., 1] - a[..., 1]) - (b[..., 1] - a[..., 1]) * (q[..., 0] - a[..., 0])) / det
        lam = np.stack([1.0 - l1 - l2, l1, l2], axis=-1)
        bent = self._curved[cand]
        if bent.any():
            Xc, qc, lc = X[bent], np.broadcast_to(q, bent.shape + (2,))[bent], lam[bent]
            for _ in range(6):
                r = qc - np.einsum("ja,jad->jd", _p2_values(lc.reshape(-1, 3)).reshape(len(lc), 6), Xc)
                J = np.einsum("jad,jae->jde", Xc, _p2_gradients(lc))  # d x_d / d lambda_e
                step = np.linalg.solve(J, r[..., None])[..., 0]
                lc = np.column_stack([1.0 - lc[:, 1] - step[:, 0] - lc[:, 2] - step[:, 1],
                                      lc[:, 1] + step[:, 0], lc[:, 2] + step[:, 1]])
            lam[bent] = lc
        return lam

    def locate(self, xy: np.ndarray, *, sides: bool = False):
        """``(triangle, barycentric)`` of each point; a point in no triangle is a ``ValueError``.

        With ``sides``, also ``(n,) bool``: the point lies on an interface (in triangles of two materials, to
        a relative 1e-9), where the stress has two values.
        """
        from scipy.spatial import cKDTree

        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        n_tri = len(self.positions)
        if self._tree is None:
            self._tree = cKDTree(self.positions[:, :3].mean(axis=1))
        cell = np.full(len(xy), -1, dtype=np.int64)
        lam = np.zeros((len(xy), 3))
        two = np.zeros(len(xy), dtype=bool)
        todo = np.arange(len(xy))
        for k in (8, 32, 128):
            if len(todo) == 0:
                break
            k = min(k, n_tri)
            _, cand = self._tree.query(xy[todo], k=k)
            cand = np.asarray(cand).reshape(len(todo), k)
            L = self._coordinates(xy[todo], cand)
            inside = (L >= -1e-10).all(axis=-1)
            found = inside.any(axis=1)
            first = inside.argmax(axis=1)
            rows = np.nonzero(found)[0]
            near = (L >= -1e-9).all(axis=-1)
            mat = self.mesh.material[cand]
            two[todo] = np.where(near, mat, np.iinfo(np.int64).max).min(axis=1) < np.where(near, mat, -1).max(axis=1)
            cell[todo[rows]] = cand[rows, first[rows]]
            lam[todo[rows]] = L[rows, first[rows]]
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
    return ReferenceField(tri, pts, np.asarray(pd["stress"])[conn], np.asarray(pd["velocity"])[conn],
                          np.asarray(pd["pressure"])[conn])
