"""Superconvergent patch recovery (Zienkiewicz & Zhu 1992; paper eq. 11-16).

Around every interior mesh vertex, a least-squares polynomial (``[1, x, y]``
for Q1, ``[1, x, y, x^2, xy, y^2]`` for Q2) is fitted to the stress at the
superconvergent points of the cells sharing that vertex: the cell centre for
Q1, the 2 x 2 Gauss points for Q2. An interior vertex takes its own patch's
value; every other node (boundary vertices, Q2 mid-side and centre nodes)
takes the mean of the values of the patches that contain it. All patches are
fitted at once with batched normal equations.

The stress at a sampling point is ``2 eta edot`` with ``edot`` evaluated there
and ``eta`` taken from the nearest quadrature point of the solve's rule, so
that the viscosity is the one the solve used.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..fem.mapping import cell_values, gradient
from .base import register

if TYPE_CHECKING:
    from ..stokes.solve import StokesSolution

__all__ = ["spr", "spr_fit", "sampling_points"]


def sampling_points(degree: int) -> np.ndarray:
    """Superconvergent points on the reference square: (n_s, 2)."""
    if degree == 1:
        return np.zeros((1, 2))
    g = 1.0 / np.sqrt(3.0)
    return np.array([[-g, -g], [g, -g], [-g, g], [g, g]])


def _monomials(d: np.ndarray, degree: int) -> np.ndarray:
    x, y = d[..., 0], d[..., 1]
    terms = [np.ones_like(x), x, y]
    if degree == 2:
        terms += [x * x, x * y, y * y]
    return np.stack(terms, axis=-1)


def _patches(mesh):
    """Interior vertices (lattice coordinates) and their four cells."""
    nx, ny = mesh.shape
    if mesh.periodic_x:
        iv = np.arange(nx)
    else:
        iv = np.arange(1, nx)
    jv = np.arange(1, ny)
    if len(iv) == 0 or len(jv) == 0:
        raise ValueError(f"SPR needs at least 2 x 2 cells with interior vertices, got a {nx} x {ny} mesh")
    I, J = np.meshgrid(iv, jv, indexing="xy")
    I, J = I.ravel(), J.ravel()
    ci = np.stack([I - 1, I, I - 1, I], axis=1) % nx
    cj = np.stack([J - 1, J - 1, J, J], axis=1)
    return I, J, cj * nx + ci


def spr_fit(mesh, sample_xy: np.ndarray, sample_values: np.ndarray) -> np.ndarray:
    """Patch-recover nodal values from values at sampling points of every cell.

    Parameters
    ----------
    mesh : Mesh
        A structured mesh (the patches follow its lattice).
    sample_xy : (n_cells, n_s, 2) ndarray
        Physical positions of the sampling points.
    sample_values : (n_cells, n_s, k) ndarray

    Returns
    -------
    (n_dof_nodes, k) ndarray
    """
    p = mesh.degree
    mx, _ = mesh.lattice_shape
    I, J, pcells = _patches(mesh)
    vert = (p * J) * mx + p * I
    vxy = mesh.nodes[vert]  # (V, 2)
    width = mesh.bounds[1] - mesh.bounds[0]
    scale = np.array(mesh.cell_size)

    def rel(xy):
        d = xy - vxy.reshape((-1,) + (1,) * (xy.ndim - 2) + (2,))
        if mesh.periodic_x:
            d[..., 0] -= width * np.round(d[..., 0] / width)
        return d / scale

    V = len(vert)
    pts = sample_xy[pcells].reshape(V, -1, 2)
    vals = sample_values[pcells].reshape(V, pts.shape[1], -1)
    P = _monomials(rel(pts), p)  # (V, n, t)
    A = np.einsum("vnt,vns->vts", P, P)
    b = np.einsum("vnt,vnk->vtk", P, vals)
    coef = np.linalg.solve(A, b)  # (V, t, k)

    # every lattice node of the patch (2p + 1)^2 window
    off = np.arange(-p, p + 1)
    OI, OJ = np.meshgrid(off, off, indexing="xy")
    li = (p * I[:, None] + OI.ravel()[None, :])
    lj = (p * J[:, None] + OJ.ravel()[None, :])
    if mesh.periodic_x:
        li = li % (mx - 1)
    lattice = lj * mx + li  # (V, w)
    node_vals = np.einsum("vwt,vtk->vwk", _monomials(rel(mesh.nodes[lattice]), p), coef)

    n = mesh.n_dof_nodes
    dof = mesh.node_dof[lattice]
    k = sample_values.shape[-1]
    sums = np.stack([np.bincount(dof.ravel(), weights=node_vals[..., i].ravel(), minlength=n) for i in range(k)], -1)
    counts = np.bincount(dof.ravel(), minlength=n)
    out = sums / np.maximum(counts, 1)[:, None]
    centre = (off == 0).nonzero()[0][0]
    own = centre * len(off) + centre
    out[mesh.node_dof[vert]] = node_vals[:, own, :]
    if np.any(counts == 0):
        raise ValueError("some nodes belong to no SPR patch; the mesh is too coarse")
    return out


@register("spr")
def spr(sol: StokesSolution) -> np.ndarray:
    """SPR stress ``[tau_xx, tau_yy, tau_xy]`` per degree-of-freedom node."""
    disc = sol.disc
    mesh = disc.mesh
    ref = sampling_points(mesh.degree)
    cv = cell_values(mesh.cell_coords, mesh.element, ref)
    L = gradient(sol.cell_velocity(), cv.dN)
    exx, eyy, exy = L[..., 0, 0], L[..., 1, 1], 0.5 * (L[..., 0, 1] + L[..., 1, 0])
    qpts = disc.quadrature.points
    nearest = np.argmin(((ref[:, None, :] - qpts[None, :, :]) ** 2).sum(-1), axis=1)
    eta = sol.eta_qp[:, nearest]
    values = 2.0 * eta[..., None] * np.stack([exx, eyy, exy], axis=-1)
    return spr_fit(mesh, cv.x, values)
