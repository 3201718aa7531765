"""``kima fe ...`` sub-commands.

===============================  ===================================================
``kima fe calibrate``            virtual bevameter, shear box, repetitive loading ->
                                 a ``Soil`` property file + report (solver.fe.calibrate)
``kima fe sweep-check``          a few probe tasks through a Dask scheduler (cluster check)
``kima fe mesh-study``           the plate test at three meshes, eq. 2.11 per mesh, Richardson
``kima fe shear-mesh-study``     the shear box at several meshes, eq. 7.2 per mesh, Richardson
``kima fe tire``                 reduced deformable tire on a rigid plate (solver.fe.tire)
``kima fe tiresoil``             the 3-D tire on FE soil: static sinking, towed tests (solver.fe.tiresoil)
===============================  ===================================================
"""

import sys
from pathlib import Path

__all__ = ["register"]


def register(subparsers):
    """Add the ``fe`` command and its sub-commands to the ``kima`` parser."""
    fe = subparsers.add_parser("fe", help="offline FE module (virtual soil tests, calibration)",
                               description="Offline FE module: virtual soil tests and soil calibration.")
    sub = fe.add_subparsers(dest="fe_command")
    fe.set_defaults(func=lambda a: (fe.print_help(), 2)[1])

    p = sub.add_parser("calibrate", help="calibrate the KIMA soil from virtual FE soil tests",
                       description="Run the virtual pressure-sinkage, shear-box and repetitive-loading tests "
                                   "(seed ch. 7) as a Dask sweep, fit eqs. 7.1, 7.2 and 2.14 and write a Soil "
                                   "property file with a report (report.md, report.json, PNGs).")
    p.add_argument("--soil-fe", metavar="FILE", default=None,
                   help="FE soil property file, or test_field / test_field_mc / test_field_fitted / chapter5 for the shipped ones (default "
                        "test_field, seed Table 6.6 as d, beta; test_field_mc: Table 6.6 as Mohr-Coulomb, "
                        "docs/fe_materials.md; test_field_fitted: its cap fitted to ch. 6.4.1; chapter5: Tables 5.7/5.8)")
    p.add_argument("--quick", action="store_true", help="coarse meshes, few runs (a first look, <= 3 min)")
    p.add_argument("--plan", choices=("default", "fine", "quick", "tiny"), default=None,
                   help="run plan (--quick = --plan quick; fine: the default on 10/20 mm; tiny: the smallest identifying set, for tests)")
    p.add_argument("--deep", action="store_true",
                   help="add the deep plate runs (to 100 mm, plates up to 0.28 m) and write their fit")
    p.add_argument("--scheduler", metavar="ADDRESS", default=None,
                   help="Dask scheduler address (tcp://host:8786); default a local cluster on this machine")
    p.add_argument("--timeout", type=float, default=10.0, help="seconds to wait for the scheduler (default 10)")
    p.add_argument("--workers", type=int, default=None,
                   help="local workers (default: the usable cores; 0: in this process without Dask)")
    p.add_argument("--runner", choices=("fe", "analytic"), default="fe",
                   help="fe: the FE engine; analytic: the KIMA laws of a Soil file (pipeline self-check)")
    p.add_argument("--cache", metavar="DIR", default=None, help="run cache (default <report>/cache)")
    p.add_argument("--report", metavar="DIR", default=None, help="report folder (default <out stem>_report)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar or messages")
    p.add_argument("--out", metavar="FILE", required=True, help="Soil property file to write (TOML)")
    p.set_defaults(func=_calibrate)

    m = sub.add_parser("mesh-study", help="mesh convergence of the virtual pressure-sinkage test",
                       description="Plate runs at three element sizes x two or more widths, eq. 2.11 fitted per "
                                   "mesh and Richardson-extrapolated (docs/fe_calibration.md).")
    m.add_argument("--soil-fe", metavar="FILE", default=None, help="FE soil file (default test_field)")
    m.add_argument("--h", type=float, nargs=3, default=(0.02, 0.014, 0.01), help="element sizes [m], decreasing")
    m.add_argument("--widths", type=float, nargs="+", default=(0.06, 0.2), help="plate widths [m]")
    m.add_argument("--speed", type=float, default=0.2, help="sinking speed [m/s]")
    m.add_argument("--flow", choices=("file", "associated", "dilatancy", "abaqus"), default="file",
                   help="flow rule of the MDPC soil (default: as the soil file says)")
    m.add_argument("--workers", type=int, default=None, help="local workers (0: in this process)")
    m.add_argument("--scheduler", metavar="ADDRESS", default=None, help="Dask scheduler address")
    m.add_argument("--out", metavar="DIR", required=True, help="output folder")
    m.set_defaults(func=_mesh_study)

    s = sub.add_parser("shear-mesh-study", help="mesh convergence of the virtual shear box",
                       description="Shear-box runs at three or more element sizes x two or more normal pressures, "
                                   "eq. 7.2 fitted per mesh, mobilisation travels, Richardson (docs/fe_calibration.md).")
    s.add_argument("--soil-fe", metavar="FILE", default=None, help="FE soil file (default test_field)")
    s.add_argument("--h", type=float, nargs="+", default=(0.028, 0.02, 0.014, 0.01, 0.007),
                   help="element sizes at the shear plane [m], decreasing")
    s.add_argument("--pressures", type=float, nargs="+", default=(100e3, 150e3, 200e3), help="normal pressures [Pa]")
    s.add_argument("--travel", type=float, default=0.02, help="wall travel [m]")
    s.add_argument("--workers", type=int, default=None, help="local workers (0: in this process)")
    s.add_argument("--scheduler", metavar="ADDRESS", default=None, help="Dask scheduler address")
    s.add_argument("--out", metavar="DIR", required=True, help="output folder")
    s.set_defaults(func=_shear_mesh_study)

    c = sub.add_parser("sweep-check", help="run probe tasks through a Dask scheduler",
                       description="Check a Dask set-up: a few probe tasks through the scheduler, cached.")
    c.add_argument("--scheduler", metavar="ADDRESS", default=None, help="scheduler address (default: local)")
    c.add_argument("--tasks", type=int, default=8, help="number of probe tasks")
    c.add_argument("--cache", metavar="DIR", required=True, help="cache folder")
    c.set_defaults(func=_sweep_check)
    __import__("solver.fe.roll_sweep", fromlist=["register_rolling"]).register_rolling(sub)
    __import__("solver.fe.tire", fromlist=["register_tire"]).register_tire(sub)
    __import__("solver.fe.tiresoil", fromlist=["register_tiresoil"]).register_tiresoil(sub)


def _calibrate(args):
    from ..errors import KimaValueError
    from .calibrate import calibrate

    plan = args.plan or ("quick" if args.quick else "default")
    if args.quick and args.plan and args.plan != "quick":
        raise KimaValueError("--quick", f"contradicts --plan {args.plan}")
    rep = calibrate(soil_file=args.soil_fe, out=args.out, plan=plan, deep=args.deep, scheduler=args.scheduler,
                    n_workers=args.workers, runner=args.runner, cache_dir=args.cache, report_dir=args.report,
                    progress=not args.no_progress, timeout=args.timeout)
    s = rep["soil"]
    print(f"{Path(args.out)}: kc {s['kc'] / 1e3:.4g} kPa/m^(n-1), kphi {s['kphi'] / 1e3:.5g} kPa/m^n, "
          f"n {s['n']:.4g}, cs {s['cs']:.4g} N s/m, c {s['c'] / 1e3:.4g} kPa, phi {s['phi'] * 57.29577951308232:.4g} deg, "
          f"K {s['Kx'] * 1e3:.4g} mm, ku {s['ku'] / 1e6:.4g} MPa/m, reload_damping {s['reload_damping']:.4g} s/m, "
          f"reload_ratio {s['reload_ratio']:.4g}; "
          f"runs {rep['sweep']['counts']}")
    return 0


def _mesh_study(args):
    from .calibrate import mesh_study

    rep = mesh_study(args.soil_fe, args.out, h_fine=args.h, widths=args.widths, speed=args.speed, flow=args.flow,
                     scheduler=args.scheduler, n_workers=args.workers)
    print(f"{Path(args.out) / 'mesh_study.md'}: runs {rep['sweep']['counts']}, wall {rep['wall_s']:.0f} s")
    return 0


def _shear_mesh_study(args):
    from .calibrate import shear_mesh_study

    rep = shear_mesh_study(args.soil_fe, args.out, h_fine=args.h, pressures=args.pressures, travel=args.travel,
                           scheduler=args.scheduler, n_workers=args.workers)
    print(f"{Path(args.out) / 'shear_mesh_study.md'}: runs {rep['sweep']['counts']}, wall {rep['wall_s']:.0f} s")
    return 0


def _sweep_check(args):
    from .sweep import probe_task, run_sweep

    cases = [{"x": float(i), "work": 200_000} for i in range(args.tasks)]
    res = run_sweep(probe_task, cases, args.cache, scheduler=args.scheduler, desc="probe tasks")
    pids = sorted({r["result"]["pid"] for r in res.records if r["result"]})
    print(f"{res.counts}; {len(pids)} worker process(es); wall {res.wall_s:.2f} s", file=sys.stdout)
    return 0 if not res.failed else 1
