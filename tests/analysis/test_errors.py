import numpy as np
import pytest

from picfem.analysis import ErrorRule
from picfem.models import run_model
from picfem.measures.rates import convergence_rate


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


def test_errors_fall_at_the_elements_rates_where_the_interface_is_a_cell_edge():
    # SolCx, Q1, the jump on a cell edge, exact viscosity: velocity second order, pressure first, the
    # nodally averaged stress 1.5 on this uniform mesh (measured 1.46 and 1.51 between successive N)
    ns = np.array([8, 16, 32])
    errs = [run_model("solcx", n=int(n), interface=0.5).summary["errors"] for n in ns]
    expected = {"vx": 2.0, "vy": 2.0, "p": 1.0, "sxy": 1.5}
    for f, order in expected.items():
        rms = [e["rms"][f] for e in errs]
        rate = convergence_rate(1.0 / ns, rms)
        assert rate == pytest.approx(order, abs=0.2), (f, rms)
    assert errs[-1]["rms"]["vx"] < 0.02 and errs[-1]["rms"]["sxy"] < 0.04
    for e in errs:  # the maximum bounds the mean
        for f in expected:
            assert e["max_normalised"][f] >= e["rms"][f] * 0.5 > 0


def test_per_side_measure_is_the_standard_one_where_the_mesh_follows_the_interface():
    # SolCx with the jump on a cell edge: every cell holds one region, so the per-side measure's rule points see
    # the same exact values as the standard measure's; only the nodes differ (they are measured cell by cell,
    # each side against its own limit, where the standard measure takes x >= x_c's side at the interface)
    from picfem.measures.errors import ErrorEvaluator
    from picfem.models import run_model
    from picfem.recovery import recover

    r = run_model("solcx", n=16, interface=0.5, viscosity="exact", recovery="none")
    mesh, ex, sol = r.problem.mesh, r.problem.exact, r.solution
    stress = recover(sol, "nodal")
    plain = ErrorEvaluator(mesh, ex)(sol, stress)
    sided = ErrorEvaluator(mesh, ex, cell_region=ex.region(mesh.cell_centres))(sol, stress)
    for f in ("vx", "vy", "p", "sxx", "syy", "sxy"):
        assert np.isclose(sided["rms"][f], plain["rms"][f], rtol=1e-12)
    assert np.isclose(sided["max"]["vx"], plain["max"]["vx"], rtol=1e-12)
    # tau_xx jumps at x_c: nodal averaging's mean is half a jump from either side's limit, which the per-side
    # measure sees from the left too
    assert sided["max"]["sxx"] >= plain["max"]["sxx"]
    with pytest.raises(ValueError, match="cell_region"):
        ErrorEvaluator(mesh, ex, cell_region=np.zeros(3, dtype=int))


def test_exact_fields_in_blocks_equal_the_fields_at_once():
    from picfem.measures import errors
    from picfem.analytic.solcx import SolCx

    exact = SolCx(1.0, 1e6, 0.5)
    xy = np.random.default_rng(5).random((2 * errors._BLOCK + 123, 2))
    assert np.array_equal(errors.exact_fields(exact, xy), exact.fields(xy))
    region = (np.arange(len(xy)) % 3 == 0).astype(np.int64)  # each point measured against a given side
    assert np.array_equal(errors.exact_fields(exact, xy, region=region), exact.fields(xy, region=region))


@pytest.mark.parametrize("n, k", [(1, 6), (63, 6), (64, 6), (1000, 6), (283024, 6), (777, 3)])
def test_column_max_is_the_maximum_of_each_column(n, k):
    from picfem.measures.errors import column_max

    a = np.random.default_rng(n).normal(size=(n, k))
    assert np.array_equal(column_max(a), a.max(axis=0))
    a[n // 2, k - 1] = np.nan  # a NaN wins, as with max
    got = column_max(a)
    assert np.isnan(got[k - 1]) and np.array_equal(got[:-1], a[:, :-1].max(axis=0))


def test_the_bands_are_the_standard_measure_away_from_the_interface():
    from picfem.analytic import Inclusion, SimpleShear

    for model, v in (("solcx", "Element"), ("inclusion", "Gauss-Hm2"), ("simple-shear", "Direct")):
        e = run_model(model, n=33, param=0.35, viscosity=v).summary["errors"]
        for band in ("band_1h", "band_2h"):
            for f in ("vx", "sxy"):  # a part of the standard figures: never larger
                assert e[band]["max_normalised"][f] <= e["max_normalised"][f] + 1e-15
                assert e[band]["rms"][f] <= e["rms"][f] + 1e-15
        assert e["band_2h"]["max_normalised"]["sxy"] <= e["band_1h"]["max_normalised"]["sxy"] + 1e-15
    # Direct's worst stress lies at the interface: a cell away it is smaller (measured 0.078 against 0.20)
    d = run_model("simple-shear", n=75, param=0.35, viscosity="Direct").summary["errors"]
    assert d["band_1h"]["max_normalised"]["sxy"] < 0.5 * d["max_normalised"]["sxy"]
    # a smooth viscosity has no interface: every point is in the bands
    k = run_model("solkz", n=9, viscosity="Direct").summary["errors"]
    assert k["band_2h"]["rms"] == k["rms"] and k["band_2h"]["max"] == k["max"]
    assert np.allclose(SimpleShear(y_i=0.1).interface_distance([[0.3, 0.4]]), 0.3)
    assert np.allclose(Inclusion(r_c=0.2).interface_distance([[0.5, 0.0]]), 0.3)
