"""Benchmark of the reduced deformable FE tire (docs/fe_tire.md).

Run from the repository root:

* ``python bench/bench_fe_tire.py`` -- the rigid-plate load test of the plane-strain slab at
  500 and 700 kPa (the calibrated model; ``--kind 3d`` the calibrated 3-D quarter model with its
  cord layers, mass scaled to ``MASS_SCALING_3D``) and a
  baseline in the same process: the inflation alone of the same mesh (so the ratio of the two is
  independent of the machine's load). Prints wall and CPU time, the load average, element-steps
  per second and the comparison with the seed's Table 5.10 (deflection at 20-45 kN).
* ``--sinking`` adds the static sinking of the slab tire into the chapter-5 FE soil (500 kPa, to
  45 kN) and prints sinkage and deflection against the seed's Table 5.10 laws.
* ``--out DIR`` writes the runs' histories, fields and PNGs (default ``bench_out/fe_tire``);
  ``--quick`` shortens the runs (smoke test of the script).
"""

import argparse
import json
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from solver.fe.tire import (MASS_SCALING_3D, TireSpec, inflate, plate_test, plot_plate_test, seed_deflection,  # noqa: E402
                            seed_soil_sinkage, static_sinking, write_plate_test)


def _say(msg):
    print(msg, file=sys.stderr, flush=True)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--kind", choices=("slab", "3d"), default="slab")
    ap.add_argument("--inflation", type=float, nargs="+", default=[500e3, 700e3])
    ap.add_argument("--out", default="bench_out/fe_tire")
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--sinking", action="store_true", help="add the static sinking into FE soil (slab)")
    a = ap.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    load0 = os.getloadavg()[0]
    _say(f"baseline: inflation alone ({a.kind})")
    c0, w0 = time.process_time(), time.perf_counter()
    ms = MASS_SCALING_3D if a.kind == "3d" else None
    rb, tm, _, _ = inflate(500e3, a.kind, t_inflate=0.02 if a.quick else 0.04, t_settle=0.0 if a.quick else 0.03,
                           mass_scaling_dt=ms)
    base_cpu, base_wall = time.process_time() - c0, time.perf_counter() - w0
    base_rate = rb.n_steps * tm.mesh.n_elements / max(base_cpu, 1e-9)
    print(f"baseline inflation: {tm.mesh.n_elements} elements, {rb.n_steps} steps, wall {base_wall:.1f} s, "
          f"cpu {base_cpu:.1f} s ({base_rate:.3g} element-steps per CPU second)")
    rows, results = [], []
    for p in a.inflation:
        _say(f"plate test: {a.kind}, {p / 1e3:.0f} kPa")
        kw = dict(t_inflate=0.02, t_settle=0.0, t_load=0.05, travel=0.01) if a.quick else {}
        c0 = time.process_time()
        res = plate_test(p, kind=a.kind, out=str(out), name=f"tire_{a.kind}_{p / 1e3:.0f}kPa", mass_scaling_dt=ms, **kw)
        cpu = time.process_time() - c0
        write_plate_test(res, out / f"tire_{a.kind}_{p / 1e3:.0f}kPa_load_deflection.csv")
        results.append(res)
        n = res.tire.mesh.n_elements * res.fe.n_steps
        loads = [F for F in (20e3, 25e3, 30e3, 35e3, 40e3, 45e3) if F <= res.load_N.max()]
        cmp = [dict(load_kN=F / 1e3, deflection_mm=d * 1e3, seed_mm=s * 1e3, error_pct=100 * e)
               for F, d, s, e in res.compare_seed(loads)]
        row = dict(kind=a.kind, inflation_kPa=p / 1e3, elements=res.tire.mesh.n_elements, steps=res.fe.n_steps,
                   wall_s=res.wall_s, cpu_s=cpu, cpu_per_element_step_ns=1e9 * cpu / max(n, 1),
                   ratio_to_baseline_cpu=cpu / max(base_cpu, 1e-9), balance_error=res.energies["balance_error"],
                   inflation_growth_mm=res.inflation_growth_m * 1e3, table_5_10=cmp,
                   added_mass_fraction=res.fe.added_mass_fraction,
                   hourglass_share=res.energies["hourglass"] / max(res.energies["internal"], 1e-12))
        rows.append(row)
        print(f"{a.kind} {p / 1e3:.0f} kPa: {row['elements']} elements, {row['steps']} steps, wall {res.wall_s:.1f} s, "
              f"cpu {cpu:.1f} s ({row['cpu_per_element_step_ns']:.0f} ns CPU per element-step, "
              f"{row['ratio_to_baseline_cpu']:.2f} x the baseline), balance error {row['balance_error']:.1e}, "
              f"inflation growth {row['inflation_growth_mm']:.1f} mm, "
              f"added mass {100 * row['added_mass_fraction']:.0f} %, "
              f"hourglass {100 * row['hourglass_share']:.0f} % of the internal energy")
        ok = (res.load_N > 15e3) & (res.load_N < 45e3)
        if ok.any():
            q = res.load_N[ok] / np.maximum(res.contact_area_m2[ok], 1e-9)
            print(f"   load / contact area over 15-45 kN: median {np.median(q) / 1e6:.2f} MPa = "
                  f"{np.median(q) / p:.2f} p (seed ch. 6.2.2, centre line on steel: 2.2-2.8 p)")
        for c in cmp:
            print(f"   {c['load_kN']:5.1f} kN: deflection {c['deflection_mm']:6.2f} mm, seed {c['seed_mm']:6.2f} mm, "
                  f"{c['error_pct']:+6.1f} %")
    plot_plate_test(results, out / f"tire_{a.kind}_load_deflection.png")
    if a.kind == "3d" and not a.quick:
        # the previous 3-D model in the same process: one isotropic carcass layer (smeared cords),
        # the solid tread, no mass scaling (TireSpec(cords="smeared", tread_land_ratio=1))
        _say("previous 3-D model (smeared isotropic carcass, one layer), 500 kPa")
        c0 = time.process_time()
        old = plate_test(500e3, kind="3d", spec=TireSpec(cords="smeared", tread_land_ratio=1.0),
                         mesh_options=dict(carcass_layers=1))
        cpu = time.process_time() - c0
        loads = [F for F in (20e3, 30e3, 40e3) if F <= old.load_N.max()]
        print(f"previous 3-D model 500 kPa: {old.tire.mesh.n_elements} elements, {old.fe.n_steps} steps, "
              f"cpu {cpu:.1f} s "
              f"({cpu / max(rows[0]['cpu_s'], 1e-9):.2f} x the calibrated model's 500 kPa run), growth "
              f"{old.inflation_growth_m * 1e3:.1f} mm; Table 5.10: "
              + ", ".join(f"{F / 1e3:.0f} kN {100 * e:+.0f} %" for F, d, s_, e in old.compare_seed(loads)))
    if a.sinking:
        _say("static sinking: slab tire into the chapter-5 FE soil, 500 kPa")
        c0 = time.process_time()
        sk = static_sinking(500e3, load=20e3 if a.quick else 45e3, t_load=0.1 if a.quick else 0.4, out=str(out),
                            name="tire_sinking_500kPa")
        cpu = time.process_time() - c0
        print(f"static sinking: {sk.fe.n_steps} steps, wall {sk.wall_s:.1f} s, cpu {cpu:.1f} s, "
              f"{cpu / max(base_cpu, 1e-9):.2f} x the baseline, balance error {sk.energies['balance_error']:.1e}")
        for F in (10e3, 20e3, 30e3, 40e3):
            if F <= sk.load_N.max():
                z, d = sk.at(F)
                print(f"   {F / 1e3:5.1f} kN: sinkage {z * 1e3:6.2f} mm (seed {seed_soil_sinkage(F, 500e3) * 1e3:6.2f}), "
                      f"deflection {d * 1e3:6.2f} mm (seed {seed_deflection(F, 500e3) * 1e3:6.2f})")
    load1 = os.getloadavg()[0]
    print(f"load average {load0:.1f} at the start, {load1:.1f} at the end (2 cores)")
    (out / f"bench_fe_tire_{a.kind}.json").write_text(json.dumps(dict(baseline_cpu_s=base_cpu, runs=rows,
                                                                      loadavg=[load0, load1]), indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
