"""The body-fitted reference: exact where the solution lies in its space, optimal rates, convergence records, errors."""

import json
import subprocess
import sys

import numpy as np
import pytest
import shapely

from picfem.models import define_model
from picfem.models.base import get_model
from picfem.reference import (MeshSizes, ReferenceNotConvergedError, build_reference, load_reference, solve_stokes,
                              triangulate)
from picfem.reference.field import ReferenceField, read_field, write_field
from picfem.reference.field import _p2_values as _p2
from picfem.reference.mesh import corners, interface_distance
from picfem.stokes.bc import Dirichlet


def _problem(name, **kw):
    return get_model(name).build(element="Q1", interface=None, **kw)


def _field(problem, sizes):
    tri = triangulate(problem.mesh.bounds, problem.info.regions, sizes, tips=problem.info.tips)
    sol = solve_stokes(tri, problem.material_viscosity[tri.material], problem.bcs, problem.mesh.bounds,
                       body_force=problem.body_force, exact=problem.exact)
    return tri, sol, ReferenceField.from_solution(sol)


def test_a_quadratic_flow_is_reproduced_to_rounding():
    """u = (x^2 + y, -2xy) with f = (-2, 0), uniform viscosity: in the P2 space, so exact."""
    box = (0.0, 1.0, 0.0, 1.0)
    tri = triangulate(box, [], MeshSizes(0.2, 0.2, 0.2))

    def u(xy):
        return np.stack([xy[:, 0] ** 2 + xy[:, 1], -2 * xy[:, 0] * xy[:, 1]], axis=1)

    bcs = [Dirichlet(s, c, (lambda xy, c=c: u(xy)[:, c])) for s in ("left", "right", "bottom", "top") for c in (0, 1)]
    sol = solve_stokes(tri, np.ones(tri.n_elements), bcs, box, body_force=lambda xy: np.tile([-2.0, 0.0], (len(xy), 1)))
    f = ReferenceField.from_solution(sol)
    xy = f.node_positions().reshape(-1, 2)
    assert np.abs(sol.velocity.reshape(-1, 2) - u(xy)).max() < 1e-12
    tau = sol.stress.reshape(-1, 3)  # 2 sym grad u: (4x, -4x, 1 - 2y)
    assert np.abs(tau - np.column_stack([4 * xy[:, 0], -4 * xy[:, 0], 1 - 2 * xy[:, 1]])).max() < 1e-11
    assert np.abs(sol.pressure).max() < 1e-10


def test_laminate_thin_zone_is_exact_on_its_fitted_mesh():
    """The paper's zone (0.013 thick at 10 degrees, contrast 1e-4): piecewise-linear velocity, exact per layer."""
    p = _problem("laminate", n=8)
    tri, sol, f = _field(p, MeshSizes(0.013, 0.5, 0.013, grading=1.0))
    assert set(np.unique(tri.material)) == {0, 1, 2}
    xy = f.node_positions().reshape(-1, 2)
    region = np.repeat(tri.material, 6)
    ex = p.exact.fields(xy, region=region)
    scale = np.abs(ex[:, 5]).max()
    assert np.abs(sol.velocity.reshape(-1, 2) - ex[:, :2]).max() < 1e-9 * np.abs(ex[:, :2]).max()
    assert np.abs(sol.stress.reshape(-1, 3)[:, 2] - ex[:, 5]).max() < 1e-8 * scale


def test_solcx_converges_at_the_optimal_rates():
    p = _problem("solcx", n=16)
    errs = []
    for h in (0.1, 0.05, 0.025):
        tri, sol, f = _field(p, MeshSizes(h, h, h, grading=1.0))
        xy = f.node_positions().reshape(-1, 2)
        ex = p.exact.fields(xy, region=np.repeat(tri.material, 6))
        errs.append((np.abs(sol.velocity.reshape(-1, 2) - ex[:, :2]).max(),
                     np.abs(sol.stress.reshape(-1, 3)[:, 2] - ex[:, 5]).max()))
    errs = np.array(errs)
    rates = np.log2(errs[:-1] / errs[1:])
    # velocity O(h^3) less the interface's corner effects, stress O(h^2): measured 2.6-2.6 and 1.6-1.9
    assert rates[:, 0].min() > 2.3, rates
    assert rates[:, 1].min() > 1.4, rates
    assert errs[-1, 1] < 0.1 * np.abs(p.exact.fields(xy)[:, 5]).max(), errs


def test_inclusion_record_converges_and_carries_the_exact_errors(tmp_path):
    p = _problem("inclusion", n=16)
    rec = build_reference(p, tmp_path, levels=3, sizes=MeshSizes(0.1, 0.4, 0.1, grading=1.0))
    # quadratic triangles follow the circle: the optimal rates (measured per halving: RMS vx 2.64, 2.93;
    # RMS sxy 1.61, 1.93; max sxy 1.74, 1.91)
    for field, norm, rate in (("vx", "rms", 2.4), ("sxy", "rms", 1.5), ("sxy", "max_normalised", 1.5)):
        e = np.array([lv["errors"][norm][field] for lv in rec["levels"]])
        assert (np.log2(e[:-1] / e[1:]) > rate).all(), (field, norm, e)
    assert rec["converged"] and len(rec["convergence"]) == 3
    assert rec["convergence"][-1]["rms_diff"] is None
    d = [c["rms_diff"]["sxy"] for c in rec["convergence"][:-1]]
    assert d[1] < 0.6 * d[0]
    assert rec["uncertainty"] == rec["convergence"][-2]["rms_diff"]
    ref = load_reference(tmp_path)
    assert ref.field.mesh.n_elements == rec["levels"][-1]["n_elements"]
    # the field read back is the one written, at any point
    xy = np.array([[0.5, 0.5], [-0.3, 0.7], [0.0, 0.0]])
    assert np.allclose(ref.stress_at(xy), p.exact.stress(xy)[:, [0, 1, 0], [0, 1, 1]], atol=0.05)
    # on the curved triangles a point is found in the triangle that holds it, sliver beside the chord included
    curved = ref.field._curved  # read back from the triangle6 file: its edge nodes on the circle
    assert 0 < curved.sum() < len(curved)
    X = ref.field.positions[curved]
    mid = X[:, 3:].reshape(-1, 2)  # nodes on the circle (and other edge nodes of curved triangles)
    cell, lam = ref.field.locate(mid)
    assert np.allclose(np.einsum("na,nad->nd", _p2(lam), ref.field.positions[cell]), mid, atol=1e-12)


def test_field_files_round_trip(tmp_path):
    p = _problem("solcx", n=8)
    _, _, f = _field(p, MeshSizes(0.1, 0.1, 0.1))
    write_field(f, tmp_path / "lv")
    g = read_field(tmp_path / "lv")
    xy = np.random.default_rng(0).uniform(0.01, 0.99, (200, 2))
    assert np.allclose(f.stress_at(xy), g.stress_at(xy), rtol=0, atol=1e-12)
    assert np.array_equal(g.mesh.material, f.mesh.material)


def test_a_record_that_does_not_converge_is_refused(tmp_path):
    p = _problem("solcx", n=8)
    build_reference(p, tmp_path, levels=2, sizes=MeshSizes(0.1, 0.1, 0.1))
    rec = json.loads((tmp_path / "reference.json").read_text())
    rec["converged"] = False
    (tmp_path / "reference.json").write_text(json.dumps(rec))
    with pytest.raises(ReferenceNotConvergedError, match="did not converge"):
        load_reference(tmp_path)
    assert load_reference(tmp_path, allow_unconverged=True).summary["converged"] is False


def test_convergence_flag_follows_the_differences():
    from picfem.reference.build import judge_convergence

    d = lambda a, b: {"sxy": a, "sII": b}  # noqa: E731
    assert judge_convergence([d(4.0, 4.0), d(1.0, 1.0)]) is True
    assert judge_convergence([d(4.0, 4.0), d(1.0, 3.5)]) is False  # sII does not shrink
    assert judge_convergence([d(1.0, 1.0), d(1.2, 1.2)]) is False
    assert judge_convergence([d(1e-14, 1e-14), d(3e-14, 3e-14)], floor=1e-12) is True  # exact: rounding
    assert judge_convergence([d(1.0, 1.0)]) is None  # two levels: no trend
    p = _problem("solcx", n=8)
    rec = build_reference(p, None, levels=3, sizes=MeshSizes(0.05, 0.05, 0.05, grading=1.0))
    assert rec["converged"] is True and rec["rates"][0]["sxy"] > 1.0


@pytest.mark.parametrize("shape, match", [
    (shapely.Polygon([(0.2, 0.2), (0.8, 0.8), (0.8, 0.2), (0.2, 0.8)]), "not a valid polygon"),
    (shapely.Polygon([(2.0, 2.0), (3.0, 2.0), (3.0, 3.0)]), "outside the box"),
    (shapely.box(0.2, 0.5, 0.8, 0.502), "thinner than the interface element size"),
])
def test_geometries_gmsh_cannot_take_are_errors_naming_the_material(shape, match):
    p = define_model("custom", n=8, boundary=dict.fromkeys(("left", "right", "bottom", "top"), "no-slip"),
                     materials=lambda xy: np.zeros(len(xy), dtype=np.int64), material_viscosity=[1.0, 10.0],
                     regions=[(1, shape)])
    with pytest.raises(ValueError, match=match) as err:
        build_reference(p, None, levels=2, sizes=MeshSizes(0.05, 0.1, 0.05))
    assert "material 1" in str(err.value)


@pytest.mark.parametrize("model, match", [("simple-shear", "periodic"), ("solkz", "viscosity field")])
def test_models_a_reference_cannot_take(model, match):
    with pytest.raises(ValueError, match=match):
        build_reference(_problem(model, n=8), None)


def test_sharp_corners_and_interface_distance():
    p = _problem("shear-zone")
    c = corners(p.info.regions, p.mesh.bounds)
    assert len(c) == 4 and np.allclose(np.sort(np.abs(c[:, 0])), 21.0)
    xy = np.array([[0.0, 0.0], [0.0, 5.0]])
    d = interface_distance(p.info.regions, p.mesh.bounds, xy)
    assert d[0] == pytest.approx(0.13, rel=1e-6)
    assert d[1] == pytest.approx(5.0 * np.cos(np.radians(10.0)) - 0.13, rel=1e-9)  # to the zone's upper face


def test_cli_reference_json(tmp_path):
    out = subprocess.run([sys.executable, "-m", "picfem.cli", "reference", "laminate", "--n", "8", "--levels", "2",
                          "--h-interface", "0.013", "--h-far", "0.5", "--grading", "1", "--out", str(tmp_path),
                          "--json"], capture_output=True, text=True, check=True)
    rec = json.loads(out.stdout)
    assert [c["level"] for c in rec["convergence"]] == [0, 1]
    first = rec["convergence"][0]
    assert first["n_elements"] > 0 and set(first["rms_diff"]) == {"sxy", "sII"}
    assert first["rms_diff"]["sxy"] < 1e-8  # both levels exact
    assert rec["errors"]["max_normalised"]["sxy"] < 1e-8
    assert rec["converged"] is None  # two levels: a difference, no trend
    assert (tmp_path / "level_1.xdmf").exists() and (tmp_path / "level_1.h5").exists()


def test_cli_compare_against_a_reference_folder(tmp_path):
    ref = tmp_path / "ref"
    run = tmp_path / "runs"
    subprocess.run([sys.executable, "-m", "picfem.cli", "reference", "solcx", "--n", "8", "--levels", "2",
                    "--h-interface", "0.05", "--h-far", "0.05", "--out", str(ref), "--json"], check=True,
                   capture_output=True)
    subprocess.run([sys.executable, "-m", "picfem.cli", "run", "solcx", "--n", "8", "--viscosity", "Element",
                    "--out", str(run)], check=True, capture_output=True)
    out = subprocess.run([sys.executable, "-m", "picfem.cli", "compare", str(run), "--reference", str(ref), "--json",
                          "--no-figures"], capture_output=True, text=True, check=True)
    res = json.loads(out.stdout)
    assert res["reference"].startswith("solcx body-fitted")
    assert set(res["reference_uncertainty"]) == {"sxy", "sII"}
    # Element at 8 x 8 is off the converged solution by far more than the reference's uncertainty
    assert res["exceeds_uncertainty"] == {"sxy": True, "sII": True}
    assert res["difference"]["rms"]["sxy"] > 10 * res["reference_uncertainty"]["sxy"]


def test_a_net_inflow_is_refused():
    from picfem.stokes.modes import IncompatibleBoundaryError

    p = define_model("inflow", n=8, boundary={"left": {"vx": 1.0, "vy": 0.0}, "right": "no-slip",
                                              "bottom": "no-slip", "top": "no-slip"},
                     materials=lambda xy: (xy[:, 0] > 0.5).astype(np.int64), material_viscosity=[1.0, 10.0],
                     regions=[(1, shapely.box(0.5, 0.0, 1.0, 1.0))])
    with pytest.raises(IncompatibleBoundaryError, match="net inflow"):
        build_reference(p, None, levels=2, sizes=MeshSizes(0.1, 0.1, 0.1))
