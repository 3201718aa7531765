"""Dynamic behaviour of the rigs (docs/cosim.md "Drive-off", "Modal view"): steady drive-off on a
speed-controlled carrier, the excavator's pitch damping and rear slip."""

import math
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import brentq

from solver import ModelConfig, Soil, Tire
from solver.cosim import DirectTire, DropDriveTest, MasterConfig
from solver.cosim.master import run
from solver.errors import KimaValueError
from solver.kima import steady_state

REPO = Path(__file__).resolve().parents[1]
TIRE = Tire.bridgestone_10_00_20()
SOIL = Soil.upland_sandy_loam()
RELAX = dict(relaxation_length=0.25, relaxation_length_lateral=0.35)


def _band(y):
    m = float(np.mean(y))
    return float(np.max(np.abs(y - m))) / abs(m)


def test_seed_torque_is_below_what_the_wheel_needs_to_drive():
    # docs/cosim.md "Drive-off": at 30 kN on the upland sandy loam the wheel needs more than the seed's
    # 4 kN m to roll without being pushed (Fx = 0) or at zero slip; the steady solver says so directly
    cfg = ModelConfig(mode="deformable", **RELAX)
    ss = lambda sl: steady_state(TIRE, SOIL, 30e3, slip=sl, slip_angle=0.0, speed=1.05, config=cfg)
    s0 = brentq(lambda sl: ss(sl).Fx, -0.3, 0.4, xtol=1e-6)
    assert -ss(s0).My > 1.3 * 4e3                  # self-propelled torque (6.2 kN m measured)
    assert -ss(0.0).My > -ss(s0).My               # zero slip needs more (the wheel is then pulling)


@pytest.mark.parametrize("mode,torque", [("deformable", 4e3), ("deformable", 10e3), ("rigid", 4e3)])
def test_carrier_drive_off_reaches_the_steady_state_of_the_steady_solver(mode, torque):
    # short, coarse version of scenarios/adams_drop_drive_carrier.toml (0.3 s drop, 2 ms): over the last
    # 0.3 s Fx, Fy and sinkage stay within +-5 % of their means, and the means are what steady_state
    # gives at the run's own slip and slip angle (an independent path: one algebraic solve); the torque
    # and the lateral force must come back as My = -T and Fy = -F_lat
    tire = DirectTire(TIRE, SOIL, ModelConfig(mode=mode, **RELAX))
    mech = DropDriveTest(torque=torque, t_drive=0.3, carrier_speed=1.05, t_carrier_ramp=0.5)
    t_end = 3.5
    res = run(mech, [tire], t_end, MasterConfig(macro_step=2e-3, jacobian="diagonal", jacobian_interval=10))
    w = res.t >= t_end - 0.3
    for ch in ("Fx", "Fy", "sinkage"):
        assert _band(res[f"wheel.{ch}"][w]) < 0.05, ch
    mean = {ch: float(np.mean(res[f"wheel.{ch}"][w])) for ch in ("Fx", "Fy", "Fz", "My", "sinkage", "slip",
                                                                  "slip_angle")}
    assert abs(np.mean(res["wheel.vx"][w]) - 1.05) < 1e-12       # the carrier holds the speed
    ss = steady_state(TIRE, SOIL, 30e3, slip=mean["slip"], slip_angle=mean["slip_angle"], speed=1.05,
                      config=ModelConfig(mode=mode, **RELAX))
    assert abs(mean["Fx"] - ss.Fx) < 0.01 * 30e3
    assert abs(mean["Fy"] - ss.Fy) < 0.01 * 30e3
    assert abs(mean["sinkage"] - ss.sinkage) < 0.01 * ss.sinkage
    assert abs(ss.My + torque) < 0.01 * torque and abs(ss.Fy + 12e3) < 0.01 * 12e3
    assert abs(res.meta["energy"]["residual_rel"]) < 0.01   # the carrier's prescribed speed is in the audit


def test_carrier_rejects_a_bad_ramp():
    with pytest.raises(KimaValueError, match="t_carrier_ramp"):
        DropDriveTest(carrier_speed=1.0, t_carrier_ramp=0.0)
    with pytest.raises(KimaValueError, match="carrier_speed"):
        DropDriveTest(carrier_speed=math.nan)


# ---------------------------------------------------------------- excavator at constant speed
def _excavator_variant(name, macro_step=None):
    import copy

    from solver.cosim.scenario import build_variant, load_scenario

    scn = load_scenario(REPO / "scenarios" / "excavator_drive_off_soft_governor.toml")
    tables = copy.deepcopy(dict(scn.variants)[name])
    return scn, build_variant(scn, tables, backend="direct", macro_step=macro_step)


def _pitch_mode(ms):
    osc = [m for m in ms if 0.3 < m.frequency < 2.0]
    return max(osc, key=lambda m: m.energy["pitch_rate"])


def test_soil_hysteresis_damps_the_excavator_pitch_mode():
    # docs/cosim.md "Modal view": the ~0.95 Hz pitch mode is damped by the soil's unload/reload
    # hysteresis c_h; with the seed's elastic reload line (c_h = 0) it keeps about 1 % of critical
    from solver.cosim.modal import modal_analysis

    zeta = {}
    for name in ("base", "elastic_reload"):
        scn, v = _excavator_variant(name)
        pm = _pitch_mode(modal_analysis(v["mech"], v["make_tires"](), 0.9 * scn.t_end, v["master"]))
        assert 0.8 < pm.frequency < 1.1 and pm.energy["pitch_rate"] > 0.5
        zeta[name] = pm.damping_ratio
    assert zeta["elastic_reload"] < 0.03
    assert zeta["base"] > 0.05 and zeta["base"] > 4 * zeta["elastic_reload"]


def _over_8_to_10(res):
    w = res.t >= 8.0
    p = np.degrees(res["pitch"][w])
    slips = {wh: res[f"{wh}.slip"][w] for wh in ("RL", "RR")}
    return (0.5 * float(np.ptp(p)), {wh: float(np.max(np.abs(s - np.mean(s)))) for wh, s in slips.items()},
            {wh: float(np.mean(s)) for wh, s in slips.items()})


def test_excavator_pitch_and_rear_slip_at_constant_speed_are_small_and_step_converged():
    # the criteria over 8-10 s (turning at ~1.26 m/s): pitch half peak-to-peak below 0.2 deg,
    # rear slip within +-0.02 of its mean; halving the macro step leaves both (and the mean slip) in place.
    # Without the soil hysteresis the same run keeps the pitch oscillation, so the criterion can fail.
    out = {}
    for name, h in (("base", 1e-3), ("base", 5e-4), ("elastic_reload", 1e-3)):
        scn, v = _excavator_variant(name, macro_step=h)
        res = run(v["mech"], v["make_tires"](), scn.t_end, v["master"].replace(progress=False))
        out[name, h] = _over_8_to_10(res)
    pitch, band, mean = out["base", 1e-3]
    assert pitch < 0.2
    assert max(band.values()) < 0.02
    pitch2, band2, mean2 = out["base", 5e-4]
    assert abs(pitch2 - pitch) < 0.02
    for wh in ("RL", "RR"):
        assert abs(band2[wh] - band[wh]) < 2e-3 and abs(mean2[wh] - mean[wh]) < 2e-3
    assert out["elastic_reload", 1e-3][0] > 0.4
