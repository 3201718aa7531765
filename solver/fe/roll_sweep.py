"""Rolling sweeps and the ``kima fe roll`` / ``kima fe sweep`` commands.

A sweep is a grid over wheel load and longitudinal slip (towed rows with ``--towed``)
and, per load, pure-cornering runs at slip angles (slip 0, the 3-D full strip: lateral
runs are always 3-D), with the rigid wheel or (``tire="deformable"``) the calibrated
deformable tire, subcycled, at each of the inflation pressures (longitudinal runs on the 3-D
half strip with the tire's half width, slip-angle runs with the whole tire), one :func:`solver.fe.rolling.roll_task` per point on the FE module's Dask sweep
(:func:`solver.fe.sweep.run_sweep`: content-hash cache, resume, failures reported). The
steady results are written in the gap/MF campaign columns (``docs/gap.md``, ``docs/mf.md``):
``load_N, slip, slip_angle_deg, inflation_kPa, speed_mps, towed, Fx_N, Fy_N, Mz_Nm, My_Nm,
sinkage_m, rut_depth_m`` plus ``Fz_N``, ``tire_model`` and a ``status`` per row. A rigid
wheel has no inflation: its rows have ``inflation_kPa`` empty in the sweep CSV and, in the
campaign file (every cell a finite number), the node label :data:`RIGID_INFLATION_LABEL_KPA`
(the Table 4.1 tire's pressure) with a ``#`` line saying so (docs/fe_rolling.md, "The MF loop"). A run that is impossible
(the wheel sinks to the rim, a slip outside [-1, 1]) or fails is a row with its status
(``impossible:<field>``, ``failed``, ``not_steady``) and empty channels; the other rows stay.
:func:`write_rows` with ``statuses`` writes only the usable rows: the campaign file
``kima mf fit --source csv`` reads (``--campaign``).
"""

import csv
import io
import math
import sys
from pathlib import Path

from ..errors import KimaImpossibleError, KimaValueError
from ..model import Tire, check_finite
from .explicit import add_hourglass_tangent_option, hourglass_tangent_arg
from .rolling import FLOWS, MESH_PRESETS, check_slip_angle, roll, roll_task, spin_rate
from .sweep import atomic_write, run_sweep
from .tire import MASS_SCALING_3D

__all__ = ["sweep_cases", "rolling_sweep", "COLUMNS", "write_rows", "register_rolling", "passes_task", "passes_sweep",
           "TIRE_MODELS", "RIGID_INFLATION_LABEL_KPA", "DEFORMABLE_RUN"]

#: Columns of the sweep CSV (gap/MF campaign columns first).
COLUMNS = ("load_N", "slip", "slip_angle_deg", "inflation_kPa", "speed_mps", "towed", "Fx_N", "Fy_N", "Mz_Nm",
           "My_Nm", "sinkage_m", "rut_depth_m", "Fz_N", "tire_model", "status", "error")
_CHANNELS = ("Fx_N", "Fy_N", "Mz_Nm", "My_Nm", "sinkage_m", "rut_depth_m", "Fz_N")

#: The wheels a sweep rolls: the rigid Table 4.1 wheel, or the calibrated deformable tire.
TIRE_MODELS = ("rigid", "deformable")

#: ``inflation_kPa`` of rigid-wheel rows in a campaign file: not a modelled pressure (a rigid wheel has
#: none) but the label of the MF table node, the Table 4.1 tire's inflation (``Tire.bridgestone_10_00_20``).
RIGID_INFLATION_LABEL_KPA = Tire.bridgestone_10_00_20().inflation_pressure / 1e3

#: The deformable tire's run options in a sweep: the calibrated tire subcycled at its calibrated
#: mass-scaled step (docs/fe_rolling.md, "Subcycling the tire").
DEFORMABLE_RUN = dict(deformable=True, subcycle="auto", tire_dt=MASS_SCALING_3D)


def sweep_cases(loads, slips, towed=False, slip_angles_deg=(), tire="rigid", inflations=None, combined=False,
                **common):
    """The grid of :func:`roll_task` inputs.

    Every load [N] with every slip [-] (and a towed run per load with ``towed``), on the
    model ``common`` chooses (plane strain or 3-D); and every load with every non-zero slip
    angle [deg] at slip 0 on the 3-D full strip (a slip-angle run has no symmetry plane;
    seed ch. 5.5.6 runs them at free rolling, i = 0). With ``combined`` every non-zero slip
    angle also runs at every non-zero slip (combined slip, seed ch. 4.3.5; the grid the MF
    fit's combined-slip weighting reads, docs/mf.md; refused, naming ``combined``, without a
    non-zero slip angle and slip). ``common`` are further :func:`roll`
    arguments (JSON-able).

    ``tire="deformable"``: the calibrated deformable tire (:data:`DEFORMABLE_RUN`) at every
    inflation of ``inflations`` [Pa] (the pressure dimension; default the tire's): longitudinal
    runs on the 3-D half strip (half the tire's width), slip-angle runs on the full strip with the
    whole tire; plane strain or lugs are refused (:class:`KimaValueError` naming the field). The
    rigid wheel has no inflation: ``inflations`` with ``tire="rigid"`` is refused.

    >>> c = sweep_cases([20e3], [0.0], slip_angles_deg=[5.0], plane_strain=True, mesh="tiny")
    >>> [(x["slip"], round(x.get("slip_angle", 0.0), 4), x["plane_strain"]) for x in c]
    [(0.0, 0.0, True), (0.0, 0.0873, False)]
    >>> c = sweep_cases([20e3], [0.0, 0.1], slip_angles_deg=[5.0], combined=True, mesh="tiny")
    >>> [(x["slip"], round(x.get("slip_angle", 0.0), 4)) for x in c]
    [(0.0, 0.0), (0.1, 0.0), (0.0, 0.0873), (0.1, 0.0873)]
    >>> c = sweep_cases([20e3], [0.0, 0.1], tire="deformable", inflations=[500e3, 700e3], mesh="tiny")
    >>> [(x["inflation"], x["slip"], x["subcycle"]) for x in c]
    [(500000.0, 0.0, 'auto'), (500000.0, 0.1, 'auto'), (700000.0, 0.0, 'auto'), (700000.0, 0.1, 'auto')]
    """
    if not loads:
        raise KimaValueError("loads", "give at least one load")
    if combined and not (any(x != 0.0 for x in slip_angles_deg) and any(x != 0.0 for x in slips)):
        raise KimaValueError("combined", "combined slip needs a non-zero slip angle and a non-zero slip "
                             "(--slip-angles, --slips)")
    if tire not in TIRE_MODELS:
        raise KimaValueError("tire", f"must be one of {TIRE_MODELS}, got {tire!r}")
    if tire == "rigid":
        if inflations:
            raise KimaValueError("inflation", "a rigid wheel has no inflation pressure; the pressure dimension "
                                 "needs tire='deformable' (kima fe sweep --tire deformable --inflation P ...)")
        nodes = [dict(common)]
    else:
        for key in ("plane_strain", "lugs"):
            if common.get(key):
                raise KimaValueError(key, "the deformable tire rolls on the 3-D strip only (no plane strain or lugs)")
        if inflations is not None and len(inflations) == 0:
            raise KimaValueError("inflation", "give at least one inflation pressure")
        ps = [None] if inflations is None else [check_finite("inflation", p) for p in inflations]
        for p in ps:
            if p is not None and p <= 0.0:
                raise KimaValueError("inflation", f"must be > 0 Pa, got {p}")
        run = dict(DEFORMABLE_RUN, **{k: common.pop(k) for k in ("tire_dt", "subcycle") if k in common})
        nodes = [dict(common, plane_strain=False, **run, **({} if p is None else {"inflation": p})) for p in ps]
    cases = []
    for node in nodes:
        for ld in loads:
            for s in slips:
                cases.append(dict(node, load=float(ld), slip=float(s)))
            if towed:
                cases.append(dict(node, load=float(ld), slip=None))
            for a in slip_angles_deg:
                a = check_finite("slip_angles_deg", a)
                if a == 0.0:
                    continue                    # the pure-rolling point is the slip-0 row
                for s in [0.0] + ([float(x) for x in slips if x != 0.0] if combined else []):
                    cases.append(dict(node, load=float(ld), slip=s, slip_angle=math.radians(a), plane_strain=False,
                                      full=True))
    if not cases:
        raise KimaValueError("slips", "give at least one slip, slip angle or --towed")
    return cases


def rolling_sweep(cases, out, cache_dir=None, n_workers=None, scheduler=None, progress=True, campaign=None,
                  campaign_statuses=("ok",)):
    """Run the cases on the Dask sweep and write the steady rows to ``out`` (CSV).

    ``campaign`` (a path) also writes the rows whose status is in ``campaign_statuses``: the
    gap/MF campaign file (no empty channels). Returns ``(rows, SweepResult)``; ``rows`` in
    case order, one per case."""
    out = Path(out)
    cache = Path(cache_dir) if cache_dir else out.with_name(out.stem + "_cache")
    res = run_sweep(roll_task, cases, cache, n_workers=n_workers, scheduler=scheduler, progress=progress,
                    desc="FE rolling sweep")
    rows = []
    for case, rec in zip(cases, res.records):
        if rec["status"] == "failed":
            row = dict(load_N=case["load"], slip=case["slip"] if case["slip"] is not None else math.nan,
                       towed=int(case["slip"] is None), status="failed", error=rec["error"])
        else:
            row = dict(rec["result"])
        row.setdefault("slip_angle_deg", math.degrees(case.get("slip_angle", 0.0)))
        row.setdefault("speed_mps", case.get("speed", 0.25))
        row.setdefault("towed", int(case["slip"] is None))
        _tire_columns(row, case)
        rows.append(row)
    write_rows(rows, out)
    if campaign is not None:
        write_rows(rows, campaign, statuses=campaign_statuses)
    return rows, res


def _tire_columns(row, case):
    """``tire_model`` and ``inflation_kPa`` of a sweep row: the modelled pressure of a
    deformable-tire run; for the rigid wheel a node label, :data:`RIGID_INFLATION_LABEL_KPA` or
    the case's ``inflation`` (rows handed on to campaign writers need a finite number; :func:`write_rows` leaves it empty
    in the sweep CSV)."""
    deform = case.get("deformable") not in (None, False)
    row["tire_model"] = "deformable" if deform else "rigid"
    if not deform:
        row["inflation_kPa"] = case["inflation"] / 1e3 if case.get("inflation") else RIGID_INFLATION_LABEL_KPA
    elif not _finite(row.get("inflation_kPa")):
        row["inflation_kPa"] = case["inflation"] / 1e3 if case.get("inflation") else math.nan


def passes_task(**case):
    """Sweep task of a multi-pass run (``roll(passes=N)``): ``{"rows": [one row per pass]}``.

    Each row is :meth:`RollResult.row` plus ``pass`` (1 ... N), ``wall_s``, ``n_elements``,
    ``cpu_s`` and ``energy_balance_error`` (of the whole run). An impossible operating point
    gives one row per pass with the status ``impossible:<field>``."""
    case = dict(case)
    case.setdefault("progress", False)
    n = int(case.get("passes", 1))
    try:
        res = roll(**case)
    except KimaImpossibleError as exc:
        base = dict(load_N=case.get("load", math.nan), slip=case.get("slip") if case.get("slip") is not None
                    else math.nan, slip_angle_deg=math.degrees(case.get("slip_angle", 0.0)),
                    towed=int(case.get("slip") is None), status=f"impossible:{exc.field}", error=str(exc))
        return {"rows": [dict(base, **{"pass": k + 1}) for k in range(n)]}
    rows = []
    for k, r in enumerate(list(res.earlier) + [res]):
        row = r.row()
        row.update({"pass": k + 1}, wall_s=res.wall_s, n_elements=res.n_elements, cpu_s=res.params["cpu_s"],
                   energy_balance_error=res.params["energy_balance_error"], error="")
        rows.append(row)
    return {"rows": rows}


def passes_sweep(cases, cache_dir, n_workers=None, scheduler=None, progress=True):
    """Run multi-pass cases (:func:`passes_task`) on the Dask sweep; returns ``(rows, SweepResult)``,
    the rows of every case's passes in case order (a failed run: one ``failed`` row per pass)."""
    res = run_sweep(passes_task, cases, Path(cache_dir), n_workers=n_workers, scheduler=scheduler,
                    progress=progress, desc="FE multi-pass sweep")
    rows = []
    for case, rec in zip(cases, res.records):
        if rec["status"] == "failed":
            got = [dict(load_N=case["load"], slip=case["slip"] if case["slip"] is not None else math.nan,
                        towed=int(case["slip"] is None), status="failed", error=rec["error"], **{"pass": k + 1})
                   for k in range(int(case.get("passes", 1)))]
        else:
            got = [dict(r) for r in rec["result"]["rows"]]
        for row in got:
            row.setdefault("slip_angle_deg", math.degrees(case.get("slip_angle", 0.0)))
            row.setdefault("speed_mps", case.get("speed", 0.25))
            _tire_columns(row, case)
            rows.append(row)
    return rows, res


def write_rows(rows, path, statuses=None):
    """Write sweep rows as CSV in :data:`COLUMNS` (channels empty where a run gave none).

    With ``statuses`` (a campaign file, docs/gap.md: every cell a finite number) only the rows
    whose status is in it, and without a channel that is not finite in every one of them (the
    rut depth of a run shorter than its contact length is NaN); a ``#`` line names what was left
    out. There ``tire_model`` is a ``#`` line (one model per file, else :class:`KimaValueError`)
    and a rigid-wheel row's empty ``inflation_kPa`` becomes :data:`RIGID_INFLATION_LABEL_KPA`,
    said in a ``#`` line (the MF table needs a node pressure > 0; docs/mf.md)."""
    cols = list(COLUMNS)
    notes = []
    if statuses is None:        # the sweep's record: a rigid wheel has no inflation (empty cell)
        rows = [dict(r, inflation_kPa=math.nan) if r.get("tire_model") == "rigid" else r for r in rows]
    else:
        rows = [r for r in rows if r.get("status") in statuses]
        models = {r.get("tire_model", "rigid") for r in rows}
        if len(models) > 1:
            raise KimaValueError("tire_model", "a campaign file takes one wheel model; the rows mix "
                                 f"{sorted(models)} (their MF nodes would collide)")
        if models == {"rigid"}:
            rows = [r if _finite(r.get("inflation_kPa")) else dict(r, inflation_kPa=RIGID_INFLATION_LABEL_KPA)
                    for r in rows]
            labels = sorted({r["inflation_kPa"] for r in rows})
            notes.append(f"# rigid wheel: inflation_kPa ({', '.join(f'{v:g}' for v in labels)}) is the MF node label "
                         f"(default the Table 4.1 tire's {RIGID_INFLATION_LABEL_KPA:g} kPa), not a modelled pressure\n")
        dropped = [c for c in _CHANNELS if not all(_finite(r.get(c)) for r in rows)]
        cols = [c for c in cols if c not in dropped and c not in ("error", "tire_model")]
        if models:
            notes.append(f"# tire_model: {models.pop()}\n")
    buf = io.StringIO()
    buf.writelines(notes)
    if statuses is not None and dropped:
        buf.write(f"# columns left out (not finite in every row): {', '.join(dropped)}\n")
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(cols)
    for r in rows:
        w.writerow(["" if not _finite(r.get(c)) and isinstance(r.get(c), (float, type(None))) else
                    (f"{r[c]:.9g}" if isinstance(r.get(c), float) else r.get(c, "")) for c in cols])
    atomic_write(path, buf.getvalue())


def _finite(v):
    return isinstance(v, (int, float)) and math.isfinite(v)


# ---- command line ---------------------------------------------------------------------


def _common(p):
    p.add_argument("--soil-fe", metavar="FILE", default="chapter5",
                   help="FE soil: chapter5 (seed Tables 5.7/5.8, default), test_field (Table 6.6 as d, beta), "
                        "test_field_mc (Table 6.6 as Mohr-Coulomb), test_field_fitted (its cap fitted to ch. 6.4.1), "
                        "test_field_triaxial (the triaxial match, for --hourglass-tangent 0.1), test_field_lode (that cone with "
                        "the Mohr-Coulomb Lode-angle section) or a file")
    p.add_argument("--flow", choices=FLOWS, default="file",
                   help="MDPC flow rule (default: the soil file's)")
    p.add_argument("--speed", type=float, default=0.25, help="wheel centre speed [m/s] (default 0.25, seed 6.4.2)")
    p.add_argument("--travel", type=float, default=1.0, help="travel after the ramps [m] (default 1)")
    p.add_argument("--mesh", choices=tuple(MESH_PRESETS), default="default", help="mesh preset")
    p.add_argument("--plane-strain", action="store_true", help="plane-strain slab (default: 3-D half strip)")
    p.add_argument("--lugs", action="store_true", help="tread lugs (defaults of solver.fe.rolling.LUG_DEFAULTS)")
    p.add_argument("--mass-scaling-dt", type=float, default=None, metavar="S",
                   help="mass scaling target step [s] (quasi-static runs; the result is flagged)")
    p.add_argument("--load-time", type=float, default=0.25, metavar="S",
                   help="half-cosine ramp of the load [s] (default 0.25)")
    p.add_argument("--ramp-time", type=float, default=0.2, metavar="S",
                   help="half-cosine ramp of the speed after the load [s] (default 0.2)")
    add_hourglass_tangent_option(p)
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def _kw(a):
    kw = dict(soil=a.soil_fe, flow=a.flow, speed=a.speed, travel=a.travel, mesh=a.mesh,
              plane_strain=a.plane_strain, lugs=a.lugs, mass_scaling_dt=a.mass_scaling_dt,
              load_time=a.load_time, ramp_time=a.ramp_time)
    if a.hourglass_tangent is not None:     # only when chosen: the run cache keys stay as they were
        kw["hourglass_tangent"] = hourglass_tangent_arg(a.hourglass_tangent, "--hourglass-tangent")
    return kw


def register_rolling(subparsers):
    """Add ``roll`` and ``sweep`` to the ``kima fe`` sub-commands."""
    p = subparsers.add_parser("roll", help="one rigid-wheel rolling run on the FE soil (towed or at a slip)",
                              description="Roll the rigid Table 4.1 wheel over an FE soil bed (docs/fe_rolling.md): "
                                          "histories CSV/PNG, rut profile, steady state.")
    _common(p)
    p.add_argument("--load", type=float, required=True, help="vertical wheel load [N]")
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--slip", type=float, help="imposed longitudinal slip [-], in [-1, 1]")
    g.add_argument("--towed", action="store_true", help="towed: free spin, no drive torque")
    p.add_argument("--slip-angle", type=float, default=0.0, metavar="DEG",
                   help="slip angle [deg] (3-D full strip; lateral speed v tan(alpha), seed eq. 4.25)")
    p.add_argument("--full", action="store_true", help="3-D: the full strip also at slip angle 0")
    p.add_argument("--passes", type=int, default=1,
                   help="passes over the same track in one run (default 1; docs/fe_rolling.md, second pass)")
    p.add_argument("--out", metavar="DIR", required=True, help="output folder")
    p.set_defaults(func=_cmd_roll)

    s = subparsers.add_parser("sweep", help="a load x slip grid of rolling runs -> gap/MF campaign CSV",
                              description="Rolling runs over a load x slip grid on the Dask sweep (cached, "
                                          "resumable); steady results in the gap/MF columns, one status per row.")
    _common(s)
    s.add_argument("--loads", type=float, nargs="+", required=True, help="wheel loads [N]")
    s.add_argument("--slips", type=float, nargs="*", default=[], help="longitudinal slips [-]")
    s.add_argument("--towed", action="store_true", help="add a towed run per load")
    s.add_argument("--slip-angles", type=float, nargs="*", default=[], metavar="DEG",
                   help="slip angles [deg] of pure-cornering runs per load (slip 0, 3-D full strip)")
    s.add_argument("--combined", action="store_true",
                   help="also every slip angle at every non-zero slip (combined slip; the MF fit's weighting grid)")
    s.add_argument("--tire", choices=TIRE_MODELS, default="rigid",
                   help="rigid wheel (default) or the calibrated deformable tire, subcycled (3-D; the half "
                        "strip for slips, the full strip and the whole tire for slip angles)")
    s.add_argument("--inflation", type=float, nargs="+", default=None, metavar="PA",
                   help="inflation pressures [Pa] of the deformable tire (the pressure dimension; default the "
                        "tire's 700e3); refused for the rigid wheel")
    s.add_argument("--tire-dt", type=float, default=DEFORMABLE_RUN["tire_dt"], metavar="S",
                   help="deformable tire: its mass-scaling step [s] in the subcycle (default 1e-5, the calibrated "
                        "tire's; larger values are not the calibrated tire: quick checks only)")
    s.add_argument("--campaign", metavar="CSV", default=None,
                   help="also write the usable rows (status ok) as a gap/MF campaign file")
    s.add_argument("--accept-not-steady", action="store_true",
                   help="the campaign also takes not_steady rows (coarse or short sweeps; say so when used)")
    s.add_argument("--workers", type=int, default=None, help="local Dask workers (0: in this process)")
    s.add_argument("--scheduler", default=None, help="Dask scheduler address")
    s.add_argument("--cache", default=None, help="run cache folder (default <out>_cache)")
    s.add_argument("--out", metavar="CSV", required=True, help="campaign CSV to write")
    s.set_defaults(func=_cmd_sweep)

    c = subparsers.add_parser("campaign", help="an FE-made withheld-effect campaign pair (lugs, passes, lateral)",
                              description="Two FE sweeps that differ by one physical cause, written as gap "
                                          "campaigns (docs/fe_rolling.md, FE-made withheld-effect campaigns): "
                                          "lugs (smooth vs lugged wheel), passes (first vs second pass in the rut), "
                                          "lateral (plane strain vs 3-D half strip: the soil's side flow).")
    c.add_argument("kind", choices=("lugs", "passes", "lateral"))
    c.add_argument("--loads", type=float, nargs="+", default=[15e3, 25e3, 35e3], help="wheel loads [N]")
    c.add_argument("--slips", type=float, nargs="+", default=[-0.3, -0.1, 0.05, 0.15, 0.3, 0.45],
                   help="longitudinal slips [-]")
    c.add_argument("--soil-fe", metavar="FILE", default="chapter5", help="FE soil (default chapter5)")
    c.add_argument("--mesh", choices=tuple(MESH_PRESETS), default=None,
                   help="mesh preset (default: lugs default, passes coarse, lateral tiny)")
    c.add_argument("--travel", type=float, default=None, help="travel per pass [m] (default: the function's)")
    c.add_argument("--mass-scaling-dt", type=float, default=4e-4, metavar="S", help="mass scaling target step [s]")
    c.add_argument("--workers", type=int, default=None, help="local Dask workers (0: in this process)")
    c.add_argument("--cache", default=None, help="run cache folder (default inside --out)")
    c.add_argument("--no-progress", action="store_true", help="no progress bar")
    c.add_argument("--out", metavar="DIR", required=True, help="output folder")
    c.set_defaults(func=_cmd_campaign)


def _cmd_roll(a):
    kw = _kw(a)
    kw["passes"] = a.passes
    spin_rate(a.speed, 0.0 if a.towed else a.slip, 1.0)       # slip range check before meshing
    alpha = check_slip_angle(math.radians(a.slip_angle))
    if alpha != 0.0:
        kw["plane_strain"] = False
    res = roll(load=a.load, slip=None if a.towed else a.slip, slip_angle=alpha, full=a.full or None, out=a.out,
               name="roll", progress=not a.no_progress, **kw)
    for k, e in enumerate(res.earlier):
        print(f"pass {k + 1}: status {e.status}: Fx {e.steady['Fx_N'] / 1e3:.3f} kN, My {e.steady['My_Nm'] / 1e3:.3f} "
              f"kN m, sinkage {e.steady['sinkage_m'] * 1e3:.1f} mm, rut {e.rut_depth_m * 1e3:.1f} mm")
    s = res.steady
    if res.earlier:
        print(f"pass {len(res.earlier) + 1}: ", end="")
    print(f"status {res.status}: Fx {s['Fx_N'] / 1e3:.3f} kN, Fy {s['Fy_N'] / 1e3:.3f} kN, Fz {s['Fz_N'] / 1e3:.3f} kN, "
          f"Mz {s['Mz_Nm'] / 1e3:.3f} kN m, My {s['My_Nm'] / 1e3:.3f} "
          f"kN m, sinkage {s['sinkage_m'] * 1e3:.1f} mm, rut {res.rut_depth_m * 1e3:.1f} mm "
          f"(wall {res.wall_s:.1f} s, {res.n_elements} elements); files in {a.out}")
    return 0


def _cmd_campaign(a):
    from . import campaigns

    func = {"lugs": campaigns.lug_campaign, "passes": campaigns.second_pass_campaign,
            "lateral": campaigns.lateral_flow_campaign}[a.kind]
    kw = dict(loads=a.loads, slips=a.slips, soil=a.soil_fe, mass_scaling_dt=a.mass_scaling_dt, cache_dir=a.cache,
              n_workers=a.workers, progress=not a.no_progress)
    if a.mesh:
        kw["mesh"] = a.mesh
    if a.travel is not None:
        kw["travel"] = a.travel
    res = func(a.out, **kw)
    for name, rows in res["rows"].items():
        print(f"{name}: {len(rows)} usable rows")
    print(f"campaign files and {res['png'].name} in {a.out}; diagnose with kima gap FILE.csv --mode rigid --out DIR")
    return 0


def _cmd_sweep(a):
    kw = _kw(a)
    if a.tire_dt != DEFORMABLE_RUN["tire_dt"]:
        if a.tire != "deformable":
            raise KimaValueError("tire_dt", "a tire step is for the deformable tire (--tire deformable)")
        kw["tire_dt"] = a.tire_dt
    cases = sweep_cases(a.loads, a.slips, a.towed, a.slip_angles, tire=a.tire, inflations=a.inflation,
                        combined=a.combined, **kw)
    st = ("ok", "not_steady") if a.accept_not_steady else ("ok",)
    rows, res = rolling_sweep(cases, a.out, a.cache, a.workers, a.scheduler, progress=not a.no_progress,
                              campaign=a.campaign, campaign_statuses=st)
    counts = {}
    for r in rows:
        counts[r["status"]] = counts.get(r["status"], 0) + 1
    print(f"wrote {a.out}: {len(rows)} rows {counts} (wall {res.wall_s:.1f} s)", file=sys.stdout)
    return 0 if all(r["status"] == "ok" for r in rows) else 3
