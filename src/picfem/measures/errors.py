"""Error measures against exact solutions (paper eq. 22-23; docs/method/benchmarks.md).

The integrals use a composite Gauss rule on every cell, refined further in the
cells where the exact material changes, so that the jump of the exact fields
inside mixed cells is integrated accurately. The maximum error is taken over
every point of that rule and every node.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..fem.mapping import cell_values, gradient
from ..fem.quadrature import composite_rule
from ..recovery.field import StressField
from ..stokes.solve import StokesSolution

__all__ = ["FIELDS", "ErrorRule", "ErrorEvaluator", "compute_errors", "error_measures", "numerical_fields",
           "exact_fields"]

FIELDS = ("vx", "vy", "p", "sxx", "syy", "sxy")


@dataclass(frozen=True)
class ErrorRule:
    """Composite rules for the error integrals.

    Attributes
    ----------
    base : (int, int)
        Sub-squares per axis and Gauss points per axis on every cell.
    fine : (int, int)
        The same on cells where the exact viscosity is not uniform.
    """

    base: tuple[int, int] = (1, 4)
    fine: tuple[int, int] = (8, 3)


#: The bands: the same measures over points farther than this many cells from the true interface.
BANDS = (1, 2)

# Points per block when the exact fields are evaluated: a block's temporaries stay in the cache
# (SolCx at 380k points: 76 -> 49 ms in blocks of 2^15).
_BLOCK = 1 << 15


def column_max(a: np.ndarray) -> np.ndarray:
    """``a.max(axis=0)`` of an (n, k) array, the same values, quicker: NumPy reduces a tall, narrow
    array row by row (9 ms for 283k x 6 here), a wide one in long runs (0.7 ms as blocks of 64 rows)."""
    a = np.ascontiguousarray(a)
    n, k = a.shape
    if n == 0:  # a part without points (every cell mixed, say): nothing to take the largest of
        return np.full(k, -np.inf)
    m = n // 64 * 64
    if m == 0:
        return a.max(axis=0)
    out = a[:m].reshape(-1, 64 * k).max(axis=0).reshape(64, k).max(axis=0)
    if m < n:
        np.maximum(out, a[m:].max(axis=0), out=out)
    return out


def exact_fields(exact, xy: np.ndarray, region: np.ndarray | None = None) -> np.ndarray:
    """(n, 6) exact ``vx, vy, p, tau_xx, tau_yy, tau_xy`` at points (each in its ``region`` where given)."""
    xy = np.asarray(xy, dtype=float)
    if len(xy) <= _BLOCK:
        return exact.fields(xy) if region is None else exact.fields(xy, region=region)
    out = np.empty((len(xy), 6))
    for s in range(0, len(xy), _BLOCK):
        part = slice(s, s + _BLOCK)
        out[part] = exact.fields(xy[part]) if region is None else exact.fields(xy[part], region=region[part])
    return out


def numerical_fields(sol: StokesSolution, stress: StressField | None, cells: np.ndarray, ref_points: np.ndarray,
                     cv=None):
    """Numerical fields at the same reference points of the given cells.

    Parameters
    ----------
    sol : StokesSolution
    stress : StressField or None
        Recovered nodal stress (per cell where it is two-valued on an
        interface, as the ``sides`` recovery's); ``None`` for the raw stress
        ``2 eta edot`` with ``eta`` from the nearest quadrature point of the cell.
    cells : (n,) ndarray of int
    ref_points : (n_pts, 2) ndarray
    cv : CellValues, optional
        The mapped rule on ``cells`` (with gradients where ``stress`` is
        ``None``), when the caller has it already.

    Returns
    -------
    xy : (n, n_pts, 2) ndarray
    values : (n, n_pts, 6) ndarray
    """
    if hasattr(sol, "fields_in_cells"):  # a cut solution: its pieces' fields, each point in its own material
        if cv is None:
            cv = cell_values(sol.mesh.cell_coords[cells], sol.mesh.element, ref_points, gradients=False)
        return cv, sol.fields_in_cells(cells, ref_points, stress)
    disc = sol.disc
    mesh = disc.mesh
    if cv is None or (stress is None and cv.dN is None):
        cv = cell_values(mesh.cell_coords[cells], mesh.element, ref_points, gradients=stress is None)
    dofn = mesh.cell_dof_nodes[cells]
    out = np.empty((len(cells), len(ref_points), 6))
    cell_vel = np.take(sol.velocity, dofn, axis=0)
    np.matmul(cv.N[None], cell_vel, out=out[..., :2])
    psi = disc.pressure_basis_at(ref_points, cv.x, cells)
    np.matmul(psi, sol.pressure[cells][:, :, None], out=out[..., 2:3])
    if stress is None:
        L = gradient(cell_vel, cv.dN)
        nearest = np.argmin(((ref_points[:, None, :] - disc.quadrature.points[None]) ** 2).sum(-1), axis=1)
        eta = sol.eta_qp[cells][:, nearest]
        out[..., 3] = 2 * eta * L[..., 0, 0]
        out[..., 4] = 2 * eta * L[..., 1, 1]
        out[..., 5] = eta * (L[..., 0, 1] + L[..., 1, 0])
    else:
        nodal = stress.at_cell_nodes(cells)
        np.matmul(cv.N[None], nodal, out=out[..., 3:])
    return cv, out


def _mixed_exact_cells(mesh, exact, cv_x) -> np.ndarray:
    eta = exact.viscosity(cv_x.reshape(-1, 2)).reshape(cv_x.shape[:2])
    eta_nodes = exact.viscosity(mesh.cell_coords.reshape(-1, 2)).reshape(mesh.n_cells, -1)
    both = np.concatenate([eta, eta_nodes], axis=1)
    return np.nonzero(both.min(axis=1) != both.max(axis=1))[0]


class ErrorEvaluator:
    """The error rule of one mesh and exact solution, ready for many solutions.

    The rule's points, weights, the cells where the exact material changes
    and the exact fields at every point depend only on the mesh and the exact
    solution; a study evaluates them once for all the schemes it runs on one
    model instance.

    Parameters
    ----------
    mesh : Mesh
    exact : ExactSolution
    rule : ErrorRule
    refine : bool
        Use the fine rule where the exact viscosity is not uniform in a cell
        (a material interface). Off for a smooth viscosity field, whose every
        cell would otherwise count.
    cell_region : (n_cells,) ndarray of int, optional
        Measure per material side: the material region each cell holds in the
        run (-1 where the run's own interface still cuts the cell). Every point
        of such a cell, and each of its nodes, is measured against that
        region's exact solution, extended across the true interface where the
        run's interface lies a little off it; the nodes are measured cell by
        cell, so that a stress two-valued on the interface is measured on each
        side. For an exact solution with regions (``exact.has_regions``).
    """

    def __init__(self, mesh, exact, rule: ErrorRule = ErrorRule(), *, refine: bool = True, cell_region=None):
        self.mesh = mesh
        if cell_region is not None:
            if not getattr(exact, "has_regions", False):
                raise ValueError(f"{type(exact).__name__} has no material regions to measure per side")
            cell_region = np.asarray(cell_region, dtype=np.int64)
            if cell_region.shape != (mesh.n_cells,):
                raise ValueError(f"cell_region must have shape ({mesh.n_cells},), got {cell_region.shape}")
        self.cell_region = cell_region

        def exact_at(cells, x):  # x (len(cells), n_pts, 2): the exact fields, by each cell's region where given
            pts = x.reshape(-1, 2)
            if cell_region is None:
                return exact_fields(exact, pts)
            given = np.repeat(cell_region[cells], x.shape[1])
            return exact_fields(exact, pts, region=np.where(given >= 0, given, exact.region(pts)))

        base = composite_rule(*rule.base)
        fine = composite_rule(*rule.fine)
        cv = cell_values(mesh.cell_coords, mesh.element, base.points, gradients=False, uniform=mesh.uniform_cells)
        mixed = _mixed_exact_cells(mesh, exact, cv.x) if refine else np.zeros(0, dtype=np.int64)
        keep = np.ones(mesh.n_cells, dtype=bool)
        keep[mixed] = False
        self.mixed = mixed  # cells on the fine rule
        self.area = float((cv.detJ * base.weights[None, :]).sum())
        kept = _subset(cv, keep)
        # (cells, reference points, mapped rule, weights, exact fields, role) per part; the base rule
        # (4 x 4 Gauss) also gives ASPECT's norms, which use it on every cell, mixed or not
        kept_cells = np.nonzero(keep)[0]
        self._parts = [(kept_cells, base.points, kept, (kept.detJ * base.weights[None, :]).reshape(-1),
                        exact_at(kept_cells, kept.x), "both")]
        if len(mixed):
            cvf = cell_values(mesh.cell_coords[mixed], mesh.element, fine.points, gradients=False)
            self._parts.append((mixed, fine.points, cvf, (cvf.detJ * fine.weights[None, :]).reshape(-1),
                                exact_at(mixed, cvf.x), "paper"))
            cvm = _subset(cv, ~keep)
            self._parts.append((mixed, base.points, cvm, (cvm.detJ * base.weights[None, :]).reshape(-1),
                                exact_at(mixed, cvm.x), "aspect"))
        # the exact fields at the nodes: once per node, or once per cell's node where measured per side
        self._ana_nodes = exact_fields(exact, mesh.nodes) if cell_region is None else None
        self._exact_at = exact_at
        # what the exact fields contribute, the same for every solution: int ana^2 and max |ana| per part
        self._ana_norms = [(w @ (ana * ana), column_max(np.abs(ana))) for _, _, _, w, ana, _ in self._parts]
        self._ana_cell_nodes = None  # each cell's nodes, by its region: built when first needed
        # the bands: points farther than k cells (of the box's lattice) from the true interface
        self.cell = float(max((mesh.bounds[1] - mesh.bounds[0]) / mesh.shape[0],
                              (mesh.bounds[3] - mesh.bounds[2]) / mesh.shape[1]))
        self._exact = exact
        # per part and band: the weights and a 0/1 column that keep the band's points (a product, not a gather:
        # the errors are >= 0, so a zeroed row leaves the maximum alone)
        self._band_parts = []
        for _, _, cv_, w, _, _ in self._parts:
            dist = exact.interface_distance(cv_.x.reshape(-1, 2))
            keep = [(dist > k * self.cell).astype(float)[:, None] for k in BANDS]
            self._band_parts.append([(w * m[:, 0], m, float((w * m[:, 0]).sum())) for m in keep])
        self._band_nodes = {}  # 0/1 columns of the nodes in each band: at the mesh's nodes, or at each cell's

    def __call__(self, sol: StokesSolution, stress) -> dict:
        """RMS and maximum errors of ``vx, vy, p, tau_xx, tau_yy, tau_xy``.

        ``stress``: the recovered :class:`~picfem.recovery.StressField` (or its values), ``None`` for the raw
        quadrature-point stress.

        Returns
        -------
        dict
            ``rms`` (eq. 22, relative; ``None`` where the exact field is zero),
            ``rms_abs`` (``sqrt(int err^2 / |Omega|)``), ``max`` (eq. 23) and
            ``max_normalised`` (``max`` over ``max |exact|``; ``None`` where the
            exact field is zero), each a dict keyed by field; and ``aspect``,
            ASPECT's absolute norms: ``u_L1`` = int |e_x| + |e_y|, ``u_L2`` =
            sqrt(int e_x^2 + e_y^2), ``p_L1`` = int |e_p|, ``p_L2`` = sqrt(int e_p^2),
            with the base rule (4 x 4 Gauss points, ASPECT's for Q2 and Q2-Q1) on
            every cell, mixed or not.
        """
        mesh = self.mesh
        cut = hasattr(sol, "fields_in_cells")
        if (sol.mesh if cut else sol.disc.mesh).n_cells != mesh.n_cells:
            raise ValueError("the solution lives on another mesh than this error rule")
        if not cut:
            stress = StressField.of(stress, sol.disc.mesh)
        err2 = np.zeros(6)
        ana2 = np.zeros(6)
        emax = np.zeros(6)
        amax = np.zeros(6)
        aspect = np.zeros(4)  # int |e_x| + |e_y|, int |e_p|, int e_x^2 + e_y^2, int e_p^2
        band_err2 = np.zeros((len(BANDS), 6))
        band_emax = np.zeros((len(BANDS), 6))
        band_area = np.zeros(len(BANDS))
        for (cells, points, cv, w, ana, role), (ana_sq, ana_max), band_parts in zip(self._parts, self._ana_norms,
                                                                                  self._band_parts):
            if len(cells) == 0:
                continue
            _, num = numerical_fields(sol, stress, cells, points, cv)
            d = num.reshape(-1, 6)  # a fresh array: the error in place (its sign goes in the squares and |.|)
            d -= ana
            d2 = d * d
            sq = w @ d2  # int err^2 per field
            np.abs(d, out=d)
            if role != "paper":
                l1 = w @ d[:, :3]
                aspect += [l1[0] + l1[1], l1[2], sq[0] + sq[1], sq[2]]
            if role == "aspect":
                continue
            err2 += sq
            ana2 += ana_sq
            np.maximum(emax, column_max(d), out=emax)
            np.maximum(amax, ana_max, out=amax)
            kept = np.empty_like(d)
            for b, (wm, keep, area) in enumerate(band_parts):
                band_err2[b] += wm @ d2
                np.maximum(band_emax[b], column_max(np.multiply(d, keep, out=kept)), out=band_emax[b])
                band_area[b] += area

        # nodes: velocity and recovered stress (pressure lives in cells); cell by cell where measured per side
        # or where the stress is two-valued
        per_cell = cut or self.cell_region is not None or (stress is not None and stress.two_valued)
        if per_cell:
            if self._ana_cell_nodes is None:
                self._ana_cell_nodes = self._exact_at(np.arange(mesh.n_cells), mesh.cell_coords)
            ana_n = self._ana_cell_nodes
        if cut:  # each cell's nodes in its own pieces
            num_n = sol.cell_node_fields(stress)
        elif per_cell:
            dofn = mesh.cell_dof_nodes.ravel()
            num_n = np.full_like(ana_n, np.nan)
            num_n[:, :2] = sol.velocity[dofn]
            if stress is not None:
                num_n[:, 3:] = stress.at_cell_nodes().reshape(-1, 3)
        else:
            ana_n = self._ana_nodes
            num_n = np.full_like(ana_n, np.nan)
            num_n[:, :2] = sol.velocity[mesh.node_dof]
            if stress is not None:
                num_n[:, 3:] = stress.at_mesh_nodes()
        dn = np.abs(ana_n - num_n)
        has = ~np.isnan(dn[0])
        emax[has] = np.maximum(emax[has], column_max(dn[:, has]))
        amax[has] = np.maximum(amax[has], column_max(np.abs(ana_n[:, has])))
        if per_cell not in self._band_nodes:
            dist = self._exact.interface_distance(mesh.cell_coords.reshape(-1, 2) if per_cell else mesh.nodes)
            self._band_nodes[per_cell] = [(dist > k * self.cell).astype(float)[:, None] for k in BANDS]
        dn_has = dn[:, has]
        for b, keep in enumerate(self._band_nodes[per_cell]):
            band_emax[b, has] = np.maximum(band_emax[b, has], column_max(dn_has * keep))

        out = error_measures(err2, ana2, emax, amax, self.area)
        out["aspect"] = {"u_L1": float(aspect[0]), "p_L1": float(aspect[1]), "u_L2": float(np.sqrt(aspect[2])),
                         "p_L2": float(np.sqrt(aspect[3]))}
        for b, k in enumerate(BANDS):
            # relative to the whole domain's exact field, as the standard figures are: a band's figures are the
            # part of the standard ones that lies away from the interface (never larger)
            out[f"band_{k}h"] = (error_measures(band_err2[b], ana2, band_emax[b], amax, band_area[b])
                                 if band_area[b] > 0 else None)
        return out


def error_measures(err2, ana2, emax, amax, area) -> dict:
    """``rms``, ``rms_abs``, ``max``, ``max_normalised`` per field of :data:`FIELDS` from the sums of one set of
    points: ``err2`` and ``ana2`` the integrals of the squared error and exact field, ``emax`` and ``amax``
    their largest absolute values, ``area`` the set's area."""
    tiny = 1e-14
    out = {"rms": {}, "rms_abs": {}, "max": {}, "max_normalised": {}}
    for i, f in enumerate(FIELDS):
        out["rms_abs"][f] = float(np.sqrt(err2[i] / area))
        out["max"][f] = float(emax[i])
        zero = amax[i] <= tiny
        out["rms"][f] = None if zero else float(np.sqrt(err2[i] / ana2[i]))
        out["max_normalised"][f] = None if zero else float(emax[i] / amax[i])
    return out


def compute_errors(sol: StokesSolution, exact, stress, *, rule: ErrorRule = ErrorRule(),
                   refine: bool = True, cell_region=None) -> dict:
    """RMS and maximum errors of ``vx, vy, p, tau_xx, tau_yy, tau_xy`` (see :class:`ErrorEvaluator`)."""
    return ErrorEvaluator(sol.disc.mesh, exact, rule, refine=refine, cell_region=cell_region)(sol, stress)


def _subset(cv, keep):
    from ..fem.mapping import CellValues

    dN = None if cv.dN is None else cv.dN[keep]
    return CellValues(N=cv.N, dN=dN, x=cv.x[keep], detJ=cv.detJ[keep], dV=cv.dV[keep])
