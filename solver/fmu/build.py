"""Build-time side of the FMUs: ``KimaTire.fmu``, the floor FMU and the excavator body FMU.

All three are pythonfmu FMI 2.0 co-simulation FMUs built from the scripts in
``fmu_src/`` by one builder, :func:`build_fmu_from_script` (pythonfmu build to a
partial file, extra files and units added, moved into place):

* :func:`build`: ``KimaTire.fmu`` with this package and its data as resources
  and the numba cache precompiled (:func:`ensure_fmu` rebuilds a stale one);
* :func:`build_floor`: ``KimaFloor.fmu``, the do-nothing FMU that measures the
  importer's per-step floor (``bench/bench_fmu.py``);
* :func:`build_body`: ``ExcavatorBody.fmu``, the excavator's rigid body for the
  SSP run (:mod:`solver.cosim.ssp`).

Building needs a source checkout (``fmu_src/`` next to the package) and
pythonfmu.  What runs inside the FMU is :mod:`solver.fmu.runtime`; this module
is not bundled into the FMU.
"""

import hashlib
import json
import os
import shutil
import sys
import tempfile
import zipfile
from pathlib import Path

from .._version import __version__
from ..contract import fmu_units, fmu_variables
from ..errors import KimaFileError
from .runtime import BUNDLE_FILE, default_parameters

__all__ = ["build", "build_floor", "build_body", "ensure_fmu", "bundle_hash", "pythonfmu_builder",
           "build_fmu_from_script", "UNITS", "VARIABLES_FILE"]

_PKG_DIR = Path(__file__).resolve().parents[1]
_REPO_DIR = _PKG_DIR.parent
_SCRIPTS = _REPO_DIR / "fmu_src"
#: stages of the package the FMU does not run: left out of the bundle and of its hash
_NOT_BUNDLED = ("tests", "cosim", "gap")
#: build-time modules: left out of the bundle, kept in its hash (they decide what is built)
_BUILD_ONLY = ("fmu/build.py", "fmu/native.py", "fmu_support.py")
#: the variable table the floor FMU reads from its resources (solver.contract.fmu_variables)
VARIABLES_FILE = "kima_variables.json"
# modification time given to every bundled file (reproducible zips, stable numba stamps)
_FIXED_MTIME = 1700000000


def _script(name):
    src = _SCRIPTS / name
    if not src.is_file():
        raise KimaFileError(f"{src}: not found; building the FMUs needs a source checkout "
                            "(fmu_src/ next to the solver package)")
    return src


def _package_files(bundled=True):
    """(relative path, absolute path) of the package files in the FMU (``bundled``) or in its hash."""
    files = []
    for path in sorted(_PKG_DIR.rglob("*")):
        rel = path.relative_to(_PKG_DIR)
        if not path.is_file() or "__pycache__" in rel.parts or path.suffix in (".pyc", ".pyo"):
            continue
        # the FMU runs the model stages only: co-simulation and gap diagnosis stay out
        # of the bundle (and of its hash, so editing them does not force a rebuild)
        if rel.parts[0] in _NOT_BUNDLED or rel.parts[:2] == ("data", "gap") or path.name.startswith("."):
            continue
        if bundled and rel.as_posix() in _BUILD_ONLY:
            continue
        files.append((rel.as_posix(), path))
    return files


def bundle_hash():
    """Content hash (sha256, hex) of the slave script, the package files bundled in the FMU and the builder."""
    h = hashlib.sha256()
    native = _SCRIPTS / "native" / "kimafmi.c"  # the native binary's source decides the build too
    extra = [("fmu_src/native/kimafmi.c", native)] if native.is_file() else []
    for rel, path in [("fmu_src/KimaTire.py", _script("KimaTire.py"))] + extra + _package_files(bundled=False):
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
        Replace pythonfmu's Linux binary by the project's own (:mod:`solver.fmu.native`;
        pythonfmu's is kept, with a warning, where it cannot be compiled).

    Returns
    -------
    Path
        The FMU file.
    """
    from pythonfmu import __version__ as pythonfmu_version

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    src = _script("KimaTire.py")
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
                    "variables": fmu_variables(), "pythonfmu": pythonfmu_version}
        cache_files = _precompile(stage) if precompile else []
        manifest["precompiled"] = [rel for rel, _ in cache_files]
        (stage / BUNDLE_FILE).write_text(json.dumps(manifest, indent=1, sort_keys=True))
        fmu = build_fmu_from_script(src, out_dir / "KimaTire.fmu", [pkg, stage / BUNDLE_FILE],
                                    extra=cache_files, units=UNITS, state=True, native=native)
    return fmu


#: SI unit of each Real variable of KimaTire.fmu (written into modelDescription.xml)
UNITS = fmu_units()
# SI base-unit exponents of the units above
_BASE_UNITS = {
    "m": {"m": 1}, "m/s": {"m": 1, "s": -1}, "rad/s": {"rad": 1, "s": -1}, "rad": {"rad": 1},
    "N": {"kg": 1, "m": 1, "s": -2}, "N.m": {"kg": 1, "m": 2, "s": -2}, "N/m": {"kg": 1, "s": -2},
    "N.s/m": {"kg": 1, "s": -1}, "Pa": {"kg": 1, "m": -1, "s": -2},
    "Pa/m": {"kg": 1, "m": -2, "s": -2}, "s/m": {"m": -1, "s": 1}, "J": {"kg": 1, "m": 2, "s": -2},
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
            "solver.fmu.runtime\ntry:\n import solver.mf, solver.mf.runner\nexcept ImportError:\n pass")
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


def build_fmu_from_script(script, dest, project_files=(), extra=(), units=None, state=False, native=True):
    """The one FMU builder: pythonfmu build of ``script`` to a partial file, then moved to ``dest``.

    Parameters
    ----------
    script : Path
        The pythonfmu slave script (``fmu_src/*.py``).
    dest : Path
        The FMU file to write (atomically: a reader never sees a half-written FMU).
    project_files : sequence of Path
        Files and folders pythonfmu copies into ``resources/``.
    extra : sequence of (str, Path)
        Further archive members (arcname, file), e.g. the numba cache pythonfmu leaves out.
    units : dict, optional
        Variable name -> SI unit, written into modelDescription.xml.
    state : bool
        Declare ``canGetAndSetFMUstate`` and ``canSerializeFMUstate``.
    native : bool
        Put the project's native Linux binary in place of pythonfmu's
        (:func:`solver.fmu.native.install`; warns and keeps pythonfmu's where it cannot).

    Returns
    -------
    Path
    """
    FmuBuilder = pythonfmu_builder()

    script, dest = Path(script), Path(dest)
    partial = dest.with_name(f"{dest.stem}.{os.getpid()}.partial.fmu")
    had = str(script.parent) in sys.path
    flags = dict(canGetAndSetFMUstate=True, canSerializeFMUstate=True) if state else {}
    try:
        FmuBuilder.build_FMU(script, dest=partial, project_files=list(project_files), **flags)
    finally:
        if not had:  # the builder puts the script's folder on sys.path; take it off again
            while str(script.parent) in sys.path:
                sys.path.remove(str(script.parent))
    # post-build steps on the partial FMU, in order: extra files, units, the native binary
    if extra:  # pythonfmu leaves out __pycache__ folders; the numba cache goes in here
        with zipfile.ZipFile(partial, "a", compression=zipfile.ZIP_DEFLATED) as zf:
            for arcname, path in extra:
                zf.write(path, arcname)
    if units:
        _add_units(partial, units)
    if native:  # the project's own FMI binary instead of pythonfmu's (docs/fmu.md)
        from .native import install
        install(partial)
    os.replace(partial, dest)  # atomic: a reader never sees a half-written FMU
    return dest


def build_floor(out_dir="dist", native=True):
    """Write ``out_dir/KimaFloor.fmu``: a do-nothing pythonfmu FMU with KimaTire's inputs/outputs.

    It measures the importer's per-step floor (pythonfmu + host) for :mod:`bench.bench_fmu`;
    ``native`` as in :func:`build`.

    Returns
    -------
    Path
    """
    src = _script("KimaFloor.py")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="kimafloor_build_") as tmp:
        table = Path(tmp) / VARIABLES_FILE
        table.write_text(json.dumps(fmu_variables(), indent=1))
        return build_fmu_from_script(src, out_dir / "KimaFloor.fmu", [table], state=True, native=native)


def build_body(out_dir):
    """Write ``out_dir/ExcavatorBody.fmu``: the excavator's rigid body (``fmu_src/ExcavatorBody.py``).

    A test harness of the SSP run (:mod:`solver.cosim.ssp`): it imports ``solver.cosim`` from
    its ``python_path`` parameter (the source checkout), so it is not a stand-alone FMU.

    Returns
    -------
    Path
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    return build_fmu_from_script(_script("ExcavatorBody.py"), out_dir / "ExcavatorBody.fmu")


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

