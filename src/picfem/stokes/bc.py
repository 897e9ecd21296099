"""Boundary conditions: prescribed velocity components on named boundaries."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Union

import numpy as np

from ..mesh.structured import Mesh

__all__ = ["Dirichlet", "FluxCorrected", "free_slip", "constrained_dofs", "shear_free_nodes", "exact_data"]

Value = Union[float, Callable[[np.ndarray], np.ndarray]]


@dataclass(frozen=True)
class Dirichlet:
    """Prescribe velocity component ``component`` (0 = x, 1 = y) on ``boundary``.

    Attributes
    ----------
    boundary : str
        ``"left"``, ``"right"``, ``"bottom"`` or ``"top"``.
    component : int
    value : float or callable
        A constant, or a function of the node positions ``(n, 2) -> (n,)``.
    """

    boundary: str
    component: int
    value: Value = 0.0


@dataclass(frozen=True)
class FluxCorrected:
    """A prescribed velocity component ``exact(x) + shift``: an exact field and a uniform shift of its normal
    component that makes the flux of its nodal interpolant vanish on an all-Dirichlet box
    (:func:`picfem.models.analytic_models.boundary_flux_correction`). A scheme that integrates the data
    itself along the sides (``Cut``'s Nitsche terms on its cut cells) takes ``exact`` alone
    (:func:`exact_data`): the shift would add a flux there instead of removing one."""

    exact: Callable[[np.ndarray], np.ndarray]
    shift: float = 0.0

    def __call__(self, xy):
        return np.asarray(self.exact(xy), dtype=float) + self.shift


def exact_data(bcs) -> list[Dirichlet]:
    """``bcs`` with each :class:`FluxCorrected` value replaced by its exact field."""
    return [Dirichlet(bc.boundary, bc.component, bc.value.exact) if isinstance(bc.value, FluxCorrected) else bc
            for bc in bcs]


def free_slip(*boundaries: str) -> list[Dirichlet]:
    """Zero normal velocity on the named sides of a box (tangential stress free)."""
    normal = {"left": 0, "right": 0, "bottom": 1, "top": 1}
    out = []
    for b in boundaries:
        if b not in normal:
            raise ValueError(f"unknown boundary {b!r}; expected one of {sorted(normal)}")
        out.append(Dirichlet(b, normal[b], 0.0))
    return out


def constrained_dofs(mesh: Mesh, bcs) -> tuple[np.ndarray, np.ndarray]:
    """Velocity unknowns fixed by ``bcs`` and their values.

    Later conditions override earlier ones where they meet (corners).

    Returns
    -------
    dofs : (n_fixed,) ndarray of int
        Sorted global velocity unknowns.
    values : (n_fixed,) ndarray
    """
    n = 2 * mesh.n_dof_nodes
    value = np.full(n, np.nan)
    for bc in bcs:
        if bc.boundary not in mesh.boundaries:
            raise ValueError(f"unknown boundary {bc.boundary!r}; expected one of {sorted(mesh.boundaries)}")
        if bc.component not in (0, 1):
            raise ValueError(f"velocity component must be 0 (x) or 1 (y), got {bc.component!r}")
        nodes = mesh.boundaries[bc.boundary]
        if callable(bc.value):
            v = np.broadcast_to(np.asarray(bc.value(mesh.nodes[nodes]), dtype=float), (len(nodes),))
        else:
            v = np.full(len(nodes), float(bc.value))
        if not np.all(np.isfinite(v)):
            raise ValueError(f"boundary velocity on {bc.boundary!r} must be finite")
        value[2 * mesh.node_dof[nodes] + bc.component] = v
    dofs = np.nonzero(np.isfinite(value))[0]
    if len(dofs) == n:
        nx, ny = mesh.shape
        raise ValueError(f"the boundary conditions prescribe every velocity unknown of the {nx} x {ny} mesh: there "
                         "is nothing to solve; use more cells")
    return dofs, value[dofs]


def shear_free_nodes(mesh: Mesh, bcs, *, constrained: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """The velocity nodes (indices of ``mesh``'s velocity nodes) on a side of the box whose tangential velocity
    ``bcs`` leave free there: the side's tangential traction, ``sigma_xy`` on the box's axis-aligned sides, is
    zero (the weak form's natural condition). A corner node whose tangential velocity the other side
    prescribes is not one; a periodic pair of sides has none. ``constrained``: :func:`constrained_dofs` of
    ``bcs``, where the caller has it."""
    fixed, values = constrained_dofs(mesh, bcs) if constrained is None else constrained
    node_value = np.full(2 * mesh.n_dof_nodes, np.nan)
    node_value[fixed] = values
    out = []
    for side, nodes in mesh.boundaries.items():
        if mesh.periodic_x and side in ("left", "right"):
            continue
        tangential = 1 if side in ("left", "right") else 0
        dof = mesh.node_dof[nodes]
        out.append(dof[~np.isfinite(node_value[2 * dof + tangential])])
    return np.unique(np.concatenate(out)) if out else np.zeros(0, dtype=np.int64)
