"""What a model is: a mesh, boundary conditions, materials and, where known, the exact solution."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ..analytic.base import ExactSolution
from ..mesh.structured import Mesh

#: The models' ensemble parameters, as they appear in reports.
ENSEMBLE_PARAMETERS = ("alpha", "beta", "gamma", "delta")

__all__ = ["ENSEMBLE_PARAMETERS", "Problem", "ModelInfo", "Disc", "ModelSpec", "MODELS", "register_model", "get_model", "model_names", "check_n", "mesh_shape"]


@dataclass(frozen=True)
class Disc:
    """A disc, as a material's exact shape (a polygon would only approximate its circle)."""

    centre: tuple
    radius: float


@dataclass(frozen=True, eq=False)
class ModelInfo:
    """What names and reports a model instance: nothing here changes its solution.

    Attributes
    ----------
    model : str
        The model's name, as in the CLI.
    exact : ExactSolution or None
        The exact solution, for error measures.
    interface : float or None
        Interface position (``y_i`` or ``x_c``), where the model has one.
    parameters : dict
        The parameters that define this instance (for reports and stores).
    units : dict
        Units of a physical model (``stress_factor`` converts stress to ``stress``).
    tips : (k, 2) ndarray or None
        Fault tips, where a model has faults.
    extra : dict
        Model-specific objects (fault traces, a geometry's feature names).
    regions : tuple of (int, shape)
        The materials' exact shapes, for body-fitted references (:mod:`picfem.reference`):
        ``(material, shape)`` pairs, painted in order over material 0, which fills the rest of the
        box; a shape is a Shapely polygon or multipolygon, or a :class:`Disc`. Empty where the
        model has no such description (a viscosity field).
    """

    model: str
    exact: ExactSolution | None = None
    interface: float | None = None
    parameters: dict = field(default_factory=dict)
    units: dict = field(default_factory=dict)
    tips: np.ndarray | None = None
    extra: dict = field(default_factory=dict)
    regions: tuple = ()


@dataclass(frozen=True, eq=False)
class Problem:
    """One instance of a model, ready to solve: the physics, and (in ``info``) what only reports need.

    Attributes
    ----------
    mesh : Mesh
    bcs : tuple of Dirichlet
    material_viscosity : (n_materials,) ndarray
        Viscosity of each material index.
    material_at : callable
        ``(n, 2) points -> (n,) int`` material index from the model's geometry.
    info : ModelInfo
        Name, exact solution, interface, parameters, units, fault tips and model-specific objects;
        read through the properties of the same names (``problem.model``, ``problem.exact``, ...).
    body_force : callable or None
        ``(n, 2) points -> (n, 2)`` force per unit volume.
    normalise_pressure : bool
        Shift the pressure to zero mean.
    viscosity_at : callable or None
        ``(n, 2) points -> (n,)`` viscosity field, for models without materials
        (particles then carry the viscosity of their own position).
    material_density : (n_materials,) ndarray or None
        Density of each material, where the model is driven by buoyancy.
    gravity : (2,) ndarray or None
        The gravity vector that goes with ``material_density``.
    element : str or None
        The element pair the model was defined with (``"Q1"``, ``"Q2"``, ``"Q2-Q1"``); ``None``: the
        mesh's default pair for its degree (Q1 or Q2), or whatever pair of that degree a run asks for.
    """

    mesh: Mesh
    bcs: tuple
    material_viscosity: np.ndarray
    material_at: Callable[[np.ndarray], np.ndarray]
    info: ModelInfo
    body_force: Callable | None = None
    normalise_pressure: bool = True
    viscosity_at: Callable[[np.ndarray], np.ndarray] | None = None
    material_density: np.ndarray | None = None
    gravity: np.ndarray | None = None
    element: str | None = None

    @property
    def model(self) -> str:
        return self.info.model

    @property
    def exact(self) -> ExactSolution | None:
        return self.info.exact

    @property
    def interface(self) -> float | None:
        return self.info.interface

    @property
    def parameters(self) -> dict:
        return self.info.parameters

    @property
    def units(self) -> dict:
        return self.info.units

    @property
    def tips(self) -> np.ndarray | None:
        return self.info.tips

    @property
    def extra(self) -> dict:
        return self.info.extra

    def viscosity(self, xy) -> np.ndarray:
        """(n,) the model's viscosity at points (from its materials or its field)."""
        xy = np.asarray(xy, dtype=float)
        if self.viscosity_at is not None:
            return np.asarray(self.viscosity_at(xy), dtype=float)
        return self.material_viscosity[np.asarray(self.material_at(xy), dtype=np.int64)]


@dataclass(frozen=True)
class ModelSpec:
    """A named model and how to build it.

    Attributes
    ----------
    name : str
    build : callable
        ``build(element, n, param, interface) -> Problem``.
    param : str or None
        The ensemble parameter's name (``alpha``, ``beta``, ``gamma``).
    param_default : float or None
    description : str
    default_n : dict
        Default ``n`` per element.
    options : dict
        The model's own command-line options: the option's name as argparse keeps it (``contrast``,
        ``bc_left``) to the builder's keyword (``contrast``; ``boundary.left`` for an entry of a dict).
        Every other model's option given to this model is an error.
    """

    name: str
    build: Callable
    param: str | None
    param_default: float | None
    description: str
    default_n: dict
    options: dict = field(default_factory=dict)


MODELS: dict[str, ModelSpec] = {}


def register_model(spec: ModelSpec) -> ModelSpec:
    MODELS[spec.name] = spec
    return spec


def model_names() -> list[str]:
    return list(MODELS)


def get_model(name: str) -> ModelSpec:
    try:
        return MODELS[name]
    except KeyError:
        raise ValueError(f"unknown model {name!r}; expected one of {model_names()}") from None


def mesh_shape(n, default) -> tuple[int, int]:
    """``n`` as ``(nx, ny)``: an int, a pair, or a string ``"400x200"``."""
    if n is None:
        return default
    if isinstance(n, str):
        try:
            parts = [int(p) for p in n.lower().split("x")]
        except ValueError:
            raise ValueError(f"mesh size must look like 400x200, got {n!r}") from None
        n = parts[0] if len(parts) == 1 else tuple(parts)
    if isinstance(n, (int, np.integer)) and not isinstance(n, bool):
        n = (int(n), max(1, int(n) * default[1] // default[0]))
    if len(n) != 2 or any(int(v) != v or v < 1 for v in n):
        raise ValueError(f"mesh size must be two whole numbers >= 1 (nx x ny), got {n!r}")
    return int(n[0]), int(n[1])


def check_n(n) -> int:
    if isinstance(n, str) or isinstance(n, (tuple, list)):
        nx, ny = mesh_shape(n, (1, 1))
        if nx != ny:
            raise ValueError(f"this model needs a square N x N mesh, got {nx} x {ny}")
        n = nx
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"n (cells per side) must be an integer >= 1, got {n!r}")
    return int(n)
