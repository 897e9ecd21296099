"""``Fitted``: the mesh moved onto the particles' interface, then each cell takes its own material.

Beyond the paper. :func:`picfem.mesh.fit.fit_mesh_to_particles` moves vertices
(and, on Q2, mid-side nodes) onto the interface between the particles' two
materials, reconstructed from the particles alone; the solve then runs on the
moved mesh, where (almost) no cell mixes materials. Each cell the interface no
longer crosses takes its material's viscosity at every quadrature point; in a
cell it still crosses, each quadrature point takes the material of its side of
the reconstructed interface.
A model with a viscosity field instead of materials (SolKz) has no interface:
``Fitted`` is ``Direct`` there, on the unmoved mesh.
"""

from __future__ import annotations

import numpy as np

from .registry import SchemeSpec, register_scheme

__all__ = ["fitted"]


def fitted(disc, problem, swarm, *, fit=None, sigma: float | None = None) -> np.ndarray:
    """``eta_qp`` on the fitted mesh ``disc.mesh`` from its :class:`~picfem.mesh.fit.FittedMesh` ``fit``.

    ``sigma`` (``--scheme-option sigma=S``) is the reconstruction's smoothing width in cells
    (default ``max(1, N^(1/3) / 2)``); the run uses it when it fits the mesh, before this is called.
    """
    from .direct import direct

    if fit is None or fit.materials[0] == fit.materials[1]:
        return direct(disc, problem, swarm)
    table = swarm.material_viscosity
    cm = fit.cell_material
    eta = np.repeat(table[np.maximum(cm, 0)][:, None], disc.n_qp, axis=1)
    cut = fit.cut_cells
    if len(cut):
        side = fit.phi(disc.qp.x[cut].reshape(-1, 2)).reshape(len(cut), -1) > 0
        eta[cut] = table[np.where(side, fit.materials[1], fit.materials[0])]
    return eta


register_scheme(SchemeSpec("Fitted", fitted, True,
                           "beyond the paper: mesh nodes moved onto the particles' interface, then one material "
                           "per cell", moves_mesh=True))
