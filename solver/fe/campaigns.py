"""FE rolling runs against the seed's measurements, and FE-made withheld-effect campaigns.

:func:`rolling_tests` runs the four towed tests of seed ch. 6.4.2 (34 / 41 kN x 500 / 700 kPa,
the single-wheel tester pushed at 0.25 m/s on the test-field soil, Table 6.6) with the rigid
Table 4.1 wheel of :func:`solver.fe.rolling.roll` and tabulates the towed (resisting) force and
the rut depth next to the measured values and the seed's FE (``solver/data/measured_rolling_tests.csv``).
A rigid wheel has no inflation pressure: the 500 and 700 kPa tests of one load share one run
(the rigid wheel is the limit of an infinitely stiff tire; what that misses is in
``docs/fe_rolling.md``).

:func:`lug_campaign`, :func:`second_pass_campaign` and :func:`lateral_flow_campaign` make pairs
of FE sweeps that differ by one physical cause (the tread lugs; the rut and the compacted soil a
first pass leaves for the second, in one multi-pass run per point, ``roll(passes=2)``; the soil's
freedom to flow sideways, 3-D strip vs plane-strain slab) and write each as a steady gap campaign
(``docs/gap.md``: ``load_N, slip, slip_angle_deg, inflation_kPa, speed_mps, towed, group`` (and
``pass``) and the channels ``Fx_N, My_Nm, sinkage_m, rut_depth_m``), so that ``kima gap`` can be
checked on data whose effect comes from physics, not from an injected formula
(``docs/fe_rolling.md``, "FE-made withheld-effect campaigns").

All quantities SI (N, m, s, Pa).
"""

import csv
import io
import math
from pathlib import Path

from .._io import read_commented_csv
from ..errors import KimaValueError
from .rolling import _pyplot, roll
from .sweep import atomic_write

__all__ = ["rolling_tests", "lug_campaign", "lateral_flow_campaign", "second_pass_campaign", "ROLLING_TEST_COLUMNS",
           "GAP_COLUMNS", "PROVENANCE_COLUMNS"]

#: Columns of the rolling-test comparison CSV (forces as resisting magnitudes [N], ruts [m]).
ROLLING_TEST_COLUMNS = ("load_N", "inflation_kPa", "Fx_measured_N", "Fx_seed_fe_N", "Fx_fe_N", "Fx_err_measured",
                        "Fx_err_seed_fe", "rut_measured_m", "rut_seed_fe_m", "rut_fe_m", "rut_err_measured",
                        "rut_err_seed_fe", "sinkage_fe_m", "status", "model")
#: Columns of an FE-made steady gap campaign (docs/gap.md).
GAP_COLUMNS = ("load_N", "slip", "slip_angle_deg", "inflation_kPa", "speed_mps", "towed", "group", "Fx_N", "My_Nm",
               "sinkage_m", "rut_depth_m")
#: Provenance columns of an FE-made campaign (after :data:`GAP_COLUMNS`; the gap reader ignores
#: them): the run's steady-state status (``ok`` / ``not_steady``), the FE model
#: (``plane_strain_slab`` / ``3d_half_strip``), mesh preset, FE soil, lugs (1) or smooth (0),
#: travel per pass [m] and the mass-scaling target step [s].
PROVENANCE_COLUMNS = ("fe_status", "fe_model", "fe_mesh", "fe_soil", "fe_lugs", "fe_travel_m", "fe_mass_scaling_dt_s")


def _finite(v):
    try:
        return math.isfinite(float(v))
    except (TypeError, ValueError):
        return False


def _write_csv(path, columns, rows, header=""):
    buf = io.StringIO()
    buf.write(header)
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(columns)
    for r in rows:
        w.writerow([f"{r[c]:.6g}" if isinstance(r[c], float) else r[c] for c in columns])
    atomic_write(path, buf.getvalue())


def _seed_rolling_tests():
    """The seed's ch. 6.4.2 tests from ``solver/data/measured_rolling_tests.csv`` (SI), as the
    records of :func:`solver.seed_data.rolling_tests` (read here: the FE stage does not import
    ``solver.seed_data``)."""
    from collections import namedtuple

    Test = namedtuple("Test", "load_N inflation_Pa Fx_fe_N Fx_measured_N rut_depth_fe_m rut_depth_measured_m")
    out = []
    for i, row in enumerate(read_commented_csv("measured_rolling_tests.csv"), start=1):
        try:
            v = {k: float(row[k]) for k in ("load_kN", "inflation_kPa", "Fx_fe_kN", "Fx_measured_kN",
                                            "rut_depth_fe_mm", "rut_depth_measured_mm")}
        except (KeyError, TypeError, ValueError) as exc:
            raise KimaValueError("measured_rolling_tests.csv", f"data row {i}: {exc}") from None
        out.append(Test(v["load_kN"] * 1e3, v["inflation_kPa"] * 1e3, v["Fx_fe_kN"] * 1e3, v["Fx_measured_kN"] * 1e3,
                        v["rut_depth_fe_mm"] / 1e3, v["rut_depth_measured_mm"] / 1e3))
    return out


def rolling_tests(out, mesh="coarse", plane_strain=False, mass_scaling_dt=4e-4, flow="file", travel=1.0,
                  progress=True, soil="test_field", **run):
    """The four towed rolling tests of seed ch. 6.4.2 with the rigid wheel on the test-field soil.

    Parameters
    ----------
    out : str or Path
        Folder: ``rolling_tests.csv`` (:data:`ROLLING_TEST_COLUMNS`), ``rolling_tests.png``
        and each run's history CSV / PNG.
    mesh : str
        Mesh preset of :func:`solver.fe.rolling.roll`.
    plane_strain : bool
        Plane-strain slab (True) or the 3-D half strip (False, default).
    mass_scaling_dt : float or None
        Mass scaling target step [s] (quasi-static rolling; ``docs/fe_rolling.md``).
    flow : str
        Flow rule of the soil file (``"file"``: the file's).
    travel : float
        Travel after the ramps [m].
    soil : str
        The test-field FE soil: ``"test_field"`` (Table 6.6 as d, beta) or ``"test_field_mc"``
        (Table 6.6 as Mohr-Coulomb, docs/fe_materials.md).
    **run
        Further :func:`solver.fe.rolling.roll` arguments.

    Returns
    -------
    dict
        ``rows`` (one per test, the CSV's columns) and ``files``.
    """
    out = Path(out)
    tests = _seed_rolling_tests()
    runs = {}
    for ld in sorted({t.load_N for t in tests}):
        kind = "ps" if plane_strain else "3d"
        try:
            runs[ld] = roll(soil=soil, flow=flow, load=ld, slip=None, travel=travel, mesh=mesh,
                            plane_strain=plane_strain, mass_scaling_dt=mass_scaling_dt, out=out,
                            name=f"towed_{ld / 1e3:.0f}kN_{kind}_{mesh}{'' if soil == 'test_field' else '_' + str(soil)}",
                            progress=progress, **run)
        except Exception as exc:            # a failed run is a row with its status, not a crash
            runs[ld] = exc
    rows = []
    model = (f"rigid wheel, {'plane strain' if plane_strain else '3-D half strip'} ({mesh}), test-field soil {soil}, "
             f"flow {flow}, mass scaling {mass_scaling_dt}")
    for t in tests:
        r = runs[t.load_N]
        ok = not isinstance(r, Exception)
        fx = -r.steady["Fx_N"] if ok else math.nan
        rut = r.rut_depth_m if ok else math.nan
        rows.append(dict(load_N=t.load_N, inflation_kPa=t.inflation_Pa / 1e3, Fx_measured_N=t.Fx_measured_N,
                         Fx_seed_fe_N=t.Fx_fe_N, Fx_fe_N=fx, Fx_err_measured=fx / t.Fx_measured_N - 1.0,
                         Fx_err_seed_fe=fx / t.Fx_fe_N - 1.0, rut_measured_m=t.rut_depth_measured_m,
                         rut_seed_fe_m=t.rut_depth_fe_m, rut_fe_m=rut,
                         rut_err_measured=rut / t.rut_depth_measured_m - 1.0,
                         rut_err_seed_fe=rut / t.rut_depth_fe_m - 1.0,
                         sinkage_fe_m=r.steady["sinkage_m"] if ok else math.nan,
                         status=r.status if ok else f"failed: {type(r).__name__}: {r}"[:200], model=model))
    out.mkdir(parents=True, exist_ok=True)
    csv_path = out / "rolling_tests.csv"
    _write_csv(csv_path, ROLLING_TEST_COLUMNS, rows,
               "# seed ch. 6.4.2 towed rolling tests: measured, the seed's FE (deformable tire) and this FE "
               "(rigid wheel);\n# Fx_* resisting force magnitudes [N], rut_* average rut depth [m], *_err = "
               "this FE / reference - 1\n")
    png = out / "rolling_tests.png"
    _plot_tests(rows, png, model)
    return dict(rows=rows, files={"csv": csv_path, "png": png},
                runs={ld: (r.params if not isinstance(r, Exception) else str(r)) for ld, r in runs.items()})


def _plot_tests(rows, png, model):
    plt = _pyplot()
    import numpy as np

    lab = [f"{r['load_N'] / 1e3:.0f} kN\n{r['inflation_kPa']:.0f} kPa" for r in rows]
    x = np.arange(len(rows))
    fig, ax = plt.subplots(1, 2, figsize=(11, 4.5))
    for a, key, scale, unit in ((ax[0], "Fx", 1e-3, "towed (resisting) force [kN]"),
                                (ax[1], "rut", 1e3, "rut depth [mm]")):
        sfx = "_N" if key == "Fx" else "_m"
        for k, (name, col) in enumerate((("measured", f"{key}_measured{sfx}"), ("seed FE (deformable tire)",
                                         f"{key}_seed_fe{sfx}"), ("this FE (rigid wheel)", f"{key}_fe{sfx}"))):
            a.bar(x + (k - 1) * 0.27, [scale * r[col] for r in rows], 0.27, label=name)
        a.set_xticks(x, lab)
        a.set_ylabel(unit)
        a.set_ylim(0.0, 1.35 * max(scale * r[c] for r in rows for c in (f"{key}_measured{sfx}", f"{key}_fe{sfx}")
                                   if math.isfinite(r[c])))
        a.grid(alpha=0.3, axis="y")
        a.legend(fontsize=8)
    fig.suptitle(f"seed ch. 6.4.2 towed tests, test-field soil, 0.25 m/s; {model}", fontsize=9)
    fig.tight_layout()
    fig.savefig(png, dpi=110)
    plt.close(fig)


def _provenance(soil, mesh, plane_strain, lugs, travel, mass_scaling_dt):
    """The :data:`PROVENANCE_COLUMNS` values (but ``fe_status``) of a campaign's runs."""
    return dict(fe_model="plane_strain_slab" if plane_strain else "3d_half_strip", fe_mesh=str(mesh),
                fe_soil=str(soil), fe_lugs=int(bool(lugs)), fe_travel_m=float(travel),
                fe_mass_scaling_dt_s=float(mass_scaling_dt) if mass_scaling_dt else 0.0)


def _campaign_rows(rows, tag, prov=None):
    """The usable rows of a sweep (``ok`` and ``not_steady``: coarse campaigns, the status is
    kept in the sweep table and in ``fe_status``) with the ``group`` of their wheel and load and
    the provenance ``prov`` (:func:`_provenance`)."""
    return [dict(r, group=f"fe_{tag}_{r['load_N'] / 1e3:.0f}kN", fe_status=r["status"], **(prov or {}))
            for r in rows if r["status"] in ("ok", "not_steady")]


def _write_campaign(path, rows, header, extra=()):
    """A steady gap campaign (docs/gap.md): :data:`GAP_COLUMNS`, the :data:`PROVENANCE_COLUMNS`
    the rows have, then ``extra``; a channel that is not a finite number in every row is left
    out (a campaign's cells are finite numbers)."""
    prov = tuple(c for c in PROVENANCE_COLUMNS if rows and all(c in r for r in rows))
    cols = [c for c in GAP_COLUMNS + tuple(extra) if c in ("group",) or all(_finite(r.get(c)) for r in rows)]
    cols = [c for c in cols if c not in extra] + list(prov) + [c for c in cols if c in extra]
    _write_csv(path, cols, rows, header)
    return path


def _pair_sweeps(out, pair, cache_dir, n_workers, progress, header):
    """Run each ``(name, cases, prov)`` of ``pair`` on the Dask sweep and write ``<name>.csv``
    (the campaign, with the provenance ``prov``) and ``<name>_sweep.csv`` (every row with its
    status). Returns ``{name: rows}``."""
    from .roll_sweep import rolling_sweep

    res = {}
    for name, cases, prov in pair:
        rows, _ = rolling_sweep(cases, out / f"{name}_sweep.csv", cache_dir=cache_dir and Path(cache_dir) / name,
                                n_workers=n_workers, progress=progress)
        res[name] = _campaign_rows(rows, name, prov)
        _write_campaign(out / f"{name}.csv", res[name], header(name))
    return res


def lug_campaign(out, loads=(15e3, 25e3, 35e3), slips=(-0.3, -0.15, -0.05, 0.05, 0.1, 0.2, 0.3, 0.45),
                 soil="chapter5", mesh="default", plane_strain=True, mass_scaling_dt=4e-4, travel=0.4,
                 inflation=700e3, cache_dir=None, n_workers=0, progress=True, **run):
    """A pair of FE sweeps differing only by the tread lugs, written as two gap campaigns.

    Parameters
    ----------
    out : str or Path
        Folder: ``smooth.csv`` and ``lugs.csv`` (:data:`GAP_COLUMNS`, the usable rows: ``ok``
        and ``not_steady``), the sweeps' full tables ``*_sweep.csv`` with the run statuses,
        and ``lug_effect.png``.
    loads, slips : sequence of float
        Wheel loads [N] and imposed slips [-] (the same grid for both).
    soil, mesh, plane_strain, mass_scaling_dt, travel : see :func:`solver.fe.rolling.roll`.
        The lugs (30 mm x 20 mm) need the ``default`` mesh (12.5 mm) to be resolved.
    inflation : float
        Inflation [Pa] written in the rows (the rigid wheel has none).

    Returns
    -------
    dict
        ``smooth``, ``lugs`` (campaign paths), ``rows`` (``{name: rows}``), ``png``.
    """
    from .roll_sweep import sweep_cases

    if not loads or not slips:
        raise KimaValueError("slips", "give at least one load and one slip")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    pair = [(name, sweep_cases(loads, slips, soil=soil, mesh=mesh, plane_strain=plane_strain, lugs=lugs,
                               mass_scaling_dt=mass_scaling_dt, travel=travel, inflation=inflation, **run),
             _provenance(soil, mesh, plane_strain, lugs, travel, mass_scaling_dt))
            for name, lugs in (("smooth", False), ("lugs", True))]
    res = _pair_sweeps(out, pair, cache_dir, n_workers, progress, lambda name: (
        f"# FE-made campaign ({name} rigid wheel, {soil} soil, {'plane strain' if plane_strain else '3-D'} "
        f"{mesh} mesh, mass scaling {mass_scaling_dt}); one cause differs between smooth.csv and "
        "lugs.csv: the tread lugs (solver.fe.rolling.LUG_DEFAULTS)\n"))
    _plot_pair(res, out / "lug_effect.png", "FE-made withheld-effect pair: tread lugs vs smooth rigid wheel",
               {"smooth": "--", "lugs": "-"})
    return dict(smooth=out / "smooth.csv", lugs=out / "lugs.csv", rows=res, png=out / "lug_effect.png")


def lateral_flow_campaign(out, loads=(15e3, 25e3, 35e3), slips=(-0.3, -0.15, -0.05, 0.05, 0.1, 0.2, 0.3, 0.45),
                          soil="chapter5", mesh="tiny", mass_scaling_dt=4e-4, travel=0.4, inflation=700e3,
                          cache_dir=None, n_workers=0, progress=True, **run):
    """A pair of FE sweeps differing only by the soil's freedom to flow sideways.

    ``no_side_flow``: the plane-strain slab (every soil node held in y: the soil under the
    wheel can only move in the x-z plane, the kinematics the KIMA contact model assumes, whose
    stresses act in the wheel's plane only); ``side_flow``: the 3-D half strip beside the
    same wheel on the same soil, mesh size, grid and run settings (the soil beside and under
    the wheel is free to flow out of the track and heave up beside it). Written as two gap
    campaigns, ``no_side_flow.csv`` and ``side_flow.csv``, plus ``*_sweep.csv`` and
    ``lateral_flow.png``.

    Parameters
    ----------
    out : str or Path
        Output folder.
    loads, slips : sequence of float
        Wheel loads [N] and imposed slips [-].
    soil, mesh, mass_scaling_dt, travel : see :func:`solver.fe.rolling.roll`.
    inflation : float
        Inflation [Pa] written in the rows (the rigid wheel has none).

    **Roles** (docs/fe_rolling.md "Lateral soil flow"): KIMA's plate-calibrated laws already
    carry the soil's side escape, so the 3-D strip is the effect-free ``twin`` and the slab
    (no side escape: the soil a driven wheel drags back stays in its track) carries the
    ``withheld`` effect; the first version had them the other way round.

    Returns
    -------
    dict
        ``no_side_flow``, ``side_flow`` (campaign paths), ``twin`` (= ``side_flow``),
        ``withheld`` (= ``no_side_flow``), ``rows``, ``png``.
    """
    from .roll_sweep import sweep_cases

    if not loads or not slips:
        raise KimaValueError("slips", "give at least one load and one slip")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    pair = [(name, sweep_cases(loads, slips, soil=soil, mesh=mesh, plane_strain=ps, mass_scaling_dt=mass_scaling_dt,
                               travel=travel, inflation=inflation, **run),
             _provenance(soil, mesh, ps, False, travel, mass_scaling_dt))
            for name, ps in (("no_side_flow", True), ("side_flow", False))]
    res = _pair_sweeps(out, pair, cache_dir, n_workers, progress, lambda name: (
        f"# FE-made campaign ({name}: {'plane-strain slab' if name == 'no_side_flow' else '3-D half strip'}, "
        f"rigid smooth wheel, {soil} soil, {mesh} mesh, mass scaling {mass_scaling_dt}); one cause differs "
        "between no_side_flow.csv and side_flow.csv: the soil's lateral flow (twin: side_flow.csv, the 3-D strip; "
        "withheld effect: no_side_flow.csv, no side escape)\n"))
    _plot_pair(res, out / "lateral_flow.png",
               "FE-made withheld-effect pair: lateral soil flow (3-D strip) vs none (plane strain)",
               {"no_side_flow": "--", "side_flow": "-"})
    return dict(no_side_flow=out / "no_side_flow.csv", side_flow=out / "side_flow.csv",
                twin=out / "side_flow.csv", withheld=out / "no_side_flow.csv", rows=res,
                png=out / "lateral_flow.png")


def second_pass_campaign(out, loads=(15e3, 25e3, 35e3), slips=(-0.3, -0.15, -0.05, 0.05, 0.1, 0.2, 0.3, 0.45),
                         soil="chapter5", mesh="coarse", plane_strain=True, mass_scaling_dt=4e-4, travel=0.5,
                         run_out=0.5, inflation=700e3, cache_dir=None, n_workers=0, progress=True, **run):
    """The same wheel twice over the same soil bed: first pass (virgin soil) vs second pass.

    One multi-pass run per grid point (:func:`solver.fe.rolling.roll` with ``passes=2``): the
    second pass starts on the rut, the stresses and the compacted (cap-hardened) soil the first
    left. The first pass is what the KIMA model assumes (virgin soil, no memory); the second
    carries the withheld effect (the rut and the densified, stiffer soil). Writes
    ``first_pass.csv``, ``second_pass.csv`` (``pass`` 1 / 2) and the gap campaign of both,
    ``passes.csv`` (with the ``pass`` column the ``multi_pass`` candidate needs,
    docs/gap.md); ``passes_sweep.csv`` (every row with its status) and ``second_pass.png``.

    Parameters
    ----------
    out : str or Path
        Output folder.
    loads, slips : sequence of float
        Wheel loads [N] and imposed slips [-] (the same in both passes).
    soil, mesh, plane_strain, mass_scaling_dt, travel, run_out : see :func:`solver.fe.rolling.roll`.
    inflation : float
        Inflation [Pa] written in the rows (the rigid wheel has none).

    Returns
    -------
    dict
        ``first``, ``second``, ``passes`` (campaign paths), ``rows`` (``{"first": ..., "second": ...}``),
        ``png``.
    """
    from .roll_sweep import passes_sweep, sweep_cases, write_rows

    if not loads or not slips:
        raise KimaValueError("slips", "give at least one load and one slip")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    cases = sweep_cases(loads, slips, soil=soil, mesh=mesh, plane_strain=plane_strain, mass_scaling_dt=mass_scaling_dt,
                        travel=travel, run_out=run_out, inflation=inflation, passes=2, **run)
    rows, _ = passes_sweep(cases, cache_dir or out / "passes_cache", n_workers=n_workers, progress=progress)
    write_rows(rows, out / "passes_sweep.csv")
    good = _campaign_rows(rows, "passes", _provenance(soil, mesh, plane_strain, False, travel, mass_scaling_dt))
    # a grid point is used only when both its passes are (the pair stays paired)
    keys = {}
    for r in good:
        keys.setdefault((r["load_N"], r["slip"] if not r["towed"] else "towed", r["slip_angle_deg"]), set()).add(r["pass"])
    good = [r for r in good if keys[(r["load_N"], r["slip"] if not r["towed"] else "towed", r["slip_angle_deg"])] == {1, 2}]
    head = (f"# FE-made campaign (rigid smooth wheel, {soil} soil, {'plane strain' if plane_strain else '3-D'} "
            f"{mesh} mesh, mass scaling {mass_scaling_dt}, {travel} m per pass): {{what}}\n")
    first = [r for r in good if r["pass"] == 1]
    second = [r for r in good if r["pass"] == 2]
    paths = dict(first=out / "first_pass.csv", second=out / "second_pass.csv", passes=out / "passes.csv")
    _write_campaign(paths["first"], first, head.format(what="first pass, virgin soil"), ("pass",))
    _write_campaign(paths["second"], second, head.format(what="second pass in the first's rut (compacted soil)"),
                    ("pass",))
    _write_campaign(paths["passes"], good, head.format(
        what="both passes; one cause differs between pass 1 and pass 2: the rut and the compacted soil of pass 1"),
        ("pass",))
    res = {"first pass": first, "second pass": second}
    _plot_pair(res, out / "second_pass.png", "FE-made withheld-effect pair: second pass in the rut vs first pass",
               {"first pass": "--", "second pass": "-"}, rut=True)
    return dict(rows=res, png=out / "second_pass.png", **paths)


def _plot_pair(res, png, title, styles, rut=False):
    plt = _pyplot()

    n = 3 if rut else 2
    fig, ax = plt.subplots(1, n, figsize=(5.2 * n, 4.2))
    chans = [("Fx_N", 1e-3, "Fx (traction +) [kN]"), ("sinkage_m", 1e3, "sinkage below the original surface [mm]")]
    if rut:
        chans.append(("rut_depth_m", 1e3, "rut depth after the pass [mm]"))
    for ci, (name, rows) in enumerate(res.items()):
        for k, ld in enumerate(sorted({r["load_N"] for r in rows})):
            rr = sorted((r for r in rows if r["load_N"] == ld), key=lambda r: r["slip"])
            for a, (key, sc, _) in zip(ax, chans):
                a.plot([r["slip"] for r in rr], [sc * r[key] for r in rr], styles[name], color=f"C{k}",
                       marker="o" if styles[name] == "-" else "s", ms=4, label=f"{name}, {ld / 1e3:.0f} kN")
    for a, (_, _, lab) in zip(ax, chans):
        a.set_xlabel("slip [-]")
        a.set_ylabel(lab)
        a.grid(alpha=0.3)
    ax[0].legend(fontsize=7)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(png, dpi=110)
    plt.close(fig)
