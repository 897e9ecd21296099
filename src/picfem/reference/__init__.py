"""Converged references on body-fitted meshes, for the models without exact solutions.

A model's material regions (their exact shapes, :attr:`picfem.models.base.ModelInfo.regions`)
are meshed conformingly with Gmsh (:mod:`~picfem.reference.mesh`), Stokes is solved on the
triangles with scikit-fem's P2-plus-bubble / discontinuous P1 pair
(:mod:`~picfem.reference.solver`), at several refinements; the record of how the levels
approach one another (:mod:`~picfem.reference.build`) is the reference's own uncertainty.
"""

from .build import (Reference, ReferenceNotConvergedError, build_reference, default_sizes, estimate_reference_bytes,
                    load_reference)
from .field import ReferenceField, read_field, write_field
from .mesh import MeshSizes, Triangulation, triangulate
from .solver import TriangleSolution, solve_stokes

__all__ = ["build_reference", "load_reference", "default_sizes", "estimate_reference_bytes", "Reference",
           "ReferenceNotConvergedError", "ReferenceField", "read_field", "write_field", "MeshSizes", "Triangulation",
           "triangulate", "TriangleSolution", "solve_stokes"]
