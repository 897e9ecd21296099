import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from picfem.cli import main
from picfem.evolve import EvolveSettings, advect, control_population, evolve, material_areas
from picfem.mesh import box_mesh
from picfem.measures.rates import convergence_rate


def _rotation_error(integrator, steps):
    # a solid-body rotation is linear, so Q1 represents it exactly: the error is the integrator's
    mesh = box_mesh(8, 8, bounds=(-1, 1, -1, 1))
    vel = np.column_stack([-mesh.nodes[:, 1], mesh.nodes[:, 0]])  # not periodic: one unknown node per node
    th = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    xy0 = 0.6 * np.column_stack([np.cos(th), np.sin(th)])
    xy = xy0.copy()
    for _ in range(steps):
        xy, clamped = advect(mesh, vel, xy, 2 * np.pi / steps, integrator)
        assert clamped == 0
    return np.abs(xy - xy0).max()


@pytest.mark.parametrize("integrator,order", [("rk2", 2), ("rk4", 4)])
def test_rotation_returns_particles_at_the_integrators_order(integrator, order):
    steps = np.array([20, 40, 80])
    err = [_rotation_error(integrator, s) for s in steps]
    rate = convergence_rate(1.0 / np.asarray(steps, dtype=float), err)
    assert rate == pytest.approx(order, abs=0.2)
    assert err[-1] < (5e-3 if order == 2 else 2e-6)


def test_particles_stay_in_a_closed_box_and_wrap_a_periodic_one():
    closed = box_mesh(4, 4)
    vel = np.tile([1.0, 0.0], (closed.n_dof_nodes, 1))
    xy, clamped = advect(closed, vel, np.array([[0.95, 0.5], [0.2, 0.5]]), 0.1, "rk2")
    assert clamped >= 1 and np.all((xy > 0) & (xy < 1))
    periodic = box_mesh(4, 4, periodic_x=True)
    vel = np.tile([1.0, 0.0], (periodic.n_dof_nodes, 1))
    xy, clamped = advect(periodic, vel, np.array([[0.95, 0.5]]), 0.1, "rk4")
    assert clamped == 0 and xy[0, 0] == pytest.approx(0.05)


def test_population_control_adds_and_removes_without_making_material():
    mesh = box_mesh(2, 1, bounds=(0, 2, 0, 1))
    rng = np.random.default_rng(0)
    # 30 particles in cell 0, 2 in cell 1; material 0 below y = 0.5, 1 above
    xy = np.concatenate([rng.uniform([0, 0], [1, 1], (30, 2)), [[1.5, 0.25], [1.5, 0.75]]])
    mat = (xy[:, 1] > 0.5).astype(np.int64)
    cell = (xy[:, 0] >= 1).astype(np.int64)
    p, m, v, c, added, removed = control_population(mesh, xy, mat, None, cell, min_ppc=8, max_ppc=16)
    counts = np.bincount(c, minlength=2)
    assert removed == 14 and added == 6 and counts.tolist() == [16, 8]
    new = p[32 - 14:]
    assert np.array_equal(m[32 - 14:], (new[:, 1] > 0.5).astype(int))  # nearest particle's material
    assert set(np.unique(m)) <= {0, 1} and v is None
    area = material_areas(mesh, c, m, 2, np.array([1.0, 1.0]))
    assert area.sum() == pytest.approx(2.0)


def _rt(out, steps, checkpoint_every=2):
    return evolve("rayleigh-taylor", n=8, settings=EvolveSettings(steps=steps, checkpoint_every=checkpoint_every,
                                                                  every=3), out=out, progress=False)


def test_a_resumed_run_has_the_uninterrupted_history(tmp_path):
    whole = _rt(tmp_path / "a", 6)["history"]
    part = _rt(tmp_path / "b", 3)  # stops after step 3 with a checkpoint, as a kill after it would
    assert part["resumed_from"] is None and len(part["history"]) == 3
    again = _rt(tmp_path / "b", 6)
    assert again["resumed_from"] == 3
    keys = [k for k in whole[0] if not k.endswith("seconds")]
    assert [[r[k] for k in keys] for r in again["history"]] == [[r[k] for k in keys] for r in whole]
    assert (tmp_path / "a" / "history.csv").exists() and (tmp_path / "a" / "vrms.png").exists()
    assert any(p.suffix == ".xdmf" for p in (tmp_path / "a" / "fields").iterdir())


def test_killed_evolve_resumes_with_the_same_command(tmp_path):
    out = tmp_path / "rt"
    cmd = [sys.executable, "-m", "picfem.cli", "evolve", "rayleigh-taylor", "--n", "8", "--steps", "40",
           "--checkpoint-every", "5", "--every", "100", "--out", str(out), "--json"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL)
    t0 = time.time()
    while not (out / "checkpoint.npz").exists() and time.time() - t0 < 60:
        time.sleep(0.05)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    res = json.loads(subprocess.run(cmd, capture_output=True, text=True, check=True).stdout)
    assert res["steps"] >= 1 and res["resumed_from_step"] is not None
    whole = json.loads(subprocess.run(cmd[:-3] + ["--out", str(tmp_path / "whole"), "--json"], capture_output=True,
                                      text=True, check=True).stdout)
    import csv

    def rows(p):
        return [{k: v for k, v in r.items() if not k.endswith("seconds")} for r in csv.DictReader(open(p))]

    assert rows(out / "history.csv") == rows(tmp_path / "whole" / "history.csv")
    assert whole["steps"] == 40


@pytest.mark.parametrize("argv,match", [
    (["--dt", "-1"], "time step"),
    (["--dt", "nan"], "time step"),
    (["--courant", "0"], "Courant"),
    (["--courant", "inf"], "Courant"),
    (["--max-change", "-0.1"], "time step"),
    (["--min-ppc", "40", "--max-ppc", "20"], "must not exceed"),
    (["--integrator", "euler"], "unknown integrator"),
    (["--viscosity", "exact"], "particle scheme"),
    (["--viscosity", "Cut", "--scheme-option", "kk=2"], "has no option 'kk'"),
])
def test_bad_evolve_input_is_a_clear_error(argv, match, capsys, tmp_path):
    code = main(["evolve", "rayleigh-taylor", "--n", "4", "--steps", "1", *argv])
    assert code == 2
    assert match in capsys.readouterr().err


def test_negative_density_is_refused():
    from picfem.models import define_model

    pr = define_model(n=4, boundary=dict.fromkeys(("left", "right", "bottom", "top"), "free-slip"),
                      materials=lambda xy: (xy[:, 1] > 0.5).astype(int), material_viscosity=[1.0, 1.0],
                      material_density=[1.0, -3.0], gravity=(0.0, -10.0))
    with pytest.raises(ValueError, match="densities must be finite and not negative"):
        evolve(pr, settings=EvolveSettings(steps=1), progress=False)


def test_density_by_the_viscosity_schemes():
    from picfem.evolve.stepper import density_qp
    from picfem.models.run import prepare_run
    from picfem.viscosity.direct import nearest_particle_in_cell

    ctx = prepare_run("rayleigh-taylor", n=8)
    sw, disc, pr = ctx.swarm(), ctx.disc, ctx.problem
    direct = density_qp(disc, pr, sw)
    assert np.array_equal(direct, pr.material_density[sw.material[nearest_particle_in_cell(disc, sw)]])
    am = density_qp(disc, pr, sw, "Gauss-Am2")
    mixed = sw.mixed_cells()
    assert np.array_equal(am[~mixed], direct[~mixed])  # the Gauss means touch mixed cells only
    assert np.all((am[mixed] > 1000) & (am[mixed] < 1010)) and not np.array_equal(am[mixed], direct[mixed])
    el = density_qp(disc, pr, sw, "Element")
    assert np.allclose(el[mixed], 2 / (1 / 1000 + 1 / 1010))  # the harmonic mean of the two types
    r = evolve("rayleigh-taylor", n=8, density="Gauss-Am2", settings=EvolveSettings(steps=2), progress=False)
    assert len(r["history"]) == 2


@pytest.mark.parametrize("degree", [1, 2])
def test_velocity_field_equals_the_shape_function_interpolant(degree):
    from picfem.evolve.advect import VelocityField, velocity_at
    from picfem.mesh import box_mesh, sine_distortion
    from picfem.mesh.locate import locate_inside

    mesh = sine_distortion(box_mesh(7, 5, degree=degree), 0.3)
    rng = np.random.default_rng(4)
    v = rng.normal(size=(mesh.n_dof_nodes, 2))
    xy = rng.uniform(0.01, 0.99, size=(2000, 2)) * [1.0, 0.5] + [0.0, 0.25]  # inside the distorted band too
    cell, xi = locate_inside(mesh, xy)
    # the slow reference: shape functions times the cell's nodal values
    ref = np.einsum("na,nak->nk", mesh.element.values(xi), v[mesh.cell_dof_nodes[cell]])
    assert np.abs(VelocityField(mesh, v)(xy, (cell, xi)) - ref).max() < 1e-12
    assert np.abs(velocity_at(mesh, v, xy) - ref).max() < 1e-12


def test_fitted_evolves_like_direct_at_the_start():
    from picfem.evolve import EvolveSettings, evolve

    runs = {v: evolve("rayleigh-taylor", n=16, viscosity=v, settings=EvolveSettings(steps=4), progress=False)
            for v in ("Direct", "Fitted")}
    d, f = runs["Direct"]["history"], runs["Fitted"]["history"]
    assert len(f) == 4
    # the same instability: vrms within 20 % of Direct's, growing; the light layer's area kept as Direct
    # keeps it on this coarse mesh (its particle shares move by 2e-3 in four steps)
    assert abs(f[0]["vrms"] / d[0]["vrms"] - 1) < 0.2
    assert f[-1]["vrms"] > f[0]["vrms"]
    assert abs(f[-1]["area_0"] / f[0]["area_0"] - 1) < 5e-3


def test_keep_inside_wraps_clamps_and_counts_and_leaves_inside_points_alone():
    from picfem.evolve.advect import keep_inside
    from picfem.mesh import box_mesh

    box = box_mesh(4, 3, bounds=(0, 2, 0, 1))
    xy = np.array([[0.5, 0.5], [1.5, 0.25]])
    out, k = keep_inside(box, xy)
    assert k == 0 and np.array_equal(out, xy) and out is not xy
    bad = np.array([[-0.1, 0.5], [1.0, 1.2], [2.0, 0.3], [0.7, 0.7]])
    out, k = keep_inside(box, bad)
    assert k == 2  # two left the box; the one on x = 2 is moved inside by rounding's width, not counted
    assert np.all((out[:, 0] > 0) & (out[:, 0] < 2) & (out[:, 1] > 0) & (out[:, 1] < 1))
    assert np.array_equal(out[3], bad[3])
    periodic = box_mesh(4, 3, bounds=(0, 2, 0, 1), periodic_x=True)
    out, k = keep_inside(periodic, np.array([[2.5, 0.5], [-0.25, 0.5]]))
    assert k == 0 and np.allclose(out[:, 0], [0.5, 1.75])


def test_the_steps_can_follow_the_flow_s_change():
    # Rayleigh-Taylor grows by about 1 % per time unit while its Courant step is 17 units at 16 x 18: with
    # max_change the first step takes a tenth of it, the next ones at most a 3 % change of vrms at its rate
    # over the last five steps, and at most twice the last step
    from picfem.evolve import EvolveSettings, evolve

    free = evolve("rayleigh-taylor", n=16, settings=EvolveSettings(steps=1))["history"]
    h = evolve("rayleigh-taylor", n=16, settings=EvolveSettings(steps=8, max_change=0.03))["history"]
    assert h[0]["dt"] == pytest.approx(0.1 * free[0]["dt"], rel=1e-12)
    for i in range(1, len(h)):
        back, row = h[max(0, i - 5)], h[i]
        rate = abs(np.log(row["vrms"] / back["vrms"])) / (row["time"] - back["time"])
        courant = 0.5 * min(0.9142 / 16, 1.0 / 18) / row["vmax"]  # 16 x 18 cells
        bound = 0.03 / rate if rate > 0 else np.inf
        assert row["dt"] == pytest.approx(min(courant, bound, 2.0 * h[i - 1]["dt"]), rel=1e-9)
    assert max(r["dt"] for r in h[1:]) < 0.5 * free[0]["dt"]  # the bound took over from Courant's
