"""The dissertation's tables: one folder, one reader per table, one place that decides the units.

The seed's tables are transcribed in ``solver/data/*.csv`` (:data:`DATA_DIR`) in the seed's own
units, named in the columns (``load_kN``, ``inflation_kPa``, ``rut_depth_mm``).  Every stage
reads them through the functions here, which return SI values (docs/design.md §1, §9):

=============================  ===============================================  =====================
file                           seed                                             reader
=============================  ===============================================  =====================
``mf_coefficients.csv``        Tables 4.4-4.6 (analytical), 5.11, 5.12 (FE)     :func:`mf_fits`
``sinkage_power_laws.csv``     Tables 4.3 (analytical), 5.10 (FE)               :func:`power_laws`
``measured_rolling_tests.csv`` ch. 6.4.2 rolling tests (FE and measured)        :func:`rolling_tests`
=============================  ===============================================  =====================

A non-numeric or missing required cell is a :class:`~solver.errors.KimaFileError` naming the
file, the row and the column.  The Magic Formula of the fits is evaluated by one implementation,
:func:`solver.mf.mf_curve` (eq. 4.23 with the odd bulldozing term of eq. 5.20).

>>> fits = mf_fits()
>>> f = next(r for r in fits if r.source == "analytical_table_4.4" and r.load_N == 20e3)
>>> f.quantity, f.tire, f.inflation_Pa, f.D
('fx', 'rigid', 700000.0, 6.531)
>>> rolling_tests()[0].rut_depth_measured_m
0.0275
"""

import math
from collections import namedtuple
from pathlib import Path

from ._io import DATA_DIR, csv_number, read_commented_csv
from .errors import KimaFileError

__all__ = ["DATA_DIR", "MFFit", "PowerLaw", "RollingTest", "StaticTest", "mf_fits", "power_laws", "rolling_tests", "static_tests",
           "table_path"]

#: One Magic Formula fit of the seed: ``source`` (``analytical_table_4.4`` ...), ``quantity``
#: (``fx`` Fx/Fz against slip, ``fy`` Fy/Fz and ``mz`` Mz/Fz against the slip angle), ``tire``
#: (``rigid``/``deformable``), ``inflation_Pa`` [Pa], ``load_N`` [N], the coefficients
#: ``D, C, B, E, Sh, Sv, A, n`` of eqs. (4.23), (5.20) as the seed gives them (blank: Sh = Sv = A = 0,
#: n = 1; the unit of x is not stated by the seed, docs/mf.md), ``R2`` (nan if not given) and
#: ``inflation_kPa``, ``load_kN`` as written in the file (labels).
MFFit = namedtuple("MFFit", "source quantity tire inflation_Pa load_N D C B E Sh Sv A n R2 "
                            "inflation_kPa load_kN")
#: One power law F_z = a x^n of the seed: ``a``, ``n`` in the seed's units (F [kN], x [mm]),
#: ``a_SI`` [N/m^n] for F [N] and x [m], ``x`` what is measured (``tire_sinkage``,
#: ``soil_sinkage``, ``tire_deflection`` ...), ``source``, ``tire``, ``inflation_Pa`` [Pa], ``R2``.
PowerLaw = namedtuple("PowerLaw", "source tire inflation_Pa x a n a_SI R2")
#: One rolling test of ch. 6.4.2 (SI): ``load_N``, ``inflation_Pa``, the stabilised resisting
#: force magnitudes ``Fx_fe_N``, ``Fx_measured_N`` [N] and average rut depths
#: ``rut_depth_fe_m``, ``rut_depth_measured_m`` [m].
RollingTest = namedtuple("RollingTest", "load_N inflation_Pa Fx_fe_N Fx_measured_N rut_depth_fe_m "
                                        "rut_depth_measured_m")


def table_path(name):
    """Path of the seed table ``name`` (a file name in :data:`DATA_DIR`)."""
    return DATA_DIR / name


def _num(row, key, path, line, default=None):
    return csv_number(row.get(key), f"{path}: data row {line}, column {key!r}", default)


def mf_fits(path=None):
    """The seed's Magic Formula fits (``mf_coefficients.csv``), list of :data:`MFFit`.

    Parameters
    ----------
    path : str or Path, optional
        Another file with the same columns (tests); default the package's table.
    """
    path = Path(path) if path else table_path("mf_coefficients.csv")
    out = []
    for line, row in enumerate(read_commented_csv(path), start=1):
        c = {k: _num(row, k, path, line) for k in ("D", "C", "B", "E")}
        c.update(Sh=_num(row, "Sh", path, line, 0.0), Sv=_num(row, "Sv", path, line, 0.0),
                 A=_num(row, "A", path, line, 0.0), n=_num(row, "n", path, line, 1.0))
        out.append(MFFit(source=row["source"], quantity=row["quantity"], tire=row["tire"],
                         inflation_Pa=_num(row, "inflation_kPa", path, line) * 1e3,
                         load_N=_num(row, "load_kN", path, line) * 1e3, **c,
                         R2=_num(row, "R2", path, line, math.nan),
                         inflation_kPa=row["inflation_kPa"], load_kN=row["load_kN"]))
    return out


def power_laws(path=None):
    """The seed's load-sinkage power laws (``sinkage_power_laws.csv``), list of :data:`PowerLaw`.

    F [kN] = a x[mm]^n, so in SI F [N] = a 1e3^(1 + n) x[m]^n (``a_SI``).
    """
    path = Path(path) if path else table_path("sinkage_power_laws.csv")
    out = []
    for line, row in enumerate(read_commented_csv(path), start=1):
        a, n = _num(row, "a", path, line), _num(row, "n", path, line)
        out.append(PowerLaw(source=row["source"], tire=row["tire"],
                            inflation_Pa=_num(row, "inflation_kPa", path, line) * 1e3, x=row["x"],
                            a=a, n=n, a_SI=a * 1e3 ** (1.0 + n), R2=_num(row, "R2", path, line, math.nan)))
    return out


def rolling_tests(path=None):
    """The seed's rolling tests of ch. 6.4.2 (``measured_rolling_tests.csv``), list of :data:`RollingTest`."""
    path = Path(path) if path else table_path("measured_rolling_tests.csv")
    out = []
    for line, row in enumerate(read_commented_csv(path), start=1):
        v = {k: _num(row, k, path, line) for k in ("load_kN", "inflation_kPa", "Fx_fe_kN", "Fx_measured_kN",
                                                   "rut_depth_fe_mm", "rut_depth_measured_mm")}
        out.append(RollingTest(load_N=v["load_kN"] * 1e3, inflation_Pa=v["inflation_kPa"] * 1e3,
                               Fx_fe_N=v["Fx_fe_kN"] * 1e3, Fx_measured_N=v["Fx_measured_kN"] * 1e3,
                               rut_depth_fe_m=v["rut_depth_fe_mm"] / 1e3,
                               rut_depth_measured_m=v["rut_depth_measured_mm"] / 1e3))
    return out


#: one row of ``measured_static_tests.csv``: ``test`` (``plate_contact_stress`` [Pa] or
#: ``soil_max_plastic_deformation`` [m]), ``load_N`` [N], ``inflation_Pa`` [Pa] and the seed's
#: FE and measured values in SI (``unit`` is the SI unit of ``fe`` and ``measured``).
StaticTest = namedtuple("StaticTest", "test load_N inflation_Pa fe measured unit")

_STATIC_UNITS = {"MPa": (1e6, "Pa"), "mm": (1e-3, "m")}


def static_tests(path=None):
    """The seed's static tests of ch. 6.2.2 and 6.4.1 (``measured_static_tests.csv``), list of :data:`StaticTest`.

    >>> rows = [r for r in static_tests() if r.test == "soil_max_plastic_deformation"]
    >>> len(rows), rows[0].unit, round(rows[0].measured, 4)
    (6, 'm', 0.0168)
    """
    path = Path(path) if path else table_path("measured_static_tests.csv")
    out = []
    for line, row in enumerate(read_commented_csv(path), start=1):
        unit = row.get("unit")
        if unit not in _STATIC_UNITS:
            raise KimaFileError(f"{path}: row {line}: column 'unit' must be one of {sorted(_STATIC_UNITS)}, "
                                f"got {unit!r}")
        f, si = _STATIC_UNITS[unit]
        out.append(StaticTest(test=row["test"], load_N=_num(row, "load_kN", path, line) * 1e3,
                              inflation_Pa=_num(row, "inflation_kPa", path, line) * 1e3,
                              fe=_num(row, "fe", path, line) * f, measured=_num(row, "measured", path, line) * f,
                              unit=si))
    return out

