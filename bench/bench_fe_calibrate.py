"""Benchmark of the FE calibration sweeps.

1. Sweep scaling: the same CPU-bound probe tasks on a local cluster of 1 and of 2 worker
   processes (speed-up and efficiency against the 1-worker run of this process), plus the
   cost of a fully cached re-run (what a resumed sweep pays for what it has).
2. The calibration pipeline: ``--quick`` through the FE engine when it is available (target
   <= 3 minutes), otherwise the analytic runner (pipeline overhead only; says so).
3. ``--full``: the default calibration through the local cluster (target <= 1 hour).

Run:  python bench/bench_fe_calibrate.py [--tasks 8] [--work 3000000] [--full] [--deep]
"""

import argparse
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from solver.errors import KimaModeError                   # noqa: E402
from solver.fe.calibrate import calibrate                  # noqa: E402
from solver.fe.sweep import connect, probe_task, run_sweep  # noqa: E402


def scaling(tasks, work):
    rows = {}
    for n in (1, 2):
        d = tempfile.mkdtemp(prefix="kima-bench-sweep-")
        try:
            client, cluster = connect(None, n_workers=n)
            try:
                client.submit(probe_task, -1.0).result()  # workers up and warm
                cases = [{"x": float(i), "work": work} for i in range(tasks)]
                t0 = time.perf_counter()
                res = run_sweep(probe_task, cases, d, client=client, progress=False, desc=f"{n} worker(s)")
                wall = time.perf_counter() - t0
                t0 = time.perf_counter()
                again = run_sweep(probe_task, cases, d, client=client, progress=False)
                cached = time.perf_counter() - t0
            finally:
                client.close()
                cluster.close()
        finally:
            shutil.rmtree(d, ignore_errors=True)
        assert res.counts["ok"] == tasks and again.counts["cached"] == tasks
        per_run = sum(r["elapsed_s"] for r in res.records) / tasks
        rows[n] = (wall, per_run, cached)
        print(f"  {n} worker(s): {tasks} runs in {wall:.2f} s wall, {per_run:.3f} s compute per run, "
              f"cached re-run {cached * 1e3:.0f} ms ({cached / tasks * 1e3:.1f} ms per run)")
    s = rows[1][0] / rows[2][0]
    print(f"  speed-up 1 -> 2 workers: {s:.2f} (efficiency {50 * s:.0f} %; the machine's 2 cores are shared, "
          "so this is what this machine gives now)")


def pipeline(plan, deep, out_dir, workers=2):
    load0 = os.getloadavg()[0]
    t0 = time.perf_counter()
    try:
        rep = calibrate(None, Path(out_dir) / "soil.toml", plan=plan, deep=deep, runner="fe", progress=True,
                        n_workers=workers)
        runner = "fe"
    except KimaModeError as exc:
        print(f"  FE engine not available ({exc}); timing the analytic runner (pipeline overhead only)")
        rep = calibrate(None, Path(out_dir) / "soil.toml", plan=plan, deep=deep, runner="analytic", progress=False)
        runner = "analytic"
    wall = time.perf_counter() - t0
    sw = rep["sweep"]
    print(f"  plan {plan}{' + deep' if deep else ''} ({runner} runner): {wall:.1f} s wall, runs {sw['counts']}, "
          f"sweep {sw['wall_s']:.1f} s, load average {load0:.1f} -> {os.getloadavg()[0]:.1f}; report in {out_dir}")
    # what the same plan needs on free cores: the runs' CPU time shared by the workers, plus the serial part
    serial = wall - sw["wall_s"]
    free = sw["cpu_s"] / workers + serial
    print(f"  CPU time of the runs {sw['cpu_s']:.1f} s; serial part (start-up, fits, PNGs) {serial:.1f} s; "
          f"on {workers} free cores about {free:.0f} s")
    return wall, free


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tasks", type=int, default=8)
    ap.add_argument("--work", type=int, default=3_000_000, help="busy-loop iterations per probe task")
    ap.add_argument("--full", action="store_true", help="also the default calibration (long)")
    ap.add_argument("--deep", action="store_true", help="with the deep plate runs")
    ap.add_argument("--out", default=None, help="report folder (default: a temporary one)")
    a = ap.parse_args(argv)
    print(f"machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f} (shared machine)")
    print("sweep scaling (probe tasks, local cluster of worker processes):")
    scaling(a.tasks, a.work)
    out = Path(a.out or tempfile.mkdtemp(prefix="kima-bench-cal-"))
    print("calibration --quick:")
    w, free = pipeline("quick", a.deep, out / "quick")
    print(f"  target <= 180 s: {'met' if w <= 180 else 'NOT met'} at this load; on free cores "
          f"{'met' if free <= 180 else 'NOT met'}")
    if a.full:
        print("calibration (default plan):")
        w, free = pipeline("default", a.deep, out / "default")
        print(f"  target <= 3600 s: {'met' if w <= 3600 else 'NOT met'} at this load; on free cores "
              f"{'met' if free <= 3600 else 'NOT met'}")


if __name__ == "__main__":
    main()
