"""Fixing the free constant of the pressure: zero mean over the volume or over the top surface."""

from __future__ import annotations

import numpy as np

from .discretisation import Discretisation

__all__ = ["NORMALISATIONS", "normalise_pressure", "pressure_mean"]

#: ``volume``: zero mean over the domain; ``surface``: zero mean over the top boundary (ASPECT's default).
NORMALISATIONS = ("volume", "surface")


def _top_cells(disc: Discretisation) -> np.ndarray:
    """Cells whose top edge (local corners 2, 3) lies on the mesh's ``top`` boundary."""
    mesh = disc.mesh
    top = mesh.boundaries.get("top")
    if top is None or len(top) == 0:
        raise ValueError("pressure normalisation 'surface' needs a model with a top boundary; this mesh has none "
                         f"(its boundaries: {sorted(mesh.boundaries)}); use 'volume'")
    on_top = np.zeros(mesh.n_nodes, dtype=bool)
    on_top[top] = True
    cells = np.nonzero(on_top[mesh.cells[:, 2]] & on_top[mesh.cells[:, 3]])[0]
    if len(cells) == 0:
        raise ValueError("pressure normalisation 'surface': no cell edge lies on the top boundary")
    return cells


def pressure_mean(disc: Discretisation, pressure: np.ndarray, how: str = "volume") -> float:
    """Mean of the discrete pressure over the domain (``volume``) or its top boundary (``surface``).

    Parameters
    ----------
    pressure : (n_cells, n_p) ndarray
        Coefficients of each cell's pressure basis.
    """
    if how not in NORMALISATIONS:
        raise ValueError(f"unknown pressure normalisation {how!r}; expected one of {list(NORMALISATIONS)}")
    if how == "volume":
        dV = disc.qp.dV
        return float(np.einsum("cq,cqm,cm->", dV, disc.psi_qp, pressure) / dV.sum())
    mesh = disc.mesh
    cells = _top_cells(disc)
    xi, w1 = np.polynomial.legendre.leggauss(mesh.degree + 2)  # exact for the pressure along a straight edge
    ref = np.column_stack([xi, np.ones_like(xi)])  # the edge eta = +1, xi from corner 3 to corner 2
    coords = mesh.cell_coords[cells]  # (c, a, 2)
    N = mesh.element.values(ref)
    dN = mesh.element.gradients(ref)[:, :, 0]  # d/dxi along the edge
    x = np.einsum("pa,cad->cpd", N, coords)
    length = np.linalg.norm(np.einsum("pa,cad->cpd", dN, coords), axis=-1) * w1[None, :]  # (c, p)
    psi = disc.pressure_basis_at(ref, x, cells)
    p = np.einsum("cpm,cm->cp", psi, pressure[cells])
    return float((p * length).sum() / length.sum())


def normalise_pressure(disc: Discretisation, pressure: np.ndarray, how: str = "volume") -> np.ndarray:
    """``pressure`` shifted by a constant so that :func:`pressure_mean` is zero (a new array)."""
    mean = pressure_mean(disc, pressure, how)
    p = np.array(pressure, dtype=float)
    if disc.continuous_pressure:
        p -= mean  # bilinear nodal values: a partition of unity
    else:
        p[:, 0] -= mean  # the first basis function is 1 in every cell
    return p
