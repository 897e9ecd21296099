"""Convergence rates from ensembles of runs."""

from __future__ import annotations

import numpy as np

__all__ = ["convergence_rate", "ensemble_stats"]


def convergence_rate(h, error) -> float:
    """Slope of the least-squares line through ``(log h, log error)``.

    Positive means converging: ``error ~ C h^rate``.

    Raises
    ------
    ValueError
        With fewer than two sizes or a non-positive error.
    """
    h = np.asarray(h, dtype=float)
    e = np.asarray(error, dtype=float)
    if h.shape != e.shape or h.ndim != 1 or len(h) < 2:
        raise ValueError("a rate needs errors at two or more mesh sizes")
    if np.any(~np.isfinite(e)) or np.any(e <= 0) or np.any(h <= 0):
        raise ValueError("a rate needs positive, finite errors and mesh sizes")
    return float(np.polyfit(np.log(h), np.log(e), 1)[0])


def ensemble_stats(values_by_n: dict) -> dict:
    """Per mesh size: mean, minimum and maximum over the ensemble members.

    Parameters
    ----------
    values_by_n : dict of int to list of float
    """
    return {n: {"mean": float(np.mean(v)), "min": float(np.min(v)), "max": float(np.max(v)), "count": len(v)}
            for n, v in sorted(values_by_n.items())}
