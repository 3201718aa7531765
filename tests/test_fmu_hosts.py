"""KimaTire.fmu with the project's native binary in real hosts: a C host and fresh processes.

The C host (tests/chost/chost.c) is compiled with the system compiler and dlopens the FMU's
binary RTLD_LOCAL without libpython preloaded and without PYTHONHOME/PYTHONPATH, as C/C++
FMI tools do; every case is compared with the same calls through fmpy in this process to
1e-12.  The exit test starts fresh processes (fmpy and the C host) that instantiate, step
and exit: all must exit 0 (pythonfmu 0.7's binary aborted some of them, docs/fmu.md).
``KIMA_FMU_EXIT_RUNS=50`` runs 50 of each instead of the default 10.
"""

import os
import shutil
import subprocess
import sys
import urllib.parse
import zipfile
from pathlib import Path

import numpy as np
import pytest

fmpy = pytest.importorskip("fmpy")
from fmpy import read_model_description  # noqa: E402
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE,  # noqa: E402
                       fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)

from solver import Tire  # noqa: E402
from solver.contract import ENERGY_NAMES, FMU_OUTPUTS, INPUT_NAMES  # noqa: E402
from solver.fmu import native as fmu_native  # noqa: E402

INPUTS = INPUT_NAMES
OUTPUTS = tuple(o.fmu for o in FMU_OUTPUTS if o.name not in ENERGY_NAMES)   # the order chost.c prints them in
H, R = 1e-3, Tire.bridgestone_10_00_20().r
CHOST = Path(__file__).resolve().parent / "chost" / "chost.c"
NO_NATIVE = fmu_native.available()
pytestmark = pytest.mark.skipif(NO_NATIVE is not None, reason=f"native FMU binary: {NO_NATIVE}")


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return tmp_path_factory.mktemp("kimatire_cache")


@pytest.fixture(scope="module")
def chost(tmp_path_factory):
    cc = shutil.which(os.environ.get("CC", "gcc")) or shutil.which("cc")
    if cc is None:
        pytest.skip("no C compiler (gcc/cc) to build the C host")
    exe = tmp_path_factory.mktemp("chost") / "chost"
    res = subprocess.run([cc, "-std=c99", "-O2", "-Wall", "-ffp-contract=off", str(CHOST), "-o", str(exe),
                          "-ldl", "-lpthread", "-lm"], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    return exe


def c_env(cache):
    """A C host's environment: no Python variables, no preload (what the native binary must cope with)."""
    env = {k: v for k, v in os.environ.items()
           if k not in ("PYTHONHOME", "PYTHONPATH", "LD_PRELOAD", "NUMBA_CACHE_DIR")}
    env["KIMATIRE_CACHE_DIR"] = str(cache)
    return env


def run_c(chost, unzipdir, cache, *args, check=True):
    res = subprocess.run([str(chost), str(unzipdir), *args], capture_output=True, text=True,
                         env=c_env(cache), timeout=300)
    if check:
        assert res.returncode == 0, res.stderr[-3000:]
    tables, logs, other = {}, [], []
    for line in res.stdout.splitlines():
        parts = line.split()
        if parts[0] == "log":
            logs.append((int(parts[1]), line.split(" ", 2)[2]))
        elif len(parts) == 17:
            tables.setdefault(parts[0], []).append([float(v) for v in parts[2:]])
        else:
            other.append(parts)
    return {k: np.array(v) for k, v in tables.items()}, logs, other, res


class Py:
    """The same calls through fmpy in this process."""

    def __init__(self, fmu, unzipdir, name="py", mode=1, kphi=None, params=None):
        md = read_model_description(str(fmu))
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.log = []
        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(lambda env, name, status, cat, msg: self.log.append(
            (status, msg.decode())))
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(fmpy.calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(fmpy.free)
        self._cb = cb
        self.f = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir, instanceName=name,
                           modelIdentifier=md.coSimulation.modelIdentifier)
        self.f.instantiate(callbacks=cb, loggingOn=True)
        self.init(mode, kphi, params)

    def init(self, mode=1, kphi=None, params=None):
        self.t = 0.0
        self.f.setupExperiment(startTime=0.0)
        self.f.enterInitializationMode()
        self.f.setInteger([self.vr["mode"]], [mode])
        if kphi:
            self.f.setReal([self.vr["kphi"]], [kphi])
        for k, v in (params or {}).items():
            self.f.setReal([self.vr[k]], [v])
        self.f.exitInitializationMode()

    def step(self, row):
        self.f.setReal([self.vr[n] for n in INPUTS], list(row))
        self.f.doStep(self.t, H)
        self.t += H
        return self.f.getReal([self.vr[n] for n in OUTPUTS])

    def free(self):
        self.f.terminate()
        self.f.freeInstance()


def roll_row(k, shift=0.0):
    """chost.c roll_row: wavy height, slip 0.2, a small slip angle."""
    return (k * H, R - 0.03 + shift + 0.005 * np.sin(k / 20.0), 1.0, 0.05, 0.25 * np.cos(k / 20.0),
            1.0 / (0.8 * R))


def same(got, ref):
    assert got.shape == ref.shape
    assert np.abs(ref[:, 2]).max() > 1e3                       # the wheel was in the soil
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-12 * np.abs(ref).max())


# --------------------------------------------------------------------------- the binary


def test_fmu_carries_the_native_binary(fmu):
    with zipfile.ZipFile(fmu) as zf:
        so = zf.read("binaries/linux64/KimaTire.so")
        cfg = fmu_native.read_cfg_text(zf.read(f"resources/{fmu_native.CFG_FILE}").decode())
    import pythonfmu

    theirs = Path(pythonfmu.__file__).parent / "resources" / "binaries" / "linux64" / "libpythonfmu-export.so"
    assert so != theirs.read_bytes() and b"kimafmi" in so
    assert b"libpython3" in so                                   # DT_NEEDED: no preload needed
    assert cfg["home"] == sys.base_prefix and Path(cfg["executable"]).is_file()


def test_no_compiler_keeps_pythonfmu_binary_with_a_warning(fmu, tmp_path, monkeypatch):
    copy = tmp_path / "KimaTire.fmu"
    shutil.copy(fmu, copy)
    monkeypatch.setattr(fmu_native, "_compiler", lambda: None)
    with pytest.warns(UserWarning, match="keeping pythonfmu's binary"):
        assert fmu_native.install(copy) is False
    with pytest.raises(fmu_native.KimaBuildError, match="no C compiler"):
        fmu_native.install(copy, required=True)
    assert zipfile.ZipFile(copy).read("binaries/linux64/KimaTire.so") == \
        zipfile.ZipFile(fmu).read("binaries/linux64/KimaTire.so")   # unchanged


# --------------------------------------------------------------------------- C host vs fmpy


def test_c_host_settle_and_roll_matches_fmpy(fmu, unzipped, chost, cache):
    tables, logs, _, _ = run_c(chost, unzipped, cache, "settle")
    py = Py(fmu, unzipped)
    z, x, fz, ref = R, 0.0, 0.0, []
    for k in range(2000):                                        # chost.c settle_and_roll
        vx = 0.0 if k < 1500 else 1.0
        vz = -0.5 * (30e3 - fz) / 30e3
        out = py.step((x, z, vx, 0.0 if k < 1500 else 0.05, vz, vx / (R * 0.8)))
        fz = out[2]
        z += vz * H
        x += vx * H
        ref.append(out)
    py.free()
    same(tables["s"], np.array(ref))
    assert tables["s"][1499, 2] == pytest.approx(30e3, rel=1e-3)   # settled under 30 kN


def test_c_host_two_instances_match_fmpy(fmu, unzipped, chost, cache):
    tables, _, _, _ = run_c(chost, unzipped, cache, "two")
    a, b = Py(fmu, unzipped, "a", mode=0), Py(fmu, unzipped, "b", mode=1, kphi=2.0e6)
    ra = np.array([a.step(roll_row(k)) for k in range(300)])
    rb = np.array([b.step(roll_row(k, 0.01)) for k in range(300)])
    a.free()
    b.free()
    same(tables["a"], ra)
    same(tables["b"], rb)
    assert np.abs(ra - rb).max() > 100.0                         # the instances really differ


def test_c_host_reset_and_cycles(fmu, unzipped, chost, cache):
    tables, _, _, _ = run_c(chost, unzipped, cache, "reset")
    py = Py(fmu, unzipped)
    ref = np.array([py.step(roll_row(k)) for k in range(200)])
    py.free()
    same(tables["r0"], ref)
    same(tables["r1"], ref)                                      # after fmi2Reset: the same again
    tables, _, _, _ = run_c(chost, unzipped, cache, "cycles", "20")
    py = Py(fmu, unzipped)
    last = [py.step(roll_row(k)) for k in range(5)][-1]
    py.free()
    assert tables["cyc"].shape == (20, 15)
    np.testing.assert_allclose(tables["cyc"], np.tile(last, (20, 1)), rtol=0, atol=1e-12 * max(map(abs, last)))


def test_c_host_nan_input_is_discarded_and_logged(fmu, unzipped, chost, cache):
    tables, logs, other, _ = run_c(chost, unzipped, cache, "nan")
    assert ["nanstatus", "2"] in other                           # fmi2Discard
    assert any(s == 3 and "'z'" in m for s, m in logs)           # logged even with logging on/off
    py = Py(fmu, unzipped)
    ref = np.array([py.step(roll_row(k)) for k in range(11)])
    py.free()
    same(tables["n"], ref)                                       # the good step after NaN is right
    np.testing.assert_array_equal(tables["held"][0], tables["n"][9])   # outputs held


def test_c_host_bad_parameter_gives_fmi2error_with_message(unzipped, chost, cache):
    _, logs, other, _ = run_c(chost, unzipped, cache, "badparam")
    assert ["exitstatus", "3"] in other                          # fmi2Error, not fmi2Fatal
    assert any(s == 3 and "r: must be > 0" in m for s, m in logs)   # loggingOn was false


def test_c_host_state_and_threads(fmu, unzipped, chost, cache):
    tables, _, _, _ = run_c(chost, unzipped, cache, "state")
    np.testing.assert_array_equal(tables["st1"], tables["st0"])   # rewound: identical
    np.testing.assert_array_equal(tables["st2"], tables["st0"])   # through serialise/deserialise
    tables, _, _, _ = run_c(chost, unzipped, cache, "threads")
    py = Py(fmu, unzipped)
    ref = np.array([py.step(roll_row(k)) for k in range(200)])
    py.free()
    same(tables["thr"], ref)                                     # stepped from 4 host threads in turn


def test_resource_uri_forms(unzipped, chost, cache, tmp_path):
    odd = tmp_path / "res dir ü %x"
    shutil.copytree(unzipped, odd)
    res = odd / "resources"
    quoted = urllib.parse.quote(str(res))                         # %20, %C3%BC, %25
    good = [f"file:{quoted}", f"file://{quoted}", f"file://localhost{quoted}",
            f"FILE://LocalHost{quoted}/", f"file://{quoted.replace('%C3%BC', '%c3%bc')}",
            str(res)]                                              # a plain path, as some hosts pass
    bad = [f"file://elsewhere{quoted}", f"http://localhost{quoted}", "file:///x%zz", "file:relative/p", ""]
    tables, logs, other, _ = run_c(chost, odd, cache, "uri", *good, *bad)
    status = {int(p[1]): p[2] for p in other if p[0] == "instance"}
    assert [status[i] for i in range(len(good))] == ["ok"] * len(good)
    assert [status[len(good) + i] for i in range(len(bad))] == ["NULL"] * len(bad)
    assert tables["u"].shape == (len(good), 15) and np.all(tables["u"] == tables["u"][0])
    refused = [m for s, m in logs if "refused" in m]
    assert len(refused) == len(bad) and "remote hosts" in refused[0]


# --------------------------------------------------------------------------- fresh processes exit 0

EXIT_RUNS = int(os.environ.get("KIMA_FMU_EXIT_RUNS", "10"))
FRESH = Path(__file__).resolve().parent / "chost" / "fresh_exit.py"


def test_fresh_processes_exit_cleanly(unzipped, chost, cache, tmp_path):
    script = FRESH
    env = c_env(cache)
    codes = {"fmpy": [], "c": []}
    for _ in range(EXIT_RUNS):
        res = subprocess.run([sys.executable, str(script), str(unzipped)], cwd=tmp_path, env=env,
                             capture_output=True, text=True, timeout=300)
        codes["fmpy"].append(res.returncode)
        assert res.returncode != 0 or float(res.stdout.split()[-1]) > 1e3, res.stdout
        res = subprocess.run([str(chost), str(unzipped), "exit"], env=env, capture_output=True,
                             text=True, timeout=300)
        codes["c"].append(res.returncode)
    assert codes == {"fmpy": [0] * EXIT_RUNS, "c": [0] * EXIT_RUNS}
