import numpy as np
import pytest

from picfem.mesh.dissection import nested_dissection
from picfem.stokes.linsolve import available_solvers, factorize

pardiso = pytest.mark.skipif("pardiso" not in available_solvers(), reason="pypardiso not installed")


@pytest.mark.parametrize("mx, my, degree, periodic", [
    (2, 2, 1, False), (3, 5, 1, False), (17, 9, 1, False), (134, 134, 1, False), (401, 201, 1, False),
    (5, 5, 2, False), (33, 17, 2, False), (16, 9, 1, True), (32, 17, 2, True), (2, 3, 1, True)])
def test_the_order_is_a_permutation_of_the_lattice(mx, my, degree, periodic):
    order = nested_dissection(mx, my, degree, periodic)
    assert order.shape == (mx * my,)
    assert np.array_equal(np.sort(order), np.arange(mx * my))


@pytest.mark.parametrize("mx, my, degree, periodic, first, second", [
    (17, 9, 1, False, 8, ("row", 4)),  # 16 x 8 cells: cut in halves, then each (taller) half across
    (33, 17, 2, False, 16, ("row", 8)),  # Q2: on cell edges, never on a mid-side line
    (16, 9, 1, True, 0, ("column", 8)),  # periodic: column 0 opens the ring, then the strip is halved
    (32, 17, 2, True, 0, ("column", 16)),
])
def test_the_cuts_across_the_long_side_come_last(mx, my, degree, periodic, first, second):
    order = nested_dissection(mx, my, degree, periodic)
    i, j = order % mx, order // mx
    assert np.all(i[-my:] == first) and np.array_equal(np.sort(j[-my:]), np.arange(my))
    axis, line = second
    if axis == "row":  # just before it, the second half's own last cut: a row across that half
        n2 = (mx - 1) // 2
        assert np.all(j[-my - n2:-my] == line) and np.array_equal(i[-my - n2:-my], np.arange(first + 1, mx))
    else:
        assert np.all(i[-2 * my:-my] == line)


def test_a_tall_lattice_is_cut_across_its_rows_first():
    order = nested_dissection(9, 17, 1)
    assert np.all(order[-9:] // 9 == 8)


def _stokes_matrix(model, element, n):
    # the free velocity block (upper triangle) of a model's penalty system, and its discretisation's free unknowns
    from picfem.models import build_problem
    from picfem.stokes import discretise
    from picfem.stokes.assembly import divergence_local, pressure_mass_local, viscous_local
    from picfem.stokes.bc import constrained_dofs

    problem = build_problem(model, element=element, n=n)
    disc = discretise(problem.mesh)
    eta = problem.viscosity(disc.qp.x.reshape(-1, 2)).reshape(disc.mesh.n_cells, -1)
    B = divergence_local(disc)
    local = viscous_local(disc, eta) + 1e3 * B.transpose(0, 2, 1) @ (np.linalg.inv(pressure_mass_local(disc)) @ B)
    fixed, _ = constrained_dofs(disc.mesh, problem.bcs)
    free = np.ones(disc.n_velocity_dofs, dtype=bool)
    free[fixed] = False
    return disc, free, disc.assemble_velocity(free, local)


@pardiso
@pytest.mark.parametrize("model, element, n", [("solcx", "Q1", 48), ("solcx", "Q2", 24),
                                               ("simple-shear", "Q1", 48)])  # simple shear: periodic in x
def test_the_dissection_fills_about_as_little_as_metis_and_solves_the_same(model, element, n):
    disc, free, A = _stokes_matrix(model, element, n)
    assert disc.mesh.periodic_x == (model == "simple-shear")
    order = disc.velocity_ordering(free)
    assert disc.velocity_ordering(free) is order  # kept
    b = np.random.default_rng(3).normal(size=A.shape[0])
    own = factorize(A, "pardiso", upper=True, ordering=order)
    metis = factorize(A, "pardiso", upper=True)
    inverse = np.empty_like(order)
    inverse[order] = np.arange(len(order))
    wrong = factorize(A, "pardiso", upper=True, ordering=inverse)  # the order read the other way round
    fill = {k: f.factor_entries for k, f in (("own", own), ("metis", metis), ("wrong", wrong))}
    # measured: 0.94 of METIS's fill on Q1 (both models), 1.09 on Q2
    assert fill["own"] <= (0.97 if element == "Q1" else 1.12) * fill["metis"], fill
    assert 3 * fill["own"] < fill["wrong"], fill
    x1, x2 = own.solve(b), metis.solve(b)
    assert np.allclose(x1, x2, rtol=1e-9, atol=1e-12 * np.abs(x2).max())


@pardiso
def test_an_ordering_that_is_no_permutation_is_refused():
    import scipy.sparse as sp

    A = sp.csr_matrix(np.diag([1.0, 2.0, 3.0]))
    for bad in (np.array([0, 0, 1]), np.array([0, 1]), np.array([0, 1, 3]), np.array([-1, 0, 1]),
                np.array([0.0, 1.0, 2.0])):
        with pytest.raises(ValueError, match="ordering must be a permutation of the 3 unknowns"):
            factorize(A, "pardiso", ordering=bad)
