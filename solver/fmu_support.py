"""Glue between the KimaTire FMU and the package: building, parameters, runners.

Two jobs, no physics:

* **Build** ``KimaTire.fmu`` (FMI 2.0 co-simulation, pythonfmu) from
  ``fmu_src/KimaTire.py`` with this package and its data as resources
  (:func:`build`, :func:`ensure_fmu`), and the trivial FMU that measures the
  importer's per-step floor (:func:`build_floor`).
* **Run** inside the FMU: turn the FMU parameters into a stepping object
  (:func:`make_runner`), either :class:`solver.kima.TireModel` (modes 0 and 1)
  or :class:`MFRunner` (mode 2, MF table through :mod:`solver.mf`).

Building needs a source checkout (``fmu_src/`` next to the package) and
pythonfmu; running needs only numpy and numba.

>>> sorted(default_parameters())[:4]
['Dt', 'Kt', 'Kx', 'Ky']
>>> default_parameters()["mode"]
1
"""

import hashlib
import json
import os
import shutil
import sys
import tempfile
import zipfile
from pathlib import Path

import numpy as np

from ._version import __version__
from .errors import KimaFileError, KimaModeError, KimaValueError

__all__ = ["build", "build_floor", "ensure_fmu", "bundle_hash", "default_parameters",
           "make_runner", "resolve_table", "MFRunner", "BUNDLE_FILE", "DEFAULT_MF_TABLE",
           "TIRE_PARAMETERS", "SOIL_PARAMETERS", "UNITS"]

#: Name of the build manifest written into the FMU's resources.
BUNDLE_FILE = "kimatire_bundle.json"
#: Default MF table (file name in the package's data folder).
DEFAULT_MF_TABLE = "mf_default.csv"
#: FMU parameters passed to :class:`solver.Tire` (same names).
TIRE_PARAMETERS = ("r", "b", "Kt", "Dt", "rim_radius", "inflation_pressure")
#: FMU parameters passed to :class:`solver.Soil` (same names).
SOIL_PARAMETERS = ("kc", "kphi", "n", "c", "phi", "Kx", "Ky", "cs", "kr", "c1", "c2", "ku")

_PKG_DIR = Path(__file__).resolve().parent
_NOT_BUNDLED = ("tests", "cosim", "gap")
_REPO_DIR = _PKG_DIR.parent
_MODE_NAMES = {0: "rigid", 1: "deformable", 2: "mf"}
# modification time given to every bundled file (reproducible zips, stable numba stamps)
_FIXED_MTIME = 1700000000


def default_parameters():
    """Default FMU parameter values (SI): seed Table 4.1 tire, Table 4.2 soil, deformable mode.

    Returns
    -------
    dict
        Parameter name -> value; the FMU's start values.
    """
    from .model import Soil, Tire

    tire = Tire.bridgestone_10_00_20()
    soil = Soil.upland_sandy_loam()
    out = {name: float(getattr(tire, name)) for name in TIRE_PARAMETERS}
    out.update({name: float(getattr(soil, name)) for name in SOIL_PARAMETERS})
    out.update(mode=1, soil_damping=True, exact_braking=False, seed_spin_moment=False,
               relaxation_length=0.0, relaxation_length_lateral=0.0,
               mf_table=DEFAULT_MF_TABLE, cache_dir="", rut_group="")
    return out


# --------------------------------------------------------------------------- runtime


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
        candidates = ([Path(resources) / path] if resources else []) + [_PKG_DIR / "data" / path]
    for cand in candidates:
        if cand.is_file():
            return cand
    raise KimaFileError(f"mf_table: file {name!r} not found (searched: "
                        + ", ".join(str(c) for c in candidates) + ")")


class MFRunner:
    """Mode 2 of the FMU: the MF-table contact with the KIMA kinematics.

    Same stepping interface as :class:`solver.kima.TireModel` (``step_raw``,
    ``outputs``, ``get_state``, ``set_state``, ``reset``).  The slip and slip
    angle come from :meth:`TireModel.kinematics` (eqs. 4.22, 4.25), the total
    penetration is d = r - z at the end of the step, and the forces from
    ``solver.mf.MFContact.contact(d, slip, slip_angle)``.  The table has no
    spin moment: My = -(z + sinkage) Fx (the traction acting at the lowest
    point of the wheel, z + sinkage below the centre).  Rc, deflection,
    contact angles and rut depth are not part of the table and are 0;
    the substitute radius output is r.

    Two additions make the table usable in a dynamic host, as in the KIMA
    modes: (1) the vertical law is elastic, so the carcass damping D_t of the
    tire (seed Table 4.1, eq. 4.17) acts on the penetration rate,
    Fz = max(0, F(d) + D_t d'), and Fx, Fy, Mz scale with that Fz; (2) below
    ``v_eps`` the tangential forces blend to zero with the KIMA rolling factor
    (a standing wheel has no slip, so the table's rolling resistance S_v must
    not push it).

    Parameters
    ----------
    tire, soil : Tire, Soil
        Parameters (SI); the soil only sets the kinematics' small-speed blend.
    config : ModelConfig
        Options (``v_eps``).
    table : str or Path
        MF table file (:func:`solver.mf.load_table`).
    inflation_pressure : float
        Inflation pressure [Pa] to look up in the table.
    """

    def __init__(self, tire, soil, config, table, inflation_pressure):
        try:
            from .mf import MFContact, load_table
        except ImportError as exc:
            raise KimaModeError(f"mode: 2 (MF table) is not available in this build ({exc})") from None
        from .kima import TireModel
        from .kima.kernels import NO

        self._kin = TireModel(tire, soil, config.replace(mode="rigid"))
        self._mf = MFContact(load_table(table), inflation_pressure)
        self._r = tire.r
        self._dt = tire.Dt
        self.outputs = np.zeros(NO)
        self.reset()

    def step_raw(self, x, z, vx, vy, vz, omega, h):
        """Outputs at the end of a step of ``h`` [s] (inputs as :meth:`TireModel.step`)."""
        ze = z + vz * h
        d = self._r - ze
        slip, alpha, sv = self._kin.kinematics(vx, vy, omega)
        out = self.outputs
        fx, fy, fz, mz, sink, flags = self._mf.contact(d, slip, alpha) if d > 0.0 else (0.0,) * 6
        fzd = fz - self._dt * vz  # eq. (4.17): carcass damping on the penetration rate -vz
        if d <= 0.0 or fzd <= 0.0:  # lifted wheel, or leaving the soil faster than it springs back
            out[:] = 0.0
            out[13] = self._r
            out[15] = 4.0
        else:
            scale = sv * fzd / fz if fz > 0.0 else 0.0
            fx, fy, mz, fz = fx * scale, fy * scale, mz * scale, fzd
            out[:] = 0.0
            out[0], out[1], out[2], out[4] = fx, fy, fz, mz
            out[3] = -(ze + sink) * fx
            out[6] = sink
            out[13] = self._r
            out[15] = float(flags)
        out[8], out[9] = slip, alpha
        return out

    def get_state(self):
        """Copy of the state (the MF contact has none but its last outputs)."""
        return self.outputs.copy()

    def set_state(self, s):
        """Restore :meth:`get_state`."""
        s = np.asarray(s, dtype=np.float64)
        if s.shape != self.outputs.shape:
            raise KimaValueError("state", f"size {s.size} does not match the MF runner ({self.outputs.size})")
        self.outputs[:] = s

    def reset(self):
        """Zero outputs."""
        self.outputs[:] = 0.0
        self.outputs[13] = self._r


def make_runner(params, resources=None):
    """Build the stepping object for a set of FMU parameters.

    Parameters
    ----------
    params : dict
        FMU parameter name -> value (``mode``, ``soil_damping``, ``exact_braking``,
        ``seed_spin_moment``, ``mf_table``, the optional ``relaxation_length`` and
        ``relaxation_length_lateral`` [m] of the transient slip (absent: the
        :class:`~solver.model.ModelConfig` defaults),
        :data:`TIRE_PARAMETERS`, :data:`SOIL_PARAMETERS`), SI units.
    resources : str, optional
        The FMU's resources folder (for ``mf_table`` look-up).

    Returns
    -------
    TireModel or MFRunner

    Raises
    ------
    KimaValueError
        An impossible parameter (the field is the FMU parameter name).
    KimaFileError
        ``mf_table`` not found or malformed.
    KimaModeError
        Mode 2 requested but :mod:`solver.mf` is not available.
    """
    from .kima import TireModel
    from .model import ModelConfig, Soil, Tire

    mode = params.get("mode", 1)
    if isinstance(mode, bool) or int(mode) != mode or int(mode) not in _MODE_NAMES:
        raise KimaValueError("mode", f"must be 0 (rigid), 1 (deformable) or 2 (MF table), got {mode!r}")
    mode = int(mode)
    base = Tire.bridgestone_10_00_20()
    tire = base.replace(name="fmu", **{k: params.get(k, getattr(base, k)) for k in TIRE_PARAMETERS})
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
    if mode == 2:
        return MFRunner(tire, soil, config, resolve_table(table, resources), tire.inflation_pressure)
    if table != DEFAULT_MF_TABLE:  # an explicitly chosen table must exist even if unused
        resolve_table(table, resources)
    return TireModel(tire, soil, config)


# --------------------------------------------------------------------------- building


def _slave_source():
    src = _REPO_DIR / "fmu_src" / "KimaTire.py"
    if not src.is_file():
        raise KimaFileError(f"{src}: not found; building the FMU needs a source checkout "
                            "(fmu_src/ next to the solver package)")
    return src


def _package_files():
    """(relative path, absolute path) of every file of the package that goes into the FMU."""
    files = []
    for path in sorted(_PKG_DIR.rglob("*")):
        rel = path.relative_to(_PKG_DIR)
        if not path.is_file() or "__pycache__" in rel.parts or path.suffix in (".pyc", ".pyo"):
            continue
        # the FMU runs the model stages only: co-simulation and gap diagnosis stay out
        # of the bundle (and of its hash, so editing them does not force a rebuild)
        if rel.parts[0] in _NOT_BUNDLED or rel.parts[:2] == ("data", "gap") or path.name.startswith("."):
            continue
        files.append((rel.as_posix(), path))
    return files


def bundle_hash():
    """Content hash (sha256, hex) of the slave script and the package files bundled in the FMU."""
    h = hashlib.sha256()
    native = _REPO_DIR / "fmu_src" / "native" / "kimafmi.c"  # the native binary's source
    extra = [("fmu_src/native/kimafmi.c", native)] if native.is_file() else []
    for rel, path in [("fmu_src/KimaTire.py", _slave_source())] + extra + _package_files():
        h.update(rel.encode() + b"\0")
        h.update(path.read_bytes() + b"\0")
    return h.hexdigest()


def _fmu_bundle_hash(fmu):
    try:
        with zipfile.ZipFile(fmu) as zf:
            return json.loads(zf.read(f"resources/{BUNDLE_FILE}"))["hash"]
    except (OSError, KeyError, ValueError, zipfile.BadZipFile):
        return None


def build(out_dir="dist", precompile=True, native=True):
    """Write ``out_dir/KimaTire.fmu``: the FMU with this package and its data as resources.

    Parameters
    ----------
    out_dir : str or Path
        Output folder (created).
    precompile : bool
        Compile the numba kernels of the bundled copy in a subprocess and ship
        the cache files (``__pycache__/*.nbi, *.nbc``) in the FMU, so that the
        first start on a machine with the same CPU and numba needs no compile.
        Elsewhere numba compiles once and caches (see docs/fmu.md).
    native : bool
        Replace pythonfmu's Linux binary by the project's own (:mod:`solver.fmu_native`;
        pythonfmu's is kept, with a warning, where it cannot be compiled).

    Returns
    -------
    Path
        The FMU file.
    """
    from pythonfmu import __version__ as pythonfmu_version

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    src = _slave_source()
    digest = bundle_hash()
    with tempfile.TemporaryDirectory(prefix="kimatire_build_") as tmp:
        stage = Path(tmp)
        pkg = stage / "solver"
        for rel, path in _package_files():
            dest = pkg / rel
            dest.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(path, dest)
            os.utime(dest, (_FIXED_MTIME, _FIXED_MTIME))
        manifest = {"hash": digest, "version": __version__, "package": "solver",
                    "mtime": _FIXED_MTIME, "defaults": default_parameters(),
                    "pythonfmu": pythonfmu_version}
        cache_files = _precompile(stage) if precompile else []
        manifest["precompiled"] = [rel for rel, _ in cache_files]
        (stage / BUNDLE_FILE).write_text(json.dumps(manifest, indent=1, sort_keys=True))
        fmu = _build_with_pythonfmu(src, out_dir / "KimaTire.fmu", [pkg, stage / BUNDLE_FILE],
                                    extra=cache_files, units=UNITS, native=native)
    return fmu


#: SI unit of each Real variable of KimaTire.fmu (written into modelDescription.xml)
UNITS = {
    "x": "m", "z": "m", "vx": "m/s", "vy": "m/s", "vz": "m/s", "omega": "rad/s",
    "Fx": "N", "Fy": "N", "Fz": "N", "Rc": "N", "My": "N.m", "Mz": "N.m",
    "sinkage": "m", "deflection": "m", "contact_length": "m", "substitute_radius": "m",
    "rut_depth": "m", "slip_angle": "rad", "theta1": "rad", "theta2": "rad",
    "r": "m", "b": "m", "rim_radius": "m", "Kx": "m", "Ky": "m", "Kt": "N/m", "Dt": "N.s/m",
    "cs": "N.s/m", "c": "Pa", "phi": "rad", "ku": "Pa/m", "inflation_pressure": "Pa",
    "relaxation_length": "m", "relaxation_length_lateral": "m",
}
# SI base-unit exponents of the units above
_BASE_UNITS = {
    "m": {"m": 1}, "m/s": {"m": 1, "s": -1}, "rad/s": {"rad": 1, "s": -1}, "rad": {"rad": 1},
    "N": {"kg": 1, "m": 1, "s": -2}, "N.m": {"kg": 1, "m": 2, "s": -2}, "N/m": {"kg": 1, "s": -2},
    "N.s/m": {"kg": 1, "s": -1}, "Pa": {"kg": 1, "m": -1, "s": -2},
    "Pa/m": {"kg": 1, "m": -2, "s": -2},
}


def _add_units(fmu, units):
    """Rewrite ``fmu``'s modelDescription.xml with ``unit`` attributes and UnitDefinitions."""
    import xml.etree.ElementTree as ET

    with zipfile.ZipFile(fmu) as zf:
        entries = [(info, zf.read(info.filename)) for info in zf.infolist()]
    root = ET.fromstring(dict((i.filename, d) for i, d in entries)["modelDescription.xml"])
    used = set()
    for sv in root.iter("ScalarVariable"):
        real = sv.find("Real")
        unit = units.get(sv.get("name"))
        if real is not None and unit:
            real.set("unit", unit)
            used.add(unit)
    defs = ET.Element("UnitDefinitions")
    for unit in sorted(used):
        ET.SubElement(ET.SubElement(defs, "Unit", name=unit), "BaseUnit",
                      {k: str(v) for k, v in _BASE_UNITS[unit].items()})
    children = list(root)
    pos = next(i for i, c in enumerate(children) if c.tag == "CoSimulation") + 1
    root.insert(pos, defs)  # FMI 2.0 order: CoSimulation, UnitDefinitions, ..., ModelVariables
    ET.indent(root)
    xml = ET.tostring(root, encoding="UTF-8", xml_declaration=True)
    tmp = Path(fmu).with_suffix(".units.tmp")
    with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for info, data in entries:
            zf.writestr(info, xml if info.filename == "modelDescription.xml" else data)
    os.replace(tmp, fmu)


def _precompile(stage):
    """Import the staged package in a clean subprocess so numba writes its in-tree cache there."""
    import subprocess

    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "PYTHONPATH")}
    code = ("import sys; sys.path.insert(0, sys.argv[1]); import solver, solver.kima, "
            "solver.fmu_support\ntry:\n import solver.mf\nexcept ImportError:\n pass")
    res = subprocess.run([sys.executable, "-c", code, str(stage)], cwd=stage, env=env,
                         capture_output=True, text=True, timeout=1800)
    if res.returncode != 0:
        raise KimaFileError(f"precompiling the bundled package failed:\n{res.stderr[-2000:]}")
    files = []
    for path in sorted((stage / "solver").rglob("__pycache__/*")):
        if path.suffix in (".nbi", ".nbc"):
            files.append((f"resources/{path.relative_to(stage).as_posix()}", path))
    return files


def pythonfmu_builder():
    """pythonfmu's ``FmuBuilder``, checked to come from an installation with its binaries.

    A pythonfmu FMU carries a copy of pythonfmu's Python files without the binaries; if a
    host imported that copy (by instantiating such an FMU before importing pythonfmu), every
    FMU it built would lack binaries.  Our FMU scripts import the host's pythonfmu first.

    Raises
    ------
    KimaFileError
        The imported pythonfmu has no binaries.
    """
    import pythonfmu
    from pythonfmu import FmuBuilder

    where = Path(pythonfmu.__file__).parent
    if not any((where / "resources" / "binaries").rglob("*.so")) and \
            not any((where / "resources" / "binaries").rglob("*.dll")):
        raise KimaFileError(f"pythonfmu imported from {where} has no binaries (an FMU's bundled copy?); "
                            "import pythonfmu before instantiating an FMU, or build in a fresh process")
    return FmuBuilder


def _build_with_pythonfmu(script, dest, project_files, extra=(), units=None, native=True):
    """pythonfmu build to a partial file, ``extra`` (arcname, path) added, then moved to ``dest``."""
    FmuBuilder = pythonfmu_builder()

    script, dest = Path(script), Path(dest)
    partial = dest.with_name(f"{dest.stem}.{os.getpid()}.partial.fmu")
    had = str(script.parent) in sys.path
    try:
        FmuBuilder.build_FMU(script, dest=partial, project_files=project_files,
                             canGetAndSetFMUstate=True, canSerializeFMUstate=True)
    finally:
        if not had:  # the builder puts the script's folder on sys.path; take it off again
            while str(script.parent) in sys.path:
                sys.path.remove(str(script.parent))
    if extra:  # pythonfmu leaves out __pycache__ folders; the numba cache goes in here
        with zipfile.ZipFile(partial, "a", compression=zipfile.ZIP_DEFLATED) as zf:
            for arcname, path in extra:
                zf.write(path, arcname)
    if units:
        _add_units(partial, units)
    if native:  # the project's own FMI binary instead of pythonfmu's (docs/fmu.md)
        from . import fmu_native
        fmu_native.install(partial)
    os.replace(partial, dest)  # atomic: a reader never sees a half-written FMU
    return dest


def build_floor(out_dir="dist", native=True):
    """Write ``out_dir/KimaFloor.fmu``: a do-nothing pythonfmu FMU with KimaTire's inputs/outputs.

    It measures the importer's per-step floor (pythonfmu + host) for :mod:`bench.bench_fmu`.

    Returns
    -------
    Path
    """
    src = _REPO_DIR / "fmu_src" / "KimaFloor.py"
    if not src.is_file():
        raise KimaFileError(f"{src}: not found (needs a source checkout)")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    return _build_with_pythonfmu(src, out_dir / "KimaFloor.fmu", [], native=native)


def ensure_fmu(path=None, precompile=True):
    """Path of an up-to-date ``KimaTire.fmu``, building it if missing or stale.

    Parameters
    ----------
    path : str or Path, optional
        The FMU file; default ``dist/KimaTire.fmu`` in the source checkout.
        An existing FMU is rebuilt when its bundled code differs from the
        package's (content hash), if the source checkout is available.
    precompile : bool
        Passed to :func:`build` when a build is needed.

    Returns
    -------
    Path
    """
    path = Path(path) if path is not None else _REPO_DIR / "dist" / "KimaTire.fmu"
    try:
        current = bundle_hash()
    except KimaFileError:
        if path.is_file():  # installed package without sources: use what is there
            return path
        raise
    if path.is_file() and _fmu_bundle_hash(path) == current:
        return path
    built = build(path.parent, precompile=precompile)
    if built.name != path.name:
        os.replace(built, path)
    return path

