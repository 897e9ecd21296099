r"""SolKz: Stokes flow with a viscosity that varies exponentially in depth (Revenaugh & Parsons 1987; Zhong 1996).

Derivation
----------
On the unit square with free slip on every wall, viscosity :math:`\eta = e^{2 B y}` and
body force :math:`f = (0, \sigma \sin(k_z y) \cos(k x))`, :math:`k = n_x \pi`, entering as
:math:`-\nabla p + \nabla \cdot (2 \eta \dot\epsilon) + f = 0` (as SolCx's does), take the
stream function :math:`\Psi(y) \sin(k x)` with :math:`v = (\Psi' \sin kx, -k \Psi \cos kx)`.
Then :math:`v_x = 0` and :math:`\tau_{xy} = 0` on :math:`x = 0, 1` for any :math:`\Psi`, and

.. math::

    \tau_{xx} = -\tau_{yy} = 2 k \eta \Psi' \cos kx, \qquad
    \tau_{xy} = T \sin kx, \quad T = \eta (\Psi'' + k^2 \Psi).

The curl of the momentum equation removes the pressure,
:math:`2 \partial_x \partial_y \tau_{xx} + (\partial_y^2 - \partial_x^2) \tau_{xy} - \partial_x f_y = 0`:

.. math::

    -4 k^2 (\eta \Psi')' + T'' + k^2 T + k \sigma \sin(k_z y) = 0 ,

and with :math:`\eta = e^{2By}` every derivative of :math:`\eta` is :math:`2B\eta`, so dividing by
:math:`\eta` leaves constant coefficients:

.. math::

    \Psi'''' + 4 B \Psi''' + (4 B^2 - 2 k^2) \Psi'' - 4 B k^2 \Psi' + (k^4 + 4 B^2 k^2) \Psi
    = -k \sigma e^{-2 B y} \sin(k_z y).

Its characteristic polynomial :math:`P(r)` has four roots :math:`r_j` (complex in general); the
forcing is the imaginary part of :math:`-k\sigma e^{\lambda y}`, :math:`\lambda = -2B + i k_z`, so a
particular solution is :math:`\operatorname{Im}(-k\sigma e^{\lambda y} / P(\lambda))`. The four
constants of :math:`\sum_j a_j e^{r_j y}` (with :math:`y e^{r y}` for a repeated root, as
:math:`B = 0` gives) follow from free slip at :math:`y = 0, 1`:
:math:`\Psi = 0` (no normal flow) and :math:`\Psi'' = 0` (then :math:`\tau_{xy} = 0`). The problem is
real, so its unique solution is; the imaginary part left by complex arithmetic is rounding.
Nothing jumps, so no matching is needed inside the box. Pressure from the x-momentum equation,
integrated in x:

.. math::

    p = \left(2 k \eta \Psi' - T'/k\right) \cos kx ,

whose y-derivative satisfies the y-momentum equation by the ODE; it has zero mean over the box
(:math:`\int_0^1 \cos kx\, dx = 0`).
"""

from __future__ import annotations

import numpy as np

from .base import ExactSolution, as_points

__all__ = ["SolKz"]


class SolKz(ExactSolution):
    """SolKz on the unit square (defaults: ASPECT's benchmark, viscosity contrast 1e6).

    Parameters
    ----------
    sigma : float
        Amplitude of the body force.
    n_x : int
        Wave number in x (``k = n_x pi``).
    k_z : float
        Wave number of the forcing in y.
    B : float
        ``eta = exp(2 B y)``: the contrast over the box is ``exp(2 B)``.
    """

    bounds = (0.0, 1.0, 0.0, 1.0)

    def __init__(self, sigma: float = 1.0, n_x: int = 3, k_z: float = 2.0, B: float = 0.5 * np.log(1e6)):
        for name, v in (("sigma", sigma), ("k_z", k_z), ("B", B)):
            if not np.isfinite(v):
                raise ValueError(f"{name} must be finite, got {v!r}")
        if int(n_x) != n_x or n_x < 1:
            raise ValueError(f"n_x must be a whole number >= 1, got {n_x!r}")
        self.sigma, self.n_x, self.k_z, self.B = float(sigma), int(n_x), float(k_z), float(B)
        self.k = self.n_x * np.pi
        k, B = self.k, self.B
        # P(r) = r^4 + 4B r^3 + (4B^2 - 2k^2) r^2 - 4B k^2 r + (k^4 + 4B^2 k^2)
        self._poly = np.array([1.0, 4 * B, 4 * B**2 - 2 * k**2, -4 * B * k**2, k**4 + 4 * B**2 * k**2])
        self.roots = np.roots(self._poly).astype(complex)
        # a root met again (B = 0 makes P = (r^2 - k^2)^2) takes y e^{r y} as its second basis function
        self._power = np.zeros(4, dtype=int)
        for j in range(1, 4):
            for i in range(j):
                if self._power[i] == 0 and abs(self.roots[j] - self.roots[i]) < 1e-6 * max(1.0, abs(self.roots[i])):
                    self.roots[j] = self.roots[i]
                    self._power[j] = 1
                    break
        lam = -2 * B + 1j * self.k_z
        self._lam = lam
        self._c_p = -k * self.sigma / np.polyval(self._poly, lam)  # particular: Im(c_p e^{lam y})
        # free slip at y = 0, 1: Psi = 0 and Psi'' = 0
        M = np.zeros((4, 4), dtype=complex)
        rhs = np.zeros(4, dtype=complex)
        for row, (y, order) in enumerate([(0.0, 0), (0.0, 2), (1.0, 0), (1.0, 2)]):
            M[row] = self._basis(np.array([y]), order)[0]
            rhs[row] = -(self._c_p * lam**order * np.exp(lam * y)).imag
        self._a = np.linalg.solve(M, rhs)

    def _basis(self, y, order):
        """(n, 4) ``d^order/dy^order`` of the basis ``y^m e^{r y}`` (m = 0, or 1 for a repeated root)."""
        r, m = self.roots, self._power
        e = np.exp(np.outer(y, r))
        # d^n (y e^{ry}) = (r^n y + n r^(n-1)) e^{ry}
        lead = r**order
        extra = order * r ** max(order - 1, 0) if order else np.zeros(4)
        return e * np.where(m == 1, lead * y[:, None] + extra, lead)

    def psi(self, y, order: int = 0) -> np.ndarray:
        """``d^order Psi / dy^order`` at heights ``y`` (n,)."""
        y = np.asarray(y, dtype=float)
        hom = self._basis(y, order) @ self._a
        part = (self._c_p * self._lam**order * np.exp(self._lam * y)).imag
        return hom.real + part

    def _T(self, y, order=0):
        """``d^order T / dy^order``, ``T = eta (Psi'' + k^2 Psi)``, for order 0 or 1."""
        eta = np.exp(2 * self.B * y)
        g = self.psi(y, 2) + self.k**2 * self.psi(y, 0)
        if order == 0:
            return eta * g
        return eta * (2 * self.B * g + self.psi(y, 3) + self.k**2 * self.psi(y, 1))

    def viscosity(self, xy, region=None):
        self.no_regions(region)
        return np.exp(2 * self.B * as_points(xy)[:, 1])

    def body_force(self, xy):
        xy = as_points(xy)
        f = np.zeros_like(xy)
        f[:, 1] = self.sigma * np.sin(self.k_z * xy[:, 1]) * np.cos(self.k * xy[:, 0])
        return f

    def velocity(self, xy, region=None):
        self.no_regions(region)
        xy = as_points(xy)
        x, y = xy[:, 0], xy[:, 1]
        return np.column_stack([self.psi(y, 1) * np.sin(self.k * x), -self.k * self.psi(y, 0) * np.cos(self.k * x)])

    def pressure(self, xy, region=None):
        self.no_regions(region)
        xy = as_points(xy)
        x, y = xy[:, 0], xy[:, 1]
        eta = np.exp(2 * self.B * y)
        return (2 * self.k * eta * self.psi(y, 1) - self._T(y, 1) / self.k) * np.cos(self.k * x)

    def fields(self, xy, region=None):
        """(n, 6) ``vx, vy, p, tau_xx, tau_yy, tau_xy``, with the exponentials of Psi computed once."""
        self.no_regions(region)
        xy = as_points(xy)
        x, y = xy[:, 0], xy[:, 1]
        E = np.exp(np.outer(y, self.roots))
        part = self._c_p * np.exp(self._lam * y)
        P = []
        for order in range(4):
            r, m = self.roots, self._power
            lead = r**order
            extra = order * r ** max(order - 1, 0) if order else np.zeros(4)
            basis = E * np.where(m == 1, lead * y[:, None] + extra, lead)
            P.append((basis @ self._a).real + (part * self._lam**order).imag)
        P0, P1, P2, P3 = P
        k, eta = self.k, np.exp(2 * self.B * y)
        ck, sk = np.cos(k * x), np.sin(k * x)
        g = P2 + k**2 * P0
        dT = eta * (2 * self.B * g + P3 + k**2 * P1)
        out = np.empty((len(x), 6))
        out[:, 0] = P1 * sk
        out[:, 1] = -k * P0 * ck
        out[:, 2] = (2 * k * eta * P1 - dT / k) * ck
        out[:, 3] = 2 * eta * k * P1 * ck
        out[:, 4] = -out[:, 3]
        out[:, 5] = eta * g * sk
        return out

    def strain_rate(self, xy, region=None):
        self.no_regions(region)
        xy = as_points(xy)
        x, y = xy[:, 0], xy[:, 1]
        e = np.empty((len(xy), 2, 2))
        exx = self.k * self.psi(y, 1) * np.cos(self.k * x)
        exy = 0.5 * (self.psi(y, 2) + self.k**2 * self.psi(y, 0)) * np.sin(self.k * x)
        e[:, 0, 0], e[:, 1, 1] = exx, -exx
        e[:, 0, 1] = e[:, 1, 0] = exy
        return e
