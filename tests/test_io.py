import meshio
import numpy as np
import pytest

from picfem.io import second_invariant, write_run
from picfem.models import run_model


@pytest.mark.parametrize("element", ["Q1", "Q2", "Q2-Q1"])
def test_fields_read_back_with_meshio(tmp_path, element):
    r = run_model("simple-shear", element=element, n=5, param=0.3, viscosity="Element")
    files = write_run(r, tmp_path)
    assert {f.suffix for f in files} >= {".xdmf", ".h5", ".json"}
    m = meshio.read(files[0])
    mesh = r.problem.mesh
    assert np.allclose(m.points[:, :2], mesh.nodes)
    assert m.cells[0].type == ("quad" if element == "Q1" else "quad9")
    assert r.summary["element"] == element
    assert np.array_equal(m.cells[0].data, mesh.cells)
    assert np.allclose(m.point_data["velocity"][:, :2], r.solution.node_velocity)
    s = r.stress_nodes[mesh.node_dof]
    assert np.allclose(m.point_data["stress"][:, [0, 4, 1]], s)
    assert np.allclose(m.point_data["stress_II"], second_invariant(s))
    eta = m.cell_data["viscosity"][0]
    mixed = r.swarm.mixed_cells()
    assert np.allclose(eta[mixed], 2 / (1 + 1e-3))
    frac = m.cell_data["material_fraction_1"][0]
    assert np.all((frac[mixed] > 0) & (frac[mixed] < 1))
    assert np.allclose(frac + m.cell_data["material_fraction_0"][0], 1)
    if element == "Q2-Q1":  # the continuous pressure at the nodes, and at the cell centres
        pn = m.point_data["pressure"]
        assert np.allclose(pn[mesh.cells[:, :4]], r.solution.pressure)
        assert np.allclose(m.cell_data["pressure"][0], pn[mesh.cells[:, 8]])  # the centre node
    p = meshio.read(tmp_path / f"{files[0].stem}_particles.xdmf")
    assert len(p.points) == r.swarm.n_particles
    assert np.allclose(p.point_data["viscosity"], r.swarm.viscosity)


def test_second_invariant():
    assert second_invariant(np.array([[3.0, -3.0, 4.0]])) == pytest.approx(5.0)


def test_a_two_valued_stress_goes_out_as_point_and_cell_data(tmp_path):
    r = run_model("inclusion", n=15, param=0.35, viscosity="Fitted", recovery="sides")
    m = meshio.read(write_run(r, tmp_path)[0])
    mesh = r.problem.mesh
    assert np.allclose(m.points[:, :2], mesh.nodes)  # the moved mesh
    side = m.cell_data["stress_side"][0]
    assert side.shape == (mesh.n_cells, 9)
    assert np.allclose(side[:, 1], r.stress_nodes[..., 2].mean(axis=1))
    assert np.allclose(m.cell_data["stress_II_side"][0], second_invariant(r.stress_nodes.mean(axis=1)))
    assert m.point_data["stress"].shape == (mesh.n_nodes, 9)
