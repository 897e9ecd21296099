import numpy as np
import pytest

from picfem.models import build_problem
from picfem.particles import layout_points, make_swarm
from picfem.particles.layouts import sobol_points
from picfem.mesh.locate import locate_points


def test_spacefiller_net_strata_and_reproducibility():
    u = layout_points("spacefiller-net", 32, 2)
    assert u.shape == (2, 32, 2)
    assert np.array_equal(u[0], u[1])
    # every column and row stratum of width 2/32 holds one particle
    for k in range(2):
        strata = np.floor((u[0, :, k] + 1) / 2 * 32).astype(int)
        assert sorted(strata) == list(range(32))
    assert not np.array_equal(layout_points("spacefiller-net", 32, 1, seed=3), layout_points("spacefiller-net", 32, 1))


def _slow_sobol(n, polys):
    """Reference Sobol points 1..n, one at a time by the Antonov-Saleev recursion (pyamg style)."""
    out = []
    for degree, coeffs, m in polys:
        m = list(m)
        while len(m) < 32:
            k = len(m)
            new = m[k - degree] ^ (m[k - degree] << degree)
            for j, a in enumerate(coeffs, start=1):
                if a:
                    new ^= m[k - j] << j
            m.append(new)
        v = [m[k] << (31 - k) for k in range(32)]
        x, col = 0, []
        for i in range(1, n + 1):
            c = (i & -i).bit_length() - 1  # the bit that changes between gray(i - 1) and gray(i)
            x ^= v[c]
            col.append(x / 2**32)
        out.append(col)
    return np.array(out).T


def test_sobol_points_match_the_recursion():
    ref = _slow_sobol(300, [(1, (), (1,)), (2, (1,), (1, 1))])
    assert np.array_equal(sobol_points(np.arange(1, 301)), ref)
    # the first points of this sequence, as the paper's code creates them in its first cell
    assert np.array_equal(ref[:6], [[0.5, 0.5], [0.25, 0.75], [0.75, 0.25], [0.375, 0.625], [0.875, 0.125],
                                    [0.125, 0.375]])
    # arbitrary, unsorted indices
    idx = np.array([17, 3, 250, 1])
    assert np.array_equal(sobol_points(idx), ref[idx - 1])


def test_spacefiller_every_cell_different_and_spread():
    u = layout_points("spacefiller", 32, 133 * 133)
    assert u.shape == (133 * 133, 32, 2)
    assert np.all(np.abs(u) < 1)
    flat = np.round(u.reshape(len(u), -1), 12)
    assert len(np.unique(flat, axis=0)) == len(u)
    # each quarter of each cell holds 4..12 of the 32 (Underworld2's own: 6..10 on 4 x 4 cells)
    q = (u[..., 0] > 0) * 2 + (u[..., 1] > 0)
    counts = np.stack([(q == k).sum(axis=1) for k in range(4)], axis=1)
    assert counts.min() >= 4 and counts.max() <= 12
    assert 0.5 < counts.std() < 1.5
    # about one sequence point in ten skipped: the last index used is near 1.1 n
    pts = layout_points("spacefiller", 32, 64, seed=0).reshape(-1, 2)
    seq = 2 * sobol_points(np.arange(1, 2600)) - 1
    pos = np.array([np.nonzero(np.all(seq == p, axis=1))[0][0] for p in pts])
    steps = np.diff(pos)
    assert set(np.unique(steps)) <= {1, 2}
    assert 0.05 < np.mean(steps == 2) < 0.15


def test_spacefiller_is_deterministic_by_seed():
    a = layout_points("spacefiller", 25, 35, seed=4)
    assert np.array_equal(a, layout_points("spacefiller", 25, 35, seed=4))
    assert not np.array_equal(a, layout_points("spacefiller", 25, 35, seed=5))
    # with seed 0 the first cell starts at the sequence's first point, the cell centre
    assert np.array_equal(layout_points("spacefiller", 4, 1)[0, 0], [0.0, 0.0])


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


@pytest.mark.parametrize("model,element,param", [("simple-shear", "Q1", 0.35), ("simple-shear-distorted", "Q1", 0.8),
                                                 ("simple-shear-distorted", "Q2", 0.8), ("solcx", "Q2", 0.25)])
def test_spacefiller_particles_lie_in_their_cells(model, element, param):
    # the distorted mesh has curved Q2 cells, simple shear is periodic in x
    pr = build_problem(model, element=element, n=9, param=param)
    sw = make_swarm(pr, ppc=32, seed=2)
    cell, local = locate_points(pr.mesh, sw.positions)
    assert np.array_equal(cell, sw.cell)
    assert np.allclose(local, sw.local, atol=1e-9)
    assert np.all(sw.counts == 32)
