r"""A circular inclusion in pure shear (Schmid & Podladchikov 2003).

Derivation
----------
Incompressible Stokes flow with piecewise-constant viscosity is biharmonic in
each material, and the Kolosov-Muskhelishvili representation writes it with two
holomorphic potentials :math:`\varphi, \psi` of :math:`z = x + i y` (measured
from the disc's centre):

.. math::

    2 \eta (v_x + i v_y) = \varphi(z) - z \overline{\varphi'(z)} - \overline{\psi(z)},
    \qquad p = -2 \operatorname{Re} \varphi'(z),

    \tau_{xx} + i \tau_{xy} = -z \overline{\varphi''(z)} - \overline{\psi'(z)},
    \qquad \tau_{yy} = -\tau_{xx},

(the last line from :math:`\partial (v_x + i v_y)/\partial \bar z = \dot\epsilon_{xx} + i \dot\epsilon_{xy}`
for a divergence-free field, and :math:`\partial/\partial z` giving the divergence,
:math:`\varphi' - \overline{\varphi'}`, purely imaginary, so zero). A disc of radius
:math:`r_c` and viscosity :math:`\eta_c` in a matrix :math:`\eta_m` under the far-field pure
shear :math:`v \to \dot\epsilon (x, -y)` has, with
:math:`A = \eta_m (\eta_c - \eta_m) / (\eta_c + \eta_m)`,

- inside, a uniform pure shear :math:`v = 2 \eta_m / (\eta_m + \eta_c)\, \dot\epsilon (x, -y)`
  and :math:`p = 0`;
- outside, :math:`\varphi = -2 \dot\epsilon A r_c^2 / z` and
  :math:`\psi = -2 \dot\epsilon (\eta_m z + A r_c^4 / z^3)`.

Far away :math:`\varphi \to 0` and :math:`-\overline{\psi} / (2\eta_m) \to \dot\epsilon \bar z`, the
pure shear. On :math:`|z| = r_c` velocity and traction are continuous (checked in the
tests by evaluating both sides). A point exactly on :math:`|z| = r_c` counts as outside.

Pressure normalisation: in a box the model fixes pressure only up to a constant,
so the exact pressure is shifted to zero mean over the box when ``box`` is given.
Its mean is :math:`\frac{1}{|\Omega|} \int_0^{2\pi} -4 \dot\epsilon A r_c^2 \cos 2\theta
\,\ln(\rho_{box}(\theta) / r_c)\, d\theta` (the radial integral of :math:`\cos 2\theta / \rho^2`
done in closed form, :math:`\rho_{box}` the distance from the centre to the box's edge), a
smooth integrand between the directions of the box's corners, integrated by Gauss-Legendre
on each of those arcs: zero for a centred disc, by symmetry.
"""

from __future__ import annotations

import numpy as np

from .base import ExactSolution, as_points

__all__ = ["Inclusion"]


class Inclusion(ExactSolution):
    """Circular inclusion in far-field pure shear.

    Parameters
    ----------
    eta_matrix, eta_inclusion : float
        Viscosities of the matrix and the disc; positive and finite.
    r_c : float
        The disc's radius.
    strain_rate : float
        Far-field pure-shear strain rate: ``v -> strain_rate * (x, -y)``.
    centre : (float, float)
    box : (xmin, xmax, ymin, ymax), optional
        Shift the pressure to zero mean over this box.
    """

    def __init__(self, eta_matrix: float = 1.0, eta_inclusion: float = 1e3, r_c: float = 0.2,
                 strain_rate: float = 1.0, centre=(0.0, 0.0), box=None):
        for name, v in (("eta_matrix", eta_matrix), ("eta_inclusion", eta_inclusion), ("r_c", r_c)):
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be positive and finite, got {v!r}")
        if not np.isfinite(strain_rate):
            raise ValueError(f"strain_rate must be finite, got {strain_rate!r}")
        self.eta_m, self.eta_c, self.r_c = float(eta_matrix), float(eta_inclusion), float(r_c)
        self.eps = float(strain_rate)
        self.centre = np.asarray(centre, dtype=float)
        self.A = self.eta_m * (self.eta_c - self.eta_m) / (self.eta_c + self.eta_m)
        self.bounds = tuple(box) if box is not None else (-1.0, 1.0, -1.0, 1.0)
        self.p_mean = 0.0 if box is None else self._box_mean_pressure(box)

    # potentials and their derivatives, outside the disc
    def _z(self, xy):
        xy = as_points(xy)
        return (xy[:, 0] - self.centre[0]) + 1j * (xy[:, 1] - self.centre[1])

    has_regions = True

    def interface_distance(self, xy):
        return np.abs(np.abs(self._z(xy)) - self.r_c)

    def region(self, xy):
        """1 inside the disc (the model's material 1), 0 outside."""
        return (np.abs(self._z(xy)) < self.r_c).astype(np.int64)

    def _inner_rate(self):
        return 2.0 * self.eta_m / (self.eta_m + self.eta_c) * self.eps

    def velocity(self, xy, region=None):
        z = self._z(xy)
        out = np.empty((len(z), 2))
        ins = self.regions_of(xy, region) == 1
        zi = z[ins]
        e_in = self._inner_rate()
        out[ins, 0], out[ins, 1] = e_in * zi.real, -e_in * zi.imag
        zo = z[~ins]
        e, A, r2 = self.eps, self.A, self.r_c**2
        phi = -2 * e * A * r2 / zo
        dphi = 2 * e * A * r2 / zo**2
        psi = -2 * e * (self.eta_m * zo + A * r2 * r2 / zo**3)
        w = (phi - zo * np.conj(dphi) - np.conj(psi)) / (2 * self.eta_m)
        out[~ins, 0], out[~ins, 1] = w.real, w.imag
        return out

    def pressure(self, xy, region=None):
        z = self._z(xy)
        p = np.zeros(len(z))
        out = self.regions_of(xy, region) != 1
        p[out] = -2.0 * (2 * self.eps * self.A * self.r_c**2 / z[out] ** 2).real
        return p - self.p_mean

    def _stress_complex(self, z):
        """``tau_xx + i tau_xy`` at points outside the disc."""
        e, A, r2 = self.eps, self.A, self.r_c**2
        d2phi = -4 * e * A * r2 / z**3
        dpsi = -2 * e * (self.eta_m - 3 * A * r2 * r2 / z**4)
        return -z * np.conj(d2phi) - np.conj(dpsi)

    def strain_rate(self, xy, region=None):
        z = self._z(xy)
        out = np.zeros((len(z), 2, 2))
        ins = self.regions_of(xy, region) == 1
        e_in = self._inner_rate()
        out[ins, 0, 0], out[ins, 1, 1] = e_in, -e_in
        t = self._stress_complex(z[~ins]) / (2 * self.eta_m)
        out[~ins, 0, 0], out[~ins, 1, 1] = t.real, -t.real
        out[~ins, 0, 1] = out[~ins, 1, 0] = t.imag
        return out

    def viscosity(self, xy, region=None):
        return np.where(self.regions_of(xy, region) == 1, self.eta_c, self.eta_m)

    def _box_mean_pressure(self, box, n_gauss: int = 64) -> float:
        xmin, xmax, ymin, ymax = map(float, box)
        cx, cy = self.centre
        if not (xmin + self.r_c < cx < xmax - self.r_c and ymin + self.r_c < cy < ymax - self.r_c):
            raise ValueError(f"the inclusion (centre ({cx:g}, {cy:g}), radius {self.r_c:g}) must lie inside the box "
                             f"{tuple(box)}")
        corners = np.sort(np.mod(np.arctan2([ymin - cy, ymin - cy, ymax - cy, ymax - cy],
                                            [xmin - cx, xmax - cx, xmax - cx, xmin - cx]), 2 * np.pi))
        edges = np.concatenate([[0.0], corners, [2 * np.pi]])
        x, w = np.polynomial.legendre.leggauss(n_gauss)
        total = 0.0
        for a, b in zip(edges[:-1], edges[1:]):
            if b - a <= 0:
                continue
            th = 0.5 * (b - a) * x + 0.5 * (a + b)
            c, s = np.cos(th), np.sin(th)
            with np.errstate(divide="ignore"):
                rho = np.min(np.stack([np.where(c > 0, (xmax - cx) / c, np.inf), np.where(c < 0, (xmin - cx) / c, np.inf),
                                       np.where(s > 0, (ymax - cy) / s, np.inf), np.where(s < 0, (ymin - cy) / s, np.inf)]),
                             axis=0)
            f = -4 * self.eps * self.A * self.r_c**2 * np.cos(2 * th) * np.log(rho / self.r_c)
            total += 0.5 * (b - a) * float(w @ f)
        return total / ((xmax - xmin) * (ymax - ymin))
