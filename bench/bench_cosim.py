"""Benchmark of the co-simulation master: excavator at a 1 ms macro step, four tire FMU instances.

Prints the real-time factor (simulated / wall time, measured in a run without per-tire timing;
target >= 20) for KIMA deformable and rigid mode and MF mode (mode 2), with the tire Jacobian of
the master by finite differences every 20 or 200 steps or fixed, the per-FMU share of the wall time
(from a second run with timing), and baselines measured in the same process: the generic
(uncompiled) master, the direct in-process model (no FMU layer) and the do-nothing
``KimaFloor.fmu`` (the pythonfmu + fmpy floor).  Last, the coupling update alone (no tires,
:mod:`solver.cosim.coupling`): per macro step of the compiled excavator ``advance`` called from a
numba loop, and of the generic master's ``Coupler`` calls from Python.

Run:  python bench/bench_cosim.py [--t-end 4]
"""

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np                                              # noqa: E402

from solver import ModelConfig, Soil, Tire                      # noqa: E402
from solver.cosim import DirectTire, Excavator, FMUTire, MasterConfig, fmu_parameters, run   # noqa: E402
from solver.cosim.backends import OUTPUTS, find_fmu             # noqa: E402
from solver.errors import KimaValueError                        # noqa: E402


def bench(label, tires, t_end, cfg, repeats=5):
    """One run with per-tire timing (the shares), then ``repeats`` without (the real-time factor).

    The machine is shared, so single runs scatter by tens of percent: the factor is printed for
    the fastest and the median run.  The untimed runs call the FMUs from compiled code
    (``solver.cosim.fast.fmi_loop``); the timed run goes through Python to time each call.
    Each row also prints what the run computed (mean speed and pitch half-amplitude over the
    last second) so a fast but wrong configuration shows.
    """
    mech = Excavator(drive_torque=16000.0, t_drive=0.5, t_drive_ramp=1.0, t_steer=0.5 * t_end, t_steer_ramp=0.5)
    try:
        res = run(mech, tires, t_end, cfg)
    except KimaValueError as exc:
        print(f"{label:58s} failed: {exc}")
        return None
    share = {w: s / res.wall for w, s in res.tire_time.items()}
    runs = sorted((run(mech, tires, t_end, cfg.replace(timing=False)) for _ in range(repeats)),
                  key=lambda r: r.wall)
    best, med = runs[0], runs[len(runs) // 2]
    per_step = best.wall / best.meta["steps"]
    w = best.window(t_end - 1.0)
    pitch = np.degrees(best["pitch"][w])
    print(f"{label:58s} x{best.real_time_factor:5.2f} (median x{med.real_time_factor:5.2f}) real time, "
          f"{per_step * 1e6:5.1f} us/step; ux {best.mean('dof.ux', t_end - 1.0):.3f} m/s, "
          f"pitch +-{0.5 * np.ptp(pitch):.2f} deg; timed run: per-FMU "
          + ", ".join(f"{w} {100 * v:4.1f}%" for w, v in share.items())
          + f", master {100 * (1 - sum(share.values())):4.1f}%")
    return best


def bench_update(nsteps=20000, repeats=9):
    """Wall time per macro step of the coupling update alone (constant static tire loads, no tires).

    The compiled excavator ``advance`` (the model's numba terms and the coupling kernels) from a
    numba loop, and the generic master's per-step calls (``wheel_kinematics``, ``Coupler.assemble``,
    ``factor`` (refactored every 200 steps, as after a Jacobian refresh), ``advance``); best of
    ``repeats``.  Returns ``(compiled, generic)`` [s].
    """
    from solver._jit import njit
    from solver.contract import CHANNELS
    from solver.cosim.coupling import Coupler

    mech = Excavator(drive_torque=3000.0, t_drive=0.0, t_steer=0.5, t_steer_ramp=0.5)
    fm = mech.fast_model()
    advance = fm.advance

    @njit(cache=False)
    def loop(n, h, S, P, U, Y, J, rec, ctl):
        for k in range(n):
            advance(k, h, S, P, U, Y, J, rec, ctl)

    J = np.repeat(np.diag([-1e5, -1e5, -8e4, -3e4])[None], 4, axis=0)
    Y = np.zeros((4, len(CHANNELS)))
    Y[:, CHANNELS.index("Fz")] = mech.p.mass * 9.81 / 4

    def compiled(n):
        q, u, x = mech.initial()
        S = np.concatenate([q, u, x, np.zeros(4)])
        U = np.zeros((4, 6))
        rec = np.zeros((n // 10 + 1, len(mech.wheel_names) * (6 + len(CHANNELS)) + 10 + len(mech.channel_names)))
        ctl = np.array([0, 10, 0, -1], dtype=np.int64)
        fm.inputs(0.0, S, fm.P, U)
        t0 = time.perf_counter()
        loop(n, 1e-3, S, fm.P, U, Y, J, rec, ctl)
        return (time.perf_counter() - t0) / n

    def generic(n):
        q, u, _ = (np.array(a, float) for a in mech.initial())
        c = Coupler(mech, 1e-3, J)
        t0 = time.perf_counter()
        for k in range(n):
            t = k * 1e-3
            G = mech.wheel_kinematics(t, q)[0]
            if k % 200 == 0:
                c.jacobians_changed()
            Q, q = c.assemble(t, q, u, Y, G.reshape(16, 10), True)
            c.factor(G, None)
            u = c.advance(u, Q)
        return (time.perf_counter() - t0) / n

    compiled(10)
    generic(10)
    tc = min(compiled(nsteps) for _ in range(repeats))
    tg = min(generic(nsteps // 10) for _ in range(repeats))
    print(f"coupling update alone (no tires): compiled advance {tc * 1e6:.2f} us/step, "
          f"generic Coupler step {tg * 1e6:.1f} us/step (best of {repeats})")
    return tc, tg


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--t-end", type=float, default=4.0)
    args = ap.parse_args(argv)
    tire, soil = Tire.bridgestone_10_00_20(), Soil.upland_sandy_loam()
    fmu = find_fmu(build=True)
    fd20 = MasterConfig(macro_step=1e-3, jacobian="full", jacobian_interval=20, record_every=10)
    fd200 = fd20.replace(jacobian_interval=200)
    fixed = fd20.replace(jacobian="fixed", fixed_jacobian=(-3e6, -3e6, -2e5, -1e7))
    print(f"excavator, 4 tires, macro step 1 ms, t_end {args.t_end} s (target: >= 20x real time)")
    relax = {"relaxation_length": 0.25, "relaxation_length_lateral": 0.35}   # scenario excavator_drive_off
    rows = (("KIMA deformable + transient (the scenario's model)", "deformable", relax,
             (("FD Jacobian every 20 steps", fd20), ("FD Jacobian every 200 steps", fd200),
              ("fixed Jacobian", fixed), ("FD/200, generic master", fd200.replace(compiled=False))),),
            ("KIMA deformable, seed slip", "deformable", {},
             (("FD Jacobian every 20 steps", fd20), ("FD Jacobian every 200 steps", fd200)),),
            ("KIMA rigid + transient", "rigid", relax, (("FD Jacobian every 200 steps", fd200),),),
            ("MF table", "mf", {}, (("fixed Jacobian", fixed),),))
    results = {}
    for label, mode, extra, configs in rows:
        try:
            params = dict(fmu_parameters(tire, soil, mode, True), **extra)
            tires = [FMUTire(fmu, params, name=w) for w in ("FL", "FR", "RL", "RR")]
        except Exception as exc:  # the MF table may not be in this build
            print(f"{label} FMU: not run ({exc})")
            continue
        run(Excavator(), tires, 0.2, fd20.replace(timing=False))   # warm-up: numba caches, loop compile
        for clabel, cfg in configs:
            results[(label, clabel)] = bench(f"{label}, {clabel}", tires, args.t_end, cfg)
        for t in tires:
            t.close()
    config = ModelConfig(mode="deformable", **relax)
    direct = [DirectTire(tire, soil, config, name=w) for w in ("FL", "FR", "RL", "RR")]
    results["direct"] = bench("direct TireModel + transient (no FMU), FD/200", direct, args.t_end, fd200)
    floor = Path(fmu).with_name("KimaFloor.fmu")
    try:
        if not floor.is_file():
            from solver.fmu.build import build_floor

            floor = build_floor(Path(fmu).parent)
        ft = [FMUTire(floor, {}, name=w) for w in ("FL", "FR", "RL", "RR")]
        U, Y = np.zeros((4, 6)), np.zeros((4, len(OUTPUTS)))
        U[:, 1] = 1.0
        fs = [t.stepper(U[i], Y[i], 1e-3) for i, t in enumerate(ft)]
        t0 = time.perf_counter()
        for f in fs:
            for _ in range(2000):
                f(0.0, False)
        per = (time.perf_counter() - t0) / 8000
        print(f"floor: one step of the do-nothing pythonfmu FMU (ctypes path) = {per * 1e6:.1f} us "
              f"-> 4 instances alone cap the real-time factor at x{1e-3 / (4 * per):.1f}")
        for t in ft:
            t.close()
    except Exception as exc:
        print(f"floor FMU: not run ({exc})")
    key = ("KIMA deformable + transient (the scenario's model)", "FD Jacobian every 200 steps")
    gen = ("KIMA deformable + transient (the scenario's model)", "FD/200, generic master")
    if results.get(key) is not None and results.get("direct") is not None and results.get(gen) is not None:
        r = results[key]
        print(f"ratio KIMA-FMU / direct wall time: {r.wall / results['direct'].wall:.2f}; "
              f"compiled / generic master: {r.wall / results[gen].wall:.2f}")
    bench_update()
    return 0


if __name__ == "__main__":
    sys.exit(main())
