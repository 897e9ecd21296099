"""The paper's models with exact solutions: simple shear (regular and distorted mesh) and SolCx."""

from __future__ import annotations

import dataclasses

import numpy as np

from ..analytic import Inclusion, SimpleShear, SolCx, SolKz
from ..fem.elements import element_by_name
from ..mesh import box_mesh, sine_distortion
from ..stokes.bc import FluxCorrected
from .base import Disc, ModelSpec, check_n, register_model
from .define import define_model, half_box

__all__ = ["simple_shear", "simple_shear_distorted", "solcx", "inclusion", "solkz"]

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
                        parameters=parameters, regions=[(1, half_box(mesh.bounds, (0.0, 1.0), y_i))])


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
        (the reading of docs/method/benchmarks.md).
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
                        interface=x_c, parameters={"gamma": gamma},
                        regions=[(1, half_box(mesh.bounds, (1.0, 0.0), x_c))])


_DEFAULT_N = {"Q1": 33, "Q2": 17}
register_model(ModelSpec("simple-shear", simple_shear, "alpha", 0.5,
                         "two-layer simple shear, regular periodic mesh (paper 4.1.1)", _DEFAULT_N))
register_model(ModelSpec("simple-shear-distorted", simple_shear_distorted, "beta", 0.8,
                         "two-layer simple shear, sine-distorted mesh (paper 4.1.2)", _DEFAULT_N))
register_model(ModelSpec("solcx", solcx, "gamma", 0.5,
                         "SolCx: buoyancy-driven flow over a vertical viscosity jump (paper 4.1.3)", _DEFAULT_N))


# ---------------------------------------------------------------- beyond the paper

def exact_sides(mesh, velocity) -> tuple[dict, float]:
    """Every side of ``mesh``'s box carrying ``velocity``, its normal components shifted by
    :func:`boundary_flux_correction` (:class:`~picfem.stokes.bc.FluxCorrected`): ``define_model``'s
    ``boundary``, and the shift."""
    c = boundary_flux_correction(mesh, velocity)

    def comp(k):
        return lambda xy: velocity(xy)[:, k]

    vx, vy = comp(0), comp(1)
    return ({"left": {"vx": FluxCorrected(vx, c), "vy": vy}, "right": {"vx": FluxCorrected(vx, -c), "vy": vy},
             "bottom": {"vx": vx, "vy": FluxCorrected(vy, c)}, "top": {"vx": vx, "vy": FluxCorrected(vy, -c)}}, c)


def boundary_flux_correction(mesh, velocity) -> float:
    """The uniform outward normal velocity whose removal makes the boundary flux of the interpolant vanish.

    The exact velocity is divergence free, but its nodal interpolant on the
    box's sides carries a flux of O(h^2); a discretely divergence-free
    velocity needs none, so the prescribed normal component is corrected by
    this constant (Q1: trapezoid, Q2: Simpson on each cell edge, exact for the
    interpolant).
    """
    xmin, xmax, ymin, ymax = mesh.bounds
    flux = 0.0
    for side, comp, sign, along in (("left", 0, -1.0, 1), ("right", 0, 1.0, 1), ("bottom", 1, -1.0, 0),
                                    ("top", 1, 1.0, 0)):
        nodes = mesh.boundaries[side]
        xy = mesh.nodes[nodes]
        order = np.argsort(xy[:, along])
        s, v = xy[order, along], velocity(xy[order])[:, comp]
        if mesh.degree == 1:
            flux += sign * float(np.sum(0.5 * (v[1:] + v[:-1]) * np.diff(s)))
        else:  # vertex, mid-side, vertex per cell edge
            h = s[2::2] - s[:-2:2]
            flux += sign * float(np.sum(h / 6 * (v[:-2:2] + 4 * v[1::2] + v[2::2])))
    perimeter = 2 * (xmax - xmin) + 2 * (ymax - ymin)
    return flux / perimeter


def inclusion(element: str = "Q1", n: int = 33, delta: float | None = 0.5, interface: float | None = None, *,
              contrast: float = 1e3, radius: float = 0.2, centre=None):
    """A circular inclusion in pure shear (Schmid & Podladchikov 2003), box [-1, 1]^2.

    Parameters
    ----------
    n : int
        Cells per side (odd, as for simple shear, so the centre sits in the middle cell).
    delta : float
        The disc's centre at ``((delta - 0.5) dx, (delta - 0.5) dy)``: its place in the middle cell.
    contrast : float
        The inclusion's viscosity over the matrix's (1e3 strong, 1e-3 weak).
    radius : float
        The disc's radius.
    centre : (float, float), optional
        The disc's centre itself, instead of ``delta``'s place in the middle cell.

    The velocity is prescribed on all four sides from the exact solution (not
    the far field), its normal component corrected by a uniform O(h^2) amount
    so that the discrete boundary flux vanishes (see ``boundary_flux_correction``).
    """
    if interface is not None:
        raise ValueError("model 'inclusion' has no --interface; move it with --delta")
    degree = element_by_name(element).degree
    n = check_n(n)
    contrast = _finite("contrast", contrast)
    if not contrast > 0:
        raise ValueError(f"contrast (eta_inclusion / eta_matrix) must be positive and finite, got {contrast!r}")
    delta = _finite("delta", 0.5 if delta is None else delta)
    if not 0.0 < delta < 1.0:
        raise ValueError(f"delta must lie in (0, 1): the centre's place inside the middle cell; got {delta!r}")
    mesh = box_mesh(n, n, bounds=(-1.0, 1.0, -1.0, 1.0), degree=degree)
    d = 2.0 / n
    centre = ((delta - 0.5) * d, (delta - 0.5) * d) if centre is None else tuple(float(c) for c in centre)
    radius = _finite("radius", radius)
    if not (radius > 0 and max(abs(centre[0]), abs(centre[1])) + radius < 1.0):
        raise ValueError(f"the disc (radius {radius!r} about {centre}) must lie inside the box [-1, 1]^2")
    exact = Inclusion(eta_matrix=ETA_WEAK, eta_inclusion=contrast, r_c=radius, strain_rate=1.0, centre=centre,
                      box=(-1.0, 1.0, -1.0, 1.0))
    boundary, c = exact_sides(mesh, exact.velocity)
    cx, cy = centre
    return define_model(
        "inclusion", mesh=mesh, boundary=boundary,
        materials=lambda xy: (np.hypot(np.asarray(xy)[:, 0] - cx, np.asarray(xy)[:, 1] - cy) < radius).astype(np.int64),
        material_viscosity=[ETA_WEAK, contrast], exact=exact,
        parameters={"delta": delta, "contrast": contrast, "flux_correction": c}, normalise_pressure=True,
        regions=[(1, Disc((cx, cy), radius))])


#: The off-centre inclusion's centre: no cell row or column through it, so the circle cuts cells obliquely.
OFFSET_CENTRE = (0.231, -0.173)


def inclusion_offset(element: str = "Q1", n: int = 33, delta: float | None = 0.5, interface: float | None = None,
                     *, contrast: float = 1e3):
    """A strong disc off the box's centre, its radius ``0.15 + 0.15 delta`` (ensemble members: several radii).

    The centre :data:`OFFSET_CENTRE` lies on no cell row or column at any N, so the circle crosses the cells
    obliquely at every radius; otherwise as :func:`inclusion`.
    """
    if interface is not None:
        raise ValueError("model 'inclusion-offset' has no --interface; its radius follows --delta")
    delta = _finite("delta", 0.5 if delta is None else delta)
    if not 0.0 < delta < 1.0:
        raise ValueError(f"delta must lie in (0, 1): the radius is 0.15 + 0.15 delta; got {delta!r}")
    problem = inclusion(element=element, n=n, interface=None, contrast=contrast, radius=0.15 + 0.15 * delta,
                        centre=OFFSET_CENTRE)
    info = dataclasses.replace(problem.info, model="inclusion-offset",
                               parameters={**problem.info.parameters, "delta": delta})
    return dataclasses.replace(problem, info=info)


def solkz(element: str = "Q1", n: int = 33, interface: float | None = None, *, sigma: float = 1.0, n_x: int = 3,
          k_z: float = 2.0, B: float = 0.5 * np.log(1e6)):
    """SolKz: a smooth viscosity ``exp(2 B y)`` (contrast 1e6 by default, ASPECT's), free slip all round.

    Particles carry the viscosity of their own position: no cell is mixed.
    """
    if interface is not None:
        raise ValueError("model 'solkz' has no --interface: its viscosity is smooth")
    degree = element_by_name(element).degree
    n = check_n(n)
    exact = SolKz(sigma=sigma, n_x=n_x, k_z=k_z, B=_finite("B", B))
    mesh = box_mesh(n, n, bounds=(0.0, 1.0, 0.0, 1.0), degree=degree)
    return define_model("solkz", mesh=mesh, boundary=dict.fromkeys(("left", "right", "bottom", "top"), "free-slip"),
                        viscosity=exact.viscosity, exact=exact, body_force=exact.body_force,
                        parameters={"B": exact.B, "k_z": exact.k_z, "n_x": exact.n_x, "sigma": exact.sigma})


def inclusion_weak(element: str = "Q1", n: int = 33, delta: float | None = 0.5, interface: float | None = None, *,
                   contrast: float = 1e-3):
    """The weak inclusion: :func:`inclusion` with a contrast of 1e-3 by default."""
    problem = inclusion(element=element, n=n, delta=delta, interface=interface, contrast=contrast)
    return dataclasses.replace(problem, info=dataclasses.replace(problem.info, model="inclusion-weak"))


register_model(ModelSpec("inclusion", inclusion, "delta", 0.5,
                         "circular inclusion in pure shear, strong: contrast 1e3 (--contrast)", _DEFAULT_N,
                         {"contrast": "contrast"}))
register_model(ModelSpec("inclusion-weak", inclusion_weak, "delta", 0.5,
                         "circular inclusion in pure shear, weak: contrast 1e-3 (--contrast)", _DEFAULT_N,
                         {"contrast": "contrast"}))
register_model(ModelSpec("inclusion-offset", inclusion_offset, "delta", 0.5,
                         "strong disc off the centre, radius 0.15 + 0.15 delta: a circle cutting cells obliquely",
                         _DEFAULT_N, {"contrast": "contrast"}))
register_model(ModelSpec("solkz", solkz, None, None,
                         "SolKz: smooth viscosity exp(2By), contrast 1e6, free slip (no interface)", _DEFAULT_N,
                         {"solkz_B": "B", "solkz_kz": "k_z"}))
