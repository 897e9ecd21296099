"""Error measures and convergence rates: how far a solution lies from an exact one, and how fast that falls.

The core below the models and studies: a run measures itself with these, a study averages and fits them.
"""

from .errors import FIELDS, ErrorEvaluator, ErrorRule, compute_errors
from .rates import convergence_rate, ensemble_stats

__all__ = ["FIELDS", "ErrorRule", "ErrorEvaluator", "compute_errors", "convergence_rate", "ensemble_stats"]
