"""picfem against ASPECT's own regression outputs (see :mod:`picfem.analysis.aspect`)."""

import pytest

from picfem.analysis.aspect import ASPECT_NORMS, ASPECT_OUTPUTS, run_aspect_case


@pytest.mark.parametrize("model, n, averaging", list(ASPECT_OUTPUTS))
def test_reproduces_aspect(model, n, averaging):
    s = run_aspect_case(model, n, averaging)
    got = s["errors"]["aspect"]
    assert s["n_dofs"] == {4: 187, 16: 2467}[n]  # ASPECT's Stokes unknowns
    tol = 1e-5 if n == 4 else 1e-4
    for name, ref in zip(ASPECT_NORMS, ASPECT_OUTPUTS[(model, n, averaging)]):
        assert got[name] == pytest.approx(ref, rel=tol), name
