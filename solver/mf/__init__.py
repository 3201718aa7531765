"""Magic Formula lookup-table mode (seed eqs. 4.23, 5.20; docs/design.md §7; docs/mf.md).

>>> from solver.mf import load_table, evaluate, MFContact
>>> table = load_table(DEFAULT_TABLE)              # doctest: +SKIP
>>> r = evaluate(table, load=30e3, slip=0.2, slip_angle=0.0, inflation=700e3)  # doctest: +SKIP
"""

from .._io import DATA_DIR
from .evaluate import FLAG_CLAMPED, FLAG_NO_CONTACT, MFContact, MFResult, evaluate
from .runner import MFRunner
from .fitting import MFFit, PowerLawFit, WeightFit, fit_mf, fit_power_law, fit_weighting, mf_curve
from .table import COLUMNS, MFTable, load_table, write_table

#: the default table the FMU ships (``python -m solver.mf.make_default``)
DEFAULT_TABLE = DATA_DIR / "mf_default.csv"

__all__ = ["load_table", "write_table", "evaluate", "MFContact", "MFRunner", "MFTable", "MFResult",
           "FLAG_CLAMPED", "FLAG_NO_CONTACT", "COLUMNS", "DEFAULT_TABLE",
           "fit_mf", "fit_power_law", "fit_weighting", "mf_curve", "MFFit", "PowerLawFit", "WeightFit"]
