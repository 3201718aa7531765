"""Benchmark of the FE rolling runs (docs/fe_rolling.md, "Measured").

Cases (each prints wall time, steps, element updates per second and the ratio to the
baseline, the tiny mass-scaled slab run made first in the same process):

1. plane-strain slip run, default mesh, chapter-5 soil, 34 kN, slip 0.2, 1 m at 0.25 m/s;
2. 3-D towed run, default mesh: a short run (``--short`` m of travel) and its projection to
   1 m from the measured wall time per step;
3. the 34 kN towed test (seed ch. 6.4.2) on the test-field soil, plane strain, default mesh,
   against the measurement (6.23 kN, 27.5 mm) and the seed's FE (6.38 kN, 28.3 mm).

    python bench/bench_fe_rolling.py [--cases 1 2 3] [--short 0.02] [--mesh default|coarse] [--out DIR]
"""

import argparse
import csv
import json
import time
from pathlib import Path

from solver.fe.rolling import roll


def _measured():
    path = Path(__file__).resolve().parents[1] / "solver" / "data" / "measured_rolling_tests.csv"
    with open(path) as fh:
        rows = list(csv.DictReader(ln for ln in fh if not ln.startswith("#")))
    return next(r for r in rows if r["load_kN"] == "34" and r["inflation_kPa"] == "500")


def _line(name, r, base, extra=""):
    steps = r.params.get("n_steps", 0)
    print(f"{name}: wall {r.wall_s:.1f} s, {r.n_elements} elements, ratio to baseline {r.wall_s / base:.1f}; "
          f"status {r.status}, Fx {r.steady['Fx_N'] / 1e3:.2f} kN, Fz {r.steady['Fz_N'] / 1e3:.2f} kN, sinkage "
          f"{r.steady['sinkage_m'] * 1e3:.1f} mm, rut {r.rut_depth_m * 1e3:.1f} mm {extra}", flush=True)
    return dict(wall_s=r.wall_s, n_elements=r.n_elements, status=r.status, steady=r.steady,
                rut_depth_m=r.rut_depth_m, steps=steps)


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--cases", type=int, nargs="*", default=[1, 2, 3])
    ap.add_argument("--short", type=float, default=0.02, help="travel of the short 3-D run [m]")
    ap.add_argument("--out", default="bench_fe_rolling_out")
    ap.add_argument("--mesh", default="default", help="mesh preset of cases 1 and 3 (default, coarse)")
    a = ap.parse_args(argv)
    out = Path(a.out)
    rep = {}
    t0 = time.perf_counter()
    b = roll(soil="chapter5", load=34e3, slip=0.2, travel=0.25, mesh="tiny", mass_scaling_dt=4e-4, progress=False)
    base = b.wall_s
    rep["baseline"] = _line("baseline (tiny slab, mass scaled, 0.25 m)", b, base)
    if 1 in a.cases:
        r = roll(soil="chapter5", load=34e3, slip=0.2, travel=1.0, mesh=a.mesh, plane_strain=True,
                 out=out, name="ps_slip0.2")
        rep["plane_strain_slip"] = _line(f"plane-strain slip 0.2, {a.mesh} mesh, 1 m", r, base)
    if 2 in a.cases:
        r = roll(soil="chapter5", load=34e3, slip=None, travel=a.short, mesh="default", plane_strain=False,
                 load_time=0.1, ramp_time=0.05, out=out, name="3d_towed_short", window=0.5 * a.short)
        t_short = 0.1 + 0.05 + a.short / 0.25
        t_full = 0.25 + 0.2 + 1.0 / 0.25
        proj = r.wall_s * t_full / t_short
        rep["3d_towed_short"] = _line(f"3-D towed, default mesh, {a.short} m", r, base,
                                      f"-> projected 1 m run: {proj / 60:.1f} min")
        rep["3d_towed_short"]["projected_1m_s"] = proj
    if 3 in a.cases:
        m = _measured()
        r = roll(soil="test_field", flow="associated", load=34e3, slip=None, travel=1.0, mesh=a.mesh,
                 plane_strain=True, inflation=500e3, out=out, name="test_field_34kN_towed")
        rep["test_field_34kN"] = _line(f"test-field 34 kN towed (associated flow), plane strain, {a.mesh}", r, base,
                                       f"| measured {m['Fx_measured_kN']} kN, {m['rut_depth_measured_mm']} mm; seed FE "
                                       f"{m['Fx_fe_kN']} kN, {m['rut_depth_fe_mm']} mm")
    out.mkdir(parents=True, exist_ok=True)
    (out / "bench_fe_rolling.json").write_text(json.dumps(rep, indent=1, default=float))
    print(f"total {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
