"""Field output for ParaView (XDMF + HDF5 through meshio)."""

from .fields import second_invariant, write_run

__all__ = ["write_run", "second_invariant"]
