"""Structured quadrilateral meshes, distortion and point location."""

from .distort import sine_distortion
from .locate import inverse_map, locate_points
from .structured import Mesh, box_mesh, graded_box_mesh

__all__ = ["Mesh", "box_mesh", "graded_box_mesh", "sine_distortion", "locate_points", "inverse_map"]
