"""Benchmark of the two-slope reload loop (``Soil.reload_ratio``) in the KIMA dynamic step.

Run: ``python bench/bench_kima_reload.py [--base DIR]`` (from the repository root).

Prints the CPU time (``time.process_time``, not wall: the machine is shared) per dynamic step of
``TireModel.step_raw`` (h = 1 ms, seed Table 4.1 tire on the Table 4.2 soil, rut memory on) for

* ``rho = 1`` (the seed's eq. 2.14 line: the hot path every existing model takes) and
  ``rho = 0.5`` (the secant law with its datum block and the wheel-shadow memory update),
* in two motions: rolling at constant height (1 m/s, slip 0.2) and a standing wheel bouncing
  +-5 mm at 5 Hz (the memory is read on every quadrature point),

interleaved in one process (best of ``repeat`` rounds, the cases alternating within each round),
and the ratios rho = 0.5 / rho = 1.  With ``--base DIR`` (a directory holding an older copy of
the package renamed ``solver_base``, e.g. ``cp -r <old checkout>/solver DIR/solver_base``) the
same ``rho = 1`` cases run on that code too, in the same process, and the ratio new / base says
what the new parameter costs the existing hot path.
"""

import argparse
import importlib
import math
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))


def _model(pkg, rho, mode):
    tire = pkg.Tire.bridgestone_10_00_20()
    soil = pkg.Soil.upland_sandy_loam()
    if rho < 1.0:
        soil = soil.replace(reload_ratio=rho)
    return pkg.TireModel(tire, soil, pkg.ModelConfig(mode=mode)), tire


def _case(pkg, rho, mode, motion):
    """A closure advancing one 1 ms step of ``motion`` ("roll" or "bounce"), warmed up."""
    m, tire = _model(pkg, rho, mode)
    h, state = 1e-3, {"k": 0}
    if motion == "roll":
        zc, vx = tire.r - 0.13, 1.0
        omega = vx / (tire.r * 0.8)

        def one():
            m.step_raw(state["k"] * vx * h, zc, vx, 0.1, 0.0, omega, h)
            state["k"] += 1
    else:
        w = 2.0 * math.pi * 5.0

        def one():
            t = state["k"] * h
            m.step_raw(0.0, tire.r - 0.10 + 0.005 * math.cos(w * t), 0.0, 0.0, -0.005 * w * math.sin(w * t), 0.0, h)
            state["k"] += 1
    for _ in range(300):
        one()
    return one


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", help="directory holding an older package copy named solver_base")
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--repeat", type=int, default=7)
    a = ap.parse_args(argv)
    new = importlib.import_module("solver")
    pkgs = {"new": new}
    if a.base:
        sys.path.insert(0, str(Path(a.base).resolve()))
        pkgs["base"] = importlib.import_module("solver_base")
    cases = {}
    for mode in ("rigid", "deformable"):
        for motion in ("roll", "bounce"):
            for label, pkg in pkgs.items():
                cases[(mode, motion, label, 1.0)] = _case(pkg, 1.0, mode, motion)
            cases[(mode, motion, "new", 0.5)] = _case(new, 0.5, mode, motion)
    best = dict.fromkeys(cases, math.inf)
    for _ in range(a.repeat):
        for key, one in cases.items():   # interleaved: every case in every round
            t0 = time.process_time()
            for _ in range(a.steps):
                one()
            best[key] = min(best[key], (time.process_time() - t0) / a.steps)
    print(f"KIMA dynamic step, CPU time per 1 ms step (best of {a.repeat} x {a.steps}, interleaved)")
    print(f"{'mode':11s} {'motion':7s} {'rho=1 [us]':>11s} {'rho=0.5 [us]':>13s} {'0.5/1':>7s}"
          + (f" {'base rho=1 [us]':>16s} {'new/base':>9s}" if a.base else ""))
    for mode in ("rigid", "deformable"):
        for motion in ("roll", "bounce"):
            t1, t5 = best[(mode, motion, "new", 1.0)], best[(mode, motion, "new", 0.5)]
            line = f"{mode:11s} {motion:7s} {t1 * 1e6:11.2f} {t5 * 1e6:13.2f} {t5 / t1:7.3f}"
            if a.base:
                tb = best[(mode, motion, "base", 1.0)]
                line += f" {tb * 1e6:16.2f} {t1 / tb:9.3f}"
            print(line)


if __name__ == "__main__":
    main()
