"""Figures (matplotlib, imported only when asked for)."""

from __future__ import annotations

from pathlib import Path

__all__ = ["save_figure"]


def save_figure(fig, path_stem, *, dpi: int = 130) -> list[Path]:
    """Save ``fig`` as ``<stem>.png`` and ``<stem>.svg``, close it, and return the paths.

    A stem given with ``.png`` or ``.svg`` loses it (``x.png`` writes ``x.png`` and ``x.svg``).
    """
    import matplotlib.pyplot as plt

    stem = Path(path_stem)
    if stem.suffix.lower() in (".png", ".svg"):
        stem = stem.with_suffix("")
    stem.parent.mkdir(parents=True, exist_ok=True)
    files = []
    for ext in ("png", "svg"):
        f = stem.parent / f"{stem.name}.{ext}"  # not with_suffix: names like Gauss-Hm0.5 hold a dot
        fig.savefig(f, dpi=dpi)
        files.append(f)
        # the layout (constrained layout costs as much as drawing) is kept for the second format
        fig.set_layout_engine("none")
    plt.close(fig)
    return files
