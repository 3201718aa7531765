"""The analytical KIMA tire-soil model (seed ch. 4.1, docs/model.md)."""

from .api import SteadyResult, SweepResult, TireModel, contact_at, pack_params, steady_state, sweep
from .kernels import OUTPUT_NAMES

__all__ = ["steady_state", "sweep", "contact_at", "TireModel", "SteadyResult", "SweepResult", "pack_params",
           "OUTPUT_NAMES"]
