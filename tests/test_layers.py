"""The packages' layers: each imports only from the layers below it (imports inside functions included)."""

import ast
from pathlib import Path

import picfem

ROOT = Path(picfem.__file__).resolve().parent

#: The README's picture, lowest first; packages of one layer do not import one another.
LAYERS = [("fem",), ("mesh",), ("stokes", "particles", "analytic"), ("viscosity", "recovery"), ("cut",), ("measures",),
          ("models",), ("io", "plot"), ("evolve", "reference"), ("analysis",), ("cli",)]
RANK = {pkg: i for i, layer in enumerate(LAYERS) for pkg in layer}


def _imports():
    """(importing package, imported package, file, line) for every relative import between packages."""
    for path in ROOT.rglob("*.py"):
        rel = path.relative_to(ROOT)
        if rel.parts[0] in ("data",):
            continue
        pkg = rel.parts[0] if len(rel.parts) > 1 else rel.stem
        if pkg == "__init__":
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.level > 0:
                base = list(rel.parts[:-1])
                up = base[: len(base) - (node.level - 1)]
                target = up + (node.module.split(".") if node.module else [])
                if target and target[0] != pkg:
                    yield pkg, target[0], rel, node.lineno


def test_every_package_is_in_a_layer():
    pkgs = {p.name for p in ROOT.iterdir() if p.is_dir() and (p / "__init__.py").exists() and p.name != "data"}
    assert pkgs | {"cli"} == set(RANK)


def test_imports_point_down_only():
    wrong = [f"{rel}:{line}: {a} imports {b}" for a, b, rel, line in _imports()
             if b != "__init__" and not RANK[b] < RANK[a]]
    assert not wrong, "\n".join(wrong)
