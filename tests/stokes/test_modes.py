"""Pressure modes the divergence cannot see, incompatible boundary data, and solves that fail."""

import numpy as np
import pytest

from picfem.analytic import Laminate
from picfem.cli import main
from picfem.models import build_problem, define_model, run_model
from picfem.stokes import discretise, solve_stokes
from picfem.stokes.errors import SolveNotConvergedError
from picfem.stokes.modes import IncompatibleBoundaryError
from picfem.measures.rates import convergence_rate


def tilted_layers(element="Q1", n=16, angle=5.0):
    """Three layers (1 / 0.5 / 1) tilted by ``angle`` in [0, 4] x [0, 1]: velocity prescribed on the left,
    right and bottom from the exact laminate, only vx on the top (whose normal stress is then zero)."""
    th = np.radians(angle)
    centre = np.array([2.0, 0.0])
    normal = np.array([-np.sin(th), np.cos(th)])
    offsets = [(np.array([2.0, y]) - centre) @ normal for y in (1 / 3, 2 / 3)]
    exact = Laminate(angle, offsets, [1.0, 0.5, 1.0], tau=1.0, pressure=np.sin(2 * th), origin=centre)

    def comp(k):
        return lambda xy: exact.velocity(xy)[:, k]

    boundary = {s: {"vx": comp(0), "vy": comp(1)} for s in ("left", "right", "bottom")}
    boundary["top"] = {"vx": comp(0)}
    return define_model("tilted-layers", box=(0, 4, 0, 1), n=(4 * n, n), element=element, boundary=boundary,
                        materials=exact.region, material_viscosity=exact.eta, exact=exact)


@pytest.mark.parametrize("element,cap", [("Q1", 2.5e-3), ("Q2", 1e-3), ("Q2-Q1", 1e-3)])
def test_tilted_layers_converge_and_their_error_falls_with_n(element, cap):
    ns = [8, 16, 32]
    runs = [run_model(tilted_layers(element, n)) for n in ns]
    err = [r.summary["errors"]["rms"]["vx"] for r in runs]
    for r in runs:
        assert r.summary["converged"] and r.summary["div_residual"] < 1e-12
    rate = convergence_rate(1.0 / np.asarray(ns, dtype=float), err)
    assert rate > 1.0 and err[-1] < cap
    sxy = [r.summary["errors"]["rms"]["sxy"] for r in runs]
    assert sxy[0] > sxy[1] > sxy[2]


def test_q1_finds_the_checkerboard_and_its_share_of_the_data_falls_with_n():
    fractions = []
    for n in (8, 16, 32):
        modes = run_model(tilted_layers("Q1", n)).summary["pressure_modes"]
        assert [m["mode"] for m in modes] == ["checkerboard"]
        fractions.append(modes[0]["fraction"])
        assert 0 < modes[0]["removed_divergence"] < 1e-2
    assert fractions[0] > fractions[1] > fractions[2] > 0
    # the paper's models: the constant only where every normal velocity is fixed
    assert [m["mode"] for m in run_model("solcx", n=9).summary["pressure_modes"]] == ["constant"]
    assert run_model("solcx", n=9).summary["pressure_modes"][0]["fraction"] < 1e-12


def _square(tmp_path):
    import json

    path = tmp_path / "sq.geojson"
    ring = [[0.25, 0.25], [0.75, 0.25], [0.75, 0.75], [0.25, 0.75], [0.25, 0.25]]
    path.write_text(json.dumps({"type": "FeatureCollection", "properties": {"box": [0, 1, 0, 1]},
                                "features": [{"type": "Feature", "properties": {"viscosity": 100.0},
                                              "geometry": {"type": "Polygon", "coordinates": [ring]}}]}))
    return path


@pytest.mark.parametrize("element", ["Q1", "Q2", "Q2-Q1"])
def test_no_normal_velocity_anywhere_is_a_translation_solved_to_rounding(tmp_path, element):
    # vy = 1 on both sides, vx = 0 on top and bottom, every normal velocity free: the flow is (0, 1)
    path = _square(tmp_path)
    r = run_model("geometry", element=element, n=16, model_options={
        "geometry": path, "boundary": {"left": "vy=1", "right": "vy=1", "top": "vx=0", "bottom": "vx=0"}})
    assert r.summary["converged"] and r.summary["div_residual"] < 1e-12
    v = r.solution.node_velocity
    assert np.abs(v[:, 0]).max() < 1e-10 and np.abs(v[:, 1] - 1).max() < 1e-10
    assert np.abs(r.solution.pressure).max() < 1e-8


@pytest.mark.parametrize("element", ["Q1", "Q2", "Q2-Q1"])
def test_a_net_inflow_through_a_closed_box_is_refused_with_its_size(element):
    problem = define_model("inflow", n=6, element=element,
                           boundary={"left": {"vx": 1.0, "vy": 0.0}, "right": "free-slip", "bottom": "free-slip",
                                     "top": "free-slip"}, viscosity=lambda xy: np.ones(len(xy)))
    with pytest.raises(IncompatibleBoundaryError, match=r"net inflow of 1\.0+e\+00.*leave one side's normal"):
        run_model(problem)


def test_a_solve_that_does_not_converge_raises_and_says_how_far_it_got():
    pr = build_problem("solcx", n=15)
    disc = discretise(pr.mesh)
    x = disc.qp.x.reshape(-1, 2)
    eta = pr.viscosity(x).reshape(pr.mesh.n_cells, -1)
    f = pr.body_force(x).reshape(pr.mesh.n_cells, disc.n_qp, 2)
    with pytest.raises(SolveNotConvergedError, match="did not converge: divergence residual") as info:
        solve_stokes(disc, eta, pr.bcs, body_force_qp=f, penalty=1e-2, max_iterations=1)
    assert info.value.div_residual > 1e-6 and info.value.iterations >= 1
    # the same with room to iterate converges
    assert solve_stokes(disc, eta, pr.bcs, body_force_qp=f, penalty=1e-2, max_iterations=50).div_residual < 1e-12


def test_a_failed_run_exits_3_with_converged_false_in_its_json_and_its_out_folder(tmp_path, capsys):
    import json

    path = _square(tmp_path)
    out = tmp_path / "out"
    code = main(["run", "geometry", "--geometry", str(path), "--n", "8", "--bc-left", "vx=1", "--json",
                 "--out", str(out)])
    assert code == 3
    captured = capsys.readouterr()
    summary = json.loads(captured.out)
    assert summary["converged"] is False and "net inflow" in summary["failure"] and summary["errors"] is None
    assert captured.err.count("\n") == 1 and captured.err.startswith("picfem: run failed:")
    written = json.loads((out / "geometry_Q1_8x8_exact_nodal.json").read_text())
    assert written["converged"] is False
    assert not list(out.glob("*.xdmf"))  # no fields of a failed run
