"""A smooth manufactured solution on the unit square, for convergence checks."""

from __future__ import annotations

import numpy as np

from .base import ExactSolution, as_points

__all__ = ["Manufactured"]

PI = np.pi


class Manufactured(ExactSolution):
    """``v = (sin(pi x) cos(pi y), -cos(pi x) sin(pi y))``, ``p = cos(pi x) cos(pi y)``, ``eta`` constant.

    The body force ``f = grad p - eta lap v`` makes it an exact Stokes solution;
    prescribe the exact velocity on every side.
    """

    bounds = (0.0, 1.0, 0.0, 1.0)

    def __init__(self, eta: float = 1.0):
        self.eta = float(eta)

    def viscosity(self, xy, region=None):
        self.no_regions(region)
        return np.full(len(as_points(xy)), self.eta)

    def velocity(self, xy, region=None):
        self.no_regions(region)
        x, y = as_points(xy).T
        return np.column_stack([np.sin(PI * x) * np.cos(PI * y), -np.cos(PI * x) * np.sin(PI * y)])

    def pressure(self, xy, region=None):
        self.no_regions(region)
        x, y = as_points(xy).T
        return np.cos(PI * x) * np.cos(PI * y)

    def strain_rate(self, xy, region=None):
        self.no_regions(region)
        x, y = as_points(xy).T
        e = np.zeros((len(x), 2, 2))
        exx = PI * np.cos(PI * x) * np.cos(PI * y)
        e[:, 0, 0] = exx
        e[:, 1, 1] = -exx
        return e

    def body_force(self, xy):
        x, y = as_points(xy).T
        v = self.velocity(xy)
        grad_p = np.column_stack([-PI * np.sin(PI * x) * np.cos(PI * y), -PI * np.cos(PI * x) * np.sin(PI * y)])
        return grad_p + 2 * PI**2 * self.eta * v
