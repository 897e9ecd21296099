"""Pre-processing schemes: agreement with one material, ordering of means, bad input."""

import numpy as np
import pytest

from picfem.models import build_problem, run_model
from picfem.particles import make_swarm, swarm_from_positions
from picfem.stokes import discretise
from picfem.viscosity import project_viscosity, resolve_scheme, scheme_names
from picfem.viscosity.direct import nearest_particle_in_cell

ALL = ["Direct", "Node", "Element", "Gauss-Hm0.5", "Gauss-Hm2", "Gauss-Am1", "Gauss-Gm4"]


def _setup(model="simple-shear", element="Q1", n=9, param=None, ppc=32, layout="spacefiller", seed=0):
    pr = build_problem(model, element=element, n=n, param=param)
    return pr, discretise(pr.mesh), make_swarm(pr, ppc=ppc, layout=layout, seed=seed)


@pytest.mark.parametrize("element", ["Q1", "Q2"])
def test_one_material_every_scheme_agrees(element):
    pr, disc, sw = _setup(element=element, n=5)
    one = sw.__class__(sw.mesh, sw.positions, sw.cell, sw.local, np.zeros_like(sw.material), np.array([7.0, 7.0]))
    for name in ALL:
        eta = project_viscosity(name, disc, pr, one)
        assert np.allclose(eta, 7.0), name


def test_one_material_same_solution():
    sols = [run_model("simple-shear", n=7, interface=1 - 1e-9, viscosity=v).summary["errors"]["rms"]["vx"]
            for v in ("Direct", "Node", "Element", "Gauss-Hm2")]
    # interface above every particle: one material, identical runs
    assert np.allclose(sols, sols[0], rtol=1e-10)


@pytest.mark.parametrize("d", [0.5, 1, 2, 4])
def test_means_are_ordered_on_mixed_cells(d):
    pr, disc, sw = _setup(n=9, param=0.3)
    mixed = sw.mixed_cells()
    assert mixed.any()
    am = project_viscosity(f"Gauss-Am{d}", disc, pr, sw)
    gm = project_viscosity(f"Gauss-Gm{d}", disc, pr, sw)
    hm = project_viscosity(f"Gauss-Hm{d}", disc, pr, sw)
    assert np.all(am[mixed] >= gm[mixed] * (1 - 1e-12))
    assert np.all(gm[mixed] >= hm[mixed] * (1 - 1e-12))
    assert np.any(am[mixed] > hm[mixed] * 1.01)
    direct = project_viscosity("Direct", disc, pr, sw)
    assert np.array_equal(hm[~mixed], direct[~mixed])


def test_gauss_matches_brute_force_reference():
    pr, disc, sw = _setup(model="simple-shear-distorted", n=7, param=0.6)
    eta = project_viscosity("Gauss-Hm1", disc, pr, sw)
    h = np.sqrt(np.prod(pr.mesh.cell_size))
    mixed = np.nonzero(sw.mixed_cells())[0]
    for c in mixed[:3]:
        for q in range(disc.n_qp):
            x = disc.qp.x[c, q]
            d = sw.positions - x
            d[:, 0] -= 2.0 * np.round(d[:, 0] / 2.0)  # periodic width 2
            r = np.hypot(d[:, 0], d[:, 1])
            sel = r <= h
            w = 1 / r[sel]
            ref = w.sum() / (w / sw.viscosity[sel]).sum()
            assert eta[c, q] == pytest.approx(ref, rel=1e-12)


def test_direct_matches_brute_force():
    pr, disc, sw = _setup(n=4, layout="random", seed=5)
    idx = nearest_particle_in_cell(disc, sw)
    for c in range(pr.mesh.n_cells):
        own = np.nonzero(sw.cell == c)[0]
        for q in range(disc.n_qp):
            d = np.linalg.norm(sw.positions[own] - disc.qp.x[c, q], axis=1)
            assert idx[c, q] == own[np.argmin(d)]
    # kept for this discretisation (a time step's viscosity and density share it), read-only
    assert nearest_particle_in_cell(disc, sw) is idx and not idx.flags.writeable
    other = discretise(pr.mesh, quadrature=2)
    assert nearest_particle_in_cell(other, sw).shape == (pr.mesh.n_cells, 4)


def test_element_harmonic_mean_of_types_and_of_particles():
    pr, disc, sw = _setup(n=9, param=0.3)
    mixed = sw.mixed_cells()
    eta = project_viscosity("Element", disc, pr, sw)
    assert np.allclose(eta[mixed], 2 / (1 / 1.0 + 1 / 1e3))
    eta_p = project_viscosity("Element", disc, pr, sw, weighting="particles")
    c = np.nonzero(mixed)[0][0]
    v = sw.viscosity[sw.cell == c]
    assert eta_p[c, 0] == pytest.approx(len(v) / (1 / v).sum())


def test_particle_on_quadrature_point_does_not_divide_by_zero():
    pr = build_problem("simple-shear", n=3, param=0.5)
    disc = discretise(pr.mesh)
    pos = np.concatenate([disc.qp.x.reshape(-1, 2), make_swarm(pr, ppc=4).positions])
    mat = pr.material_at(pos)
    sw = swarm_from_positions(pr.mesh, pos, mat, pr.material_viscosity)
    eta = project_viscosity("Gauss-Hm1", disc, pr, sw)
    assert np.all(np.isfinite(eta)) and np.all(eta > 0)


def test_node_q2_stays_positive_and_bounded():
    pr, disc, sw = _setup(model="solcx", element="Q2", n=7, param=0.35)
    eta = project_viscosity("Node", disc, pr, sw)
    assert np.all(eta >= 1.0 - 1e-12) and np.all(eta <= 1e3 * (1 + 1e-12))


def test_names_and_bad_input():
    assert resolve_scheme("gauss-hm2")[1] == {"mean": "harmonic", "distance": 2.0}
    assert resolve_scheme("Gauss-Am0.5")[1]["distance"] == 0.5
    with pytest.raises(ValueError, match="Gauss-Hm<d>"):
        resolve_scheme("Nearest")
    for bad in ("Gauss-Hm0", "Gauss-Hm-1", "Gauss-Hmx"):
        with pytest.raises(ValueError, match="distance"):
            resolve_scheme(bad)
    assert "Direct" in scheme_names()


def test_empty_cell_and_bad_particles():
    pr = build_problem("simple-shear", n=3)
    disc = discretise(pr.mesh)
    one = np.array([[0.0, 0.0]])
    sw = swarm_from_positions(pr.mesh, one, [0], pr.material_viscosity)
    with pytest.raises(ValueError, match="hold no particles"):
        project_viscosity("Direct", disc, pr, sw)
    with pytest.raises(ValueError, match="outside"):
        swarm_from_positions(pr.mesh, [[3.0, 0.0]], [0], pr.material_viscosity)
    with pytest.raises(ValueError, match="positive and finite"):
        swarm_from_positions(pr.mesh, one, [0], [np.inf, 1.0])
    with pytest.raises(ValueError, match="ppc"):
        make_swarm(pr, ppc=0)
    with pytest.raises(ValueError, match="layout"):
        make_swarm(pr, layout="hexagonal")
