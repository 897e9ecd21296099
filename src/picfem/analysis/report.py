"""Study outputs: runs.csv, rates.csv, Table A1 and the convergence figures."""

from __future__ import annotations

import csv
import logging
import time
from pathlib import Path

from ._files import atomic_open
from .study import (BEYOND_MODELS, RATE_NORMS, beyond_rows, rates_table, succeeded, table_a1_rows,
                    write_rates_table, write_runs_csv, write_table_a1)

__all__ = ["write_study_outputs"]

log = logging.getLogger(__name__)


def write_rates_csv(rows, path) -> None:
    with atomic_open(path, newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["model", "element", "method", "recovery", "ppc", "norm", "field", "rate", "n", "mean", "min",
                    "max", "members", "fallbacks"])
        for r in rows:
            for n, st in r["stats"].items():
                w.writerow([r["model"], r["element"], r["method"], r["recovery"], r["ppc"], r["norm"], r["field"],
                            "" if r["rate"] is None else f"{r['rate']:.4f}", n, st["mean"], st["min"], st["max"],
                            st["count"], r.get("fallbacks", 0)])


def _figure(args):
    from ..plot.convergence import plot_convergence

    summaries, stem, model, element, fields, norm = args
    return plot_convergence(summaries, stem, model=model, element=element, fields=fields, norm=norm)


def write_study_outputs(summaries, out_dir, *, table_a1: bool = False, beyond: bool = False, figures: bool = True,
                        note: str = "", norms=("rms", "max"), fields=("vx", "sxy"), workers: int = 1,
                        allow_fallback: bool = True) -> list[Path]:
    """Write every output of a study to ``out_dir``; returns the files written.

    ``workers`` > 1 draws the figures in that many processes. Failed runs are listed in ``runs.csv`` and left
    out of every table and figure; so are runs whose scheme fell back to another, unless ``allow_fallback``.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    files = []
    write_runs_csv(summaries, out / "runs.csv")  # every run, failed ones too (converged = False)
    files.append(out / "runs.csv")
    summaries = succeeded(summaries, allow_fallback=allow_fallback)
    rates = rates_table(summaries, norms=tuple(norms) + tuple(n for n in RATE_NORMS if n not in norms), fields=fields)
    write_rates_csv(rates, out / "rates.csv")
    files.append(out / "rates.csv")
    if table_a1:
        write_table_a1(table_a1_rows(summaries), out, note=note)
        files += [out / "table_a1.md", out / "table_a1.csv"]
    if beyond:
        write_rates_table(beyond_rows(summaries), out, name="table_beyond", models=BEYOND_MODELS, note=note,
                          title="Beyond the paper: orders of accuracy on a curved interface and a smooth viscosity")
        files += [out / "table_beyond.md", out / "table_beyond.csv"]
    if figures:
        t0 = time.perf_counter()
        jobs = []
        for model, element in sorted({(s["model"], s["element"]) for s in summaries}):
            mine = [s for s in summaries if s["model"] == model and s["element"] == element]
            for norm in norms:
                stem = out / "figures" / f"convergence_{model}_{element}_{norm}"
                jobs.append((mine, stem, model, element, fields, norm))
        if workers > 1 and len(jobs) > 1:
            from concurrent.futures import ProcessPoolExecutor

            with ProcessPoolExecutor(max_workers=workers) as pool:
                for f in pool.map(_figure, jobs):
                    files += f
        else:
            for job in jobs:
                files += _figure(job)
        log.info("drew %d figures in %.1f s (%d process%s)", len(jobs), time.perf_counter() - t0,
                 workers if workers > 1 and len(jobs) > 1 else 1, "es" if workers > 1 and len(jobs) > 1 else "")
    return files
