"""Locating points in the cells of a (possibly distorted) mesh: vectorised inverse map."""

from __future__ import annotations

import numpy as np

from .structured import Mesh

__all__ = ["locate_points", "locate_inside", "inverse_map"]


def _newton(coords, element, x, xi, iterations, tol):
    """Newton on the isoparametric map; points leave the iteration as they converge."""
    scale = np.ptp(coords, axis=1).max(axis=1) + 1e-300
    # relative to the cell size, plus the rounding of coordinates far from the origin
    tol_abs = tol * scale + 8 * np.finfo(float).eps * np.abs(x).max(axis=1)
    converged = np.zeros(len(x), dtype=bool)
    xi = np.array(xi, dtype=float)
    active = np.arange(len(x))
    clipped = np.zeros(len(x), dtype=np.int64)  # consecutive iterations held at the clip: a point outside the cell
    for _ in range(iterations):
        c, xa, za = coords[active], x[active], xi[active]
        N = element.values(za)
        r = np.einsum("na,nai->ni", N, c) - xa
        done = np.linalg.norm(r, axis=1) <= tol_abs[active]
        converged[active[done]] = True
        keep = ~done & (clipped[active] < 3)
        if not keep.any():
            break
        active, c, r, za = active[keep], c[keep], r[keep], za[keep]
        dN = element.gradients(za)
        J = np.einsum("nai,naj->nij", c, dN)
        det = J[:, 0, 0] * J[:, 1, 1] - J[:, 0, 1] * J[:, 1, 0]
        det = np.where(np.abs(det) < 1e-300, 1e-300, det)
        d0 = (J[:, 1, 1] * r[:, 0] - J[:, 0, 1] * r[:, 1]) / det
        d1 = (-J[:, 1, 0] * r[:, 0] + J[:, 0, 0] * r[:, 1]) / det
        # stay near the cell, so that far-away candidates do not run off
        step = za - np.column_stack([d0, d1])
        out = np.any(np.abs(step) > 1.5, axis=1)
        clipped[active] = np.where(out, clipped[active] + 1, 0)
        xi[active] = np.clip(step, -1.5, 1.5)
    return xi, converged


_STARTS = np.array([[0.0, 0.0], [-0.6, -0.6], [0.6, -0.6], [0.6, 0.6], [-0.6, 0.6]])


def inverse_map(coords: np.ndarray, element, x: np.ndarray, *, iterations: int = 30, tol: float = 1e-13,
                inside_tol: float = 1e-10, start: np.ndarray | None = None, restarts: bool = True):
    """Reference coordinates of points ``x`` in the cells with node coordinates ``coords``.

    Newton's method on the isoparametric map, vectorised over points. A
    curved (Q2) map can have roots outside the cell besides the one inside,
    so Newton restarts from further points until it finds a root in the
    reference square; inside a valid cell that root is unique.

    Parameters
    ----------
    coords : (n, n_basis, 2) ndarray
    x : (n, 2) ndarray
    start : (n, 2) ndarray, optional
        First guesses (the cell centre by default), such as the points' reference coordinates in the cell
        before it moved.
    restarts : bool
        Restart from further points where the first start finds no root in the square (Q2); off where most
        such points simply lie outside the cell.

    Returns
    -------
    xi : (n, 2) ndarray
    converged : (n,) bool ndarray
        Newton converged (the root may lie outside the reference square).
    """
    x = np.asarray(x, dtype=float)
    xi, conv = _newton(coords, element, x, np.zeros_like(x) if start is None else start, iterations, tol)
    if element.degree == 1 or not restarts:
        return xi, conv
    for start in _STARTS[1:]:
        again = ~(conv & np.all(np.abs(xi) <= 1 + inside_tol, axis=1))
        if not again.any():
            break
        idx = np.nonzero(again)[0]
        xi2, conv2 = _newton(coords[idx], element, x[idx], np.broadcast_to(start, (len(idx), 2)).copy(),
                             iterations, tol)
        better = conv2 & np.all(np.abs(xi2) <= 1 + inside_tol, axis=1)
        xi[idx[better]] = xi2[better]
        conv[idx[better]] = True
    return xi, conv


def locate_points(mesh: Mesh, xy, *, tol: float = 1e-10, n_candidates: int | None = None):
    """Find the cell holding each point and its reference coordinates there.

    Candidate cells are the nearest cell centres (a KD-tree query); each is
    tried with the inverse map, vectorised over all points at once.

    Parameters
    ----------
    mesh : Mesh
    xy : (n_points, 2) array_like
    tol : float
        Slack on the reference square ``[-1 - tol, 1 + tol]^2``.

    Returns
    -------
    cell : (n_points,) ndarray of int
    xi : (n_points, 2) ndarray

    Raises
    ------
    ValueError
        If a point lies in no cell (outside the domain).
    """
    xy = np.atleast_2d(np.asarray(xy, dtype=float))
    if xy.ndim != 2 or xy.shape[1] != 2:
        raise ValueError(f"points must have shape (n, 2), got {xy.shape}")
    if not np.all(np.isfinite(xy)):
        raise ValueError("points must be finite")
    n = len(xy)
    cell = np.full(n, -1, dtype=np.int64)
    xi_out = np.zeros((n, 2))
    if n == 0:
        return cell, xi_out
    if mesh.tensor_lines is not None:
        return _locate_on_lines(mesh, xy, tol)
    from scipy.spatial import cKDTree  # here, not at import: most commands never locate points

    tree = cKDTree(mesh.cell_centres)
    todo = np.arange(n)
    element = mesh.element
    # nearest cell centres first; anisotropic cells (a long thin cell's centre can
    # be farther than many of its neighbours') need more candidates, so widen. On a
    # curved (Q2) mesh the first candidates are tried once without Newton's restarts
    # (most misses are points outside the candidate) and again with them
    first = n_candidates or 9
    tiers = ((first, True), (64, True), (512, True))
    if element.degree > 1:
        tiers = ((first, False),) + tiers
    tried = {False: 0, True: 0}
    for k, restarts in tiers:
        k = min(k, mesh.n_cells)
        if len(todo) == 0:
            break
        if k <= tried[restarts]:
            continue
        _, cand = tree.query(xy[todo], k=k)
        cand = cand.reshape(len(todo), k)
        for r in range(tried[restarts], k):
            if len(todo) == 0:
                break
            c = cand[:, r]
            xi, conv = inverse_map(mesh.cell_coords[c], element, xy[todo], restarts=restarts)
            inside = conv & np.all(np.abs(xi) <= 1 + tol, axis=1)
            cell[todo[inside]] = c[inside]
            xi_out[todo[inside]] = np.clip(xi[inside], -1.0, 1.0)
            todo, cand = todo[~inside], cand[~inside]
        tried[restarts] = k
    if len(todo):
        p = xy[todo[0]]
        raise ValueError(
            f"{len(todo)} point(s) lie outside the mesh, first at ({p[0]:.6g}, {p[1]:.6g}); "
            f"expected points inside the domain {mesh.bounds}"
        )
    return cell, xi_out


def locate_inside(mesh: Mesh, xy: np.ndarray):
    """:func:`locate_points` for points known to lie in the mesh's box (clamped there), without the check.

    On a tensor grid this is the fast path of particle advection; elsewhere it is ``locate_points``.
    """
    if mesh.tensor_lines is None:
        return locate_points(mesh, xy)
    return _locate_on_lines(mesh, np.asarray(xy, dtype=float), 0.0, check=False)


def _locate_on_lines(mesh: Mesh, xy: np.ndarray, tol: float, *, check: bool = True):
    """Point location on a tensor grid of rectangles: a division per axis if uniform, else a binary search."""
    xl, yl = mesh.tensor_lines
    nx, ny = mesh.shape
    outside = None
    if check:
        scale = max(xl[-1] - xl[0], yl[-1] - yl[0])
        slack = tol * scale + 8 * np.finfo(float).eps * max(1.0, np.abs(xy).max())
        outside = ((xy[:, 0] < xl[0] - slack) | (xy[:, 0] > xl[-1] + slack) | (xy[:, 1] < yl[0] - slack)
                   | (xy[:, 1] > yl[-1] + slack))
    if outside is not None and outside.any():
        p = xy[np.argmax(outside)]
        raise ValueError(
            f"{int(outside.sum())} point(s) lie outside the mesh, first at ({p[0]:.6g}, {p[1]:.6g}); "
            f"expected points inside the domain {mesh.bounds}"
        )
    dx, dy = np.diff(xl), np.diff(yl)
    if np.ptp(dx) <= 1e-12 * dx[0] and np.ptp(dy) <= 1e-12 * dy[0]:  # uniform: a division, no search
        # a point within rounding of a grid line may land in either neighbour, with xi = -1 or 1 there
        u = (xy[:, 0] - xl[0]) / dx[0]
        w = (xy[:, 1] - yl[0]) / dy[0]
        i = np.clip(u.astype(np.int64), 0, nx - 1)
        j = np.clip(w.astype(np.int64), 0, ny - 1)
        xi = np.empty_like(xy)
        xi[:, 0] = 2.0 * (u - i) - 1.0
        xi[:, 1] = 2.0 * (w - j) - 1.0
        return (i + nx * j), np.clip(xi, -1.0, 1.0, out=xi)
    else:
        i = np.clip(np.searchsorted(xl, xy[:, 0], side="right") - 1, 0, nx - 1)
        j = np.clip(np.searchsorted(yl, xy[:, 1], side="right") - 1, 0, ny - 1)
    xi = np.empty_like(xy)
    xi[:, 0] = 2 * (xy[:, 0] - xl[i]) / (xl[i + 1] - xl[i]) - 1
    xi[:, 1] = 2 * (xy[:, 1] - yl[j]) / (yl[j + 1] - yl[j]) - 1
    return (i + nx * j).astype(np.int64), np.clip(xi, -1.0, 1.0)
