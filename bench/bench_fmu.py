"""Benchmark of KimaTire.fmu: per-step wall time in an fmpy FMU2Slave loop and time to first step.

    python bench/bench_fmu.py [--steps 5000] [--json out.json]

Per-step time: setReal (6 inputs), doStep (h = 1 ms), getReal (the Real outputs of the contract, 24),
for modes 0 (rigid), 1 (deformable), 2 (MF table, if available), against the
same loop over KimaFloor.fmu, a do-nothing pythonfmu FMU with the same
variables built in the same run (the importer's floor).  Targets
(issue 3): KIMA modes <= 2 x floor + 10 us, MF mode <= 1.5 x floor.

Time to first step: a fresh Python process that cannot import the repository
loads the FMU, instantiates, initialises and does one step; "cold" with an
empty cache folder, "warm" the same again with that cache; both for the FMU
with the numba cache shipped by the build (same CPU and numba: no compile)
and for one built without it (numba compiles on the cold start).
Targets: cold <= 3 s, warm <= 0.5 s.

Binaries (docs/fmu.md "The native binary"): the same per-step loop for the FMUs with
pythonfmu's binary (``build(native=False)``) next to the project's native one, in fmpy and
in the C host of the tests (tests/chost/chost.c, compiled here; pythonfmu's binary there
with libpython preloaded and PYTHONHOME/PYTHONPATH set, the native one without).
``--exit-runs N`` also counts how many of N fresh processes (instantiate, one step, exit)
exit 0 with each binary, in fmpy and in the C host.
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

import numpy as np  # noqa: E402
from tqdm import tqdm  # noqa: E402

from solver.fmu import build as fmu_build, runtime as fmu_runtime  # noqa: E402
from solver.contract import FMU_OUTPUTS, INPUT_NAMES  # noqa: E402

H = 1e-3
INPUTS = INPUT_NAMES
OUTPUTS = tuple(o.fmu for o in FMU_OUTPUTS)      # the FMU's Real outputs (solver.contract)


def _instance(fmu, unzipdir, params=None, name="bench"):
    from fmpy import read_model_description
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(str(fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    f = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir, instanceName=name,
                  modelIdentifier=md.coSimulation.modelIdentifier)
    f.instantiate()
    f.setupExperiment(startTime=0.0)
    f.enterInitializationMode()
    for k, v in (params or {}).items():
        f.setInteger([vr[k]], [v])
    f.exitInitializationMode()
    return f, [vr[n] for n in INPUTS], [vr[n] for n in OUTPUTS]


def step_loop(fmu, unzipdir, params=None, steps=5000, repeats=5):
    """Median over ``repeats`` of the mean wall time [s] of one setReal/doStep/getReal."""
    f, vin, vout = _instance(fmu, unzipdir, params)
    r = 0.531
    rows = [[k * H, r - 0.04 + 0.002 * np.sin(k / 50), 1.0, 0.05, 0.1 * np.cos(k / 50),
             1.0 / (0.8 * r)] for k in range(steps)]
    setReal, doStep, getReal = f.setReal, f.doStep, f.getReal
    t = 0.0
    for row in rows[:200]:  # warm-up
        setReal(vin, row)
        doStep(t, H)
        getReal(vout)
        t += H
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for row in rows:
            setReal(vin, row)
            doStep(t, H)
            getReal(vout)
            t += H
        times.append((time.perf_counter() - t0) / steps)
    f.terminate()
    f.freeInstance()
    return statistics.median(times)


FIRST_STEP = textwrap.dedent("""
    import json, sys, time
    t_start = time.perf_counter()
    repo = sys.argv[2]
    sys.path[:] = [p for p in sys.path if p and not p.startswith(repo)]
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    md = read_model_description(sys.argv[1])
    vr = {v.name: v.valueReference for v in md.modelVariables}
    d = extract(sys.argv[1])
    t0 = time.perf_counter()
    f = FMU2Slave(guid=md.guid, unzipDirectory=d, instanceName="first",
                  modelIdentifier=md.coSimulation.modelIdentifier)
    f.instantiate(); f.setupExperiment(startTime=0.0); f.enterInitializationMode()
    f.setString([vr["cache_dir"]], [sys.argv[3]])
    f.setInteger([vr["mode"]], [int(sys.argv[4])])
    f.exitInitializationMode()
    f.setReal([vr[n] for n in ("x", "z", "vx", "vy", "vz", "omega")], [0.0, 0.49, 1.0, 0.0, 0.0, 2.4])
    f.doStep(0.0, 1e-3)
    t1 = time.perf_counter()
    f.terminate(); f.freeInstance()
    print(json.dumps({"first_step_s": t1 - t0, "process_s": t1 - t_start}))
""")


def first_step(fmu, cache_dir, mode=1):
    """Time [s] from instantiation to the end of the first doStep in a fresh process."""
    with tempfile.TemporaryDirectory() as tmp:
        script = Path(tmp) / "first_step.py"
        script.write_text(FIRST_STEP)
        env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "NUMBA_CACHE_DIR")}
        res = subprocess.run([sys.executable, str(script), str(fmu), str(REPO), str(cache_dir),
                              str(mode)], cwd=tmp, env=env, capture_output=True, text=True,
                             timeout=600)
    lines = res.stdout.strip().splitlines()
    if not lines or not lines[-1].startswith("{"):
        raise RuntimeError(f"first-step run failed:\n{res.stderr[-2000:]}")
    out = json.loads(lines[-1])
    # a non-zero code after the result was printed: the process died at exit (docs/fmu.md)
    out["exit_code"] = res.returncode
    return out


def cosim_step_loop(fmu, mode, steps, repeats=5):
    """Median over ``repeats`` of the wall time [s] of one libcosimpy step (override 6 inputs,
    step, read the Real outputs), or None without libcosimpy."""
    try:
        from libcosimpy.CosimExecution import CosimExecution
        from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
        from libcosimpy.CosimManipulator import CosimManipulator
        from libcosimpy.CosimObserver import CosimObserver
        from libcosimpy.CosimSlave import CosimLocalSlave
    except ImportError:
        return None
    log_output_level(CosimLogLevel.ERROR)
    ex = CosimExecution.from_step_size(step_size=int(round(H * 1e9)))
    idx = ex.add_local_slave(CosimLocalSlave(fmu_path=str(fmu), instance_name="bench"))
    vr = {(v.name.decode() if isinstance(v.name, bytes) else v.name): v.reference
          for v in ex.slave_variables(idx)}
    man, obs = CosimManipulator.create_override(), CosimObserver.create_last_value()
    ex.add_manipulator(man)
    ex.add_observer(obs)
    ex.integer_initial_value(idx, vr["mode"], mode)
    vin, vout = [vr[n] for n in INPUTS], [vr[n] for n in OUTPUTS]
    r = 0.531
    rows = [[k * H, r - 0.04 + 0.002 * np.sin(k / 50), 1.0, 0.05, 0.1 * np.cos(k / 50),
             1.0 / (0.8 * r)] for k in range(steps)]
    times = []
    for rep in range(repeats + 1):  # the first pass warms up
        t0 = time.perf_counter()
        for row in rows:
            man.slave_real_values(idx, vin, row)
            ex.step(1)
            obs.last_real_values(idx, vout)
        if rep:
            times.append((time.perf_counter() - t0) / steps)
    return statistics.median(times)


def c_host(tmp):
    """Compile tests/chost/chost.c into ``tmp``; None without a compiler."""
    import shutil

    cc = shutil.which(os.environ.get("CC", "gcc")) or shutil.which("cc")
    if cc is None:
        return None
    exe = Path(tmp) / "chost"
    subprocess.run([cc, "-std=c99", "-O2", "-ffp-contract=off", str(REPO / "tests" / "chost" / "chost.c"),
                    "-o", str(exe), "-ldl", "-lpthread", "-lm"], check=True)
    return exe


def c_env(native, cache):
    """Environment of a C host: nothing for the native binary; preload + paths for pythonfmu's."""
    import site
    import sysconfig

    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONHOME", "PYTHONPATH", "LD_PRELOAD",
                                                            "NUMBA_CACHE_DIR")}
    env["KIMATIRE_CACHE_DIR"] = str(cache)
    if not native:
        env["LD_PRELOAD"] = str(Path(sysconfig.get_config_var("LIBDIR")) / sysconfig.get_config_var("INSTSONAME"))
        env["PYTHONHOME"] = sys.base_prefix
        env["PYTHONPATH"] = os.pathsep.join(site.getsitepackages())
    return env


def c_step_loop(exe, unzipdir, mode, steps, native, cache):
    """Median over 5 repeats of the C host's setReal/doStep/getReal time [s]."""
    res = subprocess.run([str(exe), str(unzipdir), "bench", str(steps), str(mode)], capture_output=True,
                         text=True, env=c_env(native, cache), timeout=600)
    reps = [float(line.split()[2]) for line in res.stdout.splitlines() if line.startswith("rep ")]
    if res.returncode != 0 or not reps:
        raise RuntimeError(f"C host bench failed:\n{res.stderr[-2000:]}")
    return 1e-6 * statistics.median(reps)


EXIT_SCRIPT = REPO / "tests" / "chost" / "fresh_exit.py"   # instantiate, one step, exit


def exit_counts(exe, unzipdir, native, runs, cache, tmp):
    """How many of ``runs`` fresh processes exit 0: (fmpy, C host)."""
    script = EXIT_SCRIPT
    env = c_env(True, cache)
    ok_py = sum(subprocess.run([sys.executable, str(script), str(unzipdir)], env=env, cwd=tmp,
                               capture_output=True).returncode == 0 for _ in tqdm(range(runs), desc="exit fmpy"))
    ok_c = None
    if exe is not None:
        ok_c = sum(subprocess.run([str(exe), str(unzipdir), "exit"], env=c_env(native, cache),
                                  capture_output=True).returncode == 0 for _ in tqdm(range(runs), desc="exit C"))
    return ok_py, ok_c


def _mf_available():
    try:
        fmu_runtime.resolve_table("")
        from solver.mf import MFContact, load_table  # noqa: F401
    except Exception:  # noqa: BLE001 - any reason: report "not available"
        return False
    return True


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=5000)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--json", help="write the results to this file")
    parser.add_argument("--exit-runs", type=int, default=0,
                        help="fresh processes per binary and host for the exit count (0: skip)")
    args = parser.parse_args(argv)
    from fmpy import extract

    results = {}
    with tempfile.TemporaryDirectory(prefix="bench_fmu_") as tmp:
        tmp = Path(tmp)
        fmu = fmu_build.build(tmp)
        floor = fmu_build.build_floor(tmp)
        cases = [("floor", floor, None), ("mode0_rigid", fmu, {"mode": 0}),
                 ("mode1_deformable", fmu, {"mode": 1})]
        if _mf_available():
            cases.append(("mode2_mf", fmu, {"mode": 2}))
        else:
            results["mode2_mf"] = "not available (solver.mf or its default table missing)"
        old = fmu_build.build(tmp / "pythonfmu_binary", native=False)
        old_floor = fmu_build.build_floor(tmp / "pythonfmu_binary", native=False)
        # old and new binaries interleaved, so that a change of machine load hits both alike
        cases[1:1] = [("floor_pythonfmu_binary", old_floor, None)]
        cases[3:3] = [("mode1_pythonfmu_binary", old, {"mode": 1})]
        dirs = {p: extract(str(p)) for p in (floor, fmu, old, old_floor)}
        for name, path, params in tqdm(cases, desc="per-step loops"):
            results[name + "_us"] = 1e6 * step_loop(path, dirs[path], params, args.steps,
                                                    args.repeats)
        for name, path, mode in (("cosim_mode1", fmu, 1), ("cosim_mode1_pythonfmu_binary", old, 1)):
            t_cosim = cosim_step_loop(path, mode, args.steps, args.repeats)
            if t_cosim is not None:
                results[name + "_us"] = 1e6 * t_cosim
        exe = c_host(tmp)
        if exe is not None:
            for name, path, mode, native in tqdm((("c_mode0", fmu, 0, True), ("c_mode1", fmu, 1, True),
                                                  ("c_mode1_pythonfmu_binary", old, 1, False)),
                                                 desc="C host loops"):
                results[name + "_us"] = 1e6 * c_step_loop(exe, dirs[path], mode, args.steps, native,
                                                          tmp / "cache_c")
        if args.exit_runs:
            for label, path, native in (("native", fmu, True), ("pythonfmu_binary", old, False)):
                results[f"exit_ok_{label}"] = dict(zip(("fmpy", "c"), exit_counts(
                    exe, dirs[path], native, args.exit_runs, tmp / "cache_c", tmp)), runs=args.exit_runs)
        bare = fmu_build.build(tmp / "bare", precompile=False)
        runs = (("cold", fmu, tmp / "cache"), ("warm", fmu, tmp / "cache"),
                ("cold_no_shipped_cache", bare, tmp / "cache_bare"),
                ("warm_no_shipped_cache", bare, tmp / "cache_bare"))
        for label, path, cache in tqdm(runs, desc="first step"):
            results[f"first_step_{label}"] = first_step(path, cache)

    f = results["floor_us"]
    print(f"\nper-step wall time, fmpy FMU2Slave loop, h = 1 ms ({args.steps} steps, "
          f"median of {args.repeats})")
    print(f"  {'case':20s} {'us/step':>9s} {'x floor':>8s} {'target':>22s}")
    print(f"  {'floor (KimaFloor)':20s} {f:9.1f} {1.0:8.2f}")
    for name, label, limit, text in (("mode0_rigid", "mode 0 rigid", 2 * f + 10, "<= 2 x floor + 10 us"),
                                     ("mode1_deformable", "mode 1 deformable", 2 * f + 10,
                                      "<= 2 x floor + 10 us"),
                                     ("mode2_mf", "mode 2 MF", 1.5 * f, "<= 1.5 x floor")):
        v = results.get(name + "_us")
        if v is None:
            print(f"  {label:20s} {results.get(name, 'n/a')}")
            continue
        ok = "ok" if v <= limit else "MISSED"
        print(f"  {label:20s} {v:9.1f} {v / f:8.2f} {text:>22s} ({limit:.1f} us) {ok}")
    print("binaries: the project's native one against pythonfmu 0.7's, same run (us/step)")
    for label, new, old in (("fmpy, floor", "floor_us", "floor_pythonfmu_binary_us"),
                            ("fmpy, mode 1", "mode1_deformable_us", "mode1_pythonfmu_binary_us"),
                            ("libcosimpy, mode 1", "cosim_mode1_us", "cosim_mode1_pythonfmu_binary_us"),
                            ("C host, mode 1", "c_mode1_us", "c_mode1_pythonfmu_binary_us")):
        if new in results and old in results:
            print(f"  {label:20s} native {results[new]:7.1f}   pythonfmu {results[old]:7.1f}   "
                  f"ratio {results[old] / results[new]:5.2f}")
    if "c_mode0_us" in results:
        print(f"  C host, mode 0       native {results['c_mode0_us']:7.1f}")
    for label in ("native", "pythonfmu_binary"):
        if f"exit_ok_{label}" in results:
            r = results[f"exit_ok_{label}"]
            print(f"  exit 0 after instantiate + 1 step, {label}: fmpy {r['fmpy']}/{r['runs']}, "
                  f"C host {r['c']}/{r['runs']}")
    print("time to first step (fresh process: instantiate + initialise + 1 step)")
    for label, limit in (("cold", 3.0), ("warm", 0.5), ("cold_no_shipped_cache", 3.0),
                         ("warm_no_shipped_cache", 0.5)):
        r = results[f"first_step_{label}"]
        ok = "ok" if r["first_step_s"] <= limit else "MISSED"
        note = "" if r["exit_code"] == 0 else f"  [process exit code {r['exit_code']}]"
        print(f"  {label:24s} {r['first_step_s']:7.3f} s (target <= {limit} s) {ok}; "
              f"whole process {r['process_s']:.3f} s{note}")
    print(f"  load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs")
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
