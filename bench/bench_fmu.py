"""Benchmark of KimaTire.fmu: per-step wall time in an fmpy FMU2Slave loop and time to first step.

    python bench/bench_fmu.py [--steps 5000] [--json out.json]

Per-step time: setReal (6 inputs), doStep (h = 1 ms), getReal (15 outputs),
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
        dirs = {floor: extract(str(floor)), fmu: extract(str(fmu))}
        for name, path, params in tqdm(cases, desc="per-step loops"):
            results[name + "_us"] = 1e6 * step_loop(path, dirs[path], params, args.steps,
                                                    args.repeats)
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
