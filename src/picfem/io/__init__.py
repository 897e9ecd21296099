"""Field output for ParaView (XDMF + HDF5 through meshio)."""

from .fields import check_out_dir, run_stem, second_invariant, write_failed_run, write_run

__all__ = ["write_run", "write_failed_run", "check_out_dir", "run_stem", "second_invariant"]
