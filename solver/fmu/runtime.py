"""Run-time side of the KimaTire FMU: from FMU parameters to a stepping object.

What runs inside the FMU (and in any host that wants the FMU's model without
the FMU): :func:`make_runner` turns the FMU parameters into
:class:`solver.kima.TireModel` (modes 0 and 1) or :class:`solver.mf.MFRunner`
(mode 2, the MF table); :func:`default_parameters` gives the FMU's start
values; :func:`resolve_table` finds an MF table.  Needs only numpy and numba;
the building side is :mod:`solver.fmu.build`.  The variable table of the FMU
is :func:`solver.contract.fmu_variables`.

>>> sorted(default_parameters())[:4]
['Dt', 'Kt', 'Kx', 'Ky']
>>> default_parameters()["mode"]
1
"""

from pathlib import Path

from .._io import DATA_DIR
from ..contract import SOIL_PARAMETERS, TIRE_PARAMETERS, Mode
from ..errors import KimaFileError, KimaValueError

__all__ = ["default_parameters", "make_runner", "resolve_table", "BUNDLE_FILE", "DEFAULT_MF_TABLE",
           "TIRE_PARAMETERS", "SOIL_PARAMETERS"]

#: Name of the build manifest written into the FMU's resources.
BUNDLE_FILE = "kimatire_bundle.json"
#: Default MF table (file name in the package's data folder).
DEFAULT_MF_TABLE = "mf_default.csv"

_MODE_NAMES = {int(m): m.label for m in (Mode.RIGID, Mode.DEFORMABLE, Mode.MF)}


def default_parameters():
    """Default FMU parameter values (SI): seed Table 4.1 tire, Table 4.2 soil, deformable mode.

    Returns
    -------
    dict
        Parameter name -> value; the FMU's start values.
    """
    from ..model import Soil, Tire

    tire = Tire.bridgestone_10_00_20()
    soil = Soil.upland_sandy_loam()
    out = {name: float(getattr(tire, name)) for name in TIRE_PARAMETERS}
    out.update({name: float(getattr(soil, name)) for name in SOIL_PARAMETERS})
    out.update(mode=1, soil_damping=True, exact_braking=False, seed_spin_moment=False,
               tire_pressure_law=False, relaxation_length=0.0, relaxation_length_lateral=0.0,
               mf_table=DEFAULT_MF_TABLE, cache_dir="", rut_group="")
    return out



def resolve_table(name, resources=None):
    """Path of the MF table ``name`` (absolute path, FMU resources or package data).

    Parameters
    ----------
    name : str
        ``mf_table`` parameter: an absolute path, a ``file://`` URI, or a file
        name looked up in the FMU resources folder and then in the package's
        ``data`` folder.  Empty means :data:`DEFAULT_MF_TABLE`.
    resources : str, optional
        The FMU's resources folder.

    Returns
    -------
    Path

    Raises
    ------
    KimaFileError
        If no such file exists (the message names ``mf_table`` and the places searched).
    """
    name = (name or DEFAULT_MF_TABLE).strip()
    if name.startswith("file://"):
        name = name[len("file://"):]
    path = Path(name)
    if path.is_absolute():
        candidates = [path]
    else:
        candidates = ([Path(resources) / path] if resources else []) + [DATA_DIR / path]
    for cand in candidates:
        if cand.is_file():
            return cand
    raise KimaFileError(f"mf_table: file {name!r} not found (searched: "
                        + ", ".join(str(c) for c in candidates) + ")")


def make_runner(params, resources=None):
    """Build the stepping object for a set of FMU parameters.

    Parameters
    ----------
    params : dict
        FMU parameter name -> value (``mode``, ``soil_damping``, ``exact_braking``,
        ``seed_spin_moment``, ``tire_pressure_law`` (``Kt``, ``Dt`` given at 700 kPa are
        scaled by :meth:`~solver.model.Tire.at_pressure`), ``mf_table``, the optional ``relaxation_length`` and
        ``relaxation_length_lateral`` [m] of the transient slip (absent: the
        :class:`~solver.model.ModelConfig` defaults),
        :data:`TIRE_PARAMETERS`, :data:`SOIL_PARAMETERS`), SI units.
    resources : str, optional
        The FMU's resources folder (for ``mf_table`` look-up).

    Returns
    -------
    TireModel or solver.mf.MFRunner

    Raises
    ------
    KimaValueError
        An impossible parameter (the field is the FMU parameter name).
    KimaFileError
        ``mf_table`` not found or malformed.
    KimaModeError
        Mode 2 requested but :mod:`solver.mf` is not available (raised by the runner).
    """
    from ..kima import TireModel
    from ..model import ModelConfig, Soil, Tire

    mode = params.get("mode", 1)
    if isinstance(mode, bool) or int(mode) != mode or int(mode) not in _MODE_NAMES:
        raise KimaValueError("mode", f"must be 0 (rigid), 1 (deformable) or 2 (MF table), got {mode!r}")
    mode = int(mode)
    base = Tire.bridgestone_10_00_20()
    tire = base.replace(name="fmu", **{k: params.get(k, getattr(base, k)) for k in TIRE_PARAMETERS})
    if params.get("tire_pressure_law", False):  # Kt, Dt given at 700 kPa; the preset's pressure law
        tire = tire.replace(inflation_pressure=700e3).at_pressure(tire.inflation_pressure)
    sbase = Soil.upland_sandy_loam()
    soil = sbase.replace(name="fmu", **{k: params.get(k, getattr(sbase, k)) for k in SOIL_PARAMETERS})
    cdef = ModelConfig()
    config = ModelConfig(mode="rigid" if mode == 0 else "deformable",
                         soil_damping=bool(params.get("soil_damping", True)),
                         braking="exact" if params.get("exact_braking", False) else "seed",
                         spin_moment="seed" if params.get("seed_spin_moment", False) else "axle",
                         relaxation_length=params.get("relaxation_length", cdef.relaxation_length),
                         relaxation_length_lateral=params.get("relaxation_length_lateral",
                                                              cdef.relaxation_length_lateral))
    table = params.get("mf_table", DEFAULT_MF_TABLE) or DEFAULT_MF_TABLE
    if mode == Mode.MF:
        from ..mf.runner import MFRunner

        return MFRunner(tire, soil, config, resolve_table(table, resources), tire.inflation_pressure)
    if table != DEFAULT_MF_TABLE:  # an explicitly chosen table must exist even if unused
        resolve_table(table, resources)
    return TireModel(tire, soil, config)
