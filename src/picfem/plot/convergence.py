"""Convergence figures in the style of the paper's Fig. 3-5, 7-8, 10-12, 14 and A1-A5."""

from __future__ import annotations

import numpy as np

from ..measures.rates import convergence_rate
from . import save_figure

__all__ = ["plot_convergence", "FIELD_LABELS"]

FIELD_LABELS = {"vx": r"$V_x$", "vy": r"$V_y$", "p": r"$p$", "sxx": r"$\sigma_{xx}$", "syy": r"$\sigma_{yy}$",
                "sxy": r"$\sigma_{xy}$"}
NORM_LABELS = {"rms": "RMS error (relative, eq. 22)", "max": "maximum error (eq. 23)",
               "max_normalised": "maximum error / max |exact|"}
_REFS = ("Direct", "Node", "Element")


def _label(method, recovery, ppc, show_recovery, show_ppc):
    lab = method
    if show_recovery:
        lab += f" ({recovery})"
    if show_ppc:
        lab += f", {ppc} ppc"
    return lab


def plot_convergence(summaries, path_stem, *, model, element, fields=("vx", "sxy"), norm="rms", title=None):
    """Mean error against h (log-log) with the ensemble range as bars, one panel per field.

    Methods of the Gauss-Am family go on a second row, with Direct, Node and
    Element repeated on both rows for reference (as in the paper).

    Parameters
    ----------
    summaries : list of dict
        Run summaries (from a result store).
    path_stem : str or Path
        Written as ``<stem>.png`` and ``<stem>.svg``.

    Returns
    -------
    list of Path
        The files written.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = [s for s in summaries if s["model"] == model and s["element"] == element and s.get("errors")]
    if not runs:
        raise ValueError(f"no stored runs for model {model!r} with element {element!r}")
    series = sorted({(s["viscosity"], s["recovery"], s.get("ppc")) for s in runs},
                    key=lambda k: (k[0] not in _REFS, k[0], k[1], k[2] or 0))
    show_rec = len({k[1] for k in series}) > 1
    show_ppc = len({k[2] for k in series}) > 1
    am = [k for k in series if k[0].lower().startswith("gauss-am")]
    rows = [[k for k in series if k not in am]]
    if am:
        rows.append([k for k in series if k[0] in _REFS] + am)
    width = 1.0 if model == "solcx" else 2.0
    fig, axes = plt.subplots(len(rows), len(fields), figsize=(5.2 * len(fields) + 2.6, 4.2 * len(rows)),
                             squeeze=False, constrained_layout=True)
    cmap = plt.get_cmap("tab20")
    colours = {k: cmap(i % 20) for i, k in enumerate(series)}
    markers = "osD^v<>pP*Xh"
    for r, row in enumerate(rows):
        for c, field in enumerate(fields):
            ax = axes[r][c]
            lo_all, hi_all, hs, means = [], [], [], []
            for i, key in enumerate(row):
                by_n = {}
                for s in runs:
                    if (s["viscosity"], s["recovery"], s.get("ppc")) == key:
                        v = s["errors"][norm][field]
                        if v is not None and v > 0:
                            by_n.setdefault(s["n"], []).append(v)
                if not by_n:
                    continue
                ns = sorted(by_n)
                h = np.array([width / n for n in ns])
                mean = np.array([np.mean(by_n[n]) for n in ns])
                lo = mean - np.array([np.min(by_n[n]) for n in ns])
                hi = np.array([np.max(by_n[n]) for n in ns]) - mean
                shift = 1 + 0.025 * (i - len(row) / 2)  # de-collapse the bars, as in the paper
                rate = convergence_rate(h, mean) if len(ns) >= 2 else float("nan")
                ax.errorbar(h * shift, mean, yerr=[lo, hi], marker=markers[i % len(markers)], ms=5, capsize=3,
                            color=colours[key], lw=1.2,
                            label=f"{_label(*key, show_rec, show_ppc)}: rate {rate:.2f}")
                lo_all.append((mean - lo).min())
                means.append(mean.min())
                hi_all.append((mean + hi).max())
                hs.extend(h)
            if hs:
                hh = np.array([min(hs), max(hs)])
                top = max(hi_all)
                for slope, style in ((1, "-."), (2, "--")):
                    ax.plot(hh, top * (hh / hh.max()) ** slope, style, color="0.3", lw=1,
                            label=f"slope {slope}" if c == len(fields) - 1 else None)
            if means:
                # an ensemble member that is exact (error ~ 1e-10) would squash the plot: its bar runs off
                ax.set_ylim(bottom=max(min(lo_all), 1e-2 * min(means)))
            ax.set_xscale("log")
            ax.set_yscale("log")
            ax.set_xlabel("mesh size h (model units)")
            ax.set_ylabel(f"{NORM_LABELS.get(norm, norm)} of {FIELD_LABELS.get(field, field)}")
            ax.grid(True, which="both", alpha=0.3)
            ax.set_title(f"{model}, {element}: {FIELD_LABELS.get(field, field)}")
        axes[r][-1].legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=8, frameon=False)
    if title:
        fig.suptitle(title)
    return save_figure(fig, path_stem, dpi=130)
