"""Timing of the gap diagnosis (issue target: 500 points, 5 candidates, 5 folds in <= 60 s) and the full benchmark.

    python bench/bench_gap.py                 # timing only
    python bench/bench_gap.py --seeds 20      # + the synthetic identification benchmark (KIMA base)

Prints times and their ratio to one KIMA sweep over the same 500 points, measured in the same process.
"""

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from solver.gap import GapConfig, diagnose  # noqa: E402
from solver.gap.benchmark import design, format_summary, make_base, run_benchmark, synthetic_campaign  # noqa: E402

FIVE = ("lateral_bulldozing:eq5.20", "tread_lugs", "slip_sinkage", "multi_pass", "soil_damping")
ALL = None   # every registered candidate (bulldozing x2, lugs, slip sinkage, multi-pass, stiffening, 3 model forms, damping)


def timing(kind="kima", repeat=2):
    base = make_base(kind)
    rng = np.random.default_rng(7)
    ops = design(rng, loads=(12e3, 18e3, 24e3, 30e3, 36e3), blocks=6)
    n = ops["load_N"].size
    camp = synthetic_campaign(base, ("tread_lugs", "lateral_bulldozing"), (3.5, 3.5), seed=7, ops=ops)
    base.evaluate(ops)                                   # warm-up (numba cache)
    t = time.perf_counter()
    for _ in range(5):
        base.evaluate(ops)
    t_sweep = (time.perf_counter() - t) / 5
    print(f"base {base.name}: one sweep over {n} points {t_sweep * 1e3:.1f} ms ({t_sweep / n * 1e6:.1f} us/point)")
    out = None
    for label, cands in (("5 candidates", FIVE), ("all candidates", ALL)):
        cfg = GapConfig(candidates=cands, max_folds=5)
        best = None
        for _ in range(repeat):
            t = time.perf_counter()
            an = diagnose(camp, base, cfg)
            dt = time.perf_counter() - t
            best = dt if best is None else min(best, dt)
        print(f"diagnosis ({label}): {n} points, {len(an['candidates'])} identifiable candidates, "
              f"{len(an['folds'])} folds, {len(an['selected'])} effects selected "
              f"({', '.join(c.key for c in an['selected'])}): {best:.2f} s = {best / t_sweep:.0f} sweeps; "
              f"base evaluations {an['evaluator_calls']}; target <= 60 s: {'met' if best <= 60 else 'NOT met'}")
        out = best if out is None else out
    return out


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=0, help="also run the identification benchmark with N seeds")
    ap.add_argument("--base", default="kima", choices=("kima", "closed_form"))
    ap.add_argument("--out", default="bench/out_gap")
    a = ap.parse_args(argv)
    timing(a.base)
    if a.seeds:
        t = time.perf_counter()
        res = run_benchmark(a.seeds, out=a.out, base=a.base)
        print(format_summary(res))
        print(f"benchmark: {len(res['runs'])} diagnoses in {time.perf_counter() - t:.0f} s")


if __name__ == "__main__":
    main()
