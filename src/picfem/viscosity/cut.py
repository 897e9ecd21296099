"""``Cut``: the cut finite element method (:mod:`picfem.cut`), named among the schemes.

Beyond the paper. It projects no viscosity: the run reconstructs the particles' materials, cuts each cell
the interface crosses into one piece per material, each with its own unknowns and viscosity, and couples
them across the interface (:func:`picfem.cut.solve_cut`). Named here so that it is chosen, listed and
measured as every scheme is.
"""

from __future__ import annotations

from .registry import SchemeSpec, register_scheme

__all__ = []


def _solves_on_pieces(disc, problem, swarm, **options):
    raise ValueError("the Cut scheme solves on its own pieces: it gives no viscosity at the quadrature points "
                     "of a mesh (run it with run_model or picfem run --viscosity Cut)")


register_scheme(SchemeSpec("Cut", _solves_on_pieces, True,
                           "beyond the paper: the cut finite element method, each cell's material pieces "
                           "with their own unknowns, coupled across the particles' interface (Nitsche)",
                           cut=True))
