"""Mesh distortions: the paper's sine perturbation around y = 0 (section 4.1.2)."""

from __future__ import annotations

import numpy as np

from .structured import Mesh

__all__ = ["sine_distortion"]


def sine_distortion(mesh: Mesh, beta: float, *, k: int = 4, band: float = 2.0, y0: float = 0.0) -> Mesh:
    """Move nodes near ``y = y0`` by ``beta * dy * sin(2 pi k x)``.

    Every mesh vertex whose undistorted height satisfies ``|y - y0| < band * dy``
    moves (``dy`` is the undistorted cell height). On a Q2 mesh all nine nodes
    of a cell move, so cells become curved: mid-side and centre nodes sample
    the sine at their own ``x`` and take the mean of the weights (1 moved, 0
    not) of the vertex rows above and below. Inside the band this is the
    paper's rule node by node; on the band's edge rows, where the literal rule
    would leave a mid node unmoved between a moved and an unmoved vertex and
    fold the cell for ``beta > 1/3``, the node moves by half, and every cell
    stays valid for ``|beta| < 1``.

    Parameters
    ----------
    mesh : Mesh
        The mesh to perturb; it is not modified.
    beta : float
        Amplitude in cell heights. The paper's ensemble is 0.1, 0.3, 0.6, 0.8.
    k : int
        Wave number; with an integer ``k`` on a box of width 2 the
        perturbation is periodic.
    band : float
        Half-width of the moved band, in cell heights.
    """
    beta = float(beta)
    if not np.isfinite(beta):
        raise ValueError(f"beta must be finite, got {beta!r}")
    dy = mesh.cell_size[1]
    if abs(beta) >= 1.0:
        raise ValueError(f"beta must lie in (-1, 1) so that no cell folds over, got {beta!r}")
    nodes = mesh.nodes.copy()
    mx, my = mesh.lattice_shape
    p = mesh.degree
    rows_y = nodes[::mx, 1][:my]
    weight_rows = (np.abs(rows_y - y0) < band * dy * (1 - 1e-12)).astype(float)
    if p == 2:
        weight_rows[1::2] = 0.5 * (weight_rows[0:-1:2] + weight_rows[2::2])
    w = np.repeat(weight_rows, mx)
    nodes[:, 1] += w * beta * dy * np.sin(2 * np.pi * k * nodes[:, 0])
    return mesh.with_nodes(nodes)
