"""``kima model ...`` sub-commands: one steady operating point, the seed reproduction, the identification.

::

    kima model steady --load 30e3 --slip 0.2 --slip-angle-deg 5 --mode deformable [--soil identified]
    kima model reproduce --out DIR
    kima model identify --out DIR [--write-preset]

``steady`` prints one JSON object (SI units, docs/design.md §2 signs).  An operating point the model
cannot reach (the wheel sinks to its radius or the carcass to the rim) is an error (exit 1)
unless ``--allow-clamped`` is given; then the clamped result is printed with a warning.
"""

import json
import math
import sys

__all__ = ["register"]

_SOILS = ("upland_sandy_loam", "identified", "test_field", "test_field_seed")


def _soil(name):
    from ..model import Soil

    if name == "upland_sandy_loam":
        return Soil.upland_sandy_loam()
    if name == "identified":
        from .reproduce import load_identified

        return load_identified()
    if name in ("test_field", "test_field_seed"):
        return Soil.presets()[name]()
    return Soil.from_toml(name)


def _tire(name):
    from ..model import Tire

    if name in (None, "bridgestone_10_00_20"):
        return Tire.bridgestone_10_00_20()
    return Tire.from_toml(name)


def _cmd_steady(args):
    from ..errors import KimaValueError
    from ..model import ModelConfig, check_finite
    from .api import _clamp_reason, steady_state

    cfg = ModelConfig(mode=args.mode, soil_damping=not args.no_damping, braking=args.braking)
    deg = check_finite("--slip-angle-deg", args.slip_angle_deg)
    if abs(deg) >= 90.0:
        raise KimaValueError("--slip-angle-deg", f"|slip angle| must be < 90 deg, got {deg:g} deg")
    r = steady_state(_tire(args.tire), _soil(args.soil), load=args.load, slip=args.slip,
                     slip_angle=math.radians(deg), speed=args.speed, config=cfg,
                     allow_clamped=args.allow_clamped)
    if r.clamped:
        print(f"kima: warning: not a reachable steady state ({_clamp_reason(r.flags)}): the JSON is the "
              f"clamped contact, Fz = {r.Fz:g} N for a load of {args.load:g} N", file=sys.stderr)
    d = {k: getattr(r, k) for k in ("Fx", "Fy", "Fz", "My", "Mz", "Rc", "sinkage", "deflection",
                                    "total_sinkage", "slip", "slip_angle", "contact_length", "theta1",
                                    "theta2", "R", "rut_depth", "clamped", "flags", "mode")}
    print(json.dumps(d, indent=2))
    return 0


def _cmd_reproduce(args):
    from .reproduce import format_blocks, load_identified, reproduce

    soil = load_identified(args.soil) if args.soil else None
    res = reproduce(args.out, soil=soil)
    print(format_blocks(res))
    for name, q in res["qualitative"].items():
        print(f"{'holds' if q['holds'] else 'FAILS'}: {name}: {q['detail']}")
    print(f"wrote {len(res['plots'])} plots, differences.csv and summary.json to {args.out}")
    return 0


def _cmd_identify(args):
    from pathlib import Path

    from .identify import IdentifyConfig, identify, write_preset

    cfg = IdentifyConfig(w_sinkage=args.w_sinkage, w_fx=args.w_fx, w_fy=args.w_fy, w_mz=args.w_mz,
                         w_order=args.w_order)
    res = identify(config=cfg, progress=True)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    path = write_preset(res, out / "soil_upland_sandy_loam_identified.toml")
    if args.write_preset:
        write_preset(res)
    with open(out / "identify.json", "w") as fh:
        json.dump(res.as_dict(), fh, indent=2)
    print(json.dumps({"params": res.params, "at_bound": res.at_bound, "cost": res.cost,
                      "cost_default": res.cost_default, "preset": str(path)}, indent=2))
    for b in res.blocks:
        print(f"{b['label']:40s} rms default {b['rms_default']:.4f}  identified {b['rms_identified']:.4f}")
    return 0


def register(subparsers):
    """Add ``kima model {steady,reproduce,identify}`` to the top-level sub-parsers."""
    p = subparsers.add_parser("model", help="KIMA analytical model: steady state, seed reproduction, "
                                            "identification")
    sub = p.add_subparsers(dest="model_command")

    s = sub.add_parser("steady", help="one steady operating point (prints JSON, SI)")
    s.add_argument("--load", type=float, required=True, help="wheel load [N]")
    s.add_argument("--slip", type=float, default=0.0, help="longitudinal slip [-], eq. 4.22")
    s.add_argument("--slip-angle-deg", type=float, default=0.0, help="slip angle [deg]")
    s.add_argument("--speed", type=float, default=1.0, help="travel speed [m/s]")
    s.add_argument("--mode", default="deformable", choices=("rigid", "deformable", "auto"))
    s.add_argument("--soil", default="upland_sandy_loam",
                   help=f"one of {', '.join(_SOILS)} or a soil TOML file")
    s.add_argument("--tire", default=None, help="tire TOML (default: seed Table 4.1)")
    s.add_argument("--braking", default="seed", choices=("seed", "exact"))
    s.add_argument("--no-damping", action="store_true", help="switch the soil damping (eq. 4.3) off")
    s.add_argument("--allow-clamped", action="store_true",
                   help="print a clamped (unreachable) point with a warning instead of failing")
    s.set_defaults(func=_cmd_steady)

    r = sub.add_parser("reproduce", help="model vs seed Tables 4.3-4.6 (plots, difference table)")
    r.add_argument("--out", required=True, help="output folder")
    r.add_argument("--soil", default=None, help="identified soil TOML (default: shipped preset)")
    r.set_defaults(func=_cmd_reproduce)

    i = sub.add_parser("identify", help="least-squares fit of kr, c1, c2 to the seed's Tables 4.3-4.6")
    i.add_argument("--out", required=True, help="output folder (preset TOML, identify.json)")
    i.add_argument("--write-preset", action="store_true",
                   help="also overwrite the shipped solver/data/soil_upland_sandy_loam_identified.toml")
    i.add_argument("--w-sinkage", type=float, default=1.0)
    i.add_argument("--w-fx", type=float, default=1.0)
    i.add_argument("--w-fy", type=float, default=1.0)
    i.add_argument("--w-mz", type=float, default=0.0)
    i.add_argument("--w-order", type=float, default=1.0)
    i.set_defaults(func=_cmd_identify)

    def _help(args, _p=p):
        _p.print_help()
        return 2

    p.set_defaults(func=_help)
