"""Regenerate the documentation's generated parts from their sources; ``--check`` only compares.

- ``docs/reference/cli.md``: every command's and option's help, from picfem's argument parser.
- Record blocks in any page: between ``<!-- record: PATH -->`` (or ``PATH#K``, the K-th table of
  the file, from 1) and ``<!-- /record -->``, the tables of a recorded result (``docs/...`` or
  ``benchmarks/results/...``), verbatim.
- ``docs/records/figures/``: the benchmark figures the pages show, copied from ``benchmarks/results/figures``.

Run: ``python tools/docs_pages.py`` (write) or ``python tools/docs_pages.py --check`` (exit 1 and list
what differs). ``tests/test_docs.py`` runs the check.
"""

from __future__ import annotations

import argparse
import re
import shutil
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
RECORD = re.compile(r"(<!-- record: (?P<src>[^ #]+)(?:#(?P<k>\d+))? -->\n)(?P<body>.*?)(<!-- /record -->)", re.S)
FIGURES = re.compile(r"records/figures/([\w.-]+\.png)")


def tables(text: str) -> list[str]:
    """The markdown tables of a text, each as its lines joined."""
    out, cur = [], []
    for line in text.splitlines():
        if line.startswith("|"):
            cur.append(line)
        elif cur:
            out.append("\n".join(cur))
            cur = []
    if cur:
        out.append("\n".join(cur))
    return out


def fill_records(text: str) -> str:
    def repl(m):
        src = ROOT / m.group("src")
        if not src.exists():
            raise SystemExit(f"record {m.group('src')} is missing")
        found = tables(src.read_text())
        k = m.group("k")
        chosen = [found[int(k) - 1]] if k else found
        return m.group(1) + "\n\n".join(chosen) + "\n" + m.group(5)

    return RECORD.sub(repl, text)


def cli_page() -> str:
    """The command reference, made in a fresh interpreter (so that no model registered by a caller shows)."""
    import os
    import subprocess

    env = {**os.environ, "COLUMNS": "100", "PYTHONPATH": os.pathsep.join([str(ROOT / "src"),
                                                                          os.environ.get("PYTHONPATH", "")])}
    return subprocess.run([sys.executable, str(Path(__file__).resolve()), "--print-cli"], capture_output=True,
                          text=True, check=True, env=env).stdout


def _cli_page_here() -> str:
    from picfem.cli import build_parser

    parser = build_parser()
    parts = ["# Command reference", "",
             "Generated from the `picfem` command's own argument parser (`python tools/docs_pages.py`); "
             "`picfem COMMAND --help` prints the same.", ""]

    def walk(p, name):
        parts.extend([f"## `{name}`", "", "```text", p.format_help().rstrip(), "```", ""])
        for action in p._actions:
            if isinstance(action, argparse._SubParsersAction):
                for sub, sp in action.choices.items():
                    walk(sp, f"{name} {sub}")

    walk(parser, "picfem")
    return "\n".join(parts)


def expected() -> dict[Path, str]:
    out = {DOCS / "reference" / "cli.md": cli_page()}
    for page in DOCS.rglob("*.md"):
        if page in out:
            continue
        text = page.read_text()
        if "<!-- record:" in text:
            out[page] = fill_records(text)
    return out


def figures_needed() -> set[str]:
    return {m for page in DOCS.rglob("*.md") for m in FIGURES.findall(page.read_text())}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--check", action="store_true", help="compare only; exit 1 where a page differs")
    ap.add_argument("--print-cli", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.print_cli:
        sys.stdout.write(_cli_page_here())
        return 0
    stale = []
    for path, text in expected().items():
        if not path.exists() or path.read_text() != text:
            stale.append(path.relative_to(ROOT))
            if not args.check:
                path.parent.mkdir(parents=True, exist_ok=True)
                path.write_text(text)
    fig_dir = DOCS / "records" / "figures"
    for name in sorted(figures_needed()):
        src, dst = ROOT / "benchmarks" / "results" / "figures" / name, fig_dir / name
        if not dst.exists() or dst.read_bytes() != src.read_bytes():
            stale.append(dst.relative_to(ROOT))
            if not args.check:
                fig_dir.mkdir(parents=True, exist_ok=True)
                shutil.copyfile(src, dst)
    if stale:
        print(("stale: " if args.check else "wrote: ") + ", ".join(str(s) for s in stale))
    return 1 if (stale and args.check) else 0


if __name__ == "__main__":
    sys.exit(main())
