"""Fault traces from GeoJSON: reading, projection to km, placement in a model box, fault material.

A file is a GeoJSON FeatureCollection of LineString features. Coordinates are
longitude/latitude in degrees (GeoJSON's order) unless the collection carries
``"units": "km"``, in which case they are x/y in km. Each feature may give
``"width_km"`` (default 10) and ``"name"`` in its properties; the feature with
``"align": true`` (else the one named San Andreas, else the first) is rotated
to run along +x, and the traces' bounding box is centred in the box.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

__all__ = ["Fault", "read_faults", "place_faults", "distance_to_polyline", "fault_material", "fault_shape", "EXAMPLE"]

EARTH_RADIUS_KM = 6371.0
EXAMPLE = "california.geojson"


@dataclass(frozen=True)
class Fault:
    """One fault trace.

    Attributes
    ----------
    name : str
    xy : (n_vertices, 2) ndarray
        Vertices in km (after :func:`place_faults`, model coordinates).
    width : float
        Full width of the fault zone in km.
    align : bool
        Whether this trace sets the model's x direction.
    """

    name: str
    xy: np.ndarray
    width: float
    align: bool = False


def _label(i, props):
    name = props.get("name") if isinstance(props, dict) else None
    return f"feature {i}" + (f" ({name!r})" if name else "")


def read_faults(path=None) -> list[Fault]:
    """Read fault traces; ``None`` reads the example shipped with picfem (San Andreas and Garlock).

    Coordinates in degrees are projected to km (equirectangular about the
    traces' mean longitude and latitude).

    Raises
    ------
    ValueError
        For malformed GeoJSON, a feature that is not a LineString of at least
        two finite points, or a width that is not positive; the message names
        the feature.
    """
    if path is None:
        text = resources.files("picfem.data").joinpath(EXAMPLE).read_text()
        source = EXAMPLE
    else:
        source = str(path)
        try:
            text = Path(path).read_text()
        except OSError as exc:
            raise ValueError(f"cannot read fault file {source}: {exc.strerror or exc}") from None
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ValueError(f"{source} is not valid GeoJSON: {exc}") from None
    if not isinstance(doc, dict) or doc.get("type") != "FeatureCollection" or not isinstance(doc.get("features"), list):
        raise ValueError(f"{source}: expected a GeoJSON FeatureCollection with a list of features")
    if not doc["features"]:
        raise ValueError(f"{source}: the FeatureCollection has no features")
    units = doc.get("units", "degrees")
    if units not in ("degrees", "km"):
        raise ValueError(f"{source}: units must be 'degrees' or 'km', got {units!r}")
    raw = []
    for i, feat in enumerate(doc["features"]):
        props = (feat.get("properties") if isinstance(feat, dict) else None) or {}
        label = _label(i, props)
        geom = feat.get("geometry") if isinstance(feat, dict) else None
        if not isinstance(geom, dict) or geom.get("type") != "LineString":
            raise ValueError(f"{source}: {label} must have a LineString geometry")
        try:
            xy = np.asarray(geom.get("coordinates"), dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"{source}: {label} has coordinates that are not numbers") from None
        if xy.ndim != 2 or xy.shape[1] < 2 or len(xy) < 2 or not np.all(np.isfinite(xy)):
            raise ValueError(f"{source}: {label} needs at least two finite [x, y] points")
        xy = xy[:, :2]
        if units == "degrees" and (np.any(np.abs(xy[:, 0]) > 180) or np.any(np.abs(xy[:, 1]) > 90)):
            raise ValueError(f"{source}: {label} has longitudes or latitudes out of range; "
                             "set \"units\": \"km\" for coordinates in km")
        width = props.get("width_km", 10.0)
        try:
            width = float(width)
        except (TypeError, ValueError):
            raise ValueError(f"{source}: {label} has a width_km that is not a number: {width!r}") from None
        if not (np.isfinite(width) and width > 0):
            raise ValueError(f"{source}: {label} must have a positive width_km, got {width!r}")
        raw.append((str(props.get("name", f"fault {i}")), xy, width, bool(props.get("align", False))))
    if units == "degrees":
        allpts = np.concatenate([r[1] for r in raw])
        lon0, lat0 = allpts.mean(axis=0)
        k = np.pi / 180 * EARTH_RADIUS_KM
        raw = [(n, np.column_stack([(xy[:, 0] - lon0) * k * np.cos(np.radians(lat0)), (xy[:, 1] - lat0) * k]), w, a)
               for n, xy, w, a in raw]
    return [Fault(n, xy, w, a) for n, xy, w, a in raw]


def place_faults(faults: list[Fault], bounds) -> list[Fault]:
    """Rotate the aligning trace onto +x and centre the traces in ``bounds = (xmin, xmax, ymin, ymax)``.

    Raises
    ------
    ValueError
        If a trace (with its half-width) then lies outside the box; the message names it.
    """
    ref = next((f for f in faults if f.align), None) or next(
        (f for f in faults if "san andreas" in f.name.lower()), faults[0])
    d = ref.xy[-1] - ref.xy[0]
    angle = -np.arctan2(d[1], d[0])
    c, s = np.cos(angle), np.sin(angle)
    R = np.array([[c, -s], [s, c]])
    rotated = [f.xy @ R.T for f in faults]
    allpts = np.concatenate(rotated)
    centre = 0.5 * (allpts.min(axis=0) + allpts.max(axis=0))
    xmin, xmax, ymin, ymax = bounds
    shift = np.array([0.5 * (xmin + xmax), 0.5 * (ymin + ymax)]) - centre
    out = []
    for f, xy in zip(faults, rotated):
        xy = xy + shift
        h = 0.5 * f.width
        if xy[:, 0].min() - h < xmin or xy[:, 0].max() + h > xmax or xy[:, 1].min() - h < ymin or \
                xy[:, 1].max() + h > ymax:
            raise ValueError(f"fault trace {f.name!r} lies (partly) outside the {xmax - xmin:g} km x "
                             f"{ymax - ymin:g} km model box")
        out.append(Fault(f.name, xy, f.width, f is ref))
    return out


def distance_to_polyline(points: np.ndarray, vertices: np.ndarray, *, reach: float = np.inf) -> np.ndarray:
    """Distance from each point to a polyline (np.inf beyond ``reach`` of every segment's box).

    Parameters
    ----------
    points : (n, 2) ndarray
    vertices : (m, 2) ndarray
    reach : float
        Only points within this distance of a segment's bounding box are measured.
    """
    d = np.full(len(points), np.inf)
    for a, b in zip(vertices[:-1], vertices[1:]):
        lo, hi = np.minimum(a, b) - reach, np.maximum(a, b) + reach
        near = np.nonzero(np.all((points >= lo) & (points <= hi), axis=1))[0]
        if len(near) == 0:
            continue
        p = points[near]
        ab = b - a
        t = np.clip(((p - a) @ ab) / max(ab @ ab, 1e-300), 0.0, 1.0)
        dist = np.hypot(*(p - (a + t[:, None] * ab)).T)
        d[near] = np.minimum(d[near], dist)
    return d


def fault_material(faults: list[Fault], points: np.ndarray) -> np.ndarray:
    """(n,) int: 1 inside a widened trace, 0 elsewhere."""
    points = np.asarray(points, dtype=float)
    inside = np.zeros(len(points), dtype=bool)
    for f in faults:
        inside |= distance_to_polyline(points, f.xy, reach=0.5 * f.width) <= 0.5 * f.width
    return inside.astype(np.int64)


def fault_shape(faults: list[Fault], *, quad_segs: int = 8):
    """The widened traces as one Shapely (multi)polygon: :func:`fault_material`'s region.

    Round ends and bends are polygons of ``quad_segs`` segments per quarter circle (24 m from the
    circle for a 10 km wide fault at the default).
    """
    import shapely

    return shapely.union_all([shapely.LineString(f.xy).buffer(0.5 * f.width, quad_segs=quad_segs) for f in faults])
