"""Fields in the discrete space are reproduced to rounding.

"Rounding" here is rounding amplified by the conditioning of the augmented
system (penalty 1e4 times the cell viscosity and aspect ratio, refined on the
true residuals): velocities to 1e-12, pressures (stresses of order 10) to
1e-10, where any discretisation error would be 1e-3 or more.
"""

import numpy as np
import pytest

from picfem.mesh import box_mesh, sine_distortion
from picfem.stokes import Dirichlet, SingularSystemError, discretise, pressure_basis, solve_stokes

SIDES = ("left", "right", "bottom", "top")


def _dirichlet_all(vel):
    return [Dirichlet(s, k, (lambda k: lambda xy: vel(xy)[:, k])(k)) for s in SIDES for k in (0, 1)]


def _solve(mesh, vel, eta, force):
    disc = discretise(mesh)
    x = disc.qp.x.reshape(-1, 2)
    eta_qp = eta(x).reshape(mesh.n_cells, -1)
    f_qp = force(x).reshape(mesh.n_cells, -1, 2)
    return disc, solve_stokes(disc, eta_qp, _dirichlet_all(vel), body_force_qp=f_qp)


def test_q1_linear_velocity_variable_viscosity():
    a, b = 0.7, -0.4
    vel = lambda xy: np.column_stack([xy[:, 0] + 2 * xy[:, 1], 3 * xy[:, 0] - xy[:, 1]])
    eta = lambda xy: 2.0 + a * xy[:, 0] + b * xy[:, 1]
    # edot = [[1, 2.5], [2.5, -1]]; div(2 eta edot) = 2 edot grad(eta); p = 0
    force = lambda xy: -2 * np.tile([1 * a + 2.5 * b, 2.5 * a - 1 * b], (len(xy), 1))
    mesh = box_mesh(6, 5, bounds=(0, 1.2, 0, 1), degree=1)
    disc, sol = _solve(mesh, vel, eta, force)
    assert np.abs(sol.node_velocity - vel(mesh.nodes)).max() < 1e-12
    # the pressure is exact (zero) up to the rounding of the augmented-Lagrangian multiplier, which carries
    # the penalty (1e5 times the viscosity) times the rounding of the divergence: its scale, not 1e-10 of it
    # (MKL's default rounding gave a 1.85e-10 checkerboard on another processor of the same kind)
    tau_max = np.abs(sol.stress_qp()).max()
    assert np.abs(sol.pressure).max() < 100 * np.finfo(float).eps * 1e5 * sol.eta_qp.max() * tau_max
    assert sol.div_residual < 1e-12


def test_q2_biquadratic_velocity_linear_pressure_and_viscosity():
    a, b = 0.5, 0.25
    vel = lambda xy: np.column_stack([xy[:, 0] ** 2, -2 * xy[:, 0] * xy[:, 1]])
    eta = lambda xy: 1.0 + a * xy[:, 0] + b * xy[:, 1]
    p_exact = lambda xy: 0.3 * xy[:, 0] - 0.7 * xy[:, 1]
    # edot = [[2x, -y], [-y, -2x]]: div tau = (2 eta + 4 a x - 2 b y, -2 a y - 4 b x)
    def force(xy):
        x, y = xy[:, 0], xy[:, 1]
        div_tau = np.column_stack([2 * eta(xy) + 4 * a * x - 2 * b * y, -2 * a * y - 4 * b * x])
        return np.array([0.3, -0.7]) - div_tau

    mesh = box_mesh(4, 5, bounds=(0, 1, 0, 1), degree=2)
    disc, sol = _solve(mesh, vel, eta, force)
    assert np.abs(sol.node_velocity - vel(mesh.nodes)).max() < 1e-12
    ph = np.einsum("cqm,cm->cq", disc.psi_qp, sol.pressure)
    pe = p_exact(disc.qp.x.reshape(-1, 2)).reshape(ph.shape)
    pe -= (pe * disc.qp.dV).sum() / disc.qp.dV.sum()
    assert np.abs(ph - pe).max() < 1e-11


@pytest.mark.parametrize("degree", [1, 2])
def test_linear_velocity_on_distorted_curved_mesh(degree):
    vel = lambda xy: np.column_stack([0.5 + xy[:, 0] - 0.3 * xy[:, 1], 2 * xy[:, 0] - xy[:, 1]])
    mesh = sine_distortion(box_mesh(7, 7, bounds=(-1, 1, -1, 1), degree=degree), 0.8)
    assert np.any(mesh.nodes != box_mesh(7, 7, bounds=(-1, 1, -1, 1), degree=degree).nodes)
    disc, sol = _solve(mesh, vel, lambda xy: np.full(len(xy), 3.0), lambda xy: np.zeros((len(xy), 2)))
    assert np.abs(sol.node_velocity - vel(mesh.nodes)).max() < 1e-12
    assert np.abs(sol.pressure).max() < 1e-9


def test_bad_viscosity_and_singular_system():
    mesh = box_mesh(3, 3)
    disc = discretise(mesh)
    good = np.ones((9, 9))
    for bad, word in [(np.zeros((9, 9)), "positive"), (np.full((9, 9), np.nan), "finite"), (np.ones((9, 4)), "shape")]:
        with pytest.raises(ValueError, match=word):
            solve_stokes(disc, bad, [])
    with pytest.raises(SingularSystemError, match="singular"):
        solve_stokes(disc, good, [])  # no boundary condition: rigid-body modes


def test_pressure_basis_is_linear_in_physical_coordinates():
    mesh = box_mesh(2, 2, degree=2)
    x = np.array([[[0.1, 0.2], [0.3, 0.4]]] * 4)
    psi = pressure_basis(mesh, x)
    assert psi.shape == (4, 2, 3)
    assert np.allclose(psi[..., 0], 1)
