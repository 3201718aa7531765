"""Benchmark of the FE rolling runs (docs/fe_rolling.md, "Run times").

Each case prints wall time, CPU time, steps, element updates per second, the load average
and the ratio to the baseline (the tiny mass-scaled slab run made first in the same process):

1. plane-strain slip run: chapter-5 soil, 34 kN, slip 0.2, 1 m at 0.25 m/s (``--mesh``,
   ``--ms`` the mass-scaling target step; ``none`` for the unscaled run);
2. 3-D towed run (half strip), ``--mesh3d``: a short run of ``--short`` m and its projection
   to 1 m from the measured wall time per simulated second (``--full-run`` runs the 1 m);
3. the four towed tests (seed ch. 6.4.2) on the test-field soil, rigid wheel (see
   ``docs/fe_rolling.md``): against the measured values and the seed's FE;
4. the mass-scaling study: case 1 on the coarse slab at the targets of ``--ms-study``;
5. variable mass scaling (docs/fe.md "Variable mass scaling"), interleaved in one process at the
   soil target 2.2e-4 s: the rigid wheel towed on the test-field soil (3-D half strip, coarse mesh,
   ``--vm-travel`` m) without rescaling (the baseline), rescaled every ``--vm-interval`` steps at the
   default cap (factor 40) and without a cap; then the deformable tire's tiny-mesh towed run
   (subcycled calibrated tire, :data:`~solver.fe.tiresoil.TOWED_DEFAULTS`, ``--vm-towed-travel`` m)
   without and with rescaling (no cap). Prints steps, CPU, the step, the soil's factors and added
   mass, Fx and sinkage and their differences to the baseline; writes ``variable_mass.png``
   (the step over time of every run).

    python bench/bench_fe_rolling.py [--cases 1 2 3 4 5] [--mesh coarse] [--ms 2.2e-4] [--short 0.05] [--out DIR]
"""

import argparse
import json
import os
import time
from pathlib import Path

from solver.fe.rolling import roll


def _ms(s):
    return None if s in (None, "none") else float(s)


def _line(name, r, base, extra=""):
    p = r.params
    print(f"{name}: wall {r.wall_s:.1f} s, cpu {p['cpu_s']:.1f} s, {r.n_elements} elements, {p['n_steps']} steps "
          f"(dt {p['dt_s']:.2e} s, mass factor {p['mass_scale_factor']:.3g}), {p['element_steps_per_s']:.3g} "
          f"element-steps/s, load avg {os.getloadavg()[0]:.1f}, ratio to baseline {r.wall_s / base:.1f}; status "
          f"{r.status}, Fx {r.steady['Fx_N'] / 1e3:.3f} kN, Fz {r.steady['Fz_N'] / 1e3:.2f} kN, My "
          f"{r.steady['My_Nm'] / 1e3:.3f} kN m, sinkage {r.steady['sinkage_m'] * 1e3:.1f} mm, rut "
          f"{r.rut_depth_m * 1e3:.1f} mm, KE/IE {p['kinetic_to_internal']:.2e} {extra}", flush=True)
    return dict(wall_s=r.wall_s, cpu_s=p["cpu_s"], n_elements=r.n_elements, status=r.status, steady=r.steady,
                rut_depth_m=r.rut_depth_m, steps=p["n_steps"], dt_s=p["dt_s"], mass_scale_factor=p["mass_scale_factor"],
                element_steps_per_s=p["element_steps_per_s"], kinetic_to_internal=p["kinetic_to_internal"],
                load_avg=os.getloadavg()[0])


def variable_mass(out, travel=0.1, interval=10, towed_travel=0.005):
    """Case 5: the runs without and with variable mass scaling, in one process (CPU times)."""
    import math

    import numpy as np

    import solver.fe.rolling as rolling
    from solver.fe.tiresoil import TOWED_DEFAULTS
    runs = {}
    real = rolling.run

    def capture(model, settings):             # the engine's result, for its step history
        runs["last"] = real(model, settings)
        return runs["last"]

    rolling.run = capture
    rigid = dict(soil="test_field", load=34e3, slip=None, plane_strain=False, mesh="coarse", travel=travel,
                 mass_scaling_dt=2.2e-4, progress=False)
    towed = dict(TOWED_DEFAULTS, travel=towed_travel)
    towed.update(soil="test_field", load=34e3, slip=None, plane_strain=False, deformable=True, inflation=500e3,
                 progress=False)
    cases = [("rigid, off", rigid, {}), ("rigid, rescaled, cap 40", rigid, dict(mass_rescale_interval=interval)),
             ("rigid, rescaled, no cap", rigid, dict(mass_rescale_interval=interval, mass_scale_max=math.inf)),
             ("towed tire, off", towed, {}),
             ("towed tire, rescaled, no cap", towed, dict(mass_rescale_interval=interval, mass_scale_max=math.inf))]
    rep, curves = {}, {}
    try:
        for name, kw, extra in cases:
            r = roll(name=name.replace(", ", "_").replace(" ", "_"), **kw, **extra)
            fe = runs["last"]
            p = r.params
            e0 = fe.mass_rescale_factor
            row = dict(steps=p["n_steps"], substeps=p["substeps"], cpu_s=p["cpu_s"], dt_mean_s=p["dt_s"],
                       dt_min_s=p["dt_min_s"], Fx_N=r.steady["Fx_N"], sinkage_m=r.steady["sinkage_m"],
                       soil_factor=None if e0 is None else e0, balance=p["energy_balance_error"],
                       soil_added=None if e0 is None else fe.mass_rescale_added_fraction,
                       events=fe.mass_rescale_events, rescaled=fe.mass_rescaled_elements,
                       capped=fe.mass_rescale_capped, mass_scaling_J=fe.energies.get("mass_scaling", 0.0))
            ref = rep.get(name.split(",")[0] + ", off", row)
            row.update(Fx_vs_off=row["Fx_N"] / ref["Fx_N"] - 1.0,
                       sinkage_vs_off_mm=1e3 * (row["sinkage_m"] - ref["sinkage_m"]),
                       cpu_vs_off=row["cpu_s"] / ref["cpu_s"], steps_vs_off=row["steps"] / ref["steps"])
            fac = "" if e0 is None else (f", soil factor {e0[0]:.1f} -> {e0[1]:.1f}, added mass "
                                         f"{row['soil_added'][0]:.2f} -> {row['soil_added'][1]:.2f}, {row['events']} "
                                         f"events, {row['rescaled']} elements raised, {row['capped']} capped")
            if "dt_main_bound_s" in fe.history:       # which part set the step (subcycled, rescaled)
                row.update(dt_main_bound_end_s=float(fe.history["dt_main_bound_s"][-1]),
                           dt_tail_bound_end_s=float(fe.history["dt_tail_bound_s"][-1]))
                fac += (f", at the end the soil's bound {row['dt_main_bound_end_s']:.3e} s, N x the tire's "
                        f"{row['dt_tail_bound_end_s']:.3e} s")
            rep[name] = row
            curves[name] = (np.asarray(fe.history["time_s"]), np.asarray(fe.history["dt_s"]))
            print(f"{name}: {row['steps']} steps ({row['substeps']} substeps), cpu {row['cpu_s']:.1f} s "
                  f"({row['cpu_vs_off']:.2f} x off), dt mean {row['dt_mean_s']:.3e} s min {row['dt_min_s']:.3e} s, "
                  f"Fx {row['Fx_N']:.0f} N ({100 * row['Fx_vs_off']:+.2f} %), sinkage "
                  f"{1e3 * row['sinkage_m']:.2f} mm ({row['sinkage_vs_off_mm']:+.3f} mm){fac}, balance "
                  f"{row['balance']:.1e}", flush=True)
    finally:
        rolling.run = real
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(8, 4.5))
    for name, (t, dt) in curves.items():
        keep = dt > 0.0
        off = "off" in name                   # drawn wide underneath: a rescaled run on top of it shows
        ax.plot(t[keep][:-2], 1e4 * dt[keep][:-2], label=name, lw=4.0 if off else 1.5, alpha=0.45 if off else 1.0)
    ax.axhline(2.2, color="k", lw=0.8, ls=":", label="target 2.2e-4 s")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("step dt of the soil [1e-4 s]")
    ax.set_title("Variable mass scaling: the soil's step in towed runs (34 kN, test-field soil)", fontsize=10)
    ax.legend(fontsize=8, loc="lower left")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(Path(out) / "variable_mass.png", dpi=110)
    plt.close(fig)
    return rep


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--cases", type=int, nargs="*", default=[1, 2])
    ap.add_argument("--mesh", default="coarse", help="mesh preset of cases 1 and 3")
    ap.add_argument("--mesh3d", default="default", help="mesh preset of case 2")
    ap.add_argument("--ms", default="2.2e-4",
                    help="mass-scaling target step [s] of cases 1-3 (none: unscaled; docs/fe_rolling.md: factor <= 40)")
    ap.add_argument("--ms-study", nargs="*", default=["none", "1e-4", "2e-4", "4e-4", "8e-4"])
    ap.add_argument("--short", type=float, default=0.05, help="travel of the short 3-D run [m]")
    ap.add_argument("--full-run", action="store_true", help="case 2: the whole 1 m run")
    ap.add_argument("--plane-strain3", action="store_true", help="case 3 on the plane-strain slab (default 3-D)")
    ap.add_argument("--flow", default="file", help="case 3 flow rule")
    ap.add_argument("--vm-travel", type=float, default=0.1, help="case 5: travel of the rigid-wheel runs [m]")
    ap.add_argument("--vm-towed-travel", type=float, default=0.005, help="case 5: travel of the tire runs [m]")
    ap.add_argument("--vm-interval", type=int, default=10, help="case 5: steps between rescaling events")
    ap.add_argument("--out", default="bench_fe_rolling_out")
    a = ap.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    rep = {}
    t0 = time.perf_counter()
    b = roll(soil="chapter5", load=34e3, slip=0.2, travel=0.25, mesh="tiny", mass_scaling_dt=4e-4, progress=False)
    base = b.wall_s
    rep["baseline"] = _line("baseline (tiny slab, mass scaled, 0.25 m)", b, base)
    ms = _ms(a.ms)
    if 1 in a.cases:
        r = roll(soil="chapter5", load=34e3, slip=0.2, travel=1.0, mesh=a.mesh, plane_strain=True,
                 mass_scaling_dt=ms, out=out, name=f"ps_slip0.2_{a.mesh}_{a.ms}")
        rep["plane_strain_slip"] = _line(f"plane-strain slip 0.2, {a.mesh} mesh, mass scaling {a.ms}, 1 m", r, base)
    if 2 in a.cases:
        travel = 1.0 if a.full_run else a.short
        lt, rt = (0.25, 0.2) if a.full_run else (0.1, 0.05)
        r = roll(soil="chapter5", load=34e3, slip=None, travel=travel, mesh=a.mesh3d, plane_strain=False,
                 load_time=lt, ramp_time=rt, mass_scaling_dt=ms, out=out, name=f"3d_towed_{a.mesh3d}_{a.ms}_{travel}",
                 window=min(0.4, 0.5 * travel))
        from solver.fe.rolling import rolling_mesh

        t_run = lt + rt + travel / 0.25
        # the 1 m run: (0.45 + 4) s simulated on the 1 m mesh, at the measured time per element step
        ne_1m = rolling_mesh(1.0, False, a.mesh3d).n_elements
        k = (0.25 + 0.2 + 1.0 / 0.25) / t_run * ne_1m / r.n_elements
        proj, proj_cpu = r.wall_s * k, r.params["cpu_s"] * k
        rep["3d_towed"] = _line(f"3-D towed, {a.mesh3d} mesh, mass scaling {a.ms}, {travel} m", r, base,
                                f"-> 1 m run ({ne_1m} elements): wall {proj / 60:.1f} min, CPU {proj_cpu / 60:.1f} min")
        rep["3d_towed"].update(projected_1m_s=proj, projected_1m_cpu_s=proj_cpu, n_elements_1m=ne_1m)
    if 3 in a.cases:
        from solver.fe.campaigns import rolling_tests
        rep["rolling_tests"] = rolling_tests(out / "rolling_tests", mesh=a.mesh, plane_strain=a.plane_strain3,
                                             mass_scaling_dt=ms, flow=a.flow)
    if 4 in a.cases:
        rep["mass_scaling"] = {}
        for m in a.ms_study:
            r = roll(soil="chapter5", load=34e3, slip=0.2, travel=1.0, mesh="coarse", plane_strain=True,
                     mass_scaling_dt=_ms(m), progress=False, out=out, name=f"ms_study_{m}")
            rep["mass_scaling"][m] = _line(f"mass scaling {m}, coarse slab, slip 0.2, 1 m", r, base)
    if 5 in a.cases:
        rep["variable_mass"] = variable_mass(out, a.vm_travel, a.vm_interval, a.vm_towed_travel)
    (out / "bench_fe_rolling.json").write_text(json.dumps(rep, indent=1, default=float))
    print(f"total {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
