"""Former home of the FMU glue, kept so that existing imports keep working.

The code lives in :mod:`solver.fmu.build` (building the FMUs) and
:mod:`solver.fmu.runtime` (what runs inside the FMU); the MF dynamic runner is
:class:`solver.mf.runner.MFRunner`.  New code imports those modules.  This
module is build-time only (it is not bundled into the FMU).
"""

from .contract import SOIL_PARAMETERS, TIRE_PARAMETERS
from .fmu.build import (UNITS, _fmu_bundle_hash, build, build_body, build_floor, bundle_hash,  # noqa: F401
                        ensure_fmu, pythonfmu_builder)
from .fmu.runtime import BUNDLE_FILE, DEFAULT_MF_TABLE, default_parameters, make_runner, resolve_table
from .mf.runner import MFRunner

__all__ = ["build", "build_floor", "build_body", "ensure_fmu", "bundle_hash", "default_parameters",
           "make_runner", "resolve_table", "MFRunner", "BUNDLE_FILE", "DEFAULT_MF_TABLE",
           "TIRE_PARAMETERS", "SOIL_PARAMETERS", "UNITS", "pythonfmu_builder"]
