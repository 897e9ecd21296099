"""The registry of viscosity pre-processing schemes, looked up by the paper's names.

A scheme maps particle (or exact) viscosities to quadrature-point values
``eta_qp (n_cells, n_qp)``. Parametrised families are written as in the
paper: ``Gauss-Hm2`` is the harmonic inverse-distance mean over 2 cell sizes.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Callable

__all__ = ["SchemeSpec", "SCHEMES", "register_scheme", "resolve_scheme", "scheme_names"]


@dataclass(frozen=True)
class SchemeSpec:
    """A pre-processing scheme.

    Attributes
    ----------
    name : str
        The paper's name, or a family pattern such as ``Gauss-Hm<d>``.
    fn : callable
        ``fn(disc, problem, swarm, **options) -> eta_qp``.
    needs_particles : bool
    description : str
    moves_mesh : bool
        The scheme solves on a mesh moved to fit the particles (``Fitted``):
        the run moves it first and passes the fit as ``fit=``.
    cut : bool
        The scheme is a discretisation of its own (``Cut``, :mod:`picfem.cut`): the run reconstructs the
        particles' materials, cuts the cells into pieces and solves on them instead of projecting.
    """

    name: str
    fn: Callable
    needs_particles: bool
    description: str
    moves_mesh: bool = False
    cut: bool = False


SCHEMES: dict[str, SchemeSpec] = {}
_FAMILY = re.compile(r"^gauss-(hm|am|gm)(.+)$", re.IGNORECASE)
_MEANS = {"hm": "harmonic", "am": "arithmetic", "gm": "geometric"}


def register_scheme(spec: SchemeSpec) -> SchemeSpec:
    SCHEMES[spec.name] = spec
    return spec


def scheme_names() -> list[str]:
    """Scheme names as the CLI accepts them (families with ``<d>``)."""
    return list(SCHEMES)


def resolve_scheme(name: str) -> tuple[SchemeSpec, dict]:
    """The scheme named ``name`` and the options its name carries.

    ``"Gauss-Hm2"`` resolves to the ``Gauss-Hm<d>`` family with
    ``{"mean": "harmonic", "distance": 2.0}``. Matching ignores case.

    Raises
    ------
    ValueError
        For an unknown name (listing the valid ones) or a distance that is not
        a positive number.
    """
    if not isinstance(name, str):
        raise ValueError(f"viscosity scheme must be a name, got {name!r}")
    for key, spec in SCHEMES.items():
        if "<" not in key and key.lower() == name.lower():
            return spec, {}
    m = _FAMILY.match(name)
    if m:
        kind, d = m.group(1).lower(), m.group(2)
        try:
            distance = float(d)
        except ValueError:
            raise ValueError(f"{name!r}: the sampling distance {d!r} is not a number (e.g. Gauss-Hm2)") from None
        if not (distance > 0 and distance < float("inf")):
            raise ValueError(f"{name!r}: the sampling distance must be a positive number of cell sizes, got {d!r}")
        spec = SCHEMES[f"Gauss-{kind.capitalize()}<d>"]
        return spec, {"mean": _MEANS[kind], "distance": distance}
    raise ValueError(f"unknown viscosity scheme {name!r}; expected one of {scheme_names()}")
