"""The Stokes problem: element pairs, boundary conditions, assembly and solve.

The names below are loaded on first use (PEP 562), so that a model that only
needs its boundary conditions does not import SciPy's sparse matrices.
"""

import importlib

_WHERE = {
    "Dirichlet": "bc", "constrained_dofs": "bc", "free_slip": "bc",
    "DEFAULT_QUADRATURE": "discretisation", "Discretisation": "discretisation", "discretise": "discretisation",
    "pressure_basis": "discretisation", "PAIRS": "discretisation",
    "normalise_pressure": "pressure", "pressure_mean": "pressure",
    "SingularSystemError": "errors", "SolveNotConvergedError": "errors",
    "IncompatibleBoundaryError": "modes", "available_solvers": "linsolve", "factorize": "linsolve",
    "StokesSolution": "solve", "check_viscosity": "solve", "solve_stokes": "solve",
}

__all__ = list(_WHERE)


def __getattr__(name):
    if name in _WHERE:
        return getattr(importlib.import_module(f".{_WHERE[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted(list(globals()) + __all__)
