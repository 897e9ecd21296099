"""Cell-wise averaging operators (ASPECT's material averaging)."""

import numpy as np
import pytest

from picfem.mesh import box_mesh, sine_distortion
from picfem.stokes import discretise
from picfem.viscosity.averaging import AVERAGING, average_viscosity


@pytest.fixture
def disc():
    return discretise(box_mesh(3, 2, bounds=(0.0, 1.5, 0.0, 1.0), degree=1))


def _values(disc, seed=0):
    rng = np.random.default_rng(seed)
    return 10.0 ** rng.uniform(-3, 3, size=(disc.mesh.n_cells, disc.n_qp))


def test_means_by_their_definitions(disc):
    eta = _values(disc)
    row = eta[1]
    n = len(row)
    expect = {"arithmetic": row.sum() / n, "harmonic": n / (1.0 / row).sum(),
              "geometric": np.prod(row) ** (1.0 / n), "pick-largest": row.max()}
    for name, value in expect.items():
        out = average_viscosity(eta, disc, name)
        assert out.shape == eta.shape
        assert np.allclose(out[1], value, rtol=1e-13), name
    assert average_viscosity(eta, disc, "none") is not None
    assert np.array_equal(average_viscosity(eta, disc, "none"), eta)


def test_largest_and_harmonic_bracket_the_other_means(disc):
    eta = _values(disc, 1)
    a, g = (average_viscosity(eta, disc, k)[:, 0] for k in ("arithmetic", "geometric"))
    h, m = (average_viscosity(eta, disc, k)[:, 0] for k in ("harmonic", "pick-largest"))
    assert np.all(h <= g * (1 + 1e-14)) and np.all(g <= a * (1 + 1e-14)) and np.all(a <= m)
    assert np.all(h < g) and np.all(g < a)  # strictly, for values that differ


@pytest.mark.parametrize("degree", [1, 2])
def test_project_q1_reproduces_a_bilinear_field(degree):
    mesh = sine_distortion(box_mesh(4, 3, degree=degree), 0.3) if degree == 1 else box_mesh(4, 3, degree=2)
    disc = discretise(mesh)
    from picfem.fem.elements import Q1

    # a field bilinear in each cell's reference coordinates, different from cell to cell
    rng = np.random.default_rng(2)
    corner = rng.uniform(1.0, 5.0, size=(mesh.n_cells, 4))
    eta = corner @ Q1.values(disc.quadrature.points).T
    out = average_viscosity(eta, disc, "project-q1")
    assert np.abs(out - eta).max() < 1e-12 * eta.max()


def test_project_q1_clamps_to_the_global_range(disc):
    eta = np.ones((disc.mesh.n_cells, disc.n_qp))
    eta[0, 0] = 1e3  # one strong point: its projection overshoots and undershoots
    from picfem.fem.elements import Q1

    N = Q1.values(disc.quadrature.points)
    w = disc.qp.dV[0]
    M = (w[:, None, None] * N[:, :, None] * N[:, None, :]).sum(0)
    raw = N @ np.linalg.solve(M, (w[:, None] * N * eta[0][:, None]).sum(0))
    out = average_viscosity(eta, disc, "project-q1")
    assert raw.min() < 1.0 and raw.max() < 1e3  # the raw projection leaves the range below
    assert np.allclose(out[0], np.clip(raw, 1.0, 1e3), rtol=1e-13)
    assert np.allclose(out[1:], 1.0, rtol=1e-13)  # constants are reproduced


def test_unknown_averaging_lists_the_valid_ones(disc):
    with pytest.raises(ValueError, match="pick-largest"):
        average_viscosity(np.ones((disc.mesh.n_cells, disc.n_qp)), disc, "median")
    assert AVERAGING[0] == "none"
