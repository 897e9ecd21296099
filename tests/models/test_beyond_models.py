"""The inclusion and SolKz models, and models of a user's own."""

import numpy as np
import pytest

from picfem.cli import main
from picfem.models import build_problem, define_model, run_model
from picfem.particles import make_swarm
from picfem.measures.rates import convergence_rate


def _rate(ns, errs, width):
    return convergence_rate([width / n for n in ns], errs)


@pytest.mark.parametrize("element,ns,vx_rate,p_rate", [("Q1", (15, 33, 75), 2.0, 1.0), ("Q2", (7, 17, 37), 3.0, 2.0)])
def test_solkz_converges_at_the_optimal_rates_with_the_exact_viscosity(element, ns, vx_rate, p_rate):
    e = [run_model("solkz", element=element, n=n, viscosity="exact").summary["errors"]["rms"] for n in ns]
    # the coarsest Q2 mesh is still pre-asymptotic: the last pair carries the rate
    assert _rate(ns[-2:], [x["vx"] for x in e[-2:]], 1.0) == pytest.approx(vx_rate, abs=0.25)
    assert _rate(ns, [x["p"] for x in e], 1.0) == pytest.approx(p_rate, abs=0.3)
    assert e[-1]["vx"] < (5e-3 if element == "Q1" else 2e-3)


def test_solkz_particles_carry_the_field_and_no_cell_is_mixed():
    pr = build_problem("solkz", n=9)
    sw = make_swarm(pr)
    assert np.allclose(sw.viscosity, np.exp(2 * pr.exact.B * sw.positions[:, 1]))
    assert not sw.mixed_cells().any()
    runs = {v: run_model("solkz", n=9, viscosity=v) for v in ("Direct", "Element", "Gauss-Hm2", "Node")}
    # with no mixed cell, Element and the Gauss means are Direct
    for v in ("Element", "Gauss-Hm2"):
        assert np.array_equal(runs[v].solution.eta_qp, runs["Direct"].solution.eta_qp)
    assert not np.array_equal(runs["Node"].solution.eta_qp, runs["Direct"].solution.eta_qp)
    assert runs["Direct"].summary["n_mixed_cells"] == 0


@pytest.mark.parametrize("model", ["inclusion", "inclusion-weak"])
def test_inclusion_runs_with_its_boundary_flux_balanced(model):
    r = run_model(model, n=15, param=0.15, viscosity="Direct")
    s = r.summary
    assert s["model"] == model and s["delta"] == 0.15 and s["contrast"] == (1e3 if model == "inclusion" else 1e-3)
    # the corrected boundary data is discretely divergence free: the constraint is met to rounding
    assert s["div_residual"] < 1e-12
    # a centre on the box's diagonal leaves the flux zero by symmetry (x <-> y reverses the flow)
    assert abs(r.problem.parameters["flux_correction"]) < 1e-15
    assert s["n_mixed_cells"] > 0 and s["errors"]["rms"]["vx"] < 0.2
    # both pressures at zero mean over the box
    p = r.solution.pressure
    assert abs((r.solution.disc.qp.dV.sum(axis=1) * p[:, 0]).sum()) < 1e-10


def test_inclusion_velocity_converges_with_the_exact_viscosity():
    errs = [run_model("inclusion-weak", n=n, viscosity="exact").summary["errors"]["rms"]["vx"] for n in (15, 33, 75)]
    assert errs[2] < errs[0]
    assert _rate((15, 33, 75), errs, 2.0) > 0.2


@pytest.mark.parametrize("argv,match", [
    (["run", "inclusion", "--contrast", "-1"], "contrast"),
    (["run", "inclusion", "--contrast", "nan"], "contrast"),
    (["run", "inclusion", "--delta", "1.2"], "delta must lie in"),
    (["run", "inclusion", "--delta", "0"], "delta must lie in"),
    (["run", "inclusion", "--n", "1", "--delta", "0.9"], "inside the box"),
    (["run", "solkz", "--solkz-B", "inf"], "B must be a finite"),
    (["run", "solcx", "--contrast", "10"], "inclusion, inclusion-weak, inclusion-offset models only"),
])
def test_bad_beyond_input_is_a_clear_error(argv, match, capsys):
    assert main(argv) == 2
    assert match in capsys.readouterr().err


def test_define_model_runs_like_a_paper_model():
    # a two-layer channel of our own: the same as simple shear, defined through the public function
    y_i = 0.1

    def layers(xy):
        return (xy[:, 1] > y_i).astype(int)

    mine = define_model("my-shear", box=(-1, 1, -1, 1), n=9, periodic_x=True,
                        boundary={"top": {"vx": 1.0, "vy": 0.0}, "bottom": {"vx": -1.0, "vy": 0.0}},
                        materials=layers, material_viscosity=[1.0, 1e3])
    ours = run_model(mine, viscosity="Element")
    paper = run_model("simple-shear", n=9, interface=y_i, viscosity="Element")
    assert np.allclose(ours.solution.velocity, paper.solution.velocity, atol=1e-12)
    assert ours.summary["model"] == "my-shear" and ours.summary["errors"] is None
    with pytest.raises(ValueError, match="unknown boundary"):
        define_model(boundary={"front": "free-slip"}, materials=layers, material_viscosity=[1, 2])
    with pytest.raises(ValueError, match="positive and finite"):
        define_model(materials=layers, material_viscosity=[1, -2])
    with pytest.raises(ValueError, match="either materials"):
        define_model(materials=layers, material_viscosity=[1, 2], viscosity=lambda xy: np.ones(len(xy)))
    with pytest.raises(ValueError, match="densities need gravity"):
        define_model(materials=layers, material_viscosity=[1, 2], material_density=[1, 2])


def test_define_model_with_densities_under_gravity_is_a_body_force():
    pr = define_model(n=4, boundary=dict.fromkeys(("left", "right", "bottom", "top"), "free-slip"),
                      materials=lambda xy: (xy[:, 1] > 0.5).astype(int), material_viscosity=[1.0, 1.0],
                      material_density=[1.0, 3.0], gravity=(0.0, -10.0))
    f = pr.body_force(np.array([[0.5, 0.2], [0.5, 0.8]]))
    assert np.allclose(f, [[0.0, -10.0], [0.0, -30.0]])
    assert pr.normalise_pressure


@pytest.mark.parametrize("element", ["Q1", "Q2"])
def test_boundary_flux_correction_removes_the_interpolants_flux(element):
    from picfem.analytic import Inclusion
    from picfem.mesh import box_mesh
    from picfem.models.analytic_models import boundary_flux_correction

    mesh = box_mesh(7, 7, bounds=(-1, 1, -1, 1), degree=2 if element == "Q2" else 1)
    ex = Inclusion(centre=(0.13, -0.05))
    c = boundary_flux_correction(mesh, ex.velocity)
    assert 1e-9 < abs(c) < 1e-2  # O(h^2) of the interpolant

    def corrected(xy):
        v = ex.velocity(xy)
        x, y = xy[:, 0], xy[:, 1]
        v[:, 0] -= c * np.sign(x) * (np.abs(np.abs(x) - 1) < 1e-12)
        v[:, 1] -= c * np.sign(y) * (np.abs(np.abs(y) - 1) < 1e-12)
        return v

    assert abs(boundary_flux_correction(mesh, corrected)) < 1e-15


def _geojson(tmp_path, features, props=None):
    import json

    path = tmp_path / "g.geojson"
    path.write_text(json.dumps({"type": "FeatureCollection", "properties": props or {}, "features": features}))
    return path


def _square(x0, y0, x1, y1, **props):
    return {"type": "Feature", "properties": props,
            "geometry": {"type": "Polygon", "coordinates": [[[x0, y0], [x1, y0], [x1, y1], [x0, y1], [x0, y0]]]}}


def test_geometry_model_from_geojson(tmp_path):
    path = _geojson(tmp_path, [_square(0.25, 0.25, 0.75, 0.75, viscosity=100.0, name="block"),
                               _square(0.4, 0.4, 0.6, 0.6, viscosity=0.01)], {"background": 2.0, "box": [0, 1, 0, 1]})
    pr = build_problem("geometry", n=8, geometry=path, boundary={"top": "vx=1", "bottom": "no-slip"})
    eta = pr.viscosity(np.array([[0.1, 0.1], [0.3, 0.3], [0.5, 0.5]]))
    assert np.allclose(eta, [2.0, 100.0, 0.01])  # later features paint over earlier ones
    r = run_model("geometry", n=16, viscosity="Element", model_options={"geometry": path, "boundary": {"top": "vx=1"}})
    assert r.summary["n_mixed_cells"] > 0 and r.summary["div_residual"] < 1e-12
    top = r.problem.mesh.boundaries["top"]
    x = r.problem.mesh.nodes[top, 0]
    # at the corners the free-slip sides' normal component wins over the top's tangential one
    assert np.allclose(r.solution.node_velocity[top, 0], np.where((x > 0) & (x < 1), 1.0, 0.0))
    assert main(["run", "geometry", "--geometry", str(path), "--n", "8x8", "--bc-left", "vy=linear:0:1",
                 "--viscosity", "Direct", "--json"]) == 0
    # an inflow on the left with every other side closed: volume is not conserved, the run fails (exit 3)
    assert main(["run", "geometry", "--geometry", str(path), "--n", "8x8", "--bc-left", "vx=linear:0:1",
                 "--viscosity", "Direct", "--json"]) == 3


@pytest.mark.parametrize("content,match", [
    ("not json", "not valid JSON"),
    ('{"type": "FeatureCollection", "features": []}', "at least one feature"),
    ('{"type": "FeatureCollection", "features": [{"type": "Feature", "properties": {"viscosity": 1},'
     ' "geometry": {"type": "LineString", "coordinates": [[0, 0], [1, 1]]}}]}', "Polygon or MultiPolygon"),
    ('{"type": "FeatureCollection", "features": [{"type": "Feature", "properties": {"name": "x"},'
     ' "geometry": {"type": "Polygon", "coordinates": [[[0, 0], [1, 0], [1, 1], [0, 0]]]}}]}', "feature 0 \\('x'\\)"),
    ('{"type": "FeatureCollection", "features": [{"type": "Feature", "properties": {"viscosity": -3},'
     ' "geometry": {"type": "Polygon", "coordinates": [[[0, 0], [1, 0], [1, 1], [0, 0]]]}}]}', "positive and finite"),
])
def test_geometry_bad_files_are_clear_errors(tmp_path, content, match, capsys):
    path = tmp_path / "bad.geojson"
    path.write_text(content)
    assert main(["run", "geometry", "--geometry", str(path), "--box", "0,1,0,1", "--n", "4x4"]) == 2
    assert __import__("re").search(match, capsys.readouterr().err)


def test_geometry_option_errors(tmp_path, capsys):
    path = _geojson(tmp_path, [_square(5, 5, 6, 6, viscosity=10.0)])
    assert main(["run", "geometry", "--geometry", str(path), "--box", "0,1,0,1"]) == 2
    assert "wholly outside the box" in capsys.readouterr().err
    assert main(["run", "geometry", "--geometry", str(path)]) == 2
    assert "needs a box" in capsys.readouterr().err
    assert main(["run", "solcx", "--geometry", str(path)]) == 2
    assert "geometry model only" in capsys.readouterr().err
    path = _geojson(tmp_path, [_square(0.2, 0.2, 0.4, 0.4, viscosity=10.0)], {"box": [0, 1, 0, 1]})
    assert main(["run", "geometry", "--geometry", str(path), "--bc-top", "vz=3"]) == 2
    assert "--bc-top" in capsys.readouterr().err


def test_features_of_the_same_properties_are_one_material(tmp_path):
    """A plate and its slab drawn as two polygons of one viscosity: one material, so Fitted fits it."""
    plate = _square(0.0, 0.6, 1.0, 0.75, viscosity=100.0, name="plate")
    slab = {"type": "Feature", "properties": {"viscosity": 100.0, "name": "slab"},
            "geometry": {"type": "Polygon", "coordinates": [[[0.55, 0.6], [0.7, 0.6], [0.45, 0.3], [0.35, 0.35],
                                                             [0.55, 0.6]]]}}
    path = _geojson(tmp_path, [plate, slab], {"background": 1.0, "box": [0, 1, 0, 1]})
    pr = build_problem("geometry", n=16, geometry=path, boundary={"top": "vx=1,vy=0"})
    assert list(pr.material_viscosity) == [1.0, 100.0]
    assert [k for k, _ in pr.info.regions] == [1, 1]
    assert np.array_equal(pr.material_at(np.array([[0.5, 0.7], [0.45, 0.4], [0.1, 0.1]])), [1, 1, 0])
    r = run_model(pr, viscosity="Fitted", recovery="sides")
    assert r.summary["viscosity_used"] == "Fitted"  # two materials: no fallback to Direct
    # a feature painted over by a later one is still found out, by feature, not by material
    hidden = _square(0.1, 0.62, 0.2, 0.7, viscosity=5.0, name="hidden")
    path2 = _geojson(tmp_path, [hidden, plate], {"background": 1.0, "box": [0, 1, 0, 1]})
    with pytest.raises(ValueError, match="hidden"):
        run_model("geometry", n=16, viscosity="Direct", model_options={"geometry": path2})
