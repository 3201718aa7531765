"""Energy audit of the co-simulation (solver.cosim.energy, docs/cosim.md "Energy audit").

Closed forms with the analytic LinearTire, the KIMA drop and drive-off, and the compiled excavator
kernel against the generic master.  The split by mechanism comes from the tires' accumulators,
the tire work from the master's wrench x velocity sums: two independent paths that must agree
(up to the input lag, which the master measures separately).
"""

import numpy as np

from solver import ModelConfig, Soil, Tire
from solver.cosim import (DirectTire, DropDriveTest, Excavator, LinearTire, LinearTireParams, MasterConfig,
                          SingleWheelTester, run)
from solver.cosim.mechanics import G_ACC

TIRE = Tire.bridgestone_10_00_20()


def test_free_fall_work_is_load_times_distance():
    # no contact: the load's work is load x fall height (to h |v| / 2), all of it kinetic
    m, h = 100.0, 1e-3
    mech = SingleWheelTester(load=m * G_ACC, speed=0.0, r=0.5, mass=m, z0=0.8)
    res = run(mech, [LinearTire(LinearTireParams(r=0.5))], 0.2, MasterConfig(macro_step=h, jacobian="none"))
    e = res.meta["energy"]
    fall = 0.8 - res["wheel.z"][-1]
    v = abs(res["dof.vz"][-1]) if "dof.vz" in res.columns() else G_ACC * 0.2
    assert abs(e["applied_work_J"] - m * G_ACC * fall) <= m * G_ACC * h * v / 2 + 1e-9
    assert abs(e["kinetic_J"] - 0.5 * m * (G_ACC * 0.2) ** 2) < 1e-6 * e["kinetic_J"]
    assert e["tires_J"] == 0.0 and abs(e["residual_J"]) < 1e-9 * e["applied_work_J"]
    assert e["tires_mechanisms_J"] == 0.0 and set(e["mechanisms_J"]) == {
        "compaction_J", "soil_elastic_J", "soil_damping_J", "reload_damping_J", "shear_slip_J",
        "carcass_damping_J", "carcass_spring_J", "carcass_rolling_J", "reload_loop_J"}


def test_linear_spring_damper_drop_dissipates_half_the_load_work():
    # a load W on a linear spring k with a damper, from rest at contact: at rest again the load has
    # done W^2/k, the spring stores W^2/(2k), the damper took the other half (closed form)
    W, k = 30e3, 1e6
    m = W / G_ACC
    mech = SingleWheelTester(load=W, speed=0.0, r=0.5, mass=m, z0=0.5)
    tire = LinearTire(LinearTireParams(r=0.5, k=k, c=0.5 * 2.0 * np.sqrt(k * m)))
    res = run(mech, [tire], 1.0, MasterConfig(macro_step=1e-4, jacobian="none"))
    e = res.meta["energy"]
    assert abs(e["applied_work_J"] - W * W / k) < 2e-3 * W * W / k
    assert abs(e["tires_J"] - W * W / k) < 2e-3 * W * W / k       # spring W^2/2k + damper W^2/2k
    assert abs(e["kinetic_J"]) < 1e-4 * W * W / k
    assert abs(e["residual_rel"]) < 1e-3
    # the analytic tire has no accumulators: its whole energy is reported unsplit
    assert e["tires_mechanisms_J"] == 0.0
    assert abs(e["tires_unsplit_J"] - (e["tires_J"] + e["input_lag_J"])) < 1e-9 * e["tires_J"]


def _drop(h, t_end, mode="rigid", t_drive=1.0):
    tire = DirectTire(TIRE, Soil.upland_sandy_loam(), ModelConfig(mode=mode, relaxation_length=0.25,
                                                                   relaxation_length_lateral=0.35))
    return run(DropDriveTest(t_drive=t_drive), [tire], t_end, MasterConfig(macro_step=h, jacobian="diagonal",
                                                                          jacobian_interval=10))


def test_kima_drop_audit_closes_and_the_input_lag_is_first_order():
    e1 = _drop(1e-3, 0.3).meta["energy"]
    e2 = _drop(5e-4, 0.3).meta["energy"]
    e4 = _drop(2.5e-4, 0.3).meta["energy"]
    for e in (e1, e2, e4):
        assert abs(e["residual_rel"]) < 0.01
        assert e["tires_J"] > 0.9 * e["applied_work_J"]       # settled: the soil took the load's work
        m = e["mechanisms_J"]
        # the tires' own accumulators = the master's wrench work at the tire inputs (nothing unsplit:
        # one sub-step per macro step, no yaw)
        assert abs(e["tires_unsplit_J"]) < 1e-8 * e["applied_work_J"]
        assert m["compaction_J"] > 0.5 * e["applied_work_J"] and m["soil_elastic_J"] > 0.0
        assert m["soil_damping_J"] > 0.0 and m["reload_damping_J"] > 0.0
        assert m["shear_slip_J"] == 0.0 and m["carcass_rolling_J"] == 0.0   # a vertical drop
    # the lag between the tire's inputs (step start) and the body's mid-step motion is O(h)
    ratio = e1["input_lag_J"] / e2["input_lag_J"]
    assert 1.6 < ratio < 2.5, ratio
    # so is what the balance by mechanism leaves open (residual - input lag); within 1 % at 0.25 ms
    ratio = e2["closure_J"] / e4["closure_J"]
    assert 1.6 < ratio < 2.5, ratio
    assert abs(e4["closure_rel"]) < 0.01


def test_kima_drive_off_audit_closes():
    # phase 2 of the seed's drop-drive test (torque and lateral force on the free wheel)
    e = _drop(1e-3, 1.4, mode="deformable", t_drive=0.3).meta["energy"]
    assert e["applied_work_J"] > 0.0 and e["kinetic_J"] > 0.0
    assert abs(e["residual_rel"]) < 0.01
    m = e["mechanisms_J"]
    assert abs(e["tires_unsplit_J"]) < 1e-8 * e["applied_work_J"]
    assert all(m[k] > 0.0 for k in ("compaction_J", "shear_slip_J", "carcass_damping_J", "carcass_rolling_J"))
    assert e["traction_J"] > 0.0                                # the driven wheel is pushed forward


def test_compiled_excavator_audit_equals_the_generic_master():
    out = []
    for compiled in (False, True):
        mech = Excavator(drive_torque=16000.0, t_drive=0.0, t_drive_ramp=0.05, t_steer=0.1, t_steer_ramp=0.1)
        tires = [DirectTire(TIRE, Soil.upland_sandy_loam(), ModelConfig(), name=w) for w in mech.wheel_names]
        cfg = MasterConfig(jacobian="fixed", fixed_jacobian=(-3e6, -3e6, -2e5, -1e7), compiled=compiled)
        out.append(run(mech, tires, 0.2, cfg).meta["energy"])
    g, f = out
    scale = max(abs(g["applied_work_J"]), abs(g["potential_J"]))
    for key in ("applied_work_J", "kinetic_J", "potential_J", "tires_J", "input_lag_J", "tires_unsplit_J"):
        assert abs(g[key] - f[key]) <= 1e-8 * scale, key
    for key in g["mechanisms_J"]:
        assert abs(g["mechanisms_J"][key] - f["mechanisms_J"][key]) <= 1e-8 * scale, key
    assert set(g["mechanisms_by_wheel"]) == set(mech.wheel_names)
    assert g["potential_J"] < 0.0            # the machine settles into the soil


def test_excavator_drive_off_audit_closes():
    # the excavator_drive_off scenario's master settings (refreshed full Jacobian), first 3 s
    mech = Excavator(drive_torque=6000.0, t_drive=0.5, t_drive_ramp=1.0)
    tires = [DirectTire(TIRE, Soil.upland_sandy_loam(), ModelConfig(relaxation_length=0.25,
                                                                    relaxation_length_lateral=0.35), name=w)
             for w in mech.wheel_names]
    e = run(mech, tires, 3.0, MasterConfig(jacobian="full", jacobian_interval=200, record_every=10)).meta["energy"]
    assert e["kinetic_J"] > 0.0 and e["applied_work_J"] > e["kinetic_J"]
    assert abs(e["residual_rel"]) < 0.01
    # by mechanism: the four tires' accumulators account for their work (straight run: no yaw work)
    assert abs(e["tires_unsplit_J"]) < 1e-6 * e["tires_J"]
    assert abs(e["closure_rel"]) < 0.01
    m = e["mechanisms_J"]
    assert m["compaction_J"] > 0.5 * e["tires_J"] and m["carcass_damping_J"] > 0.0
