"""SolCx: buoyancy-driven flow over a vertical viscosity jump (Zhong 1996).

Derivation
----------
Free slip on the unit square, ``f = (0, sin(pi y) cos(pi x))`` and
``eta = eta_a`` for ``x < x_c``, ``eta_b`` beyond. Take the stream function
``psi = sin(pi y) Psi(x)``, ``v = (d psi / dy, -d psi / dx)``. The curl of the
momentum equation in a layer of constant ``eta`` gives

    eta (Psi'''' - 2 pi^2 Psi'' + pi^4 Psi) = -pi sin(pi x),

so ``Psi = (a + b s) e^{pi s} + (c + d s) e^{-pi s} - sin(pi x) / (4 pi^3 eta)``
with ``s = x - x_c``, four constants per layer. Then

    vx = pi cos(pi y) Psi,             vy = -sin(pi y) Psi',
    p  = cos(pi y) [eta (Psi''' - pi^2 Psi') - cos(pi x)] / pi,
    edot_xx = pi cos(pi y) Psi',       edot_xy = -sin(pi y) (Psi'' + pi^2 Psi) / 2.

The y-momentum equation fixes ``p`` up to a constant per layer; continuity
of the total normal stress makes it one constant, and zero mean makes it 0.
The eight constants follow from free slip (``Psi = Psi'' = 0`` at x = 0, 1)
and continuity at ``x_c`` of ``vx`` (Psi), ``vy`` (Psi'), ``tau_xy``
(``eta (Psi'' + pi^2 Psi)``) and ``sigma_xx = -p + tau_xx``
(``eta (Psi''' - 3 pi^2 Psi')``), an 8 x 8 linear system solved once.
"""

from __future__ import annotations

import numpy as np

from .base import ExactSolution, as_points

__all__ = ["SolCx"]

PI = np.pi


def _homogeneous(s: np.ndarray, k: int) -> np.ndarray:
    """k-th derivatives of e^{pi s}, s e^{pi s}, e^{-pi s}, s e^{-pi s}: (n, 4)."""
    ep, em = np.exp(PI * s), np.exp(-PI * s)
    f1 = PI**k * ep
    f2 = ep * (PI**k * s + k * PI ** (k - 1)) if k else ep * s
    f3 = (-PI) ** k * em
    f4 = em * ((-PI) ** k * s + k * (-PI) ** (k - 1)) if k else em * s
    return np.stack([f1, f2, f3, f4], axis=-1)


def _particular(x: np.ndarray, k: int, eta: float) -> np.ndarray:
    return -(PI**k) * np.sin(PI * x + k * PI / 2) / (4 * PI**3 * eta)


class SolCx(ExactSolution):
    """SolCx with ``eta_a`` left of ``x_c`` and ``eta_b`` right of it.

    Parameters
    ----------
    eta_a, eta_b : float
        Viscosities left and right of the interface.
    x_c : float
        Interface position, inside (0, 1).
    """

    bounds = (0.0, 1.0, 0.0, 1.0)

    def __init__(self, eta_a: float = 1.0, eta_b: float = 1e3, x_c: float = 0.5):
        for name, v in (("eta_a", eta_a), ("eta_b", eta_b)):
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be positive and finite, got {v!r}")
        if not (np.isfinite(x_c) and 0.0 < x_c < 1.0):
            raise ValueError(f"interface x_c must lie inside the domain (0, 1), got {x_c!r}")
        self.eta_a, self.eta_b, self.x_c = float(eta_a), float(eta_b), float(x_c)
        self._coef = self._solve_constants()

    def _solve_constants(self) -> np.ndarray:
        xc, ea, eb = self.x_c, self.eta_a, self.eta_b
        M = np.zeros((8, 8))
        r = np.zeros(8)
        s0, s1, z = np.array([-xc]), np.array([1.0 - xc]), np.array([0.0])
        h = {(s, k): _homogeneous(v, k)[0] for s, v in (("0", s0), ("1", s1), ("c", z)) for k in range(4)}
        pa = {(x, k): _particular(np.array([x]), k, ea)[0] for x in (0.0, xc) for k in range(4)}
        pb = {(x, k): _particular(np.array([x]), k, eb)[0] for x in (1.0, xc) for k in range(4)}
        # free slip at x = 0 (left layer) and x = 1 (right layer)
        M[0, :4], r[0] = h["0", 0], -pa[0.0, 0]
        M[1, :4], r[1] = h["0", 2], -pa[0.0, 2]
        M[2, 4:], r[2] = h["1", 0], -pb[1.0, 0]
        M[3, 4:], r[3] = h["1", 2], -pb[1.0, 2]
        # continuity at x_c: left - right = 0
        M[4, :4], M[4, 4:], r[4] = h["c", 0], -h["c", 0], pb[xc, 0] - pa[xc, 0]
        M[5, :4], M[5, 4:], r[5] = h["c", 1], -h["c", 1], pb[xc, 1] - pa[xc, 1]
        t = h["c", 2] + PI**2 * h["c", 0]
        M[6, :4], M[6, 4:] = ea * t, -eb * t
        r[6] = eb * (pb[xc, 2] + PI**2 * pb[xc, 0]) - ea * (pa[xc, 2] + PI**2 * pa[xc, 0])
        n = h["c", 3] - 3 * PI**2 * h["c", 1]
        M[7, :4], M[7, 4:] = ea * n, -eb * n
        r[7] = eb * (pb[xc, 3] - 3 * PI**2 * pb[xc, 1]) - ea * (pa[xc, 3] - 3 * PI**2 * pa[xc, 1])
        return np.linalg.solve(M, r).reshape(2, 4)

    has_regions = True

    def interface_distance(self, xy):
        return np.abs(as_points(xy)[:, 0] - self.x_c)

    def region(self, xy):
        """1 right of the interface (``x >= x_c``, the model's material 1), 0 left."""
        return (as_points(xy)[:, 0] >= self.x_c).astype(np.int64)

    def _Psi_all(self, xy: np.ndarray, kmax: int = 4, right: np.ndarray | None = None,
                 trig: tuple[np.ndarray, np.ndarray] | None = None) -> list[np.ndarray]:
        """Psi and its derivatives up to order ``kmax - 1`` at the points ``xy`` (n, 2), each by its region.

        With ``A = (a + b s) e^{pi s}``, ``B = b e^{pi s}``, ``C = (c + d s) e^{-pi s}``,
        ``D = d e^{-pi s}`` the k-th derivative of the homogeneous part is
        ``pi^k (A + (-1)^k C) + k pi^(k-1) (B - (-1)^k D)``. ``right``: per point, true (or 1)
        right of the interface; ``trig``: ``(sin pi x, cos pi x)``; each when the caller has them.
        """
        x = np.ascontiguousarray(xy[:, 0])  # NumPy's loops are quicker on contiguous arrays
        if right is None:
            right = self.region(xy) == 1
        side = right.astype(np.intp, copy=False)
        a, b, c, d = (np.take(col, side) for col in self._coef.T)
        s = x - self.x_c
        ep = np.exp(PI * s)
        em = 1.0 / ep
        A, B = ep * (a + b * s), ep * b
        C, D = em * (c + d * s), em * d
        even_h, odd_h = A + C, A - C
        even_b, odd_b = B - D, B + D
        w = np.take(np.array([1.0 / (4 * PI**3 * self.eta_a), 1.0 / (4 * PI**3 * self.eta_b)]), side)
        sin_x, cos_x = (np.sin(PI * x), np.cos(PI * x)) if trig is None else trig
        sn, cs = sin_x * w, cos_x * w
        out = [even_h - sn, PI * (odd_h - cs) + odd_b]
        if kmax > 2:
            out.append(PI**2 * (even_h + sn) + 2 * PI * even_b)
        if kmax > 3:
            out.append(PI**3 * (odd_h + cs) + 3 * PI**2 * odd_b)
        return out[:kmax]

    def fields(self, xy, region=None):
        xy = as_points(xy)
        x, y = np.ascontiguousarray(xy[:, 0]), np.ascontiguousarray(xy[:, 1])
        side = (self.regions_of(xy, region) == 1).astype(np.intp)  # 1 right of the interface
        cos_x = np.cos(PI * x)
        P0, P1, P2, P3 = self._Psi_all(xy, right=side, trig=(np.sin(PI * x), cos_x))
        eta = np.take(np.array([self.eta_a, self.eta_b]), side)
        cy, sy = np.cos(PI * y), np.sin(PI * y)
        out = np.empty((len(x), 6))
        out[:, 0] = PI * cy * P0
        out[:, 1] = -sy * P1
        out[:, 2] = cy * (eta * (P3 - PI**2 * P1) - cos_x) / PI
        out[:, 3] = 2 * eta * PI * cy * P1
        out[:, 4] = -out[:, 3]
        out[:, 5] = -eta * sy * (P2 + PI**2 * P0)
        return out

    def viscosity(self, xy, region=None):
        return np.where(self.regions_of(xy, region) == 1, self.eta_b, self.eta_a)

    def body_force(self, xy):
        xy = as_points(xy)
        f = np.zeros_like(xy)
        f[:, 1] = np.sin(PI * xy[:, 1]) * np.cos(PI * xy[:, 0])
        return f

    def velocity(self, xy, region=None):
        xy = as_points(xy)
        y = xy[:, 1]
        P0, P1 = self._Psi_all(xy, 2, right=self.regions_of(xy, region) == 1)
        return np.column_stack([PI * np.cos(PI * y) * P0, -np.sin(PI * y) * P1])

    def pressure(self, xy, region=None):
        xy = as_points(xy)
        x, y = xy[:, 0], xy[:, 1]
        eta = self.viscosity(xy, region)
        _, P1, _, P3 = self._Psi_all(xy, right=self.regions_of(xy, region) == 1)
        return np.cos(PI * y) * (eta * (P3 - PI**2 * P1) - np.cos(PI * x)) / PI

    def strain_rate(self, xy, region=None):
        xy = as_points(xy)
        y = xy[:, 1]
        e = np.empty((len(xy), 2, 2))
        P0, P1, P2 = self._Psi_all(xy, 3, right=self.regions_of(xy, region) == 1)
        exx = PI * np.cos(PI * y) * P1
        exy = -0.5 * np.sin(PI * y) * (P2 + PI**2 * P0)
        e[:, 0, 0] = exx
        e[:, 1, 1] = -exx
        e[:, 0, 1] = exy
        e[:, 1, 0] = exy
        return e
