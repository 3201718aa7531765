"""The campaign behind the deformable-tire FE MF table (``solver/data/mf_fe_deformable*.csv``).

The calibrated deformable tire's sweeps (``kima fe sweep --tire deformable --inflation ...``) give
the fx curve and the pure-rolling points of each (inflation, load) node from its slip runs (3-D half
strip) and, where they were run, the node's fy and mz from its own pure-cornering runs (slip 0 at a
slip angle, the whole tire on the full strip; docs/fe_rolling.md, "The deformable tire's slip-angle
runs"). MF mode needs fy at every node (docs/mf.md), so :func:`assemble` completes a node that has
no cornering runs of its own with the **rigid wheel's** pure-cornering rows at the same load
(``--cornering``, e.g. the shipped ``mf_fe_identified_sweep.csv``: same soil, mesh and speed), the
same at every pressure and marked ``tire_model = rigid`` row by row. Every row gets
``deflection_m`` = load / K_t(p) of ``Tire.bridgestone_10_00_20().at_pressure(p, load)`` (the
seed's Table 5.10 secant, to which the FE tire is calibrated, docs/fe_tire.md), so the table's
total-penetration law has each pressure's tire deflection.

Shell::

    python -m solver.mf.fe_deformable DEFORMABLE_CAMPAIGN.csv [...] [--runs RUNS.csv ... [--accept-not-steady]] \\
        [--cornering solver/data/mf_fe_identified_sweep.csv] --out sweep.csv [--header TEXT]
    kima mf fit --source csv sweep.csv --label fe --out table.csv
"""

import argparse
import csv
import io
import math
import sys
from pathlib import Path

from .._io import read_commented_csv
from ..errors import KimaError, KimaFileError, KimaValueError
from ..model import Tire

__all__ = ["COLUMNS", "assemble", "supersede", "write_campaign", "main"]

#: Columns of the assembled campaign (the MF fit reads the numeric ones; ``tire_model`` and
#: ``fe_status`` say which wheel made the row and its steady-state status).
COLUMNS = ("load_N", "slip", "slip_angle_deg", "inflation_kPa", "speed_mps", "towed", "Fx_N", "Fy_N", "Mz_Nm",
           "My_Nm", "sinkage_m", "deflection_m", "Fz_N", "tire_model", "fe_status")
_NUM = ("load_N", "slip", "slip_angle_deg", "inflation_kPa", "speed_mps", "towed", "Fx_N", "Fy_N", "Mz_Nm",
        "My_Nm", "sinkage_m", "Fz_N")


def _num(row, key, where):
    try:
        v = float(row[key])
    except (KeyError, TypeError, ValueError):
        raise KimaFileError(f"{where}: column {key!r} missing or not a number ({row.get(key)!r})") from None
    if not math.isfinite(v):
        raise KimaFileError(f"{where}: column {key!r} is not finite ({v})")
    return v


def _deflection(p_pa, load):
    """Tire deflection [m] at inflation ``p_pa`` [Pa] and ``load`` [N]: load / K_t(p), the seed's
    Table 5.10 secant stiffness at that load (``Tire.at_pressure``)."""
    return load / Tire.bridgestone_10_00_20().at_pressure(p_pa, load).Kt


def _point(row):
    """The operating point of a run row: (inflation [kPa], load [N], slip, slip angle [deg], towed)."""
    return tuple(float(row[k]) for k in ("inflation_kPa", "load_N", "slip", "slip_angle_deg", "towed"))


def supersede(groups):
    """Rows of several run files, a later file's row replacing an earlier file's at the same operating
    point (:func:`_point`; e.g. a longer rerun of a short run); ``(rows, replaced)`` with the points
    replaced, in order. Two rows at one point within one file stay (and :func:`assemble` refuses them)."""
    rows, replaced = [], []
    for g in groups:
        new = {_point(r) for r in g}
        kept = []
        for r in rows:
            pt = _point(r)
            if pt in new:
                replaced.append(pt)
            else:
                kept.append(r)
        rows = kept + list(g)
    return rows, replaced


def assemble(deformable, cornering=None):
    """Rows of the deformable table's campaign.

    Parameters
    ----------
    deformable : list of dict
        Campaign rows of deformable-tire sweeps (``load_N, slip, slip_angle_deg, inflation_kPa,
        Fx_N, Fy_N, Mz_Nm, sinkage_m, ...``; ``status`` optional): slip runs at slip angle 0 and
        pure-cornering runs (slip 0, slip angle != 0).
    cornering : list of dict, optional
        Rigid-wheel rows; for each fx node without deformable cornering rows, those at slip 0
        and a slip angle != 0 at the node's load are copied to its pressure. Needed only when such
        a node exists.

    Returns
    -------
    list of dict
        In :data:`COLUMNS`, SI (inflation in kPa as in every campaign).

    Raises
    ------
    KimaValueError
        A combined-slip row (slip and slip angle both != 0; field ``slip_angle_deg``), two rows at
        one operating point (inflation, load, slip, slip angle, towed; ``deformable``), no fx node
        (``deformable``), a node with 1-2 cornering rows of its own (``deformable``: too few for the
        fy fit, and a node is not completed half from the rigid wheel), or a node without its own
        that ``cornering`` cannot complete (``cornering``).
    """
    out = []
    for i, r in enumerate(deformable):
        where = f"deformable row {i + 1}"
        row = {k: _num(r, k, where) for k in _NUM}
        if row["slip_angle_deg"] != 0.0 and row["slip"] != 0.0:
            raise KimaValueError("slip_angle_deg", f"{where}: a combined-slip row (slip {row['slip']:g} at "
                                 f"{row['slip_angle_deg']:g} deg); the table takes pure slip and pure cornering")
        row.update(tire_model="deformable", fe_status=r.get("status", r.get("fe_status", "ok")),
                   deflection_m=_deflection(row["inflation_kPa"] * 1e3, row["load_N"]))
        out.append(row)
    if not out:
        raise KimaValueError("deformable", "no deformable-tire rows")
    seen = {}
    for i, q in enumerate(out):
        key = _point(q)
        if key in seen:
            raise KimaValueError("deformable", f"deformable rows {seen[key] + 1} and {i + 1} are at the same point "
                                 f"({q['inflation_kPa']:g} kPa, {q['load_N']:g} N, slip {q['slip']:g}, "
                                 f"{q['slip_angle_deg']:g} deg)")
        seen[key] = i

    def at(node, lateral):
        return [q for q in out if (q["inflation_kPa"], q["load_N"]) == node
                and (q["slip_angle_deg"] != 0.0) == lateral and (lateral or not q["towed"])]

    nodes = sorted(n for n in {(r["inflation_kPa"], r["load_N"]) for r in out} if len(at(n, False)) >= 4)
    if not nodes:
        raise KimaValueError("deformable", "no (inflation, load) with >= 4 slips (an fx node)")
    side = [r for r in (cornering or ()) if float(r["slip"]) == 0.0 and float(r["slip_angle_deg"]) != 0.0]
    for p, load in nodes:
        own = at((p, load), True)
        if len(own) >= 3:
            continue                          # the tire's own cornering runs
        if own:
            raise KimaValueError("deformable", f"{p:g} kPa, {load:g} N: {len(own)} deformable pure-cornering "
                                 "rows, need >= 3 (with the slip-0 row, the fy fit's 4 points), or none to take "
                                 "the rigid wheel's")
        got = [r for r in side if float(r["load_N"]) == load]
        if len(got) < 3:
            raise KimaValueError("cornering", f"{p:g} kPa, load {load:g} N: no deformable cornering rows and "
                                 f"{len(got)} rigid pure-cornering rows, need >= 3 (with the slip-0 row, the "
                                 "fy fit's 4 points)")
        for j, r in enumerate(got):
            row = {k: _num(r, k, f"cornering row {j + 1}") for k in _NUM}
            row.update(inflation_kPa=p, tire_model="rigid", fe_status=r.get("status", r.get("fe_status", "ok")),
                       deflection_m=_deflection(p * 1e3, load))
            out.append(row)
    return out


def write_campaign(rows, path, header=""):
    """Write :func:`assemble`'s rows as a campaign CSV (``#`` header lines first)."""
    buf = io.StringIO()
    for line in header.splitlines():
        buf.write(f"# {line}\n" if not line.startswith("#") else line + "\n")
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(COLUMNS)
    for r in rows:
        w.writerow([f"{r[c]:.9g}" if isinstance(r[c], float) else r[c] for c in COLUMNS])
    Path(path).write_text(buf.getvalue())


def main(argv=None):
    """``python -m solver.mf.fe_deformable [CAMPAIGN ...] [--runs CSV ... [--accept-not-steady]] [--cornering CSV]
    --out CSV [--header TEXT]``."""
    ap = argparse.ArgumentParser(prog="python -m solver.mf.fe_deformable", description=__doc__.splitlines()[0])
    ap.add_argument("deformable", nargs="*", help="campaign CSV(s) of kima fe sweep --tire deformable (--campaign)")
    ap.add_argument("--runs", nargs="+", default=[], metavar="CSV",
                    help="run records of kima fe sweep --tire deformable (its --out files, e.g. "
                         "solver/data/mf_fe_deformable_runs.csv): the rows with status ok; a later file's "
                         "row replaces an earlier file's at the same operating point (reported)")
    ap.add_argument("--accept-not-steady", action="store_true",
                    help="with --runs: also the not_steady rows (each keeps its status in fe_status)")
    ap.add_argument("--cornering", default=None,
                    help="rigid-wheel campaign with pure-cornering rows, for the nodes without the deformable "
                         "tire's own")
    ap.add_argument("--out", required=True, help="campaign CSV to write")
    ap.add_argument("--header", default="", help="header text (# lines)")
    a = ap.parse_args(argv)
    try:
        rows = []
        if not (a.deformable or a.runs):
            raise KimaValueError("deformable", "give a deformable-tire campaign or --runs")
        for f in a.deformable:
            if "# tire_model: deformable" not in Path(f).read_text():
                raise KimaFileError(f"{f}: not a deformable-tire campaign (no '# tire_model: deformable' line)")
            rows += read_commented_csv(f)
        keep = ("ok", "not_steady") if a.accept_not_steady else ("ok",)
        groups = []
        for f in a.runs:
            recs = read_commented_csv(f)
            for i, r in enumerate(recs):
                if r.get("tire_model") != "deformable" or "status" not in r:
                    raise KimaFileError(f"{f}: row {i + 1} is not a deformable-tire run record (columns tire_model "
                                        f"= deformable and status needed, got {r.get('tire_model')!r})")
                for k in ("inflation_kPa", "load_N", "slip", "slip_angle_deg", "towed"):
                    _num(r, k, f"{f}: row {i + 1}")          # the operating point is numeric
            groups.append([r for r in recs if r["status"] in keep])
        runs, replaced = supersede(groups)
        for pt in replaced:
            print(f"note: the run at {pt[0]:g} kPa, {pt[1]:g} N, slip {pt[2]:g}, {pt[3]:g} deg is replaced by "
                  "a later --runs file's", file=sys.stderr)
        out = assemble(rows + runs, read_commented_csv(a.cornering) if a.cornering else None)
    except (KimaError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    write_campaign(out, a.out, a.header)
    print(f"wrote {a.out} ({len(out)} rows)")
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
