"""A straight step fitted to the particles' shares where a box side cuts the smoothing window off.

Away from the sides the smoothed share of a straight interface is a smoothed step whose half level lies on
the interface. Where a side cuts the window off, neither the plain smoothing (the window padded by repeated
bins) nor a least-squares plane over what is left of it (:func:`picfem.mesh.fit.share_grid`'s ``"linear"``)
keeps it there: the two layers at 30 degrees at N = 133 crossed the bottom side 0.43 cells from the true
crossing with the plane and its curvature correction, whose curvature the cut-off window bends too.

Here each bin within two smoothing widths of a side (:data:`STEP_REACH`), near an interface, gets a straight
step fitted to the raw shares over a window of 2.5 widths (:data:`STEP_WINDOW`), cut off by the side, with
the smoothing's Gaussian and the bins' weights, by damped Gauss-Newton in the line's
angle and offset ``c`` from the bin, from the plane's line: first the smoothed step ``Phi((n . x - c) / s)``
with ``s`` narrowed from two bins to the bins' own width, then each bin's exact share on the line's side (a
smoothed step there put SolCx's vertical interface, a quarter bin from a bin's centre, 0.025 cells off
through the sides' windows, against the plane's 0.008).
The bin's share is then the smoothed step's at its centre, ``Phi(-c / s)``, ``s^2 = sigma^2 + 1/12``: the
value a whole window would give a straight interface, so the two meet without a seam where the fits stop. A
window the step does not fit (a corner, two interfaces, a sliver of one) keeps the plane. Of two materials
only the second's step is fitted: the first takes what it leaves (:func:`picfem.cut.scores.particle_scores`).
Between the outermost bins and the side the interpolant carries the last two bins' slope, as before.

Measured and not kept (the two layers at 30 degrees, the largest distance of the reconstructed interface
from the true one, mean over 8 particle layouts, Q1 N = 33 / 75 / 133): the outermost steps' own values one
bin beyond the side for the interpolant, 0.073 / 0.049 / 0.063 cells against 0.068 / 0.048 / 0.064 (with the
smoothed step as the model; and SolCx's vertical interface 0.045 cells off at the bottom, Q1 N = 133, where
the slope keeps it within 0.01); windows 1.5, 2 and 3 times as wide, 0.063 / 0.045 / 0.060, 0.063 / 0.045 /
0.059 and 0.060 / 0.044 / 0.059 against 0.065 / 0.048 / 0.065.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.special import ndtr

__all__ = ["WallSteps", "wall_steps", "near_sides"]

#: The bins fitted: those whose share lies between this and one minus it (the half level's neighbours; the
#: bins beyond hold the interpolant's zero no nearer: 0.05 and 0.02 alike, 0.1 not).
STEP_SHARE = 0.05
#: The bins fitted lie within this many smoothing widths of a side (the plane's window, 3 widths, is cut off
#: further in, but by its faint tail: 2 widths and 3 put the two layers at 30 degrees as near, 1.5 not), and
#: each fit's window reaches this many (2.5 and 3 alike, 2 not; a fit costs the window's area).
STEP_REACH, STEP_WINDOW = 2.0, 2.5
#: A window keeps the plane where the step leaves more than this fraction of the shares' weighted variance.
STEP_RESIDUAL = 0.1
#: Gauss-Newton steps while the step narrows from two bins to the bins' own width, and after.
_NARROWING, _FINAL = 8, 4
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


def wall_steps(ones: np.ndarray, counts: np.ndarray, share: np.ndarray, sigma: float, periodic_x: bool, *,
               refine: int = 1, sigma_out: float | None = None, reach: int | None = None) -> WallSteps:
    """The steps fitted where a (non-periodic) side cuts a bin's window off (see the module).

    Parameters
    ----------
    ones, counts : (ny, nx) ndarray
        The weight of the material's particles and of all particles per bin
        (:func:`picfem.mesh.fit.binned_shares`).
    share : (ny, nx) ndarray
        The smoothed share (the plane's, :func:`picfem.mesh.fit.share_grid` with ``walls="linear"``).
    sigma : float
        The smoothing width, in bins (its window reaches ``3 sigma``; each fit's, :data:`STEP_WINDOW` widths).
    periodic_x : bool
        Whether the box is periodic in x (only the top and bottom then cut windows off).
    refine, sigma_out : int, float
        The result on ``refine`` bins per bin and axis, smoothed as by ``sigma_out`` of those bins (default
        ``sigma``): each fine bin takes its bin's step.
    reach : int, optional
        Fit only the bins this close to a side (default: :data:`STEP_REACH` widths).
    """
    ny, nx = share.shape
    R = int(np.ceil(3.0 * sigma))
    near = int(np.ceil(STEP_REACH * sigma)) if reach is None else min(R, int(reach))
    ty, tx = np.nonzero(near_sides(share.shape, near, periodic_x) & (share > STEP_SHARE) & (share < 1.0 - STEP_SHARE))
    rf = int(refine)
    out = np.repeat(np.repeat(share, rf, axis=0), rf, axis=1) if rf > 1 else share.copy()
    fitted = np.zeros(out.shape, dtype=bool)
    if len(ty) == 0 or ny < 2 or nx < 2:
        return WallSteps(out, fitted)
    Rw = int(np.ceil(STEP_WINDOW * sigma))
    oy, ox = (o.ravel().astype(float) for o in np.mgrid[-Rw:Rw + 1, -Rw:Rw + 1])
    keep = ox**2 + oy**2 <= (STEP_WINDOW * sigma) ** 2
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
    m0 = np.maximum(W.sum(1), 1e-300)
    mean = (W * r).sum(1) / m0
    var = (W * (r - mean[:, None]) ** 2).sum(1) / m0
    rel = (W * (r - _step_model(theta, off, ox, oy, None)[0]) ** 2).sum(1) / m0 / np.maximum(var, 1e-300)
    ok = (rel < STEP_RESIDUAL) & (np.abs(off) <= R) & np.isfinite(off) & np.isfinite(theta)
    so = sigma if sigma_out is None else float(sigma_out)
    s = np.sqrt(so**2 + 1.0 / 12.0)
    sub = (np.arange(rf) + 0.5) / rf - 0.5  # the fine bins' centres about their bin's, in bins
    for j, dy in enumerate(sub):
        for i, dx in enumerate(sub):
            d = np.cos(theta[ok]) * dx + np.sin(theta[ok]) * dy - off[ok]
            out[ty[ok] * rf + j, tx[ok] * rf + i] = ndtr(rf * d / s)
            fitted[ty[ok] * rf + j, tx[ok] * rf + i] = True
    return WallSteps(out, fitted)


def near_sides(shape, reach: int, periodic_x: bool) -> np.ndarray:
    """(ny, nx) the bins within ``reach`` bins of a (non-periodic) side."""
    ny, nx = shape
    iy, ix = np.mgrid[0:ny, 0:nx]
    near = (iy < reach) | (iy >= ny - reach)
    return near if periodic_x else near | (ix < reach) | (ix >= nx - reach)


def _plane_line(W, r, ox, oy):
    """The line ``n . o = c`` (angle of ``n``, ``c``) where the weighted least-squares plane over each window
    is a half: the fit's start."""
    A = np.stack([np.ones_like(ox), ox, oy], -1)
    M = np.einsum("kj,ja,jb->kab", W, A, A) + 1e-12 * np.eye(3) * np.maximum(W.sum(1), 1e-300)[:, None, None]
    p = np.linalg.solve(M, np.einsum("kj,ja,kj->ka", W, A, r)[..., None])[..., 0]
    g = np.maximum(np.hypot(p[:, 1], p[:, 2]), 1e-300)
    return np.arctan2(p[:, 2], p[:, 1]), (0.5 - p[:, 0]) / g


def _fit_step(W, r, ox, oy, theta, off):
    """Damped Gauss-Newton on ``sum W (r - m(o))^2`` in (angle, c), per window; a step is taken only where it
    lowers the sum (else the damping grows). ``m`` is first the smoothed step ``Phi((n . o - c) / s)``, ``s``
    narrowed from two bins to the bins' width (a sharp start would see only the bins its line crosses),
    then the share of each bin that the line leaves on its side (:func:`_bin_share`)."""
    lam = np.full(len(theta), 1e-2)
    widths = list(np.geomspace(2.0, _BIN_WIDTH, _NARROWING)) + [None] * _FINAL
    for s in widths:
        m, jc, jt = _step_model(theta, off, ox, oy, s)
        res = r - m
        a11, a12, a22 = (W * jt * jt).sum(1), (W * jt * jc).sum(1), (W * jc * jc).sum(1)
        g1, g2 = (W * jt * res).sum(1), (W * jc * res).sum(1)
        before = (W * res**2).sum(1)
        b11, b22 = a11 * (1.0 + lam) + 1e-12, a22 * (1.0 + lam) + 1e-12
        det = b11 * b22 - a12 * a12
        dth = np.clip((b22 * g1 - a12 * g2) / det, -0.3, 0.3)
        dc = np.clip((b11 * g2 - a12 * g1) / det, -1.0, 1.0)
        after = (W * (r - _step_model(theta + dth, off + dc, ox, oy, s)[0]) ** 2).sum(1)
        better = after <= before
        theta, off = np.where(better, theta + dth, theta), np.where(better, off + dc, off)
        lam = np.where(better, lam / 3.0, lam * 10.0)
    return theta, off


def _step_model(theta, off, ox, oy, s):
    """The model's values at the window's bins and their derivatives in ``c`` and the angle: the smoothed step
    of width ``s`` bins, or with ``s=None`` each bin's share on the line's side."""
    cs, sn = np.cos(theta)[:, None], np.sin(theta)[:, None]
    d = cs * ox[None] + sn * oy[None] - off[:, None]
    along = -sn * ox[None] + cs * oy[None]
    if s is not None:
        dens = np.exp(-0.5 * (d / s) ** 2) / (np.sqrt(2.0 * np.pi) * s)
        return ndtr(d / s), -dens, dens * along
    m, dens = _bin_share(d, np.abs(cs), np.abs(sn))
    # (the angle also turns each bin under the line, a term left out: Gauss-Newton's fixed point, where the
    # residual vanishes for shares the model reproduces, is the same, and one evaluation costs half of three)
    return m, -dens, dens * along


def _bin_share(d, a, b):
    """The share of a unit bin on the positive side of a line at signed distance ``d`` from its centre whose
    normal has components ``a``, ``b`` (absolute): the distribution of the bin's projection on the normal, two
    uniform widths ``a`` and ``b`` added (a trapezoid), and its density."""
    a, b = np.maximum(a, b), np.maximum(np.minimum(a, b), 1e-9)
    p, q = 0.5 * (a + b), 0.5 * (a - b)
    x = np.abs(d)
    dens = np.where(x <= q, 1.0 / a, np.clip(p - x, 0.0, None) / (a * b))
    upper = np.where(x <= q, 0.5 + x / a, 1.0 - np.clip(p - x, 0.0, None) ** 2 / (2.0 * a * b))  # F(|d|)
    return np.where(d >= 0, upper, 1.0 - upper), dens
