import numpy as np
import pytest

from picfem.analytic import Manufactured, SimpleShear, SolCx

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
