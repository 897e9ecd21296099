"""The stress fed to every recovery scheme, and the registry of schemes."""

from __future__ import annotations

from typing import Callable, TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from ..stokes.solve import StokesSolution


__all__ = ["stress_components_qp", "RECOVERY", "register", "recover", "recovery_names"]

RECOVERY: dict[str, Callable] = {}


def register(name: str):
    def deco(fn):
        RECOVERY[name] = fn
        return fn

    return deco


def stress_components_qp(sol: StokesSolution) -> np.ndarray:
    """(n_cells, n_qp, 3) ``[tau_xx, tau_yy, tau_xy]`` = ``2 eta_qp edot`` at the quadrature points."""
    s = sol.stress_qp()
    return np.stack([s[..., 0, 0], s[..., 1, 1], s[..., 0, 1]], axis=-1)


def recovery_names() -> list[str]:
    return list(RECOVERY)


def recover(sol: StokesSolution, method: str = "nodal", **options) -> np.ndarray | None:
    """Recover a continuous nodal stress field.

    Parameters
    ----------
    sol : StokesSolution
    method : {"nodal", "l2", "spr", "sides", "none"}
        ``nodal``: averaging with the shape functions (paper eq. 5, "Direct0");
        ``l2``: global L2 projection with the consistent mass matrix (eq. 9-10,
        "Direct1"); ``spr``: superconvergent patch recovery (eq. 11-16);
        ``sides``: nodal averaging per material side (beyond the paper; a
        field per cell, two-valued on an interface);
        ``none``: keep the raw quadrature-point stress (returns ``None``).

    Returns
    -------
    (n_dof_nodes, 3) ndarray, (n_cells, n_cell_nodes, 3) ndarray (``sides``) or None
        ``[tau_xx, tau_yy, tau_xy]`` per degree-of-freedom node (per cell and node).
    """
    try:
        fn = RECOVERY[method]
    except KeyError:
        raise ValueError(f"unknown recovery {method!r}; expected one of {recovery_names()}") from None
    return fn(sol, **options)


@register("none")
def _none(sol: StokesSolution) -> None:
    return None
