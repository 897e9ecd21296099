"""Two-layer simple shear (Couette flow) on [-1, 1]^2, the paper's section 4.1.1."""

from __future__ import annotations

import numpy as np

from .base import ExactSolution, as_points

__all__ = ["SimpleShear"]


def _positive(name, v):
    v = float(v)
    if not (np.isfinite(v) and v > 0):
        raise ValueError(f"{name} must be positive and finite, got {v!r}")
    return v


class SimpleShear(ExactSolution):
    """Two layers sheared between ``vx = -v0`` at ``y = -1`` and ``vx = +v0`` at ``y = 1``.

    Parameters
    ----------
    eta_top : float
        Viscosity above the interface (the paper's eta_1).
    eta_bottom : float
        Viscosity below it (eta_2).
    y_i : float
        Interface height, inside (-1, 1).
    v0 : float
        Boundary speed.

    Notes
    -----
    The shear stress is uniform, ``tau_xy = 2 v0 / (h1 / eta_top + h2 / eta_bottom)``
    with ``h1 = 1 - y_i`` and ``h2 = 1 + y_i`` (the paper's eq. 21); ``vx`` is
    piecewise linear in ``y``, ``vy = 0``, ``p = 0``.
    """

    bounds = (-1.0, 1.0, -1.0, 1.0)

    def __init__(self, eta_top: float = 1e3, eta_bottom: float = 1.0, y_i: float = 0.0, v0: float = 1.0):
        self.eta_top = _positive("eta_top", eta_top)
        self.eta_bottom = _positive("eta_bottom", eta_bottom)
        y_i = float(y_i)
        if not (np.isfinite(y_i) and -1.0 < y_i < 1.0):
            raise ValueError(f"interface y_i must lie inside the domain (-1, 1), got {y_i!r}")
        self.y_i = y_i
        self.v0 = float(v0)
        h1, h2 = 1.0 - y_i, 1.0 + y_i
        self.tau = 2.0 * self.v0 / (h1 / self.eta_top + h2 / self.eta_bottom)

    has_regions = True

    def interface_distance(self, xy):
        return np.abs(as_points(xy)[:, 1] - self.y_i)

    def region(self, xy):
        """1 above the interface (the model's material 1), 0 below."""
        return (as_points(xy)[:, 1] > self.y_i).astype(np.int64)

    def viscosity(self, xy, region=None):
        return np.where(self.regions_of(xy, region) == 1, self.eta_top, self.eta_bottom)

    def velocity(self, xy, region=None):
        y = as_points(xy)[:, 1]
        vx = np.where(
            self.regions_of(xy, region) == 1,
            self.v0 - self.tau / self.eta_top * (1.0 - y),
            -self.v0 + self.tau / self.eta_bottom * (1.0 + y),
        )
        return np.column_stack([vx, np.zeros_like(vx)])

    def pressure(self, xy, region=None):
        return np.zeros(len(as_points(xy)))

    def strain_rate(self, xy, region=None):
        xy = as_points(xy)
        e = np.zeros((len(xy), 2, 2))
        exy = 0.5 * self.tau / self.viscosity(xy, region)
        e[:, 0, 1] = exy
        e[:, 1, 0] = exy
        return e
