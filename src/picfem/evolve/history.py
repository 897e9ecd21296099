"""What an evolution's history says: its first vrms peak."""

from __future__ import annotations

import numpy as np

__all__ = ["PEAK_NEIGHBOURS", "first_peak"]

#: A sample is the first peak when it is the largest of this many samples either side of it. The particles'
#: jitter puts a two-step zig-zag into vrms (Direct's Rayleigh-Taylor at 64 x 70 rose by 0.3 % from one step to
#: the next around t = 215 and fell back): the first sample larger than its two neighbours was such a wiggle
#: there, 6 time units before the peak of the curve.
PEAK_NEIGHBOURS = 5


def first_peak(times, values, neighbours: int = PEAK_NEIGHBOURS) -> tuple[float, float]:
    """``(time, value)`` of the first peak of a sampled series (an evolution's vrms).

    The first sample that is the largest of the ``neighbours`` samples on either side of it, refined by the
    least-squares parabola through those ``2 neighbours + 1`` samples (its vertex, where that lies among
    them; the sample itself otherwise). A series without such a sample (too short, or rising to its end)
    gives its largest sample.
    """
    t = np.asarray(times, dtype=float)
    v = np.asarray(values, dtype=float)
    if t.shape != v.shape or t.ndim != 1 or len(t) == 0:
        raise ValueError(f"first_peak needs two 1-D series of the same length, got shapes {t.shape} and {v.shape}")
    k = int(neighbours)
    if k < 1:
        raise ValueError(f"neighbours must be at least 1, got {neighbours!r}")
    for i in range(k, len(v) - k):
        window = v[i - k:i + k + 1]
        if v[i] >= window.max() and v[i] > min(v[i - k], v[i + k]):
            ts, vs = t[i - k:i + k + 1], window
            a, b, c = np.polyfit(ts - t[i], vs, 2)
            if a < 0 and ts[0] <= t[i] - b / (2 * a) <= ts[-1]:
                dt = -b / (2 * a)
                return float(t[i] + dt), float(c - b * b / (4 * a))
            return float(t[i]), float(v[i])
    i = int(np.argmax(v))
    return float(t[i]), float(v[i])
