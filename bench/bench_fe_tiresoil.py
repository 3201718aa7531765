"""Benchmark of the deformable-deformable contact and the tire on FE soil (docs/fe_contact.md,
docs/fe_rolling.md).

Run from the repository root:

* ``python bench/bench_fe_tiresoil.py`` -- the cost of one ``SurfaceContact.apply`` (two passes,
  search every 10 calls) of the 3-D tire's outer surface against the soil strip's top, interleaved
  in one process with the baseline: one ``RigidContact.apply`` of the rigid wheel on the same soil
  nodes, after a warm-up call of each (the kernels' loading from numba's cache). Prints CPU time
  per call of both and their ratio.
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


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--calls", type=int, default=400)
    ap.add_argument("--sinking", action="store_true")
    ap.add_argument("--towed", action="store_true")
    ap.add_argument("--out", default="bench_out/fe_tiresoil")
    a = ap.parse_args(argv)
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
