"""The KimaTire FMU: run-time side (:mod:`solver.fmu.runtime`) and build-time side (:mod:`solver.fmu.build`).

Importing this package loads the run-time side only (what the FMU runs, numpy
and numba); the builder needs pythonfmu and a source checkout and is imported
explicitly (``from solver.fmu.build import build``).
"""

from .runtime import BUNDLE_FILE, DEFAULT_MF_TABLE, default_parameters, make_runner, resolve_table

__all__ = ["make_runner", "default_parameters", "resolve_table", "BUNDLE_FILE", "DEFAULT_MF_TABLE"]
