"""Benchmark of the co-simulation master: excavator at a 1 ms macro step, four tire FMU instances.

Prints the real-time factor (simulated / wall time, measured in a run without per-tire timing;
target >= 20) for KIMA deformable and rigid mode and MF mode (mode 2), with the tire Jacobian of
the master by finite differences every 20 or 200 steps or fixed, the per-FMU share of the wall time
(from a second run with timing), and baselines measured in the same process: the generic
(uncompiled) master, the direct in-process model (no FMU layer) and the do-nothing
``KimaFloor.fmu`` (the pythonfmu + fmpy floor).

Run:  python bench/bench_cosim.py [--t-end 4]
"""

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np                                              # noqa: E402

from solver import ModelConfig, Soil, Tire                      # noqa: E402
from solver.cosim import DirectTire, Excavator, FMUTire, MasterConfig, fmu_parameters, run   # noqa: E402
from solver.cosim.backends import OUTPUTS, find_fmu             # noqa: E402


def bench(label, tires, t_end, cfg):
    """Run twice: with per-tire timing (the shares) and without (the real-time factor)."""
    mech = Excavator(drive_torque=16000.0, t_drive=0.5, t_drive_ramp=1.0, t_steer=0.5 * t_end, t_steer_ramp=0.5)
    res = run(mech, tires, t_end, cfg)
    share = {w: s / res.wall for w, s in res.tire_time.items()}
    fast = run(mech, tires, t_end, cfg.replace(timing=False))
    per_step = fast.wall / fast.meta["steps"]
    print(f"{label:44s} x{fast.real_time_factor:5.2f} real time ({per_step * 1e6:5.1f} us/step); "
          f"per-FMU share " + ", ".join(f"{w} {100 * v:4.1f}%" for w, v in share.items())
          + f"; master {100 * (1 - sum(share.values())):4.1f}%")
    return fast


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--t-end", type=float, default=4.0)
    args = ap.parse_args(argv)
    tire, soil = Tire.bridgestone_10_00_20(), Soil.upland_sandy_loam()
    fmu = find_fmu(build=True)
    cfg = MasterConfig(macro_step=1e-3, jacobian="full", jacobian_interval=20, record_every=10)
    cfg_fixed = cfg.replace(jacobian="fixed", fixed_jacobian=(-3e6, -3e6, -2e5, -1e7))
    print(f"excavator, 4 tires, macro step 1 ms, t_end {args.t_end} s (target: >= 20x real time)")
    results = {}
    for mode in ("deformable", "rigid", "mf"):
        try:
            params = fmu_parameters(tire, soil, mode, True)
            tires = [FMUTire(fmu, params, name=w) for w in ("FL", "FR", "RL", "RR")]
        except Exception as exc:  # the MF table may not be in this build
            print(f"{mode} FMU: not run ({exc})")
            continue
        run(Excavator(), tires, 0.2, cfg)          # warm-up (numba cache load)
        if mode != "mf":
            results[mode + "_fd20"] = bench(f"KIMA {mode} FMU, FD Jacobian every 20 steps", tires,
                                            args.t_end, cfg)
            results[mode + "_fd200"] = bench(f"KIMA {mode} FMU, FD Jacobian every 200 steps", tires,
                                             args.t_end, cfg.replace(jacobian_interval=200))
        results[mode + "_fixed"] = bench(f"{'MF-table' if mode == 'mf' else 'KIMA ' + mode} FMU, "
                                         "fixed Jacobian", tires, args.t_end, cfg_fixed)
        if mode == "deformable":
            results["generic"] = bench("KIMA deformable FMU, fixed J, generic master", tires, args.t_end,
                                       cfg_fixed.replace(compiled=False))
        for t in tires:
            t.close()
    direct = [DirectTire(tire, soil, ModelConfig(mode="deformable"), name=w) for w in ("FL", "FR", "RL", "RR")]
    results["direct"] = bench("direct TireModel (no FMU), fixed Jacobian", direct, args.t_end, cfg_fixed)
    floor = Path(fmu).with_name("KimaFloor.fmu")
    try:
        if not floor.is_file():
            from solver.fmu_support import build_floor

            floor = build_floor(Path(fmu).parent)
        ft = [FMUTire(floor, {}, name=w) for w in ("FL", "FR", "RL", "RR")]
        U, Y = np.zeros((4, 6)), np.zeros((4, len(OUTPUTS)))
        U[:, 1] = 1.0
        fs = [t.stepper(U[i], Y[i], 1e-3) for i, t in enumerate(ft)]
        t0 = time.perf_counter()
        for f in fs:
            for _ in range(2000):
                f(0.0, False)
        per = (time.perf_counter() - t0) / 8000
        print(f"floor: one step of the do-nothing pythonfmu FMU (same hot path) = {per * 1e6:.1f} us "
              f"-> 4 instances alone cap the real-time factor at x{1e-3 / (4 * per):.1f}")
        for t in ft:
            t.close()
    except Exception as exc:
        print(f"floor FMU: not run ({exc})")
    r = results["deformable_fixed"]
    print(f"ratio KIMA-FMU / direct wall time: {r.wall / results['direct'].wall:.2f}; "
          f"compiled / generic master: {r.wall / results['generic'].wall:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
