"""``Direct``: each quadrature point takes the viscosity of the nearest particle in its cell."""

from __future__ import annotations

import numpy as np

from .registry import SchemeSpec, register_scheme

__all__ = ["direct", "nearest_particle_in_cell"]

#: Cells per block of the nearest-particle search, to bound its (cells, qp, particles) distance array.
NEAREST_BLOCK_CELLS = 4096
_BLOCK = NEAREST_BLOCK_CELLS


def nearest_particle_in_cell(disc, swarm) -> np.ndarray:
    """(n_cells, n_qp) index of the particle of the same cell nearest to each quadrature point.

    Kept on the swarm for the last discretisation asked (read-only): a time step's viscosity and
    density both take it.
    """
    kept = swarm.__dict__.get("_nearest_in_cell")
    if kept is not None and kept[0] is disc:
        return kept[1]
    pad = swarm.padded()
    x_qp = disc.qp.x
    out = np.empty((disc.mesh.n_cells, disc.n_qp), dtype=np.int64)
    for s in range(0, len(pad), _BLOCK):
        idx = pad[s:s + _BLOCK]
        pos = swarm.positions[np.maximum(idx, 0)]  # (b, w, 2)
        xq = x_qp[s:s + _BLOCK]
        d2 = (
            (xq**2).sum(-1)[:, :, None]
            - 2 * (xq @ np.swapaxes(pos, 1, 2))
            + (pos**2).sum(-1)[:, None, :]
        )
        d2[np.broadcast_to(idx[:, None, :] < 0, d2.shape)] = np.inf
        j = np.argmin(d2, axis=2)
        out[s:s + _BLOCK] = np.take_along_axis(idx, j, axis=1)
    out.flags.writeable = False
    swarm.__dict__["_nearest_in_cell"] = (disc, out)  # a frozen dataclass: its __dict__ holds the cache
    return out


def direct(disc, problem, swarm) -> np.ndarray:
    """``eta_qp`` from the nearest particle in the same cell (the paper's reference method)."""
    swarm.require_every_cell("Direct")
    return swarm.viscosity[nearest_particle_in_cell(disc, swarm)]


register_scheme(SchemeSpec("Direct", direct, True, "nearest particle in the same cell"))
