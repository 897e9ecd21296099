"""Input that would be silently ignored, or fail late, stops with a clear message first."""

import json

import numpy as np
import pytest

from picfem.cli import main
from picfem.models import define_model, run_model


def _geojson(tmp_path, features, props=None, name="g.geojson"):
    path = tmp_path / name
    path.write_text(json.dumps({"type": "FeatureCollection", "properties": {"box": [0, 1, 0, 1], **(props or {})},
                                "features": features}))
    return path


def _poly(ring, **props):
    return {"type": "Feature", "properties": {"viscosity": 10.0, **props},
            "geometry": {"type": "Polygon", "coordinates": [ring]}}


SQUARE = [[0.2, 0.2], [0.8, 0.2], [0.8, 0.8], [0.2, 0.8], [0.2, 0.2]]


@pytest.mark.parametrize("argv,words", [
    (["run", "solcx", "--ppc", "0"], "--ppc: expected a whole number >= 1"),
    (["run", "solcx", "--ppc", "-3"], "--ppc: expected a whole number >= 1"),
    (["run", "solcx", "--seed", "-1"], "--seed: expected a whole number >= 0"),
    (["run", "solcx", "--layout", "hexagonal"], "unknown particle layout 'hexagonal'"),
    (["run", "solcx", "--viscosity", "Direct", "--layout", "hexagonal"], "unknown particle layout"),
    (["study", "table-a1", "--quick", "--workers", "0"], "--workers: expected a whole number >= 1"),
    (["study", "table-a1", "--quick", "--workers", "-1"], "--workers: expected a whole number >= 1"),
    (["run", "solcx", "--n", "1"], "prescribe every velocity unknown of the 1 x 1 mesh"),
    (["run", "solcx", "--n", "100000"], "needs an estimated"),
    (["run", "solcx", "--viscosity", "Direct", "--ppc", "100000"], "needs an estimated"),
])
def test_bad_options_are_one_clear_line(argv, words, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) if "expected a whole number" in words else _nothing():
        code = main(argv)
        assert code == 2
    err = capsys.readouterr().err
    assert words in err and "Traceback" not in err


class _nothing:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False


def test_particle_options_with_a_scheme_without_particles_warn(caplog, capsys):
    assert main(["run", "solcx", "--n", "5", "--ppc", "64", "--seed", "2"]) == 0
    assert "--ppc, --seed ignored: the 'exact' scheme uses no particles" in caplog.text


def test_a_huge_mesh_is_refused_before_it_is_made():
    import resource
    import time

    t = time.perf_counter()
    with pytest.raises(MemoryError, match=r"solcx on 5000 x 5000 Q1 cells needs an estimated .* GiB"):
        run_model("solcx", n=5000)
    assert time.perf_counter() - t < 5.0  # the mesh (25 million cells) was never built
    assert resource.getrusage(resource.RUSAGE_SELF).ru_maxrss < 4 * 2**20  # KiB: well below 4 GiB


@pytest.mark.parametrize("target,words", [("file", "is not a folder"), ("device", "is not a folder"),
                                          ("unwritable", "cannot be written")])
def test_out_is_checked_before_any_work(tmp_path, capsys, target, words):
    if target == "file":
        out = tmp_path / "a-file"
        out.write_text("x")
    elif target == "device":
        out = "/dev/null"
    else:
        out = tmp_path / "a-file" / "below"
        (tmp_path / "a-file").write_text("x")
    assert main(["run", "solcx", "--n", "5", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert words in err and "solcx" not in err.split(words)[0][-20:]  # the message names --out, not the run


def test_define_model_decides_the_element_pair():
    problem = define_model("box", n=4, element="Q2-Q1", boundary={"top": {"vx": 1.0}, "bottom": "no-slip",
                                                                  "left": "free-slip", "right": "free-slip"},
                           viscosity=lambda xy: np.ones(len(xy)))
    r = run_model(problem)
    assert r.summary["element"] == "Q2-Q1" and r.solution.pressure_nodes is not None
    assert run_model(problem, element="Q2-Q1").summary["element"] == "Q2-Q1"
    with pytest.raises(ValueError, match="defined with element 'Q2-Q1', and the run asks for 'Q2'"):
        run_model(problem, element="Q2")
    with pytest.raises(ValueError, match="unknown element 'Q3'"):
        define_model("box", n=4, element="Q3", viscosity=lambda xy: np.ones(len(xy)))
    from picfem.mesh import box_mesh

    own_mesh = define_model("box", mesh=box_mesh(4, 4), boundary={"bottom": "no-slip", "top": {"vx": 1.0}},
                            viscosity=lambda xy: np.ones(len(xy)))
    assert own_mesh.element is None and run_model(own_mesh).summary["element"] == "Q1"
    with pytest.raises(ValueError, match="'Q2' needs a mesh of degree 2"):
        run_model(own_mesh, element="Q2")
    with pytest.raises(ValueError, match="'Q2-Q1' needs a mesh of degree 2"):
        define_model("box", mesh=box_mesh(4, 4), element="Q2-Q1", viscosity=lambda xy: np.ones(len(xy)))


def test_geometry_files_that_cannot_be_what_they_say_are_refused(tmp_path):
    from picfem.models import build_problem

    def build(features, props=None, **kw):
        return build_problem("geometry", n=16, geometry=_geojson(tmp_path, features, props), **kw)

    with pytest.raises(ValueError, match=r"feature 0: not a valid polygon \(Self-intersection"):
        build([_poly([[0.2, 0.2], [0.8, 0.8], [0.8, 0.2], [0.2, 0.8], [0.2, 0.2]])])
    with pytest.raises(ValueError, match="feature 0: a ring is not closed"):
        build([_poly(SQUARE[:-1] + [[0.2, 0.25]])])
    with pytest.raises(ValueError, match="--gravity needs densities"):
        build([_poly(SQUARE)], gravity=(0.0, -10.0))
    with pytest.raises(ValueError, match="give the file's properties a 'background_density'"):
        build([_poly(SQUARE, density=2.0)], gravity=(0.0, -10.0))
    with pytest.raises(ValueError, match="'background_density' must be a finite number"):
        build([_poly(SQUARE, density=2.0)], {"background_density": "heavy"}, gravity=(0.0, -10.0))
    ok = build([_poly(SQUARE, density=2.0)], {"background_density": 1.0}, gravity=(0.0, -10.0))
    assert np.allclose(ok.material_density, [1.0, 2.0])


def test_a_feature_thinner_than_the_particles_resolve_is_an_error_naming_it(tmp_path):
    sliver = [[0.25, 0.5], [0.75, 0.5], [0.75, 0.5001], [0.25, 0.5001], [0.25, 0.5]]
    path = _geojson(tmp_path, [_poly(SQUARE), _poly(sliver, name="sliver")])
    for viscosity, what in (("Direct", "particle"), ("exact", "quadrature point")):
        with pytest.raises(ValueError, match=f"feature 1 \\('sliver'\\) holds no {what}"):
            run_model("geometry", n=16, viscosity=viscosity, model_options={"geometry": path})
