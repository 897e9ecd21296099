"""Defining a model: the one way every model of picfem is built, the paper's and a user's own.

A model is a box and its cells, boundary conditions per side, materials (or a
viscosity field) as functions of position, a body force (or densities under
gravity) and, where known, an exact solution. :func:`define_model` turns that
into a :class:`~picfem.models.base.Problem`, which runs with every scheme,
recovery, layout and element (:func:`picfem.models.run_model` takes a Problem
as well as a model's name); :func:`register` gives a model a name, so that the
command line and the studies find it.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from ..fem.elements import element_by_name
from ..mesh import box_mesh
from ..mesh.structured import Mesh
from ..stokes.bc import Dirichlet
from ..stokes.discretisation import PAIRS
from .base import ModelInfo, ModelSpec, Problem, mesh_shape, register_model

__all__ = ["define_model", "register", "SIDES", "half_box"]

SIDES = ("left", "right", "bottom", "top")
_NORMAL = {"left": 0, "right": 0, "bottom": 1, "top": 1}


def _side_conditions(boundary: dict, periodic_x: bool) -> tuple:
    """Dirichlet conditions from ``{side: "free-slip" | "no-slip" | {"vx": v, "vy": v}}``.

    Tangential components are applied first, normal ones last, so that at a
    corner each side's normal component wins over its neighbour's tangential one.
    """
    tangential, normal = [], []
    for side, spec in boundary.items():
        if side not in SIDES:
            raise ValueError(f"unknown boundary {side!r}; expected one of {list(SIDES)}")
        if periodic_x and side in ("left", "right"):
            raise ValueError(f"boundary {side!r}: the box is periodic in x, left and right take no condition")
        if isinstance(spec, str):
            if spec == "free-slip":
                spec = {"vx" if _NORMAL[side] == 0 else "vy": 0.0}
            elif spec == "no-slip":
                spec = {"vx": 0.0, "vy": 0.0}
            else:
                raise ValueError(f"boundary {side!r}: unknown condition {spec!r}; expected 'free-slip', 'no-slip' "
                                 "or a dict of velocity components {'vx': ..., 'vy': ...}")
        if not isinstance(spec, dict) or not spec or set(spec) - {"vx", "vy"}:
            raise ValueError(f"boundary {side!r}: expected 'free-slip', 'no-slip' or a dict with 'vx' and/or 'vy', "
                             f"got {spec!r}")
        for key, value in spec.items():
            comp = 0 if key == "vx" else 1
            if not callable(value):
                value = float(value)
                if not np.isfinite(value):
                    raise ValueError(f"boundary {side!r}: {key} must be finite, got {value!r}")
            (normal if comp == _NORMAL[side] else tangential).append(Dirichlet(side, comp, value))
    return tuple(tangential + normal)


def define_model(
    name: str = "custom",
    *,
    box=(0.0, 1.0, 0.0, 1.0),
    n=33,
    element: str | None = None,
    mesh: Mesh | None = None,
    periodic_x: bool = False,
    boundary: dict | None = None,
    materials: Callable | None = None,
    material_viscosity=None,
    material_density=None,
    viscosity: Callable | None = None,
    density: Callable | None = None,
    gravity=None,
    body_force: Callable | None = None,
    exact=None,
    interface: float | None = None,
    parameters: dict | None = None,
    normalise_pressure: bool | None = None,
    units: dict | None = None,
    tips=None,
    extra: dict | None = None,
    regions=None,
) -> Problem:
    """A model, ready to run.

    Parameters
    ----------
    name : str
        The model's name in reports.
    box : (xmin, xmax, ymin, ymax)
    n : int, (int, int) or "NXxNY"
        Cells; an int means ``n x n``.
    element : {"Q1", "Q2", "Q2-Q1"}, optional
        The element pair: Q1/dQ0, Q2/dPc1 or Q2-Q1 Taylor-Hood (continuous bilinear pressure);
        ``"Q1"`` by default. The model runs with this pair; asking :func:`~picfem.models.run_model`
        for another is an error.
    mesh : Mesh, optional
        A mesh of the box made otherwise (graded, distorted); replaces ``n``. With it, ``element``
        must be a pair of the mesh's degree, or left out (then a run may choose any pair of it).
    periodic_x : bool
        Periodic in x (then ``left`` and ``right`` take no condition).
    boundary : dict
        Per side (``left``, ``right``, ``bottom``, ``top``): ``"free-slip"`` (zero normal velocity,
        no tangential stress), ``"no-slip"``, or ``{"vx": value, "vy": value}`` with either
        component optional (the other is then stress free), each a number or a function
        ``(n, 2) points -> (n,)``. A side left out is stress free (only where something else
        fixes the flow). At a corner, each side's normal component wins over its
        neighbour's tangential one.
    materials : callable, optional
        ``(n, 2) points -> (n,) int``: the material at each point (particles carry it).
    material_viscosity : sequence of float
        Viscosity of each material; positive and finite.
    material_density : sequence of float, optional
        Density of each material (with ``gravity``: body force ``rho g``).
    viscosity : callable, optional
        ``(n, 2) points -> (n,)``: a viscosity field instead of materials; particles carry
        the viscosity of their own position, and no cell is mixed.
    density : callable, optional
        ``(n, 2) points -> (n,)``: a density field (with ``gravity``).
    gravity : (float, float), optional
        Gravity vector, for densities.
    body_force : callable, optional
        ``(n, 2) points -> (n, 2)`` force per unit volume (instead of densities).
    exact : ExactSolution, optional
        The exact solution, for error measures.
    interface : float, optional
        An interface position, for reports.
    parameters : dict, optional
        What defines this instance (``alpha``, ``beta``, ``gamma``, ``delta`` appear in reports).
    normalise_pressure : bool, optional
        Shift the pressure to zero mean; by default when every side is fixed in its normal
        velocity (or periodic), where the pressure is defined only up to a constant.
    units, tips, extra
        Physical units, fault tips and model-specific objects (see :class:`Problem`).
    regions : sequence of (int, shape), optional
        The materials' exact shapes, ``(material, shape)`` painted in order over material 0
        (Shapely polygons or :class:`~picfem.models.base.Disc`): what ``picfem reference``
        meshes (see :class:`~picfem.models.base.ModelInfo`). ``materials`` must agree with them.

    Raises
    ------
    ValueError
        For an unknown side or condition, a non-finite boundary value, materials without
        viscosities (or both materials and a viscosity field), a viscosity that is not
        positive and finite, or density without gravity.
    """
    mesh, element = _box_or_mesh(mesh, element, n, box, periodic_x)
    bcs = _side_conditions(dict(boundary or {}), mesh.periodic_x)
    table, material_at, viscosity_at = _materials(materials, material_viscosity, viscosity)
    body_force, g = _forcing(material_at, table, material_density, density, gravity, body_force)
    if normalise_pressure is None:  # where every normal velocity is fixed (or periodic), only up to a constant
        fixed = {d.boundary for d in bcs if d.component == _NORMAL[d.boundary]}
        sides = {"bottom", "top"} if mesh.periodic_x else set(SIDES)
        normalise_pressure = sides <= fixed
    info = ModelInfo(model=name, exact=exact, interface=interface, parameters=dict(parameters or {}),
                     units=dict(units or {}), tips=tips, extra=dict(extra or {}),
                     regions=tuple(regions or ()))
    return Problem(mesh=mesh, bcs=bcs, material_viscosity=table, material_at=material_at, info=info,
                   body_force=body_force, normalise_pressure=normalise_pressure, viscosity_at=viscosity_at,
                   material_density=None if material_density is None else np.asarray(material_density, dtype=float),
                   gravity=g, element=element)


def half_box(box, normal, offset: float = 0.0, origin=(0.0, 0.0)):
    """The part of ``box`` where ``(x - origin) . normal >= offset``, as a Shapely polygon (a region's shape)."""
    import shapely

    xmin, xmax, ymin, ymax = box
    n = np.asarray(normal, dtype=float) / np.hypot(*normal)
    t = np.array([n[1], -n[0]])
    big = 4.0 * max(xmax - xmin, ymax - ymin) + np.abs(origin).sum() + abs(offset)
    base = np.asarray(origin, dtype=float) + offset * n
    plane = shapely.Polygon([base - big * t, base + big * t, base + big * t + big * n, base - big * t + big * n])
    return shapely.box(xmin, ymin, xmax, ymax).intersection(plane)


def _box_or_mesh(mesh, element, n, box, periodic_x):
    """The model's mesh (made from the box and ``n``, or the one given) and its element pair."""
    if element is not None and element not in PAIRS:
        raise ValueError(f"unknown element {element!r}; expected one of {list(PAIRS)}")
    if mesh is None:
        element = element or "Q1"
        degree = element_by_name(element).degree
        nx, ny = mesh_shape(n, (1, 1)) if not isinstance(n, (int, np.integer)) else (int(n), int(n))
        return box_mesh(nx, ny, bounds=box, degree=degree, periodic_x=periodic_x), element
    if element is not None and PAIRS[element][0] != mesh.degree:
        raise ValueError(f"element {element!r} needs a mesh of degree {PAIRS[element][0]}; the mesh given is of "
                         f"degree {mesh.degree}")
    return mesh, element


def _materials(materials, material_viscosity, viscosity):
    """``(table, material_at, viscosity_at)``: materials with a viscosity each, or one material and a field."""
    if (materials is None) == (viscosity is None):
        raise ValueError("a model needs either materials (with material_viscosity) or a viscosity field, not both")
    if viscosity is not None:
        def one_material(xy):
            return np.zeros(len(xy), dtype=np.int64)

        return np.array([1.0]), one_material, viscosity
    if material_viscosity is None:
        raise ValueError("materials need material_viscosity, one value per material")
    table = np.asarray(material_viscosity, dtype=float)
    bad = ~(np.isfinite(table) & (table > 0))
    if table.ndim != 1 or len(table) == 0 or bad.any():
        raise ValueError(f"material_viscosity must be positive and finite values, one per material; got {table!r}")
    return table, materials, None


def _forcing(material_at, table, material_density, density, gravity, body_force):
    """``(body_force, gravity)``: densities under gravity as ``rho g``, or the body force given."""
    if (material_density is not None or density is not None) and gravity is None:
        raise ValueError("densities need gravity, e.g. gravity=(0, -10)")
    if gravity is None or (material_density is None and density is None):
        return body_force, None
    if body_force is not None:
        raise ValueError("give densities under gravity or a body force, not both")
    g = np.asarray(gravity, dtype=float)
    if g.shape != (2,) or not np.all(np.isfinite(g)):
        raise ValueError(f"gravity must be two finite numbers, got {gravity!r}")
    if density is not None:
        rho_at = density
    else:
        rho_table = np.asarray(material_density, dtype=float)
        if rho_table.shape != table.shape or not np.all(np.isfinite(rho_table)):
            raise ValueError("material_density must hold one finite value per material")

        def rho_at(xy):
            return rho_table[material_at(xy)]

    def rho_g(xy):
        return np.asarray(rho_at(xy), dtype=float)[:, None] * g[None, :]

    return rho_g, g


def register(name: str, build: Callable, *, param: str | None = None, param_default: float | None = None,
             description: str = "", default_n=None, options: dict | None = None) -> ModelSpec:
    """Give a model a name, for ``picfem run NAME``, :func:`~picfem.models.run_model` and the studies.

    Parameters
    ----------
    build : callable
        ``build(element=..., n=..., interface=..., **{param: value})`` returning a Problem
        (usually through :func:`define_model`).
    param : str, optional
        The name of its ensemble parameter, if it has one.
    default_n : dict, optional
        Default ``n`` per element, e.g. ``{"Q1": 33, "Q2": 17}``.
    options : dict, optional
        Command-line options the model takes from those ``picfem run`` knows (see
        :class:`~picfem.models.base.ModelSpec`).
    """
    return register_model(ModelSpec(name, build, param, param_default, description,
                                    default_n or {"Q1": 33, "Q2": 17}, dict(options or {})))
