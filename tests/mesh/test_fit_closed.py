"""The closed-interface fit (a material region away from the box's sides), and Fitted with per-side recovery."""

import numpy as np
import pytest

from picfem.measures.rates import convergence_rate
from picfem.mesh.fit import fit_mesh_to_particles
from picfem.models import run_model
from picfem.models.run import prepare_run

from test_fit import _min_det


@pytest.mark.parametrize("element, n", [("Q1", 33), ("Q1", 75), ("Q2", 37)])
@pytest.mark.parametrize("delta", [0.1, 0.35, 0.9])
def test_a_disc_is_fitted_without_cut_cells_and_close_to_the_circle(element, n, delta):
    ctx = prepare_run("inclusion", element=element, n=n, param=delta)
    sw, mesh, ex = ctx.swarm(), ctx.problem.mesh, ctx.problem.exact
    area = ctx.disc.qp.dV.sum(axis=1)
    fit = fit_mesh_to_particles(mesh, sw.positions, sw.material, cell=sw.cell,
                                weights=(area / np.maximum(sw.counts, 1))[sw.cell])
    assert len(fit.cut_cells) == 0
    assert _min_det(fit.mesh) > 0
    # the cells inside the moved loop: the disc, from the particles alone; its vertices on the circle within a
    # tenth of a cell, its area within 3 %
    h = 2.0 / n
    inner = fit.cell_material == 1
    corners = np.unique(fit.mesh.cells[inner][:, :4])
    outer = np.unique(fit.mesh.cells[~inner][:, :4])
    on_loop = np.intersect1d(corners, outer)
    r = np.hypot(*(fit.mesh.nodes[on_loop] - ex.centre).T)
    assert np.abs(r - ex.r_c).max() < 0.1 * h
    disc_area = float(_areas(fit.mesh)[inner].sum())
    assert abs(disc_area / (np.pi * ex.r_c**2) - 1) < 0.03


def _areas(mesh):
    from picfem.fem.mapping import cell_values
    from picfem.fem.quadrature import gauss_legendre

    rule = gauss_legendre(3)
    return (cell_values(mesh.cell_coords, mesh.element, rule.points, gradients=False).detJ * rule.weights).sum(1)


@pytest.mark.parametrize("model", ["inclusion", "inclusion-weak"])
def test_fitted_with_sides_makes_the_inclusions_worst_stress_converge(model):
    # max tau_xy per side (each cell against its own side's formula) converges at a rate above 0.7; away from
    # the interface (farther than a cell) it falls too; against every point's true material it does not
    # (measured, strong: 1.08, 1.02, 1.01 standard; 0.70, 0.36, 0.19 per side; 0.16, 0.098, 0.092 band)
    ns = (33, 75, 133)
    err = [run_model(model, n=n, param=0.35, viscosity="Fitted", recovery="sides").summary for n in ns]
    assert all(s["error_measure"] == "standard" and s["fit"]["cut_cells"] == 0 for s in err)
    h = [2.0 / n for n in ns]
    assert convergence_rate(h, [s["errors"]["per_side"]["max_normalised"]["sxy"] for s in err]) > 0.7
    band = [s["errors"]["band_1h"]["max_normalised"]["sxy"] for s in err]
    assert band[-1] < 0.12 and band[0] > band[-1]
    assert min(s["errors"]["max_normalised"]["sxy"] for s in err) > 0.5
    element = run_model(model, n=133, param=0.35, viscosity="Element").summary["errors"]
    # measured at N = 133: 0.16x Element's on the strong disc, 0.33x on the weak one
    assert band[-1] < 0.4 * element["band_1h"]["max_normalised"]["sxy"]
    # nodal averaging across the interface smears the jump of tau_xy: its maximum converges more slowly
    nodal = run_model(model, n=133, param=0.35, viscosity="Fitted", recovery="nodal").summary
    assert nodal["errors"]["per_side"]["max_normalised"]["sxy"] > 2 * err[-1]["errors"]["per_side"]["max_normalised"]["sxy"]
    assert err[-1]["interface_error"]["max_cells"] < 0.05


def test_a_disc_a_few_cells_across_is_fitted_and_keeps_its_material():
    # N = 17, Q2: the disc is 3.4 cells across; the fit may not lose it (it once gave every cell the matrix).
    # Measured: 8 vertices moved, 4 cells left cut, the fitted disc 0.088 of the true 0.126 in area, max tau_xy
    # 2.48 per side and 13.6 against the true materials (Element: 0.97): the fit holds, but is poor this coarse.
    r = run_model("inclusion", element="Q2", n=17, param=0.1, viscosity="Fitted", recovery="sides")
    s = r.summary
    assert "fit" in s and s["fit"]["vertices_moved"] > 0
    eta, dV = r.solution.eta_qp, r.solution.disc.qp.dV
    disc_area = float((dV * (eta == r.problem.exact.eta_c)).sum())
    assert 0.6 < disc_area / (np.pi * r.problem.exact.r_c**2) < 1.1
    assert s["errors"]["per_side"]["max_normalised"]["sxy"] < 3.0
    assert 10 < s["errors"]["max_normalised"]["sxy"] < 17


def test_a_large_loop_widens_its_band_rather_than_falling_back():
    # N = 265: the loop's corners move in by about 5 cells; the narrowest band folds a cell, a wider one holds
    ctx = prepare_run("inclusion", n=265, param=0.35)
    sw, mesh = ctx.swarm(), ctx.problem.mesh
    area = ctx.disc.qp.dV.sum(axis=1)
    fit = fit_mesh_to_particles(mesh, sw.positions, sw.material, cell=sw.cell,
                                weights=(area / np.maximum(sw.counts, 1))[sw.cell])
    assert fit.n_moved > 0 and len(fit.cut_cells) == 0
    assert _min_det(fit.mesh) > 0
