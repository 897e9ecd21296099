import pytest

from picfem.analysis import ErrorRule
from picfem.models import run_model


def test_error_figures_do_not_move_with_a_finer_rule():
    fine = ErrorRule(base=(4, 3), fine=(16, 3))
    for model, element, n in [("solcx", "Q1", 15), ("solcx", "Q2", 7), ("simple-shear-distorted", "Q1", 15)]:
        a = run_model(model, element=element, n=n, param=0.35 if model == "solcx" else 0.8).summary["errors"]
        b = run_model(model, element=element, n=n, param=0.35 if model == "solcx" else 0.8,
                      error_rule=fine).summary["errors"]
        for f in ("vx", "sxy"):
            assert a["rms"][f] == pytest.approx(b["rms"][f], rel=2e-3)


def test_exact_solution_has_zero_error():
    # interface on a cell edge with exact viscosity: simple shear is reproduced
    e = run_model("simple-shear", n=5, param=1.0).summary["errors"]
    assert e["rms"]["vx"] < 1e-12
    assert e["rms"]["p"] is None and e["max"]["p"] < 1e-8  # exact p = 0: no relative figure
    assert e["max_normalised"]["sxy"] < 1e-9


def test_errors_are_nonzero_when_wrong():
    e = run_model("solcx", n=8, interface=0.5).summary["errors"]
    for f in ("vx", "vy", "p", "sxx", "syy", "sxy"):
        assert 1e-6 < e["rms"][f] < 0.5
        assert e["max"][f] > 0 and 0 < e["max_normalised"][f] < 1.5
