"""Particles carrying the materials."""

from .layouts import LAYOUTS, layout_points
from .swarm import Swarm, check_material_viscosity, make_swarm, relocate_swarm, swarm_from_positions

__all__ = ["LAYOUTS", "layout_points", "Swarm", "check_material_viscosity", "make_swarm", "relocate_swarm",
           "swarm_from_positions"]
