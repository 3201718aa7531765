"""Benchmark: one 3-D towed rolling run of the calibrated tire, 1 m of travel, default mesh (issue target
<= 20 min on this machine), with the baseline in the same process.

    python bench/bench_fe_towed_1m.py [--soil test_field_mc] [--load 34e3] [--inflation 500e3]
                                      [--threads 2] [--mesh default] [--travel 1.0] [--short 0.02]
                                      [--mass-rescale-interval N [--mass-scale-max F]]
                                      [--tire-ring default|uniform|travel] [--overlap]
                                      [--tread-penalty-floor stable|PA_PER_M] --out DIR

The baseline is a short run of the same model (``--short`` m of travel after the same ramps) on one
thread; the full run follows with ``--threads``. Printed: steps, substeps, CPU (all threads of this
process) and wall time of each, the load average sampled every 30 s during the full run, the full
run's wall time against the target and its wall time per simulated second against the baseline's.
"""

import argparse
import json
import os
import sys
import threading
import time
from pathlib import Path

TARGET_MIN = 20.0


def _say(msg):
    print(msg, file=sys.stderr, flush=True)


def _timed(fn):
    c0, w0 = time.process_time(), time.perf_counter()
    out = fn()
    return out, time.process_time() - c0, time.perf_counter() - w0


def _load_sampler(samples, stop, every=30.0):
    while not stop.wait(every):
        samples.append(os.getloadavg()[0])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--soil", default="test_field_mc", help="FE soil of the run (default test_field_mc)")
    ap.add_argument("--load", type=float, default=34e3, help="wheel load [N]")
    ap.add_argument("--inflation", type=float, default=500e3, help="gauge pressure [Pa]")
    ap.add_argument("--threads", type=int, default=2, help="threads of the full run's soil passes")
    ap.add_argument("--mesh", default="default", choices=("tiny", "coarse", "default"))
    ap.add_argument("--travel", type=float, default=1.0, help="travel of the full run [m]")
    ap.add_argument("--short", type=float, default=0.02, help="travel of the one-thread baseline run [m]; 0: none")
    ap.add_argument("--mass-rescale-interval", type=int, default=None, metavar="N",
                    help="variable mass scaling of the soil every N steps in the full run (default off)")
    ap.add_argument("--mass-scale-max", type=float, default=None, metavar="F", help="its per-element cap")
    ap.add_argument("--tire-ring", choices=("default", "uniform", "travel"), default="default",
                    help="the tire ring: default (4 deg within 32 deg of the initial bottom, 15 deg elsewhere), "
                         "uniform (4 deg all around) or travel (4 deg over the run's rotation)")
    ap.add_argument("--overlap", action="store_true",
                    help="the full run: the soil's element pass on a second thread while the tire substeps")
    ap.add_argument("--tread-penalty-floor", default=None, metavar="stable|PA_PER_M",
                    help="both runs: the tread-soil penalty's floor (roll's tread_penalty_floor; default none)")
    ap.add_argument("--out", required=True, help="output folder (histories, PNGs, bench.json)")
    a = ap.parse_args(argv)
    import math
    from solver.fe.tiresoil import ROLL_INFLATE, TOWED_DEFAULTS, towed_test, travel_rotation
    from solver.model import Tire
    # the travel ring of the full run for both runs (the baseline's own travel would give a smaller one)
    ring = dict(default={}, uniform=dict(tire_d_theta=math.radians(4.0)),
                travel=dict(tire_fine_ahead=travel_rotation(a.travel, 0.25, TOWED_DEFAULTS["ramp_time"],
                                                            Tire.bridgestone_10_00_20().r)))[a.tire_ring]
    over = dict(overlap=True) if a.overlap else {}         # the full run only: the baseline is one thread
    setup = dict(ring)                                       # both runs: the ring and the penalty floor
    if a.tread_penalty_floor is not None:
        setup["tread_penalty_floor"] = a.tread_penalty_floor if a.tread_penalty_floor == "stable" \
            else float(a.tread_penalty_floor)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)

    def sim_s(travel):          # simulated time [s]: inflation, load and speed ramps, travel at 0.25 m/s
        return sum(ROLL_INFLATE) + TOWED_DEFAULTS["load_time"] + TOWED_DEFAULTS["ramp_time"] + travel / 0.25
    res = dict(soil=a.soil, load_N=a.load, inflation_Pa=a.inflation, mesh=a.mesh, tire_ring=a.tire_ring,
               overlap=a.overlap, tread_penalty_floor=a.tread_penalty_floor, target_min=TARGET_MIN,
               cores=os.cpu_count(), load_average_before=os.getloadavg())
    if a.short > 0:
        _say(f"baseline: {a.short} m, one thread ({a.mesh} mesh, {a.soil}) ...")
        row, cpu, wall = _timed(lambda: towed_test(a.load, a.inflation, out / "short", mesh=a.mesh, travel=a.short,
                                                   soil=a.soil, threads=1, progress=False, **setup))
        res["baseline"] = dict(travel_m=a.short, steps=row["n_steps"], substeps=row["substeps"], cpu_s=cpu, wall_s=wall,
                               wall_s_per_simulated_s=wall / sim_s(a.short))
    _say(f"full run: {a.travel} m, {a.threads} thread(s) ({a.mesh} mesh, {a.soil}) ...")
    samples, stop = [], threading.Event()
    th = threading.Thread(target=_load_sampler, args=(samples, stop), daemon=True)
    th.start()
    try:
        rescale = {k: v for k, v in (("mass_rescale_interval", a.mass_rescale_interval),
                                     ("mass_scale_max", a.mass_scale_max)) if v is not None}
        res["rescale"] = rescale
        row, cpu, wall = _timed(lambda: towed_test(a.load, a.inflation, out, mesh=a.mesh, travel=a.travel, soil=a.soil,
                                                   threads=a.threads, progress=True, **rescale, **setup, **over))
    finally:
        stop.set()
    res["full"] = dict(travel_m=a.travel, threads=a.threads, steps=row["n_steps"], substeps=row["substeps"],
                       cpu_s=cpu, wall_s=wall, wall_min=wall / 60.0, met=wall / 60.0 <= TARGET_MIN,
                       load_average_samples=samples, Fx_N=row["Fx_fe_N"], rut_m=row["rut_fe_m"],
                       sinkage_m=row["sinkage_fe_m"], status=row["status"],
                       energy_balance_error=row["energy_balance_error"], wall_s_per_simulated_s=wall / sim_s(a.travel),
                       tread_penetration_max_m=row["tread_penetration_max_m"],
                       tread_contact_energy_error=row["tread_contact_energy_error"])
    if "baseline" in res:
        b, f = res["baseline"], res["full"]
        res["ratios"] = dict(full_wall_over_target=f["wall_min"] / TARGET_MIN,
                             baseline_over_full_wall_per_simulated_s=b["wall_s_per_simulated_s"]
                             / f["wall_s_per_simulated_s"],
                             baseline_projected_to_full_min=b["wall_s_per_simulated_s"] * sim_s(a.travel) / 60.0)
    (out / "bench.json").write_text(json.dumps(res, indent=1, default=str))
    print(json.dumps(res, indent=1, default=str))


if __name__ == "__main__":
    main()
