"""Pre-processing: particle viscosities to quadrature-point viscosities."""

from . import cut, direct, element, exact, fitted, gauss, node  # noqa: F401  (register the schemes)
from .registry import SCHEMES, resolve_scheme, scheme_names

__all__ = ["SCHEMES", "resolve_scheme", "scheme_names", "project_viscosity"]


def project_viscosity(name: str, disc, problem, swarm=None, **options):
    """``eta_qp (n_cells, n_qp)`` from the scheme named ``name`` (the paper's names)."""
    import inspect

    spec, implied = resolve_scheme(name)
    if spec.needs_particles and swarm is None:
        raise ValueError(f"viscosity scheme {name!r} needs particles")
    internal = {"fit"} if spec.moves_mesh else set()  # the run passes the mesh's fit; it is no option
    accepted = [p.name for p in inspect.signature(spec.fn).parameters.values()
                if p.kind is p.KEYWORD_ONLY and p.name not in internal]
    unknown = sorted(set(options) - set(accepted) - set(implied) - internal)
    if unknown:
        raise ValueError(f"viscosity scheme {name!r} has no option {unknown[0]!r}; "
                         f"its options: {[a for a in accepted if a not in implied] or 'none'}")
    return spec.fn(disc, problem, swarm, **{**implied, **options})
