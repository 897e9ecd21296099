"""Models that evolve: particle advection, population control, time stepping with checkpoints."""

from .advect import INTEGRATORS, advect, velocity_at
from .history import first_peak
from .population import control_population, material_areas
from .stepper import EvolveSettings, evolve

__all__ = ["INTEGRATORS", "advect", "velocity_at", "control_population", "material_areas", "EvolveSettings",
           "evolve", "first_peak"]
