"""Benchmark of the deformable-deformable contact and the tire on FE soil (docs/fe_contact.md,
docs/fe_rolling.md).

Run from the repository root:

* ``python bench/bench_fe_tiresoil.py`` -- the cost of one ``SurfaceContact.apply`` (two passes,
  search every 10 calls) of the 3-D tire's outer surface against the soil strip's top, interleaved
  in one process with the baseline: one ``RigidContact.apply`` of the rigid wheel on the same soil
  nodes, after a warm-up call of each (the kernels' loading from numba's cache). Prints CPU time
  per call of both and their ratio.
* ``--subcycle`` -- the subcycled calibrated tire (docs/fe_rolling.md "Subcycling the tire"):
  interleaved in one process, the same deformable-tire model (34 kN, 500 kPa, test-field soil,
  ``--mesh``, inflation phase plus 6 ms) run with one global step at the tire's calibrated
  mass-scaling step (1e-5 s: the baseline) and with the soil at 2.2e-4 s and the tire subcycled
  (22 substeps); prints the CPU time of both, their ratio and the forces at the end. Then one short
  towed run with subcycling (``--travel``, load and speed ramps 0.05 s each) projected to 1 m of
  travel (CPU per simulated second of the rolling phase times 4 s plus the ramps).
* ``--sinking`` adds the 3-D static sinking campaign (Table 5.10 on the chapter-5 soil, ch. 6.4.1 on
  the test-field soil; about 4 CPU min) and prints its tables; ``--towed`` the four towed tests
  with the deformable tire (about 30 CPU min); both write CSV and PNG to ``--out``.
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


def _say(msg):
    print(msg, file=sys.stderr, flush=True)


def contact_cost(calls=400):
    from solver.fe.contact import RigidBody, RigidContact, Wheel
    from solver.fe.explicit import FEModel
    from solver.fe.material import wave_modulus
    from solver.fe.rolling import _soil, rolling_mesh
    from solver.fe.tire import tire_mesh
    from solver.fe.tiresoil import append_tire, tire_soil_contact
    mat = _soil("test_field", "file")
    msh = rolling_mesh(0.5, plane_strain=False, preset="coarse")
    tm = tire_mesh("3d", half_ring=False, half_width=True, inflation=500e3)
    R = tm.geometry.outer_radius
    ts = append_tire(msh, [mat], tm, (0.0, 0.0, R - 0.03))       # 30 mm into the soil: contact
    model = FEModel(ts.mesh, ts.materials)
    surf = tire_soil_contact(model)
    top = msh.node_sets["zmax"]
    M = float(wave_modulus(np.ascontiguousarray(mat.props)))
    wheel = RigidBody("wheel", Wheel(R, 0.28), (0.0, 0.0, R - 0.03))
    rigid = RigidContact.from_mesh([wheel], ts.mesh.X, ts.mesh.conn, top, M)
    x = ts.mesh.X.copy()
    v = np.zeros_like(x)
    v[ts.offset:, 0] = 0.25
    f = np.zeros_like(x)
    dt = 7e-5
    surf.apply(0.0, dt, x, v, f)             # warm-up: load the compiled kernels
    rigid.apply(0.0, dt, x, v, f)
    t_s = t_r = 0.0
    for k in range(calls):                   # interleaved: the same load on both
        t = (k + 1) * dt
        x[ts.offset:, 0] += 0.25 * dt
        c0 = time.process_time()
        surf.apply(t, dt, x, v, f)
        t_s += time.process_time() - c0
        c0 = time.process_time()
        rigid.apply(t, dt, x, v, f)
        t_r += time.process_time() - c0
    return dict(calls=calls, surface_ms=1e3 * t_s / calls, rigid_ms=1e3 * t_r / calls, ratio=t_s / t_r,
                n_contact=surf.n_contact, searches=surf.searches, elements=ts.mesh.n_elements,
                slaves=[int(p.slaves.size) for p in surf.passes])


def subcycle_cost(mesh="tiny"):
    """CPU time of the deformable-tire model with one global step (the tire's calibrated 1e-5 s)
    against the subcycled run (soil 2.2e-4 s, tire 22 x 1e-5 s), in one process."""
    from solver.fe.rolling import roll
    kw = dict(soil="test_field", load=34e3, slip=None, plane_strain=False, deformable=True, inflation=500e3,
              mesh=mesh, travel=0.0015, load_time=0.001, ramp_time=0.001, progress=False)
    out = {}
    for name, extra in (("global_1e-5", dict(mass_scaling_dt=1e-5)),
                        ("subcycled_2.2e-4_x22", dict(mass_scaling_dt=2.2e-4, subcycle="auto", tire_dt=1e-5))):
        _say(f"  {name} ...")
        c0 = time.process_time()
        r = roll(name=name, **kw, **extra)
        cpu = time.process_time() - c0
        out[name] = dict(cpu_s=cpu, steps=r.params["n_steps"], substeps=r.params["substeps"],
                         t_s=float(r.history["time_s"][-1]), Fz_N=float(r.history["Fz_N"][-1]),
                         sinkage_m=float(r.history["sinkage_m"][-1]),
                         balance=r.params["energy_balance_error"])
    a, b = out["global_1e-5"], out["subcycled_2.2e-4_x22"]
    out["cpu_ratio_global_over_subcycled"] = a["cpu_s"] / b["cpu_s"]
    return out


def towed_projection(mesh="coarse", travel=0.02):
    """One short subcycled towed run; its CPU time per simulated second projected to 1 m."""
    from solver.fe.rolling import roll
    lt = rt = 0.05
    c0 = time.process_time()
    r = roll(soil="test_field", load=34e3, slip=None, plane_strain=False, deformable=True, inflation=500e3,
             mesh=mesh, travel=travel, load_time=lt, ramp_time=rt, mass_scaling_dt=2.2e-4, subcycle="auto",
             tire_dt=1e-5, progress=True, name="bench_towed")
    cpu = time.process_time() - c0
    t_run = float(r.history["time_s"][-1])
    t_1m = 0.07 + 0.2 + 0.15 + 1.0 / 0.25          # the towed tests' ramps and 1 m at 0.25 m/s
    return dict(mesh=mesh, n_elements=r.n_elements, travel_m=travel, t_sim_s=t_run, cpu_s=cpu,
                steps=r.params["n_steps"], substeps=r.params["substeps"],
                cpu_per_sim_s=cpu / t_run, projected_1m_cpu_min=cpu / t_run * t_1m / 60.0,
                load_average=os.getloadavg()[0])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--calls", type=int, default=400)
    ap.add_argument("--sinking", action="store_true")
    ap.add_argument("--towed", action="store_true")
    ap.add_argument("--out", default="bench_out/fe_tiresoil")
    ap.add_argument("--subcycle", action="store_true")
    ap.add_argument("--mesh", default="coarse", choices=("tiny", "coarse", "default"))
    ap.add_argument("--travel", type=float, default=0.02)
    a = ap.parse_args(argv)
    if a.subcycle:
        _say(f"load average {os.getloadavg()[0]:.1f}: one global step against the subcycled tire (tiny mesh) ...")
        print(json.dumps(subcycle_cost("tiny"), indent=1))
        _say(f"a short subcycled towed run on the {a.mesh} mesh ...")
        print(json.dumps(towed_projection(a.mesh, a.travel), indent=1))
        return
    _say(f"load average {os.getloadavg()[0]:.1f}: timing SurfaceContact against RigidContact ...")
    res = contact_cost(a.calls)
    print(json.dumps(res, indent=1))
    if a.sinking:
        from solver.fe.tiresoil import sinking_campaign
        _say("3-D static sinking campaign ...")
        r = sinking_campaign(a.out)
        for row in r["rows_table"] + r["rows_field"]:
            print(json.dumps(row))
    if a.towed:
        from solver.fe.tiresoil import towed_test, towed_tests_table
        rows = []
        for ld, p in ((34e3, 500e3), (41e3, 500e3), (34e3, 700e3), (41e3, 700e3)):
            _say(f"towed test {ld / 1e3:.0f} kN, {p / 1e3:.0f} kPa ...")
            rows.append(towed_test(ld, p, a.out))
            print(json.dumps(rows[-1]))
        towed_tests_table(rows, a.out)


if __name__ == "__main__":
    main()
