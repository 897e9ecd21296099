import numpy as np
import pytest

from picfem.fem import map_points
from picfem.mesh import box_mesh, locate_points, sine_distortion


@pytest.mark.parametrize("degree", [1, 2])
def test_box_mesh_counts_and_boundaries(degree):
    m = box_mesh(5, 3, bounds=(0, 5, 0, 3), degree=degree)
    assert m.n_cells == 15
    assert m.n_nodes == (degree * 5 + 1) * (degree * 3 + 1)
    assert np.allclose(m.nodes[m.boundaries["left"], 0], 0)
    assert np.allclose(m.nodes[m.boundaries["top"], 1], 3)
    # cell (i, j) = (2, 1) has its first corner at (2, 1)
    assert np.allclose(m.nodes[m.cells[1 * 5 + 2, 0]], [2, 1])
    # counter-clockwise corners: positive signed area
    c = m.cell_coords[:, :4]
    area = 0.5 * np.sum(c[:, :, 0] * np.roll(c[:, :, 1], -1, 1) - np.roll(c[:, :, 0], -1, 1) * c[:, :, 1], axis=1)
    assert np.allclose(area, 1.0)


@pytest.mark.parametrize("degree", [1, 2])
def test_periodic_identifies_left_and_right(degree):
    m = box_mesh(4, 2, degree=degree, periodic_x=True)
    assert np.array_equal(m.node_dof[m.boundaries["left"]], m.node_dof[m.boundaries["right"]])
    assert m.n_dof_nodes == m.n_nodes - len(m.boundaries["right"])
    assert len(np.unique(m.node_dof)) == m.n_dof_nodes


def test_sine_distortion_moves_only_the_band():
    m = box_mesh(15, 15, bounds=(-1, 1, -1, 1), degree=1, periodic_x=True)
    d = sine_distortion(m, 0.8, k=4)
    dy = 2 / 15
    moved = np.abs(d.nodes[:, 1] - m.nodes[:, 1]) > 0
    assert np.all(np.abs(m.nodes[moved, 1]) < 2 * dy)
    expect = m.nodes[:, 1] + np.where(np.abs(m.nodes[:, 1]) < 2 * dy * (1 - 1e-12),
                                      0.8 * dy * np.sin(8 * np.pi * m.nodes[:, 0]), 0)
    assert np.allclose(d.nodes[:, 1], expect)


@pytest.mark.parametrize("n", [7, 9, 17])
def test_q2_sine_distortion_is_curved_and_valid(n):
    from picfem.fem import cell_values, composite_rule

    m = box_mesh(n, n, bounds=(-1, 1, -1, 1), degree=2, periodic_x=True)
    d = sine_distortion(m, 0.8, k=4)
    dy = 2 / n
    shift = (d.nodes[:, 1] - m.nodes[:, 1]) / (0.8 * dy * np.sin(8 * np.pi * m.nodes[:, 0]) + 1e-300)
    y0 = np.abs(m.nodes[:, 1])
    inner = y0 < 1.5 * dy + 1e-9
    edge = np.isclose(y0, 2 * dy)
    s = np.abs(np.sin(8 * np.pi * m.nodes[:, 0])) > 1e-6
    assert np.allclose(shift[inner & s], 1.0)       # the paper's rule inside the band
    assert np.allclose(shift[edge & s], 0.5)        # half on the band's edge rows
    assert np.all(d.nodes[y0 > 2 * dy + 1e-9, 1] == m.nodes[y0 > 2 * dy + 1e-9, 1])
    cv = cell_values(d.cell_coords, d.element, composite_rule(10, 3).points)
    assert cv.detJ.min() > 0
    assert np.array_equal(d.nodes[:, 0], m.nodes[:, 0])
    assert m.nodes is not d.nodes  # the original is untouched
    with pytest.raises(ValueError, match="beta"):
        sine_distortion(m, 1.2)


@pytest.mark.parametrize("degree", [1, 2])
def test_locate_points_on_distorted_mesh(degree):
    m = sine_distortion(box_mesh(9, 9, bounds=(-1, 1, -1, 1), degree=degree, periodic_x=True), 0.8)
    rng = np.random.default_rng(1)
    cells = rng.integers(0, m.n_cells, 500)
    xi = rng.uniform(-0.999, 0.999, (500, 2))
    xy = map_points(m.cell_coords[cells], m.element, xi)
    c, x = locate_points(m, xy)
    assert np.array_equal(c, cells)
    assert np.allclose(x, xi, atol=1e-9)


def test_locate_points_outside_is_an_error():
    m = box_mesh(4, 4)
    with pytest.raises(ValueError, match="outside"):
        locate_points(m, [[0.5, 0.5], [1.5, 0.5]])


def test_bad_mesh_sizes():
    with pytest.raises(ValueError, match="positive integer"):
        box_mesh(0, 3)
    with pytest.raises(ValueError, match="bounds"):
        box_mesh(2, 2, bounds=(1, 0, 0, 1))


@pytest.mark.parametrize("degree", [1, 2])
def test_inverse_map_from_a_given_start_and_without_restarts(degree):
    from picfem.mesh.locate import inverse_map

    mesh = sine_distortion(box_mesh(8, 8, degree=degree), beta=0.8)
    rng = np.random.default_rng(5)
    cells = rng.integers(0, mesh.n_cells, 400)
    xi = rng.uniform(-1, 1, (400, 2))
    x = np.stack([map_points(mesh.cell_coords[c], mesh.element, xi[k:k + 1])[0] for k, c in enumerate(cells)])
    for start in (None, np.clip(xi + rng.normal(0, 0.1, xi.shape), -1, 1)):
        got, conv = inverse_map(mesh.cell_coords[cells], mesh.element, x, start=start)
        assert conv.all() and np.allclose(got, xi, atol=1e-10)
    # points of other cells: without restarts, Newton gives up on them quickly and says so (or lands outside)
    other = (cells + 3) % mesh.n_cells
    got, conv = inverse_map(mesh.cell_coords[other], mesh.element, x, restarts=False)
    inside = conv & np.all(np.abs(got) <= 1 + 1e-10, axis=1)
    assert not inside.any()


def test_a_moved_discretisation_shares_its_patterns():
    from picfem.stokes import discretise

    mesh = box_mesh(6, 6, degree=2)
    disc = discretise(mesh)
    free = np.ones(disc.n_velocity_dofs, bool)
    pattern = disc.velocity_pattern(free)
    moved = disc.on_moved_mesh(sine_distortion(mesh, beta=0.5))
    assert moved.velocity_pattern(free) is pattern
    assert not np.allclose(moved.qp.x, disc.qp.x)
    with pytest.raises(ValueError, match="same cells"):
        disc.on_moved_mesh(box_mesh(5, 5, degree=2))
