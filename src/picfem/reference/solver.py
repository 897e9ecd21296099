"""Stokes on a body-fitted triangulation with scikit-fem: P2 + cubic bubble velocity, discontinuous P1 pressure.

The pair (scikit-fem's ``ElementTriCCR`` with ``ElementTriP1DG``) is inf-sup stable and lets the
pressure jump across an interface; as every triangle holds one material, the viscosity is
constant per element and the stress ``2 eta sym(grad u)`` is a quadratic polynomial on each
triangle, discontinuous across interfaces: each side keeps its own. The assembly and the
elements are scikit-fem's, independent of picfem's quadrilateral kernels; the saddle-point
system is solved directly (PARDISO's symmetric indefinite factorisation where it is installed,
else SuperLU) and its residual checked.
"""

from __future__ import annotations

from dataclasses import dataclass

import logging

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
    """
    from skfem import Basis, BilinearForm, ElementTriCCR, ElementTriP1DG, ElementVector, LinearForm, MeshTri
    from skfem.helpers import ddot, div, dot, sym_grad

    from ..stokes.linsolve import factorize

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
    K = sp.bmat([[A, B.T, None], [B, None, sp.csr_matrix(m[:, None])], [None, sp.csr_matrix(m[None, :]), None]],
                format="csr")
    rhs = np.concatenate([f, np.zeros(n_p + 1)])
    fixed, values = _dirichlet(ub, bcs, box, exact)
    x = np.zeros(K.shape[0])
    x[fixed] = values
    free = np.setdiff1d(np.arange(K.shape[0]), fixed)
    # a symmetric scaling makes the blocks comparable whatever the viscosities and element sizes:
    # velocities by their stiffness diagonal, pressures by eta / area (the Schur complement's size)
    area = _areas(tri)
    d = np.ones(K.shape[0])
    d[:n_u] = 1.0 / np.sqrt(np.maximum(A.diagonal(), np.finfo(float).tiny))
    pdofs = pb.element_dofs  # (3, m)
    d[n_u + pdofs] = np.sqrt(eta / area)[None, :]
    d[-1] = 1.0 / max(np.linalg.norm(m * d[n_u:n_u + n_p]), np.finfo(float).tiny)
    Ds = sp.diags(d[free])
    Kff = (Ds @ K[free][:, free] @ Ds).tocsr()
    b = d[free] * (rhs[free] - K[free][:, fixed] @ values)
    n_f = len(free)
    T = sp.triu(Kff, format="coo")
    idx = np.arange(n_f)
    U = sp.coo_matrix((np.concatenate([T.data, np.zeros(n_f)]), (np.concatenate([T.row, idx]),
                       np.concatenate([T.col, idx]))), shape=(n_f, n_f)).tocsr()
    U.sort_indices()  # the pressure's zero diagonal kept as entries: PARDISO wants every diagonal
    factor = factorize(U, solver, upper=True, indefinite=True, one_off=True)
    try:
        y = factor.solve(b)
        r = b - Kff @ y
        # iterative refinement, the pivoting's perturbations undone; stopped where it no longer gains
        norms = [np.linalg.norm(r)]
        for _ in range(30):
            if norms[-1] <= 1e-13 * np.linalg.norm(b) or (len(norms) > 3 and norms[-1] > 0.9 * norms[-2]):
                break
            y += factor.solve(r)
            r = b - Kff @ y
            norms.append(np.linalg.norm(r))
        log.debug("refinement: relative residuals %s", [f"{v / np.linalg.norm(b):.1e}" for v in norms])
    finally:
        factor.release()
    scale = max(np.linalg.norm(b), np.linalg.norm(Kff @ y), np.finfo(float).tiny)
    residual = float(np.linalg.norm(r) / scale)
    if not residual <= RESIDUAL_TOL:
        raise SolveNotConvergedError(f"the body-fitted reference's direct solve left a relative residual of "
                                     f"{residual:.2e} (at most {RESIDUAL_TOL:g} accepted)", div_residual=residual,
                                     iterations=0)
    x[free] = d[free] * y
    u, p = x[:n_u], x[n_u:n_u + n_p]
    nodes = Basis(mesh, ub.elem, quadrature=(P2_NODES, np.full(6, 1.0 / 6.0)))
    field = nodes.interpolate(u)
    grad = np.asarray(field.grad)  # (2, 2, m, 6): d u_i / d x_j
    sym = 0.5 * (grad + grad.transpose(1, 0, 2, 3))
    stress = 2.0 * eta[:, None, None] * np.stack([sym[0, 0], sym[1, 1], sym[0, 1]], axis=-1)
    velocity = np.moveaxis(np.asarray(field), 0, -1)  # (m, 6, 2)
    pressure = np.asarray(nodes.with_element(ElementTriP1DG()).interpolate(p))
    return TriangleSolution(tri, velocity, pressure, stress, eta, residual, int(len(free)))


def _areas(tri: Triangulation) -> np.ndarray:
    a, b, c = (tri.nodes[tri.triangles[:, i]] for i in range(3))
    return 0.5 * np.abs((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))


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
