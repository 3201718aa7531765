"""KimaTire.fmu through two importers (fmpy, libcosimpy): interface, physics, state, bad input.

The FMU is built once for this module (into a temporary folder).  In this
process the host has already imported ``solver``, so the FMU steps the same
package code; the isolated subprocess test runs the FMU's bundled copy.
"""

import inspect
import json
import os
import shutil
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import numpy as np
import pytest

fmpy = pytest.importorskip("fmpy")
from fmpy import read_model_description  # noqa: E402
from fmpy.fmi1 import FMICallException  # noqa: E402
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE,  # noqa: E402
                       fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)

from solver import ModelConfig, Soil, Tire, TireModel, steady_state  # noqa: E402
from solver.fmu import build as fmu_build, runtime as fmu_runtime  # noqa: E402
from solver.contract import FMU_OUTPUTS, INPUT_NAMES, OUTPUT_NAMES  # noqa: E402

INPUTS = INPUT_NAMES
OUTPUTS = tuple(o.fmu for o in FMU_OUTPUTS)      # the FMU's Real outputs (solver.contract)
#: where each of them sits in the model's output vector (the flags lie between them)
KERNEL_INDEX = [OUTPUT_NAMES.index(o.name) for o in FMU_OUTPUTS]
H = 1e-3
R = Tire.bridgestone_10_00_20().r


class Host:
    """A hand-written fmpy FMU2Slave host that records the FMU's log lines."""

    def __init__(self, fmu, unzipdir, name="tire", params=None, init=True):
        self.md = read_model_description(str(fmu))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.types = {v.name: v.type for v in self.md.modelVariables}
        self.log = []
        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(self._logger)
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(fmpy.calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(fmpy.free)
        self.f = FMU2Slave(guid=self.md.guid, unzipDirectory=unzipdir, instanceName=name,
                           modelIdentifier=self.md.coSimulation.modelIdentifier)
        self.f.instantiate(callbacks=cb, loggingOn=True)
        self.f.setupExperiment(startTime=0.0)
        self.f.enterInitializationMode()
        for k, v in (params or {}).items():
            self.set(k, v)
        self.t = 0.0
        self.vin = [self.vr[n] for n in INPUTS]
        self.vout = [self.vr[n] for n in OUTPUTS]
        if init:
            self.f.exitInitializationMode()

    def _logger(self, env, name, status, category, message):
        self.log.append((status, message.decode()))

    def set(self, name, value):
        kind = self.types[name]
        setter = {"Real": self.f.setReal, "Integer": self.f.setInteger,
                  "Boolean": self.f.setBoolean, "String": self.f.setString}[kind]
        setter([self.vr[name]], [value])

    def step(self, inputs, h=H):
        self.f.setReal(self.vin, list(inputs))
        self.f.doStep(self.t, h)
        self.t += h
        return self.f.getReal(self.vout)

    def free(self):
        self.f.terminate()
        self.f.freeInstance()


def drop_and_roll(n=600):
    """Inputs (x, z, vx, vy, vz, omega) of a wheel dropped into the soil, then driven and steered."""
    rows = []
    for k in range(n):
        t = k * H
        vz = -0.15 if t < 0.3 else 0.0
        z = R + 0.005 - 0.15 * min(t, 0.3)
        vx = 0.0 if t < 0.2 else min(1.0, 5.0 * (t - 0.2))
        omega = vx / (R * 0.8)              # slip 0.2 once rolling
        vy = 0.0 if t < 0.4 else 0.1 * vx   # then a slip angle
        x = 0.0 if t < 0.2 else 2.5 * (t - 0.2) ** 2
        rows.append((x, z, vx, vy, vz, omega))
    return rows


def run_fmpy(fmu, unzipdir, rows, params=None, name="tire"):
    host = Host(fmu, unzipdir, name=name, params=params)
    out = np.array([host.step(r) for r in rows])
    host.free()
    return out


def run_direct(rows, mode="deformable", **config):
    """The same input through solver.kima.TireModel directly (reference for the wrapper)."""
    m = TireModel(Tire.bridgestone_10_00_20(), Soil.upland_sandy_loam(), ModelConfig(mode=mode, **config))
    out = []
    for r in rows:
        m.step(*r, H)
        out.append(m.outputs[KERNEL_INDEX].copy())
    return np.array(out)


# --------------------------------------------------------------------------- interface


def test_validate_no_problems(fmu):
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(fmu)) == []


def test_model_description_variables(fmu):
    md = read_model_description(str(fmu))
    by = {v.name: v for v in md.modelVariables}
    for n in INPUTS:
        assert by[n].causality == "input"
    for n in OUTPUTS + ("flags",):
        assert by[n].causality == "output" and by[n].initial == "exact"
    for n in ("r", "b", "Kt", "Dt", "kc", "kphi", "n", "c", "phi", "Kx", "Ky", "cs", "kr", "c1",
              "c2", "ku", "inflation_pressure", "mf_table", "mode", "soil_damping"):
        assert by[n].causality == "parameter"
    assert by["mode"].type == "Integer" and by["soil_damping"].type == "Boolean"
    assert by["mf_table"].type == "String"
    soil = Soil.upland_sandy_loam()
    assert float(by["kphi"].start) == soil.kphi and float(by["phi"].start) == soil.phi
    assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate
    assert (by["Fz"].unit, by["My"].unit, by["omega"].unit, by["ku"].unit) == ("N", "N.m", "rad/s",
                                                                              "Pa/m")
    base = {u.name: u.baseUnit for u in md.unitDefinitions}
    assert (base["N.m"].kg, base["N.m"].m, base["N.m"].s) == (1, 2, -2)


def test_variables_are_the_contract_in_value_reference_order(fmu):
    """The FMU declares solver.contract's table: inputs, Real outputs, flags, parameters, in order."""
    from solver.contract import FMU_PARAMETERS, fmu_units

    md = read_model_description(str(fmu))
    got = [(v.name, v.type, v.causality) for v in sorted(md.modelVariables, key=lambda v: v.valueReference)]
    want = ([(n, "Real", "input") for n in INPUTS] + [(n, "Real", "output") for n in OUTPUTS]
            + [("flags", "Integer", "output")] + [(p.name, p.type, "parameter") for p in FMU_PARAMETERS])
    assert got == want
    units = fmu_units()
    for v in md.modelVariables:
        assert (v.unit or None) == units.get(v.name), v.name


def test_fmu_bundles_the_runtime_not_the_builder(fmu):
    names = zipfile.ZipFile(fmu).namelist()
    assert "resources/solver/fmu/runtime.py" in names and "resources/solver/mf/runner.py" in names
    assert "resources/solver/contract.py" in names
    assert not any(n.endswith(("solver/fmu/build.py", "solver/fmu_support.py")) for n in names)
    assert not any("/solver/cosim/" in n or "/solver/gap/" in n for n in names)


def test_ensure_fmu_keeps_an_up_to_date_fmu(fmu, tmp_path):
    if fmu_build._fmu_bundle_hash(fmu) != fmu_build.bundle_hash():
        pytest.skip("the package changed while the tests ran (the FMU would be rebuilt)")
    copy = tmp_path / "KimaTire.fmu"
    shutil.copy(fmu, copy)
    os.utime(copy, (1e9, 1e9))
    assert fmu_build.ensure_fmu(copy) == copy
    assert copy.stat().st_mtime == 1e9                # not rebuilt: its content hash is current
    (tmp_path / "broken.fmu").write_bytes(b"not a zip")
    assert fmu_build._fmu_bundle_hash(tmp_path / "broken.fmu") is None   # would be rebuilt


def test_fmpy_simulate_runs(fmu):
    from fmpy import simulate_fmu

    t = np.arange(0.0, 0.2 + H / 2, H)
    sig = np.zeros(t.size, dtype=[("time", float)] + [(n, float) for n in INPUTS])
    sig["time"], sig["z"] = t, np.where(t < 0.1, 1.0, R - 0.02)
    res = simulate_fmu(str(fmu), stop_time=0.2, step_size=H, output_interval=H, input=sig,
                       output=["Fz", "sinkage", "flags"])
    # outputs at t = 0 are the start values; later ones refer to the end of each step
    lifted, down = (res["time"] > 0) & (res["time"] < 0.099), res["time"] > 0.15
    assert np.all(res["Fz"][lifted] == 0.0) and np.all(res["flags"][lifted] & 4)
    assert np.all(res["Fz"][down] > 1e3)


def test_handwritten_loop_matches_direct_model(fmu, unzipped):
    rows = drop_and_roll()
    got = run_fmpy(fmu, unzipped, rows)
    ref = run_direct(rows)
    assert np.abs(got[:, 2]).max() > 1e3             # the wheel was really in the soil
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-12 * np.abs(ref).max())


def test_rigid_mode_matches_direct_model(fmu, unzipped):
    rows = drop_and_roll(300)
    got = run_fmpy(fmu, unzipped, rows, params={"mode": 0})
    ref = run_direct(rows, mode="rigid")
    assert np.all(got[:, 7] == 0.0)                  # rigid: no deflection
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-12 * np.abs(ref).max())


def test_transient_slip_parameters_reach_the_model(fmu, unzipped):
    rows = drop_and_roll()
    relax = {"relaxation_length": 0.25, "relaxation_length_lateral": 0.35}
    got = run_fmpy(fmu, unzipped, rows, params=relax)
    ref = run_direct(rows, **relax)
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-12 * np.abs(ref).max())
    # and it is a different model from the instantaneous slip (the parameters are not ignored)
    assert np.abs(got[:, 0] - run_direct(rows)[:, 0]).max() > 1e-3 * np.abs(ref[:, 2]).max()


def test_rut_group_instances_share_the_soil(fmu, unzipped):
    # a follower in the leader's rut_group meets the leader's rut: the same as two TireModels
    # sharing one memory, and not what an independent instance sees
    rows = [(0.004 * k, R - 0.07, 0.5, 0.0, 0.0, 0.5 / (0.9 * R)) for k in range(250)]
    lead = Host(fmu, unzipped, name="lead", params={"mode": 0, "rut_group": "test-track"})
    follow = Host(fmu, unzipped, name="follow", params={"mode": 0, "rut_group": "test-track"})
    alone = Host(fmu, unzipped, name="alone", params={"mode": 0})
    try:
        got_lead = np.array([lead.step(r) for r in rows])
        got_follow = np.array([follow.step(r) for r in rows])
        got_alone = np.array([alone.step(r) for r in rows])
    finally:
        for host in (lead, follow, alone):
            host.free()
    cfg = ModelConfig(mode="rigid")
    a, b = (TireModel(Tire.bridgestone_10_00_20(), Soil.upland_sandy_loam(), cfg) for _ in range(2))
    b.share_rut_memory(a)
    ref_lead, ref_follow = [], []
    for model, ref in ((a, ref_lead), (b, ref_follow)):
        for r in rows:
            model.step(*r, H)
            ref.append(model.outputs[KERNEL_INDEX].copy())
    ref_lead, ref_follow = np.array(ref_lead), np.array(ref_follow)
    np.testing.assert_allclose(got_lead, ref_lead, rtol=0, atol=1e-12 * np.abs(ref_lead).max())
    np.testing.assert_allclose(got_follow, ref_follow, rtol=0, atol=1e-12 * np.abs(ref_lead).max())
    np.testing.assert_allclose(got_alone, ref_lead, rtol=0, atol=1e-12 * np.abs(ref_lead).max())
    assert np.abs(got_follow[:, 2] - got_lead[:, 2]).max() > 0.05 * np.abs(got_lead[:, 2]).max()


def test_libcosimpy_agrees_with_fmpy(fmu, unzipped):
    pytest.importorskip("libcosimpy")
    from libcosimpy.CosimEnums import CosimVariableType  # noqa: F401
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimManipulator import CosimManipulator
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    log_output_level(CosimLogLevel.ERROR)
    rows = drop_and_roll(400)
    ref = run_fmpy(fmu, unzipped, rows)
    ex = CosimExecution.from_step_size(step_size=int(round(H * 1e9)))
    idx = ex.add_local_slave(CosimLocalSlave(fmu_path=str(fmu), instance_name="tire"))
    vr = {v.name.decode() if isinstance(v.name, bytes) else v.name: v.reference
          for v in ex.slave_variables(idx)}
    man = CosimManipulator.create_override()
    obs = CosimObserver.create_last_value()
    ex.add_manipulator(man)
    ex.add_observer(obs)
    vin, vout = [vr[n] for n in INPUTS], [vr[n] for n in OUTPUTS]
    got = []
    for r in rows:
        man.slave_real_values(idx, vin, list(r))
        assert ex.step(1)
        got.append(obs.last_real_values(idx, vout))
    got = np.array(got)
    assert np.abs(ref[:, 2]).max() > 1e3
    np.testing.assert_allclose(got, ref, rtol=1e-9, atol=1e-9 * np.abs(ref).max())


def strip_repository(paths, repo, prefix):
    """``paths`` without the repository's entries, keeping a venv made inside the clone.

    ``python -m venv .venv`` in the repository is common: its site-packages (fmpy, numpy ...)
    lie under the repository but are the environment, not the repository's code.
    """
    import os

    def inside(p, d):
        p, d = os.path.abspath(p), os.path.abspath(d)
        return p == d or p.startswith(d.rstrip(os.sep) + os.sep)

    venv = prefix if inside(prefix, repo) and os.path.abspath(prefix) != os.path.abspath(repo) else None
    return [p for p in paths if p and (not inside(p, repo) or (venv and inside(p, venv)))]


ISOLATED = textwrap.dedent("""
    import json, os, sys, time
    repo = sys.argv[2].rstrip(os.sep)
""") + textwrap.dedent(inspect.getsource(strip_repository)) + textwrap.dedent("""
    sys.path[:] = strip_repository(sys.path, repo, sys.prefix)
    # an editable install may map the package with a meta-path finder instead of sys.path
    sys.meta_path[:] = [f for f in sys.meta_path if "editable" not in type(f).__name__.lower()
                        and "editable" not in getattr(f, "__name__", "").lower()]
    try:
        import solver
        raise SystemExit("the repository is importable")
    except ImportError:
        pass
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    fmu = sys.argv[1]
    md = read_model_description(fmu)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    unzipped = extract(fmu)
    f = FMU2Slave(guid=md.guid, unzipDirectory=unzipped, instanceName="iso",
                  modelIdentifier=md.coSimulation.modelIdentifier)
    f.instantiate(); f.setupExperiment(startTime=0.0); f.enterInitializationMode()
    f.setString([vr["cache_dir"]], [sys.argv[3]])
    f.exitInitializationMode()
    # pythonfmu ships its Python files in resources/: the installed pythonfmu must win, and the
    # resources folder (with its 'solver' copy) must be off sys.path after initialisation
    leak = [p for p in sys.path if p and os.path.abspath(p).startswith(os.path.abspath(unzipped))]
    fmu_pkg = sys.modules["pythonfmu"].__file__
    vin = [vr[n] for n in ("x", "z", "vx", "vy", "vz", "omega")]
    out = []
    for k in range(200):
        f.setReal(vin, [0.0, 0.531 - 0.03 * k / 200, 0.0, 0.0, -0.15, 0.0])
        f.doStep(k * 1e-3, 1e-3)
        out.append(f.getReal([vr["Fz"], vr["sinkage"]]))
    f.terminate(); f.freeInstance()
    print(json.dumps({"out": out, "solver": sys.modules["solver"].__file__, "leak": leak,
                      "pythonfmu": str(fmu_pkg), "unzipped": str(unzipped)}), flush=True)
    # and the process exits normally (the native binary has no exit-time abort, docs/fmu.md)
""")


def test_strip_repository_keeps_a_venv_inside_the_clone(tmp_path):
    repo = tmp_path / "clone"
    site = str(repo / ".venv" / "lib" / "python3.11" / "site-packages")
    paths = [str(repo), str(repo / "solver"), site, "/usr/lib/python3.11", ""]
    assert strip_repository(paths, str(repo), str(repo / ".venv")) == [site, "/usr/lib/python3.11"]
    # a venv elsewhere: everything under the clone goes
    assert strip_repository(paths, str(repo), "/opt/venv") == ["/usr/lib/python3.11"]
    # a repository inside the interpreter's prefix (no venv in it): its own entries still go
    assert strip_repository([str(repo), "/x"], str(repo), str(tmp_path)) == ["/x"]


def test_isolated_subprocess_without_repository(fmu, tmp_path):
    alone = tmp_path / "alone"
    alone.mkdir()
    shutil.copy(fmu, alone / "KimaTire.fmu")
    (alone / "run.py").write_text(ISOLATED)
    cache = tmp_path / "cache"
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "NUMBA_CACHE_DIR")}
    repo = str(Path(fmu_build.__file__).resolve().parents[2])
    res = subprocess.run([sys.executable, "run.py", str(alone / "KimaTire.fmu"), repo, str(cache)],
                         cwd=alone, env=env, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-3000:]
    data = json.loads(res.stdout.strip().splitlines()[-1])
    assert str(cache) in data["solver"]              # the FMU's own copy of the package ran
    assert data["leak"] == []
    assert not data["pythonfmu"].startswith(data["unzipped"])   # the installed pythonfmu, with binaries
    assert not data["solver"].startswith(repo)
    rows = [(0.0, 0.531 - 0.03 * k / 200, 0.0, 0.0, -0.15, 0.0) for k in range(200)]
    m = TireModel(Tire.bridgestone_10_00_20(), Soil.upland_sandy_loam())
    ref = [[m.step(*r, H)["Fz"], m.outputs[6]] for r in rows]
    np.testing.assert_allclose(np.array(data["out"]), np.array(ref), rtol=1e-12, atol=1e-9)
    # the code copy and its numba cache live in the cache folder (in-tree __pycache__)
    assert any((cache / "code").rglob("__pycache__/*.nbi"))


# --------------------------------------------------------------------------- physics


def _settle(host, load, vx=0.0, slip=0.0, seconds=3.0, gain=0.5):
    """Lower the wheel with vz = -gain (load - Fz) / load until Fz = load (monotone, no overshoot)."""
    z, x, out = R, 0.0, None
    omega = vx / (R * (1.0 - slip)) if vx else 0.0
    fz = 0.0
    for _ in range(int(seconds / H)):
        vz = -gain * (load - fz) / load
        out = host.step((x, z, vx, 0.0, vz, omega))
        fz = out[2]
        z += vz * H
        x += vx * H
    return dict(zip(OUTPUTS, out))


@pytest.mark.parametrize("mode,name", [(0, "rigid"), (1, "deformable")])
def test_settled_wheel_reaches_steady_state_sinkage(fmu, unzipped, mode, name):
    host = Host(fmu, unzipped, params={"mode": mode})
    got = _settle(host, 30e3)
    host.free()
    ref = steady_state(Tire.bridgestone_10_00_20(), Soil.upland_sandy_loam(), load=30e3, slip=0.0,
                       speed=0.0, mode=name)
    assert got["Fz"] == pytest.approx(30e3, rel=1e-3)
    assert got["sinkage"] == pytest.approx(ref.sinkage, rel=0.01)
    assert got["deflection"] == pytest.approx(ref.deflection, rel=0.01, abs=1e-9)


def test_rolling_at_constant_slip_reaches_steady_fx(fmu, unzipped):
    host = Host(fmu, unzipped, params={"mode": 1})
    got = _settle(host, 30e3, vx=1.0, slip=0.2, seconds=4.0)
    host.free()
    ref = steady_state(Tire.bridgestone_10_00_20(), Soil.upland_sandy_loam(), load=30e3, slip=0.2,
                       speed=1.0, mode="deformable")
    assert got["slip"] == pytest.approx(0.2, abs=1e-9)
    assert ref.Fx > 1e3
    assert got["Fx"] == pytest.approx(ref.Fx, rel=0.01)


def test_lifted_wheel_gives_zero_forces(fmu, unzipped):
    host = Host(fmu, unzipped)
    out = host.step((0.0, R + 0.01, 1.0, 0.2, -0.1, 3.0))
    flags = host.f.getInteger([host.vr["flags"]])[0]
    host.free()
    assert out[:6] == [0.0] * 6 and flags & 4


# --------------------------------------------------------------------------- state, instances


def _roll_rows(n, x0=0.0, depth=0.03):
    """Rolling at 1 m/s, slip 0.2, a small slip angle and a wavy wheel-centre height."""
    return [(x0 + k * H, R - depth + 0.005 * np.sin(k / 20), 1.0, 0.05, 0.25 * np.cos(k / 20),
             1.0 / (0.8 * R)) for k in range(n)]


def test_rewind_restores_whole_internal_state(fmu, unzipped):
    host = Host(fmu, unzipped)
    for r in _roll_rows(150, depth=0.045):           # a deep rut over x in [0, 0.15]
        host.step(r)
    state = host.f.getFMUstate()
    blob = host.f.serializeFMUstate(state)
    rows = _roll_rows(100, x0=0.03)                  # back over the rut, shallower
    t0 = host.t
    first = np.array([host.step(r) for r in rows])
    # negative control: the same rows on a fresh instance (registered variables only, virgin soil)
    fresh = run_fmpy(fmu, unzipped, rows, name="fresh")
    assert np.abs(fresh[:, 2] - first[:, 2]).max() > 100.0
    host.f.setFMUstate(state)
    host.t = t0
    second = np.array([host.step(r) for r in rows])
    host.f.setFMUstate(host.f.deSerializeFMUstate(blob))
    host.t = t0
    third = np.array([host.step(r) for r in rows])
    host.f.freeFMUstate(state)
    host.free()
    np.testing.assert_array_equal(second, first)
    np.testing.assert_array_equal(third, first)


def test_four_instances_are_independent(fmu, unzipped):
    params = [{"mode": 1}, {"mode": 0}, {"mode": 1, "kphi": 2.0e6}, {"mode": 1}]
    shifts = [0.0, 0.01, -0.005, 0.02]
    rows = [[(x, z + s, vx, vy, vz, om) for (x, z, vx, vy, vz, om) in _roll_rows(200)]
            for s in shifts]
    alone = [run_fmpy(fmu, unzipped, rows[i], params[i], name=f"solo{i}") for i in range(4)]
    hosts = [Host(fmu, unzipped, name=f"tire{i}", params=params[i]) for i in range(4)]
    together = [[] for _ in range(4)]
    for k in range(200):
        for i in (3, 1, 0, 2):
            together[i].append(hosts[i].step(rows[i][k]))
    for h in hosts:
        h.free()
    for i in range(4):
        np.testing.assert_array_equal(np.array(together[i]), alone[i])
    assert np.abs(alone[0] - alone[3]).max() > 1.0   # different inputs gave different outputs


def _rss_mb():
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


@pytest.mark.skipif(not Path("/proc/self/statm").exists(), reason="needs /proc")
def test_instantiate_free_cycles_do_not_leak(fmu, unzipped):
    def cycle():
        h = Host(fmu, unzipped, name="cycle")
        for r in _roll_rows(5):
            h.step(r)
        h.free()

    for _ in range(10):
        cycle()
    before = _rss_mb()
    for _ in range(100):
        cycle()
    assert _rss_mb() - before < 10.0


# --------------------------------------------------------------------------- bad input


@pytest.mark.parametrize("name,value", [("z", float("nan")), ("vx", float("inf")),
                                        ("omega", float("-inf"))])
def test_non_finite_input_is_refused_and_host_survives(fmu, unzipped, name, value):
    host = Host(fmu, unzipped)
    rows = _roll_rows(20)
    before = [host.step(r) for r in rows[:10]]
    bad = list(rows[10])
    bad[INPUTS.index(name)] = value
    host.f.setReal(host.vin, bad)
    with pytest.raises(FMICallException) as err:
        host.f.doStep(host.t, H)
    assert err.value.status == 2                      # fmi2Discard (pythonfmu 0.7, see docs/fmu.md)
    assert any(s == 3 and f"'{name}'" in m for s, m in host.log)
    assert host.f.getReal(host.vout) == before[-1]    # outputs unchanged
    after = host.step(rows[10])                       # the instance goes on
    host.free()
    m = TireModel(Tire.bridgestone_10_00_20(), Soil.upland_sandy_loam())
    for r in rows[:11]:
        m.step(*r, H)
    np.testing.assert_allclose(after, m.outputs[KERNEL_INDEX], rtol=0, atol=1e-9)


@pytest.mark.parametrize("name,value", [("r", -0.5), ("phi", 2.0), ("n", 0.0), ("kr", 1.5),
                                        ("rim_radius", 0.6), ("mode", 7), ("b", 1e9), ("r", 1e6)])
def test_impossible_parameter_fails_initialisation(fmu, unzipped, name, value):
    import gc

    host = Host(fmu, unzipped, name=f"bad_{name}", params={name: value}, init=False)
    with pytest.raises(FMICallException):
        host.f.exitInitializationMode()
    assert any(s == 3 and f"{name}:" in m for s, m in host.log), host.log
    with pytest.raises(FMICallException):             # and it refuses to step
        host.step((0.0, 0.5, 0.0, 0.0, 0.0, 0.0))
    host.f.freeInstance()
    # the slave object is released exactly once more than pythonfmu's double release: gone, no crash
    gc.collect()
    cls = sys.modules["KimaTire"].KimaTire
    assert not [o for o in gc.get_objects() if isinstance(o, cls) and o.instance_name == f"bad_{name}"]


BAD_PARAMETER = textwrap.dedent("""
    import sys
    from fmpy import simulate_fmu
    simulate_fmu(sys.argv[1], stop_time=0.01, start_values={"b": 1e9})   # debug logging off
""")


def test_bad_parameter_message_reaches_a_host_without_debug_logging(fmu, tmp_path):
    """fmpy simulate without --debug-logging: pythonfmu drops the log line, the FMU's stderr copy is there."""
    (tmp_path / "bad.py").write_text(BAD_PARAMETER)
    res = subprocess.run([sys.executable, "bad.py", str(fmu)], cwd=tmp_path, capture_output=True,
                         text=True, timeout=300, env={**os.environ, "KIMATIRE_CACHE_DIR": str(tmp_path / "c")})
    assert res.returncode != 0
    assert "[ERROR] KimaTire" in res.stderr and "b: must be in (0, 5] m, got 1e+09" in res.stderr, res.stderr


def test_missing_table_fails_initialisation(fmu, unzipped, tmp_path):
    missing = str(tmp_path / "no_such_table.csv")
    for mode in (2, 1):
        host = Host(fmu, unzipped, params={"mode": mode, "mf_table": missing}, init=False)
        with pytest.raises(FMICallException):
            host.f.exitInitializationMode()
        assert any(s == 3 and "mf_table" in m and "no_such_table.csv" in m for s, m in host.log)
        host.f.freeInstance()


def _mf_available():
    try:
        from solver.mf import MFContact, load_table  # noqa: F401
    except ImportError:
        return False
    return fmu_runtime.DEFAULT_MF_TABLE in os.listdir(Path(fmu_runtime.__file__).parents[1] / "data")


def test_mf_mode(fmu, unzipped):
    if not _mf_available():
        host = Host(fmu, unzipped, params={"mode": 2}, init=False)
        with pytest.raises(FMICallException):
            host.f.exitInitializationMode()
        assert any(s == 3 and ("mode" in m or "mf_table" in m) for s, m in host.log), host.log
        host.f.freeInstance()
        return
    from solver.mf import MFContact, load_table

    rows = drop_and_roll(300)
    got = run_fmpy(fmu, unzipped, rows, params={"mode": 2})
    tire = Tire.bridgestone_10_00_20()
    mf = MFContact(load_table(fmu_runtime.resolve_table("")), tire.inflation_pressure)
    kin = TireModel(tire, Soil.upland_sandy_loam(), ModelConfig(mode="rigid"))
    # docs/fmu.md, MFRunner: Fz = F(d) + D_t d' (eq. 4.17, carcass damping on the penetration rate
    # d' = -vz), Fx, Fy, Mz scaled by that Fz and by the KIMA rolling factor (zero for a standing wheel)
    seen = {"damped": 0, "standing": 0, "rolling": 0}
    for (x, z, vx, vy, vz, om), o in zip(rows, got):
        slip, alpha, sv = kin.kinematics(vx, vy, om)
        d = R - (z + vz * H)
        fx, fy, fz, mz, sink, _ = mf.contact(d, slip, alpha) if d > 0 else (0.0,) * 6
        fzd = fz - tire.Dt * vz
        if d <= 0 or fzd <= 0:
            assert o[:6].tolist() == [0.0] * 6
            continue
        k = sv * fzd / fz
        np.testing.assert_allclose([o[0], o[1], o[2], o[4], o[6]], [k * fx, k * fy, fzd, k * mz, sink],
                                   rtol=1e-12, atol=1e-9)
        seen["damped"] += vz != 0.0
        seen["standing"] += sv == 0.0
        seen["rolling"] += sv == 1.0 and abs(fx) > 100.0
    assert min(seen.values()) > 10, seen                # every branch was exercised


# --------------------------------------------------------------------------- soil_file parameter


def _calibrated_soil():
    """A soil unlike the FMU's start values in every field (as a calibration could give it)."""
    return Soil.test_field_seed(name="calibrated", kphi=2.6e6, kr=0.2, c1=0.35, c2=0.1, ku=4.2e7, reload_damping=1.3)


def _write_calibrated(path, soil):
    """The soil file as ``kima fe calibrate`` writes it (its own writer: source and notes included)."""
    from solver.fe.calibrate import _write_soil

    _write_soil(path, soil, source="test: a soil file written by the calibration writer",
                notes="k_r, c1, c2 from the base soil")
    return path


def _soil_params(soil):
    return {k: float(getattr(soil, k)) for k in fmu_runtime.SOIL_PARAMETERS}


def test_soil_file_gives_the_same_model_as_its_values_as_parameters(fmu, unzipped, tmp_path):
    soil = _calibrated_soil()
    path = _write_calibrated(tmp_path / "calibrated soil.toml", soil)   # a blank in the path, too
    rows = _roll_rows(300, depth=0.04)
    from_file = run_fmpy(fmu, unzipped, rows, params={"soil_file": str(path)}, name="from_file")
    as_params = run_fmpy(fmu, unzipped, rows, params=_soil_params(soil), name="as_params")
    uri = run_fmpy(fmu, unzipped, rows, params={"soil_file": path.as_uri()}, name="uri")
    default = run_fmpy(fmu, unzipped, rows, name="default")
    assert np.abs(as_params[:, 2]).max() > 1e3
    np.testing.assert_array_equal(from_file, as_params)
    np.testing.assert_array_equal(uri, as_params)
    # negative control: the file's soil is not the start-value soil
    assert np.abs(from_file[:, 2] - default[:, 2]).max() > 0.05 * np.abs(default[:, 2]).max()


@pytest.mark.parametrize("mode,name", [(0, "rigid"), (1, "deformable")])
def test_soil_file_settles_to_steady_state_with_that_soil(fmu, unzipped, tmp_path, mode, name):
    soil = _calibrated_soil()
    path = _write_calibrated(tmp_path / "soil.toml", soil)
    host = Host(fmu, unzipped, params={"mode": mode, "soil_file": str(path)})
    got = _settle(host, 30e3)
    host.free()
    ref = steady_state(Tire.bridgestone_10_00_20(), soil, load=30e3, slip=0.0, speed=0.0, mode=name)
    other = steady_state(Tire.bridgestone_10_00_20(), Soil.upland_sandy_loam(), load=30e3, slip=0.0,
                         speed=0.0, mode=name)
    assert abs(ref.sinkage - other.sinkage) > 0.1 * other.sinkage   # the soils differ
    assert got["Fz"] == pytest.approx(30e3, rel=1e-3)
    assert got["sinkage"] == pytest.approx(ref.sinkage, rel=0.01)


def test_soil_file_relative_names(fmu, unzipped, tmp_path, monkeypatch):
    """A relative name: the shipped preset in the bundled data; a file in the working directory."""
    shipped = Soil.upland_sandy_loam_identified()
    rows = _roll_rows(150, depth=0.04)
    got = run_fmpy(fmu, unzipped, rows, params={"soil_file": "soil_upland_sandy_loam_identified.toml"})
    ref = run_fmpy(fmu, unzipped, rows, params=_soil_params(shipped))
    np.testing.assert_array_equal(got, ref)
    soil = _calibrated_soil()
    _write_calibrated(tmp_path / "here.toml", soil)
    monkeypatch.chdir(tmp_path)
    got = run_fmpy(fmu, unzipped, rows, params={"soil_file": "here.toml"})
    np.testing.assert_array_equal(got, run_fmpy(fmu, unzipped, rows, params=_soil_params(soil)))


def test_soil_file_with_start_values_written_back_is_accepted(fmu, unzipped, tmp_path):
    """Hosts that write every parameter's start value back are no conflict."""
    soil = _calibrated_soil()
    path = _write_calibrated(tmp_path / "soil.toml", soil)
    starts = {k: fmu_runtime.default_parameters()[k] for k in fmu_runtime.SOIL_PARAMETERS}
    rows = _roll_rows(100, depth=0.04)
    got = run_fmpy(fmu, unzipped, rows, params={**starts, "soil_file": str(path)})
    np.testing.assert_array_equal(got, run_fmpy(fmu, unzipped, rows, params=_soil_params(soil)))


def _bad_init(fmu, unzipped, params, name):
    host = Host(fmu, unzipped, name=name, params=params, init=False)
    with pytest.raises(FMICallException) as err:
        host.f.exitInitializationMode()
    with pytest.raises(FMICallException):             # and it refuses to step
        host.step((0.0, 0.5, 0.0, 0.0, 0.0, 0.0))
    host.f.freeInstance()
    return err.value.status, [m for s, m in host.log if s == 3]


BROKEN_SOILS = {
    "missing_key": ("ku", lambda d: d.pop("ku")),
    "string_value": ("kphi", lambda d: d.update(kphi="1.4e6")),
    "impossible_value": ("phi", lambda d: d.update(phi=2.0)),
    "unknown_key": ("kphi_typo", lambda d: d.update(kphi_typo=1.0)),
}


@pytest.mark.parametrize("case", sorted(BROKEN_SOILS) + ["missing_file", "not_toml"])
def test_bad_soil_file_fails_initialisation_naming_file_and_field(fmu, unzipped, tmp_path, case):
    import dataclasses

    import tomli_w

    path = tmp_path / f"bad_{case}.toml"
    field = None
    if case == "not_toml":
        path.write_text("[soil]\nkc = 51600.0\nkphi = = 1\n")
    elif case != "missing_file":
        field, change = BROKEN_SOILS[case]
        d = dataclasses.asdict(_calibrated_soil())
        change(d)
        path.write_bytes(tomli_w.dumps({"soil": d}).encode())
    status, errors = _bad_init(fmu, unzipped, {"soil_file": str(path)}, f"bad_{case}")
    assert status >= 3                                 # fmi2Error (native) or fmi2Fatal (pythonfmu)
    assert any("soil_file" in m and path.name in m and (field is None or field in m) for m in errors), errors
    # the host lives on: a good instance afterwards runs
    out = run_fmpy(fmu, unzipped, _roll_rows(5), name=f"after_{case}")
    assert np.all(np.isfinite(out))


def test_soil_file_and_changed_soil_parameter_are_refused(fmu, unzipped, tmp_path):
    path = _write_calibrated(tmp_path / "soil.toml", _calibrated_soil())
    status, errors = _bad_init(fmu, unzipped, {"soil_file": str(path), "kphi": 2.0e6, "n": 0.8},
                               "conflict")
    assert status >= 3
    assert any("soil_file" in m and "kphi, n" in m for m in errors), errors


def test_runtime_soil_file_matches_parameters_without_fmu(tmp_path):
    """The run-time path alone (what the FMU calls): same soil, same model."""
    soil = _calibrated_soil()
    path = _write_calibrated(tmp_path / "soil.toml", soil)
    a = fmu_runtime.make_runner({"soil_file": str(path)})
    b = fmu_runtime.make_runner(_soil_params(soil))
    assert a.soil.replace(name="x") == b.soil.replace(name="x") == soil.replace(name="x")
