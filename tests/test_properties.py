"""Property-based tests of what users write by hand: geometry and fault files, and command lines.

Whatever they hold, picfem gives a result or one clear error line (exit 2, or 3 for a failed solve),
never a traceback and never a hang.
"""

import json
import math

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from picfem.cli import main

SETTINGS = settings(max_examples=30, deadline=20_000, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                                             HealthCheck.too_slow])

def rarely(bad, good):
    """``good`` seven times in eight, ``bad`` otherwise: enough valid input that most examples run."""
    return st.integers(0, 7).flatmap(lambda k: bad if k == 5 else good)  # not 0 or 7, which Hypothesis favours


# coordinates: mostly inside the unit box, some on its edges, some outside, some absurd
coord = rarely(st.sampled_from([math.nan, math.inf, -math.inf, 1e300, -1e300, 1e-300]),
               st.one_of(st.floats(0.0, 1.0, allow_nan=False), st.sampled_from([0.0, 1.0, 0.5, -0.25, 1.25])))
point = st.tuples(coord, coord).map(list)


@st.composite
def rings(draw):
    pts = draw(st.lists(point, min_size=2, max_size=7))
    if draw(st.integers(0, 5)):  # mostly closed, as GeoJSON wants
        pts = pts + [pts[0]]
    return pts


def _square(x0, y0, s):
    return [[x0, y0], [x0 + s, y0], [x0 + s, y0 + s], [x0, y0 + s], [x0, y0]]


@st.composite
def polygons(draw):
    if draw(st.integers(0, 3)):  # a valid square, perhaps with a hole, perhaps crossing the box's edge
        x0, y0 = draw(st.floats(-0.3, 0.9)), draw(st.floats(-0.3, 0.9))
        s = draw(st.floats(0.05, 0.6))
        poly = [_square(x0, y0, s)]
        if draw(st.booleans()):
            poly.append(_square(x0 + s / 4, y0 + s / 4, s / 2))
        return poly
    return [draw(rings()) for _ in range(draw(st.integers(1, 2)))]


viscosity = rarely(st.sampled_from([0.0, -1.0, math.nan, math.inf, "soft", None, 1e308]), st.floats(1e-3, 1e3))
density = rarely(st.sampled_from([math.nan, "heavy"]), st.one_of(st.none(), st.floats(-10, 10)))


@st.composite
def geometry_files(draw):
    features = []
    for i in range(draw(rarely(st.just(0), st.integers(1, 3)))):
        props = {"name": f"f{i}"}
        v = draw(viscosity)
        if v is not None:
            props["viscosity"] = v
        rho = draw(density)
        if rho is not None:
            props["density"] = rho
        kind = draw(rarely(st.sampled_from(["LineString", "Point"]), st.sampled_from(["Polygon", "MultiPolygon"])))
        poly = draw(polygons())
        coords = [poly] if kind == "MultiPolygon" else poly if kind == "Polygon" else poly[0]
        features.append({"type": "Feature", "properties": props, "geometry": {"type": kind, "coordinates": coords}})
    props = {}
    if draw(rarely(st.just(False), st.just(True))):
        props["box"] = draw(rarely(st.sampled_from([[1, 0, 0, 1], [0, 1], "box", [0, 1, 0, math.nan]]),
                                   st.just([0, 1, 0, 1])))
    if draw(st.booleans()):
        props["background"] = draw(viscosity)
    if draw(st.booleans()):
        props["background_density"] = draw(density)
    return {"type": draw(rarely(st.just("Feature"), st.just("FeatureCollection"))),
            "properties": props, "features": features}


def _ran_or_said_why(code, capsys):
    from hypothesis import event

    event(f"exit {code}")
    err = capsys.readouterr().err
    assert code in (0, 2, 3), (code, err)
    assert "Traceback" not in err
    if code:
        assert err.strip().startswith(("picfem: error:", "picfem: run failed:", "usage:")), err
    return err


@SETTINGS
@given(doc=geometry_files(), gravity=rarely(st.just(True), st.just(False)), scheme=st.sampled_from(["exact", "Direct", "Element"]))
def test_any_geometry_file_runs_or_is_a_clear_error(tmp_path_factory, capsys, doc, gravity, scheme):
    path = tmp_path_factory.mktemp("g") / "g.geojson"
    path.write_text(json.dumps(doc, allow_nan=True))
    argv = ["run", "geometry", "--geometry", str(path), "--n", "6", "--viscosity", scheme, "--bc-top", "vx=1"]
    if gravity:
        argv += ["--gravity", "0,-1"]
    _ran_or_said_why(main(argv), capsys)


@st.composite
def fault_files(draw):
    features = []
    for i in range(draw(rarely(st.just(0), st.integers(1, 3)))):
        pts = draw(st.lists(st.tuples(rarely(coord, st.floats(-119, -117)), rarely(coord, st.floats(34, 35)))
                            .map(list), min_size=1,
                            max_size=5))
        props = {"name": f"fault {i}"}
        if draw(st.booleans()):
            props["width_km"] = draw(st.one_of(st.floats(-5, 50), st.sampled_from([0, math.nan, "wide"])))
        if draw(st.booleans()):
            props["align"] = True
        kind = draw(rarely(st.just("Polygon"), st.just("LineString")))
        features.append({"type": "Feature", "properties": props, "geometry": {"type": kind, "coordinates": pts}})
    doc = {"type": "FeatureCollection", "features": features}
    if draw(st.booleans()):
        doc["units"] = draw(rarely(st.just("miles"), st.just("degrees")))
    return doc


@SETTINGS
@given(doc=fault_files())
def test_any_fault_file_runs_or_is_a_clear_error(tmp_path_factory, capsys, doc):
    path = tmp_path_factory.mktemp("f") / "f.geojson"
    path.write_text(json.dumps(doc, allow_nan=True))
    _ran_or_said_why(main(["run", "fault-network", "--faults", str(path), "--n", "24x12"]), capsys)


number = rarely(st.sampled_from(["0", "1", "nan", "inf", "-inf", "1e400", "x", "", "0.5", "8x4", "0x3", "3x", "-2x5",
                                 "-3"]), st.integers(2, 24).map(str))
real = rarely(st.sampled_from(["nan", "inf", "-1e300", "0", "1", "abc", "-2", "2"]), st.floats(0.05, 0.95).map(repr))


@st.composite
def run_args(draw):
    model = draw(rarely(st.just("nonsense"), st.sampled_from(["solcx", "simple-shear", "simple-shear-distorted",
                                                              "inclusion", "inclusion-weak", "solkz"])))
    argv = ["run", model, "--n", draw(number.filter(lambda s: not s.lstrip("-").isdigit() or int(s) <= 24))]
    for flag, values in (("--element", rarely(st.sampled_from(["Q3", ""]), st.sampled_from(["Q1", "Q2", "Q2-Q1"]))),
                         ("--viscosity", rarely(st.sampled_from(["Gauss-Hm0", "Gauss-Hm-1", "Gauss-Gmx", "direct"]),
                                                st.sampled_from(["exact", "Direct", "Node", "Element", "Gauss-Hm2",
                                                                 "Gauss-Am0.5", "Fitted"]))),
                         ("--recovery", rarely(st.just("best"), st.sampled_from(["nodal", "l2", "spr", "sides", "none"]))),
                         ("--averaging", rarely(st.just("median"), st.sampled_from(["none", "harmonic", "project-q1"]))),
                         ("--ppc", number), ("--seed", number),
                         ("--layout", rarely(st.just("hexagonal"), st.sampled_from(["spacefiller", "random", "regular"]))),
                         ("--alpha", real), ("--gamma", real), ("--delta", real), ("--contrast", real),
                         ("--interface", real), ("--quadrature", number),
                         ("--pressure-normalisation", rarely(st.just("mean"), st.sampled_from(["volume", "surface"])))):
        if draw(st.integers(0, 6)) == 0:
            argv += [flag, draw(values)]
    if draw(st.integers(0, 5)) == 0:
        argv += ["--scheme-option", draw(st.sampled_from(["sigma=1", "sigma=-1", "integral=particles", "x", "=3"]))]
    return argv


def _bounded(argv):
    """Keep the mesh and the swarm small enough for a test (large ones are refused by the memory guard)."""
    def value(flag):
        return argv[argv.index(flag) + 1] if flag in argv else None

    ppc, q = value("--ppc"), value("--quadrature")
    return not ((ppc or "").isdigit() and int(ppc) > 200) and not ((q or "").isdigit() and int(q) > 12)


@SETTINGS
@given(argv=run_args().filter(_bounded))
def test_any_run_command_line_runs_or_is_a_clear_error(capsys, argv):
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse: a usage error, exit 2
        code = exc.code
    _ran_or_said_why(code, capsys)


@SETTINGS
@given(steps=number, dt=rarely(real, st.just("")), courant=real,
       integrator=rarely(st.just("euler"), st.sampled_from(["rk2", "rk4"])),
       scheme=rarely(st.just("exact"), st.sampled_from(["Direct", "Gauss-Am2"])), min_ppc=rarely(number, st.just("")))
def test_any_evolve_command_line_runs_or_is_a_clear_error(tmp_path_factory, capsys, steps, dt, courant, integrator,
                                                          scheme, min_ppc):
    if steps.isdigit() and int(steps) > 3:
        steps = "3"
    argv = ["evolve", "rayleigh-taylor", "--n", "6", "--steps", steps, "--courant", courant, "--integrator",
            integrator, "--viscosity", scheme, "--out", str(tmp_path_factory.mktemp("e"))]
    argv += ["--dt", dt] if dt else []
    argv += ["--min-ppc", min_ppc] if min_ppc else []
    try:
        code = main(argv)
    except SystemExit as exc:
        code = exc.code
    _ran_or_said_why(code, capsys)


@settings(max_examples=12, deadline=60_000, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(workers=number, n_list=rarely(st.sampled_from(["4", "", "a,b", "0,4", "-4,6", "4,4"]), st.just("4,6")),
       params=rarely(st.sampled_from(["nan", "2", ""]), st.sampled_from(["0.5", "0.1,0.9"])),
       methods=rarely(st.sampled_from(["Nothing", "exact"]), st.sampled_from(["Direct", "Direct,Element"])))
def test_any_study_command_line_runs_or_is_a_clear_error(tmp_path_factory, capsys, workers, n_list, params, methods):
    if workers.isdigit() and int(workers) > 2:
        workers = "2"
    argv = ["study", "table-a1", "--models", "solcx", "--elements", "Q1", "--methods", methods, "--n-list", n_list,
            "--params", params, "--workers", workers, "--no-figures", "--out", str(tmp_path_factory.mktemp("s"))]
    try:
        code = main(argv)
    except SystemExit as exc:
        code = exc.code
    _ran_or_said_why(code, capsys)
