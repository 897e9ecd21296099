"""Gauss-Legendre rules on the reference square [-1, 1]^2."""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

__all__ = ["QuadratureRule", "gauss_legendre", "composite_rule"]


@dataclass(frozen=True)
class QuadratureRule:
    """Points and weights on the reference square.

    Attributes
    ----------
    points : (n_qp, 2) ndarray
        Reference coordinates (xi, eta) in [-1, 1]^2.
    weights : (n_qp,) ndarray
        Weights; they sum to 4, the area of the reference square.
    """

    points: np.ndarray
    weights: np.ndarray

    @property
    def n_qp(self) -> int:
        return len(self.weights)


@lru_cache(maxsize=None)
def gauss_legendre(n: int) -> QuadratureRule:
    """Tensor-product Gauss-Legendre rule with ``n`` points per axis.

    Exact for every monomial xi^a eta^b with a, b <= 2 n - 1.  Points are
    ordered with xi running fastest.
    """
    if int(n) != n or n < 1:
        raise ValueError(f"quadrature points per axis must be a positive integer, got {n!r}")
    x, w = np.polynomial.legendre.leggauss(int(n))
    xi, eta = np.meshgrid(x, x, indexing="xy")
    points = np.column_stack([xi.ravel(), eta.ravel()])
    weights = np.outer(w, w).ravel()
    points.flags.writeable = False
    weights.flags.writeable = False
    return QuadratureRule(points, weights)


@lru_cache(maxsize=None)
def composite_rule(n_sub: int, n: int) -> QuadratureRule:
    """Gauss rule of ``n`` points per axis on each of ``n_sub`` x ``n_sub`` sub-squares.

    Used for error integrals: the exact fields jump inside mixed cells, where
    one high-order Gauss rule would not converge, while a composite rule does.
    """
    if int(n_sub) != n_sub or n_sub < 1:
        raise ValueError(f"sub-cells per axis must be a positive integer, got {n_sub!r}")
    base = gauss_legendre(n)
    h = 2.0 / n_sub
    centres = -1.0 + h * (np.arange(n_sub) + 0.5)
    cx, cy = np.meshgrid(centres, centres, indexing="xy")
    offsets = np.column_stack([cx.ravel(), cy.ravel()])
    points = (offsets[:, None, :] + 0.5 * h * base.points[None, :, :]).reshape(-1, 2)
    weights = np.tile(base.weights * (0.5 * h) ** 2, len(offsets))
    points.flags.writeable = False
    weights.flags.writeable = False
    return QuadratureRule(points, weights)
