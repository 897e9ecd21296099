"""Exact solutions, vectorised over points ``(n, 2)``."""

from .base import ExactSolution
from .inclusion import Inclusion
from .laminate import Laminate
from .manufactured import Manufactured
from .simple_shear import SimpleShear
from .solcx import SolCx
from .solkz import SolKz

__all__ = ["ExactSolution", "SimpleShear", "SolCx", "SolKz", "Inclusion", "Laminate", "Manufactured"]
