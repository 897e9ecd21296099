"""Each material's score at any point, the input of :func:`picfem.cut.cut_geometry`: a point takes the largest.

Two sources: a model's exact shapes (signed distances, for measuring the method apart from its
reconstruction), and the particles (the method as it runs: the smoothed share of each material).
"""

from __future__ import annotations

import numpy as np

from .walls import near_sides, wall_steps

__all__ = ["region_scores", "particle_scores"]


def region_scores(regions, bounds, n_materials: int):
    """Scores from exact shapes: each shaped material's signed distance to its interface (positive inside).

    ``regions``: ``(material, shape)`` pairs, a Shapely polygon or a disc (``centre``, ``radius``), later
    ones painted over earlier ones (a shape keeps what later ones leave of it); materials without a shape
    fill the rest (background), their score minus the largest shaped one. The box's sides are no
    interface: distances are to the part of a polygon's boundary inside the box.
    """
    import shapely

    xmin, xmax, ymin, ymax = bounds
    box = shapely.box(xmin, ymin, xmax, ymax)
    sides = box.exterior.buffer(1e-9 * max(xmax - xmin, ymax - ymin))
    regions = list(regions)
    # a shape painted over by later ones keeps only what they leave (a disc, exact while nothing covers it)
    shapes = [_polygon(shape) if any(_overlaps(shape, later) for _, later in regions[i + 1:]) else shape
              for i, (_, shape) in enumerate(regions)]
    for i in range(len(shapes)):
        later = [_polygon(sh) for _, sh in regions[i + 1:] if _overlaps(regions[i][1], sh)]
        if later:
            shapes[i] = shapely.difference(shapes[i], shapely.union_all(later))
    shaped = []
    for (material, _), shape in zip(regions, shapes):
        if hasattr(shape, "radius"):
            shaped.append((int(material), ("disc", np.asarray(shape.centre, dtype=float), float(shape.radius))))
        else:
            shape = shapely.intersection(shape, box)
            interface = _extended(shapely.line_merge(shapely.difference(shape.boundary, sides)), sides,
                                  2.0 * np.hypot(xmax - xmin, ymax - ymin))
            shapely.prepare(shape)
            shaped.append((int(material), ("polygon", shape, interface)))
    has_shape = {m for m, _ in shaped}
    background = [m for m in range(n_materials) if m not in has_shape]

    def scores(points):
        points = np.asarray(points, dtype=float)
        S = np.full((len(points), n_materials), -np.inf)
        for m, (kind, a, b) in shaped:
            if kind == "disc":
                s = b - np.hypot(points[:, 0] - a[0], points[:, 1] - a[1])
            else:
                inside = shapely.intersects_xy(a, points[:, 0], points[:, 1])  # the box's sides count as inside
                d = shapely.distance(b, shapely.points(points)) if not b.is_empty else np.full(len(points), np.inf)
                s = np.where(inside, d, -d)
            S[:, m] = np.maximum(S[:, m], s)
        if background:
            rest = -np.max(np.where(np.isfinite(S), S, -np.inf), axis=1) if has_shape else np.zeros(len(points))
            for m in background:
                S[:, m] = rest
        return S

    return scores


def _polygon(shape):
    """A Shapely shape of a region: a disc as a polygon of 512 sides (for painting over)."""
    import shapely

    if hasattr(shape, "radius"):
        return shapely.Point(*shape.centre).buffer(float(shape.radius), quad_segs=128)
    return shape


def _overlaps(a, b) -> bool:
    import shapely

    return bool(shapely.intersection(_polygon(a), _polygon(b)).area > 0)


def _extended(lines, sides, length):
    """The interface's lines, each end on the box's sides carried on straight beyond it by ``length``: the
    distance inside the box is then the distance to the line, not to its end (whose cone would bend the
    zero level of an interpolated distance where the interface meets a side)."""
    import shapely

    parts = list(getattr(lines, "geoms", [lines])) if not lines.is_empty else []
    out = []
    for line in parts:
        xy = np.asarray(line.coords, dtype=float)
        if len(xy) < 2:
            continue
        for end, nxt in ((0, 1), (-1, -2)):
            if shapely.intersects(sides, shapely.Point(xy[end])):
                d = xy[end] - xy[nxt]
                d /= max(np.hypot(*d), 1e-300)
                if end == 0:
                    xy = np.vstack([xy[0] + length * d, xy])
                else:
                    xy = np.vstack([xy, xy[-1] + length * d])
        out.append(shapely.LineString(xy))
    return shapely.MultiLineString(out) if out else lines


#: The curvature's extra smoothing, in smoothing widths.
CURVATURE_SMOOTHING = 1.0


#: Bins per cell and axis of the fine reconstruction, for a material the smoothing would erase.
FINE_BINS = 4
#: The fine reconstruction's smoothing widths, in its bins, tried in turn: the first that keeps every
#: material's area (at least :data:`FINE_KEPT_SHARE` of its particles' share, on 2 x 2 samples per bin) is
#: taken, else the last; a material the first loses (below KEPT_SHARE) is refused.
FINE_SIGMAS = (1.0, 0.75, 0.5)
FINE_KEPT_SHARE = 0.98
#: A material whose reconstructed area is below this share of the particles' is thinner than the smoothing.
KEPT_SHARE = 0.5


class ReconstructionError(ValueError):
    """The particles carry a material that the reconstruction cannot represent (thinner than it resolves)."""


def particle_scores(mesh, positions, material, n_materials: int, *, sigma: float | None = None, weights=None,
                    curvature: bool = True, report: dict | None = None):
    """Scores from particles: each material's smoothed share (:func:`picfem.mesh.fit.share_grid`).

    Smoothing a curved region's indicator moves its half level towards the centre of curvature by
    ``s^2 kappa / 2``, ``s^2 = (sigma^2 + 1/4) h^2`` the variance of the smoothing, the binning and the
    bilinear interpolation together (as ``Fitted``'s closed fit); with ``curvature`` each share is corrected
    by ``s^2 kappa |grad f| / 2``, ``kappa = -div(grad f / |grad f|)`` from the smoothed field itself. Along
    straight stretches the share smoothed six times as wide (corrected alike) takes over: whole where its own
    radius of curvature exceeds six of its widths, blended in below that, and only where its half level lies
    within :data:`AGREE_CELLS` of the ordinary one's (:func:`_agreement`: a layer thinner than the wide
    smoothing, which it would thin, and a corner, which it would round, keep the ordinary width). The
    particles' noise then averages out further along the interface (simple shear, members 0.2 / 0.45 / 0.8
    outside the studies', mean a cell away at N = 133: 0.0018 three times as wide, 0.0007 six times, 0.00025
    twelve times; Q2, N = 67: 0.0017, 0.0012, 0.0016).

    Where a box side cuts the smoothing window off, each material's share near an interface is a straight
    step fitted to the particles' shares over what is left of the window (:mod:`picfem.cut.walls`), and
    where every material a bin holds but one has its step, that one takes what the others leave (a zone
    thinner than the window between two fitted sides; :func:`_complement`).

    A feature thinner than the smoothing (a weak zone a cell thick) would lose the vote everywhere: where a
    material's reconstructed area falls below half its particles' share of the box, every material is
    reconstructed again on bins of a quarter cell, smoothed over one such bin, or over 0.75 or 0.5 of one
    where the wider smoothing keeps less than 98 % of a material's share: smoothing thins a zone a couple
    of bins thick (the paper's zone at 134 x 34 cells, member 0.37, kept 83 % of its area over one bin and
    98 % over half a bin, and its error a cell away fell from 318 to 16). A material that one bin's
    smoothing loses is refused all the same (kept by a narrower one, it is a string of particles, and the
    run is worse than Element's). The fine shares are then smoothed along their interfaces over
    :data:`ALONG_BINS` bins (:func:`_along_interface`; on the arc of the structure tensor's direction and its
    turning, weighted by its coherence): one bin's smoothing leaves a zone's edges wandering by a tenth of a cell from bin to bin, and
    with the zone's slip (thickness over viscosity) the stress in the matrix beside it (the paper's zone, Q2,
    134 x 33 cells, on ten members of no study's: a cell away, median 3.3 -> 2.0, the worst 152 -> 3.3; RMS
    τxy about halved; Q1 at 266 x 66, mean 0.38 -> 0.29). Along the sides, within the fine smoothing's
    reach, the fine bins take the
    steps fitted on the ordinary bins (the paper's zone, member 0.1, at 266 x 66 cells: a cell away 17.1
    with the fine bins' padding, 1.8 with the steps). ``report`` (a dict) then gets ``"bins_per_cell": 4``,
    the materials that needed it and the ``"fine_smoothing"`` taken.

    Raises
    ------
    ReconstructionError
        For a material that even the fine reconstruction loses, naming it and where its particles are.
    """
    from ..mesh.fit import default_sigma

    sig = default_sigma(mesh) if sigma is None else float(sigma)
    w = np.ones(len(positions)) if weights is None else np.asarray(weights, dtype=float)
    share = np.bincount(material, weights=w, minlength=n_materials) / w.sum()
    fields = _share_fields(mesh, positions, material, n_materials, sig, weights, curvature, 1)
    lost = _lost(fields, share)
    bins = 1
    fine = None
    if lost:
        bins, fine = FINE_BINS, FINE_SIGMAS[0]
        fields = _share_fields(mesh, positions, material, n_materials, fine, weights, False, bins)
        still = _lost(fields, share)  # what even the fine bins lose at their widest smoothing is refused
        if still:
            m = still[0]
            at = positions[material == m].mean(axis=0)
            raise ReconstructionError(
                f"material {m} ({100 * share[m]:.2g} % of the particles, about ({at[0]:.4g}, {at[1]:.4g})) is "
                f"thinner than the Cut scheme's reconstruction resolves (a quarter cell): use more cells")
        for narrower in FINE_SIGMAS[1:]:
            if np.all(_won_share(mesh, fields) >= FINE_KEPT_SHARE * share):
                break
            fine = narrower
            fields = _share_fields(mesh, positions, material, n_materials, fine, weights, False, bins)
    if report is not None:
        report["bins_per_cell"] = bins
        report["thin_materials"] = lost
        report["fine_smoothing"] = fine

    def scores(points):
        return np.column_stack([f(points) for f in fields])

    return scores


def _share_fields(mesh, positions, material, n_materials, sigma, weights, curvature, bins):
    from ..mesh.fit import binned_shares, default_sigma, grid_interpolant, share_grid

    dx, dy = mesh.cell_size
    grids, fits, coarse_bins = [], [], []
    coarse = sigma if bins == 1 else default_sigma(mesh)
    for m in range(n_materials):
        # where a side cuts the window off, the least-squares plane and, near an interface, a straight step
        # fitted to the shares (:mod:`picfem.cut.walls`); the plane not on the fine bins, where a zone a few
        # bins thick is no plane (the paper's zone at 266 x 66 cells: a cell away 5.6 with the padding, 6.6
        # with the plane)
        binned = binned_shares(mesh, positions, material, m, weights=weights)  # (ones, counts) per cell
        fine = binned if bins == 1 else binned_shares(mesh, positions, material, m, weights=weights, refine=bins)
        f = share_grid(mesh, positions, material, m, sigma=sigma, weights=weights, refine=bins,
                       walls="linear" if bins == 1 else "nearest", binned=fine)
        coarse_bins.append(binned)
        if n_materials == 2 and m == 0:  # two materials: the first takes what the second's steps leave
            grids.append(f)
            fits.append(np.zeros(f.shape, dtype=bool))
            continue
        plane = f if bins == 1 else share_grid(mesh, positions, material, m, sigma=coarse, weights=weights,
                                               walls="linear", binned=binned)
        ones, counts = binned
        # (the fine bins' own window reaches 3 sigma of them: only there is the side in the way)
        fine_reach = int(np.ceil(3.0 * sigma))
        steps = wall_steps(ones, counts, plane, coarse, mesh.periodic_x, refine=bins, sigma_out=sigma,
                           reach=None if bins == 1 else -(-fine_reach // bins))
        fitted = steps.fitted
        if bins > 1:
            fitted = fitted & near_sides(f.shape, fine_reach, mesh.periodic_x)
        grids.append(np.where(fitted, steps.share, f))
        fits.append(fitted)
    _complement(grids, fits)
    out = []
    for m in range(n_materials):
        f, fitted = grids[m], fits[m]
        if curvature and f.shape[0] > 2 and f.shape[1] > 2:
            shift = _curvature_shift(f, dx / bins, dy / bins, sigma)
            f = f + np.where(fitted, 0.0, shift)
            if bins == 1:  # straight stretches: six times the smoothing, where the curvature allows it
                wide = WIDE_SMOOTHING * sigma
                # (with the bins along the sides repeated: the wide window, cut off by a side, would bend a step
                # far from it under the plane's fit; where it meets a side, the agreement below keeps it off)
                fw = share_grid(mesh, positions, material, m, sigma=wide, weights=weights, binned=coarse_bins[m])
                fw = fw + _curvature_shift(fw, dx, dy, wide)
                # the bend judged on the wide field itself (the ordinary field's noisy curvature switched between
                # the two along a straight interface, and the switching put slopes into it), and the wide field
                # used only where its interface agrees with the ordinary one's
                w = np.clip(1.0 - np.abs(_curvature(fw, dx, dy, wide)) * WIDE_RADII * wide * max(dx, dy), 0.0, 1.0)
                w = w * _agreement(f, fw, sigma, wide)
                f = w * fw + (1.0 - w) * f
        if bins > 1 and ALONG_BINS > 0:
            f = _along_interface(f, fitted, dx / bins, dy / bins, ALONG_BINS, ALONG_RHO)
        out.append(grid_interpolant(mesh, f, edge="linear" if bins == 1 else "nearest"))
    return out


#: The fine reconstruction's smoothing along the interface (in its bins; 0: none), and the window (bins) of the
#: structure tensor that gives the interface's direction.
ALONG_BINS = 8.0
ALONG_RHO = 4.0
#: The window (bins) of the structure tensor whose direction's turning bends the samples onto the arc: over 8
#: bins its noise bent the samples off a straight zone (ten members of the paper's zone, Q2, 134 x 33: mean a
#: cell away 2.07 against 1.98 over 32 bins, a ring's edges the same).
ALONG_TURN_RHO = 32.0


def _along_interface(f, keep, dxb, dyb, sigma_t, rho):
    """(ny, nx) the fine share ``f`` smoothed along its interfaces: a Gaussian of ``sigma_t`` bins along the
    direction the structure tensor (``grad f grad f^T`` smoothed over ``rho`` bins) gives, bent by the
    direction's turning along it (from the tensor over :data:`ALONG_TURN_RHO` bins: the samples on the arc of
    the interface's curvature), cubic splines
    between the bins, weighted by the tensor's coherence (1 along a straight interface, 0 where no one
    direction holds: a tip, a junction, a corner). Only where the share is not flat (within two bins of a bin
    strictly between 0 and 1), and the bins in ``keep`` (the sides' fitted steps) unchanged. Across a zone a
    couple of bins thick the profile is left as it is, and along it the particles' noise averages out. On
    the tangent alone a ring two bins thick, 40 bins in radius, moved 0.2-0.7 bins inwards and thinned by a
    fifth (at 20 bins it was all but lost); on the arc its edges stay within 0.25 bins."""
    from scipy.ndimage import gaussian_filter, map_coordinates, maximum_filter, spline_filter

    at = np.nonzero(maximum_filter((f > 1e-3) & (f < 1.0 - 1e-3), size=5) & ~keep)
    if len(at[0]) == 0:
        return f
    gy, gx = np.gradient(f, dyb, dxb)
    products = (gx * gx, gx * gy, gy * gy)
    jxx, jxy, jyy = (gaussian_filter(g, rho, mode="nearest")[at] for g in products)
    normal = 0.5 * np.arctan2(2.0 * jxy, jxx - jyy)
    tx, ty = -np.sin(normal), np.cos(normal)  # the tangent; the normal is (ty, -tx)
    # the direction's turning along the interface, d(normal)/ds, from the doubled angle (no jump at pi), of the
    # wider tensor: the narrower one's noise bends the arc
    wxx, wxy, wyy = (gaussian_filter(g, ALONG_TURN_RHO, mode="nearest") for g in products)
    turned = 0.5 * np.arctan2(2.0 * wxy, wxx - wyy)
    c2, s2 = np.cos(2.0 * turned), np.sin(2.0 * turned)
    c2y, c2x = np.gradient(c2, dyb, dxb)
    s2y, s2x = np.gradient(s2, dyb, dxb)
    kappa = 0.5 * (c2[at] * (s2x[at] * tx + s2y[at] * ty) - s2[at] * (c2x[at] * tx + c2y[at] * ty))
    trace = jxx + jyy
    held = trace > 1e-300
    coherence = np.where(held, np.sqrt((jxx - jyy) ** 2 + 4.0 * jxy**2) / np.where(held, trace, 1.0), 0.0)
    h = min(dxb, dyb)
    k = int(np.ceil(2.0 * sigma_t))
    steps = np.arange(-k, k + 1, dtype=float)
    w = np.exp(-0.5 * (steps / sigma_t) ** 2)
    w /= w.sum()
    coeffs = spline_filter(f, order=3, mode="nearest")
    y0, x0 = at[0].astype(float), at[1].astype(float)
    along = np.zeros(len(y0))
    for sk, wk in zip(steps, w):
        d = sk * h
        bend = -0.5 * kappa * d * d  # along the arc of the interface's curvature, not its tangent
        along += wk * map_coordinates(coeffs, [y0 + (d * ty - bend * tx) / dyb, x0 + (d * tx + bend * ty) / dxb],
                                      order=3, mode="nearest", prefilter=False)
    out = f.copy()
    out[at] = coherence * along + (1.0 - coherence) * f[at]
    return out


def _complement(grids, fits):
    """Where every material but one that a bin holds had its step fitted, that one takes what the others leave
    (a zone thinner than the window, which no step fits, between two fitted sides): in place."""
    G, Fm = np.stack(grids), np.stack(fits)
    held = G > 0.002
    unfitted = held & ~Fm
    one = (unfitted.sum(0) == 1) & Fm.any(0)
    total = G.sum(0)
    for m in range(len(grids)):
        at = one & unfitted[m]
        if at.any():
            grids[m] = np.where(at, np.clip(1.0 - (total - G[m]), 0.0, 1.0), grids[m])
            fits[m] = fits[m] | at  # made of steps: no smoothing's shift to undo


#: The wider smoothing of straight stretches, in smoothing widths, and how many of its widths a radius of
#: curvature must exceed for it to be used whole (below, a blend; a sharper bend keeps the ordinary one).
WIDE_SMOOTHING = 6.0
WIDE_RADII = 6.0


#: How far (cells) the wide smoothing's half level may lie from the ordinary one's for the wide one to be used.
AGREE_CELLS = 0.1


def _agreement(f, fw, sigma, wide):
    """(ny, nx) 1 where the wide field's half level lies within :data:`AGREE_CELLS` of the ordinary one's
    (falling to 0 at twice that), 0 within a wide width of where it does not (a layer it thins, a corner it
    rounds, a feature it loses), blended over a wide width. Each field's distance to its half level, in
    cells, from its smoothed-step profile, ``sqrt(2 s^2) erfinv(2 f - 1)``, ``s^2`` the smoothing's variance
    with the binning's."""
    from scipy.ndimage import gaussian_filter, minimum_filter
    from scipy.special import erfinv

    dn = np.sqrt(2.0 * (sigma**2 + 0.25)) * erfinv(np.clip(2.0 * f - 1.0, -0.999, 0.999))
    dw = np.sqrt(2.0 * (wide**2 + 0.25)) * erfinv(np.clip(2.0 * fw - 1.0, -0.999, 0.999))
    near = (np.abs(f - 0.5) < 0.45) & (np.abs(fw - 0.5) < 0.45)  # both fields within their profiles
    a = np.where(near, np.clip(2.0 - np.abs(dn - dw) / AGREE_CELLS, 0.0, 1.0), 1.0)
    size = 2 * int(np.ceil(wide)) + 1
    return np.clip(gaussian_filter(minimum_filter(a, size=size, mode="nearest"), wide, mode="nearest"), 0.0, 1.0)


def _curvature(f, dx, dy, sigma):
    """``-div(grad f / |grad f|)`` of the field smoothed once more by ``sigma`` bins."""
    from scipy.ndimage import gaussian_filter

    fs = gaussian_filter(f, sigma * CURVATURE_SMOOTHING, mode="nearest", truncate=3.0)
    gy, gx = np.gradient(fs, dy, dx)
    gmag = np.hypot(gx, gy)
    gt = 1e-12 * max(float(gmag.max()), 1e-300)
    return -(np.gradient(gx / np.maximum(gmag, gt), dx, axis=1) + np.gradient(gy / np.maximum(gmag, gt), dy, axis=0))


def _lost(fields, share) -> list:
    """The materials carried by particles whose won area (on the fields' own bins) is below KEPT_SHARE of
    their particles' share."""
    won = np.argmax(np.stack([f.grid for f in fields]), axis=0)
    area = np.bincount(won.ravel(), minlength=len(fields)) / won.size
    return [int(m) for m in np.nonzero((share > 0) & (area < KEPT_SHARE * share))[0]]


def _won_share(mesh, fields, sub: int = 2) -> np.ndarray:
    """(n_materials,) each material's share of the box where its interpolated score leads, on ``sub x sub``
    samples per bin (nearer the cut geometry's areas than the bin centres, which miss a thin zone's
    thinning by the interpolation)."""
    ny, nx = fields[0].grid.shape
    xmin, xmax, ymin, ymax = mesh.bounds
    xs = xmin + (np.arange(nx * sub) + 0.5) * (xmax - xmin) / (nx * sub)
    ys = ymin + (np.arange(ny * sub) + 0.5) * (ymax - ymin) / (ny * sub)
    X, Y = np.meshgrid(xs, ys)
    pts = np.column_stack([X.ravel(), Y.ravel()])
    won = np.argmax(np.stack([f(pts) for f in fields]), axis=0)
    return np.bincount(won, minlength=len(fields)) / len(won)


#: The curvature the correction takes is at most one over this many smoothing widths. Measured on a disc of
#: radius 0.33 about (0.11, -0.07) (no study's member), Q1, 32 particles per cell, the mean radial offset of
#: the reconstructed circle (cells) at R = 2.8 / 3.5 / 4.1 / 5.1 / 10 cells: -0.158 / -0.098 / -0.062 /
#: -0.024 / -0.010 with 3 widths (the cap held the correction back wherever R < 3 widths), -0.058 / -0.041 /
#: -0.036 / -0.021 / -0.010 with 1.5, and with 1 as with 1.5.
CURVATURE_CAP_WIDTHS = 1.5


def _curvature_shift(f, dx, dy, sigma):
    """``s^2 kappa |grad f| / 2`` on the grid (see :func:`particle_scores`); the curvature from the field
    smoothed once more by the same width (a second derivative of the particles' noise would otherwise
    put wiggles into a straight interface), and no larger than one over :data:`CURVATURE_CAP_WIDTHS`
    smoothing widths."""
    fy, fx = np.gradient(f, dy, dx)
    kappa = _curvature(f, dx, dy, sigma)
    cap = 1.0 / (CURVATURE_CAP_WIDTHS * sigma * max(dx, dy))
    kappa = np.clip(kappa, -cap, cap)
    mag = np.hypot(fx, fy)
    s2 = (sigma**2 + 0.25) * dx * dy
    return 0.5 * s2 * kappa * mag
