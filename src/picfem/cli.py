"""The ``picfem`` command."""

from __future__ import annotations

import argparse
import json
import logging
import math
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


def _positive_int(text):
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    return v


def _add_run_args(p: argparse.ArgumentParser) -> None:
    from .models import model_names

    p.add_argument("model", help=f"one of: {', '.join(model_names())}")
    p.add_argument("--element", default="Q1", help="Q1 (bilinear velocity, dQ0 pressure) or Q2 (biquadratic, dPc1); default Q1")
    p.add_argument("--n", type=_positive_int, default=None, help="cells per side (default 33 for Q1, 17 for Q2)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--alpha", type=float, help="simple-shear: interface height in the middle row, in cell heights")
    g.add_argument("--beta", type=float, help="simple-shear-distorted: distortion amplitude in cell heights")
    g.add_argument("--gamma", type=float, help="solcx: interface position in the middle column, in cell widths")
    p.add_argument("--interface", type=float, default=None,
                   help="the interface position itself (y_i or x_c), overriding alpha/gamma")
    p.add_argument("--viscosity", default="exact",
                   help="pre-processing scheme: exact, Direct, Node, Element, Gauss-Hm<d>, Gauss-Am<d>, Gauss-Gm<d>")
    p.add_argument("--recovery", default="nodal", help="stress recovery: nodal, l2, spr, none; default nodal")
    p.add_argument("--ppc", type=_positive_int, default=32, help="particles per cell (default 32)")
    p.add_argument("--layout", default="spacefiller", help="particle layout: spacefiller (Sobol), random, regular")
    p.add_argument("--seed", type=int, default=0, help="random seed of the particle layout (default 0)")
    p.add_argument("--quadrature", type=_positive_int, default=None, help="Gauss points per axis (default 3 Q1, 5 Q2)")
    p.add_argument("--solver", default="auto", help="linear solver: auto, pardiso, cholmod, superlu")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of a summary")


def _param_of(args):
    for name in ("alpha", "beta", "gamma"):
        v = getattr(args, name, None)
        if v is not None:
            return name, v
    return None, None


def _fmt(v):
    return "-" if v is None else f"{v:.3e}"


def _summary_text(s: dict) -> str:
    params = " ".join(f"{k}={s[k]:g}" for k in ("alpha", "beta", "gamma") if k in s)
    iface = "" if s.get("interface") is None else f" interface={s['interface']:.6g}"
    lines = [
        f"{s['model']}  {s['element']}  n={s['n']}  {params}{iface}",
        f"viscosity={s['viscosity']}  recovery={s['recovery']}  dofs={s['n_dofs']}  "
        f"div residual={s['div_residual']:.2e} ({s['solver_iterations']} iterations)",
    ]
    if s.get("n_particles") is not None:
        lines.append(f"particles={s['n_particles']} ({s['ppc']} per cell, {s['layout']}, seed {s['seed']})  "
                     f"mixed cells={s['n_mixed_cells']}")
    if s.get("errors"):
        e = s["errors"]
        lines.append(f"{'field':6s} {'rms':>10s} {'max':>10s} {'max/|exact|':>12s}")
        for f in e["rms"]:
            lines.append(f"{f:6s} {_fmt(e['rms'][f]):>10s} {_fmt(e['max'][f]):>10s} {_fmt(e['max_normalised'][f]):>12s}")
    t = s["timings"]
    lines.append("timings [s]: " + "  ".join(f"{k} {v:.3f}" for k, v in t.items()))
    return "\n".join(lines)


def cmd_run(args) -> int:
    from .models import get_model, run_model

    spec = get_model(args.model)
    name, value = _param_of(args)
    if name is not None and name != spec.param:
        raise ValueError(f"--{name} does not apply to model {args.model!r}"
                         + (f"; it takes --{spec.param}" if spec.param else ""))
    result = run_model(
        args.model,
        element=args.element,
        n=args.n,
        param=value,
        interface=args.interface,
        viscosity=args.viscosity,
        recovery=args.recovery,
        ppc=args.ppc,
        layout=args.layout,
        seed=args.seed,
        quadrature=args.quadrature,
        solver=args.solver,
    )
    print(dumps(result.summary) if args.json else _summary_text(result.summary))
    return 0


def cmd_schemes(args) -> int:
    from .recovery import recovery_names
    from .viscosity import SCHEMES

    print("viscosity schemes (--viscosity):")
    for name, spec in SCHEMES.items():
        print(f"  {name:14s} {spec.description}")
    print("stress recovery (--recovery): " + ", ".join(recovery_names()))
    return 0


def build_parser() -> argparse.ArgumentParser:
    from . import __version__

    parser = argparse.ArgumentParser(
        prog="picfem",
        description="Particle-in-cell finite element Stokes models and stress recovery (Yang, Moresi & Mansour).",
    )
    parser.add_argument("--version", action="version", version=f"picfem {__version__}")
    parser.add_argument("-v", "--verbose", action="count", default=0, help="log more (-v info, -vv debug)")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("run", help="run one model and report its errors")
    _add_run_args(p)
    p.set_defaults(func=cmd_run)
    p = sub.add_parser("schemes", help="list the viscosity and stress-recovery schemes")
    p.set_defaults(func=cmd_schemes)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=[logging.WARNING, logging.INFO, logging.DEBUG][min(args.verbose, 2)],
                        format="%(levelname)s %(name)s: %(message)s")
    from .stokes.linsolve import SingularSystemError

    try:
        return args.func(args)
    except (ValueError, SingularSystemError, FileNotFoundError, PermissionError) as exc:
        print(f"picfem: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        return 0
    except KeyboardInterrupt:
        print("picfem: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
