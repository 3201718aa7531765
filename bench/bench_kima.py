"""Benchmark of the KIMA kernels against the numpy reference path (same process, same inputs).

Run: ``python bench/bench_kima.py`` (from the repository root).  Prints, per case,
the numba time, the numpy-reference time and their ratio, and the targets of
issue 2 (2-core machine): force evaluation <= 5 us, steady_state <= 50 us,
dynamic step <= 10 us, >= 50x faster than numpy, warm import + compile <= 1 s.

Cases (seed Table 4.1 tire, Table 4.2 soil with the identified kr, c1, c2;
30 kN, slip 0.2, slip angle 5 deg, 1 m/s, default ModelConfig):

* force evaluation at a given sinkage: ``kernels.contact`` (rigid and
  deformable) vs ``reference.ref_contact``;
* steady state with its equilibrium solve: ``kernels.steady`` (raw) and the
  public ``steady_state`` (validation + result object) vs ``reference.ref_steady``;
* one dynamic step of h = 1 ms while rolling at constant height:
  ``TireModel.step_raw`` / ``TireModel.step`` vs ``reference.RefTireModel.step``;
* import + first call of every kernel with a warm numba cache, in a fresh
  subprocess (run twice; the first run warms the cache).
"""

import math
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from solver import ModelConfig, Soil, Tire, TireModel, steady_state  # noqa: E402
from solver._jit import njit  # noqa: E402
from solver.kima import kernels as K  # noqa: E402
from solver.kima.api import pack_params, quadrature  # noqa: E402
from solver.kima.reference import RefParams, RefTireModel, ref_contact, ref_steady  # noqa: E402

TARGETS = {"force": 5e-6, "steady": 50e-6, "step": 10e-6, "ratio": 50.0, "warm": 1.0}


def best_time(fn, number, repeat=9):
    """Best mean time per call [s] over ``repeat`` runs of ``number`` calls."""
    best = math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        best = min(best, (time.perf_counter() - t0) / number)
    return best


def warm_start_time():
    """Import + first calls in a fresh interpreter with a warm numba cache.

    Returns
    -------
    list of tuple
        Per run (two runs, the first warms the cache): (total [s], dependencies
        numpy/scipy/numba import [s], solver import + cached-kernel load + first calls [s]).
    """
    code = (
        "import time; t0 = time.perf_counter()\n"
        "import math, numpy, numba, scipy.optimize\n"
        "t1 = time.perf_counter()\n"
        "import numpy as np\n"
        "from solver import Tire, Soil, ModelConfig, TireModel, steady_state, sweep\n"
        "t, s = Tire.bridgestone_10_00_20(), Soil.upland_sandy_loam()\n"
        "steady_state(t, s, 30e3, 0.2, 0.05, mode='rigid'); steady_state(t, s, 30e3, 0.2, 0.05)\n"
        "sweep(t, s, np.array([2e4, 3e4]), 0.1)\n"
        "for mode in ('rigid', 'deformable'):\n"
        "    m = TireModel(t, s, ModelConfig(mode=mode)); m.step(0.0, 0.45, 1.0, 0.0, 0.0, 2.0, 1e-3)\n"
        "t2 = time.perf_counter()\n"
        "print(t2 - t0, t1 - t0, t2 - t1)\n")
    times = []
    for _ in range(2):
        r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                           check=True)
        times.append(tuple(float(v) for v in r.stdout.strip().splitlines()[-1].split()))
    return times


@njit
def _contact_loop(p, gx, gw, z, delta, slip, ta, v, n, out):
    """``n`` calls of ``kernels.contact`` inside compiled code (no Python dispatch)."""
    rut = K.RutMemory(np.zeros(0, dtype=np.int64), np.zeros(0), 0.005)
    kin = K.Kinematics(slip, ta, v, 1.0, 0.0, 1.0, 0.0)
    acc = 0.0
    for j in range(n):
        acc += K.contact(p, gx, gw, z + 1e-12 * j, delta, 0.0, kin, rut, out)
    return acc


def main():
    tire = Tire.bridgestone_10_00_20()
    try:
        soil = Soil.from_toml(ROOT / "solver" / "data" / "soil_upland_sandy_loam_identified.toml")
    except Exception:  # noqa: BLE001 - the preset is optional for the benchmark
        soil = Soil.upland_sandy_loam()
    cfg = ModelConfig()
    load, slip, alpha, speed = 30e3, 0.2, math.radians(5.0), 1.0
    ta = math.tan(alpha)
    gx, gw = quadrature(cfg.n_quad)
    out = np.zeros(K.NO)
    no_rut = K.RutMemory(np.zeros(0, dtype=np.int64), np.zeros(0), cfg.memory_dx)
    rows = []

    # ---- force evaluation at a given sinkage
    for mode, z, delta in (("rigid", 0.14, 0.0), ("deformable", 0.10, 0.0286)):
        p = pack_params(tire, soil, cfg, mode)
        P = RefParams(tire, soil, cfg, mode=mode)

        cpk = np.array([z, delta, 0.0, slip, ta, speed, 1.0, 0.0, 1.0, 0.0])   # kernels.C_* layout

        def f_nb(p=p, cpk=cpk):
            K.contact_packed(p, gx, gw, cpk, no_rut.tag, no_rut.z, out)

        def f_np(P=P, z=z, delta=delta):
            ref_contact(P, z, delta, slip, ta, speed, 0.0, 1.0)

        f_nb()
        fz_nb = out[K.O_FZ]
        fz_np = ref_contact(P, z, delta, slip, ta, speed, 0.0, 1.0)["Fz"]
        t_np = best_time(f_np, 300)
        rows.append((f"force eval ({mode}, kernels.contact_packed from Python)", best_time(f_nb, 20000),
                     t_np, "force", abs(fz_nb / fz_np - 1.0)))
        _contact_loop(p, gx, gw, z, delta, slip, ta, speed, 10, out)
        nloop = 20000
        t_in = best_time(lambda p=p, z=z, delta=delta: _contact_loop(p, gx, gw, z, delta, slip, ta,
                                                                      speed, nloop, out), 1) / nloop
        rows.append((f"force eval ({mode}, contact in compiled loop)", t_in, t_np, "force",
                     abs(fz_nb / fz_np - 1.0)))

    # ---- steady state (equilibrium solve)
    for mode in ("rigid", "deformable"):
        p = pack_params(tire, soil, cfg, mode)
        P = RefParams(tire, soil, cfg, mode=mode)

        def s_nb(p=p):
            K.steady(p, gx, gw, load, slip, ta, speed, out)

        def s_api(mode=mode):
            steady_state(tire, soil, load, slip, alpha, speed, mode=mode, config=cfg)

        def s_np(P=P):
            ref_steady(P, load, slip, alpha, speed)

        s_nb()
        z_nb = out[K.O_SINK]
        z_np = ref_steady(P, load, slip, alpha, speed)["sinkage"]
        t_np = best_time(s_np, 5, repeat=5)
        rows.append((f"steady ({mode}, kernels.steady)", best_time(s_nb, 3000), t_np, "steady",
                     abs(z_nb / z_np - 1.0)))
        rows.append((f"steady ({mode}, steady_state API)", best_time(s_api, 2000), t_np, "steady",
                     abs(z_nb / z_np - 1.0)))

    # ---- dynamic step (rolling at constant height, h = 1 ms)
    h, vx = 1e-3, 1.0
    for mode, zc in (("rigid", tire.r - 0.14), ("deformable", tire.r - 0.13)):
        c = cfg.replace(mode=mode)
        m = TireModel(tire, soil, c)
        ref = RefTireModel(tire, soil, c)
        omega = vx / (tire.r * (1 - slip))
        for k in range(50):  # settle the carcass before timing
            m.step_raw(k * vx * h, zc, vx, 0.1, 0.0, omega, h)
            ref.step(k * vx * h, zc, vx, 0.1, 0.0, omega, h)
        fz_nb, fz_np = m.outputs[K.O_FZ], ref.step(50 * vx * h, zc, vx, 0.1, 0.0, omega, h)["Fz"]
        m.step_raw(50 * vx * h, zc, vx, 0.1, 0.0, omega, h)
        fz_nb = m.outputs[K.O_FZ]
        state = {"k": 51}

        def d_nb(m=m, zc=zc, omega=omega):
            m.step_raw(state["k"] * vx * h, zc, vx, 0.1, 0.0, omega, h)
            state["k"] += 1

        def d_api(m=m, zc=zc, omega=omega):
            m.step(state["k"] * vx * h, zc, vx, 0.1, 0.0, omega, h)
            state["k"] += 1

        def d_np(ref=ref, zc=zc, omega=omega):
            ref.step(state["k"] * vx * h, zc, vx, 0.1, 0.0, omega, h)
            state["k"] += 1

        t_nb = best_time(d_nb, 2000)
        t_api = best_time(d_api, 2000)
        t_np = best_time(d_np, 30, repeat=5)
        rows.append((f"dynamic step ({mode}, TireModel.step_raw)", t_nb, t_np, "step",
                     abs(fz_nb / fz_np - 1.0)))
        rows.append((f"dynamic step ({mode}, TireModel.step)", t_api, t_np, "step",
                     abs(fz_nb / fz_np - 1.0)))

    print(f"KIMA benchmark: n_quad={cfg.n_quad}, h_max={cfg.h_max * 1e3:g} ms, 30 kN, i=0.2, "
          f"alpha=5 deg, soil {soil.name}")
    print(f"{'case':50s} {'numba':>10s} {'numpy ref':>11s} {'ratio':>8s} {'target':>9s}  "
          f"{'ok':>3s}  rel.diff")
    allok = True
    for name, tn, tr, kind, diff in rows:
        ratio = tr / tn
        ok = tn <= TARGETS[kind] and ratio >= TARGETS["ratio"]
        allok &= ok
        print(f"{name:50s} {tn * 1e6:8.2f}us {tr * 1e6:9.1f}us {ratio:7.0f}x "
              f"{TARGETS[kind] * 1e6:7.0f}us  {'yes' if ok else 'NO':>3s}  {diff:.1e}")
    warm = warm_start_time()
    tot, dep, own = warm[-1]
    ok = own <= TARGETS["warm"]
    allok &= ok
    print(f"warm start (fresh subprocess, cache warm): solver import + kernel load + first calls "
          f"{own:.3f} s (target {TARGETS['warm']:g} s: {'yes' if ok else 'NO'}); numpy/scipy/numba "
          f"import {dep:.3f} s; total {tot:.3f} s (cache-warming run: total {warm[0][0]:.3f} s)")
    print("all targets met" if allok else "some targets NOT met")
    print("(best of several runs; the machine is shared, so single runs can be slower)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
