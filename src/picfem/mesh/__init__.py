"""Structured quadrilateral meshes, distortion, point location and fitting to the particles' interface."""

from .distort import sine_distortion
from .fit import FittedMesh, InterfaceFitError, fit_mesh_to_particles
from .locate import inverse_map, locate_points
from .structured import Mesh, box_mesh, graded_box_mesh

__all__ = ["Mesh", "box_mesh", "graded_box_mesh", "sine_distortion", "locate_points", "inverse_map",
           "fit_mesh_to_particles", "FittedMesh", "InterfaceFitError"]
