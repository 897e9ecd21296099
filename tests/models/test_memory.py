import pytest

from picfem.cli import main
from picfem.models import memory, run_model
from picfem.models.memory import estimate_peak_bytes


def test_estimate_grows_with_the_mesh_the_element_and_the_particles():
    a = estimate_peak_bytes(33 * 33, 1)
    assert a < estimate_peak_bytes(133 * 133, 1) < estimate_peak_bytes(1600 * 800, 1)
    assert estimate_peak_bytes(67 * 67, 1) < estimate_peak_bytes(67 * 67, 2)
    assert estimate_peak_bytes(133 * 133, 1) < estimate_peak_bytes(133 * 133, 1, ppc=32)
    # the 1600 x 800 fault-network reference: within 1.5x of the 6.3-6.8 GB measured (benchmarks/bench_memory.py)
    assert 4.5e9 < estimate_peak_bytes(1600 * 800, 1, n_unknowns=2 * 1601 * 801) < 10e9


def test_a_run_that_would_not_fit_stops_before_building_and_force_overrides(monkeypatch, capsys):
    monkeypatch.setattr(memory, "available_bytes", lambda: 10 * 2**20)
    with pytest.raises(MemoryError, match=r"needs an estimated .* GiB .* only 0.0 GiB is available.*--force"):
        run_model("solcx", n=9, viscosity="Direct")
    assert run_model("solcx", n=9, viscosity="Direct", force=True).summary["errors"] is not None
    assert main(["run", "solcx", "--n", "9"]) == 2
    err = capsys.readouterr().err
    assert "picfem: error:" in err and "--force" in err and "solcx on 9 x 9 Q1 cells" in err
    assert main(["run", "solcx", "--n", "9", "--force", "--json"]) == 0


def test_a_study_checks_its_largest_case_once_per_worker(monkeypatch, tmp_path, capsys):
    monkeypatch.setattr(memory, "available_bytes", lambda: 10 * 2**20)
    code = main(["study", "table-a1", "--models", "solcx", "--elements", "Q1", "--methods", "Direct",
                 "--n-list", "5,9", "--params", "0.5", "--workers", "2", "--out", str(tmp_path), "--no-figures"])
    assert code == 2
    err = capsys.readouterr().err
    assert "largest case (solcx, Q1, N = 9)" in err and "2 worker processes" in err
    from picfem.analysis.store import ResultStore

    with ResultStore(tmp_path / "picfem.sqlite") as store:  # nothing ran
        assert store.summaries() == []
