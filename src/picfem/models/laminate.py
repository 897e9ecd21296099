"""The laminate model: layers between parallel lines at any angle, under a far-field shear along them.

Its exact solution (:class:`picfem.analytic.Laminate`) has a piecewise-linear velocity and piecewise-constant
stress and pressure; every side carries the exact velocity, so the flow in the box is the laminate's. By
default it is the paper's shear zone scaled to a 4 x 1 box: a weak zone 0.013 of the box's height thick, at
10 degrees to x, of viscosity 1e-4 in a matrix of 1 (80 x 20 km, 260 m, 1e19 in 1e23 Pa s); ``offsets`` and
``viscosities`` give any other stack (one offset and two viscosities: two layers).
"""

from __future__ import annotations

import numpy as np

from ..analytic import Laminate
from ..fem.elements import element_by_name
from ..mesh import box_mesh
from .analytic_models import exact_sides
from .base import ModelSpec, mesh_shape, register_model
from .define import define_model, half_box

__all__ = ["laminate", "BOX"]

#: The box: the shear zone's 80 x 20 km, in units of its height.
BOX = (-2.0, 2.0, -0.5, 0.5)
ZONE = 260.0 / 20_000.0  # the paper's zone, 260 m thick in a box 20 km high


def laminate(element: str = "Q1", n=None, interface=None, alpha: float | None = None, *, angle: float = 10.0,
             offsets=None, viscosities=None, tau: float = 1.0):
    """Layers at ``angle`` degrees through the box's centre; every side carries the exact velocity.

    Parameters
    ----------
    n : int, (int, int) or "NXxNY"
        Cells; 160 x 40 by default; an int ``n`` means ``2n x n // 2`` (cells about ``2 / n`` wide, as the
        other models' at the same ``n``).
    alpha : float, optional
        Shifts every interface by ``(alpha - 0.5)`` cell heights along its normal (the ensemble member of a
        study: where the layers cut the cells).
    angle : float
        The layers' angle to x, in degrees.
    offsets : sequence of float, optional
        The interfaces' signed distances from the box's centre along the normal ``(-sin, cos)``;
        by default the paper's zone, ``+-0.0065``.
    viscosities : sequence of float, optional
        One more than ``offsets``, from below; by default ``1, 1e-4, 1``.
    tau : float
        The shear traction along the layers.
    """
    if interface is not None:
        raise ValueError("model 'laminate' has no --interface; give --offsets")
    offsets = (-0.5 * ZONE, 0.5 * ZONE) if offsets is None else tuple(float(o) for o in np.atleast_1d(offsets))
    viscosities = ((1.0, 1e-4, 1.0) if viscosities is None and len(offsets) == 2 else
                   (1.0, 1e3) if viscosities is None and len(offsets) == 1 else viscosities)
    if viscosities is None:
        raise ValueError(f"a laminate of {len(offsets)} interfaces needs --viscosities, {len(offsets) + 1} of them")
    nx, ny = (2 * int(n), max(1, int(n) // 2)) if isinstance(n, (int, np.integer)) and not isinstance(n, bool) else \
        mesh_shape(n, (160, 40))
    if alpha is not None:
        alpha = float(alpha)
        if not np.isfinite(alpha):
            raise ValueError(f"alpha must be finite, got {alpha!r}")
        offsets = tuple(o + (alpha - 0.5) * (BOX[3] - BOX[2]) / ny for o in offsets)
    exact = Laminate(angle, offsets, viscosities, tau=tau)  # checks the layers
    mesh = box_mesh(nx, ny, bounds=BOX, degree=element_by_name(element).degree)
    # the interpolant of the exact velocity on the sides carries a small flux where a kink meets a side:
    # a uniform normal correction of that size makes it vanish (as for the inclusions); Cut, which integrates
    # the data itself on its cut cells' sides, takes the exact velocity
    boundary, c = exact_sides(mesh, exact.velocity)
    regions = [(k, half_box(BOX, exact.n, off)) for k, off in enumerate(exact.offsets, start=1)]
    return define_model("laminate", mesh=mesh, element=element, boundary=boundary, materials=exact.region,
                        material_viscosity=exact.eta, exact=exact, regions=regions,
                        parameters={"angle": float(angle), "flux_correction": c,
                                    **({"alpha": alpha} if alpha is not None else {})})


register_model(ModelSpec("laminate", laminate, "alpha", None,
                         "layers at any angle under a shear along them, exact (default: the paper's shear zone, "
                         "contrast 1e-4, 0.013 thick at 10 degrees)", {"Q1": (160, 40), "Q2": (80, 20)},
                         {"angle": "angle", "offsets": "offsets", "viscosities": "viscosities"}))
