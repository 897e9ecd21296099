"""Maps and histograms of the difference from a reference (Fig. 16 e-h, Fig. 17 f-o)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from . import save_figure

__all__ = ["plot_comparison"]


def plot_comparison(test, result: dict, path_stem, *, field="sII") -> list[Path]:
    """Three panels: the test run's stress, its difference from the reference, the histogram.

    Parameters
    ----------
    test : StoredRun
    result : dict
        From :func:`picfem.analysis.compare.compare`.
    field : {"sII", "sxy"}
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .error_map import _triangulation

    tri = _triangulation(test.mesh)
    value = result["sII"] if field == "sII" else result["sxy"]
    diff = result[f"d_{field}"]
    label = r"$\sigma_{II}$" if field == "sII" else r"$\sigma_{xy}$"
    xmin, xmax, ymin, ymax = test.mesh.bounds
    aspect = (ymax - ymin) / (xmax - xmin)
    fig, axes = plt.subplots(1, 3, figsize=(16, 4.2 * max(aspect, 0.3) + 1.6), constrained_layout=True,
                             gridspec_kw={"width_ratios": [1, 1, 0.55]})
    im = axes[0].tripcolor(tri, value, shading="gouraud", rasterized=True, cmap="viridis")
    fig.colorbar(im, ax=axes[0], label=f"{label} (MPa)", shrink=0.85)
    axes[0].set_title(f"{result['run']}: {label}")
    lim = np.percentile(np.abs(diff), 99.5) or 1.0
    im = axes[1].tripcolor(tri, diff, shading="gouraud", rasterized=True, cmap="RdBu_r", vmin=-lim, vmax=lim)
    fig.colorbar(im, ax=axes[1], label=f"{label} - reference (MPa)", shrink=0.85)
    axes[1].set_title(f"difference from {result['reference']}")
    for ax in axes[:2]:
        ax.set_aspect("equal")
        ax.set_xlabel("x (km)")
        ax.set_ylabel("y (km)")
    bins = np.linspace(-lim, lim, 81)
    axes[2].hist(np.clip(diff, -lim, lim), bins=bins, color="0.3")
    axes[2].set_yscale("log")
    axes[2].set_xlabel(f"{label} - reference (MPa)")
    axes[2].set_ylabel("nodes")
    d = result["difference"]
    axes[2].set_title(f"RMS {d['rms'][field]:.2f} MPa, > {result['threshold']:g} MPa: "
                      f"{d['n_nodes_above_threshold'][field]} nodes", fontsize=9)
    return save_figure(fig, path_stem, dpi=110)
