"""Exact solutions, vectorised over points ``(n, 2)``."""

from .base import ExactSolution
from .manufactured import Manufactured
from .simple_shear import SimpleShear
from .solcx import SolCx

__all__ = ["ExactSolution", "SimpleShear", "SolCx", "Manufactured"]
