"""ASPECT's regression outputs for the inclusion and SolKz, and picfem's runs of the same setups.

ASPECT's tests ``inclusion_2`` / ``inclusion_4`` and ``sol_kz_2`` / ``sol_kz_4``
(4 x 4 and 16 x 16 cells): Q2-Q1, 3 x 3 Gauss points for the assembly, the
exact viscosity at them; the inclusion (viscosity 1e3, radius 0.2, centred in
ASPECT's [0, 2]^2, picfem's [-1, 1]^2) with the exact velocity on every side and
volume normalisation; SolKz (viscosity exp(2 B y), B = ln(1e6) / 2, density
-sin(2 y) cos(3 pi x)) with free slip and surface normalisation. The outputs
without averaging are those ASPECT's repository stored (its solver stops at a
relative residual of 1e-7); those with ``project to Q1 only viscosity`` are its
current tests'.
"""

from __future__ import annotations

__all__ = ["ASPECT_OUTPUTS", "ASPECT_NORMS", "run_aspect_case"]

#: The order in which ASPECT prints its norms.
ASPECT_NORMS = ("u_L1", "p_L1", "u_L2", "p_L2")

#: (model, cells per side, averaging) -> ASPECT's u_L1, p_L1, u_L2, p_L2.
ASPECT_OUTPUTS = {
    ("inclusion", 4, "none"): (4.145862e-02, 5.044059e-01, 2.432440e-02, 3.912138e-01),
    ("inclusion", 16, "none"): (1.101012e-01, 1.242385e+00, 5.763683e-02, 1.475816e+00),
    ("solkz", 4, "none"): (5.054535e-06, 1.492377e-02, 7.343797e-06, 1.993996e-02),
    ("solkz", 16, "none"): (9.024062e-08, 6.588213e-04, 2.330062e-07, 1.068890e-03),
    ("inclusion", 4, "project-q1"): (1.013775, 13.50377, 0.4460692, 8.286918),
    ("solkz", 4, "project-q1"): (5.289654e-06, 0.01448581, 7.353715e-06, 0.0193413),
}


def run_aspect_case(model: str, n: int, averaging: str = "none") -> dict:
    """picfem's run of ASPECT's setup for ``model`` (``inclusion`` or ``solkz``) on ``n x n`` cells: its summary."""
    from ..models.run import run_model

    return run_model(model, element="Q2-Q1", n=n, viscosity="exact", quadrature=3, recovery="none",
                     averaging=averaging, pressure_normalisation="surface" if model == "solkz" else "volume").summary
