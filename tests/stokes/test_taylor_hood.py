"""Q2-Q1 (Taylor-Hood): reproduction, convergence, pressure normalisation and bad input."""

import dataclasses

import numpy as np
import pytest

from picfem.mesh import box_mesh
from picfem.models import run_model
from picfem.stokes import Dirichlet, SingularSystemError, discretise, solve_stokes
from picfem.stokes.pressure import pressure_mean
from picfem.measures.rates import convergence_rate

SIDES = ("left", "right", "bottom", "top")


def _dirichlet_all(vel):
    return [Dirichlet(s, k, (lambda k: lambda xy: vel(xy)[:, k])(k)) for s in SIDES for k in (0, 1)]


def _biquadratic_case(solver="auto", normalise=True):
    # u = (y^2, x^2) is divergence free and biquadratic, p = x + 2 y - x y bilinear; eta = 1:
    # div(2 eta edot) = laplace u = (2, 2), so f = grad p - (2, 2)
    vel = lambda xy: np.column_stack([xy[:, 1] ** 2, xy[:, 0] ** 2])  # noqa: E731
    p_exact = lambda xy: xy[:, 0] + 2 * xy[:, 1] - xy[:, 0] * xy[:, 1]  # noqa: E731
    mesh = box_mesh(5, 4, bounds=(0.0, 1.5, 0.0, 1.0), degree=2)
    disc = discretise(mesh, element="Q2-Q1")
    x = disc.qp.x.reshape(-1, 2)
    f = np.column_stack([1 - x[:, 1] - 2, 2 - x[:, 0] - 2]).reshape(mesh.n_cells, -1, 2)
    sol = solve_stokes(disc, np.ones((mesh.n_cells, disc.n_qp)), _dirichlet_all(vel), body_force_qp=f,
                       solver=solver, normalise_pressure=normalise)
    return mesh, disc, sol, vel, p_exact


@pytest.mark.parametrize("solver", ["pardiso", "superlu"])
def test_biquadratic_velocity_bilinear_pressure_reproduced(solver):
    mesh, disc, sol, vel, p_exact = _biquadratic_case(solver)
    assert disc.element_name == "Q2-Q1" and disc.n_p == 4
    assert disc.n_pressure_dofs == 6 * 5  # the Q1 nodes of a 5 x 4 mesh
    assert np.abs(sol.node_velocity - vel(mesh.nodes)).max() < 1e-12
    pe = p_exact(mesh.nodes)
    ph = sol.nodal_pressure()
    # zero mean over the box: p_exact's mean is 0.75 + 1 - 0.375
    assert np.abs((ph - ph.mean()) - (pe - pe.mean())).max() < 1e-11
    assert pressure_mean(disc, sol.pressure, "volume") == pytest.approx(0.0, abs=1e-13)
    assert np.abs(ph - (pe - 1.375)).max() < 1e-11
    assert sol.div_residual < 1e-13


def test_surface_normalisation_zero_mean_on_top():
    mesh, disc, sol, vel, p_exact = _biquadratic_case(normalise="surface")
    # on y = 1: p = x + 2 - x = 2 everywhere, so the surface-normalised pressure is p - 2
    assert np.abs(sol.nodal_pressure() - (p_exact(mesh.nodes) - 2.0)).max() < 1e-11
    assert pressure_mean(disc, sol.pressure, "surface") == pytest.approx(0.0, abs=1e-13)


def test_surface_normalisation_discontinuous_pressure():
    # Q2/dPc1 with the same fields: its linear-per-cell pressure misses the bilinear x y term,
    # but the surface mean it reports must still vanish
    mesh = box_mesh(4, 4, degree=2)
    disc = discretise(mesh)
    x = disc.qp.x.reshape(-1, 2)
    vel = lambda xy: np.column_stack([xy[:, 1] ** 2, xy[:, 0] ** 2])  # noqa: E731
    f = np.column_stack([1 - x[:, 1] - 2, 2 - x[:, 0] - 2]).reshape(mesh.n_cells, -1, 2)
    sol = solve_stokes(disc, np.ones((mesh.n_cells, disc.n_qp)), _dirichlet_all(vel), body_force_qp=f,
                       normalise_pressure="surface")
    assert pressure_mean(disc, sol.pressure, "surface") == pytest.approx(0.0, abs=1e-12)
    assert abs(pressure_mean(disc, sol.pressure, "volume")) > 0.1


def test_surface_normalisation_needs_a_top_boundary():
    mesh, disc, *_ = _biquadratic_case()
    no_top = dataclasses.replace(mesh, boundaries={k: v for k, v in mesh.boundaries.items() if k != "top"})
    d = discretise(no_top, element="Q2-Q1")
    bcs = [Dirichlet(s, k, 0.0) for s in ("left", "right", "bottom") for k in (0, 1)]
    with pytest.raises(ValueError, match="top boundary"):
        solve_stokes(d, np.ones((mesh.n_cells, d.n_qp)), bcs, normalise_pressure="surface")
    with pytest.raises(ValueError, match="unknown pressure normalisation"):
        solve_stokes(d, np.ones((mesh.n_cells, d.n_qp)), bcs, normalise_pressure="top")


def test_model_with_fixed_pressure_refuses_a_normalisation():
    from picfem.models import define_model

    # the top is stress free (left out): the pressure is fixed there, no constant is left to normalise
    problem = define_model("open-top", n=4, element="Q2-Q1",
                           boundary={"left": "free-slip", "right": "free-slip", "bottom": "no-slip"},
                           viscosity=lambda xy: np.ones(len(xy)), body_force=lambda xy: np.tile([0.0, -1.0], (len(xy), 1)))
    assert not problem.normalise_pressure
    with pytest.raises(ValueError, match="fixes the pressure"):
        run_model(problem, element="Q2-Q1", pressure_normalisation="volume")
    # without one it runs: hydrostatic, p = 1 - y (zero on the stress-free top)
    sol = run_model(problem, element="Q2-Q1").solution
    assert np.abs(sol.nodal_pressure() - (1 - problem.mesh.nodes[:, 1])).max() < 1e-10


@pytest.mark.parametrize("solver", ["pardiso", "superlu"])
def test_singular_saddle_point_is_reported(solver):
    mesh = box_mesh(3, 3, degree=2)
    disc = discretise(mesh, element="Q2-Q1")
    bcs = [Dirichlet("bottom", 1, 0.0)]  # nothing holds x translation, and a force pushes along x
    f = np.tile([1.0, 0.0], (mesh.n_cells, disc.n_qp, 1))
    with pytest.raises(SingularSystemError, match="singular"):
        solve_stokes(disc, np.ones((mesh.n_cells, disc.n_qp)), bcs, body_force_qp=f, solver=solver)


def test_cholmod_cannot_factorise_a_saddle_point():
    mesh, disc, *_ = _biquadratic_case()
    with pytest.raises(ValueError, match="positive definite"):
        solve_stokes(disc, np.ones((mesh.n_cells, disc.n_qp)), [Dirichlet(s, k, 0.0) for s in SIDES for k in (0, 1)],
                     solver="cholmod")


def test_solkz_exact_viscosity_velocity_rate_three():
    ns = (16, 32, 64)
    errs = [run_model("solkz", element="Q2-Q1", n=n).summary["errors"]["rms"] for n in ns]
    h = 1.0 / np.array(ns)
    vx = [e["vx"] for e in errs]
    assert convergence_rate(h, vx) == pytest.approx(3.0, abs=0.25)
    assert np.log(vx[1] / vx[2]) / np.log(2) > 2.8
    assert convergence_rate(h, [e["p"] for e in errs]) == pytest.approx(2.0, abs=0.2)
    assert vx[-1] < 5e-4


def test_unknown_element_lists_the_pairs():
    with pytest.raises(ValueError, match="Q2-Q1"):
        run_model("solcx", element="Q3", n=4)
    with pytest.raises(ValueError, match="degree 2"):
        discretise(box_mesh(2, 2, degree=1), element="Q2-Q1")
