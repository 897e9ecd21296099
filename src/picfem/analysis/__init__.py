"""Error norms, convergence rates and studies."""

from .errors import FIELDS, ErrorRule, compute_errors

__all__ = ["FIELDS", "ErrorRule", "compute_errors"]
