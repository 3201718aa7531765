"""Run-time side of the KimaTire FMU: from FMU parameters to a stepping object.

What runs inside the FMU (and in any host that wants the FMU's model without
the FMU): :func:`make_runner` turns the FMU parameters into
:class:`solver.kima.TireModel` (modes 0 and 1) or :class:`solver.mf.MFRunner`
(mode 2, the MF table); :func:`default_parameters` gives the FMU's start
values; :func:`resolve_table` finds an MF table and :func:`load_soil_file` reads the
``soil_file`` parameter's soil.  Needs only numpy and numba;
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

__all__ = ["default_parameters", "make_runner", "resolve_table", "resolve_soil_file", "load_soil_file",
           "soil_file_conflicts", "BUNDLE_FILE", "DEFAULT_MF_TABLE", "TIRE_PARAMETERS", "SOIL_PARAMETERS"]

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
               mf_table=DEFAULT_MF_TABLE, cache_dir="", rut_group="", soil_file="")
    return out


def _find(field, name, places):
    """The first existing file ``name`` in ``places`` (absolute paths and ``file:`` URIs as they are).

    >>> _find("f", "file:///no%20such/x.csv", [])
    Traceback (most recent call last):
    ...
    solver.errors.KimaFileError: f: file '/no such/x.csv' not found (searched: /no such/x.csv)
    """
    if name.startswith("file:"):          # file:///p, file:/p, file://localhost/p; %20 etc. decoded
        from urllib.parse import urlparse
        from urllib.request import url2pathname

        name = url2pathname(urlparse(name).path)
    path = Path(name)
    candidates = [path] if path.is_absolute() else [Path(p) / path for p in places]
    for cand in candidates:
        if cand.is_file():
            return cand
    raise KimaFileError(f"{field}: file {name!r} not found (searched: "
                        + ", ".join(str(c) for c in candidates) + ")")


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
    return _find("mf_table", name, ([resources] if resources else []) + [DATA_DIR])


def resolve_soil_file(name, resources=None):
    """Path of the ``soil_file`` parameter's file (docs/fmu.md "Soil from a file").

    Parameters
    ----------
    name : str
        An absolute path or ``file://`` URI (used as it is), or a relative path looked up,
        first hit wins, in the FMU's resources folder, the package's ``data`` folder (the
        shipped soil presets) and the host process's working directory.
    resources : str, optional
        The FMU's resources folder.

    Returns
    -------
    Path

    Raises
    ------
    KimaFileError
        If no such file exists (the message names ``soil_file`` and every place searched).

    >>> resolve_soil_file("soil_upland_sandy_loam_identified.toml").name
    'soil_upland_sandy_loam_identified.toml'
    """
    return _find("soil_file", str(name).strip(),
                 ([resources] if resources else []) + [DATA_DIR, Path.cwd()])


def load_soil_file(name, resources=None):
    """The :class:`~solver.model.Soil` of the ``soil_file`` parameter, as the file gives it.

    The file is a ``[soil]`` property file as :meth:`Soil.to_toml` (and ``kima fe calibrate``)
    writes it; :meth:`Soil.from_toml` reads it (every field given, or ``base`` plus changes).

    Raises
    ------
    KimaFileError
        Missing file, unreadable TOML, a missing/unknown key or an impossible value; the message
        starts with ``soil_file:``, names the file and the offending field.
    """
    from ..model import Soil

    path = resolve_soil_file(name, resources)
    try:
        return Soil.from_toml(path)
    except KimaValueError as exc:          # an impossible value: name the file and the field
        raise KimaFileError(f"soil_file: {path}: field {exc}") from exc
    except (KimaFileError, OSError, UnicodeDecodeError) as exc:
        raise KimaFileError(f"soil_file: {exc}" if str(path) in str(exc)
                            else f"soil_file: {path}: {exc}") from exc


def soil_file_conflicts(params):
    """Soil parameters of ``params`` that differ from their start values (sorted list of names).

    With ``soil_file`` set they would be silently overridden by the file: :func:`make_runner`
    refuses them.  A host that writes every parameter's start value back is no conflict.

    >>> soil_file_conflicts({"kc": 1.0, "n": default_parameters()["n"], "r": 9.0})
    ['kc']
    """
    start = default_parameters()
    out = []
    for k in SOIL_PARAMETERS:
        if k in params:
            v, s0 = float(params[k]), start[k]
            if not abs(v - s0) <= 1e-12 * max(abs(s0), 1e-300):
                out.append(k)
    return out


def make_runner(params, resources=None):
    """Build the stepping object for a set of FMU parameters.

    Parameters
    ----------
    params : dict
        FMU parameter name -> value (``mode``, ``soil_damping``, ``exact_braking``,
        ``soil_file`` (non-empty: the soil of that file, :func:`load_soil_file`, in place of
        :data:`SOIL_PARAMETERS`, which must then keep their start values),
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
        ``mf_table`` or ``soil_file`` not found or malformed.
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
    soil_file = str(params.get("soil_file", "") or "").strip()
    if soil_file:                 # the file's soil replaces the individual soil parameters
        conflicts = soil_file_conflicts(params)
        if conflicts:
            raise KimaValueError("soil_file", f"{soil_file!r} gives the whole soil, but the soil "
                                 f"parameter(s) {', '.join(conflicts)} were also set (different from "
                                 "their start values): leave them at their start values, or clear soil_file")
        soil = load_soil_file(soil_file, resources)
    else:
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
