"""Recovery schemes reproduce the fields they should."""

import numpy as np
import pytest

from picfem.mesh import box_mesh, sine_distortion
from picfem.recovery import recover
from picfem.recovery.l2 import l2_project_values
from picfem.recovery.nodal import nodal_average_values
from picfem.recovery.spr import spr_fit, sampling_points
from picfem.fem import cell_values
from picfem.stokes import discretise, StokesSolution
from picfem.measures.rates import convergence_rate


def _field(xy, degree):
    x, y = xy[..., 0], xy[..., 1]
    f = [1.0 + 2 * x - 3 * y, 0.5 - x + y, 2 * x + 0.25 * y]
    if degree == 2:
        f = [f[0] + x * x - 2 * x * y, f[1] + 0.5 * y * y, f[2] + 3 * x * y - x * x]
    return np.stack(f, axis=-1)


@pytest.mark.parametrize("periodic", [False, True])
@pytest.mark.parametrize("degree", [1, 2])
def test_spr_patch_test(degree, periodic):
    # SPR reproduces linear (Q1) and quadratic (Q2) fields at every node
    mesh = box_mesh(6, 5, bounds=(0, 1.5, 0, 1), degree=degree, periodic_x=periodic)
    if not periodic:
        mesh = mesh.with_nodes(mesh.nodes + 0.02 * np.sin(3 * mesh.nodes[:, ::-1]))
    ref = sampling_points(degree)
    cv = cell_values(mesh.cell_coords, mesh.element, ref)
    if periodic:
        # a field periodic in x cannot be linear in x: use one depending on y only
        vals = _field(np.stack([np.zeros_like(cv.x[..., 0]), cv.x[..., 1]], -1), degree)
        expect = _field(np.column_stack([np.zeros(mesh.n_nodes), mesh.nodes[:, 1]]), degree)
    else:
        vals = _field(cv.x, degree)
        expect = _field(mesh.nodes, degree)
    out = spr_fit(mesh, cv.x, vals)
    assert np.abs(out[mesh.node_dof] - expect).max() < 1e-10


@pytest.mark.parametrize("degree", [1, 2])
def test_spr_is_not_exact_beyond_its_degree(degree):
    mesh = box_mesh(6, 6, degree=degree)
    cv = cell_values(mesh.cell_coords, mesh.element, sampling_points(degree))
    f = lambda xy: np.sin(4 * xy[..., 0]) * np.exp(xy[..., 1])
    out = spr_fit(mesh, cv.x, f(cv.x)[..., None])[:, 0]
    err = np.abs(out[mesh.node_dof] - f(mesh.nodes))
    assert 1e-6 < err.max() < 1.0


@pytest.mark.parametrize("degree", [1, 2])
def test_nodal_average_and_l2_reproduce_nodal_fields(degree):
    mesh = sine_distortion(box_mesh(7, 7, bounds=(-1, 1, -1, 1), degree=degree), 0.3)
    disc = discretise(mesh)
    # a field in the nodal space: linear in x, y is in the isoparametric space on any mesh
    values_nodes = _field(mesh.nodes, 1)
    values_qp = np.einsum("qa,cak->cqk", disc.qp.N, values_nodes[mesh.cells])
    assert np.abs(l2_project_values(disc, values_qp)[mesh.node_dof] - values_nodes).max() < 1e-10
    # nodal averaging is exact on fields constant per component, and only on those
    const = np.ones_like(values_qp) * [1.0, -2.0, 3.0]
    assert np.allclose(nodal_average_values(disc, const), [1.0, -2.0, 3.0])
    assert np.abs(nodal_average_values(disc, values_qp)[mesh.node_dof] - values_nodes).max() > 1e-4


@pytest.mark.parametrize("method", ["nodal", "l2", "spr"])
def test_recovery_of_a_linear_velocity_stress(method):
    mesh = box_mesh(5, 5, degree=1)
    disc = discretise(mesh)
    vel = np.column_stack([mesh.nodes[:, 0] + 2 * mesh.nodes[:, 1], -mesh.nodes[:, 1]])
    sol = StokesSolution(disc, vel, np.zeros((25, 1)), np.full((25, 9), 2.0), 0.0, 1)
    out = recover(sol, method)
    # tau = 2 eta edot, eta = 2: edot = [[1, 1], [1, -1]]
    assert np.allclose(out, [4.0, -4.0, 4.0])


def test_unknown_recovery():
    mesh = box_mesh(2, 2)
    sol = StokesSolution(discretise(mesh), np.zeros((9, 2)), np.zeros((4, 1)), np.ones((4, 9)), 0.0, 1)
    with pytest.raises(ValueError, match="spr"):
        recover(sol, "patchy")
    assert recover(sol, "none") is None


def test_sides_recovery_keeps_each_materials_stress_apart():
    # SolCx with the jump on a cell edge and the exact viscosity: each side's cells are of one viscosity.
    # tau_xx jumps there (a factor of the contrast); averaged per side, the interface nodes carry each side's
    # value, and the maximum error (measured per side) converges, where plain nodal averaging's does not
    from picfem.measures.errors import ErrorEvaluator
    from picfem.models import run_model
    from picfem.recovery import StressField
    from picfem.recovery.sides import cell_sides

    errs = {"nodal": [], "sides": []}
    ns = (16, 32, 64)
    for n in ns:
        r = run_model("solcx", n=n, interface=0.5, viscosity="exact", recovery="none")
        mesh, ex, sol = r.problem.mesh, r.problem.exact, r.solution
        regions = ex.region(mesh.cell_centres)
        ev = ErrorEvaluator(mesh, ex, cell_region=regions)
        for rec in errs:
            errs[rec].append(ev(sol, recover(sol, rec))["max_normalised"]["sxx"])
        side = cell_sides(sol.eta_qp)
        assert len(np.unique(side)) == 2 and np.array_equal(side, regions)
        two = recover(sol, "sides")
        assert two.shape == (mesh.n_cells, mesh.cell_dof_nodes.shape[1], 3)
        # away from the interface the two recoveries agree; at it, nodal is the mean of the two sides (weighted)
        far = np.abs(mesh.cell_centres[:, 0] - 0.5) > 2.0 / n
        one = recover(sol, "nodal")
        assert np.allclose(two[far], one[mesh.cell_dof_nodes[far]])
        field = StressField(two, mesh)
        assert field.two_valued and field.at_dof_nodes().shape == one.shape
        assert np.allclose(field.at_dof_nodes()[mesh.cell_dof_nodes[far]], two[far])  # one value where sides agree
        assert np.array_equal(StressField(one, mesh).at_cell_nodes(), one[mesh.cell_dof_nodes])
    rate = lambda e: convergence_rate(1.0 / np.array(ns), e)  # noqa: E731
    assert rate(errs["sides"]) > 0.8
    assert rate(errs["nodal"]) < 0.3 and errs["nodal"][-1] > 5 * errs["sides"][-1]
