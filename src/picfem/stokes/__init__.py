"""The Stokes problem: element pairs, boundary conditions, assembly and solve."""

from .bc import Dirichlet, constrained_dofs, free_slip
from .discretisation import DEFAULT_QUADRATURE, Discretisation, discretise, pressure_basis
from .linsolve import SingularSystemError, available_solvers, factorize
from .solve import StokesSolution, check_viscosity, solve_stokes

__all__ = [
    "Dirichlet", "constrained_dofs", "free_slip",
    "DEFAULT_QUADRATURE", "Discretisation", "discretise", "pressure_basis",
    "SingularSystemError", "available_solvers", "factorize",
    "StokesSolution", "check_viscosity", "solve_stokes",
]
