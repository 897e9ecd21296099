"""Write a run's fields as XDMF + HDF5 (meshio), ready to open in ParaView.

``<stem>.xdmf`` holds the mesh (Q1 quads or Q2 9-node quads) with, at the
nodes: velocity, the recovered deviatoric stress tensor and its second
invariant (and, where the model has an exact solution, the exact fields
and the absolute errors); per cell: pressure at the cell centre, the
quadrature-point viscosity averaged over the cell, the number of particles
and each material's particle fraction. ``<stem>_particles.xdmf`` holds the
particles as a point set with their material and viscosity.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

__all__ = ["write_run", "second_invariant", "stress_scale"]


def second_invariant(s: np.ndarray) -> np.ndarray:
    """``sqrt(tau_xx^2 / 2 + tau_yy^2 / 2 + tau_xy^2)`` of ``[tau_xx, tau_yy, tau_xy]`` rows (n, 3)."""
    return np.sqrt(0.5 * (s[..., 0] ** 2 + s[..., 1] ** 2) + s[..., 2] ** 2)


def _tensor9(s: np.ndarray) -> np.ndarray:
    t = np.zeros((len(s), 9))
    t[:, 0], t[:, 4], t[:, 1], t[:, 3] = s[:, 0], s[:, 1], s[:, 2], s[:, 2]
    return t


def stress_scale(problem) -> tuple[float, str]:
    """Factor from model stress units to output units, and the unit's name."""
    u = problem.units or {}
    return float(u.get("stress_factor", 1.0)), u.get("stress", "model units")


def run_stem(summary: dict) -> str:
    """``<model>_<element>_<NX>x<NY>_<viscosity>_<recovery>``: the name of a run's files."""
    nx, ny = summary["shape"]
    return f"{summary['model']}_{summary['element']}_{nx}x{ny}_{summary['viscosity']}_{summary['recovery']}"


def check_out_dir(out_dir) -> Path:
    """``out_dir`` as a Path, made if missing, after checking that it is a folder that can be written.

    Raises
    ------
    ValueError
        When it is a file (or a device), or cannot be made or written: before any work is done.
    """
    import os
    import tempfile

    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {str(out)!r} is not a folder (it is a file or a device); give a folder to write to")
    try:
        out.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=out, prefix=".picfem-probe-")
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        reason = exc.strerror or str(exc)
        raise ValueError(f"--out {str(out)!r} cannot be written ({reason}); give a folder you can write to") from None
    return out


def write_failed_run(summary: dict, out_dir) -> Path:
    """Write the report of a run that failed (``converged: false``, its ``failure``) as ``<stem>.json``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"{run_stem(summary)}.json"
    path.write_text(json.dumps(summary, indent=2, default=float, allow_nan=True))
    return path


def write_run(result, out_dir, *, stem: str | None = None, particles: bool = True) -> list[Path]:
    """Write the fields of ``result`` (a :class:`~picfem.models.run.RunResult`) to ``out_dir``.

    Returns
    -------
    list of Path
        The files written (``.xdmf``, their ``.h5`` data, and ``summary.json``).
    """
    import meshio

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    problem, sol = result.problem, result.solution
    mesh = problem.mesh
    s = result.summary
    stem = stem or run_stem(s)
    factor, unit = stress_scale(problem)
    vel_factor = float((problem.units or {}).get("velocity_factor", 1.0))

    points = np.column_stack([mesh.nodes, np.zeros(mesh.n_nodes)])
    v = sol.node_velocity * vel_factor
    point_data = {"velocity": np.column_stack([v, np.zeros(mesh.n_nodes)])}
    cell_type = "quad" if mesh.degree == 1 else "quad9"
    eta_cell = (sol.eta_qp * sol.disc.qp.dV).sum(1) / sol.disc.qp.dV.sum(1)
    cell_data = {"viscosity": [eta_cell], "pressure": [sol.cell_pressure() * factor]}
    if result.stress is not None:
        sn = result.stress.at_mesh_nodes() * factor
        point_data["stress"] = _tensor9(sn)
        point_data["stress_II"] = second_invariant(sn)
        if result.stress.two_valued:  # two-valued on the interface: each cell's own side, as cell data
            sc = result.stress.at_cell_nodes().mean(axis=1) * factor
            cell_data["stress_side"] = [_tensor9(sc)]
            cell_data["stress_II_side"] = [second_invariant(sc)]
    p_nodes = sol.nodal_pressure()
    if p_nodes is not None:  # Q2-Q1: the continuous pressure, at the nodes too
        point_data["pressure"] = p_nodes * factor
    if result.swarm is not None:
        sw = result.swarm
        cell_data["n_particles"] = [sw.counts.astype(float)]
        frac = sw.material_counts / np.maximum(sw.counts, 1)[:, None]
        for k in range(sw.n_materials):
            cell_data[f"material_fraction_{k}"] = [frac[:, k]]
        cell_data["mixed"] = [sw.mixed_cells().astype(float)]
    if problem.exact is not None:
        ex = problem.exact
        ev = ex.velocity(mesh.nodes) * vel_factor
        point_data["exact_velocity"] = np.column_stack([ev, np.zeros(mesh.n_nodes)])
        point_data["error_velocity"] = np.linalg.norm(v - ev, axis=1)
        st = ex.stress(mesh.nodes)
        es = np.column_stack([st[:, 0, 0], st[:, 1, 1], st[:, 0, 1]]) * factor
        point_data["exact_stress"] = _tensor9(es)
        if result.stress is not None:
            for k, name in enumerate(("sxx", "syy", "sxy")):
                point_data[f"error_{name}"] = np.abs(sn[:, k] - es[:, k])
    fields = meshio.Mesh(points, [(cell_type, mesh.cells)], point_data=point_data, cell_data=cell_data)
    files = []
    path = out / f"{stem}.xdmf"
    meshio.write(path, fields)
    files += [path, path.with_suffix(".h5")]
    if particles and result.swarm is not None:
        sw = result.swarm
        pts = np.column_stack([sw.positions, np.zeros(sw.n_particles)])
        pmesh = meshio.Mesh(pts, [("vertex", np.arange(sw.n_particles)[:, None])],
                            point_data={"material": sw.material.astype(float), "viscosity": sw.viscosity})
        ppath = out / f"{stem}_particles.xdmf"
        meshio.write(ppath, pmesh)
        files += [ppath, ppath.with_suffix(".h5")]
    meta = {**s, "files": [f.name for f in files], "units": {"stress": unit, **(problem.units or {})}}
    (out / f"{stem}.json").write_text(json.dumps(meta, indent=2, default=float, allow_nan=True))
    files.append(out / f"{stem}.json")
    return files
