"""Physical units of the geodynamic models and their scaling.

Models in physical units are solved in km, cm/yr and viscosity relative to
``ETA_SCALE`` so that the system is well conditioned; stress in the output
is reported in MPa.
"""

from __future__ import annotations

__all__ = ["SECONDS_PER_YEAR", "ETA_SCALE", "stress_to_mpa", "physical_units"]

SECONDS_PER_YEAR = 365.25 * 24 * 3600.0
ETA_SCALE = 1e21  # Pa s
LENGTH_SCALE = 1e3  # m (1 km)
VELOCITY_SCALE = 0.01 / SECONDS_PER_YEAR  # m/s (1 cm/yr)


def stress_to_mpa() -> float:
    """Factor from the scaled stress (eta / ETA_SCALE times (cm/yr) / km) to MPa."""
    return ETA_SCALE * VELOCITY_SCALE / LENGTH_SCALE / 1e6


def physical_units() -> dict:
    """The ``Problem.units`` of a model in km, cm/yr and Pa s."""
    return {
        "length": "km",
        "velocity": "cm/yr",
        "viscosity": f"Pa s / {ETA_SCALE:g}",
        "viscosity_scale_Pa_s": ETA_SCALE,
        "stress": "MPa",
        "stress_factor": stress_to_mpa(),
        "velocity_factor": 1.0,
    }
