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
* ``--substeps`` -- the tire substep's CPU cost, the fused substep path (solver/fe/substep.py)
  against the NumPy path it replaced (``FUSED = False``, the baseline), interleaved in one process on
  the tiny model, with a bit-identity check of the two; the soil's CPU and wall time per element-step
  on the default 1 m mesh with one and two threads (interleaved; ``threads=2`` forces two whatever
  the load); and the 1 m towed run projected from both (docs/fe_rolling.md "Run times").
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


class _Clock:
    """CPU-time accumulators wrapped around methods (restored by :meth:`undo`)."""

    def __init__(self):
        self.t = {}
        self._undo = []
        self._depth = 0

    def wrap(self, owner, name, key):
        """Time ``owner.name`` into ``key``; a wrapped call inside another is not counted twice."""
        orig = getattr(owner, name)
        self.t.setdefault(key, 0.0)

        def timed(*a, **kw):
            if self._depth:
                return orig(*a, **kw)
            self._depth += 1
            c0 = time.process_time()
            try:
                return orig(*a, **kw)
            finally:
                self.t[key] += time.process_time() - c0
                self._depth -= 1
        setattr(owner, name, timed)
        self._undo.append((owner, name, orig))

    def undo(self):
        for owner, name, orig in reversed(self._undo):
            setattr(owner, name, orig)
        self._undo = []


#: The 1 m towed run the projections are for (docs/fe_rolling.md "Run times"): 4.42 s simulated
#: (inflation 0.07 s, load 0.15 s, speed 0.1 s, 1 m at 0.25 m/s) at the soil's 2.2e-4 s and the
#: tire's 22 substeps, on the default mesh of 1 m of travel.
ONE_METRE = dict(soil_steps=20_100, substeps=442_000, elements=64_372)


def substep_cost(mesh="tiny", reps=2):
    """CPU time per tire substep of the subcycled calibrated tire, the fused substep path against
    the NumPy path (the baseline, ``FUSED = False``), interleaved in one process on the same model
    (34 kN, 500 kPa, test-field soil, inflation plus a few ms of towing); also checks that the two
    give bit-identical engine histories and states."""
    import numpy as np
    import solver.fe.explicit as ex
    import solver.fe.rolling as rolling
    from solver.fe.contact import SurfaceContact
    from solver.fe.tire import RimTie
    kw = dict(soil="test_field", load=34e3, slip=None, plane_strain=False, deformable=True, inflation=500e3,
              mesh=mesh, travel=0.0015, load_time=0.001, ramp_time=0.001, progress=False,
              mass_scaling_dt=2.2e-4, subcycle="auto", tire_dt=1e-5)
    real_run = rolling.run
    got = {}
    cpu = {False: [], True: []}
    for rep in range(reps):
        for fused in (False, True):
            for cls in (SurfaceContact, RimTie, ex._Substepper):
                cls.FUSED = fused
            clk = _Clock()
            clk.wrap(ex._Substepper, "advance_tail", "tail")
            clk.wrap(ex._Substepper, "tail_nodal", "tail")     # its j = 0 call from the step loop (and the rest)
            rolling.run = lambda m, st, _f=fused: got.__setitem__(_f, real_run(m, st)) or got[_f]
            try:
                rolling.roll(name=f"bench_fused_{fused}", **kw)
            finally:
                rolling.run = real_run
                clk.undo()
            r = got[fused]
            cpu[fused].append(dict(tail_s=clk.t["tail"], substeps=r.substeps, steps=r.n_steps))
    for cls in (SurfaceContact, RimTie, ex._Substepper):
        cls.FUSED = True
    a, b = got[False], got[True]
    same = all(np.array_equal(getattr(a, k), getattr(b, k)) for k in ("u", "v", "sig", "state")) and \
        all(np.array_equal(a.history[k], b.history[k], equal_nan=True) for k in a.history)
    per = {f: min(c["tail_s"] / c["substeps"] for c in cpu[f]) for f in cpu}
    return dict(mesh=mesh, substeps=a.substeps, soil_steps=a.n_steps, bit_identical=bool(same),
                numpy_path_ms_per_substep=1e3 * per[False], fused_ms_per_substep=1e3 * per[True],
                speedup=per[False] / per[True], runs=cpu)


def soil_cost(steps=60, reps=2):
    """CPU and wall time per soil element-step of the default 1 m mesh (3-D half strip, test-field
    soil under gravity, the rolling run's supports), one and two threads interleaved, and the
    per-step overhead outside the element pass (nodal pass, boundary conditions, time step,
    history)."""
    import numba
    import solver.fe.explicit as ex
    from solver.fe.rolling import _soil, rolling_mesh
    msh = rolling_mesh(1.0, plane_strain=False, preset="default")
    mat = _soil("test_field", "file")
    out = {}
    for rep in range(reps):
        for nthr in (1, 2):
            if nthr > numba.config.NUMBA_NUM_THREADS:
                continue
            model = ex.FEModel(msh, [mat], gravity=(0.0, 0.0, -9.81))
            model.fix("zmin", "xyz")
            for s_, d in (("xmin", "x"), ("xmax", "x"), ("ymin", "y"), ("ymax", "y")):
                model.roller(s_, d)
            clk = _Clock()
            clk.wrap(ex._Engine, "element_pass", "elements")
            st = ex.ExplicitSettings(t_end=steps * 2.2e-4, mass_scaling_dt=2.2e-4, progress=False, threads=nthr,
                                     history_interval=steps * 2.2e-4 / 10)
            c0, w0 = time.process_time(), time.perf_counter()
            try:
                r = ex.run(model, st)
            finally:
                clk.undo()
            cpu, wall = time.process_time() - c0, time.perf_counter() - w0
            es = r.n_steps * msh.n_elements
            row = out.setdefault(nthr, dict(cpu_us_per_element_step=[], wall_us_per_element_step=[],
                                            element_pass_cpu_us_per_element_step=[], overhead_cpu_ms_per_step=[]))
            row["cpu_us_per_element_step"].append(1e6 * cpu / es)
            row["wall_us_per_element_step"].append(1e6 * wall / es)
            row["element_pass_cpu_us_per_element_step"].append(1e6 * clk.t["elements"] / es)
            row["overhead_cpu_ms_per_step"].append(1e3 * (cpu - clk.t["elements"]) / r.n_steps)
    res = dict(elements=msh.n_elements, steps=steps, load_average=os.getloadavg()[0])
    for nthr, row in out.items():
        res[f"threads_{nthr}"] = {k: min(v) for k, v in row.items()}
    if 2 in out:
        res["wall_ratio_1_over_2_threads"] = res["threads_1"]["wall_us_per_element_step"] / \
            res["threads_2"]["wall_us_per_element_step"]
    return res


def project_one_metre(sub, soil):
    """1 m projections [CPU min] from :func:`substep_cost` and :func:`soil_cost` (one thread)."""
    n = ONE_METRE
    s1 = soil["threads_1"]["cpu_us_per_element_step"] * 1e-6 * n["elements"] * n["soil_steps"] / 60.0
    old = sub["numpy_path_ms_per_substep"] * 1e-3 * n["substeps"] / 60.0
    new = sub["fused_ms_per_substep"] * 1e-3 * n["substeps"] / 60.0
    out = dict(soil_cpu_min=s1, tire_numpy_path_cpu_min=old, tire_fused_cpu_min=new,
               total_numpy_path_cpu_min=s1 + old, total_fused_cpu_min=s1 + new)
    if "threads_2" in soil:
        s2 = soil["threads_2"]["wall_us_per_element_step"] * 1e-6 * n["elements"] * n["soil_steps"] / 60.0
        out["soil_two_threads_wall_min"] = s2
        out["total_fused_two_threads_soil_wall_min_if_idle"] = s2 + new
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--calls", type=int, default=400)
    ap.add_argument("--sinking", action="store_true")
    ap.add_argument("--towed", action="store_true")
    ap.add_argument("--out", default="bench_out/fe_tiresoil")
    ap.add_argument("--subcycle", action="store_true")
    ap.add_argument("--substeps", action="store_true")
    ap.add_argument("--mesh", default="coarse", choices=("tiny", "coarse", "default"))
    ap.add_argument("--travel", type=float, default=0.02)
    a = ap.parse_args(argv)
    if a.substeps:
        _say(f"load average {os.getloadavg()[0]:.1f}: tire substep cost, fused against the NumPy path (tiny mesh) ...")
        sub = substep_cost("tiny")
        print(json.dumps(sub, indent=1))
        _say("soil element-step cost on the default 1 m mesh, 1 and 2 threads ...")
        soil = soil_cost()
        print(json.dumps(soil, indent=1))
        print(json.dumps(dict(projection_1m=project_one_metre(sub, soil)), indent=1))
        return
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
