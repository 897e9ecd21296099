"""A straight step fitted to the particles' shares where a box side cuts the smoothing window off.

Away from the sides the smoothed share of a straight interface is a smoothed step whose half level lies on
the interface. Where a side cuts the window off, neither the plain smoothing (the window padded by repeated
bins) nor a least-squares plane over what is left of it (:func:`picfem.mesh.fit.share_grid`'s ``"linear"``)
keeps it there: the two layers at 30 degrees at N = 133 crossed the bottom side 0.43 cells from the true
crossing with the plane and its curvature correction, whose curvature the cut-off window bends too.

Here each bin whose window a side cuts off, near an interface, gets the step ``Phi((n . x - c) / s_b)`` (a
line of normal ``n`` at ``c`` from the bin, the bins' own width ``s_b^2 = 1/12``) fitted to the raw
shares over that window, with the smoothing's Gaussian and the bins' weights, by damped Gauss-Newton in
the line's angle and offset from the plane's line, the step narrowed from two bins to ``s_b`` as it goes.
The bin's share is then the smoothed step's at its centre, ``Phi(-c / s)``, ``s^2 = sigma^2 + 1/12``: the
value a whole window would give a straight interface, so the two meet without a seam where the window
becomes whole. A window the step does not fit (a corner, two interfaces, a sliver of one) keeps the plane.
Between the outermost bins and the side the interpolant carries the last two bins' slope, as before: the
outermost steps' own values one bin beyond the side, which their angle's noise moves, put SolCx's vertical
interface 0.045 cells off at the bottom where the slope keeps it within 0.01 (Q1, N = 133), and took the
two layers at 30 degrees no nearer on average over 8 particle layouts (0.073 / 0.049 / 0.063 cells at N = 33
/ 75 / 133, against 0.068 / 0.048 / 0.064).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.special import ndtr

__all__ = ["WallSteps", "wall_steps"]

#: A window keeps the plane where the step leaves more than this fraction of the shares' weighted variance.
STEP_RESIDUAL = 0.1
#: Gauss-Newton steps while the step narrows from two bins to the bins' own width, and after.
_NARROWING, _FINAL = 12, 6
_BIN_WIDTH = np.sqrt(1.0 / 12.0)


@dataclass(frozen=True, eq=False)
class WallSteps:
    """The shares with the fitted steps.

    Attributes
    ----------
    share : (ny, nx) ndarray
        The shares given, the fitted bins' replaced.
    fitted : (ny, nx) ndarray of bool
        The bins whose share is a fitted step's (the curvature correction leaves them: a step fitted over
        the window carries no smoothing's shift to undo).
    """

    share: np.ndarray
    fitted: np.ndarray


def wall_steps(ones: np.ndarray, counts: np.ndarray, share: np.ndarray, sigma: float, periodic_x: bool) -> WallSteps:
    """The steps fitted where a (non-periodic) side cuts a bin's window off (see the module).

    Parameters
    ----------
    ones, counts : (ny, nx) ndarray
        The weight of the material's particles and of all particles per bin
        (:func:`picfem.mesh.fit.binned_shares`).
    share : (ny, nx) ndarray
        The smoothed share (the plane's, :func:`picfem.mesh.fit.share_grid` with ``walls="linear"``).
    sigma : float
        The smoothing width, in bins (the window reaches ``3 sigma``).
    periodic_x : bool
        Whether the box is periodic in x (only the top and bottom then cut windows off).
    """
    ny, nx = share.shape
    R = int(np.ceil(3.0 * sigma))
    iy, ix = np.mgrid[0:ny, 0:nx]
    cut_off = (iy < R) | (iy >= ny - R)
    if not periodic_x:
        cut_off |= (ix < R) | (ix >= nx - R)
    ty, tx = np.nonzero(cut_off & (share > 0.002) & (share < 0.998))
    out = share.copy()
    fitted = np.zeros(share.shape, dtype=bool)
    if len(ty) == 0 or ny < 2 or nx < 2:
        return WallSteps(out, fitted)
    oy, ox = (o.ravel().astype(float) for o in np.mgrid[-R:R + 1, -R:R + 1])
    keep = ox**2 + oy**2 <= (3.0 * sigma) ** 2
    oy, ox = oy[keep], ox[keep]
    Y = ty[:, None] + oy[None].astype(np.int64)
    X = tx[:, None] + ox[None].astype(np.int64)
    inside = (Y >= 0) & (Y < ny)
    if periodic_x:
        X = X % nx
    else:
        inside &= (X >= 0) & (X < nx)
    Yc, Xc = np.clip(Y, 0, ny - 1), np.clip(X, 0, nx - 1)
    c = np.where(inside, counts[Yc, Xc], 0.0)
    r = np.where(c > 0, ones[Yc, Xc] / np.maximum(c, 1e-300), 0.0)
    W = c * np.exp(-(ox**2 + oy**2) / (2.0 * sigma**2))[None]
    theta, off = _plane_line(W, r, ox, oy)
    theta, off = _fit_step(W, r, ox, oy, theta, off)
    t = (np.cos(theta)[:, None] * ox[None] + np.sin(theta)[:, None] * oy[None] - off[:, None]) / _BIN_WIDTH
    m0 = np.maximum(W.sum(1), 1e-300)
    mean = (W * r).sum(1) / m0
    var = (W * (r - mean[:, None]) ** 2).sum(1) / m0
    rel = (W * (r - ndtr(t)) ** 2).sum(1) / m0 / np.maximum(var, 1e-300)
    ok = (rel < STEP_RESIDUAL) & (np.abs(off) <= R) & np.isfinite(off) & np.isfinite(theta)
    s = np.sqrt(sigma**2 + 1.0 / 12.0)
    out[ty[ok], tx[ok]] = ndtr(-off[ok] / s)
    fitted[ty[ok], tx[ok]] = True
    return WallSteps(out, fitted)


def _plane_line(W, r, ox, oy):
    """The line ``n . o = c`` (angle of ``n``, ``c``) where the weighted least-squares plane over each window
    is a half: the fit's start."""
    A = np.stack([np.ones_like(ox), ox, oy], -1)
    M = np.einsum("kj,ja,jb->kab", W, A, A) + 1e-12 * np.eye(3) * np.maximum(W.sum(1), 1e-300)[:, None, None]
    p = np.linalg.solve(M, np.einsum("kj,ja,kj->ka", W, A, r)[..., None])[..., 0]
    g = np.maximum(np.hypot(p[:, 1], p[:, 2]), 1e-300)
    return np.arctan2(p[:, 2], p[:, 1]), (0.5 - p[:, 0]) / g


def _fit_step(W, r, ox, oy, theta, off):
    """Damped Gauss-Newton on ``sum W (r - Phi((n . o - c) / s))^2`` in (angle, c), per window; a step is taken
    only where it lowers the sum (else the damping grows), ``s`` narrowed from two bins to the bins' width."""
    lam = np.full(len(theta), 1e-2)

    def misfit(th, cc, s):
        t = (np.cos(th)[:, None] * ox[None] + np.sin(th)[:, None] * oy[None] - cc[:, None]) / s
        return (W * (r - ndtr(t)) ** 2).sum(1)

    widths = np.concatenate([np.geomspace(2.0, _BIN_WIDTH, _NARROWING), np.full(_FINAL, _BIN_WIDTH)])
    for s in widths:
        cs, sn = np.cos(theta), np.sin(theta)
        t = (cs[:, None] * ox[None] + sn[:, None] * oy[None] - off[:, None]) / s
        res = r - ndtr(t)
        dens = np.exp(-0.5 * t * t) / (np.sqrt(2.0 * np.pi) * s)
        jt = dens * (-sn[:, None] * ox[None] + cs[:, None] * oy[None])  # d model / d angle
        jc = -dens  # d model / d c
        a11, a12, a22 = (W * jt * jt).sum(1), (W * jt * jc).sum(1), (W * jc * jc).sum(1)
        g1, g2 = (W * jt * res).sum(1), (W * jc * res).sum(1)
        before = (W * res**2).sum(1)
        b11, b22 = a11 * (1.0 + lam) + 1e-12, a22 * (1.0 + lam) + 1e-12
        det = b11 * b22 - a12 * a12
        dth = np.clip((b22 * g1 - a12 * g2) / det, -0.3, 0.3)
        dc = np.clip((b11 * g2 - a12 * g1) / det, -1.0, 1.0)
        better = misfit(theta + dth, off + dc, s) <= before
        theta, off = np.where(better, theta + dth, theta), np.where(better, off + dc, off)
        lam = np.where(better, lam / 3.0, lam * 10.0)
    return theta, off
