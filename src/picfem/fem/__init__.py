"""Reference elements, quadrature and isoparametric mapping."""

from .elements import Q1, Q2, ReferenceElement, element_by_name, lagrange_element
from .mapping import CellValues, cell_values, map_points
from .quadrature import QuadratureRule, composite_rule, gauss_legendre

__all__ = [
    "Q1", "Q2", "ReferenceElement", "element_by_name", "lagrange_element",
    "CellValues", "cell_values", "map_points",
    "QuadratureRule", "composite_rule", "gauss_legendre",
]
