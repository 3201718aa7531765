"""Co-simulation: fmpy masters over tire FMU instances, rigs, the excavator, scenarios.

See ``docs/cosim.md``.  ``kima run scenarios/NAME.toml --out DIR`` and
``kima demo`` are in :mod:`solver.cosim.cli`.
"""

from .backends import DirectTire, FMUTire, LinearTire, LinearTireParams, fmu_parameters, open_fmu
from .master import MasterConfig, Mechanics, Result, run, step_size_study
from .mechanics import DropDriveTest, Excavator, ExcavatorParams, SingleWheelTester, SweepRig

__all__ = ["MasterConfig", "Mechanics", "Result", "run", "step_size_study", "FMUTire", "DirectTire",
           "LinearTire", "LinearTireParams", "fmu_parameters", "open_fmu", "SingleWheelTester",
           "DropDriveTest", "SweepRig", "Excavator", "ExcavatorParams"]
