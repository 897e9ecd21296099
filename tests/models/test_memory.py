import pytest

from picfem.cli import main
from picfem.models import memory, run_model
from picfem.models.memory import estimate_peak_bytes


def test_estimate_grows_with_the_mesh_the_element_and_the_particles():
    a = estimate_peak_bytes(33 * 33, 1)
    assert a < estimate_peak_bytes(133 * 133, 1) < estimate_peak_bytes(1600 * 800, 1)
    assert estimate_peak_bytes(67 * 67, 1) < estimate_peak_bytes(67 * 67, 2)
    assert estimate_peak_bytes(133 * 133, 1) < estimate_peak_bytes(133 * 133, 1, ppc=32)
    # many particles per cell: the nearest-particle search's pairs of quadrature points and particles count
    assert estimate_peak_bytes(33 * 33, 2, ppc=2000) > 1.5 * estimate_peak_bytes(33 * 33, 1, ppc=2000)


def _recorded_peaks():
    import json
    from pathlib import Path

    path = Path(__file__).resolve().parents[2] / "benchmarks" / "results" / "memory.json"
    return json.loads(path.read_text())["cases"]


@pytest.mark.parametrize("name", list(_recorded_peaks()))
def test_the_estimate_is_within_1_5x_of_every_recorded_peak(name):
    """benchmarks/bench_memory.py measured these peaks; today's estimate of the same runs must still match them."""
    from picfem.cli import build_parser, _particle_args, _model_options
    from picfem.models.run import prepare_run
    from picfem.viscosity import resolve_scheme

    args = build_parser().parse_args(name.split()[1:])
    spec, _ = resolve_scheme(args.viscosity)
    ctx = prepare_run(args.model, element=args.element, n=args.n, model_options=_model_options(args),
                      particles=spec.needs_particles, **_particle_args(args))
    peak = _recorded_peaks()[name]["peak_bytes"]
    assert 1 / 1.5 <= ctx.memory_estimate / peak <= 1.5, (name, ctx.memory_estimate / 2**30, peak / 2**30)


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
