"""Ensemble studies: definitions, resumable parallel execution, rates and Table A1.

A study is a list of :class:`~picfem.analysis.store.Case`. Running it skips
the cases already in the result store, runs the rest in a local process
pool (or on a Dask cluster) and writes each finished run to the store the
moment it arrives.
"""

from __future__ import annotations

import csv
import io
import itertools
import logging
import math
import os
import sys
import time
from collections import defaultdict
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from importlib import resources

from .. import __version__
from ..fem.elements import ELEMENTS
from ._files import atomic_open
from ..measures.rates import convergence_rate, ensemble_stats
from .store import Case, ResultStore

__all__ = [
    "ENSEMBLES", "QUICK_ENSEMBLES", "N_VALUES", "ELEMENT_PAIRS", "table_columns", "TABLE_METHODS", "TABLE_MODELS", "BEYOND_MODELS",
    "beyond_cases", "beyond_rows", "write_rates_table",
    "table_a1_cases", "convergence_cases", "run_cases", "run_case", "run_group", "group_cases", "rates_table",
    "paper_table_a1", "table_a1_rows", "write_table_a1", "write_runs_csv", "check_names",
]

log = logging.getLogger(__name__)

ENSEMBLES = {
    "simple-shear": (0.1, 0.15, 0.25, 0.35, 0.5, 0.75, 0.9),
    "simple-shear-distorted": (0.1, 0.3, 0.6, 0.8),
    "solcx": (0.1, 0.15, 0.25, 0.35, 0.5, 0.75, 0.9),
    "inclusion": (0.1, 0.15, 0.25, 0.35, 0.5, 0.75, 0.9),
    "inclusion-weak": (0.1, 0.15, 0.25, 0.35, 0.5, 0.75, 0.9),
    "inclusion-offset": (0.1, 0.15, 0.25, 0.35, 0.5, 0.75, 0.9),
    "laminate": (0.1, 0.15, 0.25, 0.35, 0.5, 0.75, 0.9),
    "solkz": (None,),
}
QUICK_ENSEMBLES = {
    "simple-shear": (0.1, 0.5, 0.9),
    "simple-shear-distorted": (0.3, 0.8),
    "solcx": (0.1, 0.5, 0.9),
    "inclusion": (0.1, 0.5, 0.9),
    "inclusion-weak": (0.1, 0.5, 0.9),
    "inclusion-offset": (0.1, 0.5, 0.9),
    "laminate": (0.1, 0.5, 0.9),
    "solkz": (None,),
}
N_VALUES = {"Q1": (15, 33, 75, 133), "Q2": (7, 17, 37, 67), "Q2-Q1": (7, 17, 37, 67)}
#: The element pairs a study may name, in table order.
ELEMENT_PAIRS = tuple(ELEMENTS)
TABLE_MODELS = ("simple-shear", "simple-shear-distorted", "solcx")
#: The benchmarks beyond the paper's: a curved interface (strong, weak, and off-centre at several radii), the
#: laminate (by default the paper's shear zone: a zone thinner than the coarse cells, at 10 degrees) and a smooth
#: viscosity.
BEYOND_MODELS = ("inclusion", "inclusion-weak", "inclusion-offset", "laminate", "solkz")
TABLE_METHODS = ("Direct", "Node", "Element", "Gauss-Hm0.5", "Gauss-Hm1", "Gauss-Hm2", "Gauss-Hm4",
                 "Gauss-Am0.5", "Gauss-Am1", "Gauss-Am2", "Gauss-Am4")


def table_columns(elements=("Q1", "Q2")) -> list[tuple[str, str, str]]:
    """Table A1's columns (element, norm, field) for the given element pairs, in table order."""
    return [(e, norm, f) for e in ELEMENT_PAIRS if e in elements for norm in ("rms", "max") for f in ("vx", "sxy")]


#: The paper's columns: Q1 and Q2.
TABLE_COLUMNS = table_columns()


def _elements_of(rows) -> list[str]:
    present = {r["element"] for r in rows}
    return [e for e in ELEMENT_PAIRS if e in present] or ["Q1", "Q2"]


def _methods_of(rows) -> list[str]:
    """Table A1's methods, then any other method present (``Fitted``, ``Fitted + sides``), in that order.

    ``rows``: table rows (``method``) or the summaries a table shows (``viscosity``, :func:`_table_summaries`).
    """
    present = {r.get("method", r.get("viscosity")) for r in rows}
    return list(TABLE_METHODS) + sorted(m for m in present if m not in TABLE_METHODS and m is not None)


def _weight(case) -> int:
    """A case's relative size (cells times velocity nodes per cell), to send the heaviest first."""
    return case.n ** 2 * (1 if case.element == "Q1" else 4)


def check_names(models=None, elements=None, methods=None, recoveries=None, n_values=None, averaging="none"):
    """Validate study names before any run starts; errors list the valid names."""
    from ..models import model_names
    from ..recovery import recovery_names
    from ..viscosity import resolve_scheme

    for m in models or ():
        if m not in model_names():
            raise ValueError(f"unknown model {m!r}; expected one of {model_names()}")
    from ..viscosity.averaging import AVERAGING

    for e in elements or ():
        if e not in ELEMENT_PAIRS:
            raise ValueError(f"unknown element {e!r}; expected one of {list(ELEMENT_PAIRS)}")
    if averaging not in AVERAGING:
        raise ValueError(f"unknown averaging {averaging!r}; expected one of {list(AVERAGING)}")
    for v in methods or ():
        resolve_scheme(v)
    for r in recoveries or ():
        if r not in recovery_names():
            raise ValueError(f"unknown recovery {r!r}; expected one of {recovery_names()}")
    if n_values is not None:
        if len(n_values) == 0:
            raise ValueError("the list of N is empty; give at least two mesh sizes")
        for n in n_values:
            if int(n) != n or n < 1:
                raise ValueError(f"N must be a whole number >= 1, got {n!r}")


#: Models whose viscosity is a field, not materials: the Cut scheme has no interface to cut along there.
VISCOSITY_FIELD_MODELS = ("solkz",)


def table_a1_cases(*, quick=False, models=None, elements=None, methods=None, recovery="nodal", ppc=32,
                   layout="spacefiller", n_values=None, params=None, averaging="none") -> list[Case]:
    """The runs behind Table A1 (or a subset of it).

    ``quick`` keeps every model, element and method but uses
    :data:`QUICK_ENSEMBLES` and the three smallest N. ``elements`` may add
    ``Q2-Q1`` to the paper's Q1 and Q2; ``averaging`` applies one cell-wise
    averaging (:mod:`picfem.viscosity.averaging`) to every method. A method
    that moves the mesh onto the interface (``Fitted``) runs with nodal
    averaging per material side (``sides``) too, its row "Fitted + sides".
    ``Cut`` is left out on models without materials (:data:`VISCOSITY_FIELD_MODELS`).
    """
    models = list(models or TABLE_MODELS)
    elements = list(elements or ("Q1", "Q2"))
    methods = list(methods or TABLE_METHODS)
    check_names(models, elements, methods, [recovery], n_values, averaging)
    cases = []
    for model in models:
        members = params if params is not None else (QUICK_ENSEMBLES if quick else ENSEMBLES).get(model, (None,))
        for element in elements:
            ns = n_values if n_values is not None else N_VALUES[element][: 3 if quick else 4]
            for method in methods:
                if model in VISCOSITY_FIELD_MODELS and _is_cut(method):
                    continue
                recoveries = [recovery] + (["sides"] if recovery == "nodal" and _moves_mesh(method) else [])
                for n in ns:
                    for p in members:
                        for r in recoveries:
                            cases.append(Case(model, element, int(n), None if p is None else float(p), method, r,
                                              ppc, layout, 0, averaging))
    return cases


def _is_cut(method: str) -> bool:
    from ..viscosity import resolve_scheme

    return bool(resolve_scheme(method)[0].cut)


def _moves_mesh(method: str) -> bool:
    from ..viscosity import resolve_scheme

    return bool(resolve_scheme(method)[0].moves_mesh)


def _table_summaries(summaries) -> list[dict]:
    """The runs a rates table shows: nodal averaging at 32 ppc, and per-side averaging as a method of its own."""
    out = []
    for s in summaries:
        if s.get("ppc") != 32:
            continue
        if s["recovery"] == "nodal":
            out.append(s)
        elif s["recovery"] == "sides":
            out.append({**s, "viscosity": f"{s['viscosity']} + sides"})
    return out


def beyond_cases(*, quick=False, elements=None, methods=None, recovery="nodal", ppc=32, layout="spacefiller",
                 n_values=None, averaging="none") -> list[Case]:
    """The runs of the beyond-the-paper table: Table A1's methods on :data:`BEYOND_MODELS`."""
    return table_a1_cases(quick=quick, models=BEYOND_MODELS, elements=elements, methods=methods, recovery=recovery,
                          ppc=ppc, layout=layout, n_values=n_values, averaging=averaging)


def convergence_cases(model, *, element="Q1", viscosity="Direct", recovery="nodal", ppc=32, layout="spacefiller",
                      n_values=None, params=None, quick=False, averaging="none") -> list[Case]:
    """One method's ensemble over the mesh sizes."""
    return table_a1_cases(quick=quick, models=[model], elements=[element], methods=[viscosity], recovery=recovery,
                          ppc=ppc, layout=layout, n_values=n_values, params=params, averaging=averaging)


def run_case(case: Case) -> dict:
    """Run one case; returns its JSON summary."""
    return run_group([case])[0][1]


# A worker's discretisations, kept from one group to the next: ensemble members
# that move only the interface share the mesh, its quadrature geometry and its
# matrix pattern.
_DISCRETISATIONS: dict = {}


def _group_key(case: Case) -> tuple:
    return (case.model, case.element, case.n, case.param, case.ppc, case.layout, case.seed)


def group_cases(cases) -> list[list[Case]]:
    """Cases grouped by model instance (every scheme and recovery of one ensemble member), heaviest first.

    Groups of one mesh follow each other, so that a worker reuses the mesh's
    discretisation from one group to the next.
    """
    groups: dict = {}
    for c in cases:
        groups.setdefault(_group_key(c), []).append(c)
    return sorted(groups.values(), key=lambda g: (-_weight(g[0]), g[0].model, g[0].element, g[0].param or 0.0))


def run_group(cases) -> list[tuple[Case, dict]]:
    """Run cases of one model instance on one :class:`~picfem.models.run.RunContext` (in a worker process).

    Returns
    -------
    list of (Case, dict)
        Each case with its JSON summary, in the order given.
    """
    from ..models.run import FAILURES, prepare_run, run_recoveries

    first = cases[0]
    if any(_group_key(c) != _group_key(first) for c in cases):
        raise ValueError("run_group takes the cases of one model instance")
    ctx = prepare_run(first.model, element=first.element, n=first.n, param=first.param, ppc=first.ppc,
                      layout=first.layout, seed=first.seed, discretisations=_DISCRETISATIONS)
    # one solve per scheme: consecutive cases that differ only in the recovery share it
    out = []
    for _, same in itertools.groupby(cases, key=lambda c: (c.viscosity, c.averaging)):
        same = list(same)
        try:
            results = run_recoveries(ctx, viscosity=same[0].viscosity, recoveries=[c.recovery for c in same],
                                     averaging=same[0].averaging)
        except FAILURES as exc:  # a failed run is stored as failed (converged: false), never as a result
            log.warning("%s %s N=%s %s: %s", first.model, first.element, first.n, same[0].viscosity, exc)
            out += [(c, summary) for c, summary in zip(same, exc.summaries)]
            continue
        out += [(c, r.summary) for c, r in zip(same, results)]
    return out


def failed(summaries) -> list[dict]:
    """The summaries of runs that failed (``converged: false``)."""
    return [s for s in summaries if s.get("converged") is False]


def succeeded(summaries, *, allow_fallback: bool = True) -> list[dict]:
    """The summaries of runs that produced a solution: what tables and rates are made of.

    ``allow_fallback=False`` leaves out the runs whose scheme fell back to another (:func:`fallen_back`).
    """
    return [s for s in summaries if s.get("converged") is not False and (allow_fallback or not _fell_back(s))]


def _fell_back(summary) -> bool:
    return (summary.get("fit") or {}).get("fallback") is not None


def fallen_back(summaries) -> list[dict]:
    """The summaries of runs whose scheme ran another in its place (``Fitted`` that ran ``Direct``)."""
    return [s for s in summaries if s.get("converged") is not False and _fell_back(s)]


def _check_memory(cases, workers: int, force: bool) -> None:
    """Stop before the first run if the largest case, once per worker, would not fit in memory."""
    from ..models.memory import check_memory, estimate_peak_bytes
    from ..viscosity import resolve_scheme

    if force or not cases:
        return
    big = max(cases, key=_weight)
    particles = any(resolve_scheme(c.viscosity)[0].needs_particles for c in cases)
    degree = 1 if big.element == "Q1" else 2
    est = estimate_peak_bytes(big.n * big.n, degree, ppc=big.ppc if particles else 0)
    check_memory(est, what=f"the study's largest case ({big.model}, {big.element}, N = {big.n})",
                 processes=workers)


def _one_thread_per_worker() -> None:
    # several workers share the cores: BLAS and MKL (PARDISO) threads in each
    # would only contend (half the CPU time went to the kernel before)
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ[var] = "1"
    try:
        from threadpoolctl import threadpool_limits

        threadpool_limits(1)
    except ImportError:  # pragma: no cover - threadpoolctl is a dependency
        pass


class _Progress:
    """A tqdm bar on a terminal; plain log lines otherwise."""

    def __init__(self, total, desc):
        self.total, self.done, self.t0 = total, 0, time.perf_counter()
        self.bar = None
        if sys.stderr.isatty():
            from tqdm import tqdm

            self.bar = tqdm(total=total, desc=desc, unit="run")
        self.every = max(1, total // 20)

    def update(self):
        self.done += 1
        if self.bar is not None:
            self.bar.update(1)
        elif self.done % self.every == 0 or self.done == self.total:
            el = time.perf_counter() - self.t0
            eta = el / self.done * (self.total - self.done)
            log.info("%d/%d runs, %.0f s elapsed, about %.0f s left", self.done, self.total, el, eta)

    def close(self):
        if self.bar is not None:
            self.bar.close()


def run_cases(cases, store: ResultStore, *, workers: int | None = None, dask_scheduler: str | None = None,
              desc: str = "runs", limit: int | None = None, force: bool = False) -> dict:
    """Run the cases not yet in ``store`` and write each one as it finishes.

    Parameters
    ----------
    workers : int, optional
        Local processes (default: the number of cores); 1 runs in this process.
    dask_scheduler : str, optional
        Address of a Dask distributed scheduler to send the cases to instead.
    limit : int, optional
        Stop after this many new runs (used to test resumption).
    force : bool
        Run even where the estimated peak memory of the local workers exceeds
        the memory available (checked before any run starts).

    Returns
    -------
    dict
        ``{"total", "skipped", "ran", "failed"}`` counts (``failed``: of the runs made now, those whose
        solve failed; they are stored with ``converged: false`` and left out of every table).
    """
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise ValueError(f"workers must be a whole number >= 1, got {workers!r}")
    have = store.keys()
    todo = [c for c in dict.fromkeys(cases) if c.key(__version__) not in have]
    skipped = len(set(cases)) - len(todo)
    if limit is not None:
        todo = todo[:limit]
    counts = {"total": len(set(cases)), "skipped": skipped, "ran": 0, "failed": 0}
    if not todo:
        return counts
    n_workers = 1 if dask_scheduler else min(workers or os.cpu_count() or 1, len(todo))
    _check_memory(todo, n_workers, force)
    progress = _Progress(len(todo), desc)

    def finish(results):
        for case, summary in results:
            store.put(case, __version__, summary)
            counts["ran"] += 1
            counts["failed"] += summary.get("converged") is False
            progress.update()

    groups = group_cases(todo)
    try:
        if dask_scheduler:
            _run_dask(groups, dask_scheduler, finish)
        elif (workers or os.cpu_count() or 1) <= 1 or len(groups) == 1:
            for group in groups:
                finish(run_group(group))
        else:
            _run_pool(groups, workers or os.cpu_count() or 1, finish)
    finally:
        progress.close()
    return counts


def _run_pool(groups, workers, finish):
    # heaviest first keeps both workers busy to the end
    with ProcessPoolExecutor(max_workers=workers, initializer=_one_thread_per_worker) as pool:
        pending = {pool.submit(run_group, g) for g in groups}
        try:
            while pending:
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for fut in done:
                    finish(fut.result())
        except BaseException:
            for fut in pending:
                fut.cancel()
            raise


def _run_dask(groups, address, finish):
    try:
        from distributed import Client, as_completed
    except ImportError:
        raise ValueError("--dask-scheduler needs the 'distributed' package: pip install 'picfem[dask]'") from None
    with Client(address) as client:
        futures = client.map(run_group, groups, pure=False)
        for fut in as_completed(futures):
            finish(fut.result())


# ---------------------------------------------------------------- rates and tables


def _grouped(summaries, norm, field):
    """(model, element, viscosity, recovery, ppc, averaging) -> {n: [error, ...]}."""
    out = defaultdict(lambda: defaultdict(list))
    for s in succeeded(summaries):
        if not s.get("errors"):
            continue
        measure = s["errors"]
        for part in norm.split(".")[:-1]:  # "band_1h.max": the band's measures
            measure = measure.get(part) or {}
        v = (measure.get(norm.split(".")[-1]) or {}).get(field)
        if v is None or not math.isfinite(v):
            continue
        key = (s["model"], s["element"], s["viscosity"], s["recovery"], s.get("ppc"), s.get("averaging", "none"))
        out[key][s["n"]].append(v)
    return out


def rates_table(summaries, *, norms=("rms", "max"), fields=("vx", "sxy")) -> list[dict]:
    """Rate per (model, element, method, recovery, ppc, norm, field), with ensemble statistics."""
    rows = []
    fallbacks = defaultdict(int)  # per row: runs whose scheme fell back to another
    for s in fallen_back(summaries):
        fallbacks[(s["model"], s["element"], s["viscosity"], s["recovery"], s.get("ppc"), s.get("averaging", "none"))] += 1
    for norm in norms:
        for field in fields:
            for (model, element, method, recovery, ppc, averaging), by_n in _grouped(summaries, norm, field).items():
                stats = ensemble_stats(by_n)
                ns = sorted(stats)
                width = {"solcx": 1.0, "solkz": 1.0}.get(model, 2.0)  # h = width / N: the cell size
                h = [width / n for n in ns]
                rate = convergence_rate(h, [stats[n]["mean"] for n in ns]) if len(ns) >= 2 else None
                rows.append({"model": model, "element": element, "method": method, "recovery": recovery,
                             "ppc": ppc, "averaging": averaging, "norm": norm, "field": field, "rate": rate,
                             "h": h, "stats": {str(n): stats[n] for n in ns},
                             "fallbacks": fallbacks[(model, element, method, recovery, ppc, averaging)]})
    return rows


def paper_table_a1() -> dict:
    """The paper's Table A1: (model, method, element, norm, field) -> rate."""
    text = resources.files("picfem.data").joinpath("table_a1.csv").read_text()
    out = {}
    for r in csv.DictReader(io.StringIO(text)):
        for element, norm, field in TABLE_COLUMNS:
            out[(r["model"], r["method"], element, norm, field)] = float(r[f"{element.lower()}_{norm}_{field}"])
    return out


def table_a1_rows(summaries) -> list[dict]:
    """Long-form Table A1 rows with our rate beside the paper's (nodal averaging, 32 ppc)."""
    paper = paper_table_a1()
    shown = _table_summaries(summaries)
    ours = {(r["model"], r["method"], r["element"], r["norm"], r["field"]): r["rate"] for r in rates_table(shown)}
    rows = []
    columns = table_columns(_elements_of(summaries))
    for model in TABLE_MODELS:
        for method in _methods_of(shown):
            for element, norm, field in columns:
                k = (model, method, element, norm, field)
                rate = ours.get(k)
                pr = paper.get(k)  # the paper has Q1 and Q2 only
                rows.append({"model": model, "method": method, "element": element, "norm": norm, "field": field,
                             "rate": rate, "paper_rate": pr,
                             "difference": None if rate is None or pr is None else rate - pr})
    return rows


def _f(v):
    return "" if v is None else f"{v:.2f}"


def beyond_rows(summaries) -> list[dict]:
    """Rows of the beyond-the-paper table, in Table A1's layout (no paper values)."""
    shown = _table_summaries(summaries)
    ours = {(r["model"], r["method"], r["element"], r["norm"], r["field"]): r["rate"] for r in rates_table(shown)}
    return [{"model": model, "method": method, "element": e, "norm": n, "field": f, "rate": ours.get((model, method, e, n, f)),
             "paper_rate": None, "difference": None}
            for model in BEYOND_MODELS for method in _methods_of(shown)
            for e, n, f in table_columns(_elements_of(summaries))]


def write_table_a1(rows, out_dir, *, note: str = "") -> None:
    """``table_a1.csv`` (long form) and ``table_a1.md`` (the paper's layout, ours / paper per cell)."""
    write_rates_table(rows, out_dir, name="table_a1", title="Table A1: orders of accuracy (ours / paper)",
                      models=TABLE_MODELS, note=note)


def write_rates_table(rows, out_dir, *, name: str, title: str, models, note: str = "") -> None:
    """``NAME.csv`` (long form) and ``NAME.md`` in Table A1's layout; with paper values, ``ours / paper`` per cell."""
    from pathlib import Path

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    with_paper = any(r["paper_rate"] is not None for r in rows)
    with atomic_open(out / f"{name}.csv", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["model", "method", "element", "norm", "field", "rate"]
                   + (["paper_rate", "difference"] if with_paper else []))
        for r in rows:
            w.writerow([r["model"], r["method"], r["element"], r["norm"], r["field"], _f(r["rate"])]
                       + ([_f(r["paper_rate"]), _f(r["difference"])] if with_paper else []))
    idx = {(r["model"], r["method"], r["element"], r["norm"], r["field"]): r for r in rows}
    columns = table_columns(_elements_of(rows))
    head = " | ".join(f"{e} {n.upper() if n == 'rms' else 'Max'} {'Vx' if f == 'vx' else 'σxy'}"
                      for e, n, f in columns)
    lines = [f"# {title}", ""]
    if note:
        lines += [note, ""]
    lines += [f"| model | method | {head} |", "|---|---|" + "---|" * len(columns)]
    for model in models:
        for method in _methods_of(rows):
            cells = []
            for e, n, f in columns:
                r = idx.get((model, method, e, n, f))
                if r is None:
                    cells.append("–")
                elif with_paper and r["paper_rate"] is not None:
                    mark = "" if r["difference"] is None or abs(r["difference"]) <= 0.2 else " *"
                    cells.append(f"{_f(r['rate']) or '–'} / {_f(r['paper_rate'])}{mark}")
                else:
                    cells.append(_f(r["rate"]) or "–")
            lines.append(f"| {model} | {method} | " + " | ".join(cells) + " |")
    if with_paper:
        lines += ["", "`*`: differs from the paper by more than 0.2."]
    with atomic_open(out / f"{name}.md") as fh:
        fh.write("\n".join(lines) + "\n")


#: The measures beside the standard one in runs.csv: the bands away from the interface and the per-side measure.
EXTRA_MEASURES = [(m, norm, f) for m in ("band_1h", "band_2h", "per_side") for norm in ("rms", "max_normalised")
                  for f in ("vx", "sxy")]

#: The norms of rates.csv: the standard measure's, and the same over the bands and per side.
RATE_NORMS = ("rms", "max", "band_1h.rms", "band_1h.max", "band_2h.rms", "band_2h.max", "per_side.rms",
              "per_side.max")


def write_runs_csv(summaries, path) -> None:
    """Every run's parameters and errors, one row each."""
    from ..measures.errors import FIELDS

    cols = ["model", "element", "n", "param", "interface", "viscosity", "recovery", "ppc", "layout", "seed",
            "n_dofs", "n_mixed_cells", "div_residual"]
    err_cols = [f"{norm}_{f}" for norm in ("rms", "max", "max_normalised") for f in FIELDS]
    with atomic_open(path, newline="") as fh:
        w = csv.writer(fh)
        w.writerow(cols + err_cols + ["seconds", "converged", "failure", "viscosity_used", "fit_vertices_moved",
                                      "fit_cut_cells", "fit_fallback", "error_measure"]
                   + [f"{m}_{norm}_{f}" for m, norm, f in EXTRA_MEASURES]
                   + ["interface_error_max_cells", "interface_error_rms_cells"])
        for s in sorted(summaries, key=lambda s: (s["model"], s["element"], s["viscosity"], s["recovery"], s["n"])):
            param = next((s[k] for k in ("alpha", "beta", "gamma", "delta") if k in s), None)
            row = [s.get(c) if c != "param" else param for c in cols]
            e = s.get("errors") or {}
            row += [(e.get(norm) or {}).get(f) for norm in ("rms", "max", "max_normalised") for f in FIELDS]
            row.append(s["timings"]["total"])
            fit = s.get("fit") or {}
            row += [s.get("converged", True), s.get("failure"), s.get("viscosity_used", s["viscosity"]),
                    fit.get("vertices_moved"), fit.get("cut_cells"), fit.get("fallback"),
                    s.get("error_measure", "standard")]
            row += [((e.get(m) or {}).get(norm) or {}).get(f) for m, norm, f in EXTRA_MEASURES]
            ie = s.get("interface_error") or {}
            row += [ie.get("max_cells"), ie.get("rms_cells")]
            w.writerow(["" if v is None else v for v in row])
