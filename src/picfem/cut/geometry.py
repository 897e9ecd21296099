"""The material pieces of every cell, and the interfaces between them, from a level set per material.

A point belongs to the material whose score is largest (``scores(points)`` (n, M)). On each cell a
regular grid of ``k x k`` sub-squares in reference coordinates, each halved into two triangles, carries
the scores at its vertices; on a triangle they are taken linear, so that the region of material ``m`` in
it is a convex polygon (the triangle clipped by ``s_m - s_j >= 0`` for every other material ``j`` present
at its vertices) and the boundary between ``a`` and ``b`` a straight segment (``s_a = s_b``, clipped by
every third material). Any number of materials, junctions of three, features as thin as a sub-square and
corners are represented alike; the geometric error is that of piecewise-linear interpolation on the
sub-grid, ``O((h / k)^2)`` for a smooth score.

Cells whose sub-grid vertices all take one material are whole (one piece, the cell's own quadrature);
the others are *cut*, each of their materials a piece with its own quadrature points.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np


__all__ = ["CutGeometry", "cut_geometry", "TRIANGLE_RULES"]

#: Triangle rules on the reference triangle (0,0), (1,0), (0,1): barycentric points and weights summing to 1.
TRIANGLE_RULES = {
    2: (np.array([[2 / 3, 1 / 6, 1 / 6], [1 / 6, 2 / 3, 1 / 6], [1 / 6, 1 / 6, 2 / 3]]), np.full(3, 1 / 3)),
    4: (np.array([[0.108103018168070, 0.445948490915965, 0.445948490915965],
                  [0.445948490915965, 0.108103018168070, 0.445948490915965],
                  [0.445948490915965, 0.445948490915965, 0.108103018168070],
                  [0.816847572980459, 0.091576213509771, 0.091576213509771],
                  [0.091576213509771, 0.816847572980459, 0.091576213509771],
                  [0.091576213509771, 0.091576213509771, 0.816847572980459]]),
        np.array([0.223381589678011] * 3 + [0.109951743655322] * 3)),
}

#: Segment rules on [0, 1]: Gauss points and weights.
SEGMENT_RULES = {n: ((np.polynomial.legendre.leggauss(n)[0] + 1) / 2, np.polynomial.legendre.leggauss(n)[1] / 2)
                 for n in (2, 3, 4)}


@dataclass(frozen=True, eq=False)
class CutGeometry:
    """Pieces (a cell's part of one material) and interface segments, with their quadrature points.

    Attributes
    ----------
    n_materials : int
    piece_cell, piece_material : (n_pieces,) ndarray of int
    cut : (n_cells,) ndarray of bool
        Cells holding more than one material.
    whole_material : (n_cells,) ndarray of int
        The material of a whole cell; -1 for a cut one.
    vol_piece, vol_xi, vol_w : ndarrays
        Quadrature points inside the cut cells' pieces: the piece (n,), reference point (n, 2) and
        reference weight (n,) (multiply by the Jacobian determinant for physical weights).
    seg_cell, seg_a, seg_b : (n_seg_pts,) ndarray of int
        Interface quadrature points: their cell and the pieces on either side (``a``, ``b``; the normal
        points from ``a`` into ``b``).
    seg_xi, seg_dxi : (n_seg_pts, 2) ndarray
        Reference point, and the segment's reference tangent times the point's weight (the physical
        length element is ``|J seg_dxi|``).
    seg_grad : (n_seg_pts, 2) ndarray
        Reference gradient of ``s_a - s_b`` there (it points into ``a``; the physical normal into ``b`` is
        ``-J^-T seg_grad``, normalised).
    k : int
        Sub-squares per axis.
    cut_index : (n_cells,) ndarray of int
        Each cut cell's index among the cut cells (-1 for a whole one).
    entry : (n_cut * 2 k^2, n_materials) ndarray of int
        The piece of each cut cell's sub-triangle and material (-1: none there).
    links : (n_links, 3) ndarray of int
        Pieces of one material joined across a cell edge (the first in the left or lower cell), and the
        edge's kind (0: the first cell's right side, 1: its top).
    copies : (n_pieces, n_basis) ndarray of int
        The velocity unknowns' copy of each piece's local node: one per connected part of a material about
        the node (a piece's own and its neighbours' joined across the edges through the node).
    n_copies : int
    """

    n_materials: int
    piece_cell: np.ndarray
    piece_material: np.ndarray
    cut: np.ndarray
    whole_material: np.ndarray
    vol_piece: np.ndarray
    vol_xi: np.ndarray
    vol_w: np.ndarray
    seg_cell: np.ndarray
    seg_a: np.ndarray
    seg_b: np.ndarray
    seg_xi: np.ndarray
    seg_dxi: np.ndarray
    seg_grad: np.ndarray
    k: int = 4
    cut_index: np.ndarray = None
    entry: np.ndarray = None
    links: np.ndarray = None
    copies: np.ndarray = None
    n_copies: int = 0

    @property
    def n_pieces(self) -> int:
        return len(self.piece_cell)

    def piece_at(self, cells: np.ndarray, xi: np.ndarray, material: np.ndarray) -> np.ndarray:
        """The piece of ``material`` holding each reference point ``xi`` (n, 2) of ``cells``: the piece of the
        sub-triangle there (-1 where it holds none of that material)."""
        cells = np.asarray(cells)
        material = np.asarray(material)
        k = self.k
        f = np.clip((np.asarray(xi) + 1.0) * 0.5 * k, 0.0, k * (1 - 1e-15))
        i, j = f[:, 0].astype(np.int64), f[:, 1].astype(np.int64)
        upper = (f[:, 1] - j) > (f[:, 0] - i)
        t = j * k + i + upper * k * k
        ci = self.cut_index[cells]
        whole = ci < 0
        out = np.where(whole & (self.whole_material[cells] == material), self._whole_piece[cells], -1)
        cut = ~whole
        if cut.any():
            out[cut] = self.entry[ci[cut] * 2 * k * k + t[cut], material[cut]]
        return out

    @cached_property
    def _whole_piece(self) -> np.ndarray:
        """(n_cells,) each whole cell's piece (whole cells come first, in cell order); -1 for a cut one."""
        out = np.full(len(self.whole_material), -1)
        w = np.nonzero(self.cut_index < 0)[0]
        out[w] = np.arange(len(w))
        return out

    def piece_of(self, cells: np.ndarray, material: np.ndarray) -> np.ndarray:
        """A piece of each (cell, material) (the first, where a cell holds two apart); -1 where that cell
        holds none of it."""
        key = self.piece_cell * self.n_materials + self.piece_material
        order = np.argsort(key)
        want = np.asarray(cells) * self.n_materials + np.asarray(material)
        i = np.clip(np.searchsorted(key[order], want), 0, len(key) - 1)
        return np.where(key[order][i] == want, order[i], -1)


def _clip(P, V, n, f):
    """Clip convex polygons by ``value f >= 0``, vectorised (Sutherland-Hodgman).

    ``P`` (m, K, 2) vertices, ``V`` (m, K, L) values of L linear functions at them, ``n`` (m,) vertex
    counts; ``f`` (m,) the function index to clip by. Returns the same three, with K + 1 slots.
    """
    m, K, _ = P.shape
    L = V.shape[2]
    rows = np.arange(m)
    outP = np.zeros((m, K + 1, 2))
    outV = np.zeros((m, K + 1, L))
    cnt = np.zeros(m, dtype=np.int64)
    for i in range(K):
        live = i < n
        j = np.where(i + 1 < n, i + 1, 0)
        gi = V[rows, i, f]
        gj = V[rows, j, f]
        ins_i, ins_j = gi >= 0, gj >= 0
        keep = live & ins_i  # the vertex itself
        outP[rows[keep], cnt[keep]] = P[keep, i]
        outV[rows[keep], cnt[keep]] = V[keep, i]
        cnt += keep
        cross = live & (ins_i != ins_j)  # the edge crosses the line: its crossing
        t = np.where(cross, gi / np.where(cross, gi - gj, 1.0), 0.0)
        r = rows[cross]
        outP[r, cnt[cross]] = P[cross, i] + t[cross, None] * (P[r, j[cross]] - P[cross, i])
        outV[r, cnt[cross]] = V[cross, i] + t[cross, None] * (V[r, j[cross]] - V[cross, i])
        cnt += cross
    return outP, outV, cnt


def _sub_triangles(k: int):
    """Reference vertices (k+1)^2 of the sub-grid and its 2 k^2 triangles (indices, counter-clockwise)."""
    s = np.linspace(-1.0, 1.0, k + 1)
    X, Y = np.meshgrid(s, s)
    verts = np.column_stack([X.ravel(), Y.ravel()])
    i, j = np.meshgrid(np.arange(k), np.arange(k))
    v0 = (j * (k + 1) + i).ravel()
    v1, v2, v3 = v0 + 1, v0 + k + 2, v0 + k + 1
    tris = np.concatenate([np.column_stack([v0, v1, v2]), np.column_stack([v0, v2, v3])])
    return verts, tris


#: The relative shift that breaks a tie between two materials' scores at a sub-grid vertex.
TIE_BREAK = 1e-12


def cut_geometry(mesh, scores, *, k: int = 4, order: int | None = None, segment_points: int | None = None,
                 min_fraction: float = 0.0) -> CutGeometry:
    """The pieces of ``mesh``'s cells and their interfaces (module docstring).

    Parameters
    ----------
    scores : callable
        ``(n, 2) points -> (n, M)``: each material's score; a point takes the largest.
    k : int
        Sub-squares per axis of a cell.
    order : {2, 4}, optional
        Degree of the triangle rule on each sub-polygon: by default 2 on a Q1 mesh, 4 on a Q2 one (exact
        for the gradients of the shape functions, so that a piece's integrals of them equal those along
        its boundary and a field of the discrete space is reproduced).
    segment_points : int, optional
        Gauss points per interface segment: by default the mesh's degree plus 2 (exact for the shape
        functions times the gradients along a straight segment).
    min_fraction : float
        A piece no larger than this fraction of its cell is left out (by default only empty ones).
    """
    order = (2 if mesh.degree == 1 else 4) if order is None else int(order)
    segment_points = mesh.degree + 2 if segment_points is None else int(segment_points)
    if order not in TRIANGLE_RULES:
        raise ValueError(f"triangle rule degree must be one of {sorted(TRIANGLE_RULES)}, got {order!r}")
    if segment_points not in SEGMENT_RULES:
        raise ValueError(f"segment points must be one of {sorted(SEGMENT_RULES)}, got {segment_points!r}")
    if int(k) != k or k < 1:
        raise ValueError(f"sub-squares per axis k must be a positive integer, got {k!r}")
    k = int(k)
    verts, tris = _sub_triangles(k)
    coords = mesh.cell_coords
    n_cells = mesh.n_cells
    x = mesh.element.values(verts)[None] @ coords  # (cells, V, 2)
    S = np.asarray(scores(x.reshape(-1, 2)), dtype=float)
    M = S.shape[1]
    S = S.reshape(n_cells, len(verts), M)
    # ties go to the higher material, by a shift far below any geometric scale: an interface through a
    # sub-grid vertex (a mesh line, say) then leaves a sliver piece, held by the ghost penalties, instead
    # of a material change along a cell edge that no cut cell would couple
    S = S + (TIE_BREAK * max(float(np.ptp(S)), 1e-300)) * np.arange(M)
    win = S.argmax(axis=2)
    cut = (win != win[:, :1]).any(axis=1)
    whole_material = np.where(cut, -1, win[:, 0])
    cut_cells = np.nonzero(cut)[0]

    # triangles of the cut cells, with their vertices' scores
    tc = np.repeat(cut_cells, len(tris))
    tv = np.tile(tris, (len(cut_cells), 1))  # (nt, 3)
    TP = verts[tv]  # (nt, 3, 2)
    TS = S[tc[:, None], tv]  # (nt, 3, M)
    TW = win[tc[:, None], tv]  # (nt, 3)
    present = np.zeros((len(tc), M), dtype=bool)
    for c in range(3):
        present[np.arange(len(tc)), TW[:, c]] = True
    n_present = present.sum(axis=1)

    bary, bw = TRIANGLE_RULES[order]
    vol_tri, vol_mat, vol_xi, vol_w = [], [], [], []

    def add_triangles(tri, mat, A, B, C):
        area = 0.5 * np.abs((B[:, 0] - A[:, 0]) * (C[:, 1] - A[:, 1]) - (B[:, 1] - A[:, 1]) * (C[:, 0] - A[:, 0]))
        ok = area > 0
        tri, mat, A, B, C, area = tri[ok], mat[ok], A[ok], B[ok], C[ok], area[ok]
        pts = (bary[None, :, 0, None] * A[:, None] + bary[None, :, 1, None] * B[:, None]
               + bary[None, :, 2, None] * C[:, None])
        vol_tri.append(np.repeat(tri, len(bw)))  # each point's sub-triangle (of the cut cells' list)
        vol_mat.append(np.repeat(mat, len(bw)))
        vol_xi.append(pts.reshape(-1, 2))
        vol_w.append((area[:, None] * bw[None]).reshape(-1))

    one = n_present == 1
    gt = np.arange(len(tc))
    add_triangles(gt[one], TW[one, 0], TP[one, 0], TP[one, 1], TP[one, 2])

    mixed = np.nonzero(~one)[0]
    seg_tri, seg_a, seg_b, seg_xi, seg_dxi, seg_grad = [], [], [], [], [], []
    if len(mixed):
        # (triangle, material) pairs for every material present at a mixed triangle's vertices
        tri_idx, mat_idx = np.nonzero(present[mixed])
        tri_idx = mixed[tri_idx]
        # the others present (at most two: a triangle has three vertices)
        pres = present[tri_idx].copy()
        pres[np.arange(len(tri_idx)), mat_idx] = False
        others = np.full((len(tri_idx), 2), -1)
        for r in range(2):
            has = pres.any(axis=1)
            first = pres.argmax(axis=1)
            others[has, r] = first[has]
            pres[np.arange(len(tri_idx))[has], first[has]] = False
        # polygon values: s_m - s_j for the (up to) two others
        P = TP[tri_idx].copy()
        own = TS[tri_idx, :, mat_idx]  # (n, 3)
        V = np.zeros((len(tri_idx), 3, 2))
        for r in range(2):
            j = np.where(others[:, r] >= 0, others[:, r], mat_idx)
            V[:, :, r] = own - TS[tri_idx[:, None], np.arange(3)[None], j[:, None]]
        n = np.full(len(tri_idx), 3)
        for r in range(2):
            P, V, n = _clip(P, V, n, np.full(len(tri_idx), r))
        for f in range(1, P.shape[1] - 1):  # fan triangles (0, f, f + 1)
            live = f + 1 < n
            add_triangles(tri_idx[live], mat_idx[live], P[live, 0], P[live, f], P[live, f + 1])

        # interface segments: each pair (a < b) present at a triangle, s_a = s_b clipped by the third
        sp, swt = SEGMENT_RULES[segment_points]
        for r0 in range(M):
            for r1 in range(r0 + 1, M):
                sel = mixed[present[mixed, r0] & present[mixed, r1]]
                if len(sel) == 0:
                    continue
                g = TS[sel, :, r0] - TS[sel, :, r1]  # (n, 3): > 0 on a's side
                third = present[sel].copy()
                third[:, [r0, r1]] = False
                ends = np.full((len(sel), 2, 2), np.nan)
                cnt = np.zeros(len(sel), dtype=np.int64)
                for e0, e1 in ((0, 1), (1, 2), (2, 0)):
                    ga, gb = g[:, e0], g[:, e1]
                    cross = (ga >= 0) != (gb >= 0)
                    t = np.where(cross, ga / np.where(cross, ga - gb, 1.0), 0.0)
                    pt = TP[sel, e0] + t[:, None] * (TP[sel, e1] - TP[sel, e0])
                    slot = np.minimum(cnt, 1)
                    w = cross & (cnt < 2)
                    ends[np.nonzero(w)[0], slot[w]] = pt[w]
                    cnt += w
                good = cnt == 2
                sel, ends, third, g = sel[good], ends[good], third[good], g[good]
                lo, hi = np.zeros(len(sel)), np.ones(len(sel))
                # the third material's share of the segment goes: s_a - s_c >= 0 along it (linear in t)
                if third.any():
                    lam0 = _barycentric(TP[sel], ends[:, 0])
                    lam1 = _barycentric(TP[sel], ends[:, 1])
                    for c in range(M):
                        has = third[:, c]
                        if not has.any():
                            continue
                        h = TS[sel, :, r0] - TS[sel, :, c]
                        h0 = (lam0 * h).sum(axis=1)
                        h1 = (lam1 * h).sum(axis=1)
                        # h(t) = h0 + t (h1 - h0) >= 0
                        d = h1 - h0
                        with np.errstate(divide="ignore", invalid="ignore"):
                            tz = np.where(d != 0, -h0 / d, np.inf)
                        up = has & (d > 0)
                        down = has & (d < 0)
                        flat = has & (d == 0) & (h0 < 0)
                        lo = np.where(up, np.maximum(lo, tz), lo)
                        hi = np.where(down, np.minimum(hi, tz), hi)
                        hi = np.where(flat, -1.0, hi)
                keep = hi > lo
                sel, ends, g, lo, hi = sel[keep], ends[keep], g[keep], lo[keep], hi[keep]
                A = ends[:, 0] + lo[:, None] * (ends[:, 1] - ends[:, 0])
                B = ends[:, 0] + hi[:, None] * (ends[:, 1] - ends[:, 0])
                pts = A[:, None] + sp[None, :, None] * (B - A)[:, None]
                seg_tri.append(np.repeat(sel, len(sp)))  # each point's sub-triangle
                seg_a.append(np.full(len(sel) * len(sp), r0))
                seg_b.append(np.full(len(sel) * len(sp), r1))
                seg_xi.append(pts.reshape(-1, 2))
                seg_dxi.append(((B - A)[:, None] * swt[None, :, None]).reshape(-1, 2))
                # the reference gradient of s_a - s_b (towards a) orients the normal
                seg_grad.append(np.repeat(_linear_gradient(TP[sel], g), len(sp), axis=0))

    def cat(parts, shape, dtype=float):
        return np.concatenate(parts) if parts else np.zeros(shape, dtype=dtype)

    vol_tri, vol_mat = cat(vol_tri, 0, np.int64), cat(vol_mat, 0, np.int64)
    vol_xi, vol_w = cat(vol_xi, (0, 2)), cat(vol_w, 0)
    seg_tri, seg_a, seg_b = cat(seg_tri, 0, np.int64), cat(seg_a, 0, np.int64), cat(seg_b, 0, np.int64)
    seg_xi, seg_dxi, seg_grad = cat(seg_xi, (0, 2)), cat(seg_dxi, (0, 2)), cat(seg_grad, (0, 2))

    # (sub-triangle, material) entries with area; tiny ones (below min_fraction of the cell) left out
    area_tm = np.zeros((len(tc), M))
    np.add.at(area_tm, (vol_tri, vol_mat), vol_w)
    has = area_tm > 4.0 * min_fraction  # (the reference cell's area is 4)
    pieces = _pieces(mesh, k, verts, tris, S, win, cut, whole_material, cut_cells, has)
    keep_pt = has[vol_tri, vol_mat]
    vol_piece = pieces.entry[vol_tri[keep_pt], vol_mat[keep_pt]]
    pa = pieces.entry[seg_tri, seg_a]
    pb = pieces.entry[seg_tri, seg_b]
    ok = (pa >= 0) & (pb >= 0)
    return CutGeometry(M, pieces.cell, pieces.material, cut, whole_material, vol_piece, vol_xi[keep_pt],
                       vol_w[keep_pt], tc[seg_tri[ok]], pa[ok], pb[ok], seg_xi[ok], seg_dxi[ok], seg_grad[ok], k,
                       pieces.cut_index, pieces.entry, pieces.links, pieces.copies, pieces.n_copies)


@dataclass(eq=False)
class _Pieces:
    cell: np.ndarray
    material: np.ndarray
    cut_index: np.ndarray
    entry: np.ndarray
    links: np.ndarray
    copies: np.ndarray
    n_copies: int


def _sub_edges(k: int):
    """The sub-grid's edges: the pairs of triangles sharing each inner edge with its two vertices, and along
    each side of the cell (``SIDES`` order) the triangle beside each of its ``k`` sub-edges and the
    sub-edge's two vertices, in order along the side."""
    verts, tris = _sub_triangles(k)
    owner = {}
    inner = []
    for t, tri in enumerate(tris):
        for a, b in ((0, 1), (1, 2), (2, 0)):
            key = (min(tri[a], tri[b]), max(tri[a], tri[b]))
            if key in owner:
                inner.append((owner.pop(key), t, key[0], key[1]))
            else:
                owner[key] = t
    inner = np.array(inner, dtype=np.int64).reshape(-1, 4)
    sides = {}
    for name, (axis, at) in SIDE_AXES.items():
        on = np.abs(verts[:, axis] - at) < 1e-12
        rows = []
        for key, t in owner.items():
            if on[key[0]] and on[key[1]]:
                a, b = key if verts[key[0], 1 - axis] < verts[key[1], 1 - axis] else (key[1], key[0])
                rows.append((verts[a, 1 - axis], t, a, b))
        rows.sort()
        sides[name] = np.array([r[1:] for r in rows], dtype=np.int64)
    return inner, sides


#: Each side of the reference cell: the coordinate fixed on it and its value.
SIDE_AXES = {"left": (0, -1.0), "right": (0, 1.0), "bottom": (1, -1.0), "top": (1, 1.0)}


def material_interval(s0, s1, m: int):
    """``(lo, hi)`` (n,): the part ``[lo, hi]`` of each segment ``[0, 1]`` that material ``m`` holds, the
    scores ``s0``, ``s1`` (n, M) at its ends taken linear along it (empty where ``hi <= lo``)."""
    n, M = s0.shape
    lo, hi = np.zeros(n), np.ones(n)
    for j in range(M):
        if j == m:
            continue
        g0, g1 = s0[:, m] - s0[:, j], s1[:, m] - s1[:, j]  # g(r) = g0 + r (g1 - g0) >= 0
        d = g1 - g0
        with np.errstate(divide="ignore", invalid="ignore"):
            z = np.where(d != 0, -g0 / d, 0.0)
        lo = np.where(d > 0, np.maximum(lo, z), lo)
        hi = np.where(d < 0, np.minimum(hi, z), hi)
        hi = np.where((d == 0) & (g0 < 0), -1.0, hi)
    return lo, hi


def _edge_presence(s0, s1) -> np.ndarray:
    """(n, M) whether each material holds a part of positive length of each segment (:func:`material_interval`)."""
    out = np.zeros(s0.shape, dtype=bool)
    for m in range(s0.shape[1]):
        lo, hi = material_interval(s0, s1, m)
        out[:, m] = hi - lo > 1e-12
    return out


def _pieces(mesh, k, verts, tris, S, win, cut, whole_material, cut_cells, has) -> _Pieces:
    """The pieces (connected parts of one material within a cell), how they link across cell edges, and
    the unknowns' copies of each node: one per connected part of a material about the node (the support of
    its shape functions), so that a zone thinner than a cell, one material on both sides, can slip."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    n_cells = mesh.n_cells
    M = S.shape[2]
    n_tri = len(tris)
    inner, sides = _sub_edges(k)
    n_cut = len(cut_cells)
    cut_index = np.full(n_cells, -1)
    cut_index[cut_cells] = np.arange(n_cut)
    # entries (cut sub-triangle, material) joined across the sub-grid's inner edges where the material holds
    # part of the edge: the components are the cut cells' pieces
    n_entries = n_cut * n_tri * M
    eid = np.arange(n_entries).reshape(n_cut * n_tri, M)
    rows, cols = [], []
    if n_cut and len(inner):
        c = np.repeat(np.arange(n_cut), len(inner))
        t1 = c * n_tri + np.tile(inner[:, 0], n_cut)
        t2 = c * n_tri + np.tile(inner[:, 1], n_cut)
        s0 = S[cut_cells[c], np.tile(inner[:, 2], n_cut)]
        s1 = S[cut_cells[c], np.tile(inner[:, 3], n_cut)]
        pres = _edge_presence(s0, s1)
        for m in range(M):
            j = pres[:, m] & has[t1, m] & has[t2, m]
            rows.append(eid[t1[j], m])
            cols.append(eid[t2[j], m])
    r = np.concatenate(rows) if rows else np.zeros(0, dtype=np.int64)
    cc = np.concatenate(cols) if cols else np.zeros(0, dtype=np.int64)
    graph = coo_matrix((np.ones(len(r)), (r, cc)), shape=(n_entries, n_entries))
    _, label = connected_components(graph, directed=False)
    live = has.reshape(-1)
    comp, entry_piece = np.unique(label[live], return_inverse=True)
    whole = np.nonzero(~cut)[0]
    entry = np.full(n_cut * n_tri * M, -1)
    entry[live] = len(whole) + entry_piece
    entry = entry.reshape(n_cut * n_tri, M)
    n_cut_pieces = len(comp)
    piece_cell = np.empty(len(whole) + n_cut_pieces, dtype=np.int64)
    piece_material = np.empty_like(piece_cell)
    piece_cell[: len(whole)] = whole
    piece_material[: len(whole)] = whole_material[whole]
    tri_of = np.repeat(np.arange(n_cut * n_tri), M).reshape(-1, M)[has]
    mat_of = np.tile(np.arange(M), n_cut * n_tri).reshape(-1, M)[has]
    piece_cell[entry[has]] = cut_cells[tri_of // n_tri]
    piece_material[entry[has]] = mat_of
    whole_piece = np.full(n_cells, -1)
    whole_piece[whole] = np.arange(len(whole))

    # links between pieces of one material across each cell edge, sub-edge by sub-edge
    nx, ny = mesh.shape
    cid = np.arange(nx * ny).reshape(ny, nx)
    pairs = [(np.column_stack([cid[:, :-1].ravel(), cid[:, 1:].ravel()]), "right", "left")]
    if mesh.periodic_x:
        pairs.append((np.column_stack([cid[:, -1], cid[:, 0]]), "right", "left"))
    pairs.append((np.column_stack([cid[:-1].ravel(), cid[1:].ravel()]), "top", "bottom"))
    links = []
    for pr, side1, side2 in pairs:
        kind = 0 if side1 == "right" else 1
        c1, c2 = pr[:, 0], pr[:, 1]
        both_whole = ~cut[c1] & ~cut[c2]
        same = both_whole & (whole_material[c1] == whole_material[c2])
        links.append(np.column_stack([whole_piece[c1[same]], whole_piece[c2[same]], c1[same], c2[same],
                                      np.full(same.sum(), kind)]))
        sel = ~both_whole
        c1, c2 = c1[sel], c2[sel]
        e1, e2 = sides[side1], sides[side2]  # (k, 3): triangle, vertex a, vertex b (in order along the side)
        for i in range(k):
            # the sub-edge's scores from a cut cell's side (the same points seen from either cell)
            sc1 = np.where(cut[c1], c1, c2)
            va = np.where(cut[c1], e1[i, 1], e2[i, 1])
            vb = np.where(cut[c1], e1[i, 2], e2[i, 2])
            pres = _edge_presence(S[sc1, va], S[sc1, vb])
            for m in range(M):
                p1 = np.where(cut[c1], entry[np.maximum(cut_index[c1], 0) * n_tri + e1[i, 0], m],
                              np.where(whole_material[c1] == m, whole_piece[c1], -1))
                p2 = np.where(cut[c2], entry[np.maximum(cut_index[c2], 0) * n_tri + e2[i, 0], m],
                              np.where(whole_material[c2] == m, whole_piece[c2], -1))
                j = pres[:, m] & (p1 >= 0) & (p2 >= 0)
                links.append(np.column_stack([p1[j], p2[j], c1[j], c2[j], np.full(j.sum(), kind)]))
    links = np.unique(np.concatenate(links), axis=0) if links else np.zeros((0, 5), dtype=np.int64)

    # the copies: (piece, local node) pairs joined at each node of the edge a link crosses
    el = mesh.element
    nb = el.n_basis
    n_pieces = len(piece_cell)
    on = {name: np.nonzero(np.abs(el.nodes[:, axis] - at) < 1e-12)[0] for name, (axis, at) in SIDE_AXES.items()}
    for name, (axis, _) in SIDE_AXES.items():  # in order along the side
        on[name] = on[name][np.argsort(el.nodes[on[name], 1 - axis])]
    rows, cols = [], []
    for kind, (side1, side2) in enumerate((("right", "left"), ("top", "bottom"))):
        lk = links[links[:, 4] == kind]
        for a, b in zip(on[side1], on[side2]):
            rows.append(lk[:, 0] * nb + a)
            cols.append(lk[:, 1] * nb + b)
    r = np.concatenate(rows)
    cc = np.concatenate(cols)
    graph = coo_matrix((np.ones(len(r)), (r, cc)), shape=(n_pieces * nb, n_pieces * nb))
    _, label = connected_components(graph, directed=False)
    # periodic twins share a degree-of-freedom node but are joined only through links: one more pass keys
    # each component by its node too, so two parts of the box never share a copy by accident
    dof = mesh.cell_dof_nodes[piece_cell].reshape(-1)
    _, copies = np.unique(np.column_stack([label, dof]), axis=0, return_inverse=True)
    copies = copies.reshape(n_pieces, nb)
    return _Pieces(piece_cell, piece_material, cut_index, entry, links[:, [0, 1, 4]].copy(), copies,
                   int(copies.max()) + 1)


def _barycentric(T, p):
    """Barycentric coordinates (n, 3) of points ``p`` (n, 2) in triangles ``T`` (n, 3, 2)."""
    a, b, c = T[:, 0], T[:, 1], T[:, 2]
    v0, v1, v2 = b - a, c - a, p - a
    det = v0[:, 0] * v1[:, 1] - v0[:, 1] * v1[:, 0]
    l1 = (v2[:, 0] * v1[:, 1] - v2[:, 1] * v1[:, 0]) / det
    l2 = (v0[:, 0] * v2[:, 1] - v0[:, 1] * v2[:, 0]) / det
    return np.column_stack([1 - l1 - l2, l1, l2])


def _linear_gradient(T, g):
    """Reference gradient (n, 2) of the linear function with values ``g`` (n, 3) at triangles ``T``."""
    a, b, c = T[:, 0], T[:, 1], T[:, 2]
    v0, v1 = b - a, c - a
    det = v0[:, 0] * v1[:, 1] - v0[:, 1] * v1[:, 0]
    d1, d2 = g[:, 1] - g[:, 0], g[:, 2] - g[:, 0]
    gx = (d1 * v1[:, 1] - d2 * v0[:, 1]) / det
    gy = (-d1 * v1[:, 0] + d2 * v0[:, 0]) / det
    return np.column_stack([gx, gy])
