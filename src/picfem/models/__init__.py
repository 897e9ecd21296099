"""The paper's models as functions of their parameters, and single runs."""

from . import analytic_models, physical  # noqa: F401  (registers the models)
from .analytic_models import simple_shear, simple_shear_distorted, solcx
from .base import MODELS, ModelSpec, Problem, get_model, model_names
from .run import RunResult, build_problem, run_model

__all__ = [
    "MODELS", "ModelSpec", "Problem", "get_model", "model_names",
    "simple_shear", "simple_shear_distorted", "solcx",
    "RunResult", "build_problem", "run_model",
]
