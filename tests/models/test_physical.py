"""The models without exact solutions: geometry, units, faults, reference comparison."""

import json
import subprocess
import sys

import numpy as np
import pytest

from picfem.models import build_problem, run_model
from picfem.models.faults import distance_to_polyline, place_faults, read_faults
from picfem.models.units import stress_to_mpa
from picfem.particles import make_swarm


def test_units():
    # 1e21 Pa s times (1 cm/yr) / km, in MPa
    assert stress_to_mpa() == pytest.approx(1e21 * 0.01 / (365.25 * 86400) / 1e3 / 1e6)


def test_shear_zone_reference_mesh_has_no_mixed_cells():
    pr = build_problem("shear-zone", reference=True)
    sw = make_swarm(pr, ppc=16)
    assert sw.mixed_cells().sum() == 0
    assert np.any(sw.material == 1)  # the zone is there, in cells of its own
    test = build_problem("shear-zone")
    assert make_swarm(test, ppc=16).mixed_cells().sum() > 100
    # its cell heights span about 0.21 m to 330 m (the paper's figures)
    m = pr.mesh
    h = np.abs(m.nodes[m.cells[:, 3], 1] - m.nodes[m.cells[:, 0], 1])
    assert h.min() == pytest.approx(2.1e-4, rel=0.05) and 0.25 < h.max() < 0.36


def test_shear_zone_run_in_physical_units():
    s = run_model("shear-zone", n="150x75", viscosity="Element").summary
    assert s["units"]["stress"] == "MPa" and s["units"]["length"] == "km"
    assert s["n_mixed_cells"] > 0 and s["div_residual"] < 1e-9
    assert s["shape"] == [150, 75] and len(s["tips"]) == 2


def test_fault_example_is_placed_along_x():
    faults = place_faults(read_faults(), (0, 1110, 0, 484))
    saf = next(f for f in faults if f.name == "San Andreas")
    assert saf.align
    assert saf.xy[0, 1] == pytest.approx(saf.xy[-1, 1])  # its ends lie on one line y = const
    assert 800 < saf.xy[-1, 0] - saf.xy[0, 0] < 1110
    assert all(f.width == 10.0 for f in faults)


def test_distance_to_polyline():
    v = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]])
    pts = np.array([[5.0, 3.0], [12.0, 5.0], [-3.0, -4.0], [50.0, 50.0]])
    d = distance_to_polyline(pts, v, reach=10.0)
    assert np.allclose(d[:3], [3.0, 2.0, 5.0]) and np.isinf(d[3])


@pytest.mark.parametrize("content, words", [
    ("{not json", "not valid GeoJSON"),
    ('{"type": "FeatureCollection", "features": []}', "no features"),
    ('{"type": "FeatureCollection", "features": [{"type": "Feature", "properties": {"name": "A"},'
     ' "geometry": {"type": "Point", "coordinates": [0, 0]}}]}', "'A'"),
    ('{"type": "FeatureCollection", "features": [{"type": "Feature", "properties": {"name": "B", "width_km": 0},'
     ' "geometry": {"type": "LineString", "coordinates": [[-118, 35], [-117, 35]]}}]}', "positive width"),
    ('{"type": "FeatureCollection", "features": [{"type": "Feature", "properties": {"name": "C"},'
     ' "geometry": {"type": "LineString", "coordinates": [[-118, 35]]}}]}', "two finite"),
])
def test_bad_geojson_names_the_feature(tmp_path, content, words):
    f = tmp_path / "f.geojson"
    f.write_text(content)
    with pytest.raises(ValueError, match=words):
        read_faults(f)


def test_trace_outside_the_box(tmp_path):
    f = tmp_path / "big.geojson"
    f.write_text(json.dumps({"type": "FeatureCollection", "units": "km", "features": [
        {"type": "Feature", "properties": {"name": "Long"},
         "geometry": {"type": "LineString", "coordinates": [[0, 0], [2000, 0]]}}]}))
    with pytest.raises(ValueError, match="'Long' lies"):
        build_problem("fault-network", faults=str(f))


def test_fault_network_cli_and_compare(tmp_path):
    cli = [sys.executable, "-m", "picfem.cli"]
    out = tmp_path / "faults"
    for n, visc in (("100x50", "Direct"), ("100x50", "Gauss-Hm2")):
        subprocess.run(cli + ["run", "fault-network", "--n", n, "--viscosity", visc, "--ppc", "8", "--out", str(out)],
                       check=True, capture_output=True)
    subprocess.run(cli + ["run", "fault-network", "--n", "200x100", "--viscosity", "exact", "--out",
                          str(out / "reference")], check=True, capture_output=True)
    res = subprocess.run(cli + ["compare", str(out), "--reference", str(out / "reference"), "--json"],
                         check=True, capture_output=True, text=True)
    runs = {r["run"]: r["difference"] for r in json.loads(res.stdout)["runs"]}
    assert len(runs) == 2
    for d in runs.values():
        assert set(d) >= {"rms", "p50", "p99", "max", "rms_away_from_tips", "rms_away_from_tips_and_corners"}
        for f in ("sxy", "sII"):
            assert 0 < d["p50"][f] <= d["p99"][f] <= d["max"][f]
    # measured (MPa): RMS sII 87.5 with Direct, 40.4 with Gauss-Hm2; medians 51.0 and 15.0: the paper's lobes
    # of Direct along the faults, which Gauss-Hm2 removes
    direct, gauss = runs["fault-network_Q1_100x50_Direct_nodal"], runs["fault-network_Q1_100x50_Gauss-Hm2_nodal"]
    assert direct["rms"]["sII"] == pytest.approx(87.5, rel=0.1) and gauss["rms"]["sII"] == pytest.approx(40.4, rel=0.1)
    assert gauss["p50"]["sII"] < 0.5 * direct["p50"]["sII"]
    assert (out / "compare" / "compare_fault-network_Q1_100x50_Direct_nodal_sII.png").exists()
    bad = subprocess.run(cli + ["run", "fault-network", "--faults", str(tmp_path / "missing.geojson")],
                         capture_output=True, text=True)
    assert bad.returncode == 2 and "cannot read fault file" in bad.stderr
