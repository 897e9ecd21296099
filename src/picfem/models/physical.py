"""The paper's models without exact solutions (section 4.2), in physical units.

- ``shear-zone``: a thin weak zone at a low angle to x in an 80 km x 20 km box
  (4.2.1), on a 300 x 150 Q1 mesh or, with ``reference=True``, on a mesh whose
  cell edges follow the zone's boundaries and tips, refined across it.
- ``fault-network``: the San Andreas and Garlock faults in a 1110 km x 484 km
  plate (4.2.2), from GeoJSON traces.

Lengths are in km, velocities in cm/yr, viscosities relative to 1e21 Pa s.
"""

from __future__ import annotations

import numpy as np

from ..fem.elements import element_by_name
from ..mesh import box_mesh, graded_box_mesh
from .base import ModelSpec, mesh_shape, register_model
from .define import define_model
from .faults import fault_material, fault_shape, place_faults, read_faults
from .units import ETA_SCALE, physical_units

__all__ = ["shear_zone", "fault_network", "mesh_shape", "SHEAR_ZONE", "FAULT_NETWORK"]

PLATE, WEAK = 1e23 / ETA_SCALE, 1e19 / ETA_SCALE

SHEAR_ZONE = {"box": (-40.0, 40.0, -10.0, 10.0), "angle_deg": 10.0, "thickness_km": 0.26, "half_length_km": 21.0,
              "v_cm_yr": 0.5}
FAULT_NETWORK = {"box": (0.0, 1110.0, 0.0, 484.0), "v_base_cm_yr": 4.0}


def _graded_side(width: float, h0: float, ratio: float, hmax: float) -> np.ndarray:
    """Cell edges from 0 to ``width``: sizes h0, h0 r, ... up to hmax, then hmax (last cell adjusted)."""
    edges, h = [0.0], h0
    while edges[-1] < width - 1e-12:
        edges.append(min(edges[-1] + h, width))
        h = min(h * ratio, hmax)
    if len(edges) > 2 and edges[-1] - edges[-2] < 0.3 * h:
        edges.pop(-2)  # no sliver cell at the far end
    return np.array(edges)


def _zone_geometry(p):
    tan = np.tan(np.radians(p["angle_deg"]))
    w = p["thickness_km"] / np.cos(np.radians(p["angle_deg"]))  # vertical thickness
    return tan, w, p["half_length_km"]


def _shear_zone_shape(p):
    """The zone as a Shapely parallelogram: vertical ends at x = +-L, faces at y = x tan +- w/2."""
    import shapely

    tan, w, L = _zone_geometry(p)
    return shapely.Polygon([(-L, -L * tan - 0.5 * w), (L, L * tan - 0.5 * w), (L, L * tan + 0.5 * w),
                            (-L, -L * tan + 0.5 * w)])


def _shear_zone_material(p):
    tan, w, L = _zone_geometry(p)

    def material_at(xy):
        xy = np.asarray(xy)
        return ((np.abs(xy[:, 0]) <= L) & (np.abs(xy[:, 1] - xy[:, 0] * tan) <= 0.5 * w)).astype(np.int64)

    return material_at


def _reference_mesh(p, nx, degree, *, h0=2.1e-4, ratio=1.2, hmax=0.22, band=2.5):
    """Cell edges along the zone's two boundaries and its tips, refined across it."""
    xmin, xmax, ymin, ymax = p["box"]
    tan, w, L = _zone_geometry(p)
    dx = (xmax - xmin) / nx
    n_out = max(1, round((xmax - L) / dx))
    n_in = max(2, nx - 2 * n_out)
    x_lines = np.concatenate([np.linspace(xmin, -L, n_out + 1), np.linspace(-L, L, n_in + 1)[1:],
                              np.linspace(L, xmax, n_out + 1)[1:]])
    half = 0.5 * w
    inner = _graded_side(half, h0, ratio, hmax)  # from the zone boundary to its centre line
    outer = _graded_side(ymax - half, h0, ratio, hmax)  # from the zone boundary outwards
    up = np.concatenate([half - inner[::-1], half + outer[1:]])
    eta_lines = np.unique(np.concatenate([-up, up]))
    mesh = graded_box_mesh(x_lines, eta_lines, degree=degree)
    # bend the lines |eta| < band to run parallel to the zone; taper to flat top and base
    x, eta = mesh.nodes[:, 0], mesh.nodes[:, 1]
    shift = np.clip(x, -L, L) * tan
    taper = np.clip((ymax - np.abs(eta)) / (ymax - band), 0.0, 1.0)
    nodes = np.column_stack([x, eta + shift * taper])
    return mesh.with_nodes(nodes)


def shear_zone(element: str = "Q1", n=None, interface=None, *, reference: bool = False, **options):
    """The low-angle shear zone of the paper's section 4.2.1.

    Parameters
    ----------
    element : {"Q1", "Q2"}
    n : int, (int, int) or "NXxNY"
        Cells; 300 x 150 by default. For the reference mesh only ``nx`` is used.
    reference : bool
        The aligned, refined reference mesh, on which no cell mixes materials.
    options
        Override ``angle_deg``, ``thickness_km``, ``half_length_km``, ``v_cm_yr``.
    """
    if interface is not None:
        raise ValueError("model 'shear-zone' has no --interface")
    p = {**SHEAR_ZONE, **options}
    degree = element_by_name(element).degree
    nx, ny = mesh_shape(n, (300, 150))
    if reference:
        mesh = _reference_mesh(p, nx, degree)
    else:
        mesh = box_mesh(nx, ny, bounds=p["box"], degree=degree)
    v = p["v_cm_yr"]
    half_h = 0.5 * (p["box"][3] - p["box"][2])
    side = lambda xy: v * xy[:, 1] / half_h  # noqa: E731  (-v at the base to +v at the top)
    boundary = {"top": {"vx": v, "vy": 0.0}, "bottom": {"vx": -v, "vy": 0.0}, "left": {"vx": side},
                "right": {"vx": side}}
    tan, w, L = _zone_geometry(p)
    tips = np.array([[-L, -L * tan], [L, L * tan]])
    return define_model("shear-zone", mesh=mesh, boundary=boundary, materials=_shear_zone_material(p),
                        material_viscosity=[PLATE, WEAK], parameters={"reference": bool(reference)},
                        units=physical_units(), tips=tips, regions=[(1, _shear_zone_shape(p))])


def fault_network(element: str = "Q1", n=None, interface=None, *, faults=None, **options):
    """The San Andreas - Garlock fault network of the paper's section 4.2.2.

    Parameters
    ----------
    n : int, (int, int) or "NXxNY"
        Cells; 400 x 200 by default (the paper's reference is 1600 x 800).
    faults : path, optional
        A GeoJSON file of fault traces (see :mod:`picfem.models.faults`); the
        example shipped with picfem by default.
    """
    if interface is not None:
        raise ValueError("model 'fault-network' has no --interface")
    p = {**FAULT_NETWORK, **options}
    degree = element_by_name(element).degree
    nx, ny = mesh_shape(n, (400, 200))
    mesh = box_mesh(nx, ny, bounds=p["box"], degree=degree)
    placed = place_faults(read_faults(faults), p["box"])
    v = p["v_base_cm_yr"]
    top = p["box"][3]
    side = lambda xy: v * (1.0 - xy[:, 1] / top)  # noqa: E731
    boundary = {"bottom": {"vx": v, "vy": 0.0}, "top": {"vx": 0.0, "vy": 0.0}, "left": {"vx": side},
                "right": {"vx": side}}
    tips = np.array([xy for f in placed for xy in (f.xy[0], f.xy[-1])])
    return define_model("fault-network", mesh=mesh, boundary=boundary, materials=lambda xy: fault_material(placed, xy),
                        material_viscosity=[PLATE, WEAK], parameters={"faults": [f.name for f in placed]},
                        units=physical_units(), tips=tips, extra={"traces": placed},
                        regions=[(1, fault_shape(placed))])


register_model(ModelSpec("shear-zone", shear_zone, None, None,
                         "thin weak zone at 10 degrees in an 80 x 20 km box (paper 4.2.1)", {"Q1": (300, 150)},
                         {"reference": "reference"}))
register_model(ModelSpec("fault-network", fault_network, None, None,
                         "San Andreas and Garlock faults in a 1110 x 484 km plate (paper 4.2.2)",
                         {"Q1": (400, 200)}, {"faults": "faults"}))
