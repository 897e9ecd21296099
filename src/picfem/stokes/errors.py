"""The solver's error types, importable without SciPy (the command line catches them)."""

__all__ = ["SingularSystemError", "SolveNotConvergedError"]


class SingularSystemError(RuntimeError):
    """The linear system could not be factorised or solved (it is singular)."""


class SolveNotConvergedError(RuntimeError):
    """The Stokes iteration stopped before the divergence reached its tolerance: the result is not a solution.

    Attributes
    ----------
    reason : str
        One line: what stopped and where.
    div_residual : float
        The relative divergence residual reached.
    iterations : int
        Pressure iterations taken.
    """

    def __init__(self, reason: str, *, div_residual: float, iterations: int):
        super().__init__(reason)
        self.reason = reason
        self.div_residual = float(div_residual)
        self.iterations = int(iterations)
