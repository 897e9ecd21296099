"""Structured quadrilateral meshes, distortion, point location and fitting to the particles' interface."""

import importlib

from .distort import sine_distortion
from .locate import inverse_map, locate_points
from .structured import Mesh, box_mesh, graded_box_mesh

# the fit (a few ms to import) loads on first use: only the Fitted scheme needs it
_LAZY = {"FittedMesh": "fit", "InterfaceFitError": "fit", "fit_mesh_to_particles": "fit"}

__all__ = ["Mesh", "box_mesh", "graded_box_mesh", "sine_distortion", "locate_points", "inverse_map",
           "fit_mesh_to_particles", "FittedMesh", "InterfaceFitError"]


def __getattr__(name):
    if name in _LAZY:
        return getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
