"""The paper's models with exact solutions: simple shear (regular and distorted mesh) and SolCx."""

from __future__ import annotations

import numpy as np

from ..analytic import SimpleShear, SolCx
from ..fem.elements import element_by_name
from ..mesh import box_mesh, sine_distortion
from .base import ModelSpec, check_n, register_model
from .define import define_model

__all__ = ["simple_shear", "simple_shear_distorted", "solcx"]

ETA_STRONG, ETA_WEAK = 1e3, 1.0


def _finite(name, v):
    v = float(v)
    if not np.isfinite(v):
        raise ValueError(f"{name} must be a finite number, got {v!r}")
    return v


def _shear_problem(model, mesh, y_i, parameters):
    exact = SimpleShear(eta_top=ETA_STRONG, eta_bottom=ETA_WEAK, y_i=y_i, v0=1.0)
    return define_model(model, mesh=mesh, boundary={"top": {"vx": exact.v0, "vy": 0.0},
                                                    "bottom": {"vx": -exact.v0, "vy": 0.0}},
                        materials=lambda xy: (np.asarray(xy)[:, 1] > y_i).astype(np.int64),
                        material_viscosity=[ETA_WEAK, ETA_STRONG], exact=exact, interface=y_i,
                        parameters=parameters)


def simple_shear(element: str = "Q1", n: int = 33, alpha: float | None = 0.5, interface: float | None = None):
    """Simple shear on a regular periodic mesh; interface at ``y_i = (alpha - 0.5) dy``.

    Parameters
    ----------
    element : {"Q1", "Q2"}
    n : int
        Cells per side (the paper's N: odd, so y = 0 is a row centre).
    alpha : float
        Interface height inside the middle row, in cell heights.
    interface : float, optional
        The interface height ``y_i`` itself; overrides ``alpha``.
    """
    degree = element_by_name(element).degree
    n = check_n(n)
    mesh = box_mesh(n, n, bounds=(-1.0, 1.0, -1.0, 1.0), degree=degree, periodic_x=True)
    dy = 2.0 / n
    if interface is None:
        alpha = _finite("alpha", 0.5 if alpha is None else alpha)
        y_i = (alpha - 0.5) * dy
    else:
        y_i = _finite("interface", interface)
        alpha = y_i / dy + 0.5
    if not -1.0 < y_i < 1.0:
        raise ValueError(f"interface y_i = {y_i!r} lies outside the domain (-1, 1)")
    return _shear_problem("simple-shear", mesh, y_i, {"alpha": alpha})


def simple_shear_distorted(
    element: str = "Q1", n: int = 33, beta: float | None = 0.8, interface: float | None = None
):
    """Simple shear with nodes near y = 0 moved by ``beta dy sin(8 pi x)``; interface at y = 0.

    Parameters
    ----------
    beta : float
        Distortion amplitude in cell heights.
    interface : float, optional
        Interface height (0 by default, as in the paper).
    """
    degree = element_by_name(element).degree
    n = check_n(n)
    beta = _finite("beta", 0.8 if beta is None else beta)
    mesh = box_mesh(n, n, bounds=(-1.0, 1.0, -1.0, 1.0), degree=degree, periodic_x=True)
    mesh = sine_distortion(mesh, beta, k=4)
    y_i = 0.0 if interface is None else _finite("interface", interface)
    if not -1.0 < y_i < 1.0:
        raise ValueError(f"interface y_i = {y_i!r} lies outside the domain (-1, 1)")
    return _shear_problem("simple-shear-distorted", mesh, y_i, {"beta": beta})


def solcx(element: str = "Q1", n: int = 33, gamma: float | None = 0.5, interface: float | None = None):
    """SolCx on the unit square; viscosity jump 1 to 1e3 at ``x_c = 0.5 + (gamma - 0.5) dx``.

    Parameters
    ----------
    gamma : float
        Interface position inside the middle column, in cell widths
        (BENCHMARKS.md's reading of the paper).
    interface : float, optional
        ``x_c`` itself; overrides ``gamma``.
    """
    degree = element_by_name(element).degree
    n = check_n(n)
    mesh = box_mesh(n, n, bounds=(0.0, 1.0, 0.0, 1.0), degree=degree)
    dx = 1.0 / n
    if interface is None:
        gamma = _finite("gamma", 0.5 if gamma is None else gamma)
        x_c = 0.5 + (gamma - 0.5) * dx
    else:
        x_c = _finite("interface", interface)
        gamma = (x_c - 0.5) / dx + 0.5
    if not 0.0 < x_c < 1.0:
        raise ValueError(f"interface x_c = {x_c!r} lies outside the domain (0, 1)")
    exact = SolCx(eta_a=ETA_WEAK, eta_b=ETA_STRONG, x_c=x_c)
    return define_model("solcx", mesh=mesh, boundary=dict.fromkeys(("left", "right", "bottom", "top"), "free-slip"),
                        materials=lambda xy: (np.asarray(xy)[:, 0] >= x_c).astype(np.int64),
                        material_viscosity=[ETA_WEAK, ETA_STRONG], exact=exact, body_force=exact.body_force,
                        interface=x_c, parameters={"gamma": gamma})


_DEFAULT_N = {"Q1": 33, "Q2": 17}
register_model(ModelSpec("simple-shear", simple_shear, "alpha", 0.5,
                         "two-layer simple shear, regular periodic mesh (paper 4.1.1)", _DEFAULT_N))
register_model(ModelSpec("simple-shear-distorted", simple_shear_distorted, "beta", 0.8,
                         "two-layer simple shear, sine-distorted mesh (paper 4.1.2)", _DEFAULT_N))
register_model(ModelSpec("solcx", solcx, "gamma", 0.5,
                         "SolCx: buoyancy-driven flow over a vertical viscosity jump (paper 4.1.3)", _DEFAULT_N))
