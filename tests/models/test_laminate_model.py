import numpy as np
import pytest

from picfem.cli import main
from picfem.measures.rates import convergence_rate
from picfem.models import run_model


@pytest.mark.parametrize("element", ["Q1", "Q2", "Q2-Q1"])
def test_layers_along_cell_edges_are_reproduced_to_rounding(element):
    # a piecewise-linear velocity whose kink lies on a row of cell edges is in the discrete space
    r = run_model("laminate", element=element, n="16x4", model_options={"angle": 0.0, "offsets": [0.0],
                                                                         "viscosities": [1.0, 1e3]})
    e = r.summary["errors"]
    assert e["rms"]["vx"] < 1e-10 and e["max_normalised"]["sxy"] < 1e-9
    assert r.summary["viscosity_used"] == "exact"


def test_an_oblique_interface_converges_and_the_papers_zone_runs():
    ns = ["40x10", "80x20", "160x40"]
    opts = {"angle": 30.0, "offsets": [0.013], "viscosities": [1.0, 1e3]}
    err = [run_model("laminate", n=n, viscosity="Element", model_options=opts).summary["errors"]["rms"]["vx"]
           for n in ns]
    assert convergence_rate([4 / 40, 4 / 80, 4 / 160], err) > 0.7 and err[-1] < 5e-3  # measured 8.3e-3, 3.8e-3, 2.7e-3
    zone = run_model("laminate", n="80x20", viscosity="Gauss-Hm2").summary  # the default: the paper's shear zone
    assert zone["converged"] and zone["div_residual"] < 1e-9
    assert [m["mode"] for m in zone["pressure_modes"]] == ["constant", "checkerboard"]


def test_laminate_options_belong_to_the_laminate(capsys):
    assert main(["run", "solcx", "--angle", "10"]) == 2
    assert "--angle applies to the laminate model only" in capsys.readouterr().err
    assert main(["run", "laminate", "--n", "8x2", "--offsets", "0.1,0.0", "--viscosities", "1,2,3"]) == 2
    assert "strictly increasing" in capsys.readouterr().err
    assert main(["run", "laminate", "--n", "8x2", "--offsets", "0.1", "--viscosities", "1,2,3"]) == 2
    assert "needs 2 positive" in capsys.readouterr().err
    assert np.isfinite(run_model("laminate", n="8x2").summary["errors"]["rms"]["vx"])


def test_the_laminate_member_shifts_the_layers_by_cell_heights():
    from picfem.models import build_problem

    base = build_problem("laminate", n=10, param=0.5).exact
    moved = build_problem("laminate", n=10, param=0.9).exact
    assert np.allclose(moved.offsets - base.offsets, 0.4 * 1.0 / 5)  # (alpha - 0.5) cell heights
    assert build_problem("laminate", n=10, param=0.5).mesh.shape == (20, 5)


def test_the_off_centre_inclusion_has_several_radii_and_converges():
    from picfem.models import build_problem

    radii = [build_problem("inclusion-offset", n=15, param=d).exact.r_c for d in (0.1, 0.5, 0.9)]
    assert np.allclose(radii, [0.165, 0.225, 0.285])
    ns = (15, 33, 75)
    err = [run_model("inclusion-offset", n=n, param=0.35, viscosity="exact").summary["errors"]["rms"]["vx"] for n in ns]
    assert convergence_rate([2 / n for n in ns], err) > 0.8 and err[-1] < 0.02  # measured 0.069, 0.031, 0.013
