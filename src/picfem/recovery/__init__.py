"""Post-processing: continuous nodal stress from the quadrature-point stress."""

from . import l2, nodal, sides, spr  # noqa: F401  (register the schemes)
from .base import RECOVERY, recover, recovery_names, stress_components_qp
from .field import StressField

__all__ = ["RECOVERY", "recover", "recovery_names", "stress_components_qp", "StressField"]
