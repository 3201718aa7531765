"""An FE-made MF table against the seed's FE Tables 5.11 / 5.12 (chapter-5 soil).

The seed's fits evaluated at the slips and slip angles it tabulates are the
package's campaigns ``solver/data/gap/fe_longitudinal.csv`` (Table 5.11, Fx) and
``fe_lateral.csv`` (Table 5.12, Fy; the rad / normalised reading of
:mod:`solver.mf.seed`).  :func:`seed_differences` evaluates a table at the same
operating points and returns one row per point with the difference; docs/fe_rolling.md
("The MF loop") shows the result for the shipped ``solver/data/mf_fe_identified.csv``.

Shell: ``python -m solver.mf.fe_compare TABLE.csv --out diff.csv [--plot diff.png] [--per-pressure]
[--label TEXT] [--runs SWEEP.csv ...]`` (``--runs``: FE runs drawn as points, slip runs on the Fx panel and
pure-cornering runs on the Fy panel) (``--per-pressure``: each seed row read at its own inflation, for a table with
500 and 700 kPa nodes such as ``solver/data/mf_fe_deformable.csv``).
"""

import argparse
import csv
import sys
from pathlib import Path

import numpy as np

from .._io import read_commented_csv
from ..errors import KimaError, KimaValueError
from ..seed_data import DATA_DIR
from .evaluate import evaluate
from .table import load_table

__all__ = ["SEED_FE_FILES", "seed_differences", "main"]

#: the seed's Tables 5.11 (Fx) and 5.12 (Fy) evaluated, per force channel
SEED_FE_FILES = {"Fx_N": Path(DATA_DIR) / "gap" / "fe_longitudinal.csv",
                 "Fy_N": Path(DATA_DIR) / "gap" / "fe_lateral.csv"}


def seed_differences(table, inflation=700e3):
    """The table's Fx(slip) and Fy(slip angle) at the seed's FE operating points.

    Parameters
    ----------
    table : MFTable
        An evaluable MF table (loads in the seed's 20-30 kN range).
    inflation : float or None
        Inflation [Pa] at which the table is read (a rigid-wheel table has one
        level; the seed's rows at 500 and 700 kPa are both compared with it);
        None: each seed row at its own inflation (a table with a pressure axis).

    Returns
    -------
    list of dict
        Per seed row: channel (``Fx_N``/``Fy_N``), load_N, inflation_kPa (the
        seed's), slip [-], slip_angle_deg, seed_N, table_N, diff_N (table - seed),
        diff_pct_load (100 diff / load) and clamped (load outside the table).
    """
    out = []
    for ch, path in SEED_FE_FILES.items():
        for r in read_commented_csv(path):
            load, slip, ang = float(r["load_N"]), float(r["slip"]), float(r["slip_angle_deg"])
            p = float(r["inflation_kPa"]) * 1e3 if inflation is None else inflation
            res = evaluate(table, load=load, slip=slip, slip_angle=np.radians(ang), inflation=p)
            val = float(res.Fx if ch == "Fx_N" else res.Fy)
            seed = float(r[ch])
            out.append(dict(channel=ch, load_N=load, inflation_kPa=float(r["inflation_kPa"]), slip=slip,
                            slip_angle_deg=ang, seed_N=seed, table_N=val, diff_N=val - seed,
                            diff_pct_load=100.0 * (val - seed) / load, clamped=bool(res.clamped)))
    return out


def _plot(rows, path, label="rigid wheel", per_pressure=False, runs=()):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, grid = plt.subplots(2, 2, figsize=(12, 6.6), gridspec_kw=dict(height_ratios=[3.0, 0.95]))
    axes = grid[0]
    for ax, leg, ch, xk, xl in ((axes[0], grid[1, 0], "Fx_N", "slip", "slip [-]"),
                                (axes[1], grid[1, 1], "Fy_N", "slip_angle_deg", "slip angle [deg]")):
        keys = sorted({(r["load_N"], r["inflation_kPa"]) for r in rows if r["channel"] == ch})
        for i, (ld, p) in enumerate(keys):
            sel = sorted((r for r in rows if r["channel"] == ch and r["load_N"] == ld
                          and r["inflation_kPa"] == p), key=lambda r: r[xk])
            x = [r[xk] for r in sel]
            ax.plot(x, [r["seed_N"] / 1e3 for r in sel], "--", color=f"C{i}",
                    label=f"seed {ld / 1e3:.0f} kN, {p:.0f} kPa")
        if per_pressure:                  # the table read at each seed row's own pressure
            for i, (ld, p) in enumerate(keys):
                sel = sorted((r for r in rows if r["channel"] == ch and r["load_N"] == ld
                              and r["inflation_kPa"] == p), key=lambda r: r[xk])
                clamped = " (clamped: no node)" if any(r["clamped"] for r in sel) else ""
                ax.plot([r[xk] for r in sel], [r["table_N"] / 1e3 for r in sel], "-", color=f"C{i}", lw=1.8,
                        label=f"table {ld / 1e3:.0f} kN, {p:.0f} kPa{clamped}")
        else:
            for j, ld in enumerate(sorted({k[0] for k in keys})):
                sel = sorted((r for r in rows if r["channel"] == ch and r["load_N"] == ld
                              and r["inflation_kPa"] == keys[0][1]), key=lambda r: r[xk])
                ax.plot([r[xk] for r in sel], [r["table_N"] / 1e3 for r in sel], "-", color="k",
                        lw=2 - j * 0.8, label=f"table {ld / 1e3:.0f} kN")
        # FE runs as points (e.g. the deformable tire's, by pressure): slip runs on the Fx panel,
        # pure-cornering runs on the Fy panel
        mine = [r for r in runs if (float(r["slip_angle_deg"]) == 0.0) == (ch == "Fx_N")
                and (ch == "Fx_N" or float(r["slip"]) == 0.0)]
        keys_r = sorted({(float(r["load_N"]), float(r["inflation_kPa"])) for r in mine})
        for j, (ld, p) in enumerate(keys_r):
            sel = sorted((r for r in mine if (float(r["load_N"]), float(r["inflation_kPa"])) == (ld, p)),
                         key=lambda r: float(r[xk]))
            i = keys.index((ld, p)) if (ld, p) in keys else len(keys) + j
            ax.plot([float(r[xk]) for r in sel], [float(r[ch]) / 1e3 for r in sel], "o", color=f"C{i}",
                    mec="k", ms=6, label=f"FE run ({sel[0].get('tire_model', '')}) {ld / 1e3:.0f} kN, {p:.0f} kPa")
        ax.set_xlabel(xl)
        ax.set_ylabel(f"{ch[:2]} [kN]")
        ax.grid(alpha=0.3)
        leg.axis("off")                   # the legend in its own panel below: no curve hidden
        leg.legend(*ax.get_legend_handles_labels(), fontsize=7, loc="upper center", ncol=2, frameon=False)
    axes[0].set_title(f"Fx(slip): seed Table 5.11 vs this FE table ({label})", fontsize=10)
    axes[1].set_title(f"Fy(slip angle): seed Table 5.12 vs this FE table ({label})", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)


def main(argv=None):
    """``python -m solver.mf.fe_compare TABLE --out CSV [--plot PNG] [--inflation PA]``."""
    ap = argparse.ArgumentParser(prog="python -m solver.mf.fe_compare", description=__doc__.splitlines()[0])
    ap.add_argument("table")
    ap.add_argument("--out", required=True, help="difference CSV to write")
    ap.add_argument("--plot", help="PNG of the curves")
    ap.add_argument("--inflation", type=float, default=700e3, help="inflation [Pa] the table is read at")
    ap.add_argument("--per-pressure", action="store_true",
                    help="read the table at each seed row's own inflation (a table with 500 and 700 kPa nodes)")
    ap.add_argument("--label", default="rigid wheel", help="legend label of the table's curves")
    ap.add_argument("--runs", nargs="+", default=[], metavar="CSV",
                    help="sweep CSVs of FE runs (kima fe sweep) drawn as points: slip runs on the Fx panel, "
                         "pure-cornering runs on the Fy panel (e.g. solver/data/mf_fe_deformable_runs.csv)")
    a = ap.parse_args(argv)
    try:
        if not np.isfinite(a.inflation) or a.inflation <= 0:
            raise KimaValueError("inflation", f"must be a positive pressure in Pa, got {a.inflation}")
        table = load_table(a.table)
        if a.per_pressure and len(table.inflations) < 2:
            raise KimaValueError("per_pressure", f"the table has one pressure {table.inflations} Pa; "
                                 "--per-pressure needs a pressure axis")
        rows = seed_differences(table, None if a.per_pressure else a.inflation)
        runs = [r for f in a.runs for r in read_commented_csv(f) if r.get("Fx_N")
                and r.get("status") in ("ok", "not_steady")]
    except KimaError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    with open(a.out, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    if a.plot:
        _plot(rows, a.plot, a.label, a.per_pressure, runs)
    print(f"wrote {a.out} ({len(rows)} rows)" + (f", {a.plot}" if a.plot else ""))
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
