"""Calibration pipeline and ``kima fe calibrate``: round trip through the analytic runner, files, errors."""

import dataclasses
import json
import math
import socket

import numpy as np
import pytest

from solver.cli import main
from solver.errors import KimaModeError, KimaValueError
from solver.fe import calibrate as C
from solver.fe import virtual_tests as VT
from solver.kima.api import steady_state
from solver.model import Soil, Tire

# a soil unlike the seed's, so that nothing can come back by accident from a preset
TRUTH = Soil.upland_sandy_loam(kc=30e3, kphi=900e3, n=0.75, c=4.0e3, phi=math.radians(28.0), Kx=0.025,
                               Ky=0.025, cs=900.0, ku=2.0e7, reload_damping=0.8, name="truth")


def _truth_file(tmp_path):
    p = tmp_path / "truth.toml"
    TRUTH.to_toml(p)
    return p


def test_plans_follow_the_seed_setup():
    d = C.PLANS["default"]
    assert d.widths == (0.06, 0.08, 0.10, 0.12, 0.14, 0.16, 0.18, 0.20)  # seed ch. 7.1
    assert d.plate_length == 0.28 and d.sinkage == 0.02 and d.block == (1.0, 1.0, 0.5)
    assert len(d.speeds) >= 3
    assert d.shear_pressures == (100e3, 120e3, 140e3, 160e3, 180e3, 200e3) and d.shear_travel == 0.08  # ch. 7.2
    assert max(d.deep_widths) == pytest.approx(Tire.bridgestone_10_00_20().b) and d.deep_sinkage >= 0.1
    assert len(d.cycle_speeds) >= 2                      # the loop loss's rate dependence is measured
    assert len(d.rate_widths) >= 2 and max(d.speeds) / min(d.speeds) >= 4   # c_s from a factor-4 speed spread
    cases = C.plan_cases(d, "x", deep=True)
    n_rate = len(d.rate_widths) * (len(d.speeds) - 1)
    # 8 widths at the main speed + the rate runs, 3 deep, 6 shear, 2 cycles, the coarser pair of the check
    assert len(cases) == 8 + n_rate + 3 + 6 + 2 + 8 + 3
    assert len({json.dumps(c, sort_keys=True) for c in cases}) == len(cases)
    # the check mesh is the coarser member of a pair, for every width at the main speed
    chk = [c for c in cases if c["group"] == "bevameter_check"]
    assert sorted(c["b"] for c in chk) == sorted(d.widths) and {c["v"] for c in chk} == {d.speeds[0]}
    assert d.check_h_fine > d.h_fine and all(c["mesh"]["h_fine"] == pytest.approx(d.check_h_fine) for c in chk)
    deep = [c for c in cases if c["group"] == "deep"]
    assert {c["mesh"]["h_fine"] for c in deep} == {d.deep_h_fine or d.h_fine}
    with pytest.raises(KimaValueError, match="check_h_fine"):
        dataclasses.replace(d, check_h_fine=d.h_fine / 2)


def test_analytic_round_trip_recovers_the_soil(tmp_path):
    out = tmp_path / "soil.toml"
    rep = C.calibrate(_truth_file(tmp_path), out, plan="tiny", deep=True, n_workers=0, runner="analytic",
                      progress=False)
    got = Soil.from_toml(out)
    for f in ("kc", "kphi", "n", "cs", "c", "phi", "Kx", "Ky", "ku", "reload_damping"):
        assert getattr(got, f) == pytest.approx(getattr(TRUTH, f), rel=1e-6), f
    # fields these tests cannot determine come from the base soil, and the file says so
    base = Soil.test_field_seed()
    assert (got.kr, got.c1, got.c2) == (base.kr, base.c1, base.c2)
    text = out.read_text()
    assert "pipeline self-check" in text and "kr, c1, c2 not determined" in text
    # the file is a Soil the KIMA model takes as it is
    r = steady_state(Tire.bridgestone_10_00_20(), got, 30e3, slip=0.1)
    assert r.Fz == pytest.approx(30e3, rel=1e-3)
    rd = tmp_path / "soil_report"
    for name in ("report.md", "report.json", "runs.csv", "fit_pressure_sinkage.png", "fit_pressure_sinkage_deep.png",
                 "fit_shear.png", "fit_unload_reload.png", "cycles.png"):
        assert (rd / name).is_file(), name
    assert json.loads((rd / "report.json").read_text())["soil"]["ku"] == pytest.approx(2.0e7, rel=1e-6)
    # round trip: the KIMA laws reproduce the curves they came from; rebound depths follow eq. 2.14
    assert max(r["rms_pct_of_max"] for r in rep["round_trip"]) < 1e-6
    for c in rep["cycles"]:
        # unloading at speed v: the line times (1 - c_h v) reaches 0 where eq. 2.14 does
        assert c["rebound_depth"] == pytest.approx(c["zA"] - TRUTH.k_eq(0.1) * c["zA"] ** TRUTH.n / TRUTH.ku, rel=1e-6)
        assert c["loop_J_m2"] > 0 and c["kima_loop_J_m2"] == pytest.approx(c["loop_J_m2"], rel=1e-6)
        assert c["ch_this_loop"] == pytest.approx(TRUTH.reload_damping, rel=1e-6)
    # the analytic loops are Hunt-Crossley: the loss grows with the speed (tiny plan: 0.1, 0.2 m/s)
    assert rep["reload_damping"]["verdict"] != "rate-independent"


def test_cli_writes_soil_and_second_run_is_cached(tmp_path, capsys):
    out = tmp_path / "cal" / "soil.toml"
    argv = ["fe", "calibrate", "--runner", "analytic", "--soil-fe", str(_truth_file(tmp_path)), "--plan", "tiny",
            "--workers", "0", "--no-progress", "--out", str(out)]
    assert main(argv) == 0
    assert "kc 30 kPa" in capsys.readouterr().out
    assert Soil.from_toml(out).n == pytest.approx(0.75)
    assert main(argv) == 0
    rep = json.loads((tmp_path / "cal" / "soil_report" / "report.json").read_text())
    assert rep["sweep"]["counts"]["ok"] == 0 and rep["sweep"]["counts"]["cached"] > 0


def _one_line_error(capsys, argv, code=1):
    with pytest.raises(SystemExit) if code == 2 else _nullcontext():
        rc = main(argv)
        assert rc == code
    err = capsys.readouterr().err.strip().splitlines()
    assert err, "no error message"
    return err


class _nullcontext:
    def __enter__(self):
        return self

    def __exit__(self, *a):
        return False


def test_missing_soil_file_is_one_line_error(tmp_path, capsys):
    out = tmp_path / "soil.toml"
    err = _one_line_error(capsys, ["fe", "calibrate", "--soil-fe", str(tmp_path / "nope.toml"), "--workers", "0",
                                   "--no-progress", "--out", str(out)])
    assert len(err) == 1 and "nope.toml" in err[0] and "not found" in err[0]
    assert not out.exists()


def test_broken_soil_file_is_one_line_error(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("[soil]\nkc = 30000.0\nphi_deg = 'steep'\n")
    out = tmp_path / "soil.toml"
    err = _one_line_error(capsys, ["fe", "calibrate", "--runner", "analytic", "--soil-fe", str(bad), "--workers", "0",
                                   "--no-progress", "--out", str(out)])
    assert len(err) == 1 and "phi_deg" in err[0]
    bad.write_text("[soil\n")
    err = _one_line_error(capsys, ["fe", "calibrate", "--runner", "analytic", "--soil-fe", str(bad), "--workers", "0",
                                   "--no-progress", "--out", str(out)])
    assert len(err) == 1 and "not valid TOML" in err[0]
    assert not out.exists()


def test_unknown_option_refused(tmp_path, capsys):
    out = tmp_path / "soil.toml"
    err = _one_line_error(capsys, ["fe", "calibrate", "--frobnicate", "--out", str(out)], code=2)
    assert "unrecognized arguments: --frobnicate" in err[-1]
    assert not out.exists()


def test_unreachable_scheduler_is_one_line_error(tmp_path, capsys):
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    out = tmp_path / "soil.toml"
    err = _one_line_error(capsys, ["fe", "calibrate", "--runner", "analytic", "--soil-fe", str(_truth_file(tmp_path)),
                                   "--scheduler", f"tcp://127.0.0.1:{port}", "--timeout", "1", "--plan", "tiny", "--no-progress",
                                   "--out", str(out)])
    assert len(err) == 1 and "no Dask scheduler reachable" in err[0]
    assert not out.exists()


def test_calibration_through_a_scheduler(tmp_path):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False, protocol="tcp",
                                  host="127.0.0.1", scheduler_port=0, dashboard_address=None) as cluster:
        out = tmp_path / "soil.toml"
        rep = C.calibrate(_truth_file(tmp_path), out, plan="tiny", scheduler=cluster.scheduler_address,
                          runner="analytic", progress=False)
    assert rep["sweep"]["counts"]["failed"] == 0
    assert Soil.from_toml(out).kphi == pytest.approx(TRUTH.kphi, rel=1e-6)


def test_resample_splits_an_fe_history_into_legs():
    # an FE-like history: down to 10 mm, up to 7 mm, down to 20 mm, p = 1e6 z on loading legs, 0 going up
    t = np.linspace(0.0, 1.0, 2001)
    z = np.interp(t, [0.0, 0.3, 0.45, 1.0], [0.0, 0.01, 0.007, 0.02])
    p = np.where((t <= 0.3) | (t > 0.45), 1e6 * z, 0.0)
    r = VT._resample_plate({"z": z, "p": p}, [0.01, 0.007, 0.02], samples=10)
    assert list(np.bincount(r["phase"])) == [10, 10, 10]
    assert r["z"][9] == pytest.approx(0.01) and r["z"][19] == pytest.approx(0.007) and r["z"][-1] == pytest.approx(0.02)
    assert np.allclose(r["p"][r["phase"] == 1], 0.0)
    assert np.allclose(r["p"][:9], 1e6 * r["z"][:9], rtol=1e-3)


def test_schedule_covers_each_leg_exactly():
    legs, t_end = VT._schedule([0.02, 0.014, 0.03], 0.1)
    t = np.linspace(0.0, t_end, 200001)
    v = np.array([VT._leg_speed(legs, 0.1, ti) for ti in t])
    z = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t))])
    assert z.max() == pytest.approx(0.03, abs=1e-6) and z[-1] == pytest.approx(0.03, abs=1e-6)
    i = np.argmin(np.abs(t - (legs[1][0])))
    assert z[i] == pytest.approx(0.02, abs=1e-6)
    assert np.abs(v).max() <= 0.1 + 1e-12 and v[0] == 0.0


def test_missing_engine_part_is_named():
    with pytest.raises(KimaModeError, match="solver.fe.no_such_part"):
        VT.engine("no_such_part")


_TINY_MESH = {"h_fine": 0.04, "h_coarse": 0.1, "block": [0.6, 0.6, 0.3], "flow": "associated"}


def _fe_soil_text():
    return C.SHIPPED_SOILS_FE["test_field"].read_text()


def test_fe_plate_run_load_unload_is_physical():
    """One coarse FE plate run: pressure grows on loading, unloading rebounds elastically, energy balances."""
    r = VT.virtual_test("plate", "fe", _fe_soil_text(), b=0.2, L=0.28, v=0.2, program=[0.006, 0.003], samples=12,
                        mesh=_TINY_MESH)
    m = r["meta"]
    assert m["mass_scale_factor"] == 1.0 and m["balance_error"] < 0.02
    assert any(k.endswith(".png") for k in m["files"])  # the engine's deformed-mesh PNG comes back
    load, unl = r["phase"] == 0, r["phase"] == 1
    p_load = r["p"][load]
    # pressure grows with sinkage (the coarse dynamic run rings by a few % on the way: not monotone)
    assert np.all(p_load[2:] > 0) and p_load[-3] > 1.05 * p_load[2]
    # unloading: the pressure falls to a small part of its peak when the plate has lifted by half
    pu = r["p"][unl]
    assert pu.max() < 0.5 * p_load.max() and pu[-1] < 0.25 * p_load.max()
    # the curve is the soil sinkage: below the plate travel by the penalty intrusion, never above it
    assert np.all(r["z"] <= r["travel"] + 1e-9) and np.all(r["travel"] - r["z"] < 2e-4)
    # every sample carries the imposed plate speed: down on loading, up on unloading, never above v
    vn = np.asarray(r["vn"])
    assert np.all(vn[load] >= 0) and np.all(vn[unl] <= 0) and np.abs(vn).max() <= 0.2 + 1e-12
    assert np.isclose(vn[load], 0.2).any() and np.isclose(vn[unl], -0.2).any()


def test_fe_shear_box_run_holds_the_normal_pressure():
    r = VT.virtual_test("shear", "fe", _fe_soil_text(), sigma=100e3, travel=0.004, v=0.2, samples=8, mesh=_TINY_MESH)
    m = r["meta"]
    assert m["normal_pressure_check_Pa"] == pytest.approx(100e3, rel=1e-9)
    assert m["mass_scale_factor"] == 1.0 and m["balance_error"] < 0.02
    tau = r["tau"][2:]
    # mobilised shear stress: positive and below sigma tan(45 deg) + 2 c for any soil of this kind
    assert np.all(tau > 0.0) and np.all(tau < 100e3 + 2 * 12.74e3)


def test_rolling_repredict_reads_the_measured_tests():
    from solver.kima.rolling import repredict_rolling

    rows = repredict_rolling({"seed": Soil.test_field_seed()})
    assert [(r["load_N"], r["inflation_Pa"]) for r in rows] == [(34e3, 500e3), (41e3, 500e3), (34e3, 700e3),
                                                                (41e3, 700e3)]
    for r in rows:  # towed: free rolling, the spin moment vanishes at the solved slip
        res = steady_state(Tire.bridgestone_10_00_20(inflation_pressure=r["inflation_Pa"]), Soil.test_field_seed(),
                           r["load_N"], slip=r["seed"]["slip"], speed=0.25, mode="deformable", allow_clamped=True)
        assert abs(res.My) < 1e-3 * r["load_N"] and r["seed"]["Fx_N"] < 0.0


def test_mesh_report_extrapolates_a_known_mesh_error(tmp_path):
    """Plate curves whose eq. 2.11 parameters carry a second-order mesh error: back to h = 0."""
    from solver.fe.fit import bekker_pressure

    truth = {"kc": 40e3, "kphi": 1.2e6, "n": 0.6}
    hs = (0.02, 0.014, 0.01)
    records = []
    z = np.linspace(0.0005, 0.02, 40)
    for h in hs:
        q = {k: v * (1.0 + 300.0 * h ** 2) for k, v in truth.items()}   # q(h) = q0 (1 + C h^2)
        for b in (0.06, 0.2):
            p = bekker_pressure(b, z, 0.0, 0.28, q["kc"], q["kphi"], q["n"], 0.0)
            records.append({"inputs": {"mesh": {"h_fine": h, "flow": "file"}, "group": "bevameter", "b": b, "v": 0.2,
                                       "program": [0.02]},
                            "status": "ok", "error": "", "result": {"z": z.tolist(), "p": p.tolist(),
                                                                     "phase": [0] * z.size, "meta": {"elements": 1}}})
    rep = C.mesh_report(records, tmp_path)
    for k, v in truth.items():
        ex = rep["extrapolated"][k]
        assert ex["monotone"] and ex["reliable"] and ex["order"] == pytest.approx(2.0, rel=1e-4)
        assert ex["q0"] == pytest.approx(v, rel=1e-6)
    assert rep["fits"][0]["n"] == pytest.approx(0.6 * (1 + 300 * 0.02 ** 2), rel=1e-6)
    assert rep["extrapolated"]["n (z >= 2 mm)"]["q0"] == pytest.approx(0.6, rel=1e-6)
    # the plate pressure at 10 mm extrapolates to the truth's (nearly second order: q enters p smoothly)
    p10 = bekker_pressure(0.06, 0.01, 0.0, 0.28, truth["kc"], truth["kphi"], truth["n"], 0.0)
    ex = rep["extrapolated"]["p_10mm_b60mm"]
    assert ex["monotone"] and ex["q0"] == pytest.approx(float(p10), rel=1e-2)
    for name in ("mesh_study.md", "mesh_study.json", "mesh_study.png"):
        assert (tmp_path / name).is_file()


def test_shear_mesh_report_extrapolates_a_known_mesh_error(tmp_path):
    """Shear-box curves of eq. 7.2 whose c, phi, K carry a second-order mesh error, sampled at
    the calibration's j grid: the per-mesh fits return them, Richardson goes back to h = 0, and
    the model-free mobilisation travels are K ln 2 and K ln 10 (eq. 7.2 in closed form)."""
    from solver.fe.fit import janosi_shear

    truth = {"c": 7e3, "phi": math.radians(25.0), "K": 4e-4}
    hs = (0.028, 0.02, 0.014, 0.01)
    j = VT.shear_samples(0.02, 60)
    assert j[1] < truth["K"] / 10 < j[30] and np.all(np.diff(j) > 0)    # K is resolved by the samples
    records = []
    for h in hs:
        q = {k: v * (1.0 + 200.0 * h ** 2) for k, v in truth.items()}
        for sg in (100e3, 200e3):
            tau = janosi_shear(sg, j, q["c"], q["phi"], q["K"])
            records.append({"inputs": {"mesh": {"h_fine": h, "h_coarse": 4 * h, "flow": "file"}, "group": "shear",
                                       "sigma": sg, "travel": 0.02, "v": 0.2},
                            "status": "ok", "error": "", "result": {"j": j.tolist(), "tau": tau.tolist(),
                                                                     "meta": {"elements": 1, "balance_error": 0.0}}})
    rep = C.shear_mesh_report(records, tmp_path)
    assert rep["fits"][0]["K"] == pytest.approx(4e-4 * (1 + 200 * 0.028 ** 2), rel=1e-6)
    for k, v in truth.items():
        ex = rep["extrapolated"][k]
        assert ex["monotone"] and ex["order"] == pytest.approx(2.0, rel=1e-4) and ex["q0"] == pytest.approx(v, rel=1e-6)
    c = next(c for c in rep["curves"] if c["h_fine"] == 0.01 and c["sigma"] == 100e3)
    K = 4e-4 * (1 + 200 * 0.01 ** 2)
    assert c["j50"] == pytest.approx(K * math.log(2.0), rel=2e-3)      # within the geometric samples
    assert c["j90"] == pytest.approx(K * math.log(10.0), rel=3e-2)     # linear between 0.33 mm samples
    for name in ("shear_mesh_study.md", "shear_mesh_study.json", "shear_mesh_study.png"):
        assert (tmp_path / name).is_file()
    with pytest.raises(KimaValueError, match="h_fine"):
        C.shear_mesh_study(None, tmp_path, h_fine=(0.02, 0.01))
    with pytest.raises(KimaValueError, match="pressures"):
        C.shear_mesh_study(None, tmp_path, pressures=(100e3,))


def test_plate_speed_at_follows_the_imposed_path():
    from solver.fe.plate import sinkage_path

    path = sinkage_path([0.01, 0.004], 0.1)
    t = np.linspace(0.0, path.t_end, 2001)
    travel = np.array([path.sinkage(x) for x in t])
    vel = np.array([path.velocity(x) for x in t])
    phase = np.where(t < path.starts[1], 0, 1)
    got = VT.plate_speed_at(path, travel, phase)
    # the same speed as the path's own velocity at the same travel (away from the turning point,
    # where travel does not identify the time uniquely)
    mid = (travel > 0.0005) & (np.abs(travel - 0.01) > 0.0005) & (travel > 0.0045)
    np.testing.assert_allclose(got[mid], vel[mid], atol=2e-3)
    assert got[phase == 0].max() == pytest.approx(0.1) and got[phase == 1].min() == pytest.approx(-0.1)


def test_unbalanced_run_is_refused():
    from solver.errors import FEInstabilityError

    VT._require_balanced(0.005, "run", 0.1)
    hist = {"time_s": np.array([0.0, 0.05, 0.08, 0.1]), "internal_J": np.array([0.0, 1.0, 900.0, 901.0])}
    with pytest.raises(FEInstabilityError, match=r"energy balance error 97.3 % > 1 %.*t = 0.08 s"):
        VT._require_balanced(0.973, "plate run", 0.1, hist)
    with pytest.raises(FEInstabilityError):
        VT._require_balanced(float("nan"), "plate run", 0.1)


def test_mesh_check_recovers_the_law_at_zero_element_size():
    """Plate curves of eq. 2.11 with a discretisation error C h^p (growing with the sinkage) on
    the fine and the check mesh: the mesh check extrapolates them back to eq. 2.11 and its fit
    returns the true k_c, k_phi, n, while the fine mesh's own fit does not."""
    from solver.fe import fit as F

    plan = dataclasses.replace(C.PLANS["tiny"], check_h_fine=0.08, check_order=0.85)
    kc, kphi, n = 30e3, 900e3, 0.6
    recs, fine = [], ([], [], [], [])
    z = np.linspace(0.0005, 0.02, 40)
    for b in plan.widths:
        p0 = (kc / b + kphi) * z ** n                          # seed eq. 2.11
        for grp, h in (("bevameter", plan.h_fine), ("bevameter_check", plan.check_h_fine)):
            p = p0 * (1.0 + 2.0 * h ** 0.85 * (1.0 + z / 0.02))
            case = {"group": grp, "test": "plate", "b": b, "v": plan.speeds[0], "L": 0.28, "mesh": {"h_fine": h}}
            res = {"z": z, "p": p, "phase": np.zeros(z.size, int), "vn": np.full(z.size, plan.speeds[0]),
                   "meta": {"spacing": [h, h]}}
            recs.append((case, res))
            if grp == "bevameter":
                for lst, val in zip(fine, (np.full(z.size, b), z, np.full(z.size, plan.speeds[0]), p)):
                    lst.extend(val)
    f_fine = F.fit_pressure_sinkage(*(np.array(a) for a in fine[:2]), np.array(fine[3]), v=np.array(fine[2]),
                                    L=0.28, fit_cs=False, cs=0.0)
    mc = C.mesh_check(recs, plan, f_fine, 0.28)
    assert len(mc["rows"]) == len(plan.widths)
    ex = mc["fit_extrapolated"]["params"]
    assert ex["kc"]["value"] == pytest.approx(kc, rel=1e-6) and ex["kphi"]["value"] == pytest.approx(kphi, rel=1e-6)
    assert ex["n"]["value"] == pytest.approx(n, rel=1e-6)
    assert abs(mc["fit_fine_speed"]["params"]["kphi"]["value"] / kphi - 1.0) > 0.1     # the fine mesh alone is off
    for r in mc["rows"]:
        for zq, q in r["points"].items():        # fine-mesh error against the truth, z in mm
            e = 2.0 * 0.04 ** 0.85 * (1.0 + float(zq) * 1e-3 / 0.02)
            assert q["fine_error"] == pytest.approx(e, rel=0.02)
    # the extrapolated curves round-trip through eq. 7.1 with the true soil
    rt = C.round_trip_curves(Soil.test_field_seed(kc=kc, kphi=kphi, n=n, cs=0.0), mc["rows"], "mesh_check")
    assert max(r["rms_pct_of_max"] for r in rt) < 1e-6


def test_test_field_seed_preset_is_the_seed_tables():
    """Soil.test_field_seed() is seed Tables 7.1/7.2 (the shipped soil_sets.csv row); the
    test_field preset is the project's deep FE calibration (tests/test_soil_presets.py)."""
    import csv

    from solver._io import DATA_DIR
    rows = [r for r in csv.DictReader(line for line in (DATA_DIR / "soil_sets.csv").read_text().splitlines()
                                      if not line.startswith("#"))]
    t = next(r for r in rows if r["name"] == "test_field_fe_identified")
    s = Soil.test_field_seed()
    assert s.kc == pytest.approx(float(t["kc"]) * 1e3) and s.kphi == pytest.approx(float(t["kphi"]) * 1e3)
    assert s.n == pytest.approx(float(t["n"])) and s.c == pytest.approx(float(t["c"]) * 1e3)
    assert s.phi == pytest.approx(math.radians(float(t["phi"]))) and s.Kx == pytest.approx(float(t["Kx"]) * 1e-3)
    assert s.cs == pytest.approx(float(t["cs"]))


@pytest.mark.parametrize("name", ["soil_test_field_fe_20mm.toml", "soil_test_field_fe_deep.toml"])
def test_shipped_fe_calibrations_load_and_say_where_they_come_from(name):
    """The project's FE calibrations of the test-field soil (docs/fe_calibration.md) are Soil
    files the KIMA model takes as they are, with their provenance; their shear parameters are
    the shear box's, the same for both, and the deep law is the stiffer exponent (n grows with
    the sinkage range, docs/fe_calibration.md "Deep variant")."""
    from solver._io import DATA_DIR
    s = Soil.from_toml(DATA_DIR / name)
    text = (DATA_DIR / name).read_text()
    assert "kima fe calibrate (fe runner)" in text and "plan default" in text and "test_field" in text
    assert 0.0 < s.n < 1.0 and s.kphi > 0 and s.cs > 0
    other = Soil.from_toml(DATA_DIR / "soil_test_field_fe_20mm.toml")
    assert (s.c, s.phi, s.Kx) == (other.c, other.phi, other.Kx)
    deep = Soil.from_toml(DATA_DIR / "soil_test_field_fe_deep.toml")
    assert deep.n > other.n
    r = steady_state(Tire.bridgestone_10_00_20(), s, 34e3, slip=0.0)
    assert r.Fz == pytest.approx(34e3, rel=1e-3)
