"""picfem against ASPECT's own regression outputs (tests/inclusion_2, sol_kz_2, inclusion_4, sol_kz_4).

ASPECT's setups: Q2-Q1, 3 x 3 Gauss points for the assembly, the exact
viscosity at the quadrature points; the inclusion (viscosity 1e3, radius 0.2,
centred in ASPECT's [0, 2]^2, picfem's [-1, 1]^2) with the exact velocity on
every side and volume normalisation; SolKz (viscosity exp(2 B y), B = ln(1e6)/2,
density -sin(2 y) cos(3 pi x)) with free slip and surface normalisation. Its
errors integrate with 4 x 4 Gauss points per cell. The outputs without
averaging are those its repository stored (solver tolerance 1e-7); those with
``project to Q1 only viscosity`` are its current tests' (the issue's numbers).
"""

import pytest

from picfem.models import run_model

# (model, N, averaging) -> u_L1, p_L1, u_L2, p_L2 as ASPECT prints them
ASPECT = {
    ("inclusion", 4, "none"): (4.145862e-02, 5.044059e-01, 2.432440e-02, 3.912138e-01),
    ("inclusion", 16, "none"): (1.101012e-01, 1.242385e+00, 5.763683e-02, 1.475816e+00),
    ("solkz", 4, "none"): (5.054535e-06, 1.492377e-02, 7.343797e-06, 1.993996e-02),
    ("solkz", 16, "none"): (9.024062e-08, 6.588213e-04, 2.330062e-07, 1.068890e-03),
    ("inclusion", 4, "project-q1"): (1.013775, 13.50377, 0.4460692, 8.286918),
    ("solkz", 4, "project-q1"): (5.289654e-06, 0.01448581, 7.353715e-06, 0.0193413),
}


@pytest.mark.parametrize("model, n, averaging", list(ASPECT))
def test_reproduces_aspect(model, n, averaging):
    s = run_model(model, element="Q2-Q1", n=n, viscosity="exact", quadrature=3, recovery="none",
                  averaging=averaging, pressure_normalisation="surface" if model == "solkz" else "volume").summary
    got = s["errors"]["aspect"]
    assert s["n_dofs"] == {4: 187, 16: 2467}[n]  # ASPECT's Stokes unknowns
    tol = 1e-5 if n == 4 else 1e-4
    for name, ref in zip(("u_L1", "p_L1", "u_L2", "p_L2"), ASPECT[(model, n, averaging)]):
        assert got[name] == pytest.approx(ref, rel=tol), name
