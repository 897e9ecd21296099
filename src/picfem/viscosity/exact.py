"""``exact``: the model's own material viscosity sampled at each quadrature point."""

from __future__ import annotations

import numpy as np

from .registry import SchemeSpec, register_scheme

__all__ = ["exact_viscosity"]


def exact_viscosity(disc, problem, swarm=None) -> np.ndarray:
    """``eta_qp`` from the model geometry (or viscosity field) at the quadrature points (no particles)."""
    return problem.viscosity(disc.qp.x.reshape(-1, 2)).reshape(disc.mesh.n_cells, disc.n_qp)


register_scheme(SchemeSpec("exact", exact_viscosity, False, "model geometry sampled at the quadrature points"))
