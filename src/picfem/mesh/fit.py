"""Fitting a mesh to the material interface that the particles carry, by moving nodes onto it.

The interface is reconstructed from the particles alone, as the 0.5 level of a
smoothed material fraction: the share of material 1 among the particles in each
bin of a regular grid of the box (the mesh's cell counts, in physical space),
smoothed by a Gaussian of ``sigma`` bins (default
``max(1, N^(1/3) / 2)``, so that the smoothing radius ``sigma h`` shrinks like
``h^(2/3)``, slower than the cell), and interpolated bilinearly between bin
centres; ``phi`` is that field minus 0.5. Smoothing matters: the particles' own
boundary (halfway across the gap between either side's particles) wanders by a
fixed fraction of a cell from column to column, so a mesh moved onto it has
interface slopes wrong by O(1) at every N, and the worst stress with them; over
``sigma`` cells the wander averages out.

Where the interface crosses every column of the vertex lattice once (or every
row), one vertex row (column) is moved onto a local quadratic regression of the
crossings and the rows on either side are re-spaced: no cell is cut. Where one
material is a single near-round region away from the box's sides, a square loop
of lattice vertices is mapped onto its interface along rays
(:func:`_fit_closed`): no cell is cut either. Otherwise every lattice edge whose ends ``phi`` puts on opposite sides crosses the
interface (found by bisection); its nearer free end moves onto the crossing, in
passes, so that the interface runs through mesh vertices and, between them,
along the cell edges joining them. A cell none of whose remaining vertices lie
on opposite sides is then of one material.

Moves keep the mesh valid: a vertex on the box's boundary moves only along it
(corners and a periodic seam's vertices not at all), and moves that would
leave a cell's corner Jacobian below a fraction of the original are undone.
Cells still cut (the interface through a cell's diagonal, a node claimed by
two crossings) are reported; a scheme uses its own rule there. On a Q2 mesh
the vertices move as on the Q1 lattice, each mid-side node between two
interface vertices is put on the interface too (so that the cell edge follows
the curve), the other mid-side and centre nodes follow their vertices.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from .structured import Mesh

__all__ = ["FittedMesh", "InterfaceFitError", "fit_mesh_to_particles", "material_level_set", "default_sigma"]

log = logging.getLogger(__name__)

#: A move that leaves a cell's corner Jacobian below this fraction of the original is undone.
MIN_JACOBIAN_FRACTION = 0.05
_BISECTIONS = 40


class InterfaceFitError(ValueError):
    """The particles' interface cannot be fitted (more than two materials, a feature thinner than the smoothing)."""


@dataclass(frozen=True, eq=False)
class FittedMesh:
    """A mesh moved onto the particles' interface.

    Attributes
    ----------
    mesh : Mesh
        The moved mesh (same topology as the original).
    cell_material : (n_cells,) ndarray of int
        The material of each cell the interface does not cross; -1 where it still does.
    materials : (int, int)
        The two material indices (negative ``phi``, positive ``phi``).
    n_moved : int
        Vertices moved onto the interface.
    n_undone : int
        Moves undone to keep cells valid.
    phi : callable or None
        The level set the fit followed (``phi(points) > 0`` on ``materials[1]``'s side).
    """

    mesh: Mesh
    cell_material: np.ndarray
    materials: tuple[int, int]
    n_moved: int
    n_undone: int
    phi: object = None

    @property
    def cut_cells(self) -> np.ndarray:
        """Indices of the cells the interface still crosses."""
        return np.nonzero(self.cell_material < 0)[0]


def default_sigma(mesh: Mesh) -> float:
    """The smoothing width in cells: ``max(1, N^(1/3) / 2)`` with ``N`` the larger cell count per side."""
    return max(1.0, 0.5 * max(mesh.shape) ** (1.0 / 3.0))


def material_level_set(mesh: Mesh, positions: np.ndarray, material: np.ndarray, materials: tuple[int, int], *,
                       sigma: float | None = None, weights: np.ndarray | None = None):
    """``phi(points)`` (n,): the smoothed share of ``materials[1]`` among the particles, minus 0.5 (see the module).

    The particles are binned on a regular grid of the box with the mesh's
    cell counts (physical space, whatever the mesh's distortion), the shares
    smoothed by a Gaussian of ``sigma`` bins (a normalised convolution: empty
    bins carry no weight; periodic in x where the mesh is) and interpolated
    bilinearly between bin centres.

    Parameters
    ----------
    positions : (n_p, 2) ndarray
    material : (n_p,) ndarray of int
    sigma : float, optional
        Smoothing width in cells (:func:`default_sigma` by default).
    weights : (n_p,) ndarray, optional
        The area each particle stands for (its cell's area over its cell's
        particles): the share is then one of area, not of particle count,
        which a mesh that packs particles unevenly (a distorted one) would bias.
    """
    return grid_interpolant(mesh, share_grid(mesh, positions, material, materials[1], sigma=sigma, weights=weights)
                            - 0.5)


def share_grid(mesh: Mesh, positions: np.ndarray, material: np.ndarray, which: int, *, sigma: float | None = None,
               weights: np.ndarray | None = None, refine: int = 1, walls: str = "nearest",
               binned: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """(ny, nx) the smoothed share of material ``which`` in each bin of the mesh's regular grid of the box
    (see :func:`material_level_set`, whose field this is before the 0.5 is taken off); ``refine`` bins per
    cell and axis (``sigma`` then in those bins).

    ``walls``: how the smoothing treats the box's (non-periodic) sides. ``"nearest"``: the bins along a
    side repeated beyond it (an interface meeting the side obliquely is bent towards its normal within a
    couple of smoothing widths: the two layers at 30 degrees, N = 133, crossed the side 1.05 cells from
    the true crossing); ``"linear"``: at each bin the share of a weighted least-squares plane over the
    window, cut off at the sides (:func:`_local_linear`; 0.62 cells there; the same as ``"nearest"`` away
    from the sides, where the window is whole). ``binned``: the particles' ``(ones, counts)`` on
    these bins (:func:`binned_shares`), when the caller has them already."""
    if walls not in ("nearest", "linear"):
        raise ValueError(f"walls must be 'nearest' or 'linear', got {walls!r}")
    from scipy.ndimage import gaussian_filter

    sigma = default_sigma(mesh) if sigma is None else float(sigma)
    ones, counts = binned_shares(mesh, positions, material, which, weights=weights, refine=refine) \
        if binned is None else binned
    modes = ("nearest", "wrap" if mesh.periodic_x else "nearest")  # axes (y, x)
    if walls == "linear":
        return _local_linear(ones, counts, sigma, mesh.periodic_x)
    share = gaussian_filter(ones, sigma, mode=modes, truncate=3.0)
    weight = gaussian_filter(counts, sigma, mode=modes, truncate=3.0)
    return share / np.maximum(weight, 1e-300)


def binned_shares(mesh: Mesh, positions: np.ndarray, material: np.ndarray, which: int, *,
                  weights: np.ndarray | None = None, refine: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """``(ones, counts)``, each (ny, nx): the weight of material ``which``'s particles and of all particles in
    each bin of :func:`share_grid`'s grid (``refine`` bins per cell and axis)."""
    nx, ny = mesh.shape
    nx, ny = nx * refine, ny * refine
    xmin, xmax, ymin, ymax = mesh.bounds
    dx, dy = (xmax - xmin) / nx, (ymax - ymin) / ny
    bi = np.clip(((positions[:, 0] - xmin) / dx).astype(np.int64), 0, nx - 1)
    bj = np.clip(((positions[:, 1] - ymin) / dy).astype(np.int64), 0, ny - 1)
    b = bj * nx + bi
    w = np.ones(len(b)) if weights is None else np.asarray(weights, dtype=float)
    counts = np.bincount(b, weights=w, minlength=nx * ny)
    ones = np.bincount(b, weights=w * (material == which), minlength=nx * ny)
    return ones.reshape(ny, nx), counts.reshape(ny, nx)


def _local_linear(ones, counts, sigma, periodic_x):
    """(ny, nx) the share at each bin from a weighted least-squares plane over the bins about it (the bins'
    weights times a Gaussian of ``sigma`` bins, cut off at the box's sides): exact for a share linear over
    the window, so a side that cuts the window off tilts an interface that meets it far less than a padding
    does. Where the window is whole and the weights even, the plane's value is the plain smoothed share.
    Periodic in x: the plane is fitted in y only (the window is symmetric in x)."""
    from scipy.ndimage import gaussian_filter

    ny, nx = ones.shape
    modes = ("constant", "wrap" if periodic_x else "constant")
    Y, X = np.mgrid[0:ny, 0:nx].astype(float)
    g = lambda a: gaussian_filter(a, sigma, mode=modes, truncate=3.0, cval=0.0)  # noqa: E731
    w, s = counts, ones
    if periodic_x:
        X = np.zeros_like(X)
    m0, mx, my = g(w), g(w * X), g(w * Y)
    mxx, mxy, myy = g(w * X * X), g(w * X * Y), g(w * Y * Y)
    s0, sx, sy = g(s), g(s * X), g(s * Y)
    # moments about each bin
    cx, cy = mx - X * m0, my - Y * m0
    cxx = mxx - 2 * X * mx + X * X * m0
    cyy = myy - 2 * Y * my + Y * Y * m0
    cxy = mxy - X * my - Y * mx + X * Y * m0
    tx, ty = sx - X * s0, sy - Y * s0
    M = np.stack([np.stack([m0, cx, cy], -1), np.stack([cx, cxx, cxy], -1), np.stack([cy, cxy, cyy], -1)], -2)
    r = np.stack([s0, tx, ty], -1)
    if periodic_x:
        M[..., 1, :] = 0.0
        M[..., :, 1] = 0.0
        M[..., 1, 1] = 1.0
        r[..., 1] = 0.0
    M = M + np.eye(3) * 1e-12 * np.maximum(m0, 1e-300)[..., None, None]
    a = np.linalg.solve(M, r[..., None])[..., 0, 0]
    return np.clip(a, 0.0, 1.0)


def grid_interpolant(mesh: Mesh, field: np.ndarray, *, edge: str = "nearest"):
    """``f(points)`` (n,): the bilinear interpolant of a field on the bin centres of :func:`share_grid` (any
    number of bins per cell: the field's shape says). Between the outermost bin centres and the box's
    (non-periodic) sides, half a bin, ``edge="nearest"`` holds the outermost value and ``edge="linear"``
    carries the last two bins' slope on (an interface meeting a side obliquely then meets it where its
    course leads, not bent along the side's normal: the two layers at 30 degrees, N = 133, crossed 0.62
    cells from the true crossing with the first, 0.49 with the second)."""
    if edge not in ("nearest", "linear"):
        raise ValueError(f"edge must be 'nearest' or 'linear', got {edge!r}")
    from scipy.ndimage import map_coordinates

    ny, nx = field.shape
    xmin, xmax, ymin, ymax = mesh.bounds
    dx, dy = (xmax - xmin) / nx, (ymax - ymin) / ny
    grid = field
    lin = edge == "linear"
    if mesh.periodic_x:
        field = np.concatenate([field[:, -1:], field, field[:, :1]], axis=1)
    elif lin and field.shape[1] > 1:
        field = np.concatenate([2 * field[:, :1] - field[:, 1:2], field, 2 * field[:, -1:] - field[:, -2:-1]], axis=1)
    if lin and field.shape[0] > 1:
        field = np.concatenate([2 * field[:1] - field[1:2], field, 2 * field[-1:] - field[-2:-1]], axis=0)
    shift_x = 1.0 if (mesh.periodic_x or lin) else 0.0
    shift_y = 1.0 if lin else 0.0

    def f(points):
        points = np.asarray(points, dtype=float)
        if len(points) == 0:
            return np.zeros(0)
        fi = (points[:, 0] - xmin) / dx - 0.5 + shift_x
        fj = (points[:, 1] - ymin) / dy - 0.5 + shift_y
        return map_coordinates(field, [fj, fi], order=1, mode="nearest")

    f.grid = grid  # the field on the bin centres, as given
    return f


def _bisect(phi, a, b, fa):
    """Points on the segments ``a -> b`` (n, 2) where ``phi`` changes sign (``phi(a)`` = ``fa``); and their ``t``."""
    lo, hi = np.zeros(len(a)), np.ones(len(a))
    for _ in range(_BISECTIONS):
        mid = 0.5 * (lo + hi)
        f = phi(a + mid[:, None] * (b - a))
        same = np.sign(f) == np.sign(fa)
        lo = np.where(same, mid, lo)
        hi = np.where(same, hi, mid)
    t = 0.5 * (lo + hi)
    return a + t[:, None] * (b - a), t


def _valid(mesh: Mesh) -> bool:
    """Every cell's Jacobian is positive at its nodes and at 4 x 4 Gauss points."""
    from ..fem.mapping import jacobian
    from ..fem.quadrature import gauss_legendre

    pts = np.concatenate([mesh.element.nodes, gauss_legendre(4).points])
    J = jacobian(mesh.cell_coords, mesh.element.gradients(pts))
    det = J[..., 0, 0] * J[..., 1, 1] - J[..., 0, 1] * J[..., 1, 0]
    return bool(np.all(det > 0))


def _corner_jacobians(xy: np.ndarray, quads: np.ndarray) -> np.ndarray:
    """(n_quads, 4) twice the area of the corner triangles of each quad (counter-clockwise corners)."""
    p = xy[quads]  # (q, 4, 2)
    e1 = np.roll(p, -1, axis=1) - p
    e0 = p - np.roll(p, 1, axis=1)
    return e0[..., 0] * e1[..., 1] - e0[..., 1] * e1[..., 0]


def fit_mesh_to_particles(mesh: Mesh, positions: np.ndarray, material: np.ndarray, *,
                          sigma: float | None = None, weights: np.ndarray | None = None,
                          cell: np.ndarray | None = None) -> FittedMesh:
    """Move the mesh's nodes onto the interface between the particles' two materials (see the module).

    With ``cell`` (each particle's cell in ``mesh``) the fit is checked against
    the particles: a cell the fit leaves unmoved, all of whose particles (two or
    more) are of one material, must not be given the other. Where one is, the smoothing was wider
    than a feature of the geometry (a thin band, a fault); the fit is tried
    again with half the smoothing, down to half a cell, and then given up.

    Raises
    ------
    InterfaceFitError
        When the particles carry more than two materials, or (with ``cell``) the
        reconstruction cannot follow the interface at any smoothing.
    """
    if cell is None:
        return _fit(mesh, positions, material, sigma=sigma, weights=weights)
    cell = np.asarray(cell, dtype=np.int64)
    material = np.asarray(material)
    counts = np.bincount(cell, minlength=mesh.n_cells)
    first = np.bincount(cell, weights=(material == material.min()), minlength=mesh.n_cells)
    pure_low = (counts >= 2) & (first == counts)
    pure_high = (counts >= 2) & (first == 0)
    s = default_sigma(mesh) if sigma is None else float(sigma)
    while True:
        fit = _fit(mesh, positions, material, sigma=s, weights=weights)
        lo, hi = fit.materials
        # cells the fit left as they were must keep their particles' material (moved ones change their particles)
        same = ~np.any(fit.mesh.nodes != mesh.nodes, axis=1)[mesh.cells].any(axis=1)
        wrong = int(np.count_nonzero(same & ((pure_low & (fit.cell_material == hi))
                                             | (pure_high & (fit.cell_material == lo)))))
        # a material the particles carry must keep cells of its own (a region a few cells across can vanish)
        cm = fit.cell_material
        vanished = lo != hi and not (np.any((cm == lo) | (cm < 0)) and np.any((cm == hi) | (cm < 0)))
        if (wrong == 0 and not vanished) or lo == hi:
            return fit
        if s <= 0.5 and vanished:
            raise InterfaceFitError("the fitted mesh leaves one material no cell at any smoothing: its region is "
                                    "thinner than the reconstruction can follow")
        if s <= 0.5:
            raise InterfaceFitError(f"the reconstructed interface misses the particles in {wrong} cell(s) even "
                                    "with half a cell of smoothing: a feature of the geometry is thinner than "
                                    "the reconstruction can follow")
        log.debug("fit with smoothing %.2f cells gives %d cell(s) the wrong material; halving it", s, wrong)
        s = max(0.5, 0.5 * s)


def _fit(mesh: Mesh, positions: np.ndarray, material: np.ndarray, *, sigma: float | None = None,
         weights: np.ndarray | None = None) -> FittedMesh:
    """The fit with one smoothing (see :func:`fit_mesh_to_particles`)."""
    positions = np.asarray(positions, dtype=float)
    material = np.asarray(material)
    present = np.unique(material)
    if len(present) > 2:
        raise InterfaceFitError(f"the particles carry {len(present)} materials ({present.tolist()}); "
                                "fitting follows the interface between two")
    nx, ny = mesh.shape
    p = mesh.degree
    mx, my = mesh.lattice_shape
    lat = np.arange(mesh.n_nodes).reshape(my, mx)
    vert = lat[::p, ::p]  # (ny + 1, nx + 1) the vertex lattice
    quads = np.stack([vert[:-1, :-1], vert[:-1, 1:], vert[1:, 1:], vert[1:, :-1]], axis=-1).reshape(-1, 4)
    if len(present) < 2:  # one material: nothing to fit
        cm = np.full(mesh.n_cells, int(present[0]) if len(present) else 0)
        return FittedMesh(mesh, cm, (int(present[0]) if len(present) else 0,) * 2, 0, 0)
    mats = (int(present[0]), int(present[1]))
    phi = material_level_set(mesh, positions, material, mats, sigma=sigma, weights=weights)
    xy = mesh.nodes
    vid = vert.ravel()
    f = np.zeros(mesh.n_nodes)
    f[vid] = phi(xy[vid])
    graph = _fit_graph(mesh, lat, f.reshape(lat.shape)[::p, ::p], phi, mats)
    if graph is not None:
        return graph
    closed = _fit_closed(mesh, lat, positions, material, mats, sigma=sigma, weights=weights)
    if closed is not None:
        return closed

    return _fit_by_snapping(mesh, lat, vert, quads, f, phi, mats, vid)


class _Snapper:
    """The last resort of the fit: each cut lattice edge's nearer free end moved onto the crossing.

    Boundary vertices move only along their side, a periodic seam's twins together, and a pass's moves
    that flatten a cell are undone.
    """

    def __init__(self, mesh, vert, quads, f, phi):
        nx, ny = mesh.shape
        self.mesh, self.vert, self.quads, self.f, self.phi = mesh, vert, quads, f, phi
        # the lattice's edges (a, b) and whether each runs along x
        h_edges = np.stack([vert[:, :-1].ravel(), vert[:, 1:].ravel()], axis=1)
        v_edges = np.stack([vert[:-1, :].ravel(), vert[1:, :].ravel()], axis=1)
        self.all_edges = np.concatenate([h_edges, v_edges])
        self.all_horizontal = np.concatenate([np.ones(len(h_edges), bool), np.zeros(len(v_edges), bool)])
        # each quad's four edges, as indices into all_edges
        nxv = nx + 1
        qi, qj = np.meshgrid(np.arange(nx), np.arange(ny))
        qi, qj = qi.ravel(), qj.ravel()
        n_h = len(h_edges)
        self.quad_edges = np.stack([qj * nx + qi, n_h + qj * nxv + qi + 1, (qj + 1) * nx + qi, n_h + qj * nxv + qi],
                                   axis=1)
        # which vertices may move along which edges: boundary vertices only along the boundary
        on = {k: np.zeros(mesh.n_nodes, bool) for k in ("left", "right", "bottom", "top")}
        for k in on:
            if k in mesh.boundaries:
                on[k][mesh.boundaries[k]] = True
        self.side_x = on["left"] | on["right"]  # may move only vertically
        self.side_y = on["bottom"] | on["top"]  # may move only horizontally
        self.twin = np.arange(mesh.n_nodes)
        if mesh.periodic_x:  # one seam: the right column's vertices are the left's, and move with them
            self.twin[vert[:, -1]] = vert[:, 0]
        self.xy = mesh.nodes
        self.new = self.xy.copy()
        self.moved = np.zeros(mesh.n_nodes, bool)
        self.ref = _corner_jacobians(self.xy, quads)

    def _claims(self, edge_ids):
        """The vertices to move for the given cut edges, and where: each its nearest crossing."""
        xy, f, moved, twin = self.xy, self.f, self.moved, self.twin
        e, hor = self.all_edges[edge_ids], self.all_horizontal[edge_ids]
        cross, t = _bisect(self.phi, xy[e[:, 0]], xy[e[:, 1]], f[e[:, 0]])
        length = np.linalg.norm(xy[e[:, 1]] - xy[e[:, 0]], axis=1)
        # either end, the nearer first; an end already moved is not moved again
        mover = np.concatenate([e[:, 0], e[:, 1]])
        dist = np.concatenate([t, 1 - t]) * np.concatenate([length, length])
        cross2 = np.concatenate([cross, cross])
        hor2 = np.concatenate([hor, hor])
        near = np.concatenate([t <= 0.5, t > 0.5])
        side_x, side_y = self.side_x, self.side_y
        ok = ~((side_x[mover] & hor2) | (side_y[mover] & ~hor2) | (side_x[mover] & side_y[mover]))
        # the farther end only where the nearer has moved already (for another crossing)
        ok &= ~moved[mover] & (near | moved[np.concatenate([e[:, 1], e[:, 0]])])
        mover, dist, cross2 = twin[mover[ok]], dist[ok], cross2[ok]
        order = np.lexsort((dist, mover))  # a vertex claimed twice takes its nearest crossing
        first = np.ones(len(order), bool)
        first[1:] = mover[order][1:] != mover[order][:-1]
        take = order[first]
        return mover[take], cross2[take]

    def _undo_flattening(self, recent) -> int:
        """Undo this pass's moves that flatten a cell, until none does; returns how many were undone."""
        new, moved, xy, quads, twin = self.new, self.moved, self.xy, self.quads, self.twin
        undone = 0
        for _ in range(10):
            bad = (_corner_jacobians(new, quads) < MIN_JACOBIAN_FRACTION * self.ref).any(axis=1)
            if not bad.any():
                break
            back = np.unique(quads[bad])
            back = back[recent[back]]
            if len(back) == 0:
                break
            back = np.unique(np.concatenate([back, np.nonzero(np.isin(twin, twin[back]))[0]]))
            new[back] = xy[back]
            moved[back] = False
            recent[back] = False
            undone += len(back)
        return undone

    def snap(self, edge_ids):
        """Move, for each given cut edge, its nearer free end onto the crossing; undo what flattens a cell."""
        mover, cross2 = self._claims(edge_ids)
        if len(mover) == 0:
            return 0, 0
        mesh, vert = self.mesh, self.vert
        self.new[mover] = cross2
        self.moved[mover] = True
        recent = np.zeros(mesh.n_nodes, bool)
        recent[mover] = True
        if mesh.periodic_x:
            left, right = vert[:, 0], vert[:, -1]
            self.new[right, 1] = self.new[left, 1]
            self.moved[right] = self.moved[left]
            recent[right] = recent[left]
        undone = self._undo_flattening(recent)
        return int(recent.sum()), undone

    def signs(self):
        """The level set with moved vertices on it, and which quads have a corner on either side."""
        fv = np.where(self.moved, 0.0, self.f)
        sq = np.sign(fv[self.quads])
        return fv, (sq > 0).any(axis=1), (sq < 0).any(axis=1)

    def run(self) -> int:
        """Snap every cut edge, then the edges of cells still cut, a few passes; returns the moves undone."""
        all_edges, fv = self.all_edges, self.f
        cut_edge = fv[all_edges[:, 0]] * fv[all_edges[:, 1]] < 0
        _, undone = self.snap(np.nonzero(cut_edge)[0])
        for _ in range(4):  # cells still cut: snap the crossings of their own edges, the nearer free end
            fv, pos, neg = self.signs()
            still = np.nonzero(pos & neg)[0]
            if len(still) == 0:
                break
            ids = np.unique(self.quad_edges[still])
            ids = ids[fv[all_edges[ids, 0]] * fv[all_edges[ids, 1]] < 0]
            n_new, u = self.snap(ids)
            undone += u
            if n_new == 0:
                break
        return undone


def _fit_by_snapping(mesh, lat, vert, quads, f, phi, mats, vid) -> FittedMesh:
    """The fit where neither a graph nor a closed loop follows the interface: snapping, then the Q2 nodes."""
    snapper = _Snapper(mesh, vert, quads, f, phi)
    undone = snapper.run()
    xy, new, moved = snapper.xy, snapper.new, snapper.moved
    _, pos, neg = snapper.signs()
    # cells of one material: no two remaining corners on opposite sides
    cell_material = np.where(pos & neg, -1, np.where(pos, mats[1], np.where(neg, mats[0], -1)))
    if mesh.degree == 2:
        q2 = _place_q2_nodes(mesh, xy, new, moved | (np.abs(f) == 0) & np.isin(np.arange(mesh.n_nodes), vid),
                              lat, phi)
        fitted = mesh.with_nodes(q2)
        if not _valid(fitted):  # the mid-side nodes on the curve would fold a cell: they follow their vertices
            fitted = mesh.with_nodes(_place_q2_nodes(mesh, xy, new, np.zeros(mesh.n_nodes, bool), lat, phi))
    else:
        fitted = mesh.with_nodes(new)
    if not _valid(fitted):  # nothing moves (n_moved 0): the caller decides, and the run says so
        log.debug("the fitted mesh would fold a cell; the mesh is left as it is")
        return FittedMesh(mesh, np.full(mesh.n_cells, -1), mats, 0, int(moved.sum()), phi)
    log.debug("fitted mesh: %d vertices moved, %d moves undone, %d cells still cut", int(moved.sum()), undone,
              int((cell_material < 0).sum()))
    return FittedMesh(fitted, cell_material, mats, int(moved.sum()), undone, phi)


#: Rows (or columns) on either side of the interface's that are re-spaced to follow it.
RESPACED = 3
#: The crossings' regression window: WIDTH_FACTOR * N^WIDTH_POWER cells (at least 3); it follows
#: interfaces whose wavelength is longer than the window, their curvature by the local quadratic.
WIDTH_FACTOR, WIDTH_POWER = 0.5, 0.85


#: The local quadratic regression becomes a local linear one towards an open line's ends, over this fraction of
#: the window from either end.
BLEND = 0.5


def _local_polynomial(s: np.ndarray, v: np.ndarray, at: np.ndarray, width: float, period: float | None,
                      degree: int) -> np.ndarray:
    """Locally weighted polynomial regression of ``v(s)`` at ``at`` (tricube weights over ``width``)."""
    d = at[:, None] - s[None, :]
    if period is not None:
        d = (d + 0.5 * period) % period - 0.5 * period
    w = np.clip(1 - (np.abs(d) / width) ** 3, 0, None) ** 3
    A = np.stack([d**k for k in range(degree + 1)], axis=-1)  # (m, n, degree + 1) about each evaluation point
    AtW = np.swapaxes(A * w[..., None], 1, 2)
    coef = np.linalg.solve(AtW @ A + 1e-14 * np.eye(degree + 1), (AtW @ v[:, None])[..., 0][..., None])[..., 0]
    return coef[:, 0]


def _local_quadratic(s: np.ndarray, v: np.ndarray, at: np.ndarray, width: float, period: float | None) -> np.ndarray:
    """Local quadratic regression of ``v(s)`` at ``at``; on an open line, blended into a local linear one over the
    last :data:`BLEND` windows at either end, where a one-sided quadratic fit is noisy (it set the worst stress on
    Q2 at the box's sides; measured in the README)."""
    q = _local_polynomial(s, v, at, width, period, 2)
    if period is not None:
        return q
    lam = np.clip(np.minimum(at - s.min(), s.max() - at) / (BLEND * width), 0.0, 1.0)
    return lam * q + (1 - lam) * _local_polynomial(s, v, at, width, period, 1)


def _fit_graph(mesh, lat, fv, phi, mats):
    """The fit where the interface crosses every lattice column once (or every row): None where it does not.

    One lattice row (column) is moved onto the interface, whose crossings of the
    columns (rows) are smoothed by a local quadratic regression over
    ``WIDTH_FACTOR N^WIDTH_POWER`` cells; :data:`RESPACED` rows on either side (fewer, at least one, where the
    box's side is nearer) are re-spaced between it and the unmoved rows beyond, keeping their order. No cell is
    then cut.
    """
    nx, ny = mesh.shape
    p = mesh.degree
    for axis in (0, 1):  # 0: interface across the columns (y = g(x)); 1: across the rows (x = g(y))
        F = fv if axis == 0 else fv.T  # (lines across the interface, lines along it) -> F[k, i] along line i
        L = lat if axis == 0 else lat.T  # full lattice, same orientation
        n_along, n_lines = F.shape
        change = np.sign(F[1:]) * np.sign(F[:-1]) < 0  # (edges along each line, lines)
        if not np.all(change.sum(axis=0) == 1) or np.any(F == 0):
            continue
        k = np.argmax(change, axis=0)  # the cut edge on each line: between vertices k and k + 1
        lines = np.arange(n_lines)
        va, vb = L[::p, ::p][k, lines], L[::p, ::p][k + 1, lines]
        xy = mesh.nodes
        cross, t = _bisect(phi, xy[va], xy[vb], F[k, lines])
        row = int(np.bincount(np.where(t < 0.5, k, k + 1)).argmax())  # the vertex row most lines would pick
        periodic = mesh.periodic_x and axis == 0
        # RESPACED rows on either side where the box has them, fewer (at least one) near its sides
        respaced = min(RESPACED, row - 1, n_along - 2 - row)
        if respaced < 1:
            continue  # too near the box's side to re-space
        comp = 1 - axis  # the coordinate that moves (y for axis 0)
        along = xy[L[::p, ::p][row, lines], axis]  # where each line sits along the interface
        width = max(3.0, WIDTH_FACTOR * max(nx, ny) ** WIDTH_POWER) * (mesh.cell_size[axis])
        span = (mesh.bounds[1] - mesh.bounds[0]) if periodic else None
        # targets for every node of the interface row of the full lattice (Q2: the mid-side nodes too)
        R = p * row
        full_along = xy[L[R], axis]
        target = _local_quadratic(along, cross[:, comp], full_along, width, span)
        lo_fixed, hi_fixed = p * (row - respaced - 1), p * (row + respaced + 1)
        col = xy[L, comp]  # (n_full_along, n_full_lines) the moving coordinate
        old_r = col[R]
        if np.any(target <= col[lo_fixed]) or np.any(target >= col[hi_fixed]):
            continue
        new_col = col.copy()
        below = slice(lo_fixed + 1, R)
        above = slice(R + 1, hi_fixed)
        a0, b0 = col[lo_fixed], col[hi_fixed]
        new_col[below] = a0 + (col[below] - a0) * (target - a0) / (old_r - a0)
        new_col[above] = b0 + (col[above] - b0) * (b0 - target) / (b0 - old_r)
        new_col[R] = target
        nodes = xy.copy()
        nodes[L.ravel(), comp] = new_col.ravel()
        if periodic:
            nodes[lat[:, -1], 1] = nodes[lat[:, 0], 1]
        fitted = mesh.with_nodes(nodes)
        if not _valid(fitted):
            log.debug("fitted mesh: re-spacing along lattice %s %d would fold a cell", "row" if axis == 0 else
                      "column", row)
            continue
        # cells on the low side of the interface row take the low side's material
        ci, cj = np.arange(mesh.n_cells) % nx, np.arange(mesh.n_cells) // nx
        low = (cj if axis == 0 else ci) < row
        low_mat = mats[0] if np.median(F[: max(k.min(), 1)]) < 0 else mats[1]
        high_mat = mats[1] if low_mat == mats[0] else mats[0]
        cell_material = np.where(low, low_mat, high_mat)
        log.debug("fitted mesh: interface along lattice %s %d, %d nodes moved", "row" if axis == 0 else "column",
                  row, int(np.count_nonzero(np.any(nodes != xy, axis=1))))
        return FittedMesh(fitted, cell_material, mats, int(n_lines), 0, phi)
    return None


#: The closed fit's level set is smoothed over at most this many cells: the regression along the loop does the
#: rest, without the inward shift that a wide smoothing gives a curved interface (about sigma^2 / 2 R).
CLOSED_SIGMA = 0.75
#: Q2: spread the loop's vertices evenly over the angles (the concentric map of the square onto the disc).
CLOSED_EVEN_ANGLES = True
#: The closed loop's band, in rings on either side, is tried at these fractions of its half-width (plus one).
CLOSED_BAND_FRACTIONS = (0.18, 0.3, 0.45)
#: The lattice loop's half-width, as a fraction of the region's equivalent radius (area / pi)^(1/2) in cells.
CLOSED_HALF_FRACTION = 0.85


def _fit_closed(mesh, lat, positions, material, mats, *, sigma=None, weights=None):
    """The fit where one material is a single region away from the box's sides: None where it is not.

    A square loop of lattice vertices, centred on the vertex nearest the
    region's centroid and of half-width ``CLOSED_HALF_FRACTION`` times the
    region's equivalent radius, is mapped onto the interface along rays from
    that vertex: the loop's crossings of the rays (of a level set smoothed over
    at most ``CLOSED_SIGMA`` cells) are smoothed by a local quadratic regression
    in the ray's angle, over the window of :func:`_fit_graph` along the loop, and
    corrected for the smoothing's inward shift of a curved level (curvature times
    half the smoothing's variance), and every node within :data:`RESPACED` rings
    of the loop moves along its ray by a map linear between rings that keeps the
    rings beyond in place (on Q2 also turned towards the angle of the concentric
    map of the square onto the disc, :data:`CLOSED_EVEN_ANGLES`). The loop's
    inside is then one material and the outside the other; no cell is cut. The
    four cells at the loop's corners get an angle near 180 degrees (two of their
    edges lie on the smooth curve), positive but shrinking with the cell.
    Where the region is not star-shaped about the vertex (a ray crosses twice),
    reaches within a cell of the box or past the loop's band, or is too small
    (a loop of half-width under 2 cells), None; the debug log says which.
    """
    w = np.ones(len(material)) if weights is None else np.asarray(weights, dtype=float)
    cell_size = float(np.mean(mesh.cell_size))
    xmin, xmax, ymin, ymax = mesh.bounds
    for inside in mats:
        m = material == inside
        if not m.any():
            continue
        pm = positions[m]
        if (pm[:, 0].min() < xmin + cell_size or pm[:, 0].max() > xmax - cell_size
                or pm[:, 1].min() < ymin + cell_size or pm[:, 1].max() > ymax - cell_size):
            if w[m].sum() < 0.5 * w.sum():  # say so for a minority material only (the matrix always does)
                log.debug("closed fit: material %d reaches within a cell of the box's sides", inside)
            continue
        centroid = (positions[m] * w[m, None]).sum(axis=0) / w[m].sum()
        radius = np.sqrt(w[m].sum() / np.pi)
        half = int(round(CLOSED_HALF_FRACTION * radius / cell_size))
        # rings re-spaced on either side: enough to hold the curve (the loop lies 15 % inside it, its corners
        # about 20 % outside), at least RESPACED, and inside the loop; a wider band where a narrower one folds a
        # cell or lets the curve out (large loops: their corners move in by more cells)
        bands = sorted({min(max(RESPACED, int(np.ceil(f * half)) + 1), half - 1) for f in CLOSED_BAND_FRACTIONS})
        for band in bands:
            fitted = _closed_fit_for(mesh, lat, positions, material, mats, m, inside, half, band, centroid, sigma,
                                     weights)
            if fitted is not None:
                return fitted
    return None


def _turn_to_even_angles(mesh, ga, gb, theta):
    """The turn from each node's ray angle ``theta`` to the concentric map's angle of its lattice offset ``(ga, gb)``
    from the loop's centre (the square's perimeter spread evenly over the angles), in physical directions."""
    major_x = np.abs(ga) >= np.abs(gb)
    with np.errstate(divide="ignore", invalid="ignore"):
        even = np.where(major_x, np.where(ga > 0, 0.0, np.pi) + 0.25 * np.pi * gb / ga,
                        np.where(gb > 0, 0.5, -0.5) * np.pi - 0.25 * np.pi * ga / gb)
    dx, dy = mesh.cell_size
    even = np.arctan2(np.sin(even) * dy, np.cos(even) * dx)  # index space to physical directions
    return (even - theta + np.pi) % (2 * np.pi) - np.pi


def _crossings_on_rays(theta_loop, rc, theta, width, s, cell_size):
    """The interface's distance along each ray ``theta``: the loop's crossings ``rc`` (at ``theta_loop``) smoothed
    by a local quadratic in the angle, and corrected for the smoothing's inward shift of a curved level: the 0.5
    level of a smoothed indicator lies inside a convex curve by kappa var / 2, var the smoothing's variance
    (sigma^2 cells^2, plus 1/12 for the binning and 1/6 for the bilinear interpolation between bins)."""
    target = _local_quadratic(theta_loop, rc, theta, width, 2 * np.pi)
    dt = 0.02
    r_m = _local_quadratic(theta_loop, rc, theta - dt, width, 2 * np.pi)
    r_p = _local_quadratic(theta_loop, rc, theta + dt, width, 2 * np.pi)
    d1, d2 = (r_p - r_m) / (2 * dt), (r_p - 2 * target + r_m) / dt**2
    kappa = (target**2 + 2 * d1**2 - target * d2) / (target**2 + d1**2) ** 1.5
    return target + 0.5 * kappa * (s**2 + 0.25) * cell_size**2


def _closed_fit_for(mesh, lat, positions, material, mats, m, inside, half, band, centroid, sigma, weights):
    """One loop (material ``inside``, half-width ``half``, ``band`` rings either side) mapped onto the interface,
    or None with the reason logged (see :func:`_fit_closed`)."""
    nx, ny = mesh.shape
    p = mesh.degree
    cell_size = float(np.mean(mesh.cell_size))
    if half < 2:
        log.debug("closed fit: material %d's region is too small for a loop (half-width %d cells)", inside, half)
        return None
    vert = lat[::p, ::p]
    d2 = ((mesh.nodes[vert.ravel()] - centroid) ** 2).sum(axis=1)
    jc, ic = np.unravel_index(int(np.argmin(d2)), vert.shape)
    reach = half + band + 1
    if ic - reach < 0 or ic + reach > nx or jc - reach < 0 or jc + reach > ny:
        log.debug("closed fit: material %d's loop would reach the box's side", inside)
        return None
    if np.any(m & ((positions[:, 0] < mesh.nodes[vert[jc, ic - reach], 0])
                   | (positions[:, 0] > mesh.nodes[vert[jc, ic + reach], 0])
                   | (positions[:, 1] < mesh.nodes[vert[jc - reach, ic], 1])
                   | (positions[:, 1] > mesh.nodes[vert[jc + reach, ic], 1]))):
        log.debug("closed fit: material %d reaches beyond the loop's band", inside)
        return None
    s = CLOSED_SIGMA if sigma is None else min(float(sigma), CLOSED_SIGMA)
    phi = material_level_set(mesh, positions, material, mats, sigma=s, weights=weights)
    c = mesh.nodes[vert[jc, ic]]
    sign_in = 1.0 if inside == mats[1] else -1.0
    if sign_in * phi(c[None])[0] <= 0:
        log.debug("closed fit: material %d's region does not hold its own centre", inside)
        return None
    # every node's ring coordinate rho (1 on the loop) in lattice units about the centre vertex
    jj, ii = np.unravel_index(np.arange(lat.size), lat.shape)
    node = lat.ravel()
    rho = np.maximum(np.abs(ii / p - ic), np.abs(jj / p - jc)) / half
    lo, hi = (half - band) / half, (half + band) / half
    sel = (rho > lo) & (rho < hi)
    nodes = node[sel]
    r = rho[sel]
    d = mesh.nodes[nodes] - c
    dist = np.hypot(d[:, 0], d[:, 1])
    u = d / dist[:, None]
    theta = np.arctan2(u[:, 1], u[:, 0])
    loop_pt = dist / r  # distance of the loop's point on each node's ray
    # the crossings along the loop vertices' rays, checked for a single crossing out to the outer ring
    on_loop = np.isclose(r, 1.0) & (jj[sel] % p == 0) & (ii[sel] % p == 0)
    a = np.repeat(c[None], int(on_loop.sum()), axis=0)
    b = c + u[on_loop] * (hi * loop_pt[on_loop])[:, None]
    samples = np.linspace(0.0, 1.0, 4 * (half + band) + 1)
    along = phi((a[:, None, :] + samples[None, :, None] * (b - a)[:, None, :]).reshape(-1, 2))
    along = along.reshape(len(a), len(samples)) * sign_in
    if np.any(along[:, -1] >= 0) or np.any(np.count_nonzero(np.diff(np.sign(along), axis=1), axis=1) != 1):
        log.debug("closed fit: material %d's region is not star-shaped about its centre", inside)
        return None
    cross, _ = _bisect(phi, a, b, phi(a))
    rc = np.hypot(*(cross - c).T)
    width = min(max(3.0, WIDTH_FACTOR * max(nx, ny) ** WIDTH_POWER) * cell_size / rc.mean(), 0.5 * np.pi)
    # Q2: each node's angle on the curve from the loop's perimeter spread evenly over the angles (the
    # concentric map of the square onto the disc), not the ray's own angle, which crowds the loop's vertices
    # towards its corners: there the curved edges of the corner cell meet at 180 degrees, and a crowded corner
    # cell is nearly flat; blended back to the ray's angle on the fixed rings (by w^2). Q1's straight edges
    # meet at less than 180 degrees, and Q1 is better off with the rays (measured, README)
    blend = np.where(r <= 1, (r - lo) / (1 - lo), (hi - r) / (hi - 1))
    if CLOSED_EVEN_ANGLES and p == 2:
        theta_new = theta + blend * blend * _turn_to_even_angles(mesh, ii[sel] / p - ic, jj[sel] / p - jc, theta)
    else:
        theta_new = theta
    u_new = np.column_stack([np.cos(theta_new), np.sin(theta_new)])
    target = _crossings_on_rays(theta[on_loop], rc, theta_new, width, s, cell_size)
    if np.any(target <= lo * loop_pt) or np.any(target >= hi * loop_pt):
        log.debug("closed fit: the interface of material %d leaves the loop's band", inside)
        return None
    new_r = np.where(r <= 1, lo * loop_pt + blend * (target - lo * loop_pt),
                     hi * loop_pt + blend * (target - hi * loop_pt))
    xy = mesh.nodes.copy()
    xy[nodes] = c + u_new * new_r[:, None]
    fitted = mesh.with_nodes(xy)
    if p == 2 and not _valid(fitted):  # curved edges fold a corner cell: straight edges between the vertices
        vmask = np.zeros(mesh.n_nodes, bool)
        vmask[lat[::p, ::p].ravel()] = True
        fitted = mesh.with_nodes(_place_q2_nodes(mesh, mesh.nodes, np.where(vmask[:, None], xy, mesh.nodes),
                                                 np.zeros(mesh.n_nodes, bool), lat, phi))
    if not _valid(fitted):
        log.debug("closed fit: the loop would fold a cell (band %d)", band)
        return None
    ci, cj = np.arange(mesh.n_cells) % nx, np.arange(mesh.n_cells) // nx
    inner = np.maximum(np.abs(ci + 0.5 - ic), np.abs(cj + 0.5 - jc)) < half
    outside = mats[0] if inside == mats[1] else mats[1]
    cell_material = np.where(inner, inside, outside)
    log.debug("fitted mesh: closed interface on a loop of half-width %d about vertex (%d, %d)", half, ic, jc)
    return FittedMesh(fitted, cell_material, mats, int(np.count_nonzero(on_loop)), 0, phi)


def _place_q2_nodes(mesh, old, new, on_interface, lat, phi):
    """Mid-side nodes between two interface vertices onto the interface; the rest follow their vertices."""
    out = new.copy()
    disp = new - old
    # mid-side nodes: odd i, even j (horizontal edges) and even i, odd j (vertical edges)
    for mids, a, b in ((lat[::2, 1::2], lat[::2, :-1:2], lat[::2, 2::2]),
                       (lat[1::2, ::2], lat[:-1:2, ::2], lat[2::2, ::2])):
        mids, a, b = mids.ravel(), a.ravel(), b.ravel()
        out[mids] = old[mids] + 0.5 * (disp[a] + disp[b])
        both = on_interface[a] & on_interface[b]
        if both.any():
            m, pa, pb = mids[both], new[a[both]], new[b[both]]
            chord = pb - pa
            normal = np.column_stack([-chord[:, 1], chord[:, 0]])
            mid = 0.5 * (pa + pb)
            lo, hi = mid - 0.25 * normal, mid + 0.25 * normal
            flo, fhi = phi(lo), phi(hi)
            ok = flo * fhi < 0
            if ok.any():
                pts, _ = _bisect(phi, lo[ok], hi[ok], flo[ok])
                out[m[ok]] = pts
            out[m[~ok]] = mid[~ok]
    # centre nodes: transfinite (Gordon-Hall) from the moved edges
    centre = lat[1::2, 1::2].ravel()
    c0, c1 = lat[:-1:2, :-1:2].ravel(), lat[:-1:2, 2::2].ravel()
    c2, c3 = lat[2::2, 2::2].ravel(), lat[2::2, :-1:2].ravel()
    m0, m1 = lat[:-1:2, 1::2].ravel(), lat[1::2, 2::2].ravel()
    m2, m3 = lat[2::2, 1::2].ravel(), lat[1::2, :-1:2].ravel()
    dm = (out - old)
    out[centre] = old[centre] + 0.5 * (dm[m0] + dm[m1] + dm[m2] + dm[m3]) - 0.25 * (dm[c0] + dm[c1] + dm[c2] + dm[c3])
    return out
