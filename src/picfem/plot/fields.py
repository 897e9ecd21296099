"""Maps of a run's fields, read back from its output (any run or evolution step, exact solution or not)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["find_field_files", "read_fields", "field_ranges", "plot_fields", "PANELS"]

#: The panels drawn, in order, where the run has the field.
PANELS = ("speed", "pressure", "sxy", "sII", "viscosity")


def find_field_files(path) -> list[Path]:
    """The ``.xdmf`` field files a path names: the file itself, a run folder's, or an evolution's last step.

    Raises
    ------
    ValueError
        Where the path holds no field file.
    """
    path = Path(path)
    if path.is_file():
        if path.suffix == ".json":
            path = path.with_suffix(".xdmf")
        if path.suffix != ".xdmf" or not path.exists():
            raise ValueError(f"{path} is not a run's field file (.xdmf, or the .json beside one)")
        return [path]
    if not path.is_dir():
        raise ValueError(f"{path} does not exist")
    files = sorted(p for p in path.glob("*.xdmf") if not p.stem.endswith("_particles"))
    steps = sorted((path / "fields").glob("step_*.xdmf")) if (path / "fields").is_dir() else []
    if not files and steps:
        files = [steps[-1]]  # an evolution: its last step (name a step's file for another)
    if not files:
        raise ValueError(f"{path} holds no run fields (.xdmf); write them with picfem run ... --out {path}")
    return files


def read_fields(xdmf: Path) -> dict:
    """``{"points", "cells", "cell_type", "point": {...}, "cell": {...}}`` of one field file."""
    import meshio

    m = meshio.read(xdmf)
    block = m.cells[0]
    return {"points": np.asarray(m.points[:, :2]), "cells": np.asarray(block.data), "cell_type": block.type,
            "point": {k: np.asarray(v) for k, v in m.point_data.items()},
            "cell": {k: np.asarray(v[0]) for k, v in m.cell_data.items()}}


def _scalars(f: dict) -> dict:
    """The panels' values: ``name -> (values, where)`` with where ``"point"`` or ``"cell"``."""
    out = {}
    pd, cd = f["point"], f["cell"]
    if "velocity" in pd:
        out["speed"] = (np.linalg.norm(pd["velocity"][:, :2], axis=1), "point")
    if "pressure" in pd:
        out["pressure"] = (pd["pressure"], "point")
    elif "pressure" in cd:
        out["pressure"] = (cd["pressure"], "cell")
    if "stress" in pd:
        out["sxy"] = (pd["stress"][:, 1], "point")
        out["sII"] = (pd.get("stress_II", pd["stress"][:, 1]), "point")
    if "viscosity" in cd:
        out["viscosity"] = (np.log10(cd["viscosity"]), "cell")
    return out


def field_ranges(f: dict) -> dict:
    """``{name: (min, max)}`` of every panel's field (the viscosity's, not its log)."""
    out = {}
    for name, (values, _) in _scalars(f).items():
        v = 10.0**values if name == "viscosity" else values
        out[name] = (float(np.min(v)), float(np.max(v)))
    return out


def plot_fields(xdmf, path_stem=None, *, title: str | None = None, fields: dict | None = None) -> list[Path]:
    """One figure of a run's fields (speed with arrows, pressure, tau_xy, sigma_II, log10 viscosity).

    ``fields`` is the file as :func:`read_fields` gives it, where the caller has read it already.
    Returns the files written (``.png`` and ``.svg``; ``path_stem`` defaults to the field file's stem
    with ``_fields`` in its folder).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.tri as mtri

    from . import save_figure

    xdmf = Path(xdmf)
    f = read_fields(xdmf) if fields is None else fields
    corners = f["cells"][:, :4]
    tri = mtri.Triangulation(f["points"][:, 0], f["points"][:, 1],
                             np.concatenate([corners[:, [0, 1, 2]], corners[:, [0, 2, 3]]]))
    panels = _scalars(f)
    names = [n for n in PANELS if n in panels]
    xmin, xmax = f["points"][:, 0].min(), f["points"][:, 0].max()
    ymin, ymax = f["points"][:, 1].min(), f["points"][:, 1].max()
    aspect = (ymax - ymin) / max(xmax - xmin, 1e-300)
    cols = min(3, len(names))
    rows = int(np.ceil(len(names) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(5.2 * cols, max(2.0, 5.0 * aspect) * rows + 0.6), squeeze=False)
    labels = {"speed": "|v|", "pressure": "p", "sxy": "τxy", "sII": "σII", "viscosity": "log10 η"}
    for ax, name in zip(axes.flat, names):
        values, where = panels[name]
        if where == "cell":
            values = np.concatenate([values, values])  # per triangle: both halves of each quad
            im = ax.tripcolor(tri, facecolors=values, shading="flat", cmap="viridis")
        else:
            im = ax.tripcolor(tri, values, shading="gouraud", cmap="RdBu_r" if name == "sxy" else "viridis")
        if name == "speed" and "velocity" in f["point"]:
            v = f["point"]["velocity"][:, :2]
            step = max(1, len(v) // 400)
            ax.quiver(f["points"][::step, 0], f["points"][::step, 1], v[::step, 0], v[::step, 1], color="white",
                      width=0.003)
        ax.set_aspect("equal")
        ax.set_title(f"{labels[name]}  [{np.nanmin(values):.3g}, {np.nanmax(values):.3g}]", fontsize=9)
        fig.colorbar(im, ax=ax, shrink=0.8)
    for ax in list(axes.flat)[len(names):]:
        ax.axis("off")
    fig.suptitle(title or xdmf.stem, fontsize=10)
    stem = Path(path_stem) if path_stem is not None else xdmf.with_name(f"{xdmf.stem}_fields")
    return save_figure(fig, stem)
