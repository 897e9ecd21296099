"""Boundary conditions: the nodes whose tangential velocity a box side leaves free; flux-corrected data."""

import numpy as np

from picfem.mesh import box_mesh
from picfem.models import build_problem
from picfem.stokes.bc import Dirichlet, FluxCorrected, constrained_dofs, exact_data, free_slip, shear_free_nodes


def _side_nodes(mesh, side):
    return set(mesh.node_dof[mesh.boundaries[side]].tolist())


def test_free_slip_sides_are_shear_free_but_their_corners_are_not():
    mesh = box_mesh(4, 3)
    nodes = set(shear_free_nodes(mesh, free_slip("left", "right", "bottom", "top")).tolist())
    corners = {int(np.argmin(np.hypot(*(mesh.nodes - c).T))) for c in ((0, 0), (1, 0), (0, 1), (1, 1))}
    every = set().union(*(_side_nodes(mesh, s) for s in ("left", "right", "bottom", "top")))
    assert nodes == every - corners and len(nodes) == 2 * 3 + 2 * 2


def test_a_side_whose_tangential_velocity_is_given_is_not():
    # the top driven (both components given), the others free slip: the top's nodes are out, and so are the
    # left and right sides' top corners, whose tangential velocity the top gives
    mesh = box_mesh(4, 4)
    bcs = free_slip("left", "right", "bottom") + [Dirichlet("top", 0, 1.0), Dirichlet("top", 1, 0.0)]
    nodes = set(shear_free_nodes(mesh, bcs).tolist())
    assert not nodes & _side_nodes(mesh, "top")
    assert nodes == (_side_nodes(mesh, "left") | _side_nodes(mesh, "right") | _side_nodes(mesh, "bottom")) - {
        int(np.argmin(np.hypot(*(mesh.nodes - c).T))) for c in ((0, 0), (1, 0), (0, 1), (1, 1))}


def test_a_periodic_pair_of_sides_has_none():
    mesh = box_mesh(4, 4, periodic_x=True)
    nodes = set(shear_free_nodes(mesh, free_slip("bottom", "top")).tolist())
    assert nodes and not nodes & (_side_nodes(mesh, "left") | _side_nodes(mesh, "right")) - (
        _side_nodes(mesh, "bottom") | _side_nodes(mesh, "top"))


def test_flux_corrected_data_carry_their_shift_and_give_it_up_for_the_exact_field():
    # the thin zone meeting the sides: its kinks put a flux into the interpolant of the exact velocity
    problem = build_problem("laminate", n=16, param=0.3)
    mesh, bcs = problem.mesh, problem.bcs
    corrected = [b for b in bcs if isinstance(b.value, FluxCorrected)]
    assert len(corrected) == 4 and {b.component for b in corrected} == {0, 1}  # the normal components
    c = abs(corrected[0].value.shift)
    assert 0 < c < 1.0 and all(abs(b.value.shift) == c for b in corrected)
    dofs, values = constrained_dofs(mesh, bcs)
    dofs_e, values_e = constrained_dofs(mesh, exact_data(bcs))
    assert np.array_equal(dofs, dofs_e)
    diff = np.abs(values - values_e)
    # the shift on the normal components of the sides' nodes (the corners take the later side's), nowhere else
    assert np.allclose(diff[diff > 0], c, rtol=1e-12) and 0 < np.count_nonzero(diff) < len(diff)
    xy = mesh.nodes[:5]
    assert np.allclose(corrected[0].value(xy), corrected[0].value.exact(xy) + corrected[0].value.shift)
    plain = [Dirichlet("left", 0, 1.0)]
    assert exact_data(plain) == plain
