"""Studies: ensembles of runs, their result store, rate tables and reports, comparisons with references.

The error measures themselves are in :mod:`picfem.measures` (re-exported here for convenience).
"""

from ..measures import FIELDS, ErrorRule, compute_errors

__all__ = ["FIELDS", "ErrorRule", "compute_errors"]
