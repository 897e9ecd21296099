"""Nodal averaging with the shape functions (paper eq. 5)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..fem.nodal import nodal_average_values
from .base import register, stress_components_qp

if TYPE_CHECKING:
    from ..stokes.solve import StokesSolution

__all__ = ["nodal_average", "nodal_average_values"]


@register("nodal")
def nodal_average(sol: StokesSolution) -> np.ndarray:
    """Stress averaged to the nodes with the shape functions, ``(n_dof_nodes, 3)``."""
    return nodal_average_values(sol.disc, stress_components_qp(sol))
