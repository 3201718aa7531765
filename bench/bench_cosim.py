"""Benchmark of the co-simulation master: excavator at a 1 ms macro step, four tire FMU instances.

Prints the real-time factor (simulated / wall time; target >= 20) for KIMA deformable mode and MF
mode (mode 2, if the FMU has an MF table), the per-FMU share of the wall time, and two baselines
measured in the same process: the same master over the do-nothing ``KimaFloor.fmu`` (pythonfmu +
fmpy floor) and over the direct in-process model (no FMU layer).

Run:  python bench/bench_cosim.py [--t-end 4]
"""

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from solver import ModelConfig, Soil, Tire                      # noqa: E402
from solver.cosim import DirectTire, Excavator, FMUTire, MasterConfig, fmu_parameters, run   # noqa: E402
from solver.cosim.backends import find_fmu                      # noqa: E402


def bench(label, tires, t_end, cfg):
    mech = Excavator(drive_torque=16000.0, t_drive=0.5, t_drive_ramp=1.0, t_steer=0.5 * t_end, t_steer_ramp=0.5)
    res = run(mech, tires, t_end, cfg)
    share = {w: s / res.wall for w, s in res.tire_time.items()}
    print(f"{label:34s} wall {res.wall:6.2f} s for {t_end:.1f} s  -> x{res.real_time_factor:5.2f} real time; "
          f"per-FMU share " + ", ".join(f"{w} {100 * v:4.1f}%" for w, v in share.items())
          + f"; master {100 * (1 - sum(share.values())):4.1f}%")
    return res


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--t-end", type=float, default=4.0)
    args = ap.parse_args(argv)
    tire, soil = Tire.bridgestone_10_00_20(), Soil.upland_sandy_loam()
    fmu = find_fmu(build=True)
    cfg = MasterConfig(macro_step=1e-3, jacobian="full", jacobian_interval=20, record_every=10)
    cfg_nojac = cfg.replace(jacobian="fixed", fixed_jacobian=(-3e6, -3e6, -2e5, -1e7))
    print(f"excavator, 4 tires, macro step 1 ms, t_end {args.t_end} s (target: >= 20x real time)")
    results = {}
    params = fmu_parameters(tire, soil, "deformable", True)
    tires = [FMUTire(fmu, params, name=w) for w in ("FL", "FR", "RL", "RR")]
    bench("KIMA FMU, warm-up", tires, 0.2, cfg)
    results["fmu"] = bench("KIMA deformable FMU (FD Jacobian)", tires, args.t_end, cfg)
    results["fmu_fixed"] = bench("KIMA deformable FMU (fixed Jacobian)", tires, args.t_end, cfg_nojac)
    for t in tires:
        t.close()
    try:
        p2 = fmu_parameters(tire, soil, "mf", True)
        tires = [FMUTire(fmu, p2, name=w) for w in ("FL", "FR", "RL", "RR")]
        results["mf"] = bench("MF-table FMU (mode 2)", tires, args.t_end, cfg_nojac)
        for t in tires:
            t.close()
    except Exception as exc:  # the MF table may not be in this build yet
        print(f"MF-table FMU (mode 2): not run ({exc})")
    direct = [DirectTire(tire, soil, ModelConfig(mode="deformable"), name=w) for w in ("FL", "FR", "RL", "RR")]
    results["direct"] = bench("direct TireModel (no FMU)", direct, args.t_end, cfg_nojac)
    floor = Path(fmu).with_name("KimaFloor.fmu")
    try:
        if not floor.is_file():
            from solver.fmu_support import build_floor

            floor = build_floor(Path(fmu).parent)
        ft = [FMUTire(floor, {}, name=w) for w in ("FL", "FR", "RL", "RR")]
        t0 = time.perf_counter()
        for t in ft:
            for _ in range(1000):
                t.step(0.0, [0.0, 1.0, 0.0, 0.0, 0.0, 0.0], 1e-3)
        per = (time.perf_counter() - t0) / 4000
        print(f"floor: one fmpy step of the do-nothing pythonfmu FMU = {per * 1e6:.1f} us "
              f"-> 4 instances alone cap the real-time factor at x{1e-3 / (4 * per):.1f}")
        for t in ft:
            t.close()
    except Exception as exc:
        print(f"floor FMU: not run ({exc})")
    r = results["fmu_fixed"]
    print(f"ratio KIMA-FMU / direct wall time: {r.wall / results['direct'].wall:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
