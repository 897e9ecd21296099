"""``Node``: harmonic interpolation through the velocity nodes (paper eq. 18-19).

Reciprocal viscosities are averaged to the velocity nodes with the shape
functions, ``1/eta_a = int N_a (1/eta) / int N_a``, interpolated back to the
quadrature points with the same shape functions, and inverted.

Q2 shape functions take negative values, so the interpolated reciprocal can
overshoot the nodal values (and even turn negative across a jump of 1e3);
the nodal values are therefore clipped to the range of the particle values
and the interpolant to the range of the cell's nodal values, which keeps
every viscosity positive and within the materials' range, and changes
nothing for Q1.
"""

from __future__ import annotations

import logging

import numpy as np

from ..fem.nodal import nodal_average_values
from .direct import direct
from .registry import SchemeSpec, register_scheme

__all__ = ["node"]

log = logging.getLogger(__name__)


def _particle_integral(disc, swarm) -> np.ndarray:
    mesh = disc.mesh
    swarm.require_every_cell("Node")
    N = mesh.element.values(swarm.local)  # (n_p, a)
    area = disc.qp.dV.sum(axis=1)
    w = (area / swarm.counts)[swarm.cell]  # each particle's share of its cell
    nodes = mesh.cell_dof_nodes[swarm.cell]  # (n_p, a)
    wN = N * w[:, None]
    num = np.bincount(nodes.ravel(), weights=(wN / swarm.viscosity[:, None]).ravel(), minlength=mesh.n_dof_nodes)
    den = np.bincount(nodes.ravel(), weights=wN.ravel(), minlength=mesh.n_dof_nodes)
    if np.any(den <= 0):
        raise ValueError("Node: the particle sums of some shape functions are not positive; raise --ppc")
    return num / den


def node(disc, problem, swarm, *, integral: str = "quadrature") -> np.ndarray:
    """``eta_qp`` by harmonic interpolation through the nodes.

    Parameters
    ----------
    integral : {"quadrature", "particles"}
        How the integrals of eq. 18 are taken: with the cell's quadrature
        rule applied to the Direct (nearest-particle) values, as the paper's
        code does, or as a sum over the particles, each weighted by its share
        of the cell's area.
    """
    if integral == "quadrature":
        inv_nodes = nodal_average_values(disc, (1.0 / direct(disc, problem, swarm))[..., None])[:, 0]
    elif integral == "particles":
        inv_nodes = _particle_integral(disc, swarm)
    else:
        raise ValueError(f"Node: unknown integral {integral!r}; expected 'quadrature' or 'particles'")
    # Q2 nodal averages weigh with shape functions that change sign, so they
    # too can leave the range of the particle values
    eta_p = swarm.viscosity
    inv_nodes = np.clip(inv_nodes, 1.0 / eta_p.max(), 1.0 / eta_p.min())
    cell_inv = inv_nodes[disc.mesh.cell_dof_nodes]  # (c, a)
    inv_qp = cell_inv @ disc.qp.N.T  # (c, q)
    lo, hi = cell_inv.min(axis=1, keepdims=True), cell_inv.max(axis=1, keepdims=True)
    clipped = (inv_qp < lo) | (inv_qp > hi)
    if clipped.any():
        log.debug("Node: clipped %d quadrature-point values to their cell's nodal range", int(clipped.sum()))
    return 1.0 / np.clip(inv_qp, lo, hi)


register_scheme(SchemeSpec("Node", node, True, "harmonic interpolation through the velocity nodes (eq. 18-19)"))
