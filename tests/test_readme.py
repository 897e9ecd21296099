"""The Python examples of the README and the user guide run as written."""

import re
from pathlib import Path

import pytest

from picfem.models import run_model

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
OWN_MODEL = ROOT / "docs" / "guide" / "own-model.md"


def _block(after: str, page: Path = README) -> str:
    text = page.read_text()
    start = text.index(after)
    m = re.search(r"```python\n(.*?)```", text[start:], re.S)
    return m.group(1)


def test_a_model_of_your_own(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    from picfem.models.base import MODELS

    try:
        exec(compile(_block("## A model of your own", OWN_MODEL), "own-model.md", "exec"), {})
        out = capsys.readouterr().out.split()
        assert int(out[0]) > 0 and out[1] == "(561," and out[2] == "3)"
        assert (tmp_path / "results/lid/lid-over-weak-layer_Q1_32x16_Gauss-Hm2_spr.xdmf").exists()
        from picfem.analysis.store import ResultStore

        with ResultStore(tmp_path / "results/lid/picfem.sqlite") as store:
            runs = store.summaries()
        assert sorted(r["n"] for r in runs) == [16, 32]  # nx of the 2 x 1 box for n = 8, 16
        assert all(r["model"] == "lid-over-weak-layer" and r["errors"] is None for r in runs)
    finally:
        MODELS.pop("lid-over-weak-layer", None)


def test_one_model_one_call():
    ns = {}
    exec(compile(_block("The same from Python:"), "README.md", "exec"), ns)
    # Gauss-Hm1 with SPR on Q2 SolCx, gamma 0.35, N = 37: 0.0921 (Direct with SPR: 0.155), as measured
    err = ns["r"].summary["errors"]["rms"]["sxy"]
    assert err == pytest.approx(0.0921, rel=0.02)
    direct = run_model("solcx", element="Q2", n=37, param=0.35, viscosity="Direct", recovery="spr")
    assert err < 0.7 * direct.summary["errors"]["rms"]["sxy"]
    # the two-layer model of your own: Element's nodal stress, one row per node
    layers = ns["layers"]
    assert ns["run_model"](layers, viscosity="Element").stress_nodes.shape == (layers.mesh.n_nodes, 3)
