"""``Gauss-Hm<d>``, ``Gauss-Am<d>``, ``Gauss-Gm<d>``: inverse-distance means around each quadrature point.

In mixed cells, each quadrature point takes the inverse-distance-weighted
harmonic (paper eq. 21), arithmetic or geometric mean of every particle
within ``d`` element sizes, whichever cell the particle is in; elsewhere the
Direct value. The element size is ``sqrt(dx dy)`` of the undistorted mesh.
On a mesh periodic in x, distances wrap across the periodic boundary. A
particle closer than ``1e-12`` element sizes counts as at that distance, so
a particle on a quadrature point dominates without dividing by zero. A
quadrature point with no particle in reach keeps its Direct value.
"""

from __future__ import annotations

import numpy as np

from .direct import direct
from .registry import SchemeSpec, register_scheme

__all__ = ["gauss_mean", "particles_within"]


def particles_within(mesh, positions: np.ndarray, points: np.ndarray, radius: float, *, tree=None):
    """All (point, particle) pairs closer than ``radius``, wrapping periodic x.

    ``tree``: a KD-tree of ``positions`` (a swarm's ``position_tree``), built
    here where not given. On a mesh periodic in x, the points within
    ``radius`` of either side are searched again shifted by the box's width.

    Returns
    -------
    i : (n_pairs,) ndarray of int
        Index into ``points``.
    j : (n_pairs,) ndarray of int
        Index into ``positions``.
    dist : (n_pairs,) ndarray
    """
    from scipy.spatial import cKDTree  # imported by the Gauss schemes only

    if tree is None:
        tree = cKDTree(positions)
    pts, owner = points, np.arange(len(points))
    if mesh.periodic_x:
        xmin, xmax = mesh.bounds[:2]
        width = xmax - xmin
        lo = points[:, 0] < xmin + radius
        hi = points[:, 0] > xmax - radius
        pts = np.concatenate([points, points[lo] + [width, 0.0], points[hi] - [width, 0.0]])
        owner = np.concatenate([owner, owner[lo], owner[hi]])
    pairs = cKDTree(pts).sparse_distance_matrix(tree, radius, output_type="ndarray")
    return owner[pairs["i"]], pairs["j"].astype(np.int64), pairs["v"]


def gauss_mean(disc, problem, swarm, *, mean: str = "harmonic", distance: float = 2.0) -> np.ndarray:
    """``eta_qp`` by inverse-distance-weighted means in mixed cells.

    Parameters
    ----------
    mean : {"harmonic", "arithmetic", "geometric"}
    distance : float
        Sampling radius in element sizes (the paper's 0.5, 1, 2, 4).
    """
    if not (np.isfinite(distance) and distance > 0):
        raise ValueError(f"Gauss: the sampling distance must be a positive number of element sizes, got {distance!r}")
    if mean not in ("harmonic", "arithmetic", "geometric"):
        raise ValueError(f"Gauss: unknown mean {mean!r}; expected harmonic, arithmetic or geometric")
    eta = direct(disc, problem, swarm)
    cells = np.nonzero(swarm.mixed_cells())[0]
    if len(cells) == 0:
        return eta
    dx, dy = disc.mesh.cell_size
    h = np.sqrt(dx * dy)
    pts = disc.qp.x[cells].reshape(-1, 2)
    i, j, dist = particles_within(disc.mesh, swarm.positions, pts, distance * h, tree=swarm.position_tree)
    w = 1.0 / np.maximum(dist, 1e-12 * h)
    eta_p = swarm.viscosity[j]
    n = len(pts)
    sw = np.bincount(i, weights=w, minlength=n)
    with np.errstate(invalid="ignore", divide="ignore"):
        if mean == "harmonic":
            val = sw / np.bincount(i, weights=w / eta_p, minlength=n)
        elif mean == "arithmetic":
            val = np.bincount(i, weights=w * eta_p, minlength=n) / sw
        else:
            val = np.exp(np.bincount(i, weights=w * np.log(eta_p), minlength=n) / sw)
    sub = eta[cells].reshape(-1)
    reached = sw > 0
    sub[reached] = val[reached]
    eta[cells] = sub.reshape(len(cells), -1)
    return eta


register_scheme(SchemeSpec("Gauss-Hm<d>", gauss_mean, True,
                           "inverse-distance harmonic mean within d element sizes, mixed cells (eq. 21)"))
register_scheme(SchemeSpec("Gauss-Am<d>", gauss_mean, True,
                           "inverse-distance arithmetic mean within d element sizes, mixed cells"))
register_scheme(SchemeSpec("Gauss-Gm<d>", gauss_mean, True,
                           "inverse-distance geometric mean within d element sizes, mixed cells"))
