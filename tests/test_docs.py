"""The documentation: generated parts up to date with their sources, a short README, words of use only."""

import importlib.util
import re
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "src" / "picfem" / "data" / "examples"


def _docs_pages():
    spec = importlib.util.spec_from_file_location("docs_pages", ROOT / "tools" / "docs_pages.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_generated_pages_match_their_sources():
    """The command reference and every record table: a page that differs from its source fails."""
    mod = _docs_pages()
    stale = [str(p.relative_to(ROOT)) for p, text in mod.expected().items() if not p.exists() or p.read_text() != text]
    assert not stale, f"run python tools/docs_pages.py: {stale}"


def test_record_blocks_hold_the_records_numbers(tmp_path):
    """A number changed by hand inside a record block is caught."""
    mod = _docs_pages()
    page = ROOT / "docs" / "benchmarks" / "paper.md"
    text = page.read_text()
    block = mod.RECORD.search(text)
    assert block, "the paper page shows Table A1 from its record"
    edited = text.replace(block.group("body"), block.group("body").replace("0.65", "0.66", 1), 1)
    assert mod.fill_records(edited) != edited
    assert mod.fill_records(text) == text


def test_readme_is_short_and_links_resolve():
    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) <= 200
    for target in re.findall(r"\]\(([^)#\s]+)\)", text):
        if not target.startswith("http"):
            assert (ROOT / target).exists(), target


@pytest.mark.parametrize("words", ["this session", "an hour earlier", "two releases ago", "the issue's", "issue's",
                                   "BENCHMARKS.md", "previous code"])
def test_no_words_of_its_making(words):
    pages = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md")), *sorted((ROOT / "src").rglob("*.py"))]
    hits = [str(p.relative_to(ROOT)) for p in pages
            if (words in p.read_text() if words.isupper() or "." in words else words in p.read_text().lower())]
    assert not hits, hits


def test_example_geometries_run():
    from picfem.models import run_model

    r = run_model("geometry", n=(32, 16), viscosity="Element",
                  model_options={"geometry": EXAMPLES / "slab.geojson", "gravity": (0.0, -10.0)})
    assert r.summary["ranges"]["speed_max"] > 0  # the heavy slab sinks
    c = run_model("geometry", n=(40, 8), viscosity="Element",
                  model_options={"geometry": EXAMPLES / "crust.geojson",
                                 "boundary": {"top": "vx=1,vy=0", "bottom": "no-slip"}})
    assert c.summary["ranges"]["stress_II_max"] > 0
    from picfem.models.faults import place_faults, read_faults

    placed = place_faults(read_faults(EXAMPLES / "faults.geojson"), (0.0, 1110.0, 0.0, 484.0))
    assert [f.name for f in placed] == ["main fault", "splay", "isolated fault"]
    assert np.allclose(placed[0].xy[-1, 1], placed[0].xy[0, 1])  # the aligned trace runs along x
