"""Reference quadrilateral elements: Q1 (4 nodes) and Q2 (9 nodes).

Local node order: the four corners counter-clockwise from (-1, -1), then (Q2)
the mid-sides bottom, right, top, left, then the centre.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["ReferenceElement", "Q1", "Q2", "lagrange_element", "element_by_name"]

_Q1_IJ = [(0, 0), (1, 0), (1, 1), (0, 1)]
_Q2_IJ = [(0, 0), (2, 0), (2, 2), (0, 2), (1, 0), (2, 1), (1, 2), (0, 1), (1, 1)]


def _lagrange_1d(nodes: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """1D Lagrange basis on ``nodes`` and its derivative at ``x``: (n_x, n_nodes) each."""
    x = np.asarray(x, dtype=float)
    if len(nodes) == 2:  # -1, 1: the closed forms, on the hot path of point mapping
        val = np.empty((len(x), 2))
        val[:, 0] = 0.5 * (1.0 - x)
        val[:, 1] = 0.5 * (1.0 + x)
        der = np.empty((len(x), 2))
        der[:, 0], der[:, 1] = -0.5, 0.5
        return val, der
    if len(nodes) == 3:  # -1, 0, 1
        val = np.empty((len(x), 3))
        val[:, 0] = 0.5 * x * (x - 1.0)
        val[:, 1] = 1.0 - x * x
        val[:, 2] = 0.5 * x * (x + 1.0)
        der = np.empty((len(x), 3))
        der[:, 0] = x - 0.5
        der[:, 1] = -2.0 * x
        der[:, 2] = x + 0.5
        return val, der
    x = x[:, None]
    n = len(nodes)
    val = np.ones((x.shape[0], n))
    der = np.zeros((x.shape[0], n))
    for i in range(n):
        others = [nodes[j] for j in range(n) if j != i]
        denom = np.prod([nodes[i] - o for o in others])
        factors = [x[:, 0] - o for o in others]
        val[:, i] = np.prod(factors, axis=0) / denom
        for k in range(len(others)):
            der[:, i] += np.prod([f for m, f in enumerate(factors) if m != k], axis=0) / denom
    return val, der


@dataclass(frozen=True)
class ReferenceElement:
    """A tensor-product Lagrange element on [-1, 1]^2.

    Attributes
    ----------
    name : str
        ``"Q1"`` or ``"Q2"``.
    degree : int
        Polynomial degree per axis.
    nodes : (n_basis, 2) ndarray
        Reference coordinates of the local nodes.
    """

    name: str
    degree: int
    nodes: np.ndarray
    _ij: tuple

    @property
    def n_basis(self) -> int:
        return len(self.nodes)

    def _1d(self, x):
        nodes1 = np.linspace(-1.0, 1.0, self.degree + 1)
        return _lagrange_1d(nodes1, x)

    def values(self, points: np.ndarray) -> np.ndarray:
        """Shape functions at reference points.

        Parameters
        ----------
        points : (n_points, 2) array_like

        Returns
        -------
        (n_points, n_basis) ndarray
        """
        points = np.atleast_2d(np.asarray(points, dtype=float))
        if self.degree == 1:  # the bilinear closed form: the hot path of particle advection
            x, y = points[:, 0], points[:, 1]
            xm, xp = 0.5 - 0.5 * x, 0.5 + 0.5 * x
            ym, yp = 0.5 - 0.5 * y, 0.5 + 0.5 * y
            out = np.empty((len(points), 4))
            np.multiply(xm, ym, out=out[:, 0])
            np.multiply(xp, ym, out=out[:, 1])
            np.multiply(xp, yp, out=out[:, 2])
            np.multiply(xm, yp, out=out[:, 3])
            return out
        vx, _ = self._1d(points[:, 0])
        vy, _ = self._1d(points[:, 1])
        i, j = np.array(self._ij).T
        return np.take(vx, i, axis=1) * np.take(vy, j, axis=1)

    def gradients(self, points: np.ndarray) -> np.ndarray:
        """Reference gradients of the shape functions.

        Returns
        -------
        (n_points, n_basis, 2) ndarray
            d N / d xi and d N / d eta.
        """
        points = np.atleast_2d(np.asarray(points, dtype=float))
        vx, dx = self._1d(points[:, 0])
        vy, dy = self._1d(points[:, 1])
        i, j = np.array(self._ij).T
        return np.stack([dx[:, i] * vy[:, j], vx[:, i] * dy[:, j]], axis=-1)


def lagrange_element(degree: int) -> ReferenceElement:
    """The Q1 (``degree=1``) or Q2 (``degree=2``) reference element."""
    ij = {1: _Q1_IJ, 2: _Q2_IJ}.get(degree)
    if ij is None:
        raise ValueError(f"element degree must be 1 or 2, got {degree!r}")
    nodes1 = np.linspace(-1.0, 1.0, degree + 1)
    nodes = np.array([[nodes1[i], nodes1[j]] for i, j in ij])
    nodes.flags.writeable = False
    return ReferenceElement(f"Q{degree}", degree, nodes, tuple(ij))


Q1 = lagrange_element(1)
Q2 = lagrange_element(2)

#: The Stokes element pairs by name, each with its velocity element: Q1/dQ0, Q2/dPc1 and Q2-Q1 (Taylor-Hood).
ELEMENTS = {"Q1": Q1, "Q2": Q2, "Q2-Q1": Q2}


def element_by_name(name: str) -> ReferenceElement:
    """The velocity element of the pair ``"Q1"``, ``"Q2"`` or ``"Q2-Q1"``; any other name is an error listing the valid ones."""
    try:
        return ELEMENTS[name]
    except (KeyError, TypeError):
        raise ValueError(f"unknown element {name!r}; expected one of {list(ELEMENTS)}") from None
