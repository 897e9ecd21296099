"""The first vrms peak of an evolution's history."""

import numpy as np
import pytest

from picfem.evolve import first_peak


def test_the_first_peak_is_the_curve_s_not_a_wiggle_of_the_particles():
    # a peak at t = 220 of a smooth rise and fall, with a two-step zig-zag of 1 % on it (Direct's
    # Rayleigh-Taylor vrms jitters by up to 0.4 % a step): the first sample above its two neighbours lies 8 time
    # units early
    t = np.arange(150.0, 300.0, 0.74)
    smooth = 3.17e-3 * np.exp(-((t - 220.0) / 25.0) ** 2)
    v = smooth * (1.0 + 1e-2 * (-1.0) ** np.arange(len(t)))
    naive = next(i for i in range(1, len(v) - 1) if v[i] >= v[i - 1] and v[i] > v[i + 1])
    assert t[naive] < 213.0
    tp, vp = first_peak(t, v)
    assert tp == pytest.approx(220.0, abs=0.5) and vp == pytest.approx(3.17e-3, rel=2e-3)
    # the first of two peaks, and the parabola's vertex between the samples
    t2 = np.linspace(0.0, 10.0, 201)
    v2 = np.sin(t2 - 0.013)
    tp, vp = first_peak(t2, v2)
    assert tp == pytest.approx(np.pi / 2 + 0.013, abs=1e-4) and vp == pytest.approx(1.0, abs=1e-4)


def test_a_series_without_a_peak_gives_its_largest_sample_and_bad_series_are_errors():
    assert first_peak([0.0, 1.0, 2.0], [1.0, 2.0, 3.0]) == (2.0, 3.0)
    with pytest.raises(ValueError, match="same length"):
        first_peak([0.0, 1.0], [1.0])
    with pytest.raises(ValueError, match="at least 1"):
        first_peak([0.0, 1.0], [1.0, 2.0], neighbours=0)
