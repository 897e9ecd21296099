"""The Rayleigh-Taylor instability of van Keken et al. (1997), as ASPECT's cookbook sets it up.

A 0.9142 x 1 box; a light layer (density 1000) below ``y = 0.2 + 0.02 cos(pi x / 0.9142)`` and a dense one
(1010) above; viscosity 100 in both (``viscosity_ratio`` divides the lower layer's, for the published
contrasts of 10 and 100); gravity 10 downwards; free slip on the sides, no slip on top and bottom. Published
(isoviscous): the first vrms peak about 0.00309 at t about 209 (the codes of the paper: 0.00289-0.00310 at
206-216), an initial growth rate of 0.01094 from linear theory, the initial interface length 0.91528.
"""

from __future__ import annotations

import numpy as np

from .base import ModelSpec, mesh_shape, register_model
from .define import define_model

__all__ = ["rayleigh_taylor", "WIDTH", "PEAK_VRMS", "PEAK_TIME", "GROWTH_RATE"]

WIDTH = 0.9142
PEAK_VRMS, PEAK_TIME, GROWTH_RATE = 0.00309, 209.0, 0.01094


def rayleigh_taylor(element: str = "Q1", n=64, interface=None, *, viscosity_ratio: float = 1.0):
    """van Keken et al.'s Rayleigh-Taylor instability; ``n`` cells across (64 x 70 by default)."""
    if interface is not None:
        raise ValueError("model 'rayleigh-taylor' has no --interface")
    ratio = float(viscosity_ratio)
    if not (np.isfinite(ratio) and ratio > 0):
        raise ValueError(f"viscosity_ratio must be positive and finite, got {viscosity_ratio!r}")
    if isinstance(n, (int, np.integer)):
        nx, ny = int(n), max(1, int(round(n / WIDTH)))
    else:
        nx, ny = mesh_shape(n, (64, 70))

    def layers(xy):
        xy = np.asarray(xy)
        return (xy[:, 1] > 0.2 + 0.02 * np.cos(np.pi * xy[:, 0] / WIDTH)).astype(np.int64)

    return define_model(
        "rayleigh-taylor", box=(0.0, WIDTH, 0.0, 1.0), n=(nx, ny), element=element,
        boundary={"left": "free-slip", "right": "free-slip", "bottom": "no-slip", "top": "no-slip"},
        materials=layers, material_viscosity=[100.0 / ratio, 100.0], material_density=[1000.0, 1010.0],
        gravity=(0.0, -10.0), parameters={"viscosity_ratio": ratio},
    )


register_model(ModelSpec("rayleigh-taylor", rayleigh_taylor, None, None,
                         "van Keken et al. (1997) Rayleigh-Taylor instability, 0.9142 x 1 (for picfem evolve)",
                         {"Q1": 64, "Q2": 32}, {"viscosity_ratio": "viscosity_ratio"}))
