"""``kima run``, ``kima modal`` and ``kima demo`` (registered by :mod:`solver.cli`)."""

import sys
from pathlib import Path
from ..errors import KimaValueError

__all__ = ["register", "DEFAULT_SCENARIO", "DEMO_OUT", "demo"]

_REPO = Path(__file__).resolve().parents[2]
#: the scenario ``kima demo`` runs
DEFAULT_SCENARIO = _REPO / "scenarios" / "single_wheel_34kN_500kPa.toml"
#: where ``kima demo`` writes by default (``out/`` is git-ignored)
DEMO_OUT = "out/demo"


def register(subparsers):
    """Add ``run`` and ``demo`` to the ``kima`` sub-command parsers."""
    p = subparsers.add_parser("run", help="run a co-simulation scenario (scenarios/*.toml)")
    p.add_argument("scenario", help="scenario TOML file")
    p.add_argument("--out", required=True, help="output folder (result.csv, summary.json, PNGs)")
    p.add_argument("--backend", choices=("fmu", "direct"), default=None,
                   help="tire backend (default: the scenario's, normally the FMU)")
    p.add_argument("--fmu", default=None, help="FMU file (default: dist/KimaTire.fmu, built if missing)")
    p.add_argument("--macro-step", type=float, default=None, help="override the macro step [s]")
    p.add_argument("--step-study", action="store_true", help="also rerun at h/2 and h/4")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.add_argument("--ssp", action="store_true",
                   help="excavator: also write the SSP, run it with libcosim and compare with the fmpy master")
    p.add_argument("--soil", default=None,
                   help="soil preset or Soil property file (e.g. from kima fe calibrate) for every variant, "
                        "replacing the scenario's [soil] preset/file")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_run)
    m = subparsers.add_parser("modal", help="eigenfrequencies and damping ratios of a scenario at an operating point")
    m.add_argument("scenario", help="scenario TOML file")
    m.add_argument("--t-op", type=float, default=None, help="operating time [s] (default: 0.9 t_end)")
    m.add_argument("--variant", default=None, help="variant name (default: the first)")
    m.add_argument("--backend", choices=("fmu", "direct"), default="direct",
                   help="tire backend (default: direct, the model the FMU wraps)")
    m.add_argument("--macro-step", type=float, default=None, help="override the macro step [s]")
    m.add_argument("--fmax", type=float, default=20.0, help="list modes up to this frequency [Hz]")
    m.add_argument("--quiet", action="store_true", help="no progress bar")
    m.set_defaults(func=_cmd_modal)
    d = subparsers.add_parser("demo", help="build the FMU if needed and run the default scenario")
    d.add_argument("--out", default=DEMO_OUT, help=f"output folder (default: {DEMO_OUT}, git-ignored)")
    d.add_argument("--quiet", action="store_true", help="no progress bar and no status lines")
    d.set_defaults(func=_cmd_demo)


def _report(summary, out):
    print(f"scenario {summary['scenario']} ({summary['rig']}): results in {out}")
    if "ssp_comparison" in summary:
        c = summary["ssp_comparison"]
        worst = max(c["max_rel_diff"].items(), key=lambda kv: kv[1])
        print(f"  SSP (libcosim) vs fmpy master (Jacobi, fixed Jacobian): largest difference "
              f"{worst[1]:.2e} of the channel range ({worst[0]}); SSP in {c['ssp_dir']}")
    for name, s in summary["variants"].items():
        st = s.get("steady")
        line = f"  {name}: wall {s['wall_s']:.2f} s (x{s['real_time_factor']:.1f} real time)"
        if st:
            line += (f", steady Fx {st['Fx'] / 1e3:.2f} kN, Fz {st['Fz'] / 1e3:.2f} kN, "
                     f"sinkage {st['sinkage'] * 1e3:.1f} mm, rut {st['rut_depth'] * 1e3:.1f} mm, "
                     f"slip {st['slip']:.4f}")
        print(line)
        cmp_ = s.get("comparison")
        if cmp_:
            print(f"    vs seed measurement: resisting force {cmp_['resisting_force_model_N'] / 1e3:.2f} kN "
                  f"(measured {cmp_['resisting_force_measured_N'] / 1e3:.2f} kN, "
                  f"{cmp_['resisting_force_rel_error'] * 100:+.0f} %), rut depth "
                  f"{cmp_['rut_depth_model_m'] * 1e3:.1f} mm (measured {cmp_['rut_depth_measured_m'] * 1e3:.1f} mm, "
                  f"{cmp_['rut_depth_rel_error'] * 100:+.0f} %)")


def _cmd_run(args):
    from .scenario import run_scenario

    summary = run_scenario(args.scenario, args.out, backend=args.backend, fmu=args.fmu,
                           macro_step=args.macro_step, progress=not args.quiet, plots=not args.no_plots,
                           step_study=args.step_study, ssp=args.ssp, soil=args.soil)
    _report(summary, args.out)
    return 0


def _cmd_modal(args):
    from .modal import format_modes, modal_analysis
    from .scenario import build_variant, load_scenario

    scn = load_scenario(args.scenario)
    names = [n for n, _ in scn.variants]
    name = args.variant or names[0]
    if name not in names:
        raise KimaValueError("variant", f"{name!r} not in {names}")
    tables = dict(scn.variants)[name]
    v = build_variant(scn, tables, backend=args.backend, macro_step=args.macro_step)
    t_op = 0.9 * scn.t_end if args.t_op is None else args.t_op
    if not 0.0 < t_op <= scn.t_end:
        raise KimaValueError("t_op", f"must be in (0, t_end = {scn.t_end}] s, got {t_op}")
    if not args.quiet:
        print(f"kima modal: {scn.name}:{name}, running to t = {t_op} s, then linearising", file=sys.stderr)
    ms = modal_analysis(v["mech"], v["make_tires"](), t_op, v["master"], progress=not args.quiet)
    print(f"{scn.name}:{name}: the one-macro-step map linearised at t = {t_op} s "
          f"(state: q, u, tire deflection and transient slips)")
    print(format_modes(ms, args.fmax))
    return 0


def _status(msg, on):
    if on:
        print(f"kima demo: {msg}", file=sys.stderr, flush=True)


def demo(out=DEMO_OUT, progress=True):
    """Build the FMU if needed and run the default scenario into ``out``; return the summary.

    With ``progress`` it says on stderr what it is doing (the first run builds the FMU and
    compiles the numba kernels: tens of seconds without other output).
    """
    import time

    from .backends import find_fmu
    from .scenario import run_scenario

    _status("checking dist/KimaTire.fmu; a first (or stale) build bundles the package and precompiles "
            "its numba kernels, about 20-60 s ...", progress)
    t0 = time.perf_counter()
    fmu = find_fmu(None, build=True)
    _status(f"FMU ready: {fmu} ({time.perf_counter() - t0:.1f} s)", progress)
    _status(f"running {DEFAULT_SCENARIO.name} into {out}; the FMU loads numba in its first step "
            "(a few seconds) ...", progress)
    return run_scenario(DEFAULT_SCENARIO, out, backend="fmu", fmu=fmu, progress=progress)


def _cmd_demo(args):
    summary = demo(args.out, progress=not args.quiet)
    _report(summary, args.out)
    return 0


if __name__ == "__main__":  # pragma: no cover
    from ..cli import main

    sys.exit(main())
