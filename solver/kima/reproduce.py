"""Reproduction of the seed's KIMA results (ch. 4.3, Tables 4.3-4.6) with PNG plots.

Puts the model (seed Table 4.1 tire, Table 4.2 soil, 700 kPa) next to the
seed's own results rebuilt from its power-law and Magic Formula fits, for the
documented default k_r, c1, c2 and for the identified preset
``solver/data/soil_upland_sandy_loam_identified.toml``
(:mod:`solver.kima.identify`).

>>> from solver.kima.reproduce import reproduce                 # doctest: +SKIP
>>> table = reproduce("out/reproduce")                            # doctest: +SKIP

Command line: ``python -m solver.kima.reproduce --out DIR`` or
``kima model reproduce --out DIR``.
"""

import argparse
import csv
import json
import math
import sys
from pathlib import Path

import numpy as np

from ..model import Soil, Tire
from .identify import PRESET_PATH, IdentifyConfig, model_values, seed_targets

__all__ = ["reproduce", "load_identified", "qualitative_findings", "format_blocks", "main"]


def load_identified(path=None):
    """The identified soil preset (seed Table 4.2 with fitted kr, c1, c2).

    Parameters
    ----------
    path : path, optional
        TOML file; default ``solver/data/soil_upland_sandy_loam_identified.toml``.

    Returns
    -------
    Soil
    """
    return Soil.from_toml(path or PRESET_PATH)


def qualitative_findings(tire, soil, speed=1.0):
    """Check the seed's qualitative findings of ch. 4.3 for one soil.

    Parameters
    ----------
    tire : Tire
        Tire (SI).
    soil : Soil
        Soil (SI).
    speed : float
        Travel speed [m/s].

    Returns
    -------
    dict
        name -> {"holds": bool, "detail": str}.
    """
    from .api import sweep

    out = {}
    L = np.array([10e3, 20e3, 30e3, 40e3])
    rr = sweep(tire, soil, L, 0.0, 0.0, speed, mode="rigid")
    rd = sweep(tire, soil, L, 0.0, 0.0, speed, mode="deformable")
    ok = bool(np.all(rd.sinkage + rd.deflection < rr.sinkage) and np.all(rd.sinkage < rr.sinkage))
    out["deformable_sinks_less"] = {"holds": ok, "detail": (
        f"30 kN: rigid {rr.sinkage[2] * 1e3:.1f} mm, deformable total "
        f"{(rd.sinkage[2] + rd.deflection[2]) * 1e3:.1f} mm, soil {rd.sinkage[2] * 1e3:.1f} mm")}
    s = np.array([0.3, 0.4, 0.6, 0.8])
    lines, hold = [], True
    for mode in ("rigid", "deformable"):
        for load in (20e3, 30e3):
            d = sweep(tire, soil, load, s, 0.0, speed, mode=mode)
            b = sweep(tire, soil, load, -s, 0.0, speed, mode=mode)
            hold &= bool(np.all(np.abs(b.Fx) > np.abs(d.Fx)))
            lines.append(f"{mode} {load / 1e3:g} kN |i|=0.4: brake {b.Fx[1] / 1e3:.2f} kN, drive "
                         f"{d.Fx[1] / 1e3:.2f} kN")
    d = sweep(tire, soil, 30e3, 0.1, 0.0, speed, mode="rigid")
    b = sweep(tire, soil, 30e3, -0.1, 0.0, speed, mode="rigid")
    lines.append(f"not at |i|=0.1 (free-rolling traction offset): rigid 30 kN brake "
                 f"{float(b.Fx) / 1e3:.2f} kN, drive {float(d.Fx) / 1e3:.2f} kN")
    out["braking_exceeds_drawbar_pull_above_0.3"] = {"holds": hold, "detail": "; ".join(lines)}
    hold, lines = True, []
    for mode in ("rigid", "deformable"):
        a = np.radians([0.0, 5.0, 10.0, 20.0])
        f = sweep(tire, soil, 30e3, 0.3, a, speed, mode=mode)
        hold &= bool(np.all(np.diff(f.Fx) < 0.0))
        g = sweep(tire, soil, 30e3, np.array([0.0, 0.2, 0.4, 0.6]), math.radians(10.0), speed, mode=mode)
        hold &= bool(np.all(np.diff(np.abs(g.Fy)) < 0.0))
        lines.append(f"{mode}: Fx(i=0.3) at 0/5/10/20 deg {np.round(f.Fx / 1e3, 2).tolist()} kN; "
                     f"|Fy|(10 deg) at i=0/0.2/0.4/0.6 {np.round(np.abs(g.Fy) / 1e3, 2).tolist()} kN")
    out["fx_falls_with_alpha_fy_falls_with_slip"] = {"holds": hold, "detail": "; ".join(lines)}
    hold, lines = True, []
    for mode in ("rigid", "deformable"):
        ss = np.array([-0.6, -0.3, 0.0, 0.3, 0.6])
        r = sweep(tire, soil, 30e3, ss, 0.0, speed, mode=mode)
        hold &= bool(np.all(np.diff(r.sinkage) > 0.0))
        lines.append(f"{mode} sinkage at i=-0.6..0.6: {np.round(r.sinkage * 1e3, 1).tolist()} mm")
    out["sinkage_grows_with_slip"] = {"holds": hold, "detail": "; ".join(lines)}
    d = sweep(tire, soil, 30e3, np.array([0.2, 0.4, 0.6]), 0.0, speed, mode="deformable")
    r = sweep(tire, soil, 30e3, np.array([0.2, 0.4, 0.6]), 0.0, speed, mode="rigid")
    out["deformable_more_drawbar_pull"] = {"holds": bool(np.all(d.Fx > r.Fx)), "detail": (
        f"30 kN i=0.2/0.4/0.6: deformable {np.round(d.Fx / 1e3, 2).tolist()} kN, rigid "
        f"{np.round(r.Fx / 1e3, 2).tolist()} kN")}
    a = np.radians([5.0, 10.0, 20.0])
    d = sweep(tire, soil, 30e3, 0.0, a, speed, mode="deformable")
    r = sweep(tire, soil, 30e3, 0.0, a, speed, mode="rigid")
    out["deformable_smaller_mz"] = {"holds": bool(np.all(np.abs(d.Mz) < np.abs(r.Mz))), "detail": (
        f"30 kN 5/10/20 deg: |Mz| deformable {np.round(np.abs(d.Mz), 0).tolist()} N m, rigid "
        f"{np.round(np.abs(r.Mz), 0).tolist()} N m")}
    return out


def _plot_tables(out_dir, targets, sets, tire, soil_id, speed):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .api import sweep

    files = []
    styles = {"defaults": dict(ls="--", lw=1.2), "identified": dict(ls="-", lw=0, marker="o", ms=4)}
    # Table 4.3
    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    for j, t in enumerate(targets):
        if not t.name.startswith("sinkage"):
            continue
        col = f"C{j}"
        ax.plot(t.y * 1e3, t.x / 1e3, color=col, lw=2, alpha=0.5, label=f"seed {t.label}")
        for name, vals in sets.items():
            ax.plot(vals[j] * 1e3, t.x / 1e3, color=col, label=f"model {name}", **styles[name])
    ax.set_xlabel("sinkage [mm]")
    ax.set_ylabel("wheel load [kN]")
    ax.set_title("Seed Table 4.3: load vs sinkage (rolling, i = 0)")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    files.append(_save(fig, out_dir / "table_4_3_sinkage.png"))
    for q, table, xlab, ylab, xs in (("fx", "4.4", "slip [-]", "Fx/Fz [-]", 1.0),
                                      ("fy", "4.5", "slip angle [deg]", "Fy/Fz [-]", 180 / math.pi),
                                      ("mz", "4.6", "slip angle [deg]", "Mz/Fz", 180 / math.pi)):
        fig, axs = plt.subplots(2, 2, figsize=(9, 7), sharex=True)
        k = 0
        for j, t in enumerate(targets):
            if t.name != q:
                continue
            a = axs.flat[k]
            k += 1
            a.plot(t.x * xs, t.y, "k-", lw=2, alpha=0.5, label="seed (MF fit)")
            for name, vals in sets.items():
                a.plot(t.x * xs, vals[j], color="C0" if name == "identified" else "C1",
                       label=f"model {name}" + (" [m]" if q == "mz" else ""), **styles[name])
            a.set_title(t.label, fontsize=9)
            a.grid(alpha=0.3)
            a.set_xlabel(xlab)
            a.set_ylabel(ylab + (" (seed: unit not stated)" if q == "mz" else ""), fontsize=8)
        axs.flat[0].legend(fontsize=7)
        fig.suptitle(f"Seed Table {table}")
        fig.tight_layout()
        files.append(_save(fig, out_dir / f"table_{table.replace('.', '_')}_{q}.png"))
    # combined slip at the identified preset (seed figs. 4.19, 4.22)
    fig, axs = plt.subplots(1, 2, figsize=(10, 4))
    s = np.linspace(-0.8, 0.8, 33)
    for deg in (0.0, 5.0, 10.0, 20.0):
        for mode, ls in (("rigid", "--"), ("deformable", "-")):
            r = sweep(tire, soil_id, 30e3, s, math.radians(deg), speed, mode=mode)
            axs[0].plot(s, r.Fx / 1e3, ls=ls, label=f"{mode[0].upper()}. {deg:g} deg")
    a = np.radians(np.linspace(-20, 20, 41))
    for sl in (0.0, 0.2, 0.4):
        for mode, ls in (("rigid", "--"), ("deformable", "-")):
            r = sweep(tire, soil_id, 30e3, sl, a, speed, mode=mode)
            axs[1].plot(np.degrees(a), r.Fy / 1e3, ls=ls, label=f"{mode[0].upper()}. i={sl:g}")
    axs[0].set_xlabel("slip [-]")
    axs[0].set_ylabel("Fx [kN]")
    axs[1].set_xlabel("slip angle [deg]")
    axs[1].set_ylabel("Fy [kN]")
    for ax in axs:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6, ncol=2)
    fig.suptitle("Combined slip at 30 kN, identified preset (cf. seed figs. 4.19, 4.22)")
    fig.tight_layout()
    files.append(_save(fig, out_dir / "combined_slip_identified.png"))
    return files


def _save(fig, path):
    import matplotlib.pyplot as plt

    fig.savefig(path, dpi=110)
    plt.close(fig)
    return str(path)


def reproduce(out_dir, show_plot=False, soil=None, tire=None, config=None):
    """Model vs seed for Tables 4.3-4.6: PNG plots, difference table, qualitative findings.

    Parameters
    ----------
    out_dir : path
        Output folder (created): ``table_4_3_sinkage.png``, ``table_4_4_fx.png``,
        ``table_4_5_fy.png``, ``table_4_6_mz.png``, ``combined_slip_identified.png``,
        ``differences.csv`` (every point), ``summary.json``.
    show_plot : bool
        Open the figures in a window (needs an interactive backend); default off.
    soil : Soil, optional
        The identified soil; default the shipped preset (:func:`load_identified`).
    tire : Tire, optional
        Default seed Table 4.1 tire.
    config : IdentifyConfig, optional
        Operating points and options (as used by the identification).

    Returns
    -------
    dict
        ``{"soil": {...}, "blocks": [...], "points": [...], "qualitative": {...}, "plots": [...]}``;
        ``blocks`` rows: label, name, mode, table, unit, rms_defaults, rms_identified,
        max_abs_identified, value_at_max_x (seed, defaults, identified).
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    tire = tire or Tire.bridgestone_10_00_20()
    soil_id = soil or load_identified()
    soil_def = Soil.upland_sandy_loam()
    config = config or IdentifyConfig()
    targets = seed_targets(config)
    sets = {"defaults": model_values(tire, soil_def, targets, config),
            "identified": model_values(tire, soil_id, targets, config)}
    blocks, points = [], []
    for j, t in enumerate(targets):
        if t.name == "order":  # qualitative target: reported under "qualitative"
            continue
        rel = t.name.startswith("sinkage")
        errs = {}
        for name, vals in sets.items():
            v = vals[j]
            errs[name] = (v / t.y - 1.0) if rel else (v - t.y)
        blocks.append({
            "label": t.label, "name": t.name, "mode": t.mode, "table": t.table,
            "unit": "relative" if rel else ("[-]" if t.name != "mz" else "model m - seed (unit?)"),
            "rms_defaults": float(np.sqrt(np.mean(errs["defaults"] ** 2))),
            "rms_identified": float(np.sqrt(np.mean(errs["identified"] ** 2))),
            "max_abs_identified": float(np.max(np.abs(errs["identified"]))),
            "seed_at_max_x": float(t.y[-1]), "defaults_at_max_x": float(sets["defaults"][j][-1]),
            "identified_at_max_x": float(sets["identified"][j][-1])})
        for k in range(t.x.size):
            points.append({"block": t.label, "table": t.table, "quantity": t.name, "mode": t.mode,
                           "load_N": float(t.loads[k]), "slip": float(t.slips[k]),
                           "slip_angle_deg": float(math.degrees(t.slip_angles[k])),
                           "seed": float(t.y[k]), "model_defaults": float(sets["defaults"][j][k]),
                           "model_identified": float(sets["identified"][j][k])})
    qual = qualitative_findings(tire, soil_id, config.speed)
    plots = _plot_tables(out_dir, targets, sets, tire, soil_id, config.speed)
    with open(out_dir / "differences.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(points[0].keys()))
        w.writeheader()
        w.writerows(points)
    result = {"soil": {"kr": soil_id.kr, "c1": soil_id.c1, "c2": soil_id.c2, "name": soil_id.name},
              "defaults": {"kr": soil_def.kr, "c1": soil_def.c1, "c2": soil_def.c2},
              "blocks": blocks, "points": points, "qualitative": qual, "plots": plots}
    with open(out_dir / "summary.json", "w") as fh:
        json.dump({k: v for k, v in result.items() if k != "points"}, fh, indent=2)
    if show_plot:  # pragma: no cover - interactive
        import matplotlib.image as mpimg
        import matplotlib.pyplot as plt

        for f in plots:
            plt.figure()
            plt.imshow(mpimg.imread(f))
            plt.axis("off")
        plt.show()
    return result


def format_blocks(result):
    """The per-block difference table as Markdown text."""
    lines = ["| block | unit | rms (Table 4.2 defaults) | rms (identified) | max abs (identified) |",
             "|---|---|---|---|---|"]
    for b in result["blocks"]:
        lines.append(f"| {b['label']} | {b['unit']} | {b['rms_defaults']:.3f} | "
                     f"{b['rms_identified']:.3f} | {b['max_abs_identified']:.3f} |")
    return "\n".join(lines)


def main(argv=None):
    """``python -m solver.kima.reproduce --out DIR``: write plots and tables, print the summary."""
    ap = argparse.ArgumentParser(prog="python -m solver.kima.reproduce",
                                 description="KIMA model vs the seed's Tables 4.3-4.6")
    ap.add_argument("--out", required=True, help="output folder")
    ap.add_argument("--soil", default=None, help="identified soil TOML (default: shipped preset)")
    args = ap.parse_args(argv)
    res = reproduce(args.out, soil=load_identified(args.soil) if args.soil else None)
    print(format_blocks(res))
    for name, q in res["qualitative"].items():
        print(f"{'holds' if q['holds'] else 'FAILS'}: {name}: {q['detail']}")
    print(f"wrote {len(res['plots'])} plots, differences.csv and summary.json to {args.out}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
