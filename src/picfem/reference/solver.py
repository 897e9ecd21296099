"""Stokes on a body-fitted triangulation with scikit-fem: P2 + cubic bubble velocity, discontinuous P1 pressure.

The pair (scikit-fem's ``ElementTriCCR`` with ``ElementTriP1DG``) is inf-sup stable and lets the
pressure jump across an interface; as every triangle holds one material, the viscosity is
constant per element and the stress ``2 eta sym(grad u)`` is a quadratic polynomial on each
triangle, discontinuous across interfaces: each side keeps its own. The assembly and the
elements are scikit-fem's, independent of picfem's quadrilateral kernels. The saddle point is
solved by an augmented Lagrangian: the pressure is discontinuous, so its mass matrix (weighted by
1 / eta) inverts triangle by triangle, ``A + r B^T W^-1 B`` is symmetric positive definite and
factorised once (PARDISO, CHOLMOD or SuperLU), and a few pressure updates drive the divergence
to rounding; a residual above :data:`RESIDUAL_TOL` is an error.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from ..stokes.errors import SolveNotConvergedError
from .mesh import Triangulation

__all__ = ["TriangleSolution", "solve_stokes", "P2_NODES", "RESIDUAL_TOL"]

#: The reference triangle's P2 nodes: vertices, then the midpoints of edges 01, 12, 20 (meshio's triangle6).
P2_NODES = np.array([[0.0, 1.0, 0.0, 0.5, 0.5, 0.0], [0.0, 0.0, 1.0, 0.0, 0.5, 0.5]])
#: The largest relative residual of the solved system accepted.
RESIDUAL_TOL = 1e-8
log = logging.getLogger(__name__)
_INTORDER = 4  # exact for the stiffness (quartic on a triangle of one viscosity) and the divergence


@dataclass(frozen=True)
class TriangleSolution:
    """A solution's fields at every triangle's six P2 nodes (discontinuous: per triangle, per side).

    Attributes
    ----------
    mesh : Triangulation
    positions : (m, 6, 2) ndarray
        The six nodes of every triangle (on a circle where its edge is curved).
    velocity : (m, 6, 2) ndarray
    pressure : (m, 6) ndarray
    stress : (m, 6, 3) ndarray
        Deviatoric stress ``tau_xx, tau_yy, tau_xy`` (``2 eta sym(grad u)``), exact on each triangle.
    viscosity : (m,) ndarray
    residual : float
        Relative residual of the solved linear system.
    n_unknowns : int
    """

    mesh: Triangulation
    positions: np.ndarray
    velocity: np.ndarray
    pressure: np.ndarray
    stress: np.ndarray
    viscosity: np.ndarray
    residual: float
    n_unknowns: int


def _component_values(value, xy):
    return np.broadcast_to(np.asarray(value(xy) if callable(value) else value, dtype=float), (len(xy),))


def solve_stokes(tri: Triangulation, viscosity: np.ndarray, bcs, box, *, body_force=None, exact=None,
                 solver: str = "auto") -> TriangleSolution:
    """Solve Stokes on ``tri`` with one viscosity per triangle.

    Parameters
    ----------
    viscosity : (m,) array_like
        Per triangle, positive.
    bcs : sequence of Dirichlet
        The model's conditions (:class:`picfem.stokes.bc.Dirichlet`, applied in order: a later one wins
        at a shared node); with ``exact``, prescribed components take the exact velocity instead of the
        model's own values (which may be corrected for a quadrilateral mesh).
    box : (xmin, xmax, ymin, ymax)
    body_force : callable, optional
        ``(n, 2) points -> (n, 2)``.
    solver : str
        The back-end of :func:`picfem.stokes.linsolve.factorize`.

    Raises
    ------
    SolveNotConvergedError
        When the solved system's relative residual exceeds :data:`RESIDUAL_TOL`.
    IncompatibleBoundaryError
        When every normal velocity is prescribed and the data carry a net inflow.
    """
    from skfem import Basis, BilinearForm, ElementTriCCR, ElementTriP1DG, ElementVector, LinearForm, MeshTri, MeshTri2
    from skfem.helpers import ddot, div, dot, sym_grad

    if tri.curved is not None:  # quadratic triangles: the isoparametric map follows the circle
        mesh = MeshTri2(np.ascontiguousarray(tri.nodes.T), np.ascontiguousarray(tri.curved.T), sort_t=False)
    else:
        mesh = MeshTri(np.ascontiguousarray(tri.nodes.T), np.ascontiguousarray(tri.triangles.T), sort_t=False)
    ub = Basis(mesh, ElementVector(ElementTriCCR()), intorder=_INTORDER)
    pb = ub.with_element(ElementTriP1DG())
    eta = np.asarray(viscosity, dtype=float)
    eta_qp = ub.zero_w() + eta[:, None]

    @BilinearForm
    def viscous(u, v, w):
        return 2.0 * w["eta"] * ddot(sym_grad(u), sym_grad(v))

    @BilinearForm
    def divergence(u, q, w):
        return -div(u) * q

    @LinearForm
    def mean(q, w):
        return q

    A = viscous.assemble(ub, eta=eta_qp)
    B = divergence.assemble(ub, pb)
    m = mean.assemble(pb)
    f = np.zeros(ub.N)
    if body_force is not None:
        @LinearForm
        def force(v, w):
            x = w.x.reshape(2, -1).T
            fx = np.asarray(body_force(x), dtype=float).T.reshape(w.x.shape)
            return dot(fx, v)

        f = force.assemble(ub)
    n_u, n_p = ub.N, pb.N
    fixed, values = _dirichlet(ub, bcs, box, exact)
    free = np.setdiff1d(np.arange(n_u), fixed)
    A, B = A.tocsr(), B.tocsr()
    A_ff = A[free][:, free]
    B_f, B_x = B[:, free], B[:, fixed]
    f_f = f[free] - A[free][:, fixed] @ values
    g = -(B_x @ values)  # B_f u_f = g: the boundary data's divergence moved over
    ones = np.ones(n_p)
    if np.abs(B_f.T @ ones).max() <= 1e-10 * max(abs(B_f).sum(axis=0).max(), np.finfo(float).tiny):
        # every normal velocity fixed: the pressure is defined up to a constant, and the data must carry no
        # net flux; a rounding's worth (or the interpolation of curved data) is taken out, more is an error
        flux, size = ones @ g, np.abs(B_x).sum(axis=0).A1 @ np.abs(values)
        if abs(flux) > 1e-3 * max(size, np.finfo(float).tiny):  # an incompatible set: O(1); rounding: <= 1e-5
            from ..stokes.modes import IncompatibleBoundaryError

            raise IncompatibleBoundaryError(f"every normal velocity on the boundary is prescribed, and together they "
                                            f"carry a net inflow of {-flux:.3e} ({abs(flux) / size:.1e} of the "
                                            "total |flux|): an incompressible flow cannot take them")
        g = g - ones * flux / n_p
    Winv = _weights(pb, eta)
    u_f, p, residual, iterations = _augmented_lagrangian(A_ff, B_f, Winv, f_f, g, solver)
    if not residual <= RESIDUAL_TOL:
        raise SolveNotConvergedError(f"the body-fitted reference's pressure iteration stopped at a relative "
                                     f"residual of {residual:.2e} after {iterations} iterations (at most "
                                     f"{RESIDUAL_TOL:g} accepted)", div_residual=residual, iterations=iterations)
    u = np.zeros(n_u)
    u[fixed], u[free] = values, u_f
    p = p - (m @ p) / m.sum()  # zero mean
    nodes = Basis(mesh, ub.elem, quadrature=(P2_NODES, np.full(6, 1.0 / 6.0)))
    field = nodes.interpolate(u)
    grad = np.asarray(field.grad)  # (2, 2, m, 6): d u_i / d x_j
    sym = 0.5 * (grad + grad.transpose(1, 0, 2, 3))
    stress = 2.0 * eta[:, None, None] * np.stack([sym[0, 0], sym[1, 1], sym[0, 1]], axis=-1)
    velocity = np.moveaxis(np.asarray(field), 0, -1)  # (m, 6, 2)
    pressure = np.asarray(nodes.with_element(ElementTriP1DG()).interpolate(p))
    positions = np.moveaxis(np.asarray(nodes.global_coordinates()), 0, -1)  # (m, 6, 2)
    return TriangleSolution(tri, positions, velocity, pressure, stress, eta, residual, int(len(free) + n_p))


#: The augmented Lagrangian's penalty, relative to the viscosity (the divergence is weighted by 1 / eta).
PENALTY = 1e4


def _weights(pb, eta):
    """``W^-1``: the inverse of the pressure mass matrix weighted by 1 / eta, block-diagonal (3 x 3 per triangle)."""
    from skfem import BilinearForm

    @BilinearForm
    def mass(p, q, w):
        return p * q

    M = mass.assemble(pb).tocsr()
    ed = pb.element_dofs  # (3, m)
    blocks = np.stack([np.stack([np.asarray(M[ed[i], ed[j]]).ravel() for j in range(3)], axis=-1)
                       for i in range(3)], axis=-2)  # (m, 3, 3)
    inv = np.linalg.inv(blocks) * eta[:, None, None]
    rows = np.repeat(ed.T[:, :, None], 3, axis=2)
    cols = np.repeat(ed.T[:, None, :], 3, axis=1)
    return sp.csr_matrix((inv.ravel(), (rows.ravel(), cols.ravel())), shape=M.shape)


def _augmented_lagrangian(A, B, Winv, f, g, solver, *, max_iterations: int = 30):
    """``(u, p, residual, iterations)`` of ``A u + B^T p = f``, ``B u = g`` by Uzawa on the augmented system.

    ``A + r B^T W^-1 B`` is symmetric positive definite: one Cholesky-type factorisation, then a
    back-solve per pressure update; each update divides the divergence by about ``r``. The
    factorisation's rounding, amplified by ``r``, is then taken out by defect correction on the
    saddle point itself (the same iteration applied to its residuals). ``residual`` is the larger
    of the relative divergence and momentum residuals.
    """
    from ..stokes import linsolve

    r = PENALTY
    BtW = (B.T @ Winv).tocsr()
    K = (A + r * (BtW @ B)).tocsr()
    factor = linsolve.factorize(sp.triu(K, format="csr"), solver, upper=True, one_off=True)
    absA, absB = abs(A), abs(B)

    def relative(r, absM, u, rhs):
        """``|r|`` over the larger of ``| |M| |u| |`` and ``|rhs|``: a residual of ``M u = rhs``, relative."""
        return np.linalg.norm(r) / max(np.linalg.norm(absM @ np.abs(u)), np.linalg.norm(rhs), np.finfo(float).tiny)

    def uzawa(f, g):
        p = np.zeros(B.shape[0])
        shift = f + r * (BtW @ g)
        last, n = np.inf, 0
        for n in range(1, max_iterations + 1):
            u = factor.solve(shift - B.T @ p)
            res = B @ u - g
            p = p + r * (Winv @ res)
            size = relative(res, absB, u, g)
            if size <= 1e-15 or size > 0.5 * last:  # rounding reached, or no more gain
                break
            last = size
        return u, p, n

    def residuals(u, p):
        rm, rc = f - A @ u - B.T @ p, g - B @ u
        return rm, rc, max(relative(rc, absB, u, g), relative(rm, absA, u, f))

    try:
        u, p, iterations = uzawa(f, g)
        rm, rc, size = residuals(u, p)
        history = [size]
        for _ in range(4):  # defect correction
            if size <= 1e-14:
                break
            du, dp, n = uzawa(rm, rc)
            u, p, iterations = u + du, p + dp, iterations + n
            rm, rc, size = residuals(u, p)
            history.append(size)
            if size > 0.5 * history[-2]:
                break
    finally:
        factor.release()
    log.debug("augmented Lagrangian: %d pressure updates, relative residuals %s", iterations,
              [f"{h:.1e}" for h in history])
    return u, p, history[-1], iterations


def _dirichlet(ub, bcs, box, exact):
    """The fixed unknowns (velocity components on the sides) and their values, later conditions winning."""
    xmin, xmax, ymin, ymax = box
    tol = 1e-9 * max(xmax - xmin, ymax - ymin)
    on_side = {"left": lambda x: np.abs(x[0] - xmin) < tol, "right": lambda x: np.abs(x[0] - xmax) < tol,
               "bottom": lambda x: np.abs(x[1] - ymin) < tol, "top": lambda x: np.abs(x[1] - ymax) < tol}
    values = {}
    for d in bcs:
        facets = ub.mesh.facets_satisfying(on_side[d.boundary], boundaries_only=True)
        dofs = ub.get_dofs(facets).all(f"u^{d.component + 1}")
        xy = ub.doflocs[:, dofs].T
        v = exact.velocity(xy)[:, d.component] if exact is not None else _component_values(d.value, xy)
        values.update(zip(dofs.tolist(), np.asarray(v, dtype=float).tolist()))
    fixed = np.fromiter(values, dtype=np.int64, count=len(values))
    order = np.argsort(fixed)
    return fixed[order], np.fromiter(values.values(), dtype=float, count=len(values))[order]
