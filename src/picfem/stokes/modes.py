"""Pressure modes that the discrete divergence cannot see, and the boundary data's component along them.

A pressure ``q`` with ``B_f^T q = 0`` (``B_f`` the divergence restricted to the free velocity
unknowns) does no work on any admissible velocity: it is a null vector of the pressure
Schur complement. Two such modes occur on picfem's meshes:

- the **constant**, where every normal velocity on the boundary is prescribed (or periodic);
- Q1/dQ0's **checkerboard** ``(-1)^(i + j)`` on meshes of parallelograms, wherever every
  boundary node either has both components fixed or sits on a side whose free component
  the checkerboard leaves unforced (a side with its tangential velocity prescribed and its
  normal one free, for instance a stress-free top with ``vx`` given).

For each mode the constraint ``B u = 0`` has a solution only if ``q . B u_0 = 0`` for the
prescribed boundary velocity ``u_0``. For the constant this is conservation of volume, and a
net inflow is an error of the data. For the checkerboard it is not a property of the flow at
all: the bilinear interpolant of a divergence-free boundary velocity generally has a small
checkerboard component (it falls with the mesh), and the solve removes it, reporting how much.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..fem.sparse import assemble_vector

__all__ = ["PressureMode", "find_pressure_modes", "mode_components", "check_volume_conserved", "unseen",
           "report_entry",
           "IncompatibleBoundaryError", "KERNEL_TOL", "FLUX_TOL"]

#: A candidate is a mode when ``|B_f^T q|`` is below this fraction of ``|B_f|^T |q|`` (no cancellation).
KERNEL_TOL = 1e-9
#: Net flux through a closed boundary, as a fraction of the total |flux|, above which the data are refused.
FLUX_TOL = 1e-8


class IncompatibleBoundaryError(ValueError):
    """Prescribed boundary velocities that no divergence-free velocity can take."""


@dataclass(frozen=True)
class PressureMode:
    """A pressure the discrete divergence cannot see.

    Attributes
    ----------
    name : str
        ``"constant"`` or ``"checkerboard"``.
    q : (n_cells, n_p) ndarray
        The mode's pressure coefficients.
    """

    name: str
    q: np.ndarray


def unseen(work: np.ndarray, bound: np.ndarray) -> bool:
    """Whether a pressure is a mode: its work on the free velocities ``work`` against ``bound``, the same
    without cancellation (``|B_f|^T |q|``), below :data:`KERNEL_TOL`."""
    scale = np.linalg.norm(bound)
    return bool(scale == 0 or np.linalg.norm(work) <= KERNEL_TOL * scale)


def report_entry(name: str, value: float, total: float) -> dict:
    """A mode's report: ``q . r0`` and its share of the data's size without cancellation, ``total``."""
    return {"mode": name, "value": float(value), "fraction": float(abs(value) / total) if total > 0 else 0.0}


def _candidates(disc, Mp: np.ndarray) -> list[tuple[str, np.ndarray]]:
    mesh = disc.mesh
    moment = np.einsum("cq,cqm->cm", disc.qp.dV, disc.psi_qp)
    constant = np.linalg.solve(Mp, moment[:, :, None])[:, :, 0]  # the L2 projection of 1, cell by cell
    out = [("constant", constant)]
    if disc.n_p == 1:
        nx, _ = mesh.shape
        cell = np.arange(mesh.n_cells)
        out.append(("checkerboard", (1.0 - 2.0 * ((cell % nx + cell // nx) % 2))[:, None]))
    return out


def find_pressure_modes(disc, B: np.ndarray, absB: np.ndarray, Mp: np.ndarray,
                        free: np.ndarray) -> list[PressureMode]:
    """The candidate modes (constant; checkerboard for dQ0) that the free velocities cannot see.

    Parameters
    ----------
    disc : Discretisation
    B, absB : (n_cells, n_p, 2 n_basis) ndarray
        Cell divergence matrices (``-int q div v``), and their absolute values.
    Mp : (n_cells, n_p, n_p) ndarray
        Cell pressure mass matrices.
    free : (n_velocity_dofs,) bool ndarray
        The velocity unknowns that are not prescribed.
    """
    dofs, n = disc.velocity_dofs, disc.n_velocity_dofs
    modes = []
    for name, q in _candidates(disc, Mp):
        work = assemble_vector(dofs, (q[:, None, :] @ B)[:, 0, :], n)[free]
        bound = assemble_vector(dofs, (np.abs(q)[:, None, :] @ absB)[:, 0, :], n)[free]
        if unseen(work, bound):
            modes.append(PressureMode(name, q))
    return modes


def mode_components(modes: list[PressureMode], r0: np.ndarray, Mp: np.ndarray,
                    bound: np.ndarray) -> tuple[np.ndarray, list[dict], list[np.ndarray]]:
    """The part of the divergence data ``r0`` that the modes make unreachable, and a report per mode.

    Parameters
    ----------
    r0 : (n_cells, n_p) ndarray
        ``B u_0``: the divergence functional of the prescribed velocities.
    Mp : (n_cells, n_p, n_p) ndarray
        Cell pressure mass matrices.
    bound : (n_cells, n_p) ndarray
        ``|B| |u_0|``: what ``r0`` would be without cancellation, the scale of its shares.

    Returns
    -------
    d : (n_cells, n_p) ndarray
        A functional with ``q . d = q . r0`` for every mode ``q``, made of the modes' own
        shapes (``M_p q``): ``B u = d`` is then solvable where ``B u = 0`` was not.
    report : list of dict
        ``{"mode", "value", "fraction"}``: ``q . r0``, and its size over ``|q| . bound``, the
        share of the boundary data's divergence that the mode cannot take.
    parts : list of (n_cells, n_p) ndarray
        Each mode's own part of ``d``.
    """
    if not modes:
        return np.zeros_like(r0), [], []
    Q = np.stack([m.q.ravel() for m in modes], axis=1)  # (c m, k)
    W = np.stack([(Mp @ m.q[:, :, None])[:, :, 0].ravel() for m in modes], axis=1)
    proj = Q.T @ r0.ravel()
    coef = np.linalg.solve(Q.T @ W, proj)
    parts = [(W[:, k] * coef[k]).reshape(r0.shape) for k in range(len(modes))]
    report = [report_entry(m.name, value, float((np.abs(m.q) * bound).sum())) for m, value in zip(modes, proj)]
    return sum(parts), report, parts


def check_volume_conserved(report: list[dict]) -> None:
    """Refuse boundary velocities with a net flux where every normal velocity is prescribed.

    Raises
    ------
    IncompatibleBoundaryError
        When the constant mode's share of the data (:func:`mode_components`) exceeds :data:`FLUX_TOL`.
    """
    for entry in report:
        if entry["mode"] == "constant" and entry["fraction"] > FLUX_TOL:
            raise IncompatibleBoundaryError(
                f"every normal velocity on the boundary is prescribed, and together they carry a net inflow of "
                f"{entry['value']:.3e} ({entry['fraction']:.1e} of the total |flux|): an incompressible flow "
                "cannot take them; make the inflow equal the outflow, or leave one side's normal velocity free")
