"""The shipped identified FE Magic Formula table (solver/data/mf_fe_identified.csv).

No FE runs here: the table is checked against the FE sweep it was fitted to (shipped next to it
as solver/data/mf_fe_identified_sweep.csv), refitted from that sweep, run once through
KimaTire.fmu in MF mode (mode 2), and the fit's coefficient intervals are checked against the
closed form of a one-parameter linear least-squares fit.
"""

import csv
import json
import math

import numpy as np
import pytest

from solver.mf import load_table
from solver.mf.build import FitOptions
from solver.mf.evaluate import evaluate
from solver.mf.fitting import MF_NAMES, coef_intervals, fit_mf
from solver.model import Tire
from solver.seed_data import DATA_DIR

TABLE = DATA_DIR / "mf_fe_identified.csv"
SWEEP = DATA_DIR / "mf_fe_identified_sweep.csv"
R = Tire.bridgestone_10_00_20().r


def _rows(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(ln for ln in fh if not ln.lstrip().startswith("#")))


@pytest.fixture(scope="module")
def table():
    return load_table(TABLE)


def test_table_loads_complete_with_provenance(table):
    assert not table.missing and table.source == "fe"
    text = TABLE.read_text()
    assert "mf_fe_identified_sweep.csv" in text and "kima mf fit --source csv" in text   # provenance
    assert "kima fe sweep" in SWEEP.read_text()
    loads = sorted({r["load_N"] for r in table.records})
    sweep_loads = sorted({float(r["load_N"]) for r in _rows(SWEEP)})
    assert loads == sweep_loads and len(loads) >= 2


def test_table_matches_its_sweep_within_the_stated_rmse(table):
    """Per fitted curve: the table evaluated (the kernels of MF mode) at the FE operating points
    misses the FE rows by an RMS <= the fit's stated rmse and a maximum <= its max_abs."""
    rows = _rows(SWEEP)
    n = 0
    for rec in table.records:
        q, load = rec["quantity"], rec["load_N"]
        col, xcol, zero = {"fx": ("Fx_N", "slip", "slip_angle_deg"),
                           "fy": ("Fy_N", "slip_angle_deg", "slip"),
                           "mz": ("Mz_Nm", "slip_angle_deg", "slip")}[q]
        sel = [r for r in rows if float(r["load_N"]) == load and float(r[zero]) == 0.0]
        x = np.array([float(r[xcol]) for r in sel])
        y = np.array([float(r[col]) for r in sel]) / load
        assert x.size >= 8, (q, load, x.size)           # a curve with more points than coefficients
        if q == "fx":
            res = evaluate(table, load=load, slip=x, slip_angle=0.0, inflation=rec["inflation_Pa"])
            yt = res.Fx / load
        else:
            res = evaluate(table, load=load, slip=0.0, slip_angle=np.radians(x), inflation=rec["inflation_Pa"])
            yt = (res.Fy if q == "fy" else res.Mz) / load
        assert not np.any(res.clamped)
        err = yt - y
        assert math.sqrt(np.mean(err ** 2)) <= rec["rmse"] * (1 + 1e-6) + 1e-12, (q, load)
        assert np.max(np.abs(err)) <= rec["max_abs"] * (1 + 1e-6) + 1e-12, (q, load)
        n += 1
    assert n == 3 * len({r["load_N"] for r in table.records})


def test_refit_from_the_shipped_sweep_reproduces_the_table(table):
    """The provenance is real: fitting the shipped sweep's first node (20 kN, no start from a
    neighbouring load) again with the table's fit options gives the shipped curves, with finite
    coefficient intervals (more points than coefficients)."""
    opts = FitOptions()
    rows = [r for r in _rows(SWEEP) if float(r["load_N"]) == 20e3]
    load = 20e3
    for q, col, xcol, zero, model in (("fx", "Fx_N", "slip", "slip_angle_deg", opts.fx_model),
                                      ("fy", "Fy_N", "slip_angle_deg", "slip", opts.fy_model)):
        sel = [r for r in rows if float(r[zero]) == 0.0]
        x = np.array([float(r[xcol]) for r in sel])
        x = x if q == "fx" else np.radians(x)
        f = fit_mf(x, np.array([float(r[col]) for r in sel]) / load, model, opts.n_starts, opts.seed,
                   C_max=opts.C_max, E_max=opts.E_max)
        xs = np.linspace(-0.5, 0.3, 17) if q == "fx" else np.radians(np.linspace(1, 25, 9))
        if q == "fx":
            t = evaluate(table, load=load, slip=xs, slip_angle=0.0, inflation=700e3).Fx / load
        else:
            t = evaluate(table, load=load, slip=0.0, slip_angle=xs, inflation=700e3).Fy / load
        assert np.max(np.abs(f(xs) - t)) <= 1e-3, q
        assert all(np.isfinite(v) for v in f.ci95.values()) and f.cond > 1.0


def test_coef_intervals_closed_form_one_parameter():
    """With only D free the MF is linear in D (y = D g(x)): the 95 % half width is
    t(0.975, n-1) s / sqrt(sum g^2), s^2 = SSR / (n - 1)."""
    from scipy.stats import t as student_t

    x = np.linspace(-0.5, 0.3, 11)
    c = np.array([0.7, 1.3, 6.0, -0.5, 0, 0, 0, 0, 1.0])
    g = np.sin(1.3 * np.arctan(6.0 * x - (-0.5) * (6.0 * x - np.arctan(6.0 * x))))   # seed eq. 4.23, D = 1
    rng = np.random.default_rng(3)
    resid = rng.normal(0, 0.01, x.size)
    free = np.zeros(len(MF_NAMES), bool)
    free[0] = True
    ci, cond = coef_intervals(x, resid, c, free)
    s = math.sqrt(np.sum(resid ** 2) / (x.size - 1))
    assert ci["D"] == pytest.approx(student_t.ppf(0.975, x.size - 1) * s / math.sqrt(np.sum(g ** 2)), rel=1e-5)
    assert cond == pytest.approx(1.0)


def test_four_points_identify_nothing():
    """A 4-point curve (the coarse loop sweep) has no degrees of freedom left: infinite intervals."""
    x = np.array([-0.3, 0.0, 0.2, 0.5])
    f = fit_mf(x, np.array([-0.3, 0.01, 0.25, 0.35]), "4.23-odd", n_starts=2)
    assert set(f.ci95) == {"D", "C", "B", "E", "BCD"} and all(math.isinf(v) for v in f.ci95.values())


def _scenario(table, loads, slips, angles):
    """The loop test's scenario (tests/test_fe_rolling.py) at this table's loads and points."""
    import importlib.util
    from pathlib import Path

    spec = importlib.util.spec_from_file_location("_fe_rolling_tests", Path(__file__).with_name("test_fe_rolling.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    text = mod.FE_MF_SCENARIO.format(table=table.as_posix())
    for old, new in (("load = [20000.0, 34000.0]", f"load = {loads}"),
                     ("slips = [-0.3, 0.2]", f"slips = {slips}"),
                     ("slip_angles_deg = [5.0, 10.0, 20.0]", f"slip_angles_deg = {angles}")):
        assert old in text
        text = text.replace(old, new)
    return text


def test_identified_table_runs_in_the_fmu_mode_2(table, fmu, tmp_path):
    """kima run with [model] mode = "mf" and the shipped table: at FE operating points the
    co-simulation's steady Fx (pure slip) and Fy (pure cornering) equal the FE rows within the
    fit's stated max_abs (x load) plus 1 % of the load for the rig (slip control, settling)."""
    from solver.cli import main

    rows = _rows(SWEEP)
    loads = sorted({float(r["load_N"]) for r in rows})
    slips, angles = [-0.3, 0.2], [6.0, 15.0]
    scn = tmp_path / "s.toml"
    scn.write_text(_scenario(TABLE, loads, slips, angles))
    out = tmp_path / "run"
    assert main(["run", str(scn), "--fmu", str(fmu), "--out", str(out), "--no-plots", "--quiet"]) == 0
    s = json.loads((out / "summary.json").read_text())
    fe = {(float(r["load_N"]), float(r["slip"]), float(r["slip_angle_deg"])): r for r in rows}
    tol = {(rec["quantity"], rec["load_N"]): rec["max_abs"] for rec in table.records}
    n = 0
    for v in ("longitudinal", "cornering"):
        assert s["variants"][v]["mode"] == "mf" and s["variants"][v]["backend"] == "fmu"
        for p in s["variants"][v]["points"]:
            key = (p["load"], round(p["slip"], 6), round(math.degrees(p["slip_angle"]), 6))
            r = fe[key]
            assert abs(p["Fz"] - p["load"]) <= 0.01 * p["load"]
            if v == "longitudinal":
                assert abs(p["Fx"] - float(r["Fx_N"])) <= (tol["fx", p["load"]] + 0.01) * p["load"], key
            else:
                assert abs(p["Fy"] - float(r["Fy_N"])) <= (tol["fy", p["load"]] + 0.01) * p["load"], key
            n += 1
    assert n == len(loads) * (len(slips) + len(angles))


def test_seed_differences_against_table_5_11_from_its_coefficients(table):
    """solver.mf.fe_compare: the seed side at slip 0 equals seed eq. 4.23 with the Table 5.11
    coefficients (read from solver/data/mf_coefficients.csv here), the table side equals
    evaluate(), and diff = table - seed."""
    from solver.mf.fe_compare import seed_differences

    rows = seed_differences(table)
    assert len(rows) == 120 and not any(r["clamped"] for r in rows)
    coef = {(float(r["inflation_kPa"]), float(r["load_kN"])): r for r in _rows(DATA_DIR / "mf_coefficients.csv")
            if r["source"] == "fe_table_5.11"}
    n = 0
    for r in rows:
        if r["channel"] != "Fx_N" or r["slip"] != 0.0:
            continue
        c = {k: float(coef[r["inflation_kPa"], r["load_N"] / 1e3][k]) for k in ("D", "C", "B", "E", "Sh", "Sv")}
        bu = c["B"] * (0.0 + c["Sh"])
        fx = c["D"] * math.sin(c["C"] * math.atan(bu - c["E"] * (bu - math.atan(bu)))) + c["Sv"]   # seed eq. 4.23
        assert r["seed_N"] == pytest.approx(fx * r["load_N"], rel=1e-3)
        t = evaluate(table, load=r["load_N"], slip=0.0, slip_angle=0.0, inflation=700e3).Fx
        assert r["table_N"] == pytest.approx(float(t)) and r["diff_N"] == pytest.approx(r["table_N"] - r["seed_N"])
        n += 1
    assert n == 4


def test_fe_compare_bad_input_exits_nonzero(tmp_path, capsys):
    from solver.mf.fe_compare import main

    assert main([str(tmp_path / "missing.csv"), "--out", str(tmp_path / "d.csv")]) == 2
    assert "file not found" in capsys.readouterr().err
    assert main([str(TABLE), "--out", str(tmp_path / "d.csv"), "--inflation", "nan"]) == 2
    assert "inflation" in capsys.readouterr().err and not (tmp_path / "d.csv").exists()
    assert main([str(TABLE), "--out", str(tmp_path / "d.csv"), "--per-pressure"]) == 2   # one-pressure table
    assert "pressure axis" in capsys.readouterr().err and not (tmp_path / "d.csv").exists()
    assert main([str(TABLE), "--out", str(tmp_path / "d.csv"), "--runs", str(tmp_path / "none.csv")]) == 2
    assert "not found" in capsys.readouterr().err and not (tmp_path / "d.csv").exists()


def test_fe_compare_per_pressure_reads_each_seed_row_at_its_pressure():
    """seed_differences(table, None): each seed row read at its own inflation. On a one-pressure
    table that is the same curve everywhere (nearest node, flagged clamped at the other pressure)."""
    from solver.mf.fe_compare import seed_differences

    table = load_table(TABLE)
    a, b = seed_differences(table, 700e3), seed_differences(table, None)
    assert [r["table_N"] for r in a] == [r["table_N"] for r in b]
    assert all(r["clamped"] == (r["inflation_kPa"] != 700.0) for r in b if r["load_N"] in (20e3, 30e3))


# ---- the deformable tire's slip runs (solver/data/mf_fe_deformable_runs.csv) -------------------------

DEF_RUNS = DATA_DIR / "mf_fe_deformable_runs.csv"
DEF_RUNS_30 = DATA_DIR / "mf_fe_deformable_runs_30kN.csv"


def test_deformable_runs_physics():
    """The calibrated deformable tire's slip runs (the sweep's record): every row deformable at its
    modelled pressure, the load carried; a braked tire has Fx < 0; Fx rises with the slip at each
    pressure; the power the wheel takes, -My omega - Fx v (drive torque
    times spin minus the traction's power), is > 0 in every run (the soil's plasticity, the contact
    friction and the bounce damper only dissipate); the axle moment My falls with the slip (a braking
    torque from slip -0.1 on; near slip 0 the rolling resistance's moment still asks for a drive
    torque at 30 kN); and at 20 kN, slip 0 the deformable tire's Fx
    lies below the rigid wheel's on the same soil, mesh and speed (an independent path: the identified
    sweep), i.e. the deflecting tire adds rolling resistance (not at 30 kN: docs/fe_rolling.md, "The
    deformable tire's MF table"); the 30 kN curves are those of the 0.2 m runs."""
    rows30 = _rows(DEF_RUNS_30)
    rows = _rows(DEF_RUNS) + rows30
    assert rows and {r["tire_model"] for r in rows} == {"deformable"}
    assert {float(r["inflation_kPa"]) for r in rows} == {500.0, 700.0}
    assert {float(r["load_N"]) for r in rows30} == {30e3} and len(rows30) == 24
    assert all("kima fe sweep --tire deformable" in f.read_text() for f in (DEF_RUNS, DEF_RUNS_30))
    rigid0 = {float(r["load_N"]): float(r["Fx_N"]) for r in _rows(SWEEP) if float(r["slip"]) == 0.0
              and float(r["slip_angle_deg"]) == 0.0}
    by_p, my_p = {}, {}
    ids30 = {id(r) for r in rows30}
    n0 = 0
    for r in rows:
        load, slip, fx, my = (float(r[k]) for k in ("load_N", "slip", "Fx_N", "My_Nm"))
        v = float(r["speed_mps"])
        # the load carried within 5 % (6 % where the tire is still sinking at the end: not_steady)
        tol = 0.05 if r["status"] == "ok" else 0.06
        assert r["status"] in ("ok", "not_steady") and abs(float(r["Fz_N"]) - load) <= tol * load, r
        omega = v / (R * (1.0 - slip))                 # seed eq. 4.22 solved for the imposed spin
        assert -my * omega - fx * v > 0.0, r
        if slip < 0.0:
            assert fx < 0.0 and (my > 0.0 or slip > -0.1), r
        if load == 20e3 or id(r) in ids30:    # the 30 kN curves from the 0.2 m runs
            by_p.setdefault((load, float(r["inflation_kPa"])), {})[slip] = fx
            my_p.setdefault((load, float(r["inflation_kPa"])), {})[slip] = my
            if slip == 0.0 and load == 20e3:
                assert fx < rigid0[load], (r, rigid0[load])
                n0 += 1
    assert n0 == 2 and len(by_p) == 4
    for p, fx in by_p.items():
        s = sorted(fx)
        assert all(fx[a] < fx[b] for a, b in zip(s, s[1:])), (p, fx)
        my = my_p[p]                                # the braking torque grows with the braking slip
        assert all(my[a] > my[b] for a, b in zip(s, s[1:])), (p, my)



DEF_LAT = DATA_DIR / "mf_fe_deformable_lateral_runs.csv"
DEF_LAT_30 = DATA_DIR / "mf_fe_deformable_lateral_runs_30kN.csv"


def test_deformable_lateral_runs_physics():
    """The calibrated deformable tire's pure-cornering runs (the whole tire on the full strip; the
    sweep's records at 20 and 30 kN): every row deformable at its modelled pressure at slip 0, the load carried; the
    lateral force opposes the lateral slip (alpha > 0 gives Fy < 0, docs/design.md section 2) and
    grows with the angle at each (load, pressure); the power the wheel takes, -My omega - Fx v -
    Fy v tan(alpha), is > 0 in every run (only dissipation); the tire sinks deeper as the angle grows
    (the lateral bulldozing; docs/fe_rolling.md, "The deformable tire's slip-angle runs")."""
    rows = _rows(DEF_LAT) + _rows(DEF_LAT_30)
    assert rows and {r["tire_model"] for r in rows} == {"deformable"}
    assert {float(r["inflation_kPa"]) for r in rows} == {500.0, 700.0}
    assert {float(r["load_N"]) for r in rows} == {20e3, 30e3}
    assert all("kima fe sweep --tire deformable" in f.read_text() for f in (DEF_LAT, DEF_LAT_30))
    curves, sinks = {}, {}
    for r in rows:
        load, a, fx, fy, my = (float(r[k]) for k in ("load_N", "slip_angle_deg", "Fx_N", "Fy_N", "My_Nm"))
        v = float(r["speed_mps"])
        assert float(r["slip"]) == 0.0 and a > 0.0, r
        assert r["status"] in ("ok", "not_steady") and abs(float(r["Fz_N"]) - load) <= 0.05 * load, r
        assert fy < 0.0, r
        omega = v / R                                   # seed eq. 4.22 at slip 0
        assert -my * omega - fx * v - fy * v * math.tan(math.radians(a)) > 0.0, r
        curves.setdefault((load, float(r["inflation_kPa"])), {})[a] = fy
        sinks.setdefault((load, float(r["inflation_kPa"])), {})[a] = float(r["sinkage_m"])
    assert len(curves) == 4
    for node, fy in curves.items():
        s = sorted(fy)
        assert len(s) >= 6 and all(fy[a] > fy[b] for a, b in zip(s, s[1:])), (node, fy)
        z = sinks[node]
        assert all(z[a] < z[b] for a, b in zip(s, s[1:])), (node, z)
    for p in (500.0, 700.0):                            # the heavier load sinks deeper and pushes harder
        for a in curves[(20e3, p)]:
            assert curves[(30e3, p)][a] < curves[(20e3, p)][a] and sinks[(30e3, p)][a] > sinks[(20e3, p)][a]


DEF_TABLE = DATA_DIR / "mf_fe_deformable.csv"
DEF_SWEEP = DATA_DIR / "mf_fe_deformable_sweep.csv"


def test_deformable_table_follows_its_runs_at_each_pressure():
    """The deformable-tire MF table (solver/data/mf_fe_deformable.csv): a node per pressure at 20 and
    30 kN, made from the shipped runs (provenance), fx fitted to >= 8 slips (more points than its 7
    coefficients) with its slope B C D identified (finite interval); evaluated at each node (the
    kernels of MF mode) it misses every FE run of the records (the sweeps' --out, independent files
    from the campaign the fit read) by at most the fit's stated max_abs, with nothing clamped: Fx
    against the slip runs (at 30 kN the 0.2 m reruns, which replace the record's 0.05 m pure-rolling
    runs) and its slope at slip 0 against theirs, Fy and Mz against the tire's own pure-cornering
    runs."""
    table = load_table(DEF_TABLE)
    assert not table.missing and table.source == "fe"
    assert "mf_fe_deformable_sweep.csv" in DEF_TABLE.read_text()
    for f in ("mf_fe_deformable_runs.csv", "mf_fe_deformable_runs_30kN.csv", "mf_fe_deformable_lateral_runs.csv",
              "mf_fe_deformable_lateral_runs_30kN.csv"):
        assert f in DEF_SWEEP.read_text(), f
    nodes = {(rec["inflation_Pa"], rec["load_N"]): rec for rec in table.records if rec["quantity"] == "fx"}
    assert sorted(nodes) == [(p, ld) for p in (500e3, 700e3) for ld in (20e3, 30e3)]
    report = json.loads((DATA_DIR / "mf_fe_deformable_report.json").read_text())
    assert sum(f.get("quantity") == "fx" for f in report["fits"]) == 4
    for f in report["fits"]:
        if f.get("quantity") == "fx":
            assert f["n"] >= 8
            if f["load_N"] == 20e3:        # at 30 kN the optimum shifts the curve (Sh, Sv): BCD is not its slope at 0
                assert math.isfinite(f["ci95"]["BCD"]) and f["ci95"]["BCD"] < 0.5 * abs(f["coef"]["BCD"])
    runs = [r for r in _rows(DEF_RUNS) if float(r["load_N"]) == 20e3] + _rows(DEF_RUNS_30)
    n = 0
    for (p, load), rec in nodes.items():
        sel = [r for r in runs if float(r["inflation_kPa"]) * 1e3 == p and float(r["load_N"]) == load]
        assert len(sel) >= 8
        x = np.array([float(r["slip"]) for r in sel])
        y = np.array([float(r["Fx_N"]) for r in sel]) / load
        res = evaluate(table, load=load, slip=x, slip_angle=0.0, inflation=p)
        assert not np.any(res.clamped)
        assert np.max(np.abs(res.Fx / load - y)) <= rec["max_abs"] * (1 + 1e-6) + 1e-12, (p, load)
        # the curve's slope at slip 0 against the runs' central difference at +-0.05
        d = dict(zip(x, y))
        h = 1e-4
        ends = evaluate(table, load=load, slip=np.array([-h, h]), slip_angle=0.0, inflation=p).Fx / load
        assert (ends[1] - ends[0]) / (2 * h) == pytest.approx((d[0.05] - d[-0.05]) / 0.1, rel=0.12), (p, load)
        n += len(sel)
    assert n == 44
    # fy and mz are the tire's own (its pure-cornering runs, not the rigid wheel's), per node
    assert {r["tire_model"] for r in _rows(DEF_SWEEP)} == {"deformable"}
    lat = _rows(DEF_LAT) + _rows(DEF_LAT_30)
    n = 0
    for q, ch in (("fy", "Fy_N"), ("mz", "Mz_Nm")):
        for rec in (r for r in table.records if r["quantity"] == q):
            p, load = rec["inflation_Pa"], rec["load_N"]
            sel = [r for r in lat if float(r["inflation_kPa"]) * 1e3 == p and float(r["load_N"]) == load]
            assert len(sel) >= 6
            a = np.radians([float(r["slip_angle_deg"]) for r in sel])
            y = np.array([float(r[ch]) for r in sel]) / load
            res = evaluate(table, load=load, slip=0.0, slip_angle=a, inflation=p)
            assert not np.any(res.clamped)
            got = (res.Fy if q == "fy" else res.Mz) / load
            assert np.max(np.abs(got - y)) <= rec["max_abs"] * (1 + 1e-6) + 1e-12, (q, p, load)
            n += len(sel)
    assert n == 2 * 28


def test_deformable_table_runs_in_the_fmu_mode_2_at_its_pressures(fmu, tmp_path):
    """kima run in MF mode with the deformable table and [tire] inflation_pressure = 500 / 700 kPa:
    the co-simulation's steady Fx equals the FE run at that pressure within the fit's max_abs plus
    1 % of the load (rig settling), Fz the load within 1 %."""
    from solver.cli import main
    table = load_table(DEF_TABLE)
    tol = {rec["inflation_Pa"]: rec["max_abs"] for rec in table.records if rec["quantity"] == "fx"}
    fe = {(float(r["inflation_kPa"]) * 1e3, float(r["slip"])): float(r["Fx_N"])
          for r in _rows(DEF_RUNS) if float(r["load_N"]) == 20e3}
    slips = [-0.3, 0.1]
    n = 0
    for p in (500e3, 700e3):
        text = _scenario(DEF_TABLE, [20000.0], slips, [6.0])
        text = text.replace('preset = "bridgestone_10_00_20"', f'preset = "bridgestone_10_00_20"\ninflation_pressure = {p}')
        assert f"inflation_pressure = {p}" in text
        scn = tmp_path / f"s{p:.0f}.toml"
        scn.write_text(text)
        out = tmp_path / f"run{p:.0f}"
        assert main(["run", str(scn), "--fmu", str(fmu), "--out", str(out), "--no-plots", "--quiet"]) == 0
        s = json.loads((out / "summary.json").read_text())
        v = s["variants"]["longitudinal"]
        assert v["mode"] == "mf" and v["backend"] == "fmu" and v["tire"]["inflation_pressure"] == p
        for pt in v["points"]:
            assert abs(pt["Fz"] - 20e3) <= 0.01 * 20e3
            ref = fe[(p, round(pt["slip"], 6))]
            assert abs(pt["Fx"] - ref) <= (tol[p] + 0.01) * 20e3, (p, pt["slip"], pt["Fx"], ref)
            n += 1
    assert n == 2 * len(slips)




# ---- the lateral mesh / travel check (solver/data/mf_fe_lateral_check.csv) ------------------------

LAT_CHECK = DATA_DIR / "mf_fe_lateral_check.csv"


def test_lateral_check_reproduces_the_tables_runs_and_its_physics():
    """The check's tiny 0.3 m runs are the table's own runs (same code path, same settings: every
    channel equal to the shipped sweep's row), and every check run carries the load, has Fy opposing
    the slip angle and growing with it (docs/fe_rolling.md, "Lateral mesh and travel check")."""
    check = _rows(LAT_CHECK)
    sweep = {(float(r["load_N"]), float(r["slip_angle_deg"])): r for r in _rows(SWEEP)
             if float(r["slip"]) == 0.0 and float(r["slip_angle_deg"]) > 0}
    base = [r for r in check if r["mesh"] == "tiny" and float(r["travel_m"]) == 0.3]
    assert len(base) == 2
    for r in base:
        ref = sweep[(float(r["load_N"]), float(r["slip_angle_deg"]))]
        for c in ("Fx_N", "Fy_N", "Mz_Nm", "My_Nm", "sinkage_m", "Fz_N"):
            assert float(r[c]) == pytest.approx(float(ref[c]), rel=1e-8, abs=1e-6), c
    for (mesh, travel) in {(r["mesh"], r["travel_m"]) for r in check}:
        runs = sorted((r for r in check if (r["mesh"], r["travel_m"]) == (mesh, travel)),
                      key=lambda r: float(r["slip_angle_deg"]))
        fy = [float(r["Fy_N"]) for r in runs]
        assert all(f < 0 for f in fy) and fy[1] < fy[0], (mesh, travel, fy)
        for r in runs:
            assert float(r["Fz_N"]) == pytest.approx(float(r["load_N"]), rel=0.02)


# ---- combined slip (solver/data/mf_fe_combined*.csv) --------------------------------------------

COMB_TABLE = DATA_DIR / "mf_fe_combined.csv"
COMB_SWEEP = DATA_DIR / "mf_fe_combined_sweep.csv"
COMB_HELD = DATA_DIR / "mf_fe_combined_held_out.csv"


def test_combined_rows_are_combined_and_their_runs_repeat_the_identified_sweep():
    """The fitted grid holds only combined rows (slip and slip angle both non-zero) of the rigid
    wheel; the held-out sweep's pure-cornering runs (6 and 15 deg, the same settings) equal the
    identified sweep's rows to every printed digit (the same code path, deterministic)."""
    grid = _rows(COMB_SWEEP)
    assert len(grid) == 24 and all(float(r["slip"]) != 0.0 and float(r["slip_angle_deg"]) != 0.0 for r in grid)
    assert "# tire_model: rigid" in COMB_SWEEP.read_text()
    ident = {(r["load_N"], float(r["slip_angle_deg"])): r for r in _rows(SWEEP)
             if float(r["slip"]) == 0.0 and float(r["slip_angle_deg"]) != 0.0}
    n = 0
    for r in _rows(COMB_HELD):
        if float(r["slip"]) == 0.0 and float(r["slip_angle_deg"]) != 0.0:
            ref = ident[(r["load_N"], float(r["slip_angle_deg"]))]
            assert all(r[k] == ref[k] for k in ("Fx_N", "Fy_N", "Mz_Nm", "Fz_N", "sinkage_m")), (r, ref)
            n += 1
    assert n == 4


def test_combined_table_weighting_predicts_held_out_fx_better_than_none():
    """mf_fe_combined.csv (provenance: the identified sweep plus the combined grid): its pure-slip
    coefficients are the identified table's (the combined rows enter only the weighting), the
    weighting is on at every node (wB1 != 0), so at pure slip both tables read the same; on the 8
    held-out combined runs (slips and angles not in the grid) its Fx lies closer to the FE than
    the identified table's (G = 1), by the RMS over the points (docs/fe_rolling.md, "Combined slip":
    Fy is not, and is not asserted)."""
    assert "mf_fe_combined_sweep.csv" in COMB_TABLE.read_text()
    comb, ident = load_table(COMB_TABLE), load_table(TABLE)
    key = lambda rec: (rec["quantity"], rec["load_N"])          # noqa: E731
    ref = {key(rec): rec for rec in ident.records}
    for rec in comb.records:
        assert all(rec[k] == ref[key(rec)][k] for k in ("D", "C", "B", "E")), key(rec)
        assert rec["wB1"] != 0.0 and ref[key(rec)]["wB1"] == 0.0, key(rec)
    for ld in (20e3, 30e3):
        a, b = (evaluate(t, load=ld, slip=np.array([-0.2, 0.0, 0.2]), slip_angle=0.0, inflation=700e3) for t in (comb, ident))
        assert np.allclose(a.Fx, b.Fx, rtol=1e-12, atol=1e-9)
    err = {"G": [], "1": []}
    for r in _rows(COMB_HELD):
        s, a = float(r["slip"]), math.radians(float(r["slip_angle_deg"]))
        if s == 0.0 or a == 0.0:
            continue
        ld = float(r["load_N"])
        for k, t in (("G", comb), ("1", ident)):
            res = evaluate(t, load=ld, slip=s, slip_angle=a, inflation=700e3)
            assert not np.any(res.clamped)
            err[k].append((float(res.Fx) - float(r["Fx_N"])) / ld)
    assert len(err["G"]) == 8
    rms = {k: math.sqrt(sum(e * e for e in v) / len(v)) for k, v in err.items()}
    assert rms["G"] < rms["1"], rms


# ---- the deformable tire at combined slip (solver/data/mf_fe_deformable_combined_runs.csv) ---------------

DEF_COMB = DATA_DIR / "mf_fe_deformable_combined_runs.csv"


def test_deformable_combined_runs_share_the_friction_and_follow_the_rigid_weighting():
    """The deformable tire's combined runs (20 kN, 500 kPa, slips +-0.2 at 6 and 15 deg, held out of every
    fit): the load carried, only dissipation (-My omega - Fx v - Fy v tan(alpha) > 0), Fy opposing the
    angle; at combined slip both forces fall below their pure values of the same sweep (the contact's
    friction is shared). The rigid wheel's fitted weighting (mf_fe_combined.csv, G = its combined over
    its pure force) times the deformable table's pure curves predicts the runs better than the
    deformable table alone (G = 1) in Fx and in Fy, and within 5 % of the load at every point."""
    rows = _rows(DEF_COMB)
    assert len(rows) == 8 and {r["tire_model"] for r in rows} == {"deformable"}
    assert "--combined" in DEF_COMB.read_text()
    pure = {(float(r["slip"]), float(r["slip_angle_deg"])): r for r in rows}
    dtab, rtab = load_table(DEF_TABLE), load_table(COMB_TABLE)
    err = {"G1": [], "rigid": []}
    for r in rows:
        load, k, a = float(r["load_N"]), float(r["slip"]), float(r["slip_angle_deg"])
        fx, fy, my, v = (float(r[c]) for c in ("Fx_N", "Fy_N", "My_Nm", "speed_mps"))
        assert r["status"] in ("ok", "not_steady") and abs(float(r["Fz_N"]) - load) <= 0.05 * load, r
        omega = v / (R * (1.0 - k))
        assert -my * omega - fx * v - fy * v * math.tan(math.radians(a)) > 0.0, r
        if a > 0:
            assert fy < 0.0, r
        if k == 0.0 or a == 0.0:
            continue
        assert abs(fx) < abs(float(pure[(k, 0.0)]["Fx_N"])) and abs(fy) < abs(float(pure[(0.0, a)]["Fy_N"])), r
        ar = math.radians(a)
        g1 = evaluate(dtab, load=load, slip=k, slip_angle=ar, inflation=500e3)
        gx = evaluate(rtab, load=load, slip=k, slip_angle=ar).Fx / evaluate(rtab, load=load, slip=k, slip_angle=0.0).Fx
        gy = evaluate(rtab, load=load, slip=k, slip_angle=ar).Fy / evaluate(rtab, load=load, slip=0.0, slip_angle=ar).Fy
        px = evaluate(dtab, load=load, slip=k, slip_angle=0.0, inflation=500e3).Fx
        py = evaluate(dtab, load=load, slip=0.0, slip_angle=ar, inflation=500e3).Fy
        err["G1"].append(((g1.Fx - fx) / load, (g1.Fy - fy) / load))
        err["rigid"].append(((gx * px - fx) / load, (gy * py - fy) / load))
    e1, er = np.array(err["G1"]), np.array(err["rigid"])
    assert e1.shape == (4, 2)
    rms1, rmsr = np.sqrt(np.mean(e1 ** 2, axis=0)), np.sqrt(np.mean(er ** 2, axis=0))
    assert np.all(rmsr < rms1), (rmsr, rms1)
    assert np.max(np.abs(er)) < 0.05
