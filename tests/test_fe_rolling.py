"""Rigid wheel rolling on the FE soil (solver.fe.rolling, solver.fe.roll_sweep).

Every run here is the tiny plane-strain slab with mass scaling (a few seconds each); the
checks are physics that must hold whatever the mesh: force balance, moment balance of a
frictionless or free-spinning wheel, spin independence without friction, the ordering
driven > towed > braked, and Bekker's compaction resistance as a lower bound.
"""

import csv
import math

import numpy as np
import pytest

from solver.errors import KimaImpossibleError
from solver.fe.rolling import LUG_DEFAULTS, roll, spin_rate, steady_state
from solver.model import Tire

QUICK = dict(soil="chapter5", load=34e3, travel=0.25, mesh="tiny", progress=False, mass_scaling_dt=4e-4,
             load_time=0.1, ramp_time=0.1)
R = Tire.bridgestone_10_00_20().r


def _roll(**kw):
    return roll(**{**QUICK, **kw})


@pytest.fixture(scope="module")
def towed():
    return _roll()


def test_spin_rate_eq_4_22_and_range():
    v, w = spin_rate(0.25, 0.2, R)
    assert math.isclose(1.0 - v / (R * w), 0.2, rel_tol=1e-12)          # seed eq. 4.22 back
    v, w = spin_rate(0.25, -1.0, R)
    assert math.isclose(1.0 - v / (R * w), -1.0, rel_tol=1e-12)
    assert spin_rate(0.25, 1.0, R) == (0.0, 0.25 / R)
    for bad in (1.01, -1.5, float("nan")):
        with pytest.raises(Exception) as e:
            spin_rate(0.25, bad, R)
        assert "slip" in str(e.value)


def test_steady_state_criterion_catches_a_trend():
    x = np.linspace(0.0, 1.0, 201)
    ch = {"Fx_N": -2e3 + 0 * x, "Fz_N": 3e4 + 50 * np.sin(40 * x), "sinkage_m": 0.03 + 0 * x}
    assert steady_state(x, ch, 0.4, 3e4)["steady"]
    ch["Fx_N"] = -2e3 - 1e4 * x                        # 4 kN drift over 0.4 m > 5 % of 30 kN
    s = steady_state(x, ch, 0.4, 3e4)
    assert not s["steady"] and math.isclose(s["Fx_N_drift"], 4e3, rel_tol=1e-6)


def test_towed_force_and_moment_balance(towed):
    s = towed.steady
    assert abs(s["Fz_N"] - 34e3) <= 0.03 * 34e3          # vertical reaction = load at steady state
    assert s["Fx_N"] < 0.0                               # a towed wheel meets a resistance
    # free spin: the soil's moment about the axle vanishes against Fx r (inertia is small)
    assert abs(s["My_Nm"]) <= 0.02 * abs(s["Fx_N"]) * R
    assert 0.0 < s["sinkage_m"] < R - Tire.bridgestone_10_00_20().rim_radius
    assert towed.rut_depth_m > 0.0 and towed.rut_depth_m <= 1.2 * s["sinkage_m"]


def test_towed_resistance_against_bekker_compaction(towed):
    """Bekker's compaction resistance R_c = b * int_0^z0 p(z) dz (seed eq. 2.x family, the
    work of making the rut per unit travel) with p(z) of the same FE soil from a plane-strain
    plate of the wheel's contact length: a lower bound of the towed resistance (the FE adds
    bulldozing and skid friction); the stated band is R_c <= |Fx| <= 4 R_c."""
    from solver.fe.plate import plate_sinkage

    z0 = towed.rut_depth_m
    lc = math.sqrt(2.0 * R * towed.steady["sinkage_m"])
    from solver.fe.soilfile import FESoil

    p = plate_sinkage(soil=FESoil.chapter5(), kind="slab", width=lc, sinkage=1.2 * z0, speed=0.1, h_fine=0.04,
                      h_coarse=0.1, block=(3.0, 1.0, 0.3), mass_scaling_dt=4e-4, progress=False, history_points=100)
    zz = np.linspace(0.0, z0, 50)
    rc = Tire.bridgestone_10_00_20().b * np.trapezoid(p.pressure_at(zz), zz)
    fx = abs(towed.steady["Fx_N"])
    assert rc <= fx <= 4.0 * rc, (fx, rc)


def test_frictionless_wheel_spin_does_not_matter():
    """mu = 0: the contact force is radial, so My = 0 and Fx is the same for any spin."""
    a = _roll(mu=0.0, slip=0.3)
    b = _roll(mu=0.0, slip=-0.3)
    for r in (a, b):
        assert abs(r.steady["My_Nm"]) <= 1e-6 * 34e3 * R
    assert abs(a.steady["Fx_N"] - b.steady["Fx_N"]) <= 0.05 * 34e3
    assert abs(a.steady["sinkage_m"] - b.steady["sinkage_m"]) <= 0.003


def test_driven_towed_braked_ordering(towed):
    drive = _roll(slip=0.3)
    brake = _roll(slip=-0.6)
    assert drive.steady["Fx_N"] > towed.steady["Fx_N"] > brake.steady["Fx_N"]
    assert drive.steady["Fx_N"] > 0.0                      # net traction at 30 % slip
    assert drive.steady["My_Nm"] < 0.0 < brake.steady["My_Nm"]   # drive torque -My > 0; braking < 0


def test_lugged_wheel_runs_and_keeps_outer_size():
    r = _roll(lugs=True, slip=0.2, travel=0.15)
    assert r.params["lugs"] == LUG_DEFAULTS
    assert abs(r.steady["Fz_N"] - 34e3) <= 0.05 * 34e3


def test_load_above_what_the_soil_carries_is_impossible():
    with pytest.raises(KimaImpossibleError) as e:
        _roll(load=4e5, travel=0.1)
    assert e.value.field == "load_N" and "rim" in str(e.value)


def test_cli_roll_and_impossible_exit(tmp_path, capsys):
    from solver.cli import main

    rc = main(["fe", "roll", "--soil-fe", "chapter5", "--load", "20e3", "--towed", "--travel", "0.1", "--mesh",
               "tiny", "--plane-strain", "--mass-scaling-dt", "4e-4", "--no-progress", "--out", str(tmp_path)])
    assert rc == 0
    with open(tmp_path / "roll_history.csv") as fh:
        head = next(csv.reader(fh))
    assert {"time_s", "Fx_N", "Fz_N", "My_Nm", "sinkage_m"} <= set(head)
    assert (tmp_path / "roll_history.png").stat().st_size > 10_000
    assert main(["fe", "roll", "--load", "20e3", "--slip", "1.5", "--out", str(tmp_path / "bad")]) == 1
    assert "slip" in capsys.readouterr().err


def test_sweep_rows_statuses_cache_and_mf_fit(tmp_path):
    """kima fe sweep -> campaign CSV with an impossible row -> kima mf fit --source csv."""
    from solver.cli import main
    from solver.mf.build import SweepData

    out = tmp_path / "fe.csv"
    args = ["fe", "sweep", "--soil-fe", "chapter5", "--loads", "34e3", "4e5", "--slips", "-0.3", "0.0", "0.2",
            "0.5", "--travel", "0.08", "--mesh", "tiny", "--plane-strain", "--mass-scaling-dt", "4e-4", "--workers",
            "0", "--no-progress", "--out", str(out)]
    assert main(args) == 3                          # not every row is usable: the 400 kN ones
    with open(out) as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 8
    bad = [r for r in rows if r["load_N"] == "400000"]
    assert all(r["status"] == "impossible:load_N" and r["Fx_N"] == "" for r in bad)
    good = [r for r in rows if r["load_N"] != "400000"]
    assert all(r["status"] in ("ok", "not_steady") for r in good)
    for r in good:                                  # force balance in every usable row
        assert abs(float(r["Fz_N"]) - float(r["load_N"])) <= 0.05 * float(r["load_N"])
    fx = {(r["load_N"], r["slip"]): float(r["Fx_N"]) for r in good}
    assert fx[("34000", "-0.3")] < fx[("34000", "0")] < fx[("34000", "0.2")] < fx[("34000", "0.5")]
    assert main(args) == 3                          # resumed: every run from the cache
    # the usable rows as a campaign for the MF fit (Fx only: one load gives no vertical law)
    camp = tmp_path / "fe_ok.csv"
    with open(camp, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=["load_N", "slip", "slip_angle_deg", "inflation_kPa", "Fx_N"])
        w.writeheader()
        for r in good:
            w.writerow({k: r[k] for k in w.fieldnames})
    data = SweepData.from_csv(camp)
    assert data.Fy is None and np.allclose(sorted(set(data.load)), [34e3])
    table = tmp_path / "table.csv"
    assert main(["mf", "fit", "--source", "csv", str(camp), "--label", "fe", "--no-plots", "--out", str(table)]) == 0
    from solver.mf.table import load_table

    t = load_table(table, partial=True)
    assert "fy rows" in t.missing and t.records      # fx fitted; no lateral FE runs yet: not a table MF mode can run
