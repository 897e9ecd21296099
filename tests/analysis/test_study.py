"""Studies: rates, resumable and concurrent result stores, Dask, bad input."""

import json
import signal
import sqlite3
import subprocess
import sys
import time

import numpy as np
import pytest

from picfem import __version__
from picfem.measures.rates import convergence_rate
from picfem.analysis.store import Case, ResultStore, StoreError
from picfem.analysis.study import (
    paper_table_a1, rates_table, run_cases, table_a1_cases, table_a1_rows, write_table_a1,
)

SMALL = [Case("simple-shear", "Q1", n, a, "Direct") for n in (5, 7, 9) for a in (0.25, 0.75)]


def test_rate_fit_recovers_a_known_slope():
    h = np.array([0.2, 0.1, 0.05, 0.025])
    rng = np.random.default_rng(0)
    e = 3.0 * h**1.7 * np.exp(rng.normal(0, 0.01, 4))
    assert convergence_rate(h, e) == pytest.approx(1.7, abs=0.03)
    assert convergence_rate(h, 2 * h ** -0.5) == pytest.approx(-0.5)
    with pytest.raises(ValueError):
        convergence_rate([0.1], [1.0])
    with pytest.raises(ValueError):
        convergence_rate([0.1, 0.05], [1.0, 0.0])


def test_rates_table_from_synthetic_summaries():
    summaries = []
    for n in (10, 20, 40):
        for k, scale in enumerate((1.0, 3.0)):
            err = scale * (2.0 / n) ** 1.5
            summaries.append({"model": "simple-shear", "element": "Q1", "viscosity": "Direct", "recovery": "nodal",
                              "ppc": 32, "n": n, "errors": {"rms": {"vx": err, "sxy": err}, "max": {"vx": err,
                                                                                                  "sxy": err}}})
    rows = rates_table(summaries)
    assert len(rows) == 4
    for r in rows:
        assert r["rate"] == pytest.approx(1.5)
        assert r["stats"]["10"]["min"] < r["stats"]["10"]["mean"] < r["stats"]["10"]["max"]


def test_resume_skips_finished_runs(tmp_path):
    with ResultStore(tmp_path / "s.sqlite") as store:
        first = run_cases(SMALL, store, workers=1, limit=2)
        assert first == {"total": 6, "skipped": 0, "ran": 2, "failed": 0}
        assert store.count() == 2
        second = run_cases(SMALL, store, workers=2)
        assert second == {"total": 6, "skipped": 2, "ran": 4, "failed": 0}
        third = run_cases(SMALL, store, workers=1)
        assert third["ran"] == 0 and third["skipped"] == 6
        s = store.summaries_for(SMALL, __version__)
        assert sorted((x["n"], x["alpha"]) for x in s) == sorted((c.n, c.param) for c in SMALL)


def _count(path):
    try:
        db = sqlite3.connect(path, timeout=30)
        n = db.execute("SELECT COUNT(*) FROM runs").fetchone()[0]
        db.close()
        return n
    except sqlite3.Error:
        return 0


STUDY = [sys.executable, "-m", "picfem.cli", "study", "convergence", "simple-shear", "--viscosity", "Direct,Element",
         "--n-list", "15,21,27,33", "--params", "0.2,0.4,0.6", "--workers", "1", "--no-figures"]


def test_killed_study_resumes_where_it_stopped(tmp_path):
    out = tmp_path / "out"
    store = out / "picfem.sqlite"
    proc = subprocess.Popen(STUDY + ["--out", str(out)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    while _count(store) < 3 and time.time() < deadline and proc.poll() is None:
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    done = _count(store)
    assert 3 <= done < 24
    res = subprocess.run(STUDY + ["--out", str(out)], capture_output=True, text=True, check=True)
    assert f"24 runs, {done} already in the store, {24 - done} run now" in res.stdout
    assert _count(store) == 24


def test_two_processes_write_one_store(tmp_path):
    out = tmp_path / "shared"
    a = STUDY[:6] + ["--viscosity", "Direct"] + STUDY[8:] + ["--out", str(out)]
    b = STUDY[:6] + ["--viscosity", "Element,Direct"] + STUDY[8:] + ["--out", str(out)]
    pa = subprocess.Popen(a, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    pb = subprocess.Popen(b, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    assert pa.wait() == 0 and pb.wait() == 0, (pa.stderr.read(), pb.stderr.read())
    db = sqlite3.connect(out / "picfem.sqlite")
    assert db.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    assert db.execute("SELECT COUNT(*) FROM runs").fetchone()[0] == 24
    for (summary,) in db.execute("SELECT summary FROM runs"):
        assert json.loads(summary)["errors"]["rms"]["vx"] > 0


def test_dask_local_cluster(tmp_path):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  dashboard_address=None) as cluster:
        with ResultStore(tmp_path / "d.sqlite") as store:
            counts = run_cases(SMALL[:3], store, dask_scheduler=cluster.scheduler_address)
            assert counts["ran"] == 3 and store.count() == 3


def test_foreign_and_unreadable_stores_are_refused_untouched(tmp_path):
    text = tmp_path / "notes.sqlite"
    text.write_text("not a database")
    with pytest.raises(StoreError, match="not a picfem result store"):
        ResultStore(text)
    assert text.read_text() == "not a database"
    other = tmp_path / "other.sqlite"
    db = sqlite3.connect(other)
    db.execute("CREATE TABLE customers (id INTEGER)")
    db.commit()
    db.close()
    before = other.read_bytes()
    with pytest.raises(StoreError, match="another application"):
        ResultStore(other)
    assert other.read_bytes() == before


def test_bad_study_names():
    with pytest.raises(ValueError, match="unknown model"):
        table_a1_cases(models=["solkx"])
    with pytest.raises(ValueError, match="Gauss-Hm<d>"):
        table_a1_cases(methods=["Nearest"])
    with pytest.raises(ValueError, match="element"):
        table_a1_cases(elements=["Q3"])
    with pytest.raises(ValueError, match="empty"):
        table_a1_cases(n_values=[])


def test_table_a1_definition_and_paper_numbers(tmp_path):
    full = table_a1_cases()
    assert len(full) == (7 * 4 * 11 * 2) * 2 + 4 * 4 * 11 * 2
    quick = table_a1_cases(quick=True)
    assert {c.model for c in quick} == {c.model for c in full}
    assert {c.viscosity for c in quick} == {c.viscosity for c in full}
    assert max(c.n for c in quick if c.element == "Q1") == 75
    paper = paper_table_a1()
    assert paper[("solcx", "Node", "Q2", "max", "sxy")] == -1.12
    assert paper[("simple-shear", "Direct", "Q1", "rms", "sxy")] == 0.64
    rows = table_a1_rows([])
    assert len(rows) == 33 * 8 and all(r["rate"] is None for r in rows)
    write_table_a1(rows, tmp_path)
    md = (tmp_path / "table_a1.md").read_text()
    assert md.count("\n| ") == 34  # header and 33 rows


def _close(a, b):
    # nested dicts of errors, equal to rounding
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_close(a[k], b[k]) for k in a)
    if a is None or b is None:
        return a is b
    return abs(a - b) <= 1e-9 * max(abs(a), abs(b), 1e-300) + 1e-15


@pytest.mark.parametrize("model,element,param", [("solcx", "Q1", 0.35), ("simple-shear-distorted", "Q2", 0.8)])
def test_a_group_on_one_context_gives_the_single_runs_answers(model, element, param):
    from picfem.analysis.study import group_cases, run_group
    from picfem.models import run_model

    cases = [Case(model, element, 7, param, v, r) for v in ("Direct", "Element", "Gauss-Hm2", "exact")
             for r in ("nodal", "spr")]
    # a second ensemble member on the same mesh (shares the discretisation where the mesh is the same)
    other = Case(model, element, 7, 0.1 if model == "solcx" else 0.3, "Node", "nodal")
    groups = group_cases(cases + [other])
    assert sorted(len(g) for g in groups) == [1, len(cases)]
    for group in groups:
        for case, summary in run_group(group):
            single = run_model(case.model, element=case.element, n=case.n, param=case.param,
                               viscosity=case.viscosity, recovery=case.recovery).summary
            assert summary["viscosity"] == case.viscosity and summary["recovery"] == case.recovery
            assert _close(summary["errors"], single["errors"])
            assert summary["n_mixed_cells"] == single["n_mixed_cells"]
            # the scheme's second recovery reuses its solve
            shared = summary.get("solve_shared", False)
            assert shared == (case.recovery == "spr" and len(group) > 1)
            assert (summary["timings"]["solve"] == 0.0) == shared and summary["timings"]["recover"] > 0


def test_workers_run_one_blas_thread():
    code = ("from picfem.analysis.study import _one_thread_per_worker; import numpy, threadpoolctl;"
            "_one_thread_per_worker();"
            "print(max(i['num_threads'] for i in threadpoolctl.threadpool_info()))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "1"


def test_fitted_runs_with_per_side_recovery_too_and_gets_its_own_row(tmp_path):
    from picfem.analysis.study import beyond_cases

    cases = beyond_cases(quick=True, methods=["Element", "Fitted"], elements=["Q1"])
    by = {(c.viscosity, c.recovery) for c in cases}
    assert by == {("Element", "nodal"), ("Fitted", "nodal"), ("Fitted", "sides")}
    inclusion = [c for c in cases if c.model == "inclusion" and c.n in (33, 75) and c.viscosity == "Fitted"]
    with ResultStore(tmp_path / "s.sqlite") as store:
        run_cases(inclusion, store, workers=1)
        summaries = store.summaries_for(inclusion, __version__)
    assert len(summaries) == len(inclusion)
    fitted = [s for s in summaries if s["viscosity"] == "Fitted"]
    assert all(s["error_measure"] == "standard" and s["errors"]["per_side"] and s["errors"]["band_1h"] for s in fitted)
    rows = {(r["recovery"], r["norm"], r["field"]): r["rate"]
            for r in rates_table(summaries, norms=("max", "per_side.max", "band_1h.max"))
            if r["model"] == "inclusion" and r["element"] == "Q1"}
    # per side, the per-side recovery's maximum converges on the strong inclusion, nodal averaging's does not;
    # against every point's true material (the standard measure) neither does: its worst error sits in the
    # slivers between the fitted and the true interface
    assert rows[("sides", "per_side.max", "sxy")] > 0.7
    assert rows[("nodal", "per_side.max", "sxy")] < 0.4
    assert rows[("sides", "max", "sxy")] < 0.3


def test_a_single_run_builds_its_error_rule_aside_and_leaves_no_thread():
    import threading

    from picfem.models import run_model
    from picfem.models.run import prepare_run, run_prepared

    before = threading.active_count()
    names = []
    real = threading.Thread.start

    def spy(self):
        names.append(self.name)
        return real(self)

    threading.Thread.start = spy
    try:
        single = run_model("solcx", n=9, viscosity="exact").summary
    finally:
        threading.Thread.start = real
    assert any(n.startswith("picfem-errors") for n in names)
    assert threading.active_count() == before
    inline = run_prepared(prepare_run("solcx", n=9, particles=False), viscosity="exact").summary
    assert _close(single["errors"], inline["errors"])


def test_recoveries_of_one_scheme_share_its_solve_and_its_error_rule(monkeypatch):
    from picfem.measures import errors as E
    from picfem.models import run as R

    built = []
    real = E.ErrorEvaluator.__init__

    def counting(self, *args, **kwargs):
        built.append(kwargs.get("cell_region") is not None)
        real(self, *args, **kwargs)

    monkeypatch.setattr(E.ErrorEvaluator, "__init__", counting)
    ctx = R.prepare_run("inclusion", n=33)
    nodal, sides = R.run_recoveries(ctx, viscosity="Fitted", recoveries=["nodal", "sides"])
    assert built == [False, True]  # the moved mesh's standard and per-side rules, once for both recoveries
    assert nodal.solution is sides.solution and sides.summary["solve_shared"]
    assert nodal.summary["error_measure"] == sides.summary["error_measure"] == "standard"
    assert nodal.summary["errors"]["per_side"] and sides.summary["errors"]["per_side"]


def _leaky_box(element="Q1", n=8, interface=None, inflow=0.0):
    """Two-layer Couette flow, periodic in x; the lid lets ``inflow`` in: a failed run where it is not zero."""
    from picfem.analytic import Laminate
    from picfem.models import define_model

    exact = Laminate(0.0, [0.5], [1.0, 10.0], tau=1.0 / 0.55)
    return define_model("leaky-box", n=n, element=element, periodic_x=True,
                        boundary={"top": {"vx": 1.0, "vy": -inflow}, "bottom": "no-slip"},
                        materials=exact.region, material_viscosity=exact.eta, exact=exact,
                        parameters={"alpha": inflow})


def test_a_failed_run_in_a_study_is_stored_counted_listed_and_left_out_of_the_tables(tmp_path, capsys):
    from picfem.analysis.study import failed, succeeded, write_runs_csv
    from picfem.models import register

    def build(element="Q1", n=8, interface=None, alpha=0.0):
        return _leaky_box(element, n, interface, inflow=alpha)

    register("leaky-box", build, param="alpha", param_default=0.0)
    cases = [Case("leaky-box", "Q1", n, a, "Element") for n in (4, 8, 16) for a in (0.0, 0.5)]
    with ResultStore(tmp_path / "s.sqlite") as store:
        counts = run_cases(cases, store, workers=1)
        summaries = store.summaries()
    assert counts == {"total": 6, "skipped": 0, "ran": 6, "failed": 3}
    bad = failed(summaries)
    assert len(bad) == 3 and all(s["alpha"] == 0.5 and "net inflow" in s["failure"] for s in bad)
    assert len(succeeded(summaries)) == 3
    # the rate is made of the runs that converged only: three N, one member each
    row = next(r for r in rates_table(summaries) if r["norm"] == "rms" and r["field"] == "vx")
    assert [st["count"] for st in row["stats"].values()] == [1, 1, 1]
    ok = {s["n"]: s["errors"]["rms"]["vx"] for s in succeeded(summaries)}
    assert [st["mean"] for st in row["stats"].values()] == [ok[4], ok[8], ok[16]]
    write_runs_csv(summaries, tmp_path / "runs.csv")
    import csv

    rows = list(csv.DictReader(open(tmp_path / "runs.csv")))
    assert sorted(r["converged"] for r in rows) == ["False"] * 3 + ["True"] * 3
    # resumed, the failures are not run again (they are results of their own: a failure)
    with ResultStore(tmp_path / "s.sqlite") as store:
        assert run_cases(cases, store, workers=1)["skipped"] == 6


def test_the_recorded_table_a1_has_228_of_264_rates_within_0_2_of_the_papers():
    """The README's count, read off the recorded study (docs/table_a1) and the paper's table (picfem.data)."""
    import csv
    from pathlib import Path

    from picfem.analysis.study import TABLE_COLUMNS, TABLE_METHODS, TABLE_MODELS

    recorded = Path(__file__).resolve().parents[2] / "docs" / "table_a1" / "table_a1.csv"
    paper = paper_table_a1()
    ours = {(r["model"], r["method"], r["element"], r["norm"], r["field"]): float(r["rate"])
            for r in csv.DictReader(open(recorded)) if r["paper_rate"]}
    keys = [(m, v, e, n, f) for m in TABLE_MODELS for v in TABLE_METHODS for e, n, f in TABLE_COLUMNS]
    assert len(keys) == 264 and set(keys) <= set(ours) and set(keys) <= set(paper)
    close = sum(abs(ours[k] - paper[k]) <= 0.2 + 1e-9 for k in keys)
    assert close == 228


def test_a_fallback_says_what_ran_and_a_study_leaves_it_out_unless_allowed(tmp_path, capsys):
    from picfem.analysis.study import fallen_back, succeeded
    from picfem.cli import main
    from picfem.models import run_model

    s = run_model("solkz", n=9, viscosity="Fitted").summary  # a viscosity field: no interface to fit
    assert s["viscosity"] == "Fitted" and s["viscosity_used"] == "Direct"
    assert "one material" in s["fit"]["fallback"]
    fitted = run_model("inclusion", n=15, viscosity="Fitted").summary
    assert fitted["viscosity_used"] == "Fitted" and "fallback" not in fitted["fit"]
    assert fallen_back([s, fitted]) == [s] and succeeded([s, fitted], allow_fallback=False) == [fitted]
    argv = ["study", "beyond", "--elements", "Q1", "--methods", "Direct,Fitted", "--n-list", "5,9", "--workers", "1",
            "--no-figures", "--out", str(tmp_path)]
    assert main(argv) == 3
    err = capsys.readouterr().err
    assert "ran another scheme than the one asked for, left out of every table" in err and " ran Direct: " in err
    import csv

    rates = list(csv.DictReader(open(tmp_path / "rates.csv")))
    assert not any(r["model"] == "solkz" and r["method"] == "Fitted" for r in rates)
    runs = list(csv.DictReader(open(tmp_path / "runs.csv")))
    solkz_fitted = [r for r in runs if r["model"] == "solkz" and r["viscosity"] == "Fitted"]
    assert solkz_fitted and all(r["viscosity_used"] == "Direct" and r["fit_fallback"] for r in solkz_fitted)
    assert main(argv + ["--allow-fallback"]) == 0
    rates = list(csv.DictReader(open(tmp_path / "rates.csv")))
    kept = [r for r in rates if r["model"] == "solkz" and r["method"] == "Fitted"]
    assert kept and all(int(r["fallbacks"]) == 2 for r in kept)  # both N of the row
    n_fell = sum(r["fit_fallback"] != "" for r in runs)
    assert f"{n_fell} runs ran another scheme" in capsys.readouterr().err
