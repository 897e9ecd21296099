"""The ``picfem`` command."""

from __future__ import annotations

import argparse
import json
import logging
import math
import os
import sys

__all__ = ["main"]


def _json_default(o):
    import numpy as np

    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"cannot serialise {type(o).__name__}")


def _clean(o):
    """NaN and infinity become null so the output is strict JSON."""
    if isinstance(o, float) and not math.isfinite(o):
        return None
    if isinstance(o, dict):
        return {k: _clean(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_clean(v) for v in o]
    return o


def dumps(obj) -> str:
    return json.dumps(_clean(obj), default=_json_default, indent=2)


def _whole(text, least: int):
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if v < least:
        raise argparse.ArgumentTypeError(f"expected a whole number >= {least}, got {text!r}")
    return v


def _positive_int(text):
    return _whole(text, 1)


def _seed(text):
    return _whole(text, 0)


def _mesh_size(text):
    if "x" in text.lower():
        return text
    return _positive_int(text)


def _particle_args(args) -> dict:
    """``ppc``, ``layout``, ``seed`` with their defaults; a warning where they are given to a scheme without particles."""
    from .viscosity import resolve_scheme

    given = [f"--{k}" for k in ("ppc", "layout", "seed") if getattr(args, k) is not None]
    spec, _ = resolve_scheme(args.viscosity)
    if given and not spec.needs_particles:
        logging.getLogger("picfem").warning("%s ignored: the %r scheme uses no particles", ", ".join(given),
                                            args.viscosity)
    return {"ppc": 32 if args.ppc is None else args.ppc, "layout": args.layout or "spacefiller",
            "seed": 0 if args.seed is None else args.seed}


def _scheme_options(args) -> dict:
    opts = {}
    for item in getattr(args, "scheme_option", None) or []:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise ValueError(f"--scheme-option takes KEY=VALUE, got {item!r}")
        opts[key.strip()] = value.strip()
    return opts


def _model_options(args) -> dict:
    """The model's own options from the command line, as its registry entry names them (``ModelSpec.options``).

    An option that another model takes but this one does not is an error naming the models it applies to.
    """
    from .models.base import MODELS, get_model

    spec = get_model(args.model)
    takers: dict = {}
    for other in MODELS.values():
        for dest in other.options:
            takers.setdefault(dest, []).append(other.name)
    opts: dict = {}
    for dest, models in takers.items():
        value = getattr(args, dest, None)
        if value is None or value is False:
            continue
        if dest not in spec.options:
            flag = "--" + dest.replace("_", "-")
            raise ValueError(f"{flag} applies to the {', '.join(models)} model{'s' if len(models) > 1 else ''} only")
        outer, _, inner = spec.options[dest].partition(".")
        if inner:
            opts.setdefault(outer, {})[inner] = value
        else:
            opts[outer] = value
    return opts


def _add_model_args(p: argparse.ArgumentParser) -> None:
    """The model, its element and mesh size, its ensemble parameter and its own options."""
    from .models import model_names

    p.add_argument("model", help=f"one of: {', '.join(model_names())}")
    p.add_argument("--element", default="Q1",
                   help="Q1 (bilinear velocity, dQ0 pressure), Q2 (biquadratic, dPc1) or Q2-Q1 (Taylor-Hood: "
                        "biquadratic, continuous bilinear pressure); default Q1")
    p.add_argument("--n", type=_mesh_size, default=None,
                   help="cells per side (default 33 for Q1, 17 for Q2 and Q2-Q1), or NXxNY for the models with a "
                        "rectangular box: shear-zone (default 300x150), fault-network (400x200), geometry (64x64), "
                        "laminate (160x40), rayleigh-taylor (64x70)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--alpha", type=float, help="simple-shear: interface height in the middle row, in cell heights")
    g.add_argument("--beta", type=float, help="simple-shear-distorted: distortion amplitude in cell heights")
    g.add_argument("--gamma", type=float, help="solcx: interface position in the middle column, in cell widths")
    g.add_argument("--delta", type=float,
                   help="inclusion: the disc's centre at ((delta - 0.5) dx, (delta - 0.5) dy), in (0, 1)")
    p.add_argument("--contrast", type=float, default=None,
                   help="inclusion: the disc's viscosity over the matrix's (default 1e3; inclusion-weak 1e-3)")
    p.add_argument("--solkz-B", dest="solkz_B", type=float, default=None,
                   help="solkz: viscosity exp(2 B y) (default 0.5 ln 1e6, ASPECT's; Underworld2's is ln 10)")
    p.add_argument("--solkz-kz", dest="solkz_kz", type=float, default=None,
                   help="solkz: wave number of the forcing in y (default 2; Underworld2's 2 pi)")
    p.add_argument("--interface", type=float, default=None,
                   help="the interface position itself (y_i or x_c), overriding alpha/gamma")
    p.add_argument("--reference", action="store_true",
                   help="shear-zone: the reference mesh, aligned with the weak zone and refined across it")
    p.add_argument("--faults", default=None,
                   help="fault-network: GeoJSON file of fault traces (default: San Andreas and Garlock, shipped)")
    p.add_argument("--geometry", default=None,
                   help="geometry: GeoJSON FeatureCollection of Polygons, each with a 'viscosity' (and 'density')")
    p.add_argument("--angle", type=float, default=None, help="laminate: the layers' angle to x in degrees (default 10)")
    p.add_argument("--offsets", type=_float_list, default=None, metavar="S1,S2,...",
                   help="laminate: the interfaces' distances from the box's centre along the layers' normal "
                        "(default -0.0065,0.0065: the paper's zone)")
    p.add_argument("--viscosities", type=_float_list, default=None, metavar="ETA0,ETA1,...",
                   help="laminate: the layers' viscosities from below, one more than --offsets (default 1,1e-4,1)")
    p.add_argument("--box", type=_float_list, default=None, metavar="XMIN,XMAX,YMIN,YMAX",
                   help="geometry: the box (default: the file's 'box' property)")
    p.add_argument("--background", type=float, default=None,
                   help="geometry: viscosity outside the polygons (default: the file's 'background', else 1)")
    for side in ("left", "right", "bottom", "top"):
        p.add_argument(f"--bc-{side}", default=None, metavar="SPEC",
                       help=f"geometry: {side} side: free-slip (default), no-slip, or vx=V,vy=V with V a number or "
                            "linear:A:B" if side == "left" else f"geometry: {side} side, as --bc-left")
    p.add_argument("--gravity", type=_float_list, default=None, metavar="GX,GY",
                   help="geometry: gravity for the densities, e.g. 0,-10")


def _add_run_args(p: argparse.ArgumentParser) -> None:
    """A model's options (:func:`_add_model_args`) and a run's: scheme, recovery, particles, solver, output."""
    _add_model_args(p)
    from .viscosity import SCHEMES

    p.add_argument("--viscosity", default="exact",
                   help="pre-processing scheme (default exact): " + "; ".join(
                       f"{name}: {spec.description}" for name, spec in SCHEMES.items())
                   + " (d > 0, in element sizes); picfem schemes lists them")
    p.add_argument("--averaging", default="none",
                   help="cell-wise averaging of the scheme's quadrature-point viscosity, as ASPECT's material "
                        "averaging: none, arithmetic, harmonic, geometric, pick-largest, project-q1; default none")
    p.add_argument("--pressure-normalisation", dest="pressure_normalisation", default=None,
                   help="where the model fixes the pressure up to a constant only: volume (zero mean, the default) "
                        "or surface (zero mean on the top boundary, ASPECT's default)")
    p.add_argument("--recovery", default="nodal",
                   help="stress recovery: nodal, l2, spr, sides (nodal averaging per material side: two-valued on "
                        "the interface), none; default nodal")
    p.add_argument("--scheme-option", action="append", default=[], metavar="KEY=VALUE",
                   help="an option of the viscosity scheme, repeatable: integral=particles (Node: eq. 18 as a sum "
                        "over particles), weighting=particles (Element: weight by particle counts), sigma=S (Fitted: "
                        "its smoothing width in cells)")
    p.add_argument("--ppc", type=_positive_int, default=None, help="particles per cell (default 32)")
    p.add_argument("--layout", default=None,
                   help="particle layout: spacefiller (one Sobol sequence continued from cell to cell with random "
                        "skips, as Underworld2's), spacefiller-net (the same Sobol net in every cell), random, "
                        "regular; default spacefiller")
    p.add_argument("--seed", type=_seed, default=None,
                   help="seeds the space filler's skips and the random layout, a whole number >= 0 (default 0)")
    p.add_argument("--quadrature", type=_positive_int, default=None,
                   help="Gauss points per axis (default 3 Q1, 5 Q2 and Q2-Q1)")
    p.add_argument("--solver", default="auto", help="linear solver: auto, pardiso, cholmod, superlu")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of a summary")
    p.add_argument("--out", default=None, help="write the fields of the run (XDMF/HDF5 for ParaView) to this folder")
    p.add_argument("--force", action="store_true",
                   help="run even where the estimated peak memory exceeds the memory available")


def _param_of(args):
    """The ensemble parameter's value given on the command line (``None``: none given); one that the model
    does not take is an error naming the one it does."""
    from .models import get_model

    for name in ("alpha", "beta", "gamma", "delta"):
        v = getattr(args, name, None)
        if v is not None:
            spec = get_model(args.model)
            if name != spec.param:
                raise ValueError(f"--{name} does not apply to model {args.model!r}"
                                 + (f"; it takes --{spec.param}" if spec.param else ""))
            return v
    return None


def _fmt(v):
    return "-" if v is None else f"{v:.3e}"


def _summary_text(s: dict) -> str:
    params = " ".join(f"{k}={s[k]:g}" for k in ("alpha", "beta", "gamma", "delta", "contrast") if k in s)
    iface = "" if s.get("interface") is None else f" interface={s['interface']:.6g}"
    lines = [
        f"{s['model']}  {s['element']}  n={s['n']}  {params}{iface}",
        f"viscosity={s['viscosity']}"
        + (f"  averaging={s['averaging']}" if s.get("averaging", "none") != "none" else "")
        + f"  recovery={s['recovery']}  dofs={s['n_dofs']}  "
        f"div residual={s['div_residual']:.2e} ({s['solver_iterations']} iterations)",
    ]
    if s.get("n_particles") is not None:
        lines.append(f"particles={s['n_particles']} ({s['ppc']} per cell, {s['layout']}, seed {s['seed']})  "
                     f"mixed cells={s['n_mixed_cells']}")
    if s.get("fit"):
        f = s["fit"]
        if "fallback" in f:
            lines.append(f"{s['viscosity']} ran {s['viscosity_used']}: {f['fallback']}")
        else:
            lines.append(f"fitted mesh: {f['vertices_moved']} vertices moved, {f['cut_cells']} cells still cut")
    if s.get("cut"):
        c = s["cut"]
        lines.append(f"cut cells: {c['cut_cells']}, each material's piece with its own unknowns ({c['pieces']} "
                     f"pieces, {c['unknowns']} unknowns; {c['solver']}, {c['iterations']} iterations"
                     + (f"; {c['sub_squares']} x {c['sub_squares']} sub-squares per cell" if "sub_squares" in c else "")
                     + ")")
        if c.get("shapes") == "exact":
            lines.append("  cut along the model's exact shapes (exact_shapes=1), not the particles' reconstruction")
        if c.get("thin_materials"):
            lines.append(f"  material(s) {c['thin_materials']} thinner than the smoothing: reconstructed on "
                         f"{c['bins_per_cell']} x {c['bins_per_cell']} bins per cell, smoothed over "
                         f"{c.get('fine_smoothing')} of one")
    if s.get("interface_error"):
        ie = s["interface_error"]
        kind = ("exact" if s["cut"].get("shapes") == "exact" else "reconstructed") if s.get("cut") else "fitted"
        lines.append(f"{kind} interface off the true one by {ie['max_cells']:.3g} cells at most "
                     f"({ie['rms_cells']:.3g} RMS)")
    if s.get("ranges"):
        g = s["ranges"]
        lines.append(f"fields (model units): |v| <= {g['speed_max']:.4g}, p in [{g['pressure_min']:.4g}, "
                     f"{g['pressure_max']:.4g}], sigma_II <= {g['stress_II_max']:.4g}")
    if s.get("errors"):
        e = s["errors"]
        if s.get("error_measure") == "per-side":
            lines.append("errors measured per material side (each cell against its own material's exact solution)")
        lines.append(f"{'field':6s} {'rms':>10s} {'max':>10s} {'max/|exact|':>12s}   (standard: every point "
                     "against its true material)")
        for f in e["rms"]:
            lines.append(f"{f:6s} {_fmt(e['rms'][f]):>10s} {_fmt(e['max'][f]):>10s} {_fmt(e['max_normalised'][f]):>12s}")
        for key, what in (("band_1h", "farther than 1 cell from the interface"),
                          ("band_2h", "farther than 2 cells"), ("per_side", "per material side")):
            if e.get(key):
                b = e[key]
                lines.append(f"  {what}: rms sxy {_fmt(b['rms']['sxy'])}, max/|exact| sxy "
                             f"{_fmt(b['max_normalised']['sxy'])}")
        if e.get("aspect"):
            lines.append("ASPECT's norms: " + "  ".join(f"{k} {v:.6e}" for k, v in e["aspect"].items()))
    t = s["timings"]
    lines.append("timings [s]: " + "  ".join(f"{k} {v:.3f}" for k, v in t.items()))
    return "\n".join(lines)


def _run_from_args(args):
    """The run that the options of ``_add_run_args`` describe."""
    from .models import run_model

    value = _param_of(args)
    return run_model(
        args.model,
        element=args.element,
        n=args.n,
        param=value,
        interface=args.interface,
        viscosity=args.viscosity,
        recovery=args.recovery,
        **_particle_args(args),
        quadrature=args.quadrature,
        solver=args.solver,
        model_options=_model_options(args),
        scheme_options=_scheme_options(args),
        averaging=args.averaging,
        pressure_normalisation=args.pressure_normalisation,
        force=args.force,
    )


#: The exit status of a run that failed (a solve that did not converge, incompatible boundary data).
EXIT_FAILED = 3


def _report_failure(exc, args) -> int:
    """A failed run: one line on stderr, its report (``converged: false``) as JSON and in ``--out``."""
    summary = getattr(exc, "summary", None)
    if summary is not None:
        if getattr(args, "out", None):
            from .io import write_failed_run

            write_failed_run(summary, args.out)
        if getattr(args, "json", False):
            print(dumps(summary))
    print(f"picfem: run failed: {exc}", file=sys.stderr)
    return EXIT_FAILED


def cmd_run(args) -> int:
    from .models.run import FAILURES

    if args.out:
        from pathlib import Path

        from .io import check_out_dir

        out = check_out_dir(Path(args.out) / "reference" if args.reference else Path(args.out))
    try:
        result = _run_from_args(args)
    except FAILURES as exc:
        return _report_failure(exc, args)
    if args.out:
        from .io import write_run

        files = write_run(result, out)
        result.summary["files"] = [str(f) for f in files]
    print(dumps(result.summary) if args.json else _summary_text(result.summary))
    if args.out and not args.json:
        print(f"wrote {len(result.summary['files'])} files to {out}/")
    return 0


def cmd_evolve(args) -> int:
    from .evolve import EvolveSettings, evolve, first_peak

    value = _param_of(args)
    settings = EvolveSettings(t0=args.t0, t_end=args.t_end, steps=args.steps, courant=args.courant, dt=args.dt,
                              integrator=args.integrator, min_ppc=args.min_ppc, max_ppc=args.max_ppc,
                              every=args.every, checkpoint_every=args.checkpoint_every, max_dt=args.max_dt,
                              max_change=args.max_change)
    opts = _model_options(args)
    from .models.run import FAILURES

    try:
        res = evolve(args.model, element=args.element, n=args.n, param=value, model_options=opts,
                     viscosity=args.viscosity, recovery=args.recovery, **_particle_args(args), settings=settings, out=args.out, solver=args.solver,
                     density=args.density_scheme, averaging=args.averaging,
                     pressure_normalisation=args.pressure_normalisation, scheme_options=_scheme_options(args))
    except FAILURES as exc:
        print(f"picfem: evolve failed: {exc}", file=sys.stderr)
        return EXIT_FAILED
    h = res["history"]
    if not h:
        print(f"{res['model']}: nothing to do (the checkpoint in {args.out} is at the end already)")
        return 0
    peak_time, peak = first_peak([r["time"] for r in h], [r["vrms"] for r in h])
    areas = [k for k in h[0] if k.startswith("area_")]
    drift = {k: (h[-1][k] - h[0][k]) / h[0][k] if h[0][k] else 0.0 for k in areas}
    summary = {"model": res["model"], "steps": len(h), "time": h[-1]["time"] + h[-1]["dt"],
               "first_vrms_peak": peak, "first_vrms_peak_time": peak_time,
               "area_drift": drift, "particles_added": sum(r["added"] for r in h),
               "particles_removed": sum(r["removed"] for r in h), "clamped": sum(r["clamped"] for r in h),
               "particle_share_of_step_time": sum(r["particle_seconds"] for r in h) / sum(r["step_seconds"] for r in h),
               "resumed_from_step": res["resumed_from"], "seconds": res["seconds"], "out": res["out"]}
    print(dumps(summary) if args.json else "\n".join(f"{k}: {val}" for k, val in summary.items()))
    return 0


def cmd_schemes(args) -> int:
    from .recovery import recovery_names
    from .viscosity import SCHEMES

    print("viscosity schemes (--viscosity):")
    for name, spec in SCHEMES.items():
        print(f"  {name:14s} {spec.description}")
    print("stress recovery (--recovery): " + ", ".join(recovery_names()))
    return 0


def _csv_list(text):
    return [t.strip() for t in text.split(",") if t.strip()]


def _int_list(text):
    try:
        return [int(t) for t in _csv_list(text)]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected whole numbers separated by commas, got {text!r}") from None


def _float_list(text):
    try:
        return [float(t) for t in _csv_list(text)]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected numbers separated by commas, got {text!r}") from None


def _add_study_args(p):
    p.add_argument("--out", default="results", help="output folder (default results/)")
    p.add_argument("--store", default=None, help="result store (SQLite; default OUT/picfem.sqlite)")
    p.add_argument("--workers", type=_positive_int, default=None, help="local worker processes (default: cores)")
    p.add_argument("--dask-scheduler", default=None, help="send the runs to this Dask distributed scheduler")
    p.add_argument("--quick", action="store_true",
                   help="fewer ensemble members and the three smallest N (a quick check, about a minute)")
    p.add_argument("--n-list", type=_int_list, default=None, help="mesh sizes N, e.g. 15,33,75")
    p.add_argument("--params", type=_float_list, default=None, help="ensemble members (alpha, beta or gamma)")
    p.add_argument("--layout", default="spacefiller",
                   help="particle layout: spacefiller, spacefiller-net, random, regular (default spacefiller)")
    p.add_argument("--no-figures", action="store_true", help="skip the figures")
    p.add_argument("--force", action="store_true",
                   help="run even where the estimated peak memory of the workers exceeds the memory available")
    p.add_argument("--allow-fallback", action="store_true",
                   help="keep in the tables the runs whose scheme ran another in its place (Fitted that ran Direct); "
                        "they are counted per row in rates.csv. Without it they are listed, left out, and the study "
                        "exits with status 3")
    p.add_argument("--limit", type=_positive_int, default=None, help=argparse.SUPPRESS)


def _open_store(args):
    from pathlib import Path

    from .analysis.store import STORE_NAME, ResultStore

    return ResultStore(args.store or Path(args.out) / STORE_NAME)


def _run_study(args, cases, *, desc, table_a1=False, beyond=False, note="", out_dir=None):
    from . import __version__
    from .analysis.report import write_study_outputs
    from .analysis.study import run_cases

    with _open_store(args) as store:
        counts = run_cases(cases, store, workers=args.workers, dask_scheduler=args.dask_scheduler, desc=desc,
                           limit=args.limit, force=args.force)
        summaries = store.summaries_for(cases, __version__)
    from .analysis.study import failed, fallen_back

    print(f"{desc}: {counts['total']} runs, {counts['skipped']} already in the store, {counts['ran']} run now")
    if len(summaries) < counts["total"]:
        print(f"{counts['total'] - len(summaries)} runs still to do: run the same command again to resume")
    failures = failed(summaries)
    fallbacks = fallen_back(summaries)
    allow = getattr(args, "allow_fallback", False)
    if fallbacks:
        how = "kept in the tables (--allow-fallback; rates.csv counts them per row)" if allow else \
            "left out of every table; --allow-fallback keeps them"
        print(f"{len(fallbacks)} runs ran another scheme than the one asked for, {how}:", file=sys.stderr)
        for f in fallbacks[:10]:
            print(f"  {f['model']} {f['element']} N={f['n']} {f['viscosity']} ran {f['viscosity_used']}: "
                  f"{f['fit']['fallback']}", file=sys.stderr)
        if len(fallbacks) > 10:
            print(f"  ... and {len(fallbacks) - 10} more", file=sys.stderr)
    if failures:
        print(f"{len(failures)} runs failed and are left out of every table (runs.csv lists them, "
              "converged = False):", file=sys.stderr)
        for f in failures[:10]:
            param = next((f"{k} {f[k]}" for k in ("alpha", "beta", "gamma", "delta") if k in f), "")
            print(f"  {f['model']} {f['element']} N={f['n']} {param} {f['viscosity']} {f['recovery']}: "
                  f"{f['failure']}", file=sys.stderr)
        if len(failures) > 10:
            print(f"  ... and {len(failures) - 10} more", file=sys.stderr)
    import os
    from pathlib import Path

    out_dir = Path(out_dir or args.out)
    files = write_study_outputs(summaries, out_dir, table_a1=table_a1, beyond=beyond, figures=not args.no_figures,
                                note=note, workers=args.workers or os.cpu_count() or 1, allow_fallback=allow)
    print(f"wrote {len(files)} files to {out_dir}/")
    return EXIT_FAILED if failures or (fallbacks and not allow) else 0


QUICK_NOTE = ("--quick: reduced ensembles (alpha, gamma and delta in 0.1, 0.5, 0.9; beta in 0.3, 0.8) and the three "
              "smallest N (Q1 15, 33, 75; Q2 and Q2-Q1 7, 17, 37); rates are indicative only.")


def cmd_study_table(args) -> int:
    from .analysis.study import table_a1_cases

    cases = table_a1_cases(quick=args.quick, models=args.models, elements=args.elements, methods=args.methods,
                           recovery=args.recovery, ppc=args.ppc, layout=args.layout, n_values=args.n_list,
                           params=args.params, averaging=args.averaging)
    if args.quick:
        print(QUICK_NOTE)
    return _run_study(args, cases, desc="table-a1", table_a1=True, note=QUICK_NOTE if args.quick else "")


def cmd_study_beyond(args) -> int:
    from .analysis.study import beyond_cases

    cases = beyond_cases(quick=args.quick, elements=args.elements, methods=args.methods, recovery=args.recovery,
                         ppc=args.ppc, layout=args.layout, n_values=args.n_list, averaging=args.averaging)
    if args.quick:
        print(QUICK_NOTE)
    return _run_study(args, cases, desc="beyond", beyond=True, note=QUICK_NOTE if args.quick else "")


def cmd_study_convergence(args) -> int:
    from .analysis.study import convergence_cases

    cases = []
    for v in args.viscosity:
        for r in args.recovery:
            for ppc in args.ppc:
                cases += convergence_cases(args.model, element=args.element, viscosity=v, recovery=r, ppc=ppc,
                                           layout=args.layout, n_values=args.n_list, params=args.params,
                                           quick=args.quick, averaging=args.averaging)
    if args.quick:
        print(QUICK_NOTE)
    return _run_study(args, cases, desc=f"convergence {args.model}")


NAMED_STUDIES = {
    "direct-recovery": ("Direct with nodal averaging (Direct0) and L2 projection (Direct1), 32 and 128 particles "
                        "per cell (paper Fig. 3c-d)",
                        [("simple-shear", "Q1", "Direct", r, ppc) for r in ("nodal", "l2") for ppc in (32, 128)]),
    "spr": ("Gauss-Hm2 with SPR against nodal averaging, every model (paper Fig. 6d, 10b)",
            [(m, "Q1", "Gauss-Hm2", r, 32) for m in ("simple-shear", "simple-shear-distorted", "solcx")
             for r in ("nodal", "spr")]),
}


def cmd_study_named(args) -> int:
    from .analysis.study import convergence_cases

    _, spec = NAMED_STUDIES[args.study]
    cases = []
    for model, element, v, r, ppc in spec:
        cases += convergence_cases(model, element=element, viscosity=v, recovery=r, ppc=ppc, layout=args.layout,
                                   n_values=args.n_list, params=args.params, quick=args.quick)
    if args.quick:
        print(QUICK_NOTE)
    # outputs in a folder of their own, the store shared with the other studies
    from pathlib import Path

    return _run_study(args, cases, desc=args.study, out_dir=Path(args.out) / args.study)


def cmd_plot_convergence(args) -> int:
    from pathlib import Path

    from .analysis.store import STORE_NAME, ResultStore
    from .plot.convergence import plot_convergence

    path = Path(args.store or Path(args.results) / STORE_NAME)
    if not path.exists():
        raise FileNotFoundError(f"no result store at {path}; run a study first or pass --store")
    with ResultStore(path) as store:
        summaries = store.summaries()
    if args.methods:
        summaries = [s for s in summaries if s["viscosity"] in args.methods]
    stem = args.output or Path(args.results) / "figures" / f"convergence_{args.model}_{args.element}_{args.norm}"
    files = plot_convergence(summaries, stem, model=args.model, element=args.element, fields=args.fields,
                             norm=args.norm)
    print("wrote " + ", ".join(str(f) for f in files))
    return 0


def cmd_plot_error_map(args) -> int:
    from pathlib import Path

    from .plot.error_map import plot_error_map

    result = _run_from_args(args)
    stem = args.output or Path("results") / "figures" / (
        f"error_map_{args.model}_{args.element}_{result.summary['n']}_{args.viscosity}_{args.recovery}")
    files = plot_error_map(result, stem, fields=args.field, strain_rates=args.strain_rates)
    print("wrote " + ", ".join(str(f) for f in files))
    return 0


def cmd_compare(args) -> int:
    from pathlib import Path

    from .analysis.compare import compare_and_plot, find_runs, load_run

    ref_path = Path(args.reference)
    if (ref_path / "reference.json").exists():  # a body-fitted reference (picfem reference)
        from .reference import load_reference

        reference = load_reference(ref_path)
    else:
        if ref_path.is_dir():
            refs = find_runs(ref_path)
            if len(refs) != 1:
                raise ValueError(f"{ref_path} holds {len(refs)} runs; name the reference's .json file instead")
            ref_path = refs[0]
        reference = load_run(ref_path)
    tests = find_runs(args.results)
    tests = [t for t in tests if t.resolve() != ref_path.resolve()]
    if not tests:
        raise ValueError(f"no runs (.json with .xdmf) in {args.results}")
    out = Path(args.out) if args.out else Path(args.results) / "compare"
    results = []
    for path in tests:
        test = load_run(path)
        res, _ = compare_and_plot(test, reference, out, tip_radius=args.tip_radius, figures=not args.no_figures)
        results.append(res)
    if args.json:
        print(dumps(results[0] if len(results) == 1 else {"runs": results}))
    else:
        for r in results:
            d = r["difference"]
            print(f"{r['run']}: difference from {r['reference']} (MPa)")
            if r.get("reference_uncertainty"):
                u = r["reference_uncertainty"]
                print(f"  reference uncertainty    sxy {_num(u['sxy'])}  sII {_num(u['sII'])}")
            for k in ("rms", "p50", "p99", "max", "rms_away_from_tips", "rms_away_from_tips_and_corners",
                      "n_nodes_above_threshold"):
                print(f"  {k:30s} sxy {_num(d[k]['sxy'])}  sII {_num(d[k]['sII'])}")
        if not args.no_figures:
            print(f"maps and histograms in {out}/")
    return 0


def _num(v):
    return "-" if v is None else (f"{v}" if isinstance(v, int) else f"{v:.3f}")


def cmd_study_reference(args) -> int:
    from .analysis.reference_study import run_reference_study

    opts = {"faults": args.faults} if getattr(args, "faults", None) else {}
    summary = run_reference_study(args.study, args.out, quick=args.quick, model_options=opts,
                                  tip_radius=args.tip_radius, figures=not args.no_figures,
                                  body_fitted=not args.paper_reference)
    from pathlib import Path

    print((Path(args.out) / "comparison.md").read_text())
    print(f"wrote {len(summary['files'])} files to {args.out}/")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The ``picfem`` command's parser: ``run``, ``evolve``, ``schemes``, ``study``, ``compare`` and ``plot``."""
    from . import __version__

    parser = argparse.ArgumentParser(
        prog="picfem",
        description="Particle-in-cell finite element Stokes models and stress recovery (Yang, Moresi & Mansour).",
    )
    parser.add_argument("--version", action="version", version=f"picfem {__version__}")
    parser.add_argument("-v", "--verbose", action="count", default=0, help="log more (-v info, -vv debug)")
    sub = parser.add_subparsers(dest="command", required=True)
    _add_run_parser(sub)
    _add_evolve_parser(sub)
    p = sub.add_parser("schemes", help="list the viscosity and stress-recovery schemes")
    p.set_defaults(func=cmd_schemes)
    _add_study_parsers(sub)
    _add_compare_parser(sub)
    _add_reference_parser(sub)
    _add_plot_parsers(sub)
    return parser


def _add_run_parser(sub) -> None:
    p = sub.add_parser("run", help="run one model and report its errors")
    _add_run_args(p)
    p.set_defaults(func=cmd_run)


def _add_evolve_parser(sub) -> None:
    p = sub.add_parser("evolve", help="run a model forward in time: advect particles, buoyancy, checkpoints")
    _add_run_args(p)
    p.set_defaults(viscosity="Direct")
    p.add_argument("--t0", type=float, default=0.0, help="start time (default 0)")
    p.add_argument("--t-end", type=float, default=None, help="end time")
    p.add_argument("--steps", type=_positive_int, default=None, help="number of steps (instead of, or with, --t-end)")
    p.add_argument("--courant", type=float, default=0.5,
                   help="time step = courant * smallest cell size / max |v| (default 0.5)")
    p.add_argument("--dt", type=float, default=None, help="a fixed time step instead")
    p.add_argument("--max-dt", type=float, default=None, help="an upper bound on the Courant time step")
    p.add_argument("--max-change", type=float, default=None,
                   help="an upper bound on vrms's relative change over a step, at its rate over the last 5 steps "
                        "(the first step takes a tenth of the Courant step, a step at most twice the last); "
                        "default: none")
    p.add_argument("--integrator", default="rk2", help="rk2 (midpoint, default) or rk4")
    p.add_argument("--min-ppc", type=int, default=None, help="fewest particles per cell (default ppc / 2)")
    p.add_argument("--max-ppc", type=int, default=None, help="most particles per cell (default 2 ppc)")
    p.add_argument("--every", type=_positive_int, default=10, help="write fields every K steps (default 10)")
    p.add_argument("--checkpoint-every", type=_positive_int, default=10,
                   help="write a checkpoint every K steps (default 10); the same command resumes from it")
    p.add_argument("--density-scheme", default="Direct",
                   help="how particle densities reach the quadrature points: Direct (default) or any particle scheme")
    p.add_argument("--viscosity-ratio", type=float, default=None,
                   help="rayleigh-taylor: the upper layer's viscosity over the lower's (default 1)")
    p.set_defaults(func=cmd_evolve)


def _add_table_args(p, *, recovery_help: str) -> None:
    """The options table-a1 and beyond share, besides the study's own."""
    p.add_argument("--elements", type=_csv_list, default=None,
                   help="element pairs, comma-separated: Q1, Q2, Q2-Q1 (default Q1,Q2, the paper's)")
    p.add_argument("--averaging", default="none",
                   help="cell-wise viscosity averaging applied to every method (default none; see picfem run --help)")
    p.add_argument("--methods", type=_csv_list, default=None, help="viscosity schemes (default: the 11 of Table A1)")
    p.add_argument("--recovery", default="nodal", help=recovery_help)
    p.add_argument("--ppc", type=_positive_int, default=32, help="particles per cell (default 32)")


def _add_study_parsers(sub) -> None:
    study = sub.add_parser("study", help="ensemble convergence studies (resumable, parallel)")
    ssub = study.add_subparsers(dest="study", required=True)
    p = ssub.add_parser("table-a1", help="the paper's Table A1: every model, element and method")
    _add_study_args(p)
    p.add_argument("--models", type=_csv_list, default=None, help="models, comma-separated (default: all three)")
    _add_table_args(p, recovery_help="stress recovery (default nodal, as in Table A1)")
    p.set_defaults(func=cmd_study_table)
    p = ssub.add_parser("beyond", help="Table A1's methods on the strong and weak inclusion and SolKz")
    _add_study_args(p)
    _add_table_args(p, recovery_help="stress recovery (default nodal)")
    p.set_defaults(func=cmd_study_beyond)
    p = ssub.add_parser("convergence", help="one model's convergence for chosen schemes")
    p.add_argument("model")
    p.add_argument("--element", default="Q1")
    p.add_argument("--viscosity", type=_csv_list, default=["Direct"], help="schemes, comma-separated")
    p.add_argument("--recovery", type=_csv_list, default=["nodal"], help="recoveries, comma-separated")
    p.add_argument("--ppc", type=_int_list, default=[32], help="particles per cell, comma-separated")
    p.add_argument("--averaging", default="none", help="cell-wise viscosity averaging (default none)")
    _add_study_args(p)
    p.set_defaults(func=cmd_study_convergence)
    for name, (text, _) in NAMED_STUDIES.items():
        p = ssub.add_parser(name, help=text)
        _add_study_args(p)
        p.set_defaults(func=cmd_study_named)
    for name, text in (("fault-network", "Direct, Node, Element, Gauss-Hm2, Fitted, Cut at 400x200 and Direct at "
                                          "800x400 and the paper's 1600x800 reference against a body-fitted "
                                          "reference (paper Fig. 17)"),
                       ("shear-zone", "Direct, Node, Element, Gauss-Hm2, Fitted, Cut and the paper's aligned, refined "
                                      "reference against a body-fitted reference (paper Fig. 16)")):
        p = ssub.add_parser(name, help=text)
        p.add_argument("--out", default=f"results/{name}", help=f"output folder (default results/{name})")
        p.add_argument("--quick", action="store_true", help="every mesh halved in each direction")
        p.add_argument("--tip-radius", type=float, default=None,
                       help="km around fault tips (and the box's corners) left out of the 'away from tips' (and "
                            "'away from tips and corners') figures (default 10 cells)")
        p.add_argument("--no-figures", action="store_true")
        p.add_argument("--paper-reference", action="store_true",
                       help="compare with the paper's reference run instead of the body-fitted reference (built "
                            "in OUT/body-fitted by default, 3 levels; 2 with --quick)")
        if name == "fault-network":
            p.add_argument("--faults", default=None, help="GeoJSON fault traces (default: the shipped example)")
        p.set_defaults(func=cmd_study_reference)


def cmd_plot_fields(args) -> int:
    from .plot.fields import field_ranges, find_field_files, plot_fields, read_fields

    files = find_field_files(args.run)
    if args.output and len(files) > 1:
        raise ValueError(f"--output names one figure, but {args.run} holds {len(files)} runs; name one run's file")
    for xdmf in files:
        fields = read_fields(xdmf)
        written = plot_fields(xdmf, args.output, fields=fields)
        ranges = field_ranges(fields)
        print(f"{xdmf.stem}: " + ", ".join(f"{k} [{lo:.4g}, {hi:.4g}]" for k, (lo, hi) in ranges.items()))
        print("  wrote " + ", ".join(str(w) for w in written))
    return 0


def _add_reference_parser(sub) -> None:
    p = sub.add_parser("reference", help="a converged reference on body-fitted meshes (Gmsh, scikit-fem): fields and "
                                         "its convergence record")
    _add_model_args(p)
    p.add_argument("--out", required=True, help="folder for reference.json and every level's fields (XDMF/HDF5)")
    p.add_argument("--levels", type=_positive_int, default=3,
                   help="refinements, every element size halved from one to the next (default 3, at least 2)")
    p.add_argument("--h-interface", type=float, default=None,
                   help="the coarsest level's element size on the interfaces (default: half the thinnest feature)")
    p.add_argument("--h-far", type=float, default=None,
                   help="the coarsest level's largest element size (default: a 50th of the box's longer side)")
    p.add_argument("--h-tip", type=float, default=None,
                   help="the coarsest level's size at tips and sharp corners (default: an 8th of --h-interface)")
    p.add_argument("--grading", type=float, default=None,
                   help="the coarsest level's growth of the size per unit distance from an interface (default 0.5)")
    p.add_argument("--tip-radius", type=float, default=None,
                   help="sample points this close to a tip count as 'at the tips' (default 10 cells of the model's "
                        "mesh)")
    p.add_argument("--solver", default="auto", help="linear solver: auto, pardiso, superlu")
    p.add_argument("--json", action="store_true", help="print the record as one JSON object")
    p.add_argument("--force", action="store_true",
                   help="run even where the estimated peak memory exceeds the memory available")
    p.set_defaults(func=cmd_reference)


def cmd_reference(args) -> int:
    import dataclasses

    from .models.run import build_problem
    from .reference import build_reference, default_sizes

    value = _param_of(args)
    problem = build_problem(args.model, element=args.element, n=args.n, param=value, interface=args.interface,
                            **_model_options(args))
    sizes = default_sizes(problem)
    given = {k: getattr(args, k) for k in ("h_interface", "h_far", "h_tip", "grading") if getattr(args, k) is not None}
    for k, v in given.items():
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f"--{k.replace('_', '-')} must be positive, got {v!r}")
    if "h_interface" in given and "h_tip" not in given:
        given["h_tip"] = given["h_interface"] / 8.0
    sizes = dataclasses.replace(sizes, **given)
    summary = build_reference(problem, args.out, levels=args.levels, sizes=sizes, tip_radius=args.tip_radius,
                              solver=args.solver, force=args.force, progress=not args.json and sys.stderr.isatty())
    if args.json:
        print(dumps(summary))
        return 0
    unit = summary["units"] or "model units"
    print(f"{summary['model']}: body-fitted reference, {len(summary['levels'])} levels "
          f"(sample points {summary['n_sample_points']}, {summary['n_at_tips']} within {summary['tip_radius']:g} "
          "of a tip)")
    print(f"{'level':>5s} {'triangles':>10s} {'unknowns':>10s} {'seconds':>8s}   RMS difference from the next level "
          f"away from the tips ({unit}): sxy, sII")
    for rec, c in zip(summary["levels"], summary["convergence"]):
        d = c["rms_diff"]
        diff = "-" if d is None else f"{d['sxy']:.4g}, {d['sII']:.4g}"
        print(f"{rec['level']:5d} {rec['n_elements']:10d} {rec['n_unknowns']:10d} {rec['seconds']:8.1f}   {diff}")
    state = {True: "converged", False: "NOT converged (the differences do not shrink)",
             None: "two levels: their difference, but no trend (three or more show convergence)"}
    print(state[summary["converged"]] +
          f"; uncertainty (two finest levels): sxy {summary['uncertainty']['sxy']:.4g}, "
          f"sII {summary['uncertainty']['sII']:.4g} {unit}")
    if summary.get("errors"):
        e = summary["errors"]
        print("against the exact solution (finest level): " + ", ".join(
            f"max/|exact| {f} {_fmt(e['max_normalised'][f])}" for f in ("vx", "vy", "sxy")))
    print(f"wrote {args.out}/reference.json and level_*.xdmf")
    return EXIT_FAILED if summary["converged"] is False else 0


def _add_compare_parser(sub) -> None:
    p = sub.add_parser("compare", help="differences of runs from a reference run (maps, histograms, numbers)")
    p.add_argument("results", help="folder of runs written by 'picfem run ... --out'")
    p.add_argument("--reference", required=True,
                   help="a body-fitted reference's folder (picfem reference --out), a folder of one run, or a run's "
                        ".json file")
    p.add_argument("--out", default=None, help="figures folder (default RESULTS/compare)")
    p.add_argument("--tip-radius", type=float, default=None,
                   help="leave nodes this close (model units) to a fault tip out of rms_away_from_tips, and "
                        "to a tip or a corner of the box out of rms_away_from_tips_and_corners")
    p.add_argument("--json", action="store_true")
    p.add_argument("--no-figures", action="store_true")
    p.set_defaults(func=cmd_compare)


def _add_plot_parsers(sub) -> None:
    plot = sub.add_parser("plot", help="figures from a result store or a single run")
    psub = plot.add_subparsers(dest="plot", required=True)
    p = psub.add_parser("convergence", help="mean error against h with ensemble ranges (Fig. 3-5 style)")
    p.add_argument("results", help="a study's output folder (holding picfem.sqlite)")
    p.add_argument("--store", default=None)
    p.add_argument("--model", required=True)
    p.add_argument("--element", default="Q1")
    p.add_argument("--norm", default="rms", choices=["rms", "max", "max_normalised"])
    p.add_argument("--fields", type=_csv_list, default=["vx", "sxy"])
    p.add_argument("--methods", type=_csv_list, default=None)
    p.add_argument("--output", default=None, help="file stem (.png and .svg are written)")
    p.set_defaults(func=cmd_plot_convergence)
    p = psub.add_parser("error-map", help="normalised error over the domain of one run (Fig. 2, 6, 13 style)")
    _add_run_args(p)
    p.add_argument("--field", type=_csv_list, default=["sxy"], help="sxx, syy, sxy, p, v (comma-separated)")
    p.add_argument("--strain-rates", action="store_true", help="add the exact strain-rate components (Fig. 13)")
    p.add_argument("--output", default=None, help="file stem (.png and .svg are written)")
    p.set_defaults(func=cmd_plot_error_map)
    p = psub.add_parser("fields", help="maps of a run's fields (speed, pressure, tau_xy, sigma_II, viscosity) and "
                                       "their ranges, from its --out folder; any model, exact solution or not")
    p.add_argument("run", help="a run's folder (every run in it), its .xdmf or .json file, or an evolution's folder "
                               "(its last step; name fields/step_K.xdmf for another)")
    p.add_argument("--output", default=None, help="file stem for a single run (default: beside the run, "
                                                  "<stem>_fields.png and .svg)")
    p.set_defaults(func=cmd_plot_fields)


def main(argv=None) -> int:
    # NumPy's OpenBLAS on one thread unless the user asks for more, set before NumPy loads it (see
    # picfem.models.run.numpy_blas_on_one_thread, which limits it in a process that loaded NumPy
    # before); PARDISO's MKL threads are not affected
    if "numpy" not in sys.modules:
        os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=[logging.WARNING, logging.INFO, logging.DEBUG][min(args.verbose, 2)],
                        format="%(levelname)s %(name)s: %(message)s")
    # a study's progress lines are worth seeing without -v
    for name in ("picfem.analysis.study", "picfem.analysis.report"):
        logging.getLogger(name).setLevel(min(logging.INFO, logging.getLogger().level))
    import sqlite3

    from .reference.build import ReferenceNotConvergedError
    from .stokes.errors import SingularSystemError, SolveNotConvergedError

    try:
        return args.func(args)
    except BrokenPipeError:  # before OSError, of which it is one: a closed pipe is no error
        return 0
    except (SolveNotConvergedError, ReferenceNotConvergedError) as exc:  # a result that is no solution
        print(f"picfem: failed: {exc}", file=sys.stderr)
        return EXIT_FAILED
    except (ValueError, SingularSystemError, OSError, sqlite3.Error, MemoryError) as exc:
        print(f"picfem: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("picfem: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
