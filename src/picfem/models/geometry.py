"""A model of the user's own geometry: GeoJSON polygons of viscosity (and density) in a box.

A file is a GeoJSON FeatureCollection of Polygon or MultiPolygon features in
model coordinates. Each feature's properties give its ``viscosity`` (positive,
finite) and optionally its ``density``; the collection's properties may give
the ``background`` viscosity (and ``background_density``) and the ``box``
``[xmin, xmax, ymin, ymax]``. A later feature paints over an earlier one where
they overlap; holes (a Polygon's inner rings) are background.

Boundary conditions are given per side as text: ``free-slip``, ``no-slip``, or
``vx=VALUE,vy=VALUE`` (either component alone leaves the other stress free),
each value a number or ``linear:A:B`` (from ``A`` at the side's start to ``B``
at its end: bottom to top on left and right, left to right on bottom and top).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .base import ModelSpec, mesh_shape, register_model
from .define import SIDES, define_model
from .faults import _label

__all__ = ["geometry_model", "read_geometry", "parse_side"]


def _positive(value, what):
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{what} must be a number, got {value!r}") from None
    if not (np.isfinite(v) and v > 0):
        raise ValueError(f"{what} must be positive and finite, got {value!r}")
    return v


def _finite_or_none(value, what):
    """``value`` as a float, ``None`` left as it is; anything else not a finite number is an error."""
    if value is None:
        return None
    try:
        v = float(value)
    except (TypeError, ValueError):
        v = float("nan")
    if not np.isfinite(v):
        raise ValueError(f"{what} must be a finite number, got {value!r}")
    return v


def _rings(geom, label):
    kind = geom.get("type") if isinstance(geom, dict) else None
    coords = geom.get("coordinates") if isinstance(geom, dict) else None
    if kind == "Polygon":
        polys = [coords]
    elif kind == "MultiPolygon":
        polys = coords
    else:
        raise ValueError(f"{label}: expected a Polygon or MultiPolygon geometry, got {kind!r}")
    out = []
    for poly in polys or []:
        rings = []
        for ring in poly or []:
            try:
                r = np.asarray(ring, dtype=float)
            except (TypeError, ValueError):
                raise ValueError(f"{label}: a ring must be a list of [x, y] numbers") from None
            if r.ndim != 2 or r.shape[1] < 2 or len(r) < 4 or not np.all(np.isfinite(r)):
                raise ValueError(f"{label}: every ring needs at least 4 finite [x, y] positions (closed)")
            if np.any(r[0, :2] != r[-1, :2]):
                raise ValueError(f"{label}: a ring is not closed: its first position {r[0, :2].tolist()} differs "
                                 f"from its last {r[-1, :2].tolist()} (GeoJSON repeats the first position at the end)")
            rings.append(r[:, :2])
        if not rings:
            raise ValueError(f"{label}: a polygon without rings")
        _check_valid(rings, label)
        out.append(rings)
    if not out:
        raise ValueError(f"{label}: no polygon")
    return out


def _check_valid(rings, label) -> None:
    """Refuse a polygon that crosses itself, whose holes leave it, or that has no area (Shapely's validity)."""
    import shapely
    from shapely.validation import explain_validity

    poly = shapely.Polygon(rings[0], rings[1:])
    if not poly.is_valid:
        raise ValueError(f"{label}: not a valid polygon ({explain_validity(poly)}): a ring crosses itself or "
                         "another ring, or a hole lies outside its polygon")
    if not poly.area > 0:
        raise ValueError(f"{label}: the polygon has no area")


def read_geometry(path) -> dict:
    """Read a geometry file: ``{"features": [(rings, viscosity, density)], "labels", "background", "box", ...}``.

    Raises
    ------
    ValueError
        For a missing or malformed file, a feature that is not a polygon, or a
        viscosity (or density) that is not a positive (finite) number; naming the feature.
    """
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise ValueError(f"geometry file {path} not found") from None
    except (OSError, json.JSONDecodeError) as exc:
        raise ValueError(f"geometry file {path} is not valid JSON: {exc}") from None
    if not isinstance(data, dict) or data.get("type") != "FeatureCollection" or not data.get("features"):
        raise ValueError(f"geometry file {path}: expected a GeoJSON FeatureCollection with at least one feature")
    props = data.get("properties") or {}
    features, labels = [], []
    for i, f in enumerate(data["features"]):
        fp = (f or {}).get("properties") or {}
        label = _label(i, fp)
        labels.append(label)
        if "viscosity" not in fp:
            raise ValueError(f"{label}: needs a 'viscosity' property")
        eta = _positive(fp["viscosity"], f"{label}: viscosity")
        rho = _finite_or_none(fp.get("density"), f"{label}: density")
        features.append((_rings((f or {}).get("geometry"), label), eta, rho))
    box = props.get("box")
    if box is not None:
        try:
            box = [float(b) for b in box]
        except (TypeError, ValueError):
            raise ValueError(f"geometry file {path}: 'box' must be [xmin, xmax, ymin, ymax], got {box!r}") from None
    rho_bg = _finite_or_none(props.get("background_density"), f"geometry file {path}: 'background_density'")
    return {"features": features, "labels": labels, "background": props.get("background"),
            "background_density": rho_bg, "box": box}


def _inside(shape, xy) -> np.ndarray:
    """(n,) bool: the points inside a feature's shape (:func:`_shape`; holes left out), asking Shapely only
    about the points within its bounding box."""
    import shapely

    xmin, ymin, xmax, ymax = shape.bounds
    near = np.nonzero((xy[:, 0] >= xmin) & (xy[:, 0] <= xmax) & (xy[:, 1] >= ymin) & (xy[:, 1] <= ymax))[0]
    inside = np.zeros(len(xy), dtype=bool)
    if len(near):
        inside[near] = shapely.contains_xy(shape, xy[near, 0], xy[near, 1])
    return inside


def _shape(rings):
    """A feature's polygons as one Shapely geometry, prepared for point queries."""
    import shapely

    shape = shapely.union_all([shapely.Polygon(poly[0], poly[1:]) for poly in rings])
    shapely.prepare(shape)
    return shape


def parse_side(text: str, side: str, box):
    """A side's condition from text (module docstring), as :func:`define_model` takes it."""
    t = text.strip().lower()
    if t in ("free-slip", "no-slip"):
        return t
    xmin, xmax, ymin, ymax = box
    out = {}
    for part in t.split(","):
        key, sep, value = part.partition("=")
        key = key.strip()
        if not sep or key not in ("vx", "vy"):
            raise ValueError(f"--bc-{side}: expected free-slip, no-slip or vx=VALUE,vy=VALUE; got {text!r}")
        value = value.strip()
        if value.startswith("linear:"):
            try:
                a, b = (float(v) for v in value.split(":")[1:3])
            except ValueError:
                raise ValueError(f"--bc-{side}: linear:A:B needs two numbers, got {value!r}") from None
            along, lo, hi = (1, ymin, ymax) if side in ("left", "right") else (0, xmin, xmax)
            out[key] = (lambda xy, a=a, b=b, along=along, lo=lo, hi=hi: a + (b - a) * (xy[:, along] - lo) / (hi - lo))
        else:
            try:
                out[key] = float(value)
            except ValueError:
                raise ValueError(f"--bc-{side}: {key} must be a number or linear:A:B, got {value!r}") from None
    return out


def geometry_model(element: str = "Q1", n=None, interface=None, *, geometry=None, box=None, background=None,
                   boundary=None, gravity=None):
    """A model from a GeoJSON geometry file (module docstring).

    Parameters
    ----------
    geometry : path
        The GeoJSON file.
    n : int, (int, int) or "NXxNY"
        Cells; 64 x 64 by default.
    box : (xmin, xmax, ymin, ymax), optional
        The box; from the file's ``box`` by default.
    background : float, optional
        Viscosity outside every polygon; from the file's ``background`` by default (else 1).
    boundary : dict, optional
        ``{side: text}`` per side (see :func:`parse_side`); free slip on every side by default.
    gravity : (float, float), optional
        Gravity, for densities.
    """
    if interface is not None:
        raise ValueError("model 'geometry' has no --interface")
    if geometry is None:
        raise ValueError("model 'geometry' needs --geometry FILE.geojson")
    g = read_geometry(geometry)
    box = box if box is not None else g["box"]
    if box is None:
        raise ValueError("model 'geometry' needs a box: --box xmin,xmax,ymin,ymax or 'box' in the file's properties")
    box = tuple(float(b) for b in box)
    if len(box) != 4 or not (box[1] > box[0] and box[3] > box[2]) or not np.all(np.isfinite(box)):
        raise ValueError(f"box must be xmin,xmax,ymin,ymax with xmin < xmax and ymin < ymax, got {box!r}")
    bg = _positive(background if background is not None else (g["background"] or 1.0), "background viscosity")
    features = g["features"]
    xmin, xmax, ymin, ymax = box
    for i, (rings, _, _) in enumerate(features):
        pts = np.concatenate([r for poly in rings for r in poly])
        if pts[:, 0].max() < xmin or pts[:, 0].min() > xmax or pts[:, 1].max() < ymin or pts[:, 1].min() > ymax:
            raise ValueError(f"feature {i} lies wholly outside the box {box}")
    has_density = any(rho is not None for _, _, rho in features) or g["background_density"] is not None
    if gravity is not None and not has_density:
        raise ValueError("--gravity needs densities: give the features a 'density' property and the file a "
                         "'background_density' (without densities gravity drives no flow)")
    if has_density and gravity is not None:
        if g["background_density"] is None:
            raise ValueError("the features carry densities: give the file's properties a 'background_density' "
                             "(the density outside every polygon); it is not taken to be zero")
        unset = [g["labels"][i] for i, (_, _, rho) in enumerate(features) if rho is None]
        if unset:
            raise ValueError(f"{unset[0]}: has no 'density' while other features have one; give every feature a "
                             "density under gravity")
    # features of the same viscosity (and density, where it acts) are one material: a plate and its slab
    # drawn as two polygons are one body to every scheme (Fitted sees two materials, not three)
    use_rho = has_density and gravity is not None
    props = [(bg, g["background_density"] or 0.0 if use_rho else 0.0)]
    feature_material = []
    for _, eta, rho in features:
        key = (eta, (rho or 0.0) if use_rho else 0.0)
        if key not in props:
            props.append(key)
        feature_material.append(props.index(key))
    table = [eta for eta, _ in props]
    densities = [rho for _, rho in props]
    to_material = np.array([0] + feature_material, dtype=np.int64)
    shapes = [_shape(rings) for rings, _, _ in features]  # built once, for every query and the regions

    def feature_at(xy):
        """(n,) the feature painted last at each point, from 1 (0: the background)."""
        xy = np.asarray(xy, dtype=float)
        which = np.zeros(len(xy), dtype=np.int64)
        for k, shape in enumerate(shapes, start=1):
            which[_inside(shape, xy)] = k
        return which

    def materials(xy):
        return to_material[feature_at(xy)]

    sides = {s: parse_side(t, s, box) for s, t in (boundary or {}).items()}
    for s in SIDES:
        sides.setdefault(s, "free-slip")
    nx, ny = mesh_shape(n, (64, 64))
    return define_model("geometry", box=box, n=(nx, ny), element=element, boundary=sides, materials=materials,
                        material_viscosity=table, material_density=densities if use_rho else None,
                        gravity=gravity if has_density else None, parameters={"geometry": str(geometry)},
                        extra={"features": g["labels"], "feature_at": feature_at},
                        regions=list(zip(feature_material, shapes)))


register_model(ModelSpec("geometry", geometry_model, None, None,
                         "your own geometry: GeoJSON polygons of viscosity in a box (--geometry FILE)",
                         {"Q1": (64, 64), "Q2": (32, 32)},
                         {"geometry": "geometry", "box": "box", "background": "background", "gravity": "gravity",
                          **{f"bc_{side}": f"boundary.{side}" for side in SIDES}}))
