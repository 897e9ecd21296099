"""The interface shared by exact solutions."""

from __future__ import annotations

import copy

import numpy as np

__all__ = ["ExactSolution", "as_points"]


def as_points(xy) -> np.ndarray:
    """``xy`` as a float ``(n, 2)`` array, or a clear error."""
    xy = np.asarray(xy, dtype=float)
    if xy.ndim == 1 and xy.shape == (2,):
        xy = xy[None, :]
    if xy.ndim != 2 or xy.shape[1] != 2:
        raise ValueError(f"points must have shape (n, 2), got {xy.shape}")
    return xy


class ExactSolution:
    """An exact Stokes solution, vectorised over points ``(n, 2)``.

    Subclasses provide ``velocity``, ``pressure``, ``strain_rate`` and
    ``viscosity``; the deviatoric stress follows as ``2 eta edot``.
    """

    bounds: tuple[float, float, float, float]
    #: Whether the solution is piecewise, by material region (:meth:`region`), so that each region's formula can
    #: be evaluated on the other side of the interface too (``fields(xy, region=...)``).
    has_regions: bool = False

    def velocity(self, xy) -> np.ndarray:  # (n, 2)
        raise NotImplementedError

    def pressure(self, xy) -> np.ndarray:  # (n,)
        raise NotImplementedError

    def strain_rate(self, xy) -> np.ndarray:  # (n, 2, 2)
        raise NotImplementedError

    def viscosity(self, xy) -> np.ndarray:  # (n,)
        raise NotImplementedError

    def body_force(self, xy) -> np.ndarray:  # (n, 2)
        return np.zeros((len(as_points(xy)), 2))

    def region(self, xy) -> np.ndarray:  # (n,) int: the material region (the model's material index) of each point
        raise NotImplementedError(f"{type(self).__name__} has no material regions")

    def fields(self, xy, region=None) -> np.ndarray:
        """(n, 6) ``vx, vy, p, tau_xx, tau_yy, tau_xy`` at points.

        ``region`` (n,) int, optional: evaluate each point with the formula of that
        material region instead of its own (the region's solution extended
        across the interface); for solutions with :attr:`has_regions`.
        """
        if region is not None:
            return self._in_regions(region).fields(xy)
        xy = as_points(xy)
        v = self.velocity(xy)
        s = self.stress(xy)
        return np.column_stack([v[:, 0], v[:, 1], self.pressure(xy), s[:, 0, 0], s[:, 1, 1], s[:, 0, 1]])

    def _in_regions(self, region) -> "ExactSolution":
        """A copy whose :meth:`region` answers ``region`` (n,) for the next points it is asked about."""
        if not self.has_regions:
            raise ValueError(f"{type(self).__name__} has no material regions to evaluate fields in")
        forced = copy.copy(self)
        given = np.asarray(region, dtype=np.int64)
        forced.region = lambda _xy: given  # every method asks region() of the same points
        return forced

    def stress(self, xy) -> np.ndarray:
        """(n, 2, 2) deviatoric stress ``tau = 2 eta edot``."""
        xy = as_points(xy)
        return 2.0 * self.viscosity(xy)[:, None, None] * self.strain_rate(xy)
