"""Convergence rates against exact solutions."""

import numpy as np
import pytest

from picfem.analysis import compute_errors
from picfem.analytic import Manufactured
from picfem.mesh import box_mesh
from picfem.models import run_model
from picfem.recovery import recover
from picfem.stokes import Dirichlet, discretise, solve_stokes
from picfem.measures.rates import convergence_rate


def _rate(h, e):
    return convergence_rate(h, e)


def _manufactured(degree, n, element=None):
    ex = Manufactured()
    mesh = box_mesh(n, n, degree=degree)
    disc = discretise(mesh, element=element)
    x = disc.qp.x.reshape(-1, 2)
    bcs = [Dirichlet(s, k, (lambda k: lambda xy: ex.velocity(xy)[:, k])(k))
           for s in ("left", "right", "bottom", "top") for k in (0, 1)]
    sol = solve_stokes(disc, ex.viscosity(x).reshape(mesh.n_cells, -1), bcs,
                       body_force_qp=ex.body_force(x).reshape(mesh.n_cells, -1, 2))
    return compute_errors(sol, ex, recover(sol, "nodal"))


@pytest.mark.parametrize("degree, element, rv, rp, ns, cap_v", [(1, "Q1", 2, 1, (8, 16, 32), 2e-3),
                                                              (2, "Q2", 3, 2, (4, 8, 16), 1e-4),
                                                              (2, "Q2-Q1", 3, 2, (4, 8, 16), 1e-4)])
def test_manufactured_rates(degree, element, rv, rp, ns, cap_v):
    errs = [_manufactured(degree, n, element) for n in ns]
    h = 1.0 / np.array(ns)
    ev = [e["rms"]["vx"] for e in errs]
    ep = [e["rms"]["p"] for e in errs]
    assert _rate(h, ev) == pytest.approx(rv, abs=0.2)
    assert _rate(h, ep) == pytest.approx(rp, abs=0.25)
    assert ev[-1] < cap_v


@pytest.mark.parametrize("element, ns, rv, rp", [("Q1", (8, 16, 32), 2, 1), ("Q2", (4, 8, 16), 3, 2),
                                                 ("Q2-Q1", (4, 8, 16), 3, 0.5)])
def test_solcx_interface_on_cell_edge_converges_at_smooth_rates(element, ns, rv, rp):
    # even N: x_c = 0.5 is a cell edge. Q2-Q1's pressure is continuous and cannot
    # follow SolCx's pressure jump there: its L2 error falls as h^(1/2)
    errs = [run_model("solcx", element=element, n=n, interface=0.5).summary["errors"] for n in ns]
    h = 1.0 / np.array(ns)
    assert _rate(h, [e["rms"]["vx"] for e in errs]) == pytest.approx(rv, abs=0.25)
    assert _rate(h, [e["rms"]["p"] for e in errs]) == pytest.approx(rp, abs=0.3)


@pytest.mark.parametrize("element, ns", [("Q1", (15, 33, 75)), ("Q2", (7, 17, 37)), ("Q2-Q1", (7, 17, 37))])
def test_solcx_jump_inside_cells_velocity_rate_near_one(element, ns):
    errs = [run_model("solcx", element=element, n=n, param=0.35).summary["errors"] for n in ns]
    h = 1.0 / np.array(ns)
    r = _rate(h, [e["rms"]["vx"] for e in errs])
    assert 0.7 < r < 1.4


@pytest.mark.parametrize("element, n", [("Q1", 9), ("Q2", 5), ("Q2-Q1", 5)])
def test_simple_shear_interface_on_cell_edge_is_exact(element, n):
    # alpha = 1: y_i = dy / 2, the top edge of the middle row
    s = run_model("simple-shear", element=element, n=n, param=1.0).summary
    e = s["errors"]["max"]
    assert e["vx"] < 1e-11 and e["vy"] < 1e-11 and e["sxy"] < 1e-8  # contrast 1e3: rounding
    assert s["div_residual"] < 1e-9
