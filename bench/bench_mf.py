"""Benchmark of the MF table mode (issue 5): per-call cost of MFContact vs the numpy path and vs KIMA.

Run ``python bench/bench_mf.py``.  Prints times per call and ratios against
baselines measured in the same process (no absolute thresholds).
"""

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from solver import ModelConfig, Soil, Tire, TireModel  # noqa: E402
from solver.mf import DEFAULT_TABLE, MFContact, evaluate, load_table  # noqa: E402
from solver.mf.reference import contact_numpy, evaluate_numpy  # noqa: E402


def _per_call(fn, n, repeat=5):
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        best = min(best, (time.perf_counter() - t0) / n)
    return best


def main():
    table = load_table(DEFAULT_TABLE)
    c = MFContact(table, 600e3)                       # between the two pressure levels: both evaluated
    c.contact(0.1, 0.2, 0.05)                          # compile / load cache
    args = (0.1, 0.2, 0.05)
    t_mf = _per_call(lambda: c.contact(*args), 20000)
    t_np = _per_call(lambda: contact_numpy(table.rows, 600e3, *args), 300)
    tire, soil = Tire.bridgestone_10_00_20(), Soil.upland_sandy_loam()
    out = {}
    for mode in ("rigid", "deformable"):
        m = TireModel(tire, soil, ModelConfig(mode=mode))
        z = tire.r - 0.08
        for _ in range(50):                                # settle the state
            m.step(0.0, z, 1.0, 0.05, 0.0, 1.0 / tire.r * 1.2, 1e-3)
        x = [0.0]

        def step(m=m, z=z):
            x[0] += 1e-3
            m.step(x[0], z, 1.0, 0.05, 0.0, 1.2 / tire.r, 1e-3)

        out[mode] = _per_call(step, 2000)
    print(f"MFContact.contact (numba)         : {t_mf * 1e6:8.2f} us/call")
    print(f"contact_numpy (numpy reference)   : {t_np * 1e6:8.2f} us/call   -> numba is {t_np / t_mf:6.1f}x faster")
    for mode, t in out.items():
        print(f"KIMA TireModel.step ({mode:10s}): {t * 1e6:8.2f} us/call   -> MF / KIMA = {t_mf / t:6.3f}"
              f"  (target <= 0.333)")
    L = np.random.default_rng(0).uniform(10e3, 40e3, 100000)
    s = np.random.default_rng(1).uniform(-1, 1, L.size)
    a = np.random.default_rng(2).uniform(-0.35, 0.35, L.size)
    evaluate(table, L[:10], s[:10], a[:10], 700e3)
    t0 = time.perf_counter()
    evaluate(table, L, s, a, 700e3)
    t_ev = (time.perf_counter() - t0) / L.size
    t0 = time.perf_counter()
    evaluate_numpy(table.rows, L, s, a, 700e3)
    t_evn = (time.perf_counter() - t0) / L.size
    print(f"evaluate, 1e5 points (numba, prange): {t_ev * 1e9:8.1f} ns/point; numpy reference "
          f"{t_evn * 1e9:8.1f} ns/point ({t_evn / t_ev:.1f}x)")


if __name__ == "__main__":
    main()
