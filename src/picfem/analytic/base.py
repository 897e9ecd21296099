"""The interface shared by exact solutions."""

from __future__ import annotations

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
    ``viscosity``; the deviatoric stress follows as ``2 eta edot``. Each takes
    ``region`` (n,) int, optional: evaluate every point with the formula of that
    material region instead of its own (the region's solution extended across the
    interface), for solutions with :attr:`has_regions`; :meth:`regions_of` gives
    the regions a method uses.
    """

    bounds: tuple[float, float, float, float]
    #: Whether the solution is piecewise, by material region (:meth:`region`), so that each region's formula can
    #: be evaluated on the other side of the interface too (``fields(xy, region=...)``).
    has_regions: bool = False

    def velocity(self, xy, region=None) -> np.ndarray:  # (n, 2)
        raise NotImplementedError

    def pressure(self, xy, region=None) -> np.ndarray:  # (n,)
        raise NotImplementedError

    def strain_rate(self, xy, region=None) -> np.ndarray:  # (n, 2, 2)
        raise NotImplementedError

    def viscosity(self, xy, region=None) -> np.ndarray:  # (n,)
        raise NotImplementedError

    def body_force(self, xy) -> np.ndarray:  # (n, 2)
        return np.zeros((len(as_points(xy)), 2))

    def region(self, xy) -> np.ndarray:  # (n,) int: the material region (the model's material index) of each point
        raise NotImplementedError(f"{type(self).__name__} has no material regions")

    def interface_distance(self, xy) -> np.ndarray:
        """(n,) each point's distance to the nearest material interface (``inf`` for a smooth solution)."""
        return np.full(len(as_points(xy)), np.inf)

    def regions_of(self, xy, region=None) -> np.ndarray:
        """(n,) int: each point's own material region, or ``region`` where it is given.

        Raises
        ------
        ValueError
            For a ``region`` given to a solution without material regions, or of another length.
        """
        if region is None:
            return self.region(xy)
        if not self.has_regions:
            raise ValueError(f"{type(self).__name__} has no material regions to evaluate fields in")
        given = np.asarray(region, dtype=np.int64)
        if given.shape != (len(as_points(xy)),):
            raise ValueError(f"region must give one region per point, {len(as_points(xy))}, got shape {given.shape}")
        return given

    def no_regions(self, region) -> None:
        """For a solution without material regions (a smooth field): a ``region`` given is an error."""
        if region is not None:
            raise ValueError(f"{type(self).__name__} has no material regions to evaluate fields in")

    def fields(self, xy, region=None) -> np.ndarray:
        """(n, 6) ``vx, vy, p, tau_xx, tau_yy, tau_xy`` at points (each in its ``region`` where given)."""
        xy = as_points(xy)
        if region is not None:
            region = self.regions_of(xy, region)
        v = self.velocity(xy, region)
        s = self.stress(xy, region)
        return np.column_stack([v[:, 0], v[:, 1], self.pressure(xy, region), s[:, 0, 0], s[:, 1, 1], s[:, 0, 1]])

    def stress(self, xy, region=None) -> np.ndarray:
        """(n, 2, 2) deviatoric stress ``tau = 2 eta edot``."""
        xy = as_points(xy)
        return 2.0 * self.viscosity(xy, region)[:, None, None] * self.strain_rate(xy, region)
