"""Fitting the mesh to the particles' interface (picfem.mesh.fit) and the Fitted scheme."""

import logging

import numpy as np
import pytest

from picfem.fem.mapping import jacobian
from picfem.fem.quadrature import gauss_legendre
from picfem.mesh.fit import InterfaceFitError, fit_mesh_to_particles
from picfem.models import run_model
from picfem.models.run import prepare_run
from picfem.measures.rates import convergence_rate


def _min_det(mesh):
    pts = np.concatenate([mesh.element.nodes, gauss_legendre(5).points])
    J = jacobian(mesh.cell_coords, mesh.element.gradients(pts))
    return (J[..., 0, 0] * J[..., 1, 1] - J[..., 0, 1] * J[..., 1, 0]).min()


@pytest.mark.parametrize("element, n", [("Q1", 9), ("Q2", 5)])
def test_interface_on_a_cell_edge_is_left_alone_and_exact(element, n):
    # alpha = 1: the interface is the top edge of the middle row; no cell mixes, nothing moves
    s = run_model("simple-shear", element=element, n=n, param=1.0, viscosity="Fitted").summary
    assert "fit" not in s
    e = s["errors"]["max"]
    assert e["vx"] < 1e-11 and e["sxy"] < 1e-8


@pytest.mark.parametrize("model, members", [("simple-shear", (0.1, 0.35, 0.5, 0.9)),
                                            ("simple-shear-distorted", (0.1, 0.3, 0.6, 0.8)),
                                            ("solcx", (0.1, 0.35, 0.5, 0.9)),
                                            ("inclusion", (0.1, 0.5, 0.9))])
@pytest.mark.parametrize("element, n", [("Q1", 15), ("Q1", 33), ("Q2", 7), ("Q2", 17)])
def test_fitted_meshes_stay_valid(model, members, element, n):
    for p in members:
        ctx = prepare_run(model, element=element, n=n, param=p)
        sw = ctx.swarm()
        fit = fit_mesh_to_particles(ctx.problem.mesh, sw.positions, sw.material)
        assert _min_det(fit.mesh) > 0, (model, element, n, p)
        assert fit.mesh.n_cells == ctx.problem.mesh.n_cells
        # boundary nodes stay on their sides
        for side, k, v in (("left", 0, ctx.problem.mesh.bounds[0]), ("bottom", 1, ctx.problem.mesh.bounds[2])):
            assert np.allclose(fit.mesh.nodes[ctx.problem.mesh.boundaries[side], k], v)


def test_straight_interfaces_are_not_cut_after_the_fit():
    for model, p in (("simple-shear", 0.35), ("simple-shear-distorted", 0.8), ("solcx", 0.35)):
        r = run_model(model, n=33, param=p, viscosity="Fitted")
        assert r.summary["fit"]["cut_cells"] == 0, model
        # independently of the fit's own count: the particles located afresh in the moved mesh. The fitted line
        # is the particles' estimate of the interface, within about a particle spacing of it: measured, 10, 24
        # and 11 cells keep 1-3 particles (of 32) of the other material, none more
        sw = r.swarm
        mixed = sw.mixed_cells()
        assert mixed.sum() <= 25 and sw.material_counts[mixed].min(axis=1).max() <= 3, model


def test_an_unseen_sliver_still_gives_a_valid_mesh():
    # very few particles per cell: many cells see one material only although the interface crosses them
    for p in (0.05, 0.5, 0.97):
        ctx = prepare_run("solcx", n=15, param=p, ppc=4)
        sw = ctx.swarm()
        fit = fit_mesh_to_particles(ctx.problem.mesh, sw.positions, sw.material)
        assert _min_det(fit.mesh) > 0


def test_more_than_two_materials_falls_back_with_a_warning(caplog):
    ctx = prepare_run("simple-shear", n=9, param=0.35)
    sw = ctx.swarm()
    three = sw.material.copy()
    three[: len(three) // 3] = 2
    with pytest.raises(InterfaceFitError, match="3 materials"):
        fit_mesh_to_particles(ctx.problem.mesh, sw.positions, three)
    import dataclasses

    from picfem.models.pipeline import Pipeline

    swarm = dataclasses.replace(sw, material=three, material_viscosity=np.array([1.0, 1e3, 10.0]))
    with caplog.at_level(logging.WARNING):
        placement = Pipeline(ctx, viscosity="Fitted").place(swarm)
    assert "falls back to Direct" in caplog.text
    assert placement.fit is None and placement.problem.mesh is ctx.problem.mesh and placement.swarm is swarm


@pytest.mark.parametrize("element, ns", [("Q1", (15, 33, 75)), ("Q2", (7, 17, 37))])
def test_fitted_max_stress_converges_on_simple_shear_and_solcx(element, ns):
    h = 1.0 / np.array(ns)
    for model, members in (("simple-shear", (0.1, 0.35, 0.9)), ("solcx", (0.1, 0.35, 0.9))):
        err = [np.mean([run_model(model, element=element, n=n, param=p, viscosity="Fitted").summary["errors"]
                        ["max_normalised"]["sxy"] for p in members]) for n in ns]
        assert convergence_rate(h, err) > 0.5, (model, element, err)
        assert err[-1] < 0.05


def test_fitted_beats_every_paper_method_on_the_distorted_mesh():
    fitted = run_model("simple-shear-distorted", n=33, param=0.8, viscosity="Fitted").summary["errors"]
    for v in ("Direct", "Element", "Gauss-Hm2", "Gauss-Am2"):
        other = run_model("simple-shear-distorted", n=33, param=0.8, viscosity=v).summary["errors"]
        assert fitted["max_normalised"]["sxy"] < 0.1 * other["max_normalised"]["sxy"], v
        assert fitted["rms"]["vx"] < other["rms"]["vx"], v


def test_a_band_thinner_than_the_smoothing_is_not_lost(caplog):
    from picfem.models import define_model

    # a weak band 0.8 cells thick, oblique: smoothed over a cell or more its share never reaches one half
    n = 40
    band = lambda xy: (np.abs(np.asarray(xy)[:, 1] - 0.3 * np.asarray(xy)[:, 0] - 0.35) < 0.4 / n).astype(np.int64)  # noqa: E731
    problem = define_model("band", n=n, boundary={"left": "free-slip", "right": "free-slip", "bottom": "no-slip",
                                                  "top": {"vx": 1.0, "vy": 0.0}},
                           materials=band, material_viscosity=[1.0, 1e-3])
    ctx = prepare_run(problem)
    sw = ctx.swarm()
    try:
        fit = fit_mesh_to_particles(problem.mesh, sw.positions, sw.material, cell=sw.cell)
    except InterfaceFitError as exc:
        assert "thinner" in str(exc)
    else:  # the fit kept every pure cell it left alone
        same = ~np.any(fit.mesh.nodes != problem.mesh.nodes, axis=1)[problem.mesh.cells].any(axis=1)
        pure = np.bincount(sw.cell, weights=sw.material == 1, minlength=problem.mesh.n_cells)
        counts = np.bincount(sw.cell, minlength=problem.mesh.n_cells)
        weak = same & (pure == counts) & (counts >= 2)
        assert np.all(fit.cell_material[weak] == 1)
    with caplog.at_level(logging.WARNING):
        s = run_model(problem, viscosity="Fitted").summary
    assert s["div_residual"] < 1e-9
    # measured: no smoothing keeps the band, and Fitted runs Direct on the unmoved mesh, saying so
    assert s["viscosity_used"] == "Direct" and "thinner than the reconstruction can follow" in s["fit"]["fallback"]
    assert "thinner than the reconstruction can follow" in caplog.text
    assert s["n_mixed_cells"] == 76


def test_fields_are_written_on_the_moved_mesh(tmp_path):
    import meshio

    from picfem.io import write_run

    r = run_model("simple-shear-distorted", n=15, param=0.8, viscosity="Fitted")
    files = write_run(r, tmp_path, particles=False)
    m = meshio.read(files[0])
    original = prepare_run("simple-shear-distorted", n=15, param=0.8).problem.mesh
    assert np.allclose(m.points[:, :2], r.problem.mesh.nodes)
    assert np.any(np.abs(m.points[:, :2] - original.nodes) > 1e-6)
    assert r.summary["fit"]["vertices_moved"] > 0


def test_graph_rule_near_the_box_sides_respaces_fewer_rows():
    """Q2 at N = 7 has room for one re-spaced row beside the interface's, not three: the graph rule still fits
    (it snapped before, leaving 2 cut cells and a max tau_xy error of 13.3 at alpha 0.5)."""
    from picfem.models import run_model

    r = run_model("simple-shear", element="Q2", n=7, param=0.5, viscosity="Fitted", recovery="sides")
    assert r.summary["viscosity_used"] == "Fitted" and r.summary["fit"]["cut_cells"] == 0
    assert r.summary["errors"]["max_normalised"]["sxy"] < 0.1  # measured 0.054


def test_the_local_plane_smoothing_reproduces_a_linear_share_up_to_the_sides():
    # a share linear across the box (a lattice of particles, materials by an equidistributed sequence): the
    # least-squares plane is exact to the sequence's discrepancy in every bin, the sides' too, where the
    # repeated-bin padding bends it; where the window is whole the two are the same
    from picfem.mesh import box_mesh
    from picfem.mesh.fit import share_grid

    mesh = box_mesh(40, 30)
    X, Y = np.meshgrid((np.arange(800) + 0.5) / 800, (np.arange(600) + 0.5) / 600)
    pts = np.column_stack([X.ravel(), Y.ravel()])
    u = (np.arange(len(pts)) * 0.6180339887498949) % 1.0
    mat = (u < 0.1 + 0.6 * pts[:, 0] + 0.2 * pts[:, 1]).astype(int)
    xc, yc = (np.arange(40) + 0.5) / 40, (np.arange(30) + 0.5) / 30
    exact = 0.1 + 0.6 * xc[None, :] + 0.2 * yc[:, None]
    lin = share_grid(mesh, pts, mat, 1, sigma=2.0, walls="linear")
    near = share_grid(mesh, pts, mat, 1, sigma=2.0, walls="nearest")
    assert np.abs(lin - exact).max() < 0.003
    assert np.abs(near - exact)[:, 0].min() > 0.003 and np.abs(near - exact).max() > 0.015
    assert np.allclose(lin[10:-10, 10:-10], near[10:-10, 10:-10], atol=1e-9)
    with pytest.raises(ValueError, match="walls"):
        share_grid(mesh, pts, mat, 1, walls="reflect")
