"""The project's own FMI 2.0 binary for its pythonfmu FMUs (``fmu_src/native/kimafmi.c``).

pythonfmu 0.7's Linux binary aborts processes at exit, needs libpython preloaded in
C hosts, creates a Python thread state per call and crashes on some ``file:`` URIs
(docs/upstream_pythonfmu.md).  :func:`install` compiles the project's C wrapper,
which drives the same Python slave class, with the system C compiler against the
building Python and puts it into an FMU in place of pythonfmu's
``binaries/linux64/<model>.so``, together with ``resources/kimafmi_python.cfg`` (where
the embedded interpreter finds its standard library and site-packages; see
docs/fmu.md "The native binary").  Without a compiler (or off Linux x86-64) the
FMU keeps pythonfmu's binary and :func:`install` warns.

>>> sorted(python_cfg())[:2]
['executable', 'home']
>>> python_cfg()["home"] == sys.base_prefix
True
"""

import os
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import warnings
import zipfile
from pathlib import Path

from ..errors import KimaBuildError

__all__ = ["SOURCE", "CFG_FILE", "WRAPPER_TAG", "available", "compile_binary", "install",
           "python_cfg", "read_cfg_text"]

#: The C source of the wrapper (in the source checkout).
SOURCE = Path(__file__).resolve().parents[2] / "fmu_src" / "native" / "kimafmi.c"
#: Interpreter discovery file written into the FMU's resources.
CFG_FILE = "kimafmi_python.cfg"
#: Value of the ``_fmi_wrapper`` attribute the wrapper sets on every slave instance.
WRAPPER_TAG = "kimafmi"


def _compiler():
    cc = os.environ.get("CC") or sysconfig.get_config_var("CC") or "gcc"
    cc = cc.split()[0]
    return shutil.which(cc) or shutil.which("gcc") or shutil.which("cc")


def _python_link():
    """(include dir, [linker flags]) for the running Python; flags empty if no shared libpython."""
    include = sysconfig.get_paths()["include"]
    libdir = sysconfig.get_config_var("LIBDIR") or ""
    ldlib = sysconfig.get_config_var("LDLIBRARY") or ""
    shared = bool(sysconfig.get_config_var("Py_ENABLE_SHARED")) and ldlib.endswith(".so") and \
        (Path(libdir) / ldlib).exists()
    if not shared:
        return include, []
    name = ldlib[3:-3]  # libpython3.11.so -> python3.11
    return include, [f"-L{libdir}", f"-l{name}", f"-Wl,-rpath,{libdir}", "-Wl,--enable-new-dtags"]


def available():
    """Why the native binary cannot be built here, or ``None`` if it can.

    Returns
    -------
    str or None
    """
    if not (sys.platform.startswith("linux") and sys.maxsize > 2**32):
        return f"the native binary is built for Linux x86-64 only (this is {sys.platform})"
    if not SOURCE.is_file():
        return f"{SOURCE} not found (needs a source checkout)"
    if _compiler() is None:
        return "no C compiler found (set CC or install gcc)"
    if not (Path(sysconfig.get_paths()["include"]) / "Python.h").is_file():
        return f"Python.h not found in {sysconfig.get_paths()['include']} (install the Python headers)"
    return None


def compile_binary(dest, source=SOURCE):
    """Compile the wrapper into the shared library ``dest``.

    The library links the running Python's libpython (``DT_NEEDED``, ``RUNPATH`` to its
    folder) when that Python is built shared; otherwise it leaves the Python symbols
    undefined, like pythonfmu's binary, and warns (C hosts then preload libpython).

    Parameters
    ----------
    dest : str or Path
        Output file (``<model identifier>.so``).
    source : str or Path
        C source.

    Returns
    -------
    Path

    Raises
    ------
    KimaBuildError
        No compiler, or the compiler failed (the message has its output).
    """
    why = available()
    if why:
        raise KimaBuildError(why)
    include, link = _python_link()
    if not link:
        warnings.warn("this Python has no shared libpython: the native FMU binary is built without it "
                      "and C hosts must preload libpython (docs/fmu.md)", stacklevel=2)
    dest = Path(dest)
    cmd = [_compiler(), "-std=c99", "-O2", "-Wall", "-fPIC", "-shared", "-fvisibility=hidden",
           "-ffp-contract=off", f"-I{include}", str(source), "-o", str(dest), *link,
           "-Wl,-z,nodelete", "-lpthread", "-ldl"]
    if link:
        cmd.insert(-2, "-Wl,--no-undefined")
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    if res.returncode != 0 or not dest.is_file():
        raise KimaBuildError(f"compiling {source} failed ({' '.join(cmd)}):\n{res.stderr[-3000:]}")
    return dest


def python_cfg():
    """What ``resources/kimafmi_python.cfg`` records about the running (building) Python.

    Returns
    -------
    dict
        ``executable`` (the interpreter, a virtual environment's own), ``home``
        (``sys.base_prefix``: the standard library's prefix) and ``site`` (the
        site-packages folders, list).
    """
    import site

    dirs = list(site.getsitepackages())
    return {"executable": sys.executable, "home": sys.base_prefix, "site": dirs}


def _cfg_text(cfg):
    lines = ["# where the native FMU binary finds Python when PYTHONHOME and PYTHONPATH are unset",
             "# (docs/fmu.md): executable is used if it exists, else home plus the site folders",
             f"executable={cfg['executable']}", f"home={cfg['home']}"]
    lines += [f"site={d}" for d in cfg["site"]]
    return "\n".join(lines) + "\n"


def read_cfg_text(text):
    """Parse the text of a ``kimafmi_python.cfg`` (inverse of what :func:`install` writes).

    >>> read_cfg_text("home=/opt/py\\nsite=/a\\nsite=/b\\n")
    {'site': ['/a', '/b'], 'home': '/opt/py'}
    """
    out = {"site": []}
    for line in text.splitlines():
        if line.startswith("#") or "=" not in line:
            continue
        key, value = line.split("=", 1)
        if key == "site":
            out["site"].append(value)
        else:
            out[key] = value
    return out


def install(fmu, required=False):
    """Replace pythonfmu's Linux binary in ``fmu`` by the compiled wrapper (in place).

    Parameters
    ----------
    fmu : str or Path
        A pythonfmu FMU; its ``binaries/linux64/<model identifier>.so`` is replaced and
        ``resources/kimafmi_python.cfg`` is added.  The Windows binary stays pythonfmu's.
    required : bool
        Raise instead of warning when the wrapper cannot be built.

    Returns
    -------
    bool
        True if the native binary is in the FMU, False if pythonfmu's was kept (warned).

    Raises
    ------
    KimaBuildError
        If ``required`` and it cannot be built, or the FMU has no Linux binary to replace.
    """
    fmu = Path(fmu)
    with zipfile.ZipFile(fmu) as zf:
        entries = [(info, zf.read(info.filename)) for info in zf.infolist()]
    so = [i.filename for i, _ in entries if i.filename.startswith("binaries/linux64/")
          and i.filename.endswith(".so")]
    if len(so) != 1:
        raise KimaBuildError(f"{fmu}: expected one binaries/linux64/*.so, found {so}")
    why = available()
    try:
        if why:
            raise KimaBuildError(why)
        with tempfile.TemporaryDirectory(prefix="kimafmi_") as tmp:
            binary = compile_binary(Path(tmp) / Path(so[0]).name).read_bytes()
    except KimaBuildError as exc:
        if required:
            raise
        warnings.warn(f"keeping pythonfmu's binary in {fmu.name} ({exc}); it aborts some processes "
                      "at exit and needs libpython preloaded in C hosts (docs/fmu.md)", stacklevel=2)
        return False
    cfg = _cfg_text(python_cfg()).encode()
    tmp = fmu.with_suffix(".native.tmp")
    with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for info, data in entries:
            if info.filename == f"resources/{CFG_FILE}":
                continue
            if info.filename == so[0]:
                info.external_attr = 0o755 << 16
                data = binary
            zf.writestr(info, data)
        zf.writestr(f"resources/{CFG_FILE}", cfg)
    os.replace(tmp, fmu)
    return True
