"""``Element``: one harmonic-mean viscosity for every point of a mixed cell (paper eq. 20)."""

from __future__ import annotations

import numpy as np

from .direct import direct
from .registry import SchemeSpec, register_scheme

__all__ = ["element"]


def element(disc, problem, swarm, *, weighting: str = "types") -> np.ndarray:
    """``eta_qp`` constant per cell: the harmonic mean of the materials in it.

    Parameters
    ----------
    weighting : {"types", "particles"}
        ``types`` (the paper's): ``n_k / sum_k 1/eta_k`` over the material
        types present; ``particles`` (Deubelbeiss & Kaus 2008): the harmonic
        mean over all particles of the cell. A cell of one material keeps
        Direct's values (its one material's viscosity, or, for a model with a
        viscosity field, the nearest particle's).
    """
    if weighting not in ("types", "particles"):
        raise ValueError(f"Element: unknown weighting {weighting!r}; expected 'types' or 'particles'")
    swarm.require_every_cell("Element")
    out = direct(disc, problem, swarm)
    mixed = swarm.mixed_cells()
    if not mixed.any():
        return out
    counts = swarm.material_counts[mixed].astype(float)
    inv = 1.0 / swarm.material_viscosity
    w = (counts > 0).astype(float) if weighting == "types" else counts
    out[mixed] = (w.sum(axis=1) / (w @ inv))[:, None]
    return out


register_scheme(SchemeSpec("Element", element, True, "harmonic mean over the material types of a mixed cell (eq. 20)"))
