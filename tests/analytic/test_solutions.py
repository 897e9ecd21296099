import numpy as np
import pytest

from picfem.analytic import Inclusion, Manufactured, SimpleShear, SolCx, SolKz

rng = np.random.default_rng(2)


def _fd_grad(f, xy, h=1e-5):
    """(n, m, 2) central-difference gradient of f: (n, 2) -> (n, m)."""
    cols = []
    for k in range(2):
        e = np.zeros(2)
        e[k] = h
        cols.append((f(xy + e) - f(xy - e)) / (2 * h))
    return np.stack(cols, axis=-1)


def _momentum_residual(sol, xy, h=1e-4):
    """-grad p + div tau + f by central differences."""
    def tau_rows(p):
        s = sol.stress(p)
        return s.reshape(len(p), 4)

    dtau = _fd_grad(tau_rows, xy, h).reshape(len(xy), 2, 2, 2)  # [n, i, j, k] d tau_ij / d x_k
    div_tau = dtau[:, :, 0, 0] + dtau[:, :, 1, 1]
    grad_p = _fd_grad(lambda p: sol.pressure(p)[:, None], xy, h)[:, 0, :]
    return -grad_p + div_tau + sol.body_force(xy)


@pytest.mark.parametrize("xc", [0.5, 0.3, 0.8])
def test_solcx_is_a_stokes_solution(xc):
    sol = SolCx(eta_a=1.0, eta_b=1e3, x_c=xc)
    # away from the interface, on both sides
    x = np.concatenate([rng.uniform(0.02, xc - 0.02, 100), rng.uniform(xc + 0.02, 0.98, 100)])
    xy = np.column_stack([x, rng.uniform(0.02, 0.98, 200)])
    grad_v = _fd_grad(sol.velocity, xy)
    div = grad_v[:, 0, 0] + grad_v[:, 1, 1]
    scale = np.abs(grad_v).max()
    assert np.abs(div).max() < 1e-7 * scale
    # strain rate is the symmetric velocity gradient
    assert np.allclose(0.5 * (grad_v + grad_v.transpose(0, 2, 1)), sol.strain_rate(xy), atol=1e-7 * scale)
    r = _momentum_residual(sol, xy)
    assert np.abs(r).max() < 1e-5 * np.abs(sol.body_force(xy)).max()


def test_solcx_free_slip_and_interface_continuity():
    sol = SolCx(x_c=0.37)
    t = rng.uniform(0, 1, 50)
    for wall in (np.column_stack([np.zeros(50), t]), np.column_stack([np.ones(50), t])):
        assert np.abs(sol.velocity(wall)[:, 0]).max() < 1e-12
        assert np.abs(sol.stress(wall)[:, 0, 1]).max() < 1e-10
    for wall in (np.column_stack([t, np.zeros(50)]), np.column_stack([t, np.ones(50)])):
        assert np.abs(sol.velocity(wall)[:, 1]).max() < 1e-12
        assert np.abs(sol.stress(wall)[:, 0, 1]).max() < 1e-10
    eps = 1e-10
    left = np.column_stack([np.full(50, 0.37 - eps), t])
    right = np.column_stack([np.full(50, 0.37 + eps), t])
    vl, vr = sol.velocity(left), sol.velocity(right)
    assert np.allclose(vl, vr, atol=1e-8)
    sl, sr = sol.stress(left), sol.stress(right)
    assert np.allclose(sl[:, 0, 1], sr[:, 0, 1], atol=1e-7)
    total_l = -sol.pressure(left) + sl[:, 0, 0]
    total_r = -sol.pressure(right) + sr[:, 0, 0]
    assert np.allclose(total_l, total_r, atol=1e-7)
    # tau_xx itself jumps: the test above is not vacuous
    assert np.abs(sl[:, 0, 0] - sr[:, 0, 0]).max() > 1e-3


def test_solcx_pressure_has_zero_mean_and_fields_agree():
    sol = SolCx(x_c=0.5)
    g = (np.arange(400) + 0.5) / 400
    X, Y = np.meshgrid(g, g)
    xy = np.column_stack([X.ravel(), Y.ravel()])
    assert abs(sol.pressure(xy).mean()) < 1e-10
    f = sol.fields(xy[:1000])
    v, s = sol.velocity(xy[:1000]), sol.stress(xy[:1000])
    assert np.allclose(f[:, :2], v)
    assert np.allclose(f[:, 2], sol.pressure(xy[:1000]))
    assert np.allclose(f[:, 3:], np.column_stack([s[:, 0, 0], s[:, 1, 1], s[:, 0, 1]]))


def test_solcx_uniform_viscosity_matches_single_mode():
    # with eta_a = eta_b the solution is the classical single mode: Psi = -sin(pi x) / (4 pi^3 eta)
    sol = SolCx(eta_a=2.0, eta_b=2.0, x_c=0.5)
    xy = rng.uniform(0, 1, (100, 2))
    x, y = xy.T
    vx = np.pi * np.cos(np.pi * y) * (-np.sin(np.pi * x) / (4 * np.pi**3 * 2.0))
    assert np.allclose(sol.velocity(xy)[:, 0], vx, atol=1e-14)


def test_solcx_million_points():
    sol = SolCx(x_c=0.43)
    xy = rng.uniform(0, 1, (1_000_000, 2))
    f = sol.fields(xy)
    assert f.shape == (1_000_000, 6) and np.all(np.isfinite(f))


def test_solcx_bad_parameters():
    with pytest.raises(ValueError, match="x_c"):
        SolCx(x_c=1.5)
    with pytest.raises(ValueError, match="eta_b"):
        SolCx(eta_b=-1.0)


def test_simple_shear_closed_form():
    s = SimpleShear(eta_top=1e3, eta_bottom=1.0, y_i=0.1, v0=1.0)
    tau = 2 * 1.0 * 1.0 / ((1 - 0.1) * 1.0 / 1e3 + (1 + 0.1))
    assert s.tau == pytest.approx(tau)
    xy = np.array([[0.3, 1.0], [0.3, -1.0], [0.0, 0.1 + 1e-12], [0.0, 0.1 - 1e-12]])
    v = s.velocity(xy)
    assert v[0, 0] == pytest.approx(1.0) and v[1, 0] == pytest.approx(-1.0)
    assert v[2, 0] == pytest.approx(v[3, 0], abs=1e-9)
    assert np.allclose(s.stress(xy)[:, 0, 1], tau)
    assert np.allclose(s.stress(xy)[:, 0, 0], 0)
    assert np.allclose(s.pressure(xy), 0)
    with pytest.raises(ValueError, match="y_i"):
        SimpleShear(y_i=1.0)


def test_manufactured_is_a_stokes_solution():
    sol = Manufactured()
    xy = rng.uniform(0.05, 0.95, (100, 2))
    assert np.abs(_momentum_residual(sol, xy)).max() < 1e-5


# ---------------------------------------------------------------- the inclusion and SolKz

rng5 = np.random.default_rng(5)


def _check_stokes(sol, xy, force_scale):
    grad_v = _fd_grad(sol.velocity, xy, h=1e-6)
    scale = np.abs(grad_v).max()
    div = grad_v[:, 0, 0] + grad_v[:, 1, 1]
    assert np.abs(div).max() < 1e-6 * scale
    assert np.allclose(0.5 * (grad_v + grad_v.transpose(0, 2, 1)), sol.strain_rate(xy), atol=1e-6 * scale)
    r = _momentum_residual(sol, xy, h=1e-5)
    assert np.abs(r).max() < 1e-4 * force_scale


@pytest.mark.parametrize("eta_c", [1e3, 1e-3, 2.0])
def test_inclusion_is_a_stokes_solution_on_both_sides(eta_c):
    sol = Inclusion(eta_inclusion=eta_c, centre=(0.05, -0.03))
    th = rng5.uniform(0, 2 * np.pi, 200)
    for rho in (rng5.uniform(0.02, 0.18, 200), rng5.uniform(0.22, 0.9, 200)):
        xy = np.column_stack([0.05 + rho * np.cos(th), -0.03 + rho * np.sin(th)])
        # stress scale: the far-field 2 eta_m eps, or the inner stress for a strong disc
        _check_stokes(sol, xy, force_scale=2 * max(1.0, eta_c) * 10)


@pytest.mark.parametrize("eta_c", [1e3, 1e-3])
def test_inclusion_velocity_and_traction_continuous_on_the_circle(eta_c):
    sol = Inclusion(eta_inclusion=eta_c, r_c=0.2)
    th = np.linspace(0, 2 * np.pi, 73)
    n = np.column_stack([np.cos(th), np.sin(th)])
    eps = 1e-9
    inner, outer = (0.2 - eps) * n, (0.2 + eps) * n
    assert np.allclose(sol.velocity(inner), sol.velocity(outer), atol=1e-7)

    def traction(xy):
        sigma = sol.stress(xy) - sol.pressure(xy)[:, None, None] * np.eye(2)
        return np.einsum("nij,nj->ni", sigma, n)

    scale = max(np.abs(traction(outer)).max(), 2.0)  # 2 eta_m eps: the matrix's stress
    assert np.allclose(traction(inner), traction(outer), atol=1e-6 * scale)
    # a point exactly on the circle is outside
    assert sol.viscosity(np.array([[0.2, 0.0]]))[0] == 1.0
    # inside: uniform pure shear, zero pressure
    assert np.allclose(sol.strain_rate(0.1 * n)[:, 0, 0], 2 / (1 + eta_c))
    assert np.allclose(sol.pressure(0.1 * n), 0.0)


def test_inclusion_far_field_and_box_mean_pressure():
    sol = Inclusion(eta_inclusion=1e3)
    far = np.array([[40.0, 30.0], [-55.0, 20.0]])
    assert np.allclose(sol.velocity(far), far * [1, -1], rtol=1e-3)
    # the velocity on the box edge differs from the far field by up to 0.078 (the figure)
    t = np.linspace(-1, 1, 401)
    edge = np.concatenate([np.column_stack([t, np.ones_like(t)]), np.column_stack([np.ones_like(t), t])])
    d = np.abs(sol.velocity(edge) - edge * [1, -1]).max()
    assert 0.07 < d < 0.085
    # centred: zero mean by symmetry; moved: the mean the box integral gives, checked by brute force
    assert abs(Inclusion(box=(-1, 1, -1, 1)).p_mean) < 1e-14
    moved = Inclusion(centre=(0.13, -0.07), box=(-1, 1, -1, 1))
    g = (np.arange(2000) + 0.5) / 1000 - 1
    X, Y = np.meshgrid(g, g)
    pts = np.column_stack([X.ravel(), Y.ravel()])
    brute = (moved.pressure(pts) + moved.p_mean).mean()
    assert abs(brute - moved.p_mean) < 2e-3 * abs(moved.p_mean) + 1e-4
    assert abs(moved.pressure(pts).mean()) < 2e-3 * abs(moved.p_mean) + 1e-4
    with pytest.raises(ValueError, match="inside the box"):
        Inclusion(centre=(0.9, 0.0), box=(-1, 1, -1, 1))
    with pytest.raises(ValueError, match="eta_inclusion"):
        Inclusion(eta_inclusion=-1.0)


@pytest.mark.parametrize("params", [{}, {"k_z": 2 * np.pi, "B": np.log(10.0)}, {"n_x": 1, "k_z": 3.0, "B": 0.0}])
def test_solkz_is_a_stokes_solution_with_free_slip(params):
    sol = SolKz(**params)
    xy = rng5.uniform(0.02, 0.98, (300, 2))
    _check_stokes(sol, xy, force_scale=sol.sigma)
    t = rng5.uniform(0, 1, 60)
    for wall, normal in ((np.column_stack([np.zeros(60), t]), 0), (np.column_stack([np.ones(60), t]), 0),
                         (np.column_stack([t, np.zeros(60)]), 1), (np.column_stack([t, np.ones(60)]), 1)):
        v = sol.velocity(wall)
        vscale = np.abs(sol.velocity(xy)).max()
        assert np.abs(v[:, normal]).max() < 1e-10 * vscale
        assert np.abs(sol.stress(wall)[:, 0, 1]).max() < 1e-8 * np.abs(sol.stress(xy)).max()
    # zero-mean pressure
    g = (np.arange(400) + 0.5) / 400
    X, Y = np.meshgrid(g, g)
    p = sol.pressure(np.column_stack([X.ravel(), Y.ravel()]))
    assert abs(p.mean()) < 1e-3 * np.abs(p).max()


def test_solkz_bad_parameters():
    with pytest.raises(ValueError, match="B must be finite"):
        SolKz(B=np.inf)
    with pytest.raises(ValueError, match="n_x"):
        SolKz(n_x=0)


@pytest.mark.parametrize("model, at_interface", [
    ("inclusion", lambda ex, t: ex.centre + ex.r_c * np.column_stack([np.cos(t), np.sin(t)])),
    ("solcx", lambda ex, t: np.column_stack([np.full_like(t, ex.x_c), t / (2 * np.pi)])),
    ("simple-shear", lambda ex, t: np.column_stack([t / np.pi - 1, np.full_like(t, ex.y_i)])),
])
def test_each_regions_formula_extends_across_the_interface(model, at_interface):
    from picfem.models import build_problem

    problem = build_problem(model, n=16, param=0.35)
    ex = problem.exact
    # the model's materials are the exact solution's regions
    pts = np.column_stack([rng.uniform(*ex.bounds[:2], 500), rng.uniform(*ex.bounds[2:], 500)])
    assert np.array_equal(problem.material_at(pts), ex.region(pts))
    # each region's own formula, forced everywhere, is the solution where the region holds
    for r in (0, 1):
        mine = ex.region(pts) == r
        forced = ex.fields(pts, region=np.full(len(pts), r))
        assert np.allclose(forced[mine], ex.fields(pts[mine]))
    # on the interface both formulas give the same velocity and traction; tau_xy jumps where it should
    t = np.linspace(0.1, 6.2, 40)
    on = at_interface(ex, t)
    f0, f1 = (ex.fields(on, region=np.full(len(on), r)) for r in (0, 1))
    scale = np.abs(f1[:, :2]).max()
    assert np.allclose(f0[:, :2], f1[:, :2], atol=1e-10 * scale)
    if model == "inclusion":
        normal = (on - ex.centre) / ex.r_c
    elif model == "solcx":
        normal = np.tile([1.0, 0.0], (len(on), 1))
    else:
        normal = np.tile([0.0, 1.0], (len(on), 1))

    def traction(f):
        sxx, syy, sxy, p = f[:, 3], f[:, 4], f[:, 5], f[:, 2]
        return np.column_stack([(sxx - p) * normal[:, 0] + sxy * normal[:, 1],
                                sxy * normal[:, 0] + (syy - p) * normal[:, 1]])

    assert np.allclose(traction(f0), traction(f1), atol=1e-8 * np.abs(traction(f1)).max())
    if model == "inclusion":
        assert np.abs(f0[:, 5] - f1[:, 5]).max() > 0.1 * np.abs(f0[:, 5]).max()


def test_a_solution_without_regions_says_so():
    with pytest.raises(ValueError, match="no material regions"):
        SolKz().fields(np.zeros((3, 2)), region=np.zeros(3, dtype=int))
