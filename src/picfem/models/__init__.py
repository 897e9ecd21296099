"""The paper's models as functions of their parameters, and single runs.

Importing this package registers the models (cheap: NumPy only); the run
pipeline (``run_model``, ``build_problem``, ``RunResult``) loads on first use.
"""

import importlib

from . import analytic_models, geometry, laminate, physical, rayleigh_taylor  # noqa: F401  (registers the models)
from .analytic_models import simple_shear, simple_shear_distorted, solcx
from .base import MODELS, ModelSpec, Problem, get_model, model_names
from .define import define_model, register

_LAZY = {"RunResult": "run", "build_problem": "run", "run_model": "run"}

__all__ = [
    "MODELS", "ModelSpec", "Problem", "get_model", "model_names",
    "simple_shear", "simple_shear_distorted", "solcx",
    "define_model", "register",
    "RunResult", "build_problem", "run_model",
]


def __getattr__(name):
    if name in _LAZY:
        return getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
