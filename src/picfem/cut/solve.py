"""The cut finite element method: doubled unknowns, Nitsche coupling, ghost penalties, one solve.

For pieces ``Omega_m`` (:mod:`picfem.cut.geometry`) with viscosities ``eta_m`` and interfaces ``Gamma_ab``
(normal ``n`` from ``a`` into ``b``, jump ``[v] = v_a - v_b``, weighted average
``{w} = kappa_a w_a + kappa_b w_b``), find ``u_m``, ``p_m`` with

    sum_m int 2 eta_m e(u_m):e(v_m) - p_m div v_m  -  int_Gamma {2 eta e(u) n}.[v] + {2 eta e(v) n}.[u]
        + int_Gamma {p} n.[v]  +  int_Gamma lambda [u].[v]  +  g_u(u, v)          =  sum_m int f.v_m
    - sum_m int q_m div u_m  +  int_Gamma {q} n.[u]  -  g_p(p, q)                   =  0

The weights are those of Annavarapu, Hautefeuille and Dolbow (2012), robust in both the viscosity
contrast and the cut's position: per cut cell ``kappa_a = (|K_a| / eta_a) / (|K_a| / eta_a + |K_b| / eta_b)``
and ``lambda = penalty p^2 |Gamma_K| / (|K_a| / eta_a + |K_b| / eta_b)``. The ghost penalties
(:func:`_ghost_penalties`) hold each piece's polynomial to its neighbour's continued over it, on every pair
of neighbouring cells, one of them cut, whose pieces are joined across their edge, so that a small piece is
held by its neighbours in every derivative (Burman 2010; Preuss 2018). Each pair of the mesh keeps its
pressure space per piece: ``Q1`` a constant, ``Q2`` ``1, x, y``, ``Q2-Q1`` a bilinear field per corner copy.
Boundary conditions are strong on the copies that whole cells hold and weak (Nitsche) on cut cells' sides.

The saddle point is solved by GMRES preconditioned with its augmented-Lagrangian block factorisation
(:func:`_solve_augmented`: the velocity and the cut band's pressures factorised together), or, for
Q2-Q1 and where GMRES stalls, factorised whole with its pressure block regularised by ``1e-10`` of the
(``1 / eta``-weighted) pressure mass and refined against the unregularised system (:func:`_solve_direct`).
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import scipy.sparse as sp

from ..fem.elements import lagrange_element
from ..recovery.field import StressField
from ..stokes.assembly import divergence_local, load_local, pressure_mass_local, viscous_local
from ..stokes.bc import constrained_dofs, exact_data, shear_free_nodes
from ..stokes.discretisation import PAIRS, discretise, pair_name, pressure_basis
from ..stokes.errors import SolveNotConvergedError
from ..stokes.linsolve import SingularSystemError, factorize
from .geometry import SIDE_AXES, TIE_BREAK, CutGeometry, _sub_edges, material_interval

__all__ = ["CutSolution", "CutStressField", "solve_cut", "interface_points", "CUT_DEFAULTS"]

log = logging.getLogger(__name__)

#: Default constants: Nitsche's penalty and the ghost penalties' weights (chosen on simple shear and the
#: centred inclusions; see docs/method/cut.md).
CUT_DEFAULTS = {"penalty": 8.0, "gamma_u": 0.05, "gamma_p": 0.05}
_REGULARISATION = 1e-10
_RESIDUAL_TOL = 1e-8
_REFINEMENTS = 20


def _basis(mesh, cells, xi):
    """Shape functions, physical gradients, points, Jacobians and determinants at one point per entry."""
    el = mesh.element
    N = el.values(xi)
    dNr = el.gradients(xi)
    C = mesh.cell_coords[cells]
    J = np.swapaxes(C, 1, 2) @ dNr  # (matmul: a batched einsum is several times slower)
    det = J[:, 0, 0] * J[:, 1, 1] - J[:, 0, 1] * J[:, 1, 0]
    inv = np.empty_like(J)
    inv[:, 0, 0], inv[:, 1, 1] = J[:, 1, 1], J[:, 0, 0]
    inv[:, 0, 1], inv[:, 1, 0] = -J[:, 0, 1], -J[:, 1, 0]
    inv /= det[:, None, None]
    G = dNr @ inv
    x = (N[:, None, :] @ C)[:, 0]
    return N, G, x, J, det, inv


@dataclass(eq=False)
class _Spaces:
    """The unknowns: the velocity copies of the nodes (:attr:`CutGeometry.copies`) and the pressure's,
    numbered."""

    vel: np.ndarray  # (n_pieces, nb) velocity copy of each piece's local node
    n_vel_pairs: int
    pres: np.ndarray  # (n_pieces, n_p) pressure unknowns of each piece
    n_pres: int
    pressure_space: str


def _spaces(geom: CutGeometry, pair: str) -> _Spaces:
    vel = geom.copies
    space = PAIRS[pair][1]
    if space == "dQ0":
        pres = np.arange(geom.n_pieces)[:, None]
    elif space == "dPc1":
        pres = 3 * np.arange(geom.n_pieces)[:, None] + np.arange(3)[None]
    else:  # continuous bilinear per copy of the corners
        _, pres = np.unique(vel[:, :4], return_inverse=True)
        pres = pres.reshape(len(vel), 4)
    return _Spaces(vel, int(vel.max()) + 1, pres, int(pres.max()) + 1, space)


def _pressure_values(mesh, space, cells, xi, x, inv):
    """Pressure basis values (n, n_p) and physical gradients (n, n_p, 2) at points (``inv``, the inverse
    Jacobians, ``None``: the continuous space's gradients are not needed)."""
    n = len(cells)
    if space == "dQ0":
        return np.ones((n, 1)), np.zeros((n, 1, 2))
    if space == "dPc1":
        psi = pressure_basis(mesh, x[:, None, :], cells)[:, 0, :]
        dx, dy = mesh.cell_size
        g = np.zeros((n, 3, 2))
        g[:, 1, 0], g[:, 2, 1] = 2.0 / dx, 2.0 / dy
        return psi, g
    q1 = lagrange_element(1)
    return q1.values(xi), None if inv is None else q1.gradients(xi) @ inv


def _vector_dofs(pairs):
    """(n, nb) velocity pairs -> (n, 2 nb) unknowns, interleaved ``2 j + component``."""
    return (2 * pairs[:, :, None] + np.arange(2)[None, None]).reshape(len(pairs), -1)


def _padded(piece, *arrays):
    """Per-point arrays (``piece`` sorted) laid out per piece, ``(n_pieces_here, max points, ...)``, zero
    beyond each piece's own points: sums over a piece's points become batched products. Returns the index
    of each piece's first point and the laid-out arrays."""
    starts = np.flatnonzero(np.r_[True, piece[1:] != piece[:-1]])
    counts = np.diff(np.r_[starts, len(piece)])
    row = np.repeat(np.arange(len(starts)), counts)
    slot = np.arange(len(piece)) - starts[row]
    out = []
    for a in arrays:
        z = np.zeros((len(starts), int(counts.max())) + a.shape[1:])
        z[row, slot] = a
        out.append(z)
    return starts, out


def _viscous_pieces(G, w):
    """Per piece, ``sum_q 2 eta e(u):e(v)``: G (P, q, nb, 2) gradients padded per piece, w (P, q) weight x
    eta (zero on padding) -> (P, 2 nb, 2 nb), in batched matrix products (per point, then summed, the
    same sums took four times as long)."""
    P, q, nb, _ = G.shape
    Gw = G * w[:, :, None, None]
    X = np.swapaxes(G, 1, 2).reshape(P, nb, 2 * q)
    GG = X @ np.swapaxes(np.swapaxes(Gw, 1, 2).reshape(P, nb, 2 * q), 1, 2)  # sum_q w G_j . G_i
    Z = G.transpose(0, 2, 3, 1).reshape(P, 2 * nb, q)  # rows (j, b)
    T = Z @ np.swapaxes(Gw.transpose(0, 2, 3, 1).reshape(P, 2 * nb, q), 1, 2)  # [(j, b), (i, a)]
    K = np.ascontiguousarray(T.reshape(P, nb, 2, nb, 2).transpose(0, 1, 4, 3, 2))  # the transposed gradient's part
    for a in range(2):
        K[:, :, a, :, a] += GG
    return K.reshape(P, 2 * nb, 2 * nb)


def _traction(G, n, eta):
    """(n, 2, 2 nb): ``2 eta e(phi) n`` of each basis function ``phi = N_j e_b``."""
    m, nb, _ = G.shape
    Gn = np.einsum("nja,na->nj", G, n)
    T = np.einsum("nb,nji->nijb", n, G)  # n_b d_i N_j
    for i in range(2):
        T[:, i, :, i] += Gn
    return (T * eta[:, None, None, None]).reshape(m, 2, 2 * nb)


def _jump(Na, Nb=None):
    """(n, 2, 4 nb): the jump ``v_a - v_b`` of two pieces' velocities, with the shape functions ``Na`` of
    ``a``'s cell and ``Nb`` of ``b``'s at the same points (the same, ``Na``, by default: one cell's pieces)."""
    Nb = Na if Nb is None else Nb
    n, nb = Na.shape
    J = np.zeros((n, 2, 2, nb, 2))
    for c in range(2):
        J[:, c, 0, :, c] = Na
        J[:, c, 1, :, c] = -Nb
    return J.reshape(n, 2, 4 * nb)


class _Triplets:
    """COO triplets gathered block by block."""

    def __init__(self):
        self.r, self.c, self.v = [], [], []

    def add(self, rows, cols, local):
        self.r.append(np.broadcast_to(rows[:, :, None], local.shape).ravel())
        self.c.append(np.broadcast_to(cols[:, None, :], local.shape).ravel())
        self.v.append(local.ravel())

    def matrix(self, shape):
        if not self.r:
            return sp.csr_matrix(shape)
        return sp.coo_matrix((np.concatenate(self.v), (np.concatenate(self.r), np.concatenate(self.c))),
                             shape=shape).tocsr()


def _deviatoric(L, eta):
    """(..., 3) ``tau_xx, tau_yy, tau_xy`` of ``2 eta e(u)``, from the velocity gradient ``L`` (..., 2, 2),
    ``d u_i / d x_j``."""
    return np.stack([2 * eta * L[..., 0, 0], 2 * eta * L[..., 1, 1], eta * (L[..., 0, 1] + L[..., 1, 0])], axis=-1)


@dataclass(frozen=True, eq=False)
class CutStressField(StressField):
    """A cut solution's recovered stress: per cell's node (each cell's own piece, two-valued across an
    interface) for output, with the per (node, material) values it interpolates in each piece (``pairs``)."""

    pairs: np.ndarray = None


@dataclass(eq=False)
class CutSolution:
    """A solved cut model: velocity and pressure per material piece.

    The views a run's reports and outputs read (``velocity``, ``node_velocity``, ``cell_pressure``,
    ``eta_qp``, ``stress_qp``) are those of :class:`~picfem.stokes.StokesSolution`, each node taking its
    own material's copy; the error measures evaluate every point in its own piece (:meth:`fields`).

    Attributes
    ----------
    disc : Discretisation
        The mesh (unmoved) and element pair.
    geometry : CutGeometry
    viscosity : (n_materials,) ndarray
    pair_velocity : (n_vel_pairs, 2) ndarray
        Per velocity copy of a node (one per connected part of a material about it).
    pressure : (n_pres,) ndarray
        Per piece (``dQ0``, ``dPc1``) or per corner copy (``Q1``).
    timings : dict
    info : dict
        Unknowns, pieces, cut cells, the residual reached, GMRES's iterations.
    shear_free : (n_vel_pairs,) ndarray of bool, optional
        The velocity copies on a side whose tangential velocity is free (its tangential traction is zero);
        ``None``: the recovery does not impose it.
    """

    disc: object
    geometry: CutGeometry
    viscosity: np.ndarray
    spaces: _Spaces
    pair_velocity: np.ndarray
    pressure: np.ndarray
    scores: object
    timings: dict = field(default_factory=dict)
    info: dict = field(default_factory=dict)
    hydrostatic: tuple | None = None  # (g, origin, mean, rho per material): p += rho_m g . (x - origin) - mean
    shear_free: np.ndarray | None = None  # (n_vel_pairs,) bool: copies on a side whose tangential traction is zero

    @property
    def mesh(self):
        return self.disc.mesh

    @property
    def div_residual(self) -> float:
        """The relative residual of the whole system reached (continuity and momentum together)."""
        return float(self.info["residual"])

    @property
    def iterations(self) -> int:
        return int(self.info["iterations"])

    @property
    def pressure_modes(self) -> list:
        return []

    @cached_property
    def _node_pair(self) -> np.ndarray:
        """(n_dof_nodes,) a copy of each node of the node's own material (the reconstructed material at the
        node), the piece's of a cell holding the node there; any copy where none does."""
        mesh, g = self.mesh, self.geometry
        nb = mesh.element.n_basis
        cells = np.repeat(g.piece_cell, nb)
        xi = np.tile(mesh.element.nodes, (g.n_pieces, 1))
        node = mesh.cell_dof_nodes[g.piece_cell].ravel()
        xy = np.zeros((mesh.n_dof_nodes, 2))
        xy[mesh.node_dof] = mesh.nodes
        own = self.material_at(xy)
        holds = g.piece_at(cells, xi, own[node]) == np.repeat(np.arange(g.n_pieces), nb)
        copy = self.spaces.vel.ravel()
        pair = np.full(mesh.n_dof_nodes, -1)
        pair[node] = copy  # any copy first, then the own material's over it
        pair[node[holds]] = copy[holds]
        return pair

    @property
    def velocity(self) -> np.ndarray:
        """(n_dof_nodes, 2) each node's own material's velocity (the advected field of an evolution)."""
        return self.pair_velocity[self._node_pair]

    @property
    def node_velocity(self) -> np.ndarray:
        """(n_nodes, 2) at every mesh node."""
        return self.velocity[self.mesh.node_dof]

    def cell_velocity(self) -> np.ndarray:
        """(n_cells, n_basis, 2) each cell's nodal velocities (its nodes' own materials')."""
        return self.velocity[self.mesh.cell_dof_nodes]

    def cell_pressure(self) -> np.ndarray:
        """(n_cells,) the pressure at each cell's centre, in the cell's largest piece."""
        g = self.geometry
        order = np.lexsort((-self.info["piece_area"], g.piece_cell))
        first = order[np.r_[True, g.piece_cell[order][1:] != g.piece_cell[order][:-1]]]
        centre = np.zeros((len(first), 2))
        return self.fields(g.piece_cell[first], centre, g.piece_material[first])[:, 2]

    def nodal_pressure(self):
        return None

    @cached_property
    def eta_qp(self) -> np.ndarray:
        """(n_cells, n_qp) the viscosity of each quadrature point's reconstructed material."""
        x = self.disc.qp.x
        return self.viscosity[self.material_at(x.reshape(-1, 2))].reshape(x.shape[:2])

    def stress_qp(self) -> np.ndarray:
        """(n_cells, n_qp, 2, 2) the raw deviatoric stress at the quadrature points, in their own pieces."""
        f = self.fields_in_cells(np.arange(self.mesh.n_cells), self.disc.quadrature.points)
        out = np.empty(f.shape[:2] + (2, 2))
        out[..., 0, 0], out[..., 1, 1] = f[..., 3], f[..., 4]
        out[..., 0, 1] = out[..., 1, 0] = f[..., 5]
        return out

    def material_at(self, points) -> np.ndarray:
        """The reconstructed material of each point (the largest score)."""
        return np.asarray(self.scores(np.asarray(points, dtype=float))).argmax(axis=1)

    def fields(self, cells, xi, material=None, stress=None) -> np.ndarray:
        """(n, 6) ``vx, vy, p, tau_xx, tau_yy, tau_xy`` at reference points ``xi`` (n, 2) of ``cells``.

        ``material`` (n,): the piece to evaluate; by default each point's reconstructed material. Where
        the cell holds no piece of it (a sliver the sub-grid did not see), the cell's first piece.
        ``stress``: a recovered stress (:meth:`recover_nodal`) to interpolate instead of the raw one.
        """
        cells = np.asarray(cells)
        N, G, x, _, _, inv = _basis(self.mesh, cells, xi)
        if material is None:
            material = self.material_at(x)
        material = np.asarray(material)
        if len(material) and (material.min() < 0 or material.max() >= self.geometry.n_materials):
            raise ValueError(f"materials are 0 to {self.geometry.n_materials - 1} here, got "
                             f"{material.min()} to {material.max()}")
        piece = self._pieces(cells, xi, material)
        pairs = self.spaces.vel[piece]
        u = self.pair_velocity[pairs]  # (n, nb, 2)
        v = np.einsum("nb,nbc->nc", N, u)
        psi, _ = _pressure_values(self.mesh, self.spaces.pressure_space, cells, xi, x, inv)
        p = (psi * self.pressure[self.spaces.pres[piece]]).sum(axis=1)
        p = self._with_hydrostatic(p, x, self.geometry.piece_material[piece])
        if stress is not None:
            tau = np.einsum("nb,nbc->nc", N, getattr(stress, "pairs", stress)[pairs])
        else:
            tau = _deviatoric(np.einsum("nbc,nbk->nck", u, G), self.viscosity[self.geometry.piece_material[piece]])
        return np.column_stack([v, p, tau])

    def _with_hydrostatic(self, p, x, material):
        """The pressure with the hydrostatic part the solve took out added back (at physical points ``x`` of
        pieces of ``material``)."""
        if self.hydrostatic is None:
            return p
        gvec, origin, mean, rho = self.hydrostatic
        return p + rho[material] * ((x - origin) @ gvec) - mean

    def _pieces(self, cells, xi, material):
        g = self.geometry
        piece = g.piece_at(cells, xi, material)
        missing = piece < 0
        if missing.any():  # the point's material is not its sub-triangle's: any piece of it in the cell
            piece[missing] = g.piece_of(cells[missing], np.asarray(material)[missing])
            missing = piece < 0
        if missing.any():
            order = np.argsort(g.piece_cell, kind="stable")
            piece[missing] = order[np.searchsorted(g.piece_cell[order], cells[missing])]
        return piece

    def recover_nodal(self) -> "CutStressField":
        """``tau_xx, tau_yy, tau_xy`` averaged to each velocity copy of a node: every piece's own stress at its
        cell's nodes, weighted by the piece's area (the ``sides`` idea, per material piece); ``tau_xy = 0`` at
        the copies of :attr:`shear_free` (a side's zero tangential traction: SolCx Q1, N = 133, member 0.33,
        its error a cell away 0.032 without, 0.0042 with; the shear zone's RMS difference away from the tips
        21.5 MPa without, 12.5 with)."""
        g = self.geometry
        el = self.mesh.element
        nb = el.n_basis
        cells = np.repeat(g.piece_cell, nb)
        xi = np.tile(el.nodes, (g.n_pieces, 1))
        mats = np.repeat(g.piece_material, nb)
        f = self.fields(cells, xi, mats)[:, 3:]
        w = np.repeat(self.info["piece_area"], nb)
        pairs = self.spaces.vel.ravel()
        total = np.zeros((self.spaces.n_vel_pairs, 3))
        np.add.at(total, pairs, f * w[:, None])
        weight = np.bincount(pairs, weights=w, minlength=self.spaces.n_vel_pairs)
        values = total / np.maximum(weight, 1e-300)[:, None]
        if self.shear_free is not None:  # the natural condition of a side whose tangential velocity is free
            values[self.shear_free, 2] = 0.0
        mesh = self.mesh
        at_nodes = self.fields_in_cells(np.arange(mesh.n_cells), el.nodes, values)[..., 3:]
        return CutStressField(at_nodes, mesh, values)

    def fields_in_cells(self, cells, ref_points, stress=None) -> np.ndarray:
        """(len(cells), n_pts, 6) the fields at the same reference points of each cell (the error rule's).

        Whole cells (one piece) take the mesh's mapping at those points once for all of them; cut cells go
        point by point through :meth:`fields`."""
        from ..fem.mapping import cell_values, gradient

        cells = np.asarray(cells)
        q = len(ref_points)
        out = np.empty((len(cells), q, 6))
        g = self.geometry
        whole = g.cut_index[cells] < 0
        if (~whole).any():
            cut = cells[~whole]
            c = np.repeat(cut, q)
            xi = np.tile(ref_points, (len(cut), 1))
            out[~whole] = self.fields(c, xi, stress=stress).reshape(len(cut), q, 6)
        if whole.any():
            wc = cells[whole]
            mesh = self.mesh
            piece = g._whole_piece[wc]
            pairs = self.spaces.vel[piece]  # (n, nb)
            cv = cell_values(mesh.cell_coords[wc], mesh.element, ref_points, gradients=stress is None,
                             uniform=mesh.uniform_cells)
            u = self.pair_velocity[pairs]  # (n, nb, 2)
            part = out[whole]
            part[..., :2] = cv.N[None] @ u
            psi, _ = _pressure_values(mesh, self.spaces.pressure_space, np.repeat(wc, q),
                                      np.tile(ref_points, (len(wc), 1)), cv.x.reshape(-1, 2), None)
            p = (psi.reshape(len(wc), q, -1) * self.pressure[self.spaces.pres[piece]][:, None, :]).sum(axis=2)
            part[..., 2] = self._with_hydrostatic(p, cv.x, g.piece_material[piece][:, None])
            if stress is not None:
                part[..., 3:] = cv.N[None] @ getattr(stress, "pairs", stress)[pairs]
            else:
                part[..., 3:] = _deviatoric(gradient(u, cv.dN), self.viscosity[g.piece_material[piece]][:, None])
            out[whole] = part
        return out

    def interpolant(self, exact) -> "CutSolution":
        """The same spaces holding ``exact``'s velocity: each velocity copy takes, at its node, the exact
        velocity of its own piece's material (that material's formula carried past the interface where the
        piece reaches over it); pressure and geometry as they are. Its errors, recovered as this solution's,
        are those of the exact field itself on these spaces and this recovery (on the model's exact shapes,
        ``exact_shapes``, what is left of a run's error once the solve's own is taken out). It is no best
        approximation: a copy whose piece reaches past the interface takes the material's formula there, which
        near a small disc's centre can be far from the extension a solve picks (the strong inclusion at N = 17,
        a radius of 1.7 cells: the interpolant's largest velocity error 0.15 of the largest velocity, the
        solution's 0.03).

        Raises
        ------
        ValueError
            For an exact solution without material regions (a smooth viscosity: no formula per material).
        """
        import dataclasses

        if not getattr(exact, "has_regions", False):
            raise ValueError(f"{type(exact).__name__} has no material regions: the interpolant takes each "
                             "velocity copy from its own material's formula")
        mesh, g = self.mesh, self.geometry
        xy = np.zeros((mesh.n_dof_nodes, 2))
        xy[mesh.node_dof] = mesh.nodes
        copies = self.spaces.vel.ravel()
        nodes = mesh.cell_dof_nodes[g.piece_cell].ravel()
        material = np.repeat(g.piece_material, self.spaces.vel.shape[1])
        velocity = self.pair_velocity.copy()
        velocity[copies] = exact.velocity(xy[nodes], region=material)
        return dataclasses.replace(self, pair_velocity=velocity)

    def cell_node_fields(self, stress=None) -> np.ndarray:
        """(n_cells * n_basis, 6) the fields at each cell's nodes, in that cell (two-valued on interfaces);
        the pressure ``nan`` (it lives in cells)."""
        out = self.fields_in_cells(np.arange(self.mesh.n_cells), self.mesh.element.nodes, stress).reshape(-1, 6)
        out[:, 2] = np.nan
        return out


def interface_points(mesh, geometry: CutGeometry) -> np.ndarray:
    """(n, 2) the physical points of the geometry's interface quadrature."""
    if len(geometry.seg_cell) == 0:
        return np.zeros((0, 2))
    N = mesh.element.values(geometry.seg_xi)
    return np.einsum("nb,nbi->ni", N, mesh.cell_coords[geometry.seg_cell])


#: Each side of the box: the reference coordinate fixed on it, its value there, and the outward normal.
_SIDES = {name: (axis, at, tuple(at if i == axis else 0.0 for i in range(2))) for name, (axis, at) in SIDE_AXES.items()}


def _edge_parts(mesh, cells, side, scores, n_gauss, k):
    """Quadrature on each material's part of the cells' edges on ``side``, sub-edge by sub-edge of the
    geometry's sub-grid: (cell, sub-edge, material, xi, weight)."""
    axis, at, _ = _SIDES[side]
    t = np.linspace(-1.0, 1.0, k + 1)
    xi = np.zeros((len(t), 2))
    xi[:, axis] = at
    xi[:, 1 - axis] = t
    x = mesh.element.values(xi)[None] @ mesh.cell_coords[cells]  # (cells, k + 1, 2)
    S = np.asarray(scores(x.reshape(-1, 2)), dtype=float).reshape(len(cells), len(t), -1)
    S = S + (TIE_BREAK * max(float(np.ptp(S)), 1e-300)) * np.arange(S.shape[2])
    gp, gw = np.polynomial.legendre.leggauss(n_gauss)
    out_c, out_i, out_m, out_t, out_w = [], [], [], [], []
    for i in range(len(t) - 1):
        s0, s1 = S[:, i], S[:, i + 1]  # (cells, M)
        for m in range(S.shape[2]):
            lo, hi = material_interval(s0, s1, m)
            live = hi > lo
            if not live.any():
                continue
            a = t[i] + lo[live] * (t[i + 1] - t[i])
            b = t[i] + hi[live] * (t[i + 1] - t[i])
            r = 0.5 * (a[:, None] + b[:, None]) + 0.5 * (b - a)[:, None] * gp[None]
            out_c.append(np.repeat(cells[live], n_gauss))
            out_i.append(np.full(live.sum() * n_gauss, i))
            out_m.append(np.full(live.sum() * n_gauss, m))
            out_t.append(r.ravel())
            out_w.append((0.5 * (b - a)[:, None] * gw[None]).ravel())
    if not out_c:
        empty = np.zeros(0, dtype=np.int64)
        return empty, empty, empty, np.zeros((0, 2)), np.zeros(0)
    tt = np.concatenate(out_t)
    xi = np.zeros((len(tt), 2))
    xi[:, axis] = at
    xi[:, 1 - axis] = tt
    return np.concatenate(out_c), np.concatenate(out_i), np.concatenate(out_m), xi, np.concatenate(out_w)


def _side_cells(mesh) -> dict:
    """Each side's cells, in order along it."""
    nx, ny = mesh.shape
    cid = np.arange(nx * ny).reshape(ny, nx)
    return {"left": cid[:, 0], "right": cid[:, -1], "bottom": cid[0], "top": cid[-1]}


def _cut_side_points(mesh, side, cells, g: CutGeometry, scores):
    """Quadrature on the material parts of the cut cells' edges on ``side`` that a piece holds:
    (cell, material, xi, weight, piece)."""
    _, side_triangles = _sub_edges(g.k)
    c, i, m, xi, w = _edge_parts(mesh, cells, side, scores, mesh.degree + 2, g.k)
    tri = side_triangles[side][i, 0]
    piece = g.entry[g.cut_index[c] * 2 * g.k * g.k + tri, m]
    ok = piece >= 0
    return c[ok], m[ok], xi[ok], w[ok], piece[ok]


def _weak_dirichlet(mesh, bcs, g: CutGeometry, spaces: _Spaces, scores, eta_m, pen, area, vdofs):
    """Nitsche's terms for the boundary conditions on the sides of cut cells (each material on its part).

    The penalty of a piece is ``penalty eta |side part| / |piece|``, the bound of its trace inequality, so
    that a small piece on the side stays coercive as on the interface."""
    nv, npr = 2 * spaces.n_vel_pairs, spaces.n_pres
    A, B = _Triplets(), _Triplets()
    rhs = np.zeros(nv + npr)
    side_cells = _side_cells(mesh)
    nb = mesh.element.n_basis
    for bc in bcs:
        cells = side_cells[bc.boundary]
        cells = cells[g.cut[cells]]
        if len(cells) == 0:
            continue
        axis, _, normal = _SIDES[bc.boundary]
        c, m, xi, w, piece = _cut_side_points(mesh, bc.boundary, cells, g, scores)
        if len(c) == 0:
            continue
        N, G, x, J, _, inv = _basis(mesh, c, xi)
        tang = J[:, :, 1 - axis]
        ds = np.hypot(tang[:, 0], tang[:, 1]) * w
        n = np.broadcast_to(np.asarray(normal), (len(c), 2))
        eta = eta_m[m]
        comp = bc.component
        Nc = np.zeros((len(c), nb, 2))
        Nc[:, :, comp] = N
        Nc = Nc.reshape(len(c), 2 * nb)
        Tc = _traction(G, n, eta)[:, comp, :]
        length = np.bincount(piece, weights=ds, minlength=g.n_pieces)
        lam = pen * eta * length[piece] / area[piece]
        K = (-np.einsum("ni,nj->nij", Nc, Tc) - np.einsum("ni,nj->nij", Tc, Nc)
             + lam[:, None, None] * np.einsum("ni,nj->nij", Nc, Nc)) * ds[:, None, None]
        dofs = vdofs[piece]
        A.add(dofs, dofs, K)
        psi, _ = _pressure_values(mesh, spaces.pressure_space, c, xi, x, inv)
        Bl = np.einsum("nk,ni->nki", psi * n[:, comp:comp + 1], Nc) * ds[:, None, None]
        pd = spaces.pres[piece]
        B.add(pd, dofs, Bl)
        if callable(bc.value):  # each material's data through its own side nodes where an interface crosses
            gval = _own_side_data(mesh, bc, scores, x, c, m)
        else:
            gval = np.full(len(c), float(bc.value))
        np.add.at(rhs, dofs.ravel(), ((-Tc + lam[:, None] * Nc) * (gval * ds)[:, None]).ravel())
        np.add.at(rhs, nv + pd.ravel(), (psi * (n[:, comp] * gval * ds)[:, None]).ravel())
    return A.matrix((nv, nv)), B.matrix((npr, nv)), rhs


#: How far (cells along the side) the two side nodes that carry a material's data may lie from a point.
OWN_DATA_REACH = 2.5
#: How far (cells along the side) a reconstructed crossing must lie from a node for the node to count as its
#: material's: the reconstruction's crossings lie up to about 0.2 cells from the true ones (the paper's zone,
#: Q2, 134 x 33 cells), so a node nearer than that may be on the other side of the true crossing.
OWN_DATA_MARGIN = 0.25


def _own_side_data(mesh, bc, scores, x, c, m) -> np.ndarray:
    """(n,) the side data at the points ``x`` (cells ``c``, materials ``m``) of the cut cells' sides.

    Where a cell's side holds more than one material (an interface meets the side there), each material
    takes the data linear through two side nodes that the reconstruction gives that material, beside the
    point and within :data:`OWN_DATA_REACH` cells of it along the side (:func:`own_node_values`): the data of a side whose velocity has a kink
    where the true interface crosses it then follow each material's own side of the kink, wherever the
    reconstructed crossing lies. At the true crossing's place the pointwise data would hold the stiff
    material to the soft one's steep profile over the reconstruction's misplacement (the paper's zone, Q2,
    134 x 33 cells, member 0.1: the stiff matrix beside it 13 times the largest τxy off a cell away, at the
    side). The nodes' data are what the schemes with nodes on the sides take. Elsewhere (one material on the
    cell's side, too few nodes of the material in reach) the data at the point itself."""
    axis, at, _ = _SIDES[bc.boundary]
    gval = np.broadcast_to(np.asarray(bc.value(x), dtype=float), (len(c),)).copy()
    if len(c) == 0:
        return gval
    held = np.zeros((mesh.n_cells, int(m.max()) + 1), dtype=bool)
    held[c, m] = True
    crossed = held.sum(axis=1)[c] > 1
    if not crossed.any():
        return gval
    xmin, xmax, ymin, ymax = mesh.bounds
    bound = ((xmin, xmax) if axis == 0 else (ymin, ymax))[at > 0]
    xy = np.zeros((mesh.n_dof_nodes, 2))
    xy[mesh.node_dof] = mesh.nodes
    nodes = xy[np.abs(xy[:, axis] - bound) <= 1e-9 * max(xmax - xmin, ymax - ymin)]
    def material_at(s):  # the reconstruction's material along the side
        pts = np.zeros((len(s), 2))
        pts[:, axis], pts[:, 1 - axis] = bound, s
        return np.asarray(scores(pts)).argmax(axis=1)

    values, ok = own_node_values(nodes[:, 1 - axis], material_at(nodes[:, 1 - axis]),
                                 np.broadcast_to(np.asarray(bc.value(nodes), dtype=float), (len(nodes),)),
                                 x[crossed, 1 - axis], m[crossed], OWN_DATA_REACH * mesh.cell_size[1 - axis],
                                 material_at, OWN_DATA_MARGIN * mesh.cell_size[1 - axis])
    idx = np.nonzero(crossed)[0]
    gval[idx[ok]] = values[ok]
    return gval


def own_node_values(s_nodes, node_material, node_data, s_points, point_material, reach, material_at, margin=0.0):
    """Each point's data linear (in the coordinate ``s`` along a side) through two nodes of its own material
    joined to it along the side: the nodes either side of it, or the two nearest of those on one side, where
    the side between them and the point is the material's throughout (``material_at(s)``, sampled: never across
    another material, such as a zone between two nodes of one matrix), within ``reach`` of the point. A node
    counts as a material's only where the side is that material's within ``margin`` of it both ways: a node
    beside a reconstructed crossing may lie on the other side of the true one.
    ``(values, ok)``; ``ok`` False where no such pair is in reach."""
    order = np.argsort(s_nodes, kind="stable")
    S, M, G = s_nodes[order], np.asarray(node_material)[order], np.asarray(node_data, dtype=float)[order]
    p, mat = np.asarray(s_points, dtype=float), np.asarray(point_material)
    if len(S) < 2 or len(p) == 0:
        return np.zeros(len(p)), np.zeros(len(p), dtype=bool)
    trusted = np.ones(len(S), dtype=bool)
    if margin > 0:
        trusted = (np.asarray(material_at(S - margin)) == M) & (np.asarray(material_at(S + margin)) == M)
    values, ok = np.zeros(len(p)), np.zeros(len(p), dtype=bool)
    t = np.linspace(0.0, 1.0, 9)
    for k in np.unique(mat):
        at = np.nonzero(mat == k)[0]
        T = np.nonzero((M == k) & trusted)[0]  # the material's nodes, in order along the side
        n = len(T)
        if n < 2:
            continue
        pk = p[at]
        j = np.searchsorted(S[T], pk)  # S[T[j - 1]] <= p < S[T[j]]
        other = np.concatenate([[0], np.cumsum(M != k)])  # other materials' nodes among the first i
        jp = np.searchsorted(S, pk)
        done, vals = np.zeros(len(at), dtype=bool), np.zeros(len(at))
        for da, db in ((-1, 0), (-2, -1), (0, 1)):  # either side first, then below, then above
            ia, ib = j + da, j + db
            inside = (ia >= 0) & (ib < n) & ~done
            if not inside.any():
                continue
            a, b = T[np.clip(ia, 0, n - 1)], T[np.clip(ib, 0, n - 1)]
            good = inside & (np.maximum(np.abs(S[a] - pk), np.abs(S[b] - pk)) <= reach)
            for end in (a, b):  # no other material's node between, nor on the side sampled between
                good &= np.where(end < jp, other[jp] - other[end + 1], other[end] - other[jp]) == 0
                seg = pk[:, None] + t[None] * (S[end] - pk)[:, None]
                good &= (np.asarray(material_at(seg.ravel())).reshape(seg.shape) == k).all(axis=1)
            w = (pk - S[a]) / np.where(good, S[b] - S[a], 1.0)
            vals = np.where(good, G[a] + w * (G[b] - G[a]), vals)
            done |= good
        values[at], ok[at] = vals, done
    return values, ok


def _ghost_penalties(mesh, disc, g: CutGeometry, spaces: _Spaces, vdofs, eta_m, gu, gp, h, A: _Triplets,
                     C: _Triplets):
    """The patch ghost penalties: on each pair of neighbouring cells, one of them cut, that both hold material
    ``m``, each cell's polynomial against its neighbour's continued over it,
    ``gamma_u eta_m / h^2 int (u_1 - E u_2)^2`` and ``gamma_p / eta_m int (p_1 - E p_2)^2`` over both cells
    (``E``: the same polynomial, continued). They vanish for a field that is one polynomial over the pair,
    and hold every derivative of a piece that its own material barely touches (Preuss 2018; Lehrenfeld and
    Olshanskii 2019)."""
    el = mesh.element
    xi = disc.quadrature.points
    q1 = lagrange_element(1)
    links = g.links[g.cut[g.piece_cell[g.links[:, 0]]] | g.cut[g.piece_cell[g.links[:, 1]]]]
    for kind in (0, 1):
        lk = links[links[:, 2] == kind]
        if len(lk) == 0:
            continue
        shift = np.array([2.0, 0.0]) if kind == 0 else np.array([0.0, 2.0])
        p1, p2 = lk[:, 0], lk[:, 1]
        c1, c2 = g.piece_cell[p1], g.piece_cell[p2]
        eta = eta_m[g.piece_material[p1]]
        vd = np.concatenate([vdofs[p1], vdofs[p2]], axis=1)
        pd = np.concatenate([spaces.pres[p1], spaces.pres[p2]], axis=1)
        K = 0.0
        Cl = 0.0
        # over cell 1 (cell 2's polynomial continued back by the shift), then over cell 2
        for own, other, sign in ((c1, c2, -1.0), (c2, c1, 1.0)):
            xo = xi + sign * shift  # the same points in the other cell's reference coordinates
            Na, Nb = el.values(xi), el.values(xo)
            first = sign < 0
            N1, N2 = (Na, Nb) if first else (Nb, Na)  # the basis of cell 1's piece, of cell 2's
            nb = el.n_basis
            D = _jump(N1, N2)
            per_point = np.einsum("qci,qcj->qij", D, D).reshape(len(xi), -1)
            dV = disc.qp.dV[own]
            K = K + (dV @ per_point).reshape(len(own), 4 * nb, 4 * nb) * (gu * eta / h**2)[:, None, None]
            x = disc.qp.x[own]
            if spaces.pressure_space == "Q1":
                Pa, Pb = q1.values(xi), q1.values(xo)
                P1, P2 = (Pa, Pb) if first else (Pb, Pa)
                Pj = np.broadcast_to(np.concatenate([P1, -P2], axis=1), (len(own),) + (len(xi), 8))
            else:
                cells1, cells2 = (own, other) if first else (other, own)
                P1 = pressure_basis(mesh, x, cells1)
                P2 = pressure_basis(mesh, x, cells2)
                Pj = np.concatenate([np.broadcast_to(P1, P2.shape), -P2], axis=2)
            Cl = Cl + np.einsum("nqk,nql,nq->nkl", Pj, Pj, dV) * (gp / eta)[:, None, None]
        A.add(vd, vd, K)
        C.add(pd, pd, Cl)


def _solve_direct(Am, Bm, Cm, Mm, rhs, x_all, fixed, mean, border, solver):
    """The saddle point factorised whole (symmetric indefinite), its pressure block regularised by a tiny
    multiple of the pressure mass, refined against the unregularised system; the pressure's mean, where the
    boundaries leave it free, fixed by a multiplier, which also takes up the small net inflow that
    interpolated boundary velocities leave (a residual that could not vanish otherwise)."""
    nv, npr = Am.shape[0], Cm.shape[0]
    if border:
        col = sp.csr_matrix(np.r_[np.zeros(nv), mean][:, None])
        K0 = sp.bmat([[sp.bmat([[Am, Bm.T], [Bm, -Cm]]), col], [col.T, None]], format="csr")
        x_all = np.r_[x_all, 0.0]
        rhs = np.r_[rhs, 0.0]
    else:
        K0 = sp.bmat([[Am, Bm.T], [Bm, -Cm]], format="csr")
    free = np.concatenate([~fixed, np.ones(npr + border, dtype=bool)])
    b = rhs - K0 @ x_all
    Kff = K0[free][:, free]
    # (the multiplier's diagonal must be stored for PARDISO: a value far below any other)
    regm = sp.block_diag([sp.csr_matrix((nv, nv)), -_REGULARISATION * Mm]
                         + ([sp.csr_matrix([[-1e-300]])] if border else []), format="csr")
    d = np.abs(Kff.diagonal())
    s = 1.0 / np.sqrt(np.where(d > 0, d, 1.0))
    S = sp.diags(s)
    Ks = (S @ (Kff + regm[free][:, free]) @ S).tocsr()
    Kfs = (S @ Kff @ S).tocsr()
    bs = s * b[free]
    upper = sp.triu(Ks, format="csr")
    upper.sort_indices()
    fac = factorize(upper, solver, upper=True, indefinite=True)
    try:
        y = fac.solve(bs)
        bnorm = max(np.linalg.norm(bs), 1e-300)
        res = np.linalg.norm(bs - Kfs @ y) / bnorm
        it = 0
        while res > 1e-13 and it < _REFINEMENTS:
            y += fac.solve(bs - Kfs @ y)
            new = np.linalg.norm(bs - Kfs @ y) / bnorm
            it += 1
            if new > 0.5 * res:
                res = new
                break
            res = new
    finally:
        fac.release()
    x_all[free] = s * y
    return x_all[:nv + npr], res, it


#: The augmented Lagrangian's weight: the pressure block of the preconditioner is ``W / r + C``.
_AUGMENTATION = 1e4
_GMRES_ITERATIONS = 60  # beyond this the saddle point is factorised whole (quicker than many more)
_RICHARDSON = 10  # the preconditioner's own steps at most, before GMRES and after it
_TARGET = 1e-12  # the relative residual the iterations aim at (the solve accepts 1e-8)


def _richardson(K, b, y, prec, bnorm, count):
    """Steps ``y += M (b - K y)`` while they at least halve the relative residual, to :data:`_TARGET`;
    ``y`` and its residual (``count[0]`` counts the steps)."""
    r = b - K @ y
    res = np.linalg.norm(r) / bnorm
    for _ in range(_RICHARDSON):
        if res < _TARGET:
            break
        step = y + prec(r)
        r_new = b - K @ step
        new = np.linalg.norm(r_new) / bnorm
        if new > 0.5 * res:  # not contracting (the coupling the preconditioner leaves out): GMRES's turn
            break
        y, r, res = step, r_new, new
        count[0] += 1
    return y, res


def _keeps_band(solver: str) -> bool:
    """Whether the preconditioner keeps the cut band's pressures (an indefinite factorisation): not with
    CHOLMOD, which factorises positive definite matrices only; every piece's block is eliminated then, and
    GMRES iterates on the ghost penalty's coupling (the same solution, in more iterations)."""
    return solver != "cholmod"


def _solve_augmented(Am, Bm, Cm, Mm, rhs, x_all, fixed, total, const, spaces, solver, cell_mass):
    """GMRES on the saddle point, preconditioned by its augmented-Lagrangian block factorisation.

    The preconditioner is the saddle point with ``W / r`` (the ``1 / eta``-weighted pressure mass over
    ``r``) added to its pressure block, ``[[A, B^T], [B, -D]]``, ``D = W / r + C``, inverted exactly: the
    pressures of pieces the ghost penalty leaves alone (``D`` block diagonal there) are eliminated, giving
    ``A + B^T D^-1 B``, and the pieces the ghost penalty couples (the cut band) keep theirs, so that one
    ``LDL^T`` factorisation of the quasi-definite ``[[A + B^T D^-1 B, B_c^T], [B_c, -D_c]]`` (the velocity
    and the band's pressures) inverts it. Only ``W / r`` is left for the iteration: the preconditioner's own
    steps gain about ``r`` each, and GMRES takes over where they stall. (With the band's pressures eliminated
    too, per piece, the ghost penalty's coupling was left to GMRES: 25-45 iterations at Q2 N = 67 instead of
    3-7, and the whole run twice as long.)
    Where the boundaries leave the pressure's constant free, the small net inflow of interpolated boundary
    velocities is taken off the continuity equation's data (spread as the constant's own mass), so that
    the system is consistent, and the solution's constant is fixed afterwards.
    """
    import scipy.sparse.linalg as spla

    nv = Am.shape[0]
    fu = np.flatnonzero(~fixed)
    bu = rhs[:nv] - Am @ x_all[:nv]
    bp = rhs[nv:] - Bm @ x_all[:nv]
    bu = bu[fu]
    A = Am[fu][:, fu].tocsr()
    B = Bm[:, fu].tocsr()
    if const is not None:
        bp = bp - total * (const @ bp) / (const @ total)
    # the pieces the ghost penalty couples to another's pressure (the cut band) keep their pressures in the
    # factorised block, whole ``W / r + C`` there; every other piece's block, ``W / r`` alone, is eliminated
    P = spaces.pres  # (n_pieces, n_p)
    k = P.shape[1]
    D = (Mm / _AUGMENTATION + Cm).tocsr()
    piece_of = np.empty(D.shape[0], dtype=np.int64)
    piece_of[P.ravel()] = np.repeat(np.arange(len(P)), k)
    Cc = Cm.tocoo()
    across = (piece_of[Cc.row] != piece_of[Cc.col]) & (Cc.data != 0)
    band = np.zeros(len(P), dtype=bool)
    if _keeps_band(solver):
        band[piece_of[Cc.row[across]]] = True
    # a floor under each block, a millionth of a whole cell's W / r, keeps D well-conditioned where a sliver's
    # 1, x, y are nearly dependent; D only preconditions
    floor = 1e-6 * cell_mass / _AUGMENTATION
    Pe = P[~band]
    rows = np.repeat(Pe, k, axis=1).ravel()
    cols = np.tile(Pe, (1, k)).ravel()
    blocks = np.asarray(D[rows, cols]).reshape(len(Pe), k, k) + np.eye(k)[None] * floor[~band][:, None, None]
    Dinv = sp.csr_matrix((np.linalg.inv(blocks).ravel(), (rows, cols)), shape=D.shape)
    kept = np.sort(P[band].ravel())
    D2 = D[kept][:, kept] + sp.diags(floor[piece_of[kept]])
    B2 = B[kept]
    Ar = (A + B.T @ Dinv @ B).tocsr()
    n_u = len(fu)
    upper = sp.bmat([[sp.triu(Ar, format="csr"), B2.T], [None, sp.triu(-D2, format="csr")]], format="csr")
    upper.sort_indices()
    d = np.abs(upper.diagonal())
    scale = 1.0 / np.sqrt(np.where(d > 0, d, 1.0))
    upper.data *= scale[np.repeat(np.arange(upper.shape[0]), np.diff(upper.indptr))] * scale[upper.indices]
    fac = factorize(upper, solver, upper=True, indefinite=len(kept) > 0, quasi_definite=True, one_off=True)
    BT = B.T.tocsr()
    K = spla.LinearOperator((n_u + B.shape[0],) * 2, dtype=float,
                            matvec=lambda y: np.concatenate([A @ y[:n_u] + BT @ y[n_u:], B @ y[:n_u] - Cm @ y[n_u:]]))

    def prec(r):
        ru, rp = r[:n_u], r[n_u:]
        z = scale * fac.solve(scale * np.concatenate([ru + BT @ (Dinv @ rp), rp[kept]]))
        u = z[:n_u]
        p = Dinv @ (B @ u - rp)
        p[kept] = z[n_u:]
        return np.concatenate([u, p])

    b = np.concatenate([bu, bp])
    bnorm = max(np.linalg.norm(b), 1e-300)
    M = spla.LinearOperator(K.shape, matvec=prec, dtype=float)
    count = [0]

    def tick(_):
        count[0] += 1

    try:
        # the preconditioner's own iteration first (augmented-Lagrangian Uzawa: where the pressure blocks are
        # the whole coupling, each step gains the augmentation's factor), then GMRES from where it got, its
        # result refined the same way (GMRES stops on its preconditioned residual: an ill-conditioned system's
        # true one can stay far above it)
        y = np.zeros_like(b)
        y, res = _richardson(K, b, y, prec, bnorm, count)
        if res >= _TARGET:
            y, _ = spla.gmres(K, b, x0=y, M=M, rtol=_TARGET, atol=0.0, restart=_GMRES_ITERATIONS, maxiter=1,
                              callback=tick, callback_type="pr_norm")
            y, res = _richardson(K, b, y, prec, bnorm, count)
    finally:
        fac.release()
    out = x_all.copy()
    out[fu] = y[:n_u]
    out[nv:] = y[n_u:]
    return out, res, count[0]


def solve_cut(problem, geometry: CutGeometry, scores, *, element: str | None = None, penalty: float | None = None,
              gamma_u: float | None = None, gamma_p: float | None = None, solver: str = "auto",
              disc=None, shear_free: bool = True) -> CutSolution:
    """Solve ``problem`` with the cut finite element method on its unmoved mesh (module docstring).

    Parameters
    ----------
    problem : Problem
        A model with materials (``material_viscosity``); its mesh, boundary conditions and body force.
    geometry : CutGeometry
        The pieces, from :func:`picfem.cut.cut_geometry` with the same ``scores``.
    scores : callable
        The level sets the geometry was cut with (kept to tell a point's material).
    element : str, optional
        ``"Q1"``, ``"Q2"`` or ``"Q2-Q1"`` (default: the model's, else the mesh's).
    penalty, gamma_u, gamma_p : float, optional
        Nitsche's penalty (times the degree squared: the inverse inequality's constant grows so) and the
        ghost penalties' weights (:data:`CUT_DEFAULTS`).
    disc : Discretisation, optional
        The mesh's discretisation with that element pair (whole cells use its quadrature and kernels).
    shear_free : bool
        The recovered stress (:meth:`CutSolution.recover_nodal`) takes ``sigma_xy = 0`` at the velocity copies
        on a side whose tangential velocity is free: the zero tangential traction that the weak form imposes
        there (naturally, so the discrete stress only tends to it). Not on periodic sides, nor at a corner
        whose tangential velocity the other side prescribes.

    Raises
    ------
    ValueError
        For a model without materials, or materials the geometry does not have.
    SolveNotConvergedError
        When the solve does not reach a relative residual of 1e-8 (GMRES first, then, where it stalls,
        the whole saddle point factorised).
    """
    t0 = time.perf_counter()
    mesh = problem.mesh
    if problem.viscosity_at is not None:
        raise ValueError(f"model {problem.model!r} has a viscosity field, not materials: the cut method needs "
                         "materials with interfaces between them")
    eta_m = np.asarray(problem.material_viscosity, dtype=float)
    if len(eta_m) < geometry.n_materials:
        raise ValueError(f"the geometry has {geometry.n_materials} materials, the model {len(eta_m)}")
    pen = (CUT_DEFAULTS["penalty"] if penalty is None else float(penalty)) * mesh.degree**2
    gu = CUT_DEFAULTS["gamma_u"] if gamma_u is None else float(gamma_u)
    gp = CUT_DEFAULTS["gamma_p"] if gamma_p is None else float(gamma_p)
    pair = pair_name(element or problem.element or (disc.element_name if disc is not None else None), mesh.degree)
    if disc is None:
        disc = discretise(mesh, element=pair)
    elif disc.element_name != pair or (disc.mesh is not mesh and not (
            disc.mesh.shape == mesh.shape and disc.mesh.degree == mesh.degree
            and np.array_equal(disc.mesh.nodes, mesh.nodes))):
        raise ValueError(f"the discretisation given is not the model's mesh with element {pair!r}")
    spaces = _spaces(geometry, pair)
    g = geometry
    nb = mesh.element.n_basis
    nv = 2 * spaces.n_vel_pairs
    npr = spaces.n_pres
    h = max(mesh.cell_size)

    # densities under gravity: each material's own hydrostatic pressure rho_m g . (x - origin) is taken out
    # of the solve and added back, so the unknown pressure is what drives flow: the gravity force is then
    # balanced within every material, and what is left is the hydrostatic pressures' jump on the interface,
    # a traction. A state at rest is in the discrete space (a pressure constant per material), and the
    # pressure's ghost penalty, which takes volume from the continuity equation, sees no hydrostatic gradient
    # (with the mean density's hydrostatic pressure taken out instead, Rayleigh-Taylor's light layer at a
    # viscosity ratio of 10 gained 10.6 % of its area by t = 600)
    buoyant = problem.body_force is not None and problem.material_density is not None and problem.gravity is not None
    if buoyant:
        gvec = np.asarray(problem.gravity, dtype=float)
        origin = disc.qp.x.reshape(-1, 2).mean(axis=0)
    # whole cells: the mesh's own cell kernels, with their material's viscosity
    whole = np.nonzero(~g.cut)[0]
    whole_piece = np.arange(len(whole))  # whole cells are the first pieces, in cell order
    vdofs = _vector_dofs(spaces.vel)  # (n_pieces, 2 nb)
    A, B, C, Mreg = _Triplets(), _Triplets(), _Triplets(), _Triplets()
    rhs = np.zeros(nv + npr)
    eta_cell = eta_m[np.maximum(g.whole_material, 0)]
    eta_qp = np.broadcast_to(eta_cell[:, None], (mesh.n_cells, disc.n_qp))
    A.add(vdofs[whole_piece], vdofs[whole_piece], viscous_local(disc, eta_qp)[whole])
    B.add(spaces.pres[whole_piece], vdofs[whole_piece], divergence_local(disc)[whole])
    Mreg.add(spaces.pres[whole_piece], spaces.pres[whole_piece],
             pressure_mass_local(disc)[whole] / eta_cell[whole][:, None, None])
    area = np.zeros(g.n_pieces)
    area[whole_piece] = disc.qp.dV[whole].sum(axis=1)
    total = np.zeros(npr)  # int psi per pressure unknown (the pressure's mean)
    np.add.at(total, spaces.pres[whole_piece].ravel(),
              (disc.qp.dV[whole][:, :, None] * disc.psi_qp[whole]).sum(axis=1).ravel())
    if problem.body_force is not None and not buoyant:
        f_qp = problem.body_force(disc.qp.x.reshape(-1, 2)).reshape(mesh.n_cells, disc.n_qp, 2)
        np.add.at(rhs, vdofs[whole_piece].ravel(), load_local(disc, np.ascontiguousarray(f_qp))[whole].ravel())
    if buoyant:  # int rho g . (x - origin) over the box, for the pressure's mean
        rho_w = problem.material_density[np.maximum(g.whole_material, 0)][whole]
        hydro_int = float((disc.qp.dV[whole] * ((disc.qp.x[whole] - origin) @ gvec) * rho_w[:, None]).sum())

    # cut pieces: their sub-triangles' points
    if len(g.vol_piece):
        order = np.argsort(g.vol_piece, kind="stable")
        pt_piece, pt_xi, pt_w = g.vol_piece[order], g.vol_xi[order], g.vol_w[order]
        pt_cell = g.piece_cell[pt_piece]
        N, G, x, _, det, inv = _basis(mesh, pt_cell, pt_xi)
        dV = pt_w * det
        area += np.bincount(pt_piece, weights=dV, minlength=g.n_pieces)
        psi, _ = _pressure_values(mesh, spaces.pressure_space, pt_cell, pt_xi, x, inv)
        first, (Gp, wp, psip) = _padded(pt_piece, G, dV, psi)
        pieces = pt_piece[first]
        A.add(vdofs[pieces], vdofs[pieces], _viscous_pieces(Gp, wp * eta_m[g.piece_material[pieces]][:, None]))
        psiw = np.swapaxes(psip * wp[:, :, None], 1, 2)  # (P, n_p, q)
        B.add(spaces.pres[pieces], vdofs[pieces], -(psiw @ Gp.reshape(Gp.shape[0], Gp.shape[1], 2 * nb)))
        Mreg.add(spaces.pres[pieces], spaces.pres[pieces],
                 (psiw @ psip) / eta_m[g.piece_material[pieces]][:, None, None])
        np.add.at(total, spaces.pres[pt_piece].ravel(), (psi * dV[:, None]).ravel())
        if problem.body_force is not None and not buoyant:
            f = problem.body_force(x)
            loc = (N[:, :, None] * f[:, None, :]).reshape(len(pt_piece), 2 * nb) * dV[:, None]
            np.add.at(rhs, vdofs[pt_piece].ravel(), loc.ravel())
        if buoyant:
            hydro_int += float((dV * problem.material_density[g.piece_material[pt_piece]] * ((x - origin) @ gvec)).sum())

    # Nitsche on the interface segments
    if len(g.seg_cell):
        Ns, Gs, xs, Js, _, invs = _basis(mesh, g.seg_cell, g.seg_xi)
        t = np.einsum("nij,nj->ni", Js, g.seg_dxi)
        ds = np.hypot(t[:, 0], t[:, 1])
        nrm = -np.einsum("nji,nj->ni", invs, g.seg_grad)  # -J^-T grad_ref(s_a - s_b): into b
        nrm /= np.hypot(nrm[:, 0], nrm[:, 1])[:, None]
        pa, pb = g.seg_a, g.seg_b
        ea, eb = eta_m[g.piece_material[pa]], eta_m[g.piece_material[pb]]
        # per (cell, pair) weights from the pieces' areas and the interface's length in the cell
        key = pa * g.n_pieces + pb
        _, inv_k = np.unique(key, return_inverse=True)
        length = np.bincount(inv_k, weights=ds)[inv_k]
        wa, wb = area[pa] / ea, area[pb] / eb
        ka, kb = wa / (wa + wb), wb / (wa + wb)
        lam = pen * length / (wa + wb)
        Jm = _jump(Ns)
        Avg = np.concatenate([ka[:, None, None] * _traction(Gs, nrm, ea), kb[:, None, None] * _traction(Gs, nrm, eb)],
                             axis=2)
        dofs = np.concatenate([vdofs[pa], vdofs[pb]], axis=1)
        if buoyant:  # the hydrostatic pressures' jump, a traction on the pieces' other average
            rho = problem.material_density
            jump = (rho[g.piece_material[pa]] - rho[g.piece_material[pb]]) * ((xs - origin) @ gvec)
            dual = _jump(Ns * kb[:, None], -Ns * ka[:, None])  # k_b v_a + k_a v_b
            np.add.at(rhs, dofs.ravel(), (np.einsum("nc,nci->ni", nrm, dual) * (jump * ds)[:, None]).ravel())
        psis, _ = _pressure_values(mesh, spaces.pressure_space, g.seg_cell, g.seg_xi, xs, invs)
        Q = np.concatenate([ka[:, None] * psis, kb[:, None] * psis], axis=1)
        nJ = np.einsum("nc,nci->ni", nrm, Jm)
        # summed per (cell, pair) in batched products: one block each instead of one per point
        order = np.argsort(inv_k, kind="stable")
        Jo, dso = Jm[order], ds[order]
        first, (Jp, Ap, wJp, Qw, nJp) = _padded(inv_k[order], Jo, Avg[order], Jo * dso[:, None, None],
                                               Q[order] * dso[:, None], nJ[order])
        P, q, _, m = Jp.shape
        Jp, Ap, wJp = Jp.reshape(P, 2 * q, m), Ap.reshape(P, 2 * q, m), wJp.reshape(P, 2 * q, m)
        JA = np.swapaxes(wJp, 1, 2) @ Ap
        rep = order[first]  # a point of each (cell, pair)
        Kn = -JA - np.swapaxes(JA, 1, 2) + lam[rep][:, None, None] * (np.swapaxes(wJp, 1, 2) @ Jp)
        A.add(dofs[rep], dofs[rep], Kn)
        pd = np.concatenate([spaces.pres[pa], spaces.pres[pb]], axis=1)
        B.add(pd[rep], dofs[rep], np.swapaxes(Qw, 1, 2) @ nJp)

    # ghost penalties across the faces beside cut cells, per material both cells hold
    _ghost_penalties(mesh, disc, g, spaces, vdofs, eta_m, gu, gp, h, A, C)

    Am = A.matrix((nv, nv))
    Bm = B.matrix((npr, nv))
    Cm = C.matrix((npr, npr))
    Mm = Mreg.matrix((npr, npr))
    t1 = time.perf_counter()

    # Dirichlet conditions: strongly on a material's copy of a node that a whole cell of that material holds,
    # weakly (Nitsche) on the cut cells' sides, where a copy may lie outside its material
    # (the exact data, without the flux correction made for the nodal interpolants: the cut cells' sides
    # integrate the data; what net flux the whole cells' interpolants leave, the pressure's multiplier takes up.
    # The cut solve's own shift, the interpolants' flux on the whole cells' sides and the data's on the cut ones,
    # changed no inclusion run and the laminates' by 0.1 %: measured, not kept)
    bcs = exact_data(problem.bcs)
    fixed_dofs, fixed_vals = constrained_dofs(mesh, bcs)
    node_value = np.full(2 * mesh.n_dof_nodes, np.nan)
    node_value[fixed_dofs] = fixed_vals
    pair_node = np.zeros(spaces.n_vel_pairs, dtype=np.int64)
    pair_node[spaces.vel.ravel()] = mesh.cell_dof_nodes[g.piece_cell].ravel()
    in_whole = np.zeros(spaces.n_vel_pairs, dtype=bool)
    in_whole[spaces.vel[whole_piece].ravel()] = True
    value = node_value[(2 * pair_node[:, None] + np.arange(2)[None]).ravel()]
    fixed = np.isfinite(value) & np.repeat(in_whole, 2)
    shear_free = (np.isin(pair_node, shear_free_nodes(mesh, bcs, constrained=(fixed_dofs, fixed_vals)))
                  if shear_free else None)
    Ab, Bb, rhs_b = _weak_dirichlet(mesh, bcs, g, spaces, scores, eta_m, pen, area, vdofs)
    Am = Am + Ab
    Bm = Bm + Bb
    rhs += rhs_b
    x_all = np.zeros(nv + npr)
    x_all[:nv][fixed] = value[fixed]
    const = np.ones(npr)  # the constant pressure's coefficients: every one, or the first of 1, x, y
    if spaces.pressure_space == "dPc1":
        const[:] = 0.0
        const[spaces.pres[:, 0]] = 1.0
    how = "direct"
    if spaces.pressure_space == "Q1":
        x_all, res, it = _solve_direct(Am, Bm, Cm, Mm, rhs, x_all, fixed, total / area.sum(),
                                       bool(problem.normalise_pressure), solver)
    else:
        x0 = x_all
        try:
            x_all, res, it = _solve_augmented(Am, Bm, Cm, Mm, rhs, x0, fixed, total,
                                              const if problem.normalise_pressure else None, spaces, solver,
                                              disc.qp.dV.sum(axis=1)[g.piece_cell] / eta_m[g.piece_material])
        except SingularSystemError as exc:  # the preconditioner's velocity block lost its definiteness to
            # rounding (a sliver's augmented pressure block): GMRES has nothing to run with
            log.info("cut solve: the preconditioner could not be factorised (%s)", exc)
            res, it = np.inf, 0
        how = "gmres"
        if not res <= _RESIDUAL_TOL:  # GMRES stalled (a preconditioner too far off): the whole factorisation
            log.info("cut solve: GMRES reached %.3g after %d iterations; factorising the saddle point whole", res, it)
            x_all, res, it = _solve_direct(Am, Bm, Cm, Mm, rhs, x0, fixed, total / area.sum(),
                                           bool(problem.normalise_pressure), solver)
            how = "gmres, then direct"
    if not res <= _RESIDUAL_TOL:
        raise SolveNotConvergedError(f"the cut solve's relative residual is {res:.3g} after {it} iteration(s), above "
                                     f"{_RESIDUAL_TOL:g}", div_residual=float(res), iterations=it)
    vel = x_all[:nv].reshape(-1, 2)
    pres = x_all[nv:nv + npr]
    hydrostatic = None
    if buoyant:
        mean = hydro_int / area.sum()
        hydrostatic = (gvec, origin, mean if problem.normalise_pressure else 0.0,
                       np.asarray(problem.material_density, dtype=float))
    if problem.normalise_pressure:
        pres = pres - const * (total @ pres) / area.sum()
    t2 = time.perf_counter()
    info = {"piece_area": area, "element": pair, "pieces": int(g.n_pieces), "cut_cells": int(g.cut.sum()),
            "velocity_unknowns": int(nv), "pressure_unknowns": int(npr), "residual": float(res), "iterations": it,
            "solver": how}
    return CutSolution(disc, g, eta_m, spaces, vel, pres, scores, {"assemble": t1 - t0, "solve": t2 - t1}, info,
                       hydrostatic, shear_free)

