"""Comparison of runs with a reference run (the paper's Fig. 16 and 17).

A run is read back from its field output (``.xdmf`` + ``.json``, see
:mod:`picfem.io.fields`). The reference's nodal stress is interpolated to the
test mesh's nodes (point location on the reference mesh), and the differences
of tau_xy and of the second invariant are summarised in MPa.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..io.fields import second_invariant
from ..mesh.locate import locate_points
from ..mesh.structured import Mesh

__all__ = ["StoredRun", "load_run", "find_runs", "compare", "compare_and_plot", "difference_summary", "THRESHOLD_MPA"]

THRESHOLD_MPA = 10.0


@dataclass
class StoredRun:
    """A run read back from its output files."""

    name: str
    summary: dict
    mesh: Mesh
    stress: np.ndarray  # (n_nodes, 3): tau_xx, tau_yy, tau_xy in output units

    def stress_at(self, xy: np.ndarray) -> np.ndarray:
        """(n, 3) the nodal stress interpolated to points ``xy`` (n, 2) through the shape functions."""
        return interpolate_nodal(self, xy)


def load_run(json_path) -> StoredRun:
    """Read a run from its ``.json`` summary and the ``.xdmf`` beside it."""
    import meshio

    path = Path(json_path)
    try:
        summary = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise ValueError(f"cannot read run summary {path}: {exc}") from None
    xdmf = path.with_suffix(".xdmf")
    if not xdmf.exists():
        raise ValueError(f"run {path.stem}: its field file {xdmf.name} is missing")
    m = meshio.read(xdmf)
    if "stress" not in m.point_data:
        raise ValueError(f"run {path.stem} has no recovered stress (it was run with --recovery none)")
    cells = m.cells[0]
    degree = {"quad": 1, "quad9": 2}.get(cells.type)
    if degree is None:
        raise ValueError(f"run {path.stem}: unexpected cell type {cells.type!r}")
    nodes = np.ascontiguousarray(m.points[:, :2])
    mesh = Mesh(nodes=nodes, cells=np.asarray(cells.data), degree=degree, shape=tuple(summary.get("shape", (0, 0))),
                bounds=(nodes[:, 0].min(), nodes[:, 0].max(), nodes[:, 1].min(), nodes[:, 1].max()))
    s9 = m.point_data["stress"]
    return StoredRun(path.stem, summary, mesh, np.column_stack([s9[:, 0], s9[:, 4], s9[:, 1]]))


def find_runs(folder) -> list[Path]:
    """The run summaries (``*.json`` with a ``.xdmf`` beside them) directly in ``folder``."""
    folder = Path(folder)
    if not folder.is_dir():
        raise ValueError(f"{folder} is not a folder of runs")
    return sorted(p for p in folder.glob("*.json") if p.with_suffix(".xdmf").exists())


def interpolate_nodal(run: StoredRun, xy: np.ndarray) -> np.ndarray:
    """The run's nodal stress at points ``xy`` (n, 2), through its shape functions."""
    cell, xi = locate_points(run.mesh, xy)
    N = run.mesh.element.values(xi)
    return np.einsum("na,nak->nk", N, run.stress[run.mesh.cells[cell]])


def difference_summary(d: np.ndarray, away: np.ndarray, away_corners: np.ndarray | None = None) -> dict:
    """The figures of one field's differences ``d`` at the nodes; ``away`` (and ``away_corners``) the nodes
    far from the tips (and from the box's corners too)."""
    a = np.abs(d)

    def rms(keep):
        return float(np.sqrt(np.mean(d[keep] ** 2))) if keep is not None and keep.any() else None

    return {
        "rms": float(np.sqrt(np.mean(d**2))),
        "p50": float(np.percentile(a, 50)),
        "p99": float(np.percentile(a, 99)),
        "max": float(a.max()),
        "rms_away_from_tips": rms(away),
        "rms_away_from_tips_and_corners": rms(away_corners),
        "n_nodes_above_threshold": int(np.count_nonzero(a > THRESHOLD_MPA)),
    }


def compare(test: StoredRun, reference, *, tip_radius: float | None = None) -> dict:
    """Differences ``test - reference`` of tau_xy and sigma_II at the test mesh's nodes.

    Parameters
    ----------
    reference : StoredRun or picfem.reference.Reference
        A run read back, or a body-fitted reference: anything with ``stress_at(xy)``, ``name`` and
        ``summary``. A body-fitted reference's uncertainty is reported beside the differences.
    tip_radius : float, optional
        Nodes closer than this to a fault tip are left out of
        ``rms_away_from_tips``; 10 test cell widths by default. Nodes this close
        to a tip or to a corner of the box are left out of
        ``rms_away_from_tips_and_corners``: where the sides' conditions meet at a
        corner the stress is singular too (the shear zone's sides free of shear
        traction against its driven top and base), and every method's difference
        there is the corner's, resolved by the reference's finer mesh.

    Returns
    -------
    dict
        ``difference`` -> ``rms``, ``p50``, ``p99``, ``max``,
        ``rms_away_from_tips``, ``rms_away_from_tips_and_corners``,
        ``n_nodes_above_threshold`` -> ``sxy``, ``sII``;
        and the arrays ``d_sxy``, ``d_sII`` (not JSON) for maps.
    """
    xy = test.mesh.nodes
    ref = reference.stress_at(xy)
    d_sxy = test.stress[:, 2] - ref[:, 2]
    d_sII = second_invariant(test.stress) - second_invariant(ref)
    tips = np.asarray(test.summary.get("tips") or reference.summary.get("tips") or np.zeros((0, 2)))
    if tip_radius is None:
        xmin, xmax = test.mesh.bounds[:2]
        nx = max(1, test.summary.get("shape", [1])[0])
        tip_radius = 10 * (xmax - xmin) / nx
    away = np.ones(len(xy), dtype=bool)
    for t in tips:
        away &= np.hypot(*(xy - t).T) > tip_radius
    xmin, xmax, ymin, ymax = test.mesh.bounds
    away_corners = away.copy()
    for cx in (xmin, xmax):
        for cy in (ymin, ymax):
            away_corners &= np.hypot(xy[:, 0] - cx, xy[:, 1] - cy) > tip_radius
    # a node on an interface of a body-fitted reference meets two values of its stress: left out
    keep = ~reference.on_interface(xy) if hasattr(reference, "on_interface") else np.ones(len(xy), dtype=bool)
    stats = {f: difference_summary(d[keep], away[keep], away_corners[keep]) for f, d in (("sxy", d_sxy),
                                                                                         ("sII", d_sII))}
    diff = {k: {f: stats[f][k] for f in ("sxy", "sII")} for k in stats["sxy"]}
    uncertainty = reference.summary.get("uncertainty")
    extra = {}
    if uncertainty is not None:  # a difference within the reference's own uncertainty is no error
        extra = {"reference_uncertainty": uncertainty, "n_nodes_on_interface": int((~keep).sum()),
                 "exceeds_uncertainty": {f: diff["rms_away_from_tips"][f] is not None and
                                         diff["rms_away_from_tips"][f] > uncertainty[f] for f in ("sxy", "sII")}}
    return {
        **extra,
        "run": test.name,
        "viscosity": test.summary.get("viscosity"),
        "shape": test.summary.get("shape"),
        "reference": reference.name,
        "units": "MPa",
        "tip_radius": tip_radius,
        "threshold": THRESHOLD_MPA,
        "difference": diff,
        "d_sxy": d_sxy,
        "d_sII": d_sII,
        "sII": second_invariant(test.stress),
        "ref_sII": second_invariant(ref),
        "sxy": test.stress[:, 2],
    }


def compare_and_plot(test: StoredRun, reference, fig_dir, *, label: str | None = None,
                     tip_radius: float | None = None, figures: bool = True) -> tuple[dict, list[Path]]:
    """:func:`compare`, with a map and histogram per field in ``fig_dir``.

    Returns
    -------
    summary : dict
        The comparison without its arrays (JSON-ready).
    files : list of Path
        The figures written.
    """
    res = compare(test, reference, tip_radius=tip_radius)
    files = []
    if figures:
        from ..plot.compare import plot_comparison

        for field in ("sxy", "sII"):
            files += plot_comparison(test, res, Path(fig_dir) / f"compare_{label or test.name}_{field}", field=field)
    return {k: v for k, v in res.items() if not isinstance(v, np.ndarray)}, files
