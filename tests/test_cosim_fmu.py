"""Co-simulation through KimaTire.fmu (built once for this module) and the SSP run with libcosim."""

import json
from pathlib import Path

import numpy as np
import pytest

from solver import ModelConfig, Soil, Tire, steady_state
from solver.cosim import DirectTire, FMUTire, MasterConfig, SingleWheelTester, fmu_parameters, run
from solver.cosim.backends import find_fmu

REPO = Path(__file__).resolve().parents[1]
TIRE = Tire.bridgestone_10_00_20()


@pytest.fixture(scope="module")
def fmu():
    return find_fmu(build=True)


def test_fmu_master_equals_direct_and_steady_state(fmu):
    soil = Soil.test_field()
    mech = SingleWheelTester(34e3, r=TIRE.r, c_carrier=2e4)
    f = FMUTire(fmu, fmu_parameters(TIRE, soil, "deformable", True), name="w")
    try:
        rf = run(mech, [f], 5.0, MasterConfig())
        rf2 = run(mech, [f], 5.0, MasterConfig())          # the same instance, reset and reused
    finally:
        f.close()
    rd = run(mech, [DirectTire(TIRE, soil, ModelConfig(mode="deformable"))], 5.0, MasterConfig())
    for k in ("wheel.Fx", "wheel.Fz", "wheel.sinkage", "wheel.slip", "dof.omega"):
        assert np.max(np.abs(rf[k] - rd[k])) <= 1e-9 * max(1.0, np.max(np.abs(rd[k]))), k
        assert np.array_equal(rf[k], rf2[k]), k
    slip = rf.mean("wheel.slip", 3.5)
    ss = steady_state(TIRE, soil, load=34e3, slip=slip, speed=0.25, mode="deformable")
    assert rf.mean("wheel.Fx", 3.5) == pytest.approx(ss.Fx, rel=0.01)
    assert rf.mean("wheel.sinkage", 3.5) == pytest.approx(ss.sinkage, rel=0.01)
    assert rf.mean("wheel.rut_depth", 3.5) == pytest.approx(ss.rut_depth, rel=0.02)


def test_compiled_excavator_with_four_fmus_equals_direct(fmu):
    # the compiled master's hot path (PyDLL handle, fixed buffers, wrench-only reads between the
    # recorded steps) must give the in-process model's results, on every recorded channel
    from solver.cosim import Excavator

    soil = Soil.upland_sandy_loam()
    cfg = MasterConfig(jacobian="full", jacobian_interval=10, record_every=7)
    mech = Excavator(drive_torque=16000.0, t_drive=0.05, t_drive_ramp=0.2, t_steer=0.2, t_steer_ramp=0.1)
    tires = [FMUTire(fmu, fmu_parameters(TIRE, soil, "deformable", True), name=w) for w in mech.wheel_names]
    try:
        rf = run(mech, tires, 0.3, cfg)
        rn = run(mech, tires, 0.3, cfg.replace(timing=False))   # FMU C calls from numba (fmi_loop)
    finally:
        for t in tires:
            t.close()
    direct = [DirectTire(TIRE, soil, ModelConfig(mode="deformable"), name=w) for w in mech.wheel_names]
    rd = run(mech, direct, 0.3, cfg)
    assert rf.meta["compiled"] and rd.meta["compiled"]
    for k in rd.columns():
        assert np.max(np.abs(rf[k] - rd[k])) <= 1e-9 * max(1.0, np.max(np.abs(rd[k]))), k
        assert np.array_equal(rn[k], rf[k]), k         # the numba loop makes the very same calls
    assert np.all(rf["FL.sinkage"] > 0.0)             # the recorded non-wrench outputs are real


def test_fmi_loop_reports_the_refusing_tire(fmu):
    # a non-finite input: the FMU refuses the step (fmi2Discard); the compiled loop stops there and
    # names the tire, and the Python layer turns that into an error naming the instance
    from solver.cosim.backends import OUTPUTS
    from solver.cosim.fast import excavator_fast_model, fmi_loop, fmi_record
    from solver.cosim import Excavator

    mech = Excavator()
    fm = excavator_fast_model(mech)
    tires = [FMUTire(fmu, fmu_parameters(TIRE, Soil.upland_sandy_loam(), "rigid", True), name=w)
             for w in mech.wheel_names]
    try:
        hd = [t.fmi_handles() for t in tires]
        loop = fmi_loop(hd[0]["library"], fm.advance)
        q, u, x = mech.initial()
        S = np.concatenate([q, u, x])
        U, Y = np.zeros((4, 6)), np.zeros((4, len(OUTPUTS)))
        fm.inputs(0.0, S, fm.P, U)
        J, rec = np.zeros((4, 4, 4)), np.zeros((1, 1))
        ctl = np.array([0, 10 ** 9, 0, -1], dtype=np.int64)
        fmi = fmi_record(hd, 5)
        assert loop(0, 3, 1e-3, S, fm.P, U, Y, J, rec, ctl, fmi) == 3
        assert ctl[2] == 0
        U[2, 3] = np.nan                               # RL.vy; the loop rewrites U only after advance
        S_before = S.copy()
        assert loop(3, 6, 1e-3, S, fm.P, U, Y, J, rec, ctl, fmi) == 3
        assert ctl[2] == 3 and ctl[3] == 2
        assert np.array_equal(S, S_before)             # nothing advanced past the refused step
    finally:
        for t in tires:
            t.close()


def test_kima_demo_end_to_end(tmp_path, fmu):
    from solver.cli import main

    assert main(["demo", "--out", str(tmp_path), "--quiet"]) == 0
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["scenario"] == "single_wheel_34kN_500kPa"
    assert s["variants"]["base"]["backend"] == "fmu"
    for k in ("Fx", "Fz", "sinkage", "rut_depth", "slip"):
        assert np.isfinite(s["steady"][k])
    # statics of the tester: the wheel carries the 34 kN load; the pushed (towed) wheel resists (Fx < 0)
    assert s["steady"]["Fz"] == pytest.approx(34e3, rel=0.01)
    assert s["steady"]["Fx"] < 0.0 and s["steady"]["sinkage"] > 0.0 and s["steady"]["rut_depth"] > 0.0
    assert s["measured"]["Fx_measured"] == pytest.approx(6230.0)
    assert (tmp_path / "rolling_test.png").stat().st_size > 10000


def test_ssp_with_libcosim_matches_the_fmpy_master(tmp_path, fmu):
    pytest.importorskip("libcosimpy")
    from solver.cosim.ssp import compare_with_master

    cfg = {"params": {}, "drive": {"drive_torque": 16000.0, "t_drive": 0.3, "t_drive_ramp": 0.3,
                                   "t_steer": 0.6, "t_steer_ramp": 0.3},
           "fixed_jacobian": [-3e6, -3e6, -2e5, -1e7]}
    relax = {"relaxation_length": 0.25, "relaxation_length_lateral": 0.35}
    out = compare_with_master(tmp_path, fmu, TIRE, Soil.upland_sandy_loam(), cfg, t_end=1.0, record_every=5,
                              extra_params=relax)
    ssd = (Path(out["ssp_dir"]) / "SystemStructure.ssd").read_text()
    assert ssd.count('source="resources/KimaTire.fmu"') == 4 and 'name="Kt"' in ssd
    assert ssd.count('name="relaxation_length"') == 4    # the transient slip reaches the SSP's tires
    # same coupling (Jacobi, fixed Jacobian; the body FMU steps solver.cosim.coupling.Coupler) in two
    # importers: equal up to round-off on every compared channel
    assert set(out["max_rel_diff"]) >= {"FL.Fz", "RR.Fz", "FL.Fx", "ux", "Z", "pitch", "yaw_rate"}
    for ch, d in out["max_rel_diff"].items():
        assert d < 1e-9, (ch, d)
    assert out["final_master"]["ux"] > 0.05          # it did drive off
    assert out["final_master"]["yaw_rate"] > 0.0     # and steer left


def test_soft_governor_removes_the_rear_slip_chatter_and_is_step_converged(fmu):
    # docs/cosim.md "Modal view": the stiff governor (0.3 m/s band) makes the rear slip chatter and
    # the band changes with the step; with the 3 m/s band it stays within ~0.02-0.03 of its mean
    # over 8-10 s and halving the macro step leaves that band unchanged
    from solver.cosim.scenario import build_variant, load_scenario

    REPO = Path(__file__).resolve().parents[1]
    bands = {}
    for path in ("excavator_drive_off.toml", "excavator_drive_off_soft_governor.toml"):
        scn = load_scenario(REPO / "scenarios" / path)
        for h in (1e-3, 5e-4):
            v = build_variant(scn, scn.variants[0][1], fmu=fmu, macro_step=h)
            res = run(v["mech"], v["make_tires"](), scn.t_end, v["master"].replace(progress=False))
            m = res.t >= 8.0
            bands[path, h] = [float(np.max(np.abs(res[f"{w}.slip"][m] - np.mean(res[f"{w}.slip"][m]))))
                              for w in ("RL", "RR")]
    soft, stiff = "excavator_drive_off_soft_governor.toml", "excavator_drive_off.toml"
    assert max(bands[soft, 1e-3]) < 0.03
    assert max(bands[stiff, 1e-3]) > 2 * max(bands[soft, 1e-3])
    assert np.allclose(bands[soft, 1e-3], bands[soft, 5e-4], atol=1e-3)
