"""``Element``: one harmonic-mean viscosity for every point of a mixed cell (paper eq. 20)."""

from __future__ import annotations

import numpy as np

from .registry import SchemeSpec, register_scheme

__all__ = ["element"]


def element(disc, problem, swarm, *, weighting: str = "types") -> np.ndarray:
    """``eta_qp`` constant per cell: the harmonic mean of the materials in it.

    Parameters
    ----------
    weighting : {"types", "particles"}
        ``types`` (the paper's): ``n_k / sum_k 1/eta_k`` over the material
        types present; ``particles`` (Deubelbeiss & Kaus 2008): the harmonic
        mean over all particles of the cell. A cell of one material keeps its
        viscosity either way.
    """
    swarm.require_every_cell("Element")
    counts = swarm.material_counts.astype(float)
    inv = 1.0 / swarm.material_viscosity
    if weighting == "types":
        w = (counts > 0).astype(float)
    elif weighting == "particles":
        w = counts
    else:
        raise ValueError(f"Element: unknown weighting {weighting!r}; expected 'types' or 'particles'")
    eta_cell = w.sum(axis=1) / (w @ inv)
    return np.repeat(eta_cell[:, None], disc.n_qp, axis=1)


register_scheme(SchemeSpec("Element", element, True, "harmonic mean over the material types of a mixed cell (eq. 20)"))
