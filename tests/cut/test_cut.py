"""The cut finite element method: its pieces, its exactness on fields of its space, its convergence, its runs."""

import dataclasses

import numpy as np
import pytest
import shapely

from picfem.cut import cut_geometry, region_scores, solve_cut
from picfem.cut import solve as cut_solve
from picfem.cut import scores as cut_scores
from picfem.measures.errors import ErrorEvaluator
from picfem.mesh import box_mesh
from picfem.models import build_problem, run_model
from picfem.models.base import Disc
from picfem.stokes.bc import FluxCorrected
from picfem.stokes.errors import SolveNotConvergedError
from picfem.stokes.linsolve import factorize


def _exact_scores(problem):
    return region_scores(problem.info.regions, problem.mesh.bounds, len(problem.material_viscosity))


def _random_points(problem, n, seed):
    """Cells, reference points and physical points of ``n`` random points of the mesh."""
    rng = np.random.default_rng(seed)
    cells = rng.integers(0, problem.mesh.n_cells, n)
    xi = rng.uniform(-1, 1, (n, 2))
    x = (problem.mesh.element.values(xi)[:, None, :] @ problem.mesh.cell_coords[cells])[:, 0]
    return cells, xi, x


def _max_errors(problem, sol, n=20000, materials=None):
    cells, xi, x = _random_points(problem, n, 1)
    region = problem.exact.region(x)
    f = sol.fields(cells, xi, region if materials is None else np.asarray(materials)[region])
    ex = problem.exact.fields(x)
    return np.abs(f - ex).max(axis=0), np.abs(ex).max(axis=0)


def test_pieces_partition_the_cells_and_follow_a_disc():
    R = 0.5
    for n, tol in ((8, 3e-3), (32, 2e-4)):
        mesh = box_mesh(n, n, bounds=(-1, 1, -1, 1))
        g = cut_geometry(mesh, region_scores([(1, Disc((0.0, 0.0), R))], mesh.bounds, 2))
        detJ = (1.0 / n) ** 2
        area = np.bincount(g.piece_material[g.vol_piece], weights=g.vol_w * detJ, minlength=2)
        area += np.bincount(g.whole_material[g.whole_material >= 0], minlength=2) * (2.0 / n) ** 2
        assert area.sum() == pytest.approx(4.0, abs=1e-12)
        assert abs(area[1] - np.pi * R**2) < tol
        length = (np.hypot(g.seg_dxi[:, 0], g.seg_dxi[:, 1]) / n).sum()
        assert abs(length - 2 * np.pi * R) < 2 * tol * 2 * np.pi


def test_three_materials_between_straight_lines_have_their_exact_areas():
    mesh = box_mesh(8, 8, bounds=(-1, 1, -1, 1))

    def scores(p):
        x, y = p[:, 0], p[:, 1]
        lo, hi = y - 0.1 - 0.3 * x, y - 0.33 - 0.2 * x
        return np.column_stack([-lo, np.minimum(lo, -hi), hi])

    g = cut_geometry(mesh, scores)
    area = np.bincount(g.piece_material[g.vol_piece], weights=g.vol_w / 64, minlength=3)
    area += np.bincount(g.whole_material[g.whole_material >= 0], minlength=3) / 16
    assert area == pytest.approx([2.2, 0.46, 1.34], abs=1e-10)  # ties are broken by a shift of 1e-12


@pytest.mark.parametrize("element, offsets, viscosities", [
    ("Q1", (0.05,), (1.0, 1e3)), ("Q2", (0.05,), (1.0, 1e3)), ("Q2-Q1", (0.05,), (1.0, 1e3)),
    ("Q1", (-0.1, 0.1), (1.0, 1e-4, 1.0)),  # three layers with a weak zone
])
def test_an_oblique_laminate_is_reproduced_on_its_exact_shapes(element, offsets, viscosities):
    # piecewise-linear velocity, piecewise-constant stress and pressure, contrast 1e3 (two layers) or 1e-4 (a
    # zone), the interfaces at 30 degrees through cells and through the box's sides: in the cut space, so a run
    # on the model's own shapes reproduces it to rounding. The sides carry the exact velocity: the nodal
    # interpolants' flux correction the model's data carry is not Cut's (with it: errors of 0.2-3 times the
    # largest tau_xy a cell away, two layers at 50 degrees, measured)
    r = run_model("laminate", element=element, n=16, viscosity="Cut", scheme_options={"exact_shapes": 1},
                  model_options={"angle": 30.0, "offsets": offsets, "viscosities": viscosities})
    assert r.summary["cut"]["shapes"] == "exact" and r.summary["scheme_options"] == {"exact_shapes": 1}
    shifts = [b.value.shift for b in r.problem.bcs if isinstance(b.value, FluxCorrected)]
    assert len(shifts) == 4 and shifts[0] != 0.0  # the correction is there, for the nodal schemes
    err, scale = _max_errors(r.problem, r.solution)
    assert np.all(err[:2] <= 1e-8 * scale[:2])
    assert np.all(err[3:] <= 1e-6 * scale[3:].max())
    e = r.summary["errors"]
    assert e["band_1h"]["max_normalised"]["sxy"] < 1e-6 and e["max_normalised"]["vx"] < 1e-8
    assert r.summary["interface_error"]["max_cells"] < 1e-9


def test_the_exact_interpolant_holds_each_copy_in_its_own_material():
    # a field of the space is its own interpolant (two layers at 30 degrees, Q2, on their exact shapes: a copy
    # given the other material's formula would be off by the layers' jump in slope); on the strong inclusion's
    # circle the interpolant's error a cell away falls with N (measured 0.16, 0.053 at N = 33, 75); a smooth
    # viscosity has no formula per material
    from picfem.measures.errors import compute_errors

    r = run_model("laminate", element="Q2", n=16, viscosity="Cut", scheme_options={"exact_shapes": 1},
                  model_options={"angle": 30.0, "offsets": (0.05,), "viscosities": (1.0, 1e3)})
    sol = r.solution
    ip = sol.interpolant(r.problem.exact)
    assert ip.pair_velocity.shape == sol.pair_velocity.shape
    assert np.abs(ip.pair_velocity - sol.pair_velocity).max() <= 1e-8 * np.abs(sol.pair_velocity).max()
    assert compute_errors(ip, r.problem.exact, ip.recover_nodal())["band_1h"]["max_normalised"]["sxy"] < 1e-6
    band = []
    for n in (33, 75):
        r = run_model("inclusion", n=n, param=0.58, viscosity="Cut", scheme_options={"exact_shapes": 1})
        ip = r.solution.interpolant(r.problem.exact)
        band.append(compute_errors(ip, r.problem.exact, ip.recover_nodal())["band_1h"]["max_normalised"]["sxy"])
    assert band[1] < 0.5 * band[0] < 0.1
    with pytest.raises(ValueError, match="no material regions"):
        r.solution.interpolant(run_model("solkz", n=8, viscosity="Direct").problem.exact)


def test_a_zone_half_a_cell_thick_is_reproduced_on_its_exact_shapes_with_the_finer_sub_grid():
    # the paper's zone, 0.43 cells thick at 134 x 33: with 4 sub-squares per axis its two interfaces share
    # sub-squares and the linear triangles lose its shape (0.012 a cell away, measured); with 8, the
    # default for exact shapes and for the reconstruction's quarter-cell bins, it lies in the cut space
    r = run_model("laminate", n="134x33", param=0.1, viscosity="Cut", scheme_options={"exact_shapes": 1})
    assert r.summary["cut"]["sub_squares"] == 8
    e = r.summary["errors"]
    assert e["max_normalised"]["sxy"] < 1e-6 and e["max_normalised"]["vx"] < 1e-8
    coarse = run_model("laminate", n="134x33", param=0.1, viscosity="Cut",
                       scheme_options={"exact_shapes": 1, "k": 4}).summary
    assert coarse["cut"]["sub_squares"] == 4 and coarse["errors"]["band_1h"]["max_normalised"]["sxy"] > 1e-3
    # from the particles: the fine bins, and the finer sub-grid with them; an ordinary run keeps 4
    thin = run_model("laminate", n="134x33", param=0.1, viscosity="Cut").summary["cut"]
    assert thin["bins_per_cell"] == 4 and thin["sub_squares"] == 8
    assert run_model("inclusion", n=17, viscosity="Cut").summary["cut"]["sub_squares"] == 4


def test_exact_shapes_need_shapes_and_a_still_model(tmp_path):
    from picfem.cut.scheme import place_cut
    from picfem.evolve import EvolveSettings, evolve
    from picfem.models import define_model

    problem = define_model(n=8, boundary=dict.fromkeys(("left", "right", "bottom", "top"), "free-slip"),
                           materials=lambda xy: (xy[:, 1] > 0.4).astype(int), material_viscosity=[1.0, 1e2],
                           material_density=[1.0, 2.0], gravity=(0.0, -1.0))
    with pytest.raises(ValueError, match="has no shapes of its materials"):
        place_cut(problem, None, None, {"exact_shapes": 1})
    with pytest.raises(ValueError, match="expected 0 or 1"):
        run_model("inclusion", n=9, viscosity="Cut", scheme_options={"exact_shapes": 2})
    with pytest.raises(ValueError, match="which exact_shapes=1 replaces"):
        run_model("inclusion", n=9, viscosity="Cut", scheme_options={"exact_shapes": 1, "sigma": 2})
    with pytest.raises(ValueError, match="do not move with the flow"):
        evolve("rayleigh-taylor", n=16, viscosity="Cut", settings=EvolveSettings(steps=1),
               scheme_options={"exact_shapes": 1}, out=tmp_path / "rt")


def test_equal_viscosities_across_a_cut_give_the_uncut_linear_flow():
    # Nitsche's coupling is consistent: with one viscosity on both sides of a cut triangle, simple shear
    problem = build_problem("simple-shear", n=8, param=0.3)
    problem = dataclasses.replace(problem, material_viscosity=np.array([1.0, 1.0]))
    shape = shapely.Polygon([(-0.5, -0.3), (0.4, -0.5), (0.1, 1.6)])  # crossing the top side
    scores = region_scores([(1, shape)], problem.mesh.bounds, 2)
    sol = solve_cut(problem, cut_geometry(problem.mesh, scores), scores)
    cells, xi, x = _random_points(problem, 5000, 0)
    f = sol.fields(cells, xi)
    assert np.abs(f[:, 0] - x[:, 1]).max() < 1e-9  # u = (y, 0)
    assert np.abs(f[:, 5] - 1.0).max() < 1e-8  # tau_xy = eta du/dy


@pytest.mark.parametrize("element", ["Q1", "Q2", "Q2-Q1"])
def test_layers_at_rest_under_gravity_stay_at_rest(element):
    # a heavy layer under a light one, the interface through a row of cells: at rest, with each material's
    # hydrostatic pressure. Each material's own hydrostatic part is taken out of the solve, so the state is
    # in the discrete space (with the mean density's taken out instead, Q1's piecewise-constant pressure
    # could not hold the layers' gradients: spurious flow of 3e-4 of the buoyancy's velocity scale)
    from picfem.models import define_model

    y0, rho, g = 0.43, (3.0, 1.0), 10.0
    problem = define_model(n=8, element=element, boundary=dict.fromkeys(("left", "right", "bottom", "top"),
                                                                        "free-slip"),
                           materials=lambda xy: (xy[:, 1] > y0).astype(int), material_viscosity=[1.0, 1e2],
                           material_density=list(rho), gravity=(0.0, -g),
                           regions=[(1, shapely.box(0.0, y0, 1.0, 1.0))])
    scores = _exact_scores(problem)
    sol = solve_cut(problem, cut_geometry(problem.mesh, scores), scores)
    cells, xi, x = _random_points(problem, 5000, 2)
    f = sol.fields(cells, xi)
    scale = (rho[0] - rho[1]) * g  # the buoyancy's velocity scale (unit length, unit viscosity)
    assert np.abs(f[:, :2]).max() < 1e-9 * scale
    above = x[:, 1] > y0
    p_exact = -g * np.where(above, rho[1], rho[0]) * (x[:, 1] - y0)  # continuous at y0, up to a constant
    d = f[:, 2] - p_exact
    assert d.max() - d.min() < 1e-9 * g * rho[0]


def test_the_strong_inclusion_converges_with_its_exact_shape():
    rms_vx, band = [], []
    for n in (16, 32, 64):
        problem = build_problem("inclusion", n=n, param=0.35)
        scores = _exact_scores(problem)
        sol = solve_cut(problem, cut_geometry(problem.mesh, scores), scores)
        e = ErrorEvaluator(problem.mesh, problem.exact)(sol, sol.recover_nodal())
        rms_vx.append(e["rms"]["vx"])
        band.append(e["band_1h"]["max_normalised"]["sxy"])
    rates = np.log2(np.array(rms_vx[:-1]) / np.array(rms_vx[1:]))
    assert np.all(rates > 1.5), rates
    assert band[-1] < 0.6 * band[0] and band[-1] < 0.1, band


def test_a_cut_run_reports_what_ran_and_beats_element_away_from_the_disc():
    cut = run_model("inclusion", n=64, param=0.35, viscosity="Cut", recovery="nodal").summary
    element = run_model("inclusion", n=64, param=0.35, viscosity="Element", recovery="nodal").summary
    assert cut["viscosity_used"] == "Cut" and cut["error_measure"] == "standard"
    assert cut["cut"]["cut_cells"] > 0 and cut["n_mixed_cells"] == 0
    assert cut["interface_error"]["max_cells"] < 0.2
    assert cut["div_residual"] < 1e-9
    band = lambda s: s["errors"]["band_1h"]["max_normalised"]["sxy"]  # noqa: E731
    assert band(cut) < band(element) / 3
    assert cut["errors"]["rms"]["vx"] < element["errors"]["rms"]["vx"] / 3


def test_a_taylor_hood_run_solves_with_the_continuous_pressure():
    # a named model leaves its element to the run: the pair is the discretisation's (Q2-Q1), not the mesh's
    # default (Q2)
    r = run_model("inclusion", element="Q2-Q1", n=9, param=0.35, viscosity="Cut")
    assert r.summary["element"] == "Q2-Q1" and r.solution.spaces.pressure_space == "Q1"
    assert r.solution.info["element"] == "Q2-Q1"


def test_bad_uses_of_cut_are_clear_errors():
    with pytest.raises(ValueError, match="recovers its stress per material piece"):
        run_model("inclusion", n=9, viscosity="Cut", recovery="spr")
    with pytest.raises(ValueError, match="viscosity field, not materials"):
        run_model("solkz", n=9, viscosity="Cut")
    with pytest.raises(ValueError, match="no option 'kk'"):
        run_model("inclusion", n=9, viscosity="Cut", scheme_options={"kk": 2})
    with pytest.raises(ValueError, match="expected a positive number"):
        run_model("inclusion", n=9, viscosity="Cut", scheme_options={"k": 0})
    with pytest.raises(ValueError, match="averaging"):
        run_model("inclusion", n=9, viscosity="Cut", averaging="harmonic")


def test_the_preconditioner_leaves_only_the_augmentation_to_the_iteration():
    # the cut band's pressures factorised with the velocity: a few steps, Q1 and Q2 (eliminated per piece,
    # the ghost penalty's coupling took GMRES 23 and 39 iterations here)
    for element, n in (("Q1", 33), ("Q2", 17)):
        s = run_model("inclusion", element=element, n=n, param=0.35, viscosity="Cut").summary
        assert s["cut"]["solver"] == "gmres" and s["cut"]["iterations"] <= 8, (element, s["cut"])
        assert s["div_residual"] < 1e-8


def test_the_recovered_stress_takes_the_zero_shear_traction_of_free_slip_sides():
    # SolCx: free slip on every side, so sigma_xy = 0 there exactly; the recovery imposes it (the solve only
    # tends to it), and the error a cell away falls (Q1, N = 75, member 0.33: 0.057 -> 0.0055)
    on = run_model("solcx", element="Q1", n=75, param=0.33, viscosity="Cut")
    off = run_model("solcx", element="Q1", n=75, param=0.33, viscosity="Cut", scheme_options={"shear_free": 0})
    mesh = on.solution.mesh
    side = np.isclose(mesh.cell_coords[..., 0], 0.0) | np.isclose(mesh.cell_coords[..., 0], 1.0) | \
        np.isclose(mesh.cell_coords[..., 1], 0.0) | np.isclose(mesh.cell_coords[..., 1], 1.0)
    assert np.abs(on.stress.values[..., 2][side]).max() == 0.0
    assert np.abs(off.stress.values[..., 2][side]).max() > 1e-3
    band = lambda r: r.summary["errors"]["band_1h"]["max_normalised"]["sxy"]  # noqa: E731
    assert band(on) < 0.2 * band(off)
    assert on.summary["scheme_options"] is None and off.summary["scheme_options"] == {"shear_free": 0}
    # a periodic pair of sides has no such condition, nor a side whose tangential velocity is prescribed
    # (simple shear: periodic in x, driven top and base): nothing changes
    a = run_model("simple-shear", n=33, param=0.63, viscosity="Cut").summary["errors"]
    b = run_model("simple-shear", n=33, param=0.63, viscosity="Cut", scheme_options={"shear_free": 0}).summary["errors"]
    assert a["max"]["sxy"] == b["max"]["sxy"] and a["rms"]["sxy"] == b["rms"]["sxy"]
    with pytest.raises(ValueError, match="0 or 1"):
        run_model("solcx", n=9, viscosity="Cut", scheme_options={"shear_free": 2})


def test_without_an_indefinite_factorisation_the_band_is_eliminated_and_the_solution_is_the_same(monkeypatch):
    # (CHOLMOD factorises positive definite matrices only: the former preconditioner, more iterations)
    kept = run_model("inclusion", element="Q2", n=17, param=0.35, viscosity="Cut").summary
    monkeypatch.setattr(cut_solve, "_keeps_band", lambda solver: False)
    elim = run_model("inclusion", element="Q2", n=17, param=0.35, viscosity="Cut").summary
    assert elim["cut"]["iterations"] > 2 * kept["cut"]["iterations"] and elim["div_residual"] < 1e-8
    assert elim["errors"]["rms"]["vx"] == pytest.approx(kept["errors"]["rms"]["vx"], rel=1e-6)


def test_the_wide_smoothing_keeps_off_a_layer_it_would_thin(monkeypatch):
    # a stiff layer 13 cells thick at 30 degrees: smoothed six times as wide, its interfaces move in by cells;
    # where the wide field's half level disagrees with the ordinary one's, the ordinary one is kept
    opts = {"angle": 30.0, "offsets": (-0.1, 0.1), "viscosities": (1.0, 1e3, 1.0)}
    kept = run_model("laminate", n=133, param=0.37, viscosity="Cut", model_options=opts).summary["interface_error"]
    monkeypatch.setattr(cut_scores, "_agreement", lambda f, fw, sigma, wide: np.ones_like(f))
    thinned = run_model("laminate", n=133, param=0.37, viscosity="Cut", model_options=opts).summary["interface_error"]
    assert kept["rms_cells"] < 0.2 and thinned["rms_cells"] > 2 * kept["rms_cells"]


def test_a_straight_interface_is_smoothed_along_its_length():
    # simple shear, members outside the studies': the wide smoothing takes the error a cell away well below
    # the ordinary smoothing's (0.0067 at member 0.35 with one width everywhere)
    band = [run_model("simple-shear", n=133, param=m, viscosity="Cut").summary["errors"]["band_1h"]["max_normalised"]
            ["sxy"] for m in (0.2, 0.45, 0.8)]
    assert np.mean(band) < 0.0012


def test_a_disc_a_few_cells_across_keeps_its_radius(monkeypatch):
    # the strong inclusion at N = 33 (a radius of 3.3 cells, 2.1 smoothing widths), on the ordinary bins: the
    # curvature correction capped at one over three widths left the circle shrunk by 0.21 cells (RMS), at one
    # over 1.5 by 0.07

    def offset():
        s = run_model("inclusion", n=33, param=0.42, viscosity="Cut").summary
        assert s["cut"]["bins_per_cell"] == 1
        return s["interface_error"]["rms_cells"]

    now = offset()
    monkeypatch.setattr(cut_scores, "CURVATURE_CAP_WIDTHS", 3.0)
    assert now < 0.13 and offset() > 1.5 * now


def test_a_side_node_beside_a_reconstructed_crossing_does_not_carry_its_data(monkeypatch):
    # the paper's zone, Q2, 134 x 33 cells, member 0.35: at the left side the reconstruction put the zone's
    # lower edge 0.07 cells above the true one, and the side node between them (truly in the zone) gave the
    # stiff matrix below the zone's steep profile: 19.5 times the largest τxy a cell away; 4.5 with the margin
    band = lambda: run_model("laminate", element="Q2", n=67, param=0.35,  # noqa: E731
                             viscosity="Cut").summary["errors"]["band_1h"]["max_normalised"]["sxy"]
    kept = band()
    monkeypatch.setattr(cut_solve, "OWN_DATA_MARGIN", 0.0)
    assert kept < 6.0 and band() > 3 * kept


def test_an_interface_meeting_a_side_obliquely_keeps_its_crossing(monkeypatch):
    # two layers at 30 degrees: the step fitted where a side cuts the window off, against the least-squares
    # plane alone (and the interpolant's slope carried to the side), and against the repeated-bin padding and
    # the held outermost values
    from picfem.cut import walls
    from picfem.mesh import fit

    opts = {"angle": 30.0, "offsets": (0.05,), "viscosities": (1.0, 1e3)}
    step = run_model("laminate", n=75, param=0.37, viscosity="Cut", model_options=opts).summary
    monkeypatch.setattr(cut_scores, "wall_steps",
                        lambda ones, counts, f, *a, **k: walls.WallSteps(f, np.zeros(f.shape, bool)))
    lin = run_model("laminate", n=75, param=0.37, viscosity="Cut", model_options=opts).summary
    plain, interp = fit.share_grid, fit.grid_interpolant
    monkeypatch.setattr(fit, "share_grid", lambda *a, **k: plain(*a, **{**k, "walls": "nearest"}))
    monkeypatch.setattr(fit, "grid_interpolant", lambda *a, **k: interp(*a, **{**k, "edge": "nearest"}))
    near = run_model("laminate", n=75, param=0.37, viscosity="Cut", model_options=opts).summary
    assert step["interface_error"]["max_cells"] < 0.1 < 0.3 < lin["interface_error"]["max_cells"] < 0.5
    assert 0.8 < near["interface_error"]["max_cells"]  # measured 0.037, 0.43, 0.93
    band = lambda r: r["errors"]["band_1h"]["max_normalised"]["sxy"]  # noqa: E731
    assert band(step) < 0.4 * band(lin)  # measured 0.35 against 1.29 (each material's own side data: 0.43, 43 before)
    assert lin["errors"]["rms"]["sxy"] < 0.5 * near["errors"]["rms"]["sxy"]
    # (the RMS: with each material's own side data the plane's misplaced crossing no longer costs it there,
    # 0.067 against the step's 0.11, measured; before them the step's was under a quarter of the plane's)
    with pytest.raises(ValueError, match="edge"):
        interp(box_mesh(4, 4), np.zeros((4, 4)), edge="reflect")


def test_a_thin_zone_crossing_a_side_takes_what_the_fitted_matrices_leave(monkeypatch):
    # the paper's zone (member 0.1, 266 x 66 cells): the fine bins along the sides take each matrix's step
    # fitted on the ordinary bins, and the zone, which no step fits, what the two leave; without them the
    # fine bins' padding moves the zone's edges where they cross the sides (the largest of the four 0.051
    # cells off against 0.218, measured), and the smoothing along the zone carries that inwards: a cell away
    # 0.38 against 245
    def run():
        r = run_model("laminate", n=133, param=0.1, viscosity="Cut")
        h, (xmin, xmax, ymin, ymax) = r.problem.mesh.cell_size[1], r.problem.mesh.bounds
        ys = np.linspace(ymin, ymax, 200001)
        off = []
        for x in (xmin, xmax):
            pts = np.column_stack([np.full_like(ys, x), ys])
            zone, true = ys[r.solution.material_at(pts) == 1], ys[r.problem.exact.region(pts) == 1]
            off += [abs(zone.min() - true.min()) / h, abs(zone.max() - true.max()) / h]
        return max(off), r.summary["errors"]["band_1h"]["max_normalised"]["sxy"]

    (off_a, band_a) = run()
    monkeypatch.setattr(cut_scores, "near_sides", lambda shape, reach, periodic: np.zeros(shape, bool))
    (off_b, band_b) = run()
    assert off_a < 0.6 * off_b and band_a < 1.0 and band_b > 10 * band_a


def test_the_step_fitted_at_a_side_puts_a_straight_interface_where_it_is():
    # exact area shares (a fine lattice of particles) of a line at 30 degrees meeting the bottom: every fitted
    # bin's share is the smoothed step's of the true line, where the plane's is off; so for a vertical line a
    # quarter bin from the bins' centres (the bins' exact shares as the model); a window holding a corner of
    # the material (two lines) keeps the plane
    from scipy.special import ndtr

    from picfem.cut.walls import wall_steps
    from picfem.mesh import box_mesh
    from picfem.mesh.fit import binned_shares, share_grid

    mesh = box_mesh(40, 20, bounds=(0.0, 2.0, 0.0, 1.0))
    k = 24  # particles per bin and axis
    X, Y = np.meshgrid((np.arange(40 * k) + 0.5) / (20 * k), (np.arange(20 * k) + 0.5) / (20 * k))
    pts = np.column_stack([X.ravel(), Y.ravel()])
    sigma = 2.0
    xc, yc = (np.arange(40) + 0.5) / 20, (np.arange(20) + 0.5) / 20
    Xc, Yc = np.meshgrid(xc, yc)
    vertical = (pts[:, 0] > 0.8125).astype(int)
    ones, counts = binned_shares(mesh, pts, vertical, 1)
    plane = share_grid(mesh, pts, vertical, 1, sigma=sigma, walls="linear")
    got = wall_steps(ones, counts, plane, sigma, False)
    exact = ndtr((Xc - 0.8125) * 20 / np.sqrt(sigma**2 + 1 / 12))
    at = got.fitted & (np.abs(exact - 0.5) < 0.3)
    assert at.sum() >= 8 and np.abs(got.share - exact)[at].max() < 0.005
    n = np.array([-np.sin(np.pi / 6), np.cos(np.pi / 6)])
    dist = (pts - [0.8, 0.0]) @ n * 20  # signed distance in bins
    for mat, one_line in (((dist > 0).astype(int), True), (((dist > 0) & (pts[:, 0] < 1.1)).astype(int), False)):
        ones, counts = binned_shares(mesh, pts, mat, 1)
        plane = share_grid(mesh, pts, mat, 1, sigma=sigma, walls="linear")
        got = wall_steps(ones, counts, plane, sigma, False)
        d = (np.column_stack([Xc.ravel(), Yc.ravel()]) - [0.8, 0.0]) @ n * 20
        exact = ndtr(d.reshape(Xc.shape) / np.sqrt(sigma**2 + 1 / 12))
        at = got.fitted & (np.abs(exact - 0.5) < 0.3)
        if one_line:
            assert at[:2].sum() >= 4 and np.abs(got.share - exact)[at].max() < 0.01
            assert np.abs(plane - exact)[:2][at[:2]].max() > 0.05
        else:  # the corner at (1.1, 0.17), within the window's reach of the bottom: the bins about it keep the plane
            corner = np.hypot(Xc - 1.1, Yc - 0.17) < 0.1
            assert corner.sum() >= 8 and not (got.fitted & corner).any()
            assert np.array_equal(got.share[~got.fitted], plane[~got.fitted])


def test_a_solve_that_misses_its_residual_is_an_error(monkeypatch):
    monkeypatch.setattr(cut_solve, "_RESIDUAL_TOL", 1e-300)
    with pytest.raises(SolveNotConvergedError, match="relative residual"):
        run_model("inclusion", n=9, viscosity="Cut")


def test_a_preconditioner_that_cannot_be_factorised_leaves_the_saddle_point_to_the_direct_solve(monkeypatch):
    # (Rayleigh-Taylor, Q2, 16 x 18: a step's augmented velocity block lost its definiteness to rounding)
    from picfem.stokes.linsolve import SingularSystemError

    good = run_model("inclusion", element="Q2", n=9, param=0.35, viscosity="Cut").summary
    assert good["cut"]["solver"] == "gmres"

    def refuse(A, solver, **kw):
        if not kw.get("quasi_definite"):  # the whole saddle point's factorisation
            return factorize(A, solver, **kw)
        raise SingularSystemError("PARDISO could not factorise the matrix (a test)")

    monkeypatch.setattr(cut_solve, "factorize", refuse)
    s = run_model("inclusion", element="Q2", n=9, param=0.35, viscosity="Cut").summary
    assert s["cut"]["solver"] == "gmres, then direct" and s["div_residual"] < 1e-8
    assert s["errors"]["rms"]["vx"] == pytest.approx(good["errors"]["rms"]["vx"], rel=1e-6)


def test_a_zone_thinner_than_the_smoothing_is_kept_or_refused_by_name():
    # the paper's shear zone, 0.013 of the box high: at 300 x 75 cells (about a cell thick) the fine
    # reconstruction keeps it, and the run is far closer than Element's; at 60 x 15 it is refused by name
    cut = run_model("laminate", n=150, param=0.3, viscosity="Cut").summary
    assert cut["cut"]["thin_materials"] == [1] and cut["cut"]["bins_per_cell"] == 4
    element = run_model("laminate", n=150, param=0.3, viscosity="Element").summary
    assert cut["errors"]["rms"]["vx"] < element["errors"]["rms"]["vx"] / 4
    from picfem.cut.scores import ReconstructionError

    with pytest.raises(ReconstructionError, match="material 1 .* thinner than"):
        run_model("laminate", n=30, param=0.3, viscosity="Cut")


def test_a_zone_a_few_fine_bins_thick_keeps_its_area():
    # the paper's zone at 134 x 34 cells, 0.44 of a cell (1.8 fine bins) thick: smoothed over one fine bin
    # it kept 83 % of its area, and its slip (thickness over viscosity) with it; over half a bin, the
    # narrower smoothing the reconstruction falls back to, 96 % (measured; member 0.37: 98 %)
    r = run_model("laminate", n="134x34", param=0.3, viscosity="Cut")
    assert r.summary["cut"]["fine_smoothing"] == 0.5
    g, area = r.solution.geometry, r.solution.info["piece_area"]
    exact = 0.013 * 4.0 / np.cos(np.radians(10.0))  # the zone's thickness times its length in the box
    assert area[g.piece_material == 1].sum() == pytest.approx(exact, rel=0.06)


def test_the_fine_bins_are_smoothed_along_the_interface_not_across_it():
    # a zone two bins thick at 10 degrees: a profile constant along the zone is kept (to the splines' error),
    # and noise that varies along the zone falls by more than half; where the share is flat nothing moves
    from scipy.special import erf

    yy, xx = np.mgrid[0:120, 0:400].astype(float)
    d = (yy - 60.0) * np.cos(np.radians(10.0)) - (xx - 200.0) * np.sin(np.radians(10.0))
    clean = 0.5 * (erf((d + 1.0) / np.sqrt(2.0)) - erf((d - 1.0) / np.sqrt(2.0)))
    keep = np.zeros(clean.shape, dtype=bool)
    inner = (slice(30, 90), slice(100, 300))
    smooth = cut_scores._along_interface(clean, keep, 1.0, 1.0, 8.0, 4.0)
    assert np.abs(smooth - clean)[inner].max() < 0.02
    rng = np.random.default_rng(3)
    noisy = clean + 0.1 * rng.standard_normal(clean.shape) * (np.abs(d) < 3)
    along = cut_scores._along_interface(noisy, keep, 1.0, 1.0, 8.0, 4.0)
    near = (np.abs(d) < 3)[inner]
    before = np.sqrt(np.mean((noisy - clean)[inner][near] ** 2))
    after = np.sqrt(np.mean((along - clean)[inner][near] ** 2))
    assert after < 0.5 * before, (before, after)
    keep[:] = True  # the fitted steps are left alone
    assert np.array_equal(cut_scores._along_interface(noisy, keep, 1.0, 1.0, 8.0, 4.0), noisy)
    # a ring two bins thick, 40 bins in radius: smoothed along the arc, its edges stay where they were (within
    # 0.3 bins on five radii; on the tangent alone they moved 0.2-0.7 bins inwards)
    from scipy.ndimage import map_coordinates

    yy, xx = np.mgrid[0:200, 0:200].astype(float)
    r = np.hypot(yy - 100.0, xx - 100.0)
    ring = 0.5 * (erf((r - 39.0) / np.sqrt(2.0)) - erf((r - 41.0) / np.sqrt(2.0)))
    along = cut_scores._along_interface(ring, np.zeros(ring.shape, dtype=bool), 1.0, 1.0, 8.0, 4.0)
    t = np.linspace(36.0, 44.0, 8001)
    for angle in (0.0, 0.7, 1.9, 3.0, 4.4):
        edges = []
        for g in (ring, along):
            above = t[map_coordinates(g, [100.0 + t * np.sin(angle), 100.0 + t * np.cos(angle)], order=3) > 0.5]
            edges.append(np.array([above.min(), above.max()]))
        assert np.all(np.abs(edges[1] - edges[0]) < 0.3), (angle, edges)


def test_a_thin_ring_from_a_geometry_file_keeps_its_place(tmp_path):
    # a weak ring 0.64 cells thick and 19 cells in radius (a user's GeoJSON): the fine bins, smoothed along the
    # ring's arc, keep its area and its edges (measured: area 0.991 of the ring's, edges at most 0.054 cells off
    # on eight radii; 0.088 before the smoothing along the interface)
    import json

    t = np.linspace(0.0, 2.0 * np.pi, 257)[:-1]
    outer = [[0.5 + 0.3 * np.cos(a), 0.5 + 0.3 * np.sin(a)] for a in t]
    inner = [[0.5 + 0.29 * np.cos(a), 0.5 + 0.29 * np.sin(a)] for a in t[::-1]]
    ring = {"type": "FeatureCollection", "features": [{"type": "Feature", "properties": {"viscosity": 1e-3},
            "geometry": {"type": "Polygon", "coordinates": [outer + outer[:1], inner + inner[:1]]}}]}
    path = tmp_path / "ring.geojson"
    path.write_text(json.dumps(ring))
    r = run_model("geometry", n=(64, 64), viscosity="Cut", model_options={"geometry": str(path), "box": (0, 1, 0, 1)})
    assert r.summary["cut"]["bins_per_cell"] == 4 and r.summary["cut"]["thin_materials"] == [1]
    g, area = r.solution.geometry, r.solution.info["piece_area"]
    assert area[g.piece_material == 1].sum() == pytest.approx(np.pi * (0.3**2 - 0.29**2), rel=0.03)
    radius = np.linspace(0.25, 0.35, 4001)
    for angle in np.linspace(0.0, 2.0 * np.pi, 9)[:-1]:
        pts = np.column_stack([0.5 + radius * np.cos(angle), 0.5 + radius * np.sin(angle)])
        inside = radius[r.solution.material_at(pts) == 1]
        assert abs(inside.min() - 0.29) * 64 < 0.1 and abs(inside.max() - 0.3) * 64 < 0.1


def test_a_zone_inside_cells_with_one_material_on_both_sides_slips():
    # a weak zone a third of a cell thick, the same matrix above and below it: each node about the zone has a
    # copy per side (the matrix's two parts in a cell are two pieces), so the laminate is reproduced
    problem = build_problem("laminate", n=16, angle=10.0, offsets=(-0.02, 0.02), viscosities=(1.0, 1e-3, 1.0))
    zone = shapely.difference(problem.info.regions[0][1], problem.info.regions[1][1])
    problem = dataclasses.replace(problem, material_viscosity=np.array([1.0, 1e-3]))
    scores = region_scores([(1, zone)], problem.mesh.bounds, 2)
    geometry = cut_geometry(problem.mesh, scores, k=8)
    assert geometry.n_copies > len(np.unique(problem.mesh.cell_dof_nodes[geometry.piece_cell]))
    sol = solve_cut(problem, geometry, scores)
    err, scale = _max_errors(problem, sol, materials=[0, 1, 0])
    assert np.all(err[:2] <= 1e-7 * scale[:2]), err
    assert np.all(err[3:] <= 1e-5 * scale[3:].max()), err


def test_each_material_takes_the_side_data_through_its_own_nodes(monkeypatch):
    # a side whose data have a kink at s = 0.43 (slope 1 below, 5 above); the reconstruction put the crossing
    # at 0.4: the points of material 1 between, below the true kink, still take material 1's line, and material
    # 0 its own
    s = np.linspace(0.0, 1.0, 11)
    data = np.where(s < 0.43, s, 0.43 + 5.0 * (s - 0.43))
    node_material = (s > 0.4).astype(int)
    p = np.array([0.395, 0.38, 0.405, 0.425, 0.72])
    at = lambda q: (np.asarray(q) > 0.4).astype(int)  # noqa: E731
    values, ok = cut_solve.own_node_values(s, node_material, data, p, np.array([0, 0, 1, 1, 1]), 0.25, at)
    assert ok.all()
    assert np.allclose(values[:2], p[:2]) and np.allclose(values[2:], 0.43 + 5.0 * (p[2:] - 0.43))
    # no run of two nodes of the material within reach: left to the pointwise data
    _, ok = cut_solve.own_node_values(s, node_material, data, np.array([0.405]), np.array([1]), 0.12, at)
    assert not ok.any()
    # a zone (material 1, 0.53-0.57) between two nodes of the matrix (0): the matrix is never interpolated
    # across it; a point of the matrix beside it takes the two nodes on its own side
    zone = lambda q: (np.abs(np.asarray(q) - 0.55) < 0.02).astype(int)  # noqa: E731
    jump = np.where(s < 0.55, s, s + 2.0)
    values, ok = cut_solve.own_node_values(s, zone(s), jump, np.array([0.52, 0.58]), np.array([0, 0]), 0.25, zone)
    assert ok.all() and np.allclose(values, [0.52, 2.58])
    _, ok = cut_solve.own_node_values(s, zone(s), jump, np.array([0.55]), np.array([1]), 0.25, zone)
    assert not ok.any()  # the zone has no nodes: its points keep the pointwise data
    # a node beside the reconstructed crossing (0.41) may be on the true crossing's (0.38) other side: within
    # the margin it does not count, and material 0 takes the two nodes below it
    kinked = np.where(s < 0.38, s, 0.38 + 5.0 * (s - 0.38))
    below = lambda q: (np.asarray(q) > 0.41).astype(int)  # noqa: E731
    p0 = np.array([0.405, 0.35])
    values, ok = cut_solve.own_node_values(s, below(s), kinked, p0, np.array([0, 0]), 0.25, below, 0.02)
    assert ok.all() and np.allclose(values, p0)
    values, _ = cut_solve.own_node_values(s, below(s), kinked, p0, np.array([0, 0]), 0.25, below)
    assert np.all(np.abs(values - p0) > 0.03)  # through the node at 0.4, on the soft side's steep line
    # two layers at 50 degrees (contrast 1e3), Q2, N = 67: where the reconstructed crossing is off the true one,
    # the pointwise data held the stiff layer to the soft one's profile (a cell away 12 against 0.68, measured)
    opts = {"angle": 50.0, "offsets": (-0.12,), "viscosities": (1.0, 1e3)}
    band = lambda: run_model("laminate", element="Q2", n=67, param=0.6, viscosity="Cut",  # noqa: E731
                             model_options=opts).summary["errors"]["band_1h"]["max_normalised"]["sxy"]
    own = band()
    monkeypatch.setattr(cut_solve, "own_node_values", lambda s, nm, nd, sp, *a: (sp * 0.0, sp < -np.inf))
    assert own < 1.0 and band() > 5 * own
