"""The solver's error type, importable without SciPy (the command line catches it)."""

__all__ = ["SingularSystemError"]


class SingularSystemError(RuntimeError):
    """The linear system could not be factorised or solved (it is singular)."""
