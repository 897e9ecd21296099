import numpy as np
import pytest

from picfem.models import build_problem
from picfem.particles import layout_points, make_swarm


def test_spacefiller_strata_and_reproducibility():
    u = layout_points("spacefiller", 32, 2)
    assert u.shape == (2, 32, 2)
    # every column and row stratum of width 2/32 holds one particle
    for k in range(2):
        strata = np.floor((u[0, :, k] + 1) / 2 * 32).astype(int)
        assert sorted(strata) == list(range(32))
    assert np.array_equal(layout_points("spacefiller", 32, 1), layout_points("spacefiller", 32, 1))
    assert not np.array_equal(layout_points("spacefiller", 32, 1, seed=3), layout_points("spacefiller", 32, 1))


def test_random_layout_is_seeded():
    a = layout_points("random", 16, 3, seed=1)
    assert np.array_equal(a, layout_points("random", 16, 3, seed=1))
    assert not np.array_equal(a, layout_points("random", 16, 3, seed=2))
    assert np.all(np.abs(a) <= 1)


def test_regular_layout_needs_a_square():
    assert layout_points("regular", 25, 1).shape == (1, 25, 2)
    with pytest.raises(ValueError, match="square"):
        layout_points("regular", 32, 1)


@pytest.mark.parametrize("model", ["simple-shear", "simple-shear-distorted", "solcx"])
def test_swarm_materials_and_mixed_cells(model):
    pr = build_problem(model, element="Q2", n=7, param=0.25 if model != "simple-shear-distorted" else 0.8)
    sw = make_swarm(pr)
    assert sw.n_particles == 32 * pr.mesh.n_cells
    assert np.array_equal(sw.material, pr.material_at(sw.positions))
    mixed = sw.mixed_cells()
    # a mixed cell is one the interface crosses
    lo = np.minimum.reduceat(sw.material, sw.start[:-1])
    hi = np.maximum.reduceat(sw.material, sw.start[:-1])
    assert np.array_equal(mixed, lo != hi)
    assert mixed.sum() >= 7


def test_thin_sliver_is_seen_by_spacefiller():
    # interface 10% into the middle row: every cell of that row is mixed
    pr = build_problem("simple-shear", n=15, param=0.1)
    assert make_swarm(pr).mixed_cells().sum() == 15


def test_random_layout_misses_thin_slivers_spacefiller_does_not():
    # a cell cut 10 % from its edge: each of 32 random particles misses the strip with
    # probability 0.9, so about 0.9^32 = 3.4 % of the 133 cells are not seen as mixed
    pr = build_problem("simple-shear", n=133, param=0.1)
    missed = 133 - make_swarm(pr, layout="random", seed=0).mixed_cells().sum()
    assert 1 <= missed <= 12
    assert make_swarm(pr).mixed_cells().sum() == 133
