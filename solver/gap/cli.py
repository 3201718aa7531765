"""``kima gap`` and ``kima gap-benchmark`` sub-commands."""

import dataclasses
import sys
import tomllib
from pathlib import Path

from ..errors import KimaFileError, KimaValueError
from ..model import Soil

__all__ = ["register", "load_base_config", "make_base_from_args"]

_SOILS = tuple(sorted(Soil.presets()))


def load_base_config(path):
    """Read a :class:`~solver.model.ModelConfig` from TOML (``[config]`` table or top level)."""
    from ..model import ModelConfig

    path = Path(path)
    if not path.is_file():
        raise KimaFileError(f"{path}: file not found")
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise KimaFileError(f"{path}: not valid TOML ({exc})") from None
    data = data.get("config", data)
    known = {f.name for f in dataclasses.fields(ModelConfig)}
    bad = sorted(set(data) - known)
    if bad:
        raise KimaFileError(f"{path}: unknown key(s) {bad}; ModelConfig has {sorted(known)}")
    return ModelConfig(**data)


def make_base_from_args(args):
    """Base model from the command-line options."""
    from ..model import ModelConfig, Tire
    from .base import ClosedFormBase, KimaBase

    tire = Tire.from_toml(args.tire) if args.tire else Tire.bridgestone_10_00_20()
    if args.soil in _SOILS:
        soil = getattr(Soil, args.soil)()
    elif args.soil:
        soil = Soil.from_toml(args.soil)
    else:
        soil = Soil.test_field_seed()
    cfg = load_base_config(args.base_config) if args.base_config else ModelConfig()
    if args.mode:
        cfg = cfg.replace(mode=args.mode)
    if args.no_damping:
        cfg = cfg.replace(soil_damping=False)
    if args.base == "closed_form":
        return ClosedFormBase(tire, soil, damping=cfg.soil_damping)
    return KimaBase(tire, soil, cfg, pressure_law=not args.no_pressure_law)


def _split(text):
    if text is None:
        return None
    if text.strip().lower() in ("none", ""):
        return ()
    return tuple(t.strip() for t in text.split(",") if t.strip())


def _cmd_gap(args):
    from . import combine, load_campaign
    from .diagnose import GapConfig, diagnose
    from .report import write_report
    from .transient import diagnose_transient, is_timeseries, load_runs, write_transient_report

    base = make_base_from_args(args)
    paths = [Path(p) for p in args.data]
    if any(is_timeseries(p) for p in paths):
        if args.control:
            raise KimaValueError("--control", "the control-aware diagnosis takes steady campaigns, not time series")
        runs = load_runs(paths)
        an = diagnose_transient(runs, base)
        rep = write_transient_report(an, args.out, plots=not args.no_plots)
    else:
        kw = {}
        if args.recalibrate is not None:
            kw["recalibrate"] = _split(args.recalibrate)
        if args.candidates is not None:
            kw["candidates"] = _split(args.candidates)
        for k in ("noise_frac", "max_effects", "max_folds"):
            if getattr(args, k) is not None:
                kw[k] = getattr(args, k)
        cfg = GapConfig(**kw)
        camp = combine([load_campaign(p) for p in paths])
        if args.control:
            from .control import diagnose_with_control

            ctl = combine([load_campaign(p) for p in args.control])
            an = diagnose_with_control(camp, ctl, base, cfg)
        else:
            an = diagnose(camp, base, cfg, progress=None)
        rep = write_report(an, args.out, plots=not args.no_plots)
    from .report import exit_text

    print(exit_text(rep["verdict"]))
    print(f"report: {Path(args.out) / 'report.json'}")
    return 0


def _check_only(only, small):
    """Refuse ``--only`` entries that match no benchmark scenario (before anything runs or is written)."""
    import numpy as np

    from .benchmark import scenarios

    labels = [lab for lab, _, _ in scenarios(np.random.default_rng(0), small)]
    bad = [o for o in only if not any(lab == o or lab.startswith(o + "/") for lab in labels)]
    if bad:
        known = sorted({lab.split("/")[0] for lab in labels} | set(labels))
        raise KimaValueError("--only", f"no benchmark scenario matches {bad}; scenarios are {known}")


def _cmd_benchmark(args):
    from .benchmark import format_summary, run_benchmark

    if args.seeds < 1:
        raise KimaValueError("seeds", f"must be >= 1, got {args.seeds}")
    _check_only(_split(args.only) or (), args.small_size)
    res = run_benchmark(args.seeds, out=args.out, base=args.base, only=_split(args.only) or None,
                        progress=True, lean=args.lean, small=args.small_size)
    print(format_summary(res))
    print(f"written: {Path(args.out) / 'benchmark.json'}")
    return 0


def register(subparsers):
    """Add ``gap`` and ``gap-benchmark`` to the ``kima`` command."""
    p = subparsers.add_parser("gap", help="sim-to-real gap diagnosis of a campaign against the KIMA model",
                              description="Where the gap lies, which candidate effect explains it and how far "
                                          "it shrinks (docs/gap.md).")
    p.add_argument("data", nargs="+", help="campaign CSV file(s) (docs/design.md §8); time-series runs have time_s")
    p.add_argument("--out", required=True, help="output folder (report.json, report.md, PNG plots)")
    p.add_argument("--tire", help="tire TOML (default: Bridgestone 10.00-20, seed Table 4.1)")
    p.add_argument("--soil", help=f"soil TOML or preset {_SOILS} (default test_field_seed: seed Tables 7.1/7.2, the soil of the documented real cases)")
    p.add_argument("--base-config", help="ModelConfig TOML of the base model")
    p.add_argument("--mode", choices=("rigid", "deformable", "auto"), help="override the base mode")
    p.add_argument("--no-damping", action="store_true", help="run the base without soil damping")
    p.add_argument("--no-pressure-law", action="store_true",
                   help="keep the tire's K_t, D_t at every inflation_kPa (default: the tire preset's pressure "
                        "law, Tire.at_pressure, 500/700 kPa)")
    p.add_argument("--base", choices=("kima", "closed_form"), default="kima",
                   help="base model (closed_form: cheap stand-in, for tests)")
    p.add_argument("--recalibrate", help="nuisance groups re-fitted with every model, comma separated "
                                         "(stiffness,friction,shear_modulus; 'none' for none; default all)")
    p.add_argument("--candidates", help="candidate keys, comma separated (default all)")
    p.add_argument("--noise-frac", type=float, help="known measurement noise as a fraction of channel RMS")
    p.add_argument("--max-effects", type=int, help="most effects in forward selection (default 2)")
    p.add_argument("--max-folds", type=int, help="most held-out folds (default 10)")
    p.add_argument("--control", nargs="+", metavar="CONTROL.csv",
                   help="control campaign(s) of a paired withheld-effect campaign (same operating points, every "
                        "cause but the withheld one): diagnosed first, its model and residual become the null of "
                        "the data (docs/gap.md \"Control-aware diagnosis\"); default off")
    p.add_argument("--no-plots", action="store_true", help="skip PNG plots")
    p.set_defaults(func=_cmd_gap)

    b = subparsers.add_parser("gap-benchmark", help="synthetic identification benchmark of kima gap")
    b.add_argument("--seeds", type=int, default=20, help="number of seeds (default 20)")
    b.add_argument("--out", required=True, help="output folder")
    b.add_argument("--base", choices=("kima", "closed_form"), default="kima")
    b.add_argument("--only", help="scenario prefixes, comma separated (e.g. negative_control,tread_lugs)")
    b.add_argument("--lean", action="store_true", help="harder design: 54 points, 5 %% noise")
    b.add_argument("--small-size", type=float, default=1.5,
                   help="size of the small effects in noise units (default 1.5)")
    b.set_defaults(func=_cmd_benchmark)


if __name__ == "__main__":  # pragma: no cover
    from ..cli import main

    sys.exit(main(["gap"] + sys.argv[1:]))
