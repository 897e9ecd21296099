"""Body-fitted triangulations of a model's material regions, made with Gmsh.

The box and every region (:attr:`picfem.models.base.ModelInfo.regions`) are fragmented
into conforming surfaces (Gmsh's OpenCASCADE kernel), so that no triangle straddles an
interface; the element size is ``h_interface`` on every interface curve, ``h_tip`` at the
model's tips, and grows from there at ``grading`` per unit distance up to ``h_far``.
Each triangle's material is read off the regions at its centroid, in their painting order. Where a
region is a disc the triangles are quadratic (six nodes, those on an edge along the circle placed on it),
so that the solver's isoparametric map follows the circle.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

import numpy as np

__all__ = ["Triangulation", "MeshSizes", "triangulate", "material_of", "interface_distance", "corners",
           "shapes_in_box"]

_GMSH_LOCK = threading.Lock()  # Gmsh keeps one global model


@dataclass(frozen=True)
class MeshSizes:
    """Element sizes of a body-fitted mesh, in the model's length unit.

    Attributes
    ----------
    h_interface : float
        Size on the interfaces.
    h_far : float
        Largest size, far from them.
    h_tip : float
        Size at the tips (fault ends, the shear zone's corners); ``h_interface`` where a model has none.
    grading : float
        Growth of the size per unit distance from an interface (half of it from a tip or corner).
    """

    h_interface: float
    h_far: float
    h_tip: float
    grading: float = 0.25

    def halved(self, k: int = 1) -> "MeshSizes":
        """Every size, and the growth, divided by ``2**k``: the size at every point halves ``k`` times."""
        f = 0.5**k
        return MeshSizes(self.h_interface * f, self.h_far * f, self.h_tip * f, self.grading * f)


@dataclass(frozen=True)
class Triangulation:
    """A conforming triangulation: ``nodes`` (n, 2), ``triangles`` (m, 3) counter-clockwise, ``material`` (m,).

    ``curved`` (m, 6), where a region is a disc: each triangle's three vertices and the nodes of its edges
    01, 12, 20 (indices into ``nodes``), those on a circle placed on it: quadratic (isoparametric) triangles.
    """

    nodes: np.ndarray
    triangles: np.ndarray
    material: np.ndarray
    curved: np.ndarray | None = None

    @property
    def n_elements(self) -> int:
        return len(self.triangles)


def shapes_in_box(regions, box):
    """``(material, polygon or Disc)`` pairs clipped to the box; a region wholly outside is an error."""
    import shapely

    from ..models.base import Disc

    xmin, xmax, ymin, ymax = box
    rect = shapely.box(xmin, ymin, xmax, ymax)
    out = []
    for k, shape in regions:
        if isinstance(shape, Disc):
            (cx, cy), r = shape.centre, shape.radius
            if not (cx - r > xmin and cx + r < xmax and cy - r > ymin and cy + r < ymax):
                raise ValueError(f"material {k}: the disc of radius {r:g} about ({cx:g}, {cy:g}) must lie inside "
                                 "the box")
            out.append((k, shape))
            continue
        if not shape.is_valid:
            from shapely.validation import explain_validity

            raise ValueError(f"material {k}: its shape is not a valid polygon ({explain_validity(shape)}); Gmsh "
                             "cannot mesh a polygon that crosses itself")
        clipped = shape.intersection(rect)
        polys = [g for g in getattr(clipped, "geoms", [clipped]) if g.geom_type == "Polygon" and g.area > 0]
        if not polys:
            raise ValueError(f"material {k}: its shape lies outside the box {box}")
        out.append((k, polys))
    return out


def material_of(regions, points: np.ndarray) -> np.ndarray:
    """(n,) material at ``points`` from the regions (painted in order over material 0)."""
    import shapely

    from ..models.base import Disc

    mat = np.zeros(len(points), dtype=np.int64)
    for k, shape in regions:
        if isinstance(shape, Disc):
            inside = np.hypot(points[:, 0] - shape.centre[0], points[:, 1] - shape.centre[1]) < shape.radius
        else:
            inside = shapely.contains_xy(shape, points[:, 0], points[:, 1])
        mat[inside] = k
    return mat


def interface_distance(regions, box, points: np.ndarray) -> np.ndarray:
    """(n,) distance from each point to the nearest interface inside the box (``inf`` without regions)."""
    import shapely

    from ..models.base import Disc

    xmin, xmax, ymin, ymax = box
    sides = shapely.box(xmin, ymin, xmax, ymax).boundary
    d = np.full(len(points), np.inf)
    pts = shapely.points(points)
    for _, shape in regions:
        if isinstance(shape, Disc):
            r = np.hypot(points[:, 0] - shape.centre[0], points[:, 1] - shape.centre[1])
            d = np.minimum(d, np.abs(r - shape.radius))
            continue
        curve = shape.boundary.difference(sides.buffer(1e-12 * max(xmax - xmin, ymax - ymin)))
        if not curve.is_empty:
            d = np.minimum(d, shapely.distance(curve, pts))
    return d


def corners(regions, box, *, angle_deg: float = 30.0) -> np.ndarray:
    """(k, 2) the regions' sharp vertices inside the box: where a boundary turns by more than ``angle_deg``.

    The stress is singular there, as at a fault's tip; a polygon's rounding of a curve turns by less.
    """
    return _corners(shapes_in_box(regions, box), box, angle_deg)


def _corners(shapes, box, angle_deg: float = 30.0) -> np.ndarray:
    """:func:`corners` of shapes already clipped to the box (:func:`shapes_in_box`)."""
    import shapely

    xmin, xmax, ymin, ymax = box
    eps = 1e-9 * max(xmax - xmin, ymax - ymin)
    out = []
    for _, shape in shapes:
        if not isinstance(shape, list):  # a disc has no corner
            continue
        for poly in shape:
            for ring in [poly.exterior, *poly.interiors]:
                xy = np.asarray(shapely.remove_repeated_points(ring).coords)[:-1]
                if len(xy) < 3:
                    continue
                a, b = xy - np.roll(xy, 1, axis=0), np.roll(xy, -1, axis=0) - xy
                turn = np.degrees(np.abs(np.arctan2(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0], (a * b).sum(axis=1))))
                inside = (xy[:, 0] > xmin + eps) & (xy[:, 0] < xmax - eps) & (xy[:, 1] > ymin + eps) & \
                         (xy[:, 1] < ymax - eps)
                out += list(xy[(turn > angle_deg) & inside])
    return np.array(out, dtype=float).reshape(-1, 2)


def _check_sizes(shapes, sizes: MeshSizes) -> None:
    """A feature in which no point lies half an interface size inside cannot be meshed at that size: say which."""
    for k, shape in shapes:
        if not isinstance(shape, list):
            continue
        for poly in shape:
            if poly.buffer(-0.495 * sizes.h_interface).is_empty:
                raise ValueError(f"material {k}: a part of it (about {poly.centroid.x:.4g}, {poly.centroid.y:.4g}) "
                                 f"is thinner than the interface element size {sizes.h_interface:.3g} everywhere; "
                                 "ask for a smaller h_interface")


def triangulate(box, regions, sizes: MeshSizes, *, tips=None) -> Triangulation:
    """Mesh the box conformingly with its material regions (module docstring).

    Parameters
    ----------
    box : (xmin, xmax, ymin, ymax)
    regions : sequence of (int, shape)
        As :attr:`picfem.models.base.ModelInfo.regions`.
    sizes : MeshSizes
    tips : (k, 2) array_like, optional
        Points refined to ``sizes.h_tip``, as are the regions' sharp :func:`corners` and the box's corners.

    Raises
    ------
    ValueError
        For a shape that is no valid polygon, lies outside the box, or is thinner than
        ``sizes.h_interface``; or when Gmsh fails to mesh it (its message is passed on).
    """
    import gmsh

    shapes = shapes_in_box(regions, box)
    _check_sizes(shapes, sizes)
    xmin, xmax, ymin, ymax = (float(b) for b in box)
    with _GMSH_LOCK:
        gmsh.initialize(interruptible=False)
        try:
            gmsh.option.setNumber("General.Terminal", 0)
            gmsh.model.add("picfem-reference")
            occ = gmsh.model.occ
            rect = occ.addRectangle(xmin, ymin, 0.0, xmax - xmin, ymax - ymin)
            tools = []
            for _, shape in shapes:
                if isinstance(shape, list):
                    tools += [(2, _polygon(occ, poly)) for poly in shape]
                else:
                    tools.append((2, occ.addDisk(shape.centre[0], shape.centre[1], 0.0, shape.radius, shape.radius)))
            if tools:
                occ.fragment([(2, rect)], tools)
            occ.synchronize()
            # the box's corners too: where two sides' conditions meet, the stress may be singular
            sharp = np.vstack([_corners(shapes, box), [(xmin, ymin), (xmax, ymin), (xmin, ymax), (xmax, ymax)]])
            _size_field(box, sizes, sharp if tips is None else np.vstack([np.reshape(tips, (-1, 2)), sharp]))
            gmsh.option.setNumber("Mesh.Algorithm", 6)  # Frontal-Delaunay
            gmsh.option.setNumber("Mesh.MeshSizeExtendFromBoundary", 0)
            gmsh.option.setNumber("Mesh.MeshSizeFromPoints", 0)
            gmsh.option.setNumber("Mesh.MeshSizeFromCurvature", 0)
            gmsh.model.mesh.generate(2)
            curved = any(not isinstance(shape, list) for _, shape in shapes)
            if curved:  # a circle: quadratic triangles, their edge nodes on it
                gmsh.model.mesh.setOrder(2)
            tags, coords, _ = gmsh.model.mesh.getNodes()
            etypes, _, enodes = gmsh.model.mesh.getElements(2)
        except Exception as exc:  # Gmsh raises plain Exceptions with its own message
            raise ValueError(f"Gmsh could not mesh the geometry: {exc}") from None
        finally:
            gmsh.finalize()
    kind, width = (9, 6) if curved else (2, 3)  # Gmsh's 6-node and 3-node triangles
    if kind not in list(etypes):
        raise ValueError("Gmsh made no triangles of the geometry")
    index = np.full(int(tags.max()) + 1, -1, dtype=np.int64)
    index[tags.astype(np.int64)] = np.arange(len(tags))
    nodes = coords.reshape(-1, 3)[:, :2].copy()
    conn = index[np.asarray(enodes[list(etypes).index(kind)], dtype=np.int64).reshape(-1, width)]
    used = np.unique(conn)
    renumber = np.full(len(nodes), -1, dtype=np.int64)
    renumber[used] = np.arange(len(used))
    nodes, conn = nodes[used], renumber[conn]
    a, b, c = nodes[conn[:, 0]], nodes[conn[:, 1]], nodes[conn[:, 2]]
    area2 = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    flip = area2 < 0  # counter-clockwise: vertices 0, 2, 1, and their edges 20, 21, 10
    conn[flip] = conn[flip][:, [0, 2, 1, 5, 4, 3][:width]]
    material = material_of(regions, (a + b + c) / 3.0)
    return Triangulation(nodes, conn[:, :3].copy(), material, conn if curved else None)


def _polygon(occ, poly) -> int:
    """An OpenCASCADE plane surface of a Shapely polygon (holes included)."""
    loops = []
    for ring in [poly.exterior, *poly.interiors]:
        xy = np.asarray(ring.coords)[:-1]
        pts = [occ.addPoint(float(x), float(y), 0.0) for x, y in xy]
        lines = [occ.addLine(pts[i], pts[(i + 1) % len(pts)]) for i in range(len(pts))]
        loops.append(occ.addCurveLoop(lines))
    return occ.addPlaneSurface(loops)


def _size_field(box, sizes: MeshSizes, tips) -> None:
    """Size ``h_interface`` on the curves inside the box, ``h_tip`` at the tips, graded up to ``h_far``."""
    import gmsh

    xmin, xmax, ymin, ymax = box
    eps = 1e-9 * max(xmax - xmin, ymax - ymin)
    inner = []
    for _, tag in gmsh.model.getEntities(1):
        x0, y0, _, x1, y1, _ = gmsh.model.getBoundingBox(1, tag)
        on_side = (abs(x0 - x1) < eps and (abs(x0 - xmin) < eps or abs(x0 - xmax) < eps)) or \
                  (abs(y0 - y1) < eps and (abs(y0 - ymin) < eps or abs(y0 - ymax) < eps))
        if not on_side:
            inner.append(tag)
    field = gmsh.model.mesh.field
    fields = []
    g = sizes.grading
    if inner:
        d = field.add("Distance")
        field.setNumbers(d, "CurvesList", inner)
        field.setNumber(d, "Sampling", 100)
        t = field.add("Threshold")
        field.setNumber(t, "InField", d)
        field.setNumber(t, "SizeMin", sizes.h_interface)
        field.setNumber(t, "SizeMax", sizes.h_far)
        field.setNumber(t, "DistMin", 0.0)
        field.setNumber(t, "DistMax", (sizes.h_far - sizes.h_interface) / g)
        fields.append(t)
    tips = np.asarray(tips if tips is not None else np.zeros((0, 2)), dtype=float).reshape(-1, 2)
    if len(tips):
        points = [gmsh.model.occ.addPoint(float(x), float(y), 0.0) for x, y in tips]
        gmsh.model.occ.synchronize()
        d = field.add("Distance")
        field.setNumbers(d, "PointsList", points)
        t = field.add("Threshold")
        field.setNumber(t, "InField", d)
        field.setNumber(t, "SizeMin", sizes.h_tip)
        field.setNumber(t, "SizeMax", sizes.h_far)
        field.setNumber(t, "DistMin", 0.0)
        field.setNumber(t, "DistMax", (sizes.h_far - sizes.h_tip) / (0.5 * g))  # graded twice as gently
        fields.append(t)
    if not fields:
        c = field.add("MathEval")
        field.setString(c, "F", repr(sizes.h_far))
        fields.append(c)
    low = field.add("Min")
    field.setNumbers(low, "FieldsList", fields)
    field.setAsBackgroundMesh(low)
