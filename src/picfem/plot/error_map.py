"""Error maps of a single run, in the style of the paper's Fig. 2, 6 and 13."""

from __future__ import annotations

import numpy as np

from . import save_figure

__all__ = ["plot_error_map", "MAP_FIELDS"]

MAP_FIELDS = ("sxx", "syy", "sxy", "p", "v")
_LABEL = {"sxx": r"$\sigma_{xx}$", "syy": r"$\sigma_{yy}$", "sxy": r"$\sigma_{xy}$", "p": r"$p$", "v": r"$|v|$"}


def _triangulation(mesh):
    import matplotlib.tri as mtri

    c = mesh.cells[:, :4]
    tris = np.concatenate([c[:, [0, 1, 2]], c[:, [0, 2, 3]]])
    return mtri.Triangulation(mesh.nodes[:, 0], mesh.nodes[:, 1], tris)


def error_fields(result, field):
    """Normalised absolute error of ``field`` at the nodes (or per cell for ``p``).

    A stress two-valued on an interface (``--recovery sides``) is measured at
    each cell's own corners, against the exact solution of the cell's material
    region ("cell-nodes").

    Returns
    -------
    values : ndarray
        ``|numerical - exact| / max |exact|``.
    where : {"nodes", "cells", "cell-nodes"}
    """
    sol, exact, mesh = result.solution, result.problem.exact, result.problem.mesh
    if exact is None:
        raise ValueError(f"model {result.problem.model!r} has no exact solution to map errors against")
    if field not in MAP_FIELDS:
        raise ValueError(f"unknown field {field!r}; expected one of {list(MAP_FIELDS)}")
    if field == "p":
        xc = mesh.cell_centres
        ph = sol.cell_pressure()
        pe = exact.pressure(xc)
        scale = np.abs(pe).max()
        if scale <= 1e-14:  # the exact pressure is zero (simple shear): normalise by the largest stress instead
            scale = np.abs(exact.stress(mesh.nodes)).max()
        return np.abs(ph - pe) / max(scale, 1e-300), "cells"
    if field == "v":
        num = np.linalg.norm(sol.node_velocity, axis=1)
        ex = np.linalg.norm(exact.velocity(mesh.nodes), axis=1)
        return np.abs(num - ex) / max(ex.max(), 1e-300), "nodes"
    k = {"sxx": 0, "syy": 1, "sxy": 2}[field]
    if result.stress is None:
        raise ValueError("the error map of a stress needs a recovered nodal stress; use --recovery nodal, l2, spr or sides")
    if result.stress.two_valued:  # two-valued (sides): each cell's corners against its own region's exact
        return _cell_node_errors(result, k), "cell-nodes"
    num = result.stress.at_mesh_nodes()[:, k]
    s = exact.stress(mesh.nodes)
    ex = s[:, [0, 1, 0][k], [0, 1, 1][k]]
    scale = np.abs(ex).max()
    if scale <= 1e-14:
        scale = np.abs(exact.stress(mesh.nodes)).max()  # the field is zero: normalise by the largest stress
    return np.abs(num - ex) / max(scale, 1e-300), "nodes"


def _cell_node_errors(result, k):
    """(n_cells * 4,) the error of a per-cell stress at each cell's corners, each cell against its region's exact."""
    sol, problem, mesh = result.solution, result.problem, result.problem.mesh
    exact = problem.exact
    xy = mesh.cell_coords[:, :4].reshape(-1, 2)
    region = None
    if getattr(exact, "has_regions", False):
        eta = sol.eta_qp
        table = np.asarray(problem.material_viscosity, dtype=float)
        own = np.argmin(np.abs(np.log(eta[:, :1]) - np.log(table)[None, :]), axis=1)
        uniform = eta.min(axis=1) == eta.max(axis=1)
        region = np.where(np.repeat(uniform, 4), np.repeat(own, 4), exact.region(xy))
    ex = exact.fields(xy, region=region)[:, 3 + k]
    scale = np.abs(ex).max()
    if scale <= 1e-14:
        scale = np.abs(exact.fields(xy)[:, 3:]).max()
    return np.abs(result.stress.at_cell_nodes()[:, :4, k].reshape(-1) - ex) / max(scale, 1e-300)


def plot_error_map(result, path_stem, *, fields=("sxy",), strain_rates=False, title=None, window=None):
    """Map the normalised errors of ``fields``; optionally the exact strain rates beside them (Fig. 13).

    ``window`` ``(xmin, xmax, ymin, ymax)`` zooms every panel (the maximum in the titles stays the whole box's).

    Returns
    -------
    list of Path
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    mesh = result.problem.mesh
    tri = _triangulation(mesh)
    panels = [(f, *error_fields(result, f)) for f in fields]
    if strain_rates:
        e = result.problem.exact.strain_rate(mesh.nodes)
        for name, comp in ((r"$\dot\epsilon_{xx}$", e[:, 0, 0]), (r"$\dot\epsilon_{yy}$", e[:, 1, 1]),
                           (r"$\dot\epsilon_{xy}$", e[:, 0, 1])):
            panels.append((name, comp / max(np.abs(comp).max(), 1e-300), "exact"))
    ncol = min(3, len(panels))
    nrow = int(np.ceil(len(panels) / ncol))
    xmin, xmax, ymin, ymax = mesh.bounds if window is None else window
    aspect = (ymax - ymin) / (xmax - xmin)
    fig, axes = plt.subplots(nrow, ncol, figsize=(4.6 * ncol, 4.2 * aspect * nrow + 0.8), squeeze=False,
                             constrained_layout=True)
    for ax, (name, vals, where) in zip(axes.flat, panels):
        if where == "cell-nodes":  # each cell's own copy of its corners: the field may jump between cells
            import matplotlib.tri as mtri

            base = 4 * np.arange(mesh.n_cells)[:, None]
            tris = np.concatenate([base + [0, 1, 2], base + [0, 2, 3]])
            xy = mesh.cell_coords[:, :4].reshape(-1, 2)
            im = ax.tripcolor(mtri.Triangulation(xy[:, 0], xy[:, 1], tris), vals, shading="gouraud",
                              rasterized=True, cmap="viridis")
        elif where == "cells":
            im = ax.tripcolor(tri, facecolors=np.concatenate([vals, vals]), rasterized=True, cmap="viridis")
        elif where == "exact":
            im = ax.tripcolor(tri, vals, shading="gouraud", rasterized=True, cmap="RdBu_r", vmin=-1, vmax=1)
        else:
            im = ax.tripcolor(tri, vals, shading="gouraud", rasterized=True, cmap="viridis")
        label = "exact / max |exact|" if where == "exact" else f"|error of {_LABEL.get(name, name)}| / max |exact|"
        fig.colorbar(im, ax=ax, label=label, shrink=0.85)
        ax.set_title(name if where == "exact" else f"{_LABEL.get(name, name)}: max {vals.max():.3g}")
        ax.set_aspect("equal")
        if window is not None:
            ax.set_xlim(xmin, xmax)
            ax.set_ylim(ymin, ymax)
        ax.set_xlabel("x")
        ax.set_ylabel("y")
    for ax in list(axes.flat)[len(panels):]:
        ax.axis("off")
    s = result.summary
    fig.suptitle(title or f"{s['model']} {s['element']} N={s['n']}, {s['viscosity']}, {s['recovery']}")
    return save_figure(fig, path_stem, dpi=130)
