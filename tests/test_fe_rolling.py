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

from solver.errors import KimaImpossibleError, KimaValueError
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


def test_mesh_presets_refine_the_track_by_their_element_size():
    """Each preset's 3-D bed has its h_fine spacing under the track (x, y and z near the surface):
    the default halves the coarse one's 25 mm, the fine one divides the default's by 1.5."""
    from solver.fe.rolling import MESH_PRESETS, rolling_mesh
    h = {}
    for name in ("coarse", "default", "fine"):
        m = rolling_mesh(0.05, plane_strain=False, preset=name)
        # x: exactly h_fine; y and z: the fine width b/2 + 2 h_fine and depth in whole elements (5 %)
        for ax, lo, hi, tol in ((0, 0.0, 0.05, 1e-6), (1, 0.0, 0.1, 0.05), (2, -0.05, 0.0, 0.05)):
            c = np.unique(np.round(m.X[:, ax], 9))
            d = np.diff(c[(c >= lo) & (c <= hi)])
            assert np.allclose(d, MESH_PRESETS[name]["h_fine"], rtol=tol), (name, ax)
        h[name] = MESH_PRESETS[name]["h_fine"]
    assert h["coarse"] == pytest.approx(0.025) and h["default"] == pytest.approx(0.0125)
    assert h["fine"] == pytest.approx(0.0125 / 1.5)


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
    for cmd in (["roll", "--load", "20e3", "--towed"], ["sweep", "--loads", "20e3", "--slips", "0"]):
        for bad in ("0", "-0.1", "2", "nan"):
            assert main(["fe", *cmd, "--hourglass-tangent", bad, "--out", str(tmp_path / "bad")]) == 1
            assert "--hourglass-tangent" in capsys.readouterr().err
    assert not (tmp_path / "bad").exists()


def test_slip_angle_mirror_and_lateral_force_sign():
    """A slip angle -alpha is the mirror image (y -> -y) of +alpha: Fy and Mz change sign, Fx,
    Fz and the sinkage do not; the lateral force opposes the lateral slip (docs/design.md
    section 2: alpha > 0, v_y > 0 gives Fy < 0), and a plane-strain slip-angle run is refused."""
    kw = dict(plane_strain=False, slip=0.0, travel=0.06)
    a = _roll(slip_angle=math.radians(10.0), **kw)
    b = _roll(slip_angle=math.radians(-10.0), **kw)
    sa, sb = a.steady, b.steady
    assert sa["Fy_N"] < -0.05 * 34e3 and sb["Fy_N"] > 0.05 * 34e3
    for k, sign in (("Fy_N", -1), ("Mz_Nm", -1), ("Fx_N", 1), ("Fz_N", 1), ("My_Nm", 1)):
        assert abs(sa[k] - sign * sb[k]) <= 1e-3 * 34e3 * (R if k.endswith("Nm") else 1.0), k
    assert abs(sa["sinkage_m"] - sb["sinkage_m"]) <= 1e-6
    assert abs(sa["Fz_N"] - 34e3) <= 0.05 * 34e3
    assert a.params["full_strip"] and a.params["vy_mps"] == pytest.approx(0.25 * math.tan(math.radians(10.0)))
    with pytest.raises(Exception) as e:
        _roll(slip_angle=0.1, plane_strain=True)
    assert "plane_strain" in str(e.value)
    with pytest.raises(KimaImpossibleError) as e:
        _roll(slip_angle=math.radians(50.0), plane_strain=False)
    assert e.value.field == "slip_angle"


def test_full_strip_equals_half_strip_with_symmetry_plane():
    """At slip angle 0 the full strip (no symmetry plane) and the half strip with the
    symmetry plane are the same problem: Fy, Mz vanish on the full strip and Fx, Fz, the
    sinkage agree (two independent boundary treatments of one geometry)."""
    kw = dict(plane_strain=False, slip=0.2, travel=0.06)
    f = _roll(full=True, **kw).steady
    h = _roll(full=False, **kw).steady
    assert abs(f["Fy_N"]) <= 0.01 * 34e3 and abs(f["Mz_Nm"]) <= 0.01 * 34e3 * R
    assert abs(f["Fx_N"] - h["Fx_N"]) <= 0.03 * 34e3
    assert abs(f["Fz_N"] - h["Fz_N"]) <= 0.03 * 34e3
    assert abs(f["sinkage_m"] - h["sinkage_m"]) <= 0.003


# ---- the MF loop: FE sweep -> kima mf fit -> KimaTire.fmu (mode 2) -> kima run ------------

SWEEP = ["fe", "sweep", "--soil-fe", "chapter5", "--loads", "20e3", "34e3", "--slips", "-0.3", "0", "0.2",
         "0.5", "--slip-angles", "5", "10", "20", "50", "--travel", "0.06", "--mesh", "tiny", "--plane-strain",
         "--mass-scaling-dt", "4e-4", "--load-time", "0.1", "--ramp-time", "0.1", "--workers", "0", "--no-progress"]


@pytest.fixture(scope="session")
def fe_sweep(tmp_path_factory):
    """The coarse sweep of docs/fe_rolling.md's loop (computed once per test session):
    2 loads x (4 slips, plane strain; 3 slip angles, 3-D full strip; an impossible slip angle).
    The impossible load in a sweep is tested on the slab in test_sweep_impossible_load_row."""
    from solver.cli import main

    d = tmp_path_factory.mktemp("fe_loop")
    args = SWEEP + ["--out", str(d / "fe.csv"), "--campaign", str(d / "fe_mf.csv"), "--accept-not-steady"]
    rc = main(args)
    return d, args, rc


def _rows(path):
    with open(path) as fh:
        return list(csv.DictReader(ln for ln in fh if not ln.startswith("#")))


def test_sweep_statuses_physics_and_resume(fe_sweep):
    from solver.cli import main

    d, args, rc = fe_sweep
    assert rc == 3                                  # not every row is usable: the impossible ones
    rows = _rows(d / "fe.csv")
    assert len(rows) == 2 * (4 + 4)
    bad = [r for r in rows if r["slip_angle_deg"] == "50"]
    assert len(bad) == 2
    assert all(r["status"] == "impossible:slip_angle" and "slip_angle" in r["error"] and r["Fx_N"] == ""
               for r in bad)
    good = [r for r in rows if r["status"] in ("ok", "not_steady")]
    assert len(good) == 2 * 7
    for r in good:                                  # force balance in every usable row
        assert abs(float(r["Fz_N"]) - float(r["load_N"])) <= 0.05 * float(r["load_N"])
    for ld in ("20000", "34000"):
        fx = {r["slip"]: float(r["Fx_N"]) for r in good if r["load_N"] == ld and r["slip_angle_deg"] == "0"}
        assert fx["-0.3"] < fx["0"] < fx["0.2"] < fx["0.5"]
        fy = [float(r["Fy_N"]) for r in sorted((r for r in good if r["load_N"] == ld and r["slip_angle_deg"] != "0"),
                                               key=lambda r: float(r["slip_angle_deg"]))]
        assert fy[0] < 0.0 and fy[0] > fy[1] > fy[2]       # opposes the lateral slip, grows with the angle
    camp = _rows(d / "fe_mf.csv")
    assert len(camp) == len(good) and all(r["Fx_N"] != "" for r in camp)
    assert main(args) == 3                          # resumed: every run from the cache
    assert _rows(d / "fe.csv") == rows


def test_sweep_rigid_pressure_column(fe_sweep):
    """A rigid wheel has no inflation: empty in the sweep's record (every row, impossible ones too),
    the Table 4.1 tire's pressure as a labelled MF node pressure in the campaign file."""
    d, _, _ = fe_sweep
    rows = _rows(d / "fe.csv")
    assert all(r["inflation_kPa"] == "" and r["tire_model"] == "rigid" for r in rows)
    camp = _rows(d / "fe_mf.csv")
    assert {float(r["inflation_kPa"]) for r in camp} == {Tire.bridgestone_10_00_20().inflation_pressure / 1e3}
    text = (d / "fe_mf.csv").read_text()
    assert "not a modelled pressure" in text and "# tire_model: rigid" in text


def test_combined_slip_cases_and_refusal(tmp_path, capsys):
    """``combined``: every non-zero slip angle also at every non-zero slip (3-D full strip), the
    pure rows as without it; ``kima fe sweep --combined`` without slip angles or a non-zero slip is
    refused naming the field, nothing written."""
    from solver.cli import main
    from solver.fe.roll_sweep import sweep_cases

    pure = sweep_cases([20e3], [-0.1, 0.0, 0.2], slip_angles_deg=[0.0, 5.0, 10.0], mesh="tiny")
    both = sweep_cases([20e3], [-0.1, 0.0, 0.2], slip_angles_deg=[0.0, 5.0, 10.0], combined=True, mesh="tiny")
    assert both[:len(pure) - 2] == pure[:len(pure) - 2]              # the pure-slip rows unchanged
    comb = [c for c in both if c["slip"] != 0.0 and c.get("slip_angle", 0.0) != 0.0]
    assert sorted((c["slip"], round(math.degrees(c["slip_angle"]), 9)) for c in comb) == \
        [(-0.1, 5.0), (-0.1, 10.0), (0.2, 5.0), (0.2, 10.0)]
    assert all(c["full"] and c["plane_strain"] is False for c in comb)
    assert len(both) == len(pure) + len(comb)
    with pytest.raises(KimaValueError) as e:                          # the API refuses as the CLI does
        sweep_cases([20e3], [0.0], slip_angles_deg=[5.0], combined=True)
    assert e.value.field == "combined"
    base = ["fe", "sweep", "--loads", "20e3", "--mesh", "tiny", "--workers", "0", "--no-progress", "--combined",
            "--out", str(tmp_path / "fe.csv")]
    for extra in (["--slips", "0.1"], ["--slips", "0", "--slip-angles", "5"]):
        assert main(base + extra) == 1
        assert "combined" in capsys.readouterr().err
    assert not (tmp_path / "fe.csv").exists()


def test_sweep_impossible_load_row(tmp_path):
    """An impossible load ends its run with a clear status row; the other rows stay."""
    from solver.cli import main

    out = tmp_path / "fe.csv"
    assert main(["fe", "sweep", "--soil-fe", "chapter5", "--loads", "34e3", "4e5", "--slips", "0.2", "--travel", "0.06",
                 "--mesh", "tiny", "--plane-strain", "--mass-scaling-dt", "4e-4", "--load-time", "0.1", "--ramp-time",
                 "0.1", "--workers", "0", "--no-progress", "--out", str(out)]) == 3
    rows = {r["load_N"]: r for r in _rows(out)}
    assert rows["400000"]["status"] == "impossible:load_N" and "rim" in rows["400000"]["error"]
    assert rows["400000"]["Fx_N"] == ""
    assert rows["34000"]["status"] in ("ok", "not_steady") and rows["34000"]["Fx_N"] != ""


def test_mf_loop_fe_table_runs_in_the_fmu(fe_sweep, fmu, tmp_path):
    """The documented sequence: the campaign -> kima mf fit --source csv -> a scenario with
    [model] mode = "mf", mf_table = the table -> kima run through KimaTire.fmu (mode 2). At
    the FE operating points the co-simulation's steady forces are the FE sweep's (the fit
    passes near its points; the rig must reach the imposed slips): an end-to-end check of
    the chain FE -> table -> FMU -> master."""
    import json

    from solver.cli import main
    from solver.mf.table import load_table

    d, _, _ = fe_sweep
    table = tmp_path / "fe_table.csv"
    assert main(["mf", "fit", "--source", "csv", str(d / "fe_mf.csv"), "--label", "fe", "--starts", "2",
                 "--no-plots", "--out", str(table)]) == 0
    t = load_table(table)                           # a complete table (fx, fy, mz, vertical law)
    assert not t.missing
    scn = tmp_path / "fe_mf_sweep.toml"
    scn.write_text(FE_MF_SCENARIO.format(table=table.as_posix()))
    out = tmp_path / "run"
    assert main(["run", str(scn), "--fmu", str(fmu), "--out", str(out), "--no-plots", "--quiet"]) == 0
    s = json.loads((out / "summary.json").read_text())
    for v in s["variants"].values():
        assert v["mode"] == "mf" and v["backend"] == "fmu"
    fe = {(float(r["load_N"]), float(r["slip"]), float(r["slip_angle_deg"])): r for r in _rows(d / "fe_mf.csv")}
    n = 0
    for v in ("longitudinal", "cornering"):
        for p in s["variants"][v]["points"]:
            key = (p["load"], round(p["slip"], 6), round(math.degrees(p["slip_angle"]), 6))
            r = fe[key]
            assert abs(p["Fz"] - p["load"]) <= 0.01 * p["load"]
            if v == "longitudinal":          # pure slip: the fx curve
                assert abs(p["Fx"] - float(r["Fx_N"])) <= 0.03 * p["load"], (key, p["Fx"], r["Fx_N"])
                assert p["Fy"] == 0.0
            else:                            # pure cornering: the fy and mz curves (Fx at an angle is
                # not in the table: no combined-slip FE runs, so G = 1 and Fx(alpha) = Fx(0))
                assert abs(p["Fy"] - float(r["Fy_N"])) <= 0.03 * p["load"], (key, p["Fy"], r["Fy_N"])
                assert abs(p["Mz"] - float(r["Mz_Nm"])) <= 0.03 * p["load"] * R, (key, p["Mz"], r["Mz_Nm"])
            n += 1
    assert n == 2 * 2 + 2 * 3


FE_MF_SCENARIO = """\
[scenario]
name = "fe_mf_sweep"
rig = "sweep"
description = "MF mode on an FE-made table at the FE sweep's operating points"
t_end = 2.0
steady_window = [1.6, 2.0]

[master]
macro_step = 1e-3
jacobian = "diagonal"
record_every = 20

[tire]
preset = "bridgestone_10_00_20"

[soil]
preset = "upland_sandy_loam"

[model]
mode = "mf"
mf_table = "{table}"

[rig]
load = [20000.0, 34000.0]
omega = 2.0
slips = [-0.3, 0.2]
c_carrier = 30000.0
t_settle = 0.5
t_ramp = 0.3

[[variants]]
name = "longitudinal"

[[variants]]
name = "cornering"
rig = {{ slips = [0.0], slip_angles_deg = [5.0, 10.0, 20.0] }}
"""
