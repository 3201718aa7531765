"""KIMA tire-soil model: analytical contact, MF tables, FMU support, co-simulation, gap diagnosis.

>>> from solver import Tire, Soil, steady_state
>>> r = steady_state(Tire.bridgestone_10_00_20(), Soil.upland_sandy_loam(), load=20e3)
>>> 0.0 < r.sinkage < 0.2
True
"""

from ._version import __version__
from .errors import KimaClampedError, KimaError, KimaFileError, KimaModeError, KimaValueError
from .kima import SteadyResult, SweepResult, TireModel, steady_state, sweep
from .model import ModelConfig, Soil, Tire

__all__ = ["__version__", "Tire", "Soil", "ModelConfig", "steady_state", "sweep", "TireModel",
           "SteadyResult", "SweepResult", "KimaError", "KimaValueError", "KimaFileError",
           "KimaModeError", "KimaClampedError"]
