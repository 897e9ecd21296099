"""An unfitted (cut) finite element method for Stokes flow with material interfaces inside cells.

The mesh stays put. Each cell that an interface crosses carries one copy of its velocity and pressure
unknowns per material piece (Hansbo and Hansbo's doubling); the pieces are coupled across the
interface by Nitsche's method with weights robust in the viscosity contrast and in the pieces' sizes,
and small pieces are held by ghost penalties on the faces of the cut cells. See
:mod:`picfem.cut.geometry` for the pieces and :mod:`picfem.cut.solve` for the method.
"""

from .geometry import CutGeometry, cut_geometry
from .scores import particle_scores, region_scores
from .solve import CUT_DEFAULTS, CutSolution, CutStressField, solve_cut

__all__ = ["CutGeometry", "cut_geometry", "particle_scores", "region_scores", "CUT_DEFAULTS", "CutSolution",
           "CutStressField", "solve_cut"]
