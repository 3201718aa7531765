"""``kima mf ...`` sub-commands.

::

    kima mf fit --source kima [--tire T] [--soil S] [--loads 10e3 20e3 ...] [--inflation 500e3 700e3] --out table.csv
    kima mf fit --source csv DATA.csv [MORE.csv ...] [--label measured|fe] [--inflation P] --out table.csv
    kima mf check TABLE.csv [--partial]

``fit`` writes the table, ``<out>_report.json`` (R^2 and residuals of every
fit; errors vs KIMA for ``--source kima``) and PNG plots of data vs fit next
to the output (``<out>_fx.png`` ...).  A campaign with only some of the channels
(Fx_N, Fy_N, Mz_Nm, sinkage_m) gives a *partial* table: its fits, report and plots, not
a table MF mode can evaluate (docs/mf.md).
"""

import json
from pathlib import Path

__all__ = ["register"]


def _tire(name):
    from ..model import Tire

    if name in (None, "bridgestone_10_00_20"):
        return Tire.bridgestone_10_00_20()
    return Tire.from_toml(name)


def _soil(name):
    from ..model import Soil

    if name in (None, "upland_sandy_loam"):
        return Soil.upland_sandy_loam()
    if name in ("test_field", "test_field_seed"):
        return Soil.presets()[name]()
    if name == "identified":
        from ..kima.reproduce import load_identified

        return load_identified()
    return Soil.from_toml(name)


def _cmd_fit(args):
    from ..errors import KimaValueError
    from .build import FitOptions, SweepData, compare_kima, fit_table, kima_sweep_data, plot_fits
    from .table import write_table

    out = Path(args.out)
    opts = FitOptions(fy_model="5.20" if args.bulldozing else "4.23-odd", n_starts=args.starts)
    errors = None
    tire = _tire(args.tire)
    if args.source == "kima":
        if args.data:
            raise KimaValueError("data", "--source kima takes no data file")
        soil = _soil(args.soil)
        loads = args.loads or [10e3, 15e3, 20e3, 25e3, 30e3, 35e3, 40e3]
        infl = args.inflation or [tire.inflation_pressure]
        data = kima_sweep_data(tire, soil, loads, infl, mode=args.mode, speed=args.speed)
        table, report = fit_table(data, "kima", opts, progress=True)
        errors = {str(p): compare_kima(table, tire, soil, loads, p, mode=args.mode, speed=args.speed)
                  for p in infl}
        comments = [f"fitted by: kima mf fit --source kima (tire {tire.name}, soil {soil.name}, mode {args.mode}, "
                    f"speed {args.speed} m/s)"]
    else:
        if not args.data:
            raise KimaValueError("data", "--source csv needs the data file")
        infl = args.inflation[0] if args.inflation else None
        data = SweepData.from_csv(args.data if len(args.data) > 1 else args.data[0], inflation=infl, tire=tire)
        table, report = fit_table(data, args.label, opts, progress=True)
        comments = [f"fitted by: kima mf fit --source csv {' '.join(args.data)} (label {args.label}; "
                    f"channels {', '.join(data.channels)}{', sinkage' if data.sinkage is not None else ''})"]
        if table.missing:
            comments.append(f"partial table: no {', '.join(table.missing)} (read it with "
                            f"load_table(path, partial=True); MF mode needs fx, fy and the vertical law)")
    write_table(table, out, comments=comments)
    rep = out.with_name(out.stem + "_report.json")
    with open(rep, "w") as fh:
        json.dump({"fits": report, "errors_vs_kima_percent_of_load": errors}, fh, indent=1, default=float)
    files = [] if args.no_plots else plot_fits(table, data, out.with_suffix(""))
    worst = min((r["r2"] for r in report if r["kind"] == "pure"), default=float("nan"))
    print(f"wrote {out} ({len(table.records)} rows), {rep}" + (f", {len(files)} plots" if files else ""))
    print(f"  lowest R^2 of the pure-slip fits: {worst:.5f}")
    if table.missing:
        print(f"  partial table (no {', '.join(table.missing)}): the fits and plots, not a table MF mode "
              f"can run (it needs Fx_N, Fy_N and sinkage_m)")
    if errors:
        for p, e in errors.items():
            print(f"  {float(p) / 1e3:g} kPa, max |error| vs KIMA [% of load]: "
                  + ", ".join(f"{k} {v:.2f}" for k, v in e.items()))
    return 0


def _cmd_check(args):
    from .table import load_table

    t = load_table(args.table, partial=args.partial)
    for src in t.sources:
        s = t.select(src)
        print(f"{src}: inflations {[p / 1e3 for p in s.inflations]} kPa, loads "
              f"{[l / 1e3 for l in s.loads()]} kN" + (f"; partial: no {', '.join(s.missing)}" if s.missing else ""))
    return 0


def register(subparsers):
    """Add ``kima mf`` and its sub-commands to ``subparsers``."""
    p = subparsers.add_parser("mf", help="Magic Formula tables: fit, check")
    sub = p.add_subparsers(dest="mf_command")
    f = sub.add_parser("fit", help="fit an MF table to KIMA sweeps or to a data CSV (docs/design.md §8 columns)")
    f.add_argument("data", nargs="*", default=None,
                   help="campaign CSV file(s) with --source csv: load_N, slip, slip_angle_deg and any of "
                        "Fx_N, Fy_N, Mz_Nm (sinkage_m for the vertical law)")
    f.add_argument("--source", required=True, choices=("kima", "csv"))
    f.add_argument("--out", required=True, help="output table CSV")
    f.add_argument("--tire", default=None, help="tire TOML (default: seed Table 4.1, Bridgestone 10.00-20)")
    f.add_argument("--soil", default="upland_sandy_loam",
                   help="upland_sandy_loam, test_field, test_field_seed, identified or a soil TOML")
    f.add_argument("--loads", type=float, nargs="+", default=None, help="node loads [N] (default 10e3..40e3)")
    f.add_argument("--inflation", type=float, nargs="+", default=None, help="inflation pressures [Pa]")
    f.add_argument("--mode", default="deformable", choices=("rigid", "deformable", "auto"))
    f.add_argument("--speed", type=float, default=1.0, help="travel speed of the KIMA sweeps [m/s]")
    f.add_argument("--label", default="measured", choices=("measured", "fe", "kima"),
                   help="source label of the rows for --source csv")
    f.add_argument("--bulldozing", action="store_true", help="fit fy with eq. (5.20) instead of (4.23)")
    f.add_argument("--starts", type=int, default=8, help="least-squares starts per fit")
    f.add_argument("--no-plots", action="store_true")
    f.set_defaults(func=_cmd_fit)
    c = sub.add_parser("check", help="validate a table and list its nodes")
    c.add_argument("table")
    c.add_argument("--partial", action="store_true",
                   help="also accept a partial table (fits of a campaign with a subset of the channels)")
    c.set_defaults(func=_cmd_check)

    def _help(args, _p=p):
        _p.print_help()
        return 2

    p.set_defaults(func=_help)
