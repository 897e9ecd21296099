"""A checkpoint belongs to one run: resuming with anything that defines the run changed is refused."""

import numpy as np
import pytest

from picfem.cli import main
from picfem.evolve import EvolveSettings, evolve
from picfem.stokes.errors import SolveNotConvergedError


def _rt(out, steps=2, **kw):
    settings = EvolveSettings(steps=steps, checkpoint_every=1, every=100,
                              **{k: kw.pop(k) for k in ("integrator", "courant") if k in kw})
    return evolve("rayleigh-taylor", n=8, settings=settings, out=out, progress=False, **kw)


@pytest.mark.parametrize("change,named", [
    (dict(model_options={"viscosity_ratio": 10.0}), "viscosity_ratio"),
    (dict(viscosity="Gauss-Hm2"), "viscosity"),
    (dict(element="Q2"), "element"),
    (dict(ppc=20), "ppc"),
    (dict(layout="random"), "layout"),
    (dict(seed=3), "seed"),
    (dict(integrator="rk4"), "integrator"),
    (dict(density="Gauss-Am2"), "density_scheme"),
    (dict(courant=0.25), "courant"),
])
def test_resuming_with_another_setting_is_refused_naming_the_difference(tmp_path, change, named):
    _rt(tmp_path, steps=2)
    with pytest.raises(ValueError, match=f"belongs to another run.*{named}.* in the checkpoint"):
        _rt(tmp_path, steps=4, **change)
    # the same run again resumes (a longer end), and the checkpoint was left as it was
    assert _rt(tmp_path, steps=3)["resumed_from"] == 2


def test_a_schemes_options_reach_every_step_and_define_the_run(tmp_path):
    _rt(tmp_path, viscosity="Cut")
    with pytest.raises(ValueError, match="belongs to another run.*scheme_options.* in the checkpoint"):
        _rt(tmp_path, steps=4, viscosity="Cut", scheme_options={"gamma_p": 0.01})
    with pytest.raises(ValueError, match="has no option 'kk'"):
        _rt(tmp_path / "other", viscosity="Cut", scheme_options={"kk": 2})


def test_the_command_line_refuses_another_runs_checkpoint(tmp_path, capsys):
    argv = ["evolve", "rayleigh-taylor", "--n", "8", "--steps", "2", "--out", str(tmp_path)]
    assert main(argv) == 0
    assert main(argv[:-2] + ["--viscosity-ratio", "10", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "belongs to another run" in err and "viscosity_ratio" in err


def test_a_failed_time_step_stops_the_evolution_and_keeps_its_last_checkpoint(tmp_path, monkeypatch):
    import picfem.models.pipeline as solve  # where the pipeline looks the solve up

    before = _rt(tmp_path, steps=2)
    ck = (tmp_path / "checkpoint.npz").read_bytes()
    real, calls = solve.solve_stokes, []

    def fails_on_the_second_step(*args, **kwargs):  # a solve that does not converge, as a stiff step would
        calls.append(1)
        if len(calls) == 2:
            raise SolveNotConvergedError("the Stokes solve did not converge", div_residual=1.0, iterations=300)
        return real(*args, **kwargs)

    monkeypatch.setattr(solve, "solve_stokes", fails_on_the_second_step)
    with pytest.raises(SolveNotConvergedError, match=r"time step 3 .* failed.*last checkpoint .* kept as it was"):
        _rt(tmp_path, steps=6)
    # the step that ran before the failure was checkpointed; the failed one wrote nothing
    monkeypatch.setattr(solve, "solve_stokes", real)
    again = _rt(tmp_path, steps=6)
    assert again["resumed_from"] == 3 and len(again["history"]) == 6
    assert [r["vrms"] for r in again["history"][:2]] == [r["vrms"] for r in before["history"]]
    assert ck != (tmp_path / "checkpoint.npz").read_bytes()
    assert np.isfinite([r["vrms"] for r in again["history"]]).all()
