r"""A laminate: layers between parallel lines at any angle, under a homogeneous far field.

Derivation
----------
Let :math:`t = (\cos\theta, \sin\theta)` run along the layers and :math:`n = (-\sin\theta, \cos\theta)`
across them, and measure :math:`\xi = (x - x_0) \cdot t`, :math:`\zeta = (x - x_0) \cdot n` from a point
:math:`x_0`. In every layer the velocity is linear,

.. math::

    v = (e\,\xi + g(\zeta))\, t - e\,\zeta\, n, \qquad g'(\zeta) = \tau / \eta(\zeta),

so the strain rate is :math:`e (t t^T - n n^T) + \tfrac{\tau}{2\eta} (t n^T + n t^T)`, traceless,
and the stress is constant in each layer (equilibrium holds without a body force). Continuity
of velocity across a line :math:`\zeta = s_i` allows a jump of the normal derivative along
:math:`t` only, which :math:`g` (piecewise linear and continuous) provides; the traction's
tangential part is :math:`2\eta \dot\epsilon_{tn} = \tau` in every layer, and its normal part
:math:`-p - 2 \eta e` is continuous when :math:`p = P - 2 \eta e` in each layer. The shear
traction :math:`\tau`, the stretching rate :math:`e` along the layers and the constant
:math:`P` define the far field; nothing else is free.
"""

from __future__ import annotations

import numpy as np

from .base import ExactSolution, as_points

__all__ = ["Laminate"]


class Laminate(ExactSolution):
    """Layers between parallel lines at ``angle`` degrees to x.

    Parameters
    ----------
    angle : float
        Angle of the layers to the x axis, in degrees.
    offsets : sequence of float
        The interfaces, as signed distances along the normal ``n = (-sin, cos)`` from ``origin``;
        strictly increasing.
    viscosities : sequence of float
        ``len(offsets) + 1`` viscosities, positive and finite, from the layer below the first
        interface (region 0) upwards.
    tau : float
        Shear traction along the layers (the same in every layer).
    e : float
        Stretching rate along the layers (``v_xi = e xi``, ``v_zeta = -e zeta``).
    pressure : float
        ``P``: each layer's pressure is ``P - 2 eta e``.
    origin : (float, float)
        The point ``x_0``; the velocity is zero there when it lies in region 0.
    """

    has_regions = True

    def __init__(self, angle: float = 0.0, offsets=(0.0,), viscosities=(1.0, 1.0), *, tau: float = 1.0,
                 e: float = 0.0, pressure: float = 0.0, origin=(0.0, 0.0)):
        self.angle = float(angle)
        offsets = np.atleast_1d(np.asarray(offsets, dtype=float))
        eta = np.atleast_1d(np.asarray(viscosities, dtype=float))
        if offsets.ndim != 1 or not np.all(np.isfinite(offsets)) or np.any(np.diff(offsets) <= 0):
            raise ValueError(f"laminate offsets must be finite and strictly increasing, got {offsets!r}")
        if eta.shape != (len(offsets) + 1,) or not np.all(np.isfinite(eta) & (eta > 0)):
            raise ValueError(f"a laminate with {len(offsets)} interface(s) needs {len(offsets) + 1} positive, "
                             f"finite viscosities, got {eta!r}")
        for name, v in (("angle", self.angle), ("tau", tau), ("e", e), ("pressure", pressure)):
            if not np.isfinite(v):
                raise ValueError(f"laminate {name} must be finite, got {v!r}")
        self.offsets, self.eta = offsets, eta
        self.tau, self.e, self.P = float(tau), float(e), float(pressure)
        self.origin = np.asarray(origin, dtype=float).reshape(2)
        c, s = np.cos(np.radians(self.angle)), np.sin(np.radians(self.angle))
        self.t, self.n = np.array([c, s]), np.array([-s, c])
        # g(zeta) = tau zeta / eta_k + c_k, continuous at each offset, c_0 = 0
        slope = self.tau / eta
        jumps = offsets * (slope[:-1] - slope[1:])
        self._c = np.concatenate([[0.0], np.cumsum(jumps)])

    def interface_distance(self, xy):
        zeta = (as_points(xy) - self.origin) @ self.n
        return np.abs(zeta[:, None] - self.offsets[None, :]).min(axis=1)

    def region(self, xy):
        """(n,) the layer of each point: the number of interfaces below it (a point on one counts as above)."""
        zeta = (as_points(xy) - self.origin) @ self.n
        return np.searchsorted(self.offsets, zeta, side="right").astype(np.int64)

    def viscosity(self, xy, region=None):
        return self.eta[self.regions_of(xy, region)]

    def velocity(self, xy, region=None):
        rel = as_points(xy) - self.origin
        xi, zeta = rel @ self.t, rel @ self.n
        k = self.regions_of(xy, region)
        along = self.e * xi + self.tau * zeta / self.eta[k] + self._c[k]
        return along[:, None] * self.t + (-self.e * zeta)[:, None] * self.n

    def pressure(self, xy, region=None):
        return self.P - 2.0 * self.eta[self.regions_of(xy, region)] * self.e

    def strain_rate(self, xy, region=None):
        k = self.regions_of(xy, region)
        t, n = self.t, self.n
        stretch = self.e * (np.outer(t, t) - np.outer(n, n))
        shear = 0.5 * (np.outer(t, n) + np.outer(n, t))
        return stretch[None] + (0.5 * self.tau / self.eta[k])[:, None, None] * (2.0 * shear)[None]
