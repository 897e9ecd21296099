"""The picfem command, end to end."""

import csv
import json
import subprocess
import sys

import numpy as np
import pytest

from picfem.cli import main

PICFEM = [sys.executable, "-m", "picfem.cli"]


def run(*args, check=True):
    res = subprocess.run(PICFEM + list(args), capture_output=True, text=True)
    if check:
        assert res.returncode == 0, res.stderr
    return res


def test_run_json_has_the_documented_keys():
    s = json.loads(run("run", "solcx", "--element", "Q2", "--n", "7", "--gamma", "0.35", "--json").stdout)
    for key in ("model", "element", "n", "interface", "viscosity", "recovery", "n_dofs", "div_residual", "errors",
                "timings", "gamma"):
        assert key in s
    assert s["div_residual"] < 1e-9
    assert set(s["errors"]) >= {"rms", "max", "max_normalised"}
    assert set(s["errors"]["rms"]) == {"vx", "vy", "p", "sxx", "syy", "sxy"}
    assert set(s["timings"]) >= {"setup", "assemble", "solve", "recover", "errors", "total", "project"}
    assert s["interface"] == pytest.approx(0.5 + (0.35 - 0.5) / 7)


def test_run_with_particles_reports_them():
    s = json.loads(run("run", "simple-shear-distorted", "--n", "9", "--beta", "0.8", "--viscosity", "Node",
                       "--ppc", "16", "--seed", "3", "--json").stdout)
    assert s["n_particles"] == 16 * 81 and s["ppc"] == 16 and s["seed"] == 3 and s["layout"] == "spacefiller"
    assert s["n_mixed_cells"] >= 9


def test_scheme_options_change_the_result():
    base = json.loads(run("run", "simple-shear", "--n", "9", "--alpha", "0.3", "--viscosity", "Element",
                          "--json").stdout)["errors"]["rms"]["vx"]
    counted = json.loads(run("run", "simple-shear", "--n", "9", "--alpha", "0.3", "--viscosity", "Element",
                             "--scheme-option", "weighting=particles", "--json").stdout)["errors"]["rms"]["vx"]
    assert base != pytest.approx(counted, rel=1e-3)


def test_run_q2q1_with_averaging_json():
    s = json.loads(run("run", "inclusion", "--element", "Q2-Q1", "--n", "4", "--quadrature", "3", "--averaging",
                       "project-q1", "--json").stdout)
    assert s["element"] == "Q2-Q1" and s["averaging"] == "project-q1" and s["pressure_normalisation"] == "volume"
    assert s["n_dofs"] == 187  # ASPECT's 162 + 25
    assert s["errors"]["aspect"]["u_L1"] == pytest.approx(1.013775, rel=1e-5)


def test_run_text_summary():
    out = run("run", "simple-shear", "--n", "7", "--viscosity", "Gauss-Hm2", "--recovery", "spr").stdout
    assert "sxy" in out and "mixed cells=7" in out


@pytest.mark.parametrize("args, words", [
    (["run", "solkx"], "unknown model"),
    (["run", "solcx", "--element", "Q3"], "Q2-Q1"),
    (["run", "solcx", "--averaging", "median"], "pick-largest"),
    (["run", "solcx", "--viscosity", "Fitted", "--scheme-option", "sigma=0"], "positive number"),
    (["run", "solcx", "--viscosity", "Fitted", "--scheme-option", "fit=1"], "its options: ['sigma']"),
    (["run", "solcx", "--pressure-normalisation", "top"], "surface"),
    (["run", "solcx", "--element", "Q2-Q1", "--solver", "cholmod"], "positive definite"),
    (["study", "table-a1", "--elements", "Q1,Q3", "--quick"], "Q2-Q1"),
    (["run", "solcx", "--n", "0"], ">= 1"),
    (["run", "solcx", "--interface", "1.5"], "outside the domain"),
    (["run", "simple-shear", "--viscosity", "Nearest"], "Gauss-Hm<d>"),
    (["run", "simple-shear", "--viscosity", "Gauss-Hm0"], "positive"),
    (["run", "simple-shear", "--viscosity", "Direct", "--ppc", "0"], "ppc"),
    (["run", "simple-shear", "--recovery", "smooth"], "unknown recovery"),
    (["run", "simple-shear", "--viscosity", "Direct", "--scheme-option", "radius=2"], "has no option 'radius'"),
    (["run", "simple-shear", "--viscosity", "Node", "--scheme-option", "integral"], "KEY=VALUE"),
    (["run", "simple-shear", "--gamma", "0.3"], "--alpha"),
    (["study", "table-a1", "--methods", "Foo", "--out", "/tmp/picfem-never"], "unknown viscosity scheme"),
])
def test_bad_input_is_a_clear_error_without_traceback(args, words):
    res = run(*args, check=False)
    assert res.returncode == 2
    assert words in res.stderr
    assert "Traceback" not in res.stderr


def test_study_quick_end_to_end(tmp_path):
    out = tmp_path / "results"
    res = run("study", "table-a1", "--quick", "--out", str(out), "--workers", "2")
    assert "--quick" in res.stdout
    with open(out / "table_a1.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 33 * 8
    assert rows[0].keys() == {"model", "method", "element", "norm", "field", "rate", "paper_rate", "difference"}
    rates = [float(r["rate"]) for r in rows]
    # velocity converges at about first order for every method (the paper's central finding)
    vx_rms = [float(r["rate"]) for r in rows if r["field"] == "vx" and r["norm"] == "rms"]
    assert min(vx_rms) > 0.6 and max(vx_rms) < 2.5
    assert all(abs(x) < 5 for x in rates)
    assert "| simple-shear | Direct |" in (out / "table_a1.md").read_text()
    with open(out / "runs.csv") as fh:
        assert len(list(csv.DictReader(fh))) == 528
    figs = sorted(p.name for p in (out / "figures").iterdir())
    assert "convergence_solcx_Q2_rms.png" in figs and "convergence_solcx_Q2_rms.svg" in figs
    # a second call finds every run in the store
    again = run("study", "table-a1", "--quick", "--out", str(out), "--no-figures")
    assert "528 already in the store, 0 run now" in again.stdout


def test_plot_error_map_and_convergence(tmp_path):
    stem = tmp_path / "map"
    run("plot", "error-map", "simple-shear", "--n", "9", "--viscosity", "Node", "--field", "sxy,p,v",
        "--strain-rates", "--output", str(stem))
    assert (tmp_path / "map.png").stat().st_size > 10_000 and (tmp_path / "map.svg").exists()
    out = tmp_path / "conv"
    run("study", "convergence", "solcx", "--viscosity", "Direct,Gauss-Hm2", "--n-list", "7,9", "--params", "0.3",
        "--out", str(out), "--no-figures")
    run("plot", "convergence", str(out), "--model", "solcx", "--output", str(tmp_path / "c"))
    assert (tmp_path / "c.png").exists()
    res = run("plot", "convergence", str(tmp_path / "nowhere"), "--model", "solcx", check=False)
    assert res.returncode == 2 and "no result store" in res.stderr


def test_the_command_sets_numpy_blas_to_one_thread_unless_told():
    import json
    import os
    import subprocess
    import sys

    code = ("import sys; from picfem.cli import main; main(['schemes']); import numpy; "
            "from threadpoolctl import threadpool_info; "
            "import json; print(json.dumps([d['num_threads'] for d in threadpool_info() "
            "if d['internal_api'] == 'openblas']))")
    env = {k: v for k, v in os.environ.items() if k not in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS")}

    def openblas_threads(**extra):
        out = subprocess.run([sys.executable, "-c", code], env={**env, **extra}, capture_output=True, text=True,
                             check=True).stdout.strip().splitlines()[-1]
        return json.loads(out)  # one count per OpenBLAS loaded

    threads = openblas_threads()
    if not threads:
        pytest.skip("this NumPy has no OpenBLAS")
    assert set(threads) == {1}
    if os.cpu_count() > 1:
        assert set(openblas_threads(OPENBLAS_NUM_THREADS="2")) == {2}  # the user's say goes


def test_help_names_fitted_and_its_option(capsys):
    import pytest as _pytest

    with _pytest.raises(SystemExit):
        main(["run", "--help"])
    out = capsys.readouterr().out
    assert "Fitted" in out and "sigma=S" in out and "laminate" in out


def test_figure_stems_with_a_suffix_do_not_double_it(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from picfem.plot import save_figure

    files = save_figure(plt.figure(), tmp_path / "x.png")
    assert sorted(f.name for f in files) == ["x.png", "x.svg"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.png", "x.svg"]


def test_error_map_of_a_zero_exact_pressure_is_finite():
    from picfem.models import run_model
    from picfem.plot.error_map import error_fields

    r = run_model("simple-shear", n=9, param=0.35, viscosity="Direct")
    values, where = error_fields(r, "p")
    assert where == "cells" and np.all(np.isfinite(values)) and values.max() < 10


def test_the_text_summary_gives_the_fields_sizes_with_or_without_an_exact_solution(tmp_path, capsys):
    path = tmp_path / "g.geojson"
    ring = [[0.25, 0.25], [0.75, 0.25], [0.75, 0.75], [0.25, 0.75], [0.25, 0.25]]
    path.write_text(json.dumps({"type": "FeatureCollection", "properties": {"box": [0, 1, 0, 1]},
                                "features": [{"type": "Feature", "properties": {"viscosity": 10.0},
                                              "geometry": {"type": "Polygon", "coordinates": [ring]}}]}))
    assert main(["run", "geometry", "--geometry", str(path), "--n", "8", "--bc-top", "vx=1"]) == 0
    out = capsys.readouterr().out
    line = next(ln for ln in out.splitlines() if ln.startswith("fields (model units): |v| <= "))
    assert 1.0 <= float(line.split("<= ")[1].split(",")[0]) < 1.05  # about the lid's speed
    from picfem.models import run_model

    g = run_model("simple-shear", n=9, param=0.35).summary["ranges"]
    # exact: |v| <= 1, sigma_II = tau_xy = 2.0 (nodal averaging overshoots at the cut row: 2.58)
    assert g["speed_max"] == pytest.approx(1.0) and 2.0 < g["stress_II_max"] < 3.0
    assert abs(g["pressure_min"]) < 1e-9 and abs(g["pressure_max"]) < 1e-9


def test_a_cut_run_on_exact_shapes_says_so_and_reproduces_the_laminate(capsys):
    args = ["run", "laminate", "--n", "40x10", "--angle", "30", "--offsets", "0.05", "--viscosities", "1,1000",
            "--viscosity", "Cut"]
    assert main(args + ["--scheme-option", "exact_shapes=1"]) == 0
    out = capsys.readouterr().out
    assert "cut along the model's exact shapes" in out and "8 x 8 sub-squares per cell" in out
    sxy = next(ln for ln in out.splitlines() if ln.startswith("sxy "))
    assert float(sxy.split()[-1]) < 1e-8  # max/|exact|
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "exact shapes" not in out and "4 x 4 sub-squares per cell" in out and "reconstructed interface" in out
