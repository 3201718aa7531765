"""Co-simulation master and mechanical models: closed-form checks (no FMU needed).

The analytic :class:`LinearTire` backend isolates the master and the
mechanics from the KIMA physics; :class:`DirectTire` (the model the FMU
wraps) checks step-size convergence, determinism and steady_state agreement.
"""

import math
from pathlib import Path

import numpy as np
import pytest

from solver import ModelConfig, Soil, Tire, steady_state
from solver.cosim import (DirectTire, DropDriveTest, Excavator, ExcavatorParams, LinearTire,
                          LinearTireParams, MasterConfig, SingleWheelTester, SweepRig, run)
from solver.contract import CHANNELS
from solver.cosim.mechanics import G_ACC
from solver.cosim.scenario import (kt_at_pressure, load_scenario, measured_rolling_test, run_scenario,
                                   sweep_points)
from solver.errors import KimaFileError, KimaValueError

REPO = Path(__file__).resolve().parents[1]
TIRE = Tire.bridgestone_10_00_20()


def test_free_fall_is_the_discrete_closed_form():
    # wheel released 0.3 m above contact height with its weight as the load: free fall until contact
    m, h = 100.0, 1e-3
    mech = SingleWheelTester(load=m * G_ACC, speed=0.0, r=0.5, mass=m, z0=0.8)
    res = run(mech, [LinearTire(LinearTireParams(r=0.5))], 0.2, MasterConfig(macro_step=h, jacobian="none"))
    n = np.arange(1, len(res.t) + 1)
    # q-first symplectic Euler: z_n = z0 - g h^2 n (n - 1) / 2 ; recorded z is z_n
    expect = 0.8 - G_ACC * h * h * n * (n - 1) / 2
    assert np.max(np.abs(res["wheel.z"] - expect)) < 1e-12
    # and within g h t / 2 of the continuous solution
    assert np.max(np.abs(res["wheel.z"] - (0.8 - 0.5 * G_ACC * res.t ** 2))) <= 0.5 * G_ACC * h * 0.2 + 1e-12
    assert np.all(res["wheel.Fz"] == 0.0)


def test_static_settling_on_linear_tire():
    k, c, load = 1.0e6, 2.0e4, 30e3
    mech = SingleWheelTester(load=load, speed=0.0, r=0.5, mass=500.0)
    res = run(mech, [LinearTire(LinearTireParams(r=0.5, k=k, c=c))], 2.0, MasterConfig())
    assert res.mean("wheel.z", 1.8) == pytest.approx(0.5 - load / k, rel=1e-6)
    assert res.mean("wheel.Fz", 1.8) == pytest.approx(load, rel=1e-5)


def test_sweep_rig_imposes_kinematics():
    p = LinearTireParams(r=0.5, k=1e6, c=2e4, c_long=1e5, c_lat=5e4)
    vx = np.array([0.5, 1.0, 1.5])
    rig = SweepRig(load=20e3, vx=vx, vy=[0.1, 0.0, -0.2], omega=2.0, r=0.5, mass=300.0, t_settle=0.2, t_ramp=0.2)
    res = run(rig, [LinearTire(p) for _ in vx], 1.5, MasterConfig())
    for i, w in enumerate(rig.wheel_names):
        assert res.mean(f"{w}.Fx", 1.2) == pytest.approx(p.c_long * (0.5 * 2.0 - vx[i]), abs=1e-6)
        assert res.mean(f"{w}.Fy", 1.2) == pytest.approx(-p.c_lat * rig.vy[i], abs=1e-6)
        assert res.mean(f"{w}.Fz", 1.2) == pytest.approx(20e3, rel=1e-4)


def test_substeps_keep_the_steady_state():
    p = LinearTireParams(r=0.5, k=1e6, c=2e4, c_long=1e5, c_lat=5e4)
    rig = SweepRig(load=20e3, vx=[0.7], vy=[0.0], omega=2.0, r=0.5, mass=300.0, t_settle=0.2, t_ramp=0.2)
    res = run(rig, [LinearTire(p)], 1.0, MasterConfig(substeps=4))
    assert res.mean("p00.Fx", 0.8) == pytest.approx(p.c_long * (0.5 * 2.0 - 0.7), rel=1e-6)
    assert res.mean("p00.Fz", 0.8) == pytest.approx(20e3, rel=1e-4)


def test_drop_drive_locks_then_releases():
    p = LinearTireParams(r=0.531, k=1e6, c=3e3, c_long=2e5, c_lat=6e4)
    mech = DropDriveTest(load=30e3, torque=0.0, lateral_force=12e3, t_drive=0.5, r=0.531)
    res = run(mech, [LinearTire(p)], 1.5, MasterConfig())
    ph1 = res.window(0, 0.499)
    assert np.all(res["dof.vx"][ph1] == 0.0) and np.all(res["dof.vy"][ph1] == 0.0)
    # phase 2: the lateral force is carried by the lateral slip velocity: vy -> F / c_lat
    assert res["dof.vy"][-1] == pytest.approx(12e3 / p.c_lat, rel=1e-3)
    assert res.mean("wheel.Fz", 1.3) == pytest.approx(30e3, rel=1e-3)


def _exc_linear(params, **kw):
    tp = LinearTireParams(r=params.r, k=1.0e6, c=8.0e4, c_long=1.0e5, c_lat=1.0e5)
    mech = Excavator(params, **kw)
    return mech, [LinearTire(tp) for _ in range(4)]


def test_excavator_static_axle_loads():
    # rigid-body statics: front axle carries m g l_r / L
    par = ExcavatorParams(cg_to_front=1.0, wheelbase=2.6)
    mech, tires = _exc_linear(par, drive_torque=0.0)
    res = run(mech, tires, 2.0, MasterConfig(record_every=5))
    W = par.mass * G_ACC
    assert res.mean("Fz_front", 1.5) == pytest.approx(W * 1.6 / 2.6, rel=1e-3)
    assert res.mean("Fz_rear", 1.5) == pytest.approx(W * 1.0 / 2.6, rel=1e-3)
    assert res.mean("Fz_left", 1.5) == pytest.approx(W / 2, rel=1e-4)


def test_excavator_longitudinal_load_transfer():
    # constant drive torque: quasi-steady acceleration a; the pitch balance about the CG gives
    # F_front = m g l_r / L - (h_cg m a + sum I_w domega/dt) / L   (My = -r Fx on the linear tire)
    par = ExcavatorParams()
    mech, tires = _exc_linear(par, drive_torque=2000.0, t_drive=0.5, t_drive_ramp=0.2, v_set=100.0, v_band=1.0)
    res = run(mech, tires, 2.5, MasterConfig(record_every=1, jacobian="full"))
    w = res.window(1.8, 2.4)
    t, ux = res.t[w], res["dof.ux"][w]
    a = np.polyfit(t, ux, 1)[0]
    domega = sum(np.polyfit(t, res[f"dof.omega_{n}"][w], 1)[0] for n in mech.wheel_names)
    L, lr = par.wheelbase, par.wheelbase - par.cg_to_front
    expect = par.mass * G_ACC * lr / L - (par.cg_height * par.mass * a + par.wheel_Iy * domega) / L
    assert a > 0.1
    assert res.mean("Fz_front", 1.8, 2.4) == pytest.approx(expect, rel=2e-3)
    assert res.mean("Fz_front", 1.8, 2.4) < par.mass * G_ACC * lr / L - 1000.0   # the front unloads


def test_excavator_turns_left_with_positive_steer():
    par = ExcavatorParams()
    mech, tires = _exc_linear(par, drive_torque=3000.0, t_drive=0.2, t_drive_ramp=0.3, v_set=1.0,
                              t_steer=1.0, t_steer_ramp=0.3, steer=math.radians(10))
    res = run(mech, tires, 3.0, MasterConfig(record_every=5))
    assert res["dof.yaw_rate"][-1] > 0.0 and res["Y"][-1] > 0.0
    # turning left loads the right (outer) side
    assert res.mean("Fz_right", 2.5) > res.mean("Fz_left", 2.5)


def _max_rel_diff(a, b):
    """Largest difference over every recorded channel, relative to that channel's magnitude."""
    worst = 0.0
    for k in a.data:
        scale = max(float(np.max(np.abs(a[k]))), 1e-6)
        worst = max(worst, float(np.max(np.abs(a[k] - b[k]))) / scale)
    return worst


@pytest.mark.parametrize("jacobian", ["full", "fixed"])
def test_compiled_excavator_equals_the_generic_master(jacobian):
    # solver.cosim.fast writes the excavator (G, qdot, Q_ext) in numba and calls the coupling kernels
    # of solver.cosim.coupling, as the generic master's Coupler does: the model written twice is the
    # only difference left, so the two agree to round-off (the FD Jacobian and the turn included)
    par = ExcavatorParams()
    runs = []
    for compiled in (False, True):
        mech, tires = _exc_linear(par, drive_torque=3000.0, t_drive=0.2, t_drive_ramp=0.3, v_set=1.0,
                                  t_steer=0.8, t_steer_ramp=0.4, steer=math.radians(12))
        cfg = MasterConfig(record_every=3, jacobian=jacobian, jacobian_interval=7,
                           fixed_jacobian=(-1e5, -1e5, -8e4, -3e4), compiled=compiled)
        runs.append(run(mech, tires, 1.6, cfg))
    generic, fast = runs
    assert generic.meta["compiled"] is False and fast.meta["compiled"] is True
    assert generic.columns() == fast.columns()
    assert np.array_equal(generic.t, fast.t)
    assert _max_rel_diff(generic, fast) < 1e-12
    assert fast["dof.yaw_rate"][-1] > 0.01          # the check covers a real turn


def test_compiled_excavator_on_kima_tires_follows_the_generic_master():
    # the same with the KIMA model over a short window (later the two drift apart: round-off is
    # amplified near standstill, where the contact switches between its static and rolling forms,
    # and where slip = 1 - v / (r omega) of velocities ~1e-20 m/s is round-off itself)
    runs = []
    for compiled in (False, True):
        mech = Excavator(drive_torque=16000.0, t_drive=0.0, t_drive_ramp=0.05, t_steer=0.1, t_steer_ramp=0.1)
        tires = [DirectTire(TIRE, Soil.upland_sandy_loam(), ModelConfig(), name=w) for w in mech.wheel_names]
        cfg = MasterConfig(jacobian="fixed", fixed_jacobian=(-3e6, -3e6, -2e5, -1e7), compiled=compiled)
        runs.append(run(mech, tires, 0.2, cfg))
    generic, fast = runs
    for k in generic.columns():
        w, _, name = k.partition(".")
        diff = np.abs(generic[k] - fast[k])
        if name in ("Fx", "Fy", "Fz", "My", "Mz", "Rc"):
            scale = np.max(np.abs(generic[f"{w}.Fz"]))       # forces: against the wheel load
        elif name in ("slip", "slip_angle"):
            diff = diff[np.abs(generic[f"{w}.vx"]) > 0.02]   # defined once the wheel moves
            scale = 1.0
        else:
            scale = max(float(np.max(np.abs(generic[k]))), 1e-6)
        assert np.max(diff, initial=0.0) <= 1e-8 * scale, k
    assert np.max(np.abs(fast["FL.vx"])) > 0.02              # the slip check was exercised


def test_solve_small_matches_numpy():
    from solver.cosim.coupling import solve_small

    rng = np.random.default_rng(3)
    for n in (1, 4, 10, 16):
        A = rng.normal(size=(n, n)) + n * np.eye(n) * rng.choice([-1.0, 1.0])
        A[0], A[-1] = A[-1].copy(), A[0].copy()           # needs pivoting
        b = rng.normal(size=n)
        x = b.copy()
        assert solve_small(A.copy(), x)
        assert np.allclose(x, np.linalg.solve(A, b), rtol=1e-12, atol=1e-12)
    assert not solve_small(np.zeros((3, 3)), np.ones(3))


@pytest.fixture(scope="module")
def soil_tf():
    return Soil.test_field()


def _tester_steady(h, soil, t_end=5.0):
    b = DirectTire(TIRE, soil, ModelConfig(mode="deformable"))
    mech = SingleWheelTester(34e3, r=TIRE.r, c_carrier=2e4)
    res = run(mech, [b], t_end, MasterConfig(macro_step=h, record_every=max(1, int(round(1e-3 / h)))))
    return res, {k: res.mean(f"wheel.{k}", 3.5, t_end) for k in ("Fx", "Fz", "sinkage", "slip")}


def test_step_halving_changes_steady_fx_below_one_percent(soil_tf):
    vals = [_tester_steady(h, soil_tf)[1] for h in (1e-3, 5e-4, 2.5e-4)]
    for a, b in zip(vals, vals[1:]):
        assert abs(b["Fx"] - a["Fx"]) < 0.01 * abs(a["Fx"])
        assert abs(b["sinkage"] - a["sinkage"]) < 0.01 * a["sinkage"]


def test_deterministic_and_equal_to_steady_state(soil_tf):
    r1, s1 = _tester_steady(1e-3, soil_tf)
    r2, _ = _tester_steady(1e-3, soil_tf)
    for k in r1.columns():
        assert np.array_equal(r1[k], r2[k]), k
    ss = steady_state(TIRE, soil_tf, load=34e3, slip=s1["slip"], speed=0.25, mode="deformable")
    assert s1["Fx"] == pytest.approx(ss.Fx, rel=0.01)
    assert s1["sinkage"] == pytest.approx(ss.sinkage, rel=0.01)
    assert abs(ss.My) < 0.05 * abs(ss.Fx) * TIRE.r   # a towed wheel: no spin moment at that slip


def test_sweep_rig_reaches_steady_state_at_its_operating_points():
    # imposed (vx, vy, omega) under a constant load: the dynamic contact settles on steady_state
    soil = Soil.upland_sandy_loam()
    rig = SweepRig(load=30e3, vx=[1.05, 0.6, 1.05], vy=[0.0, 0.0, 0.15], omega=2.0, r=TIRE.r, c_carrier=3e4,
                   t_settle=0.5, t_ramp=0.3)
    tires = [DirectTire(TIRE, soil, ModelConfig(mode="deformable")) for _ in range(3)]
    res = run(rig, tires, 2.5, MasterConfig(record_every=5))
    for w in rig.wheel_names:
        slip, alpha = res.mean(f"{w}.slip", 2.0), res.mean(f"{w}.slip_angle", 2.0)
        ss = steady_state(TIRE, soil, load=30e3, slip=slip, slip_angle=alpha, speed=float(np.hypot(
            rig.vx[int(w[1:])], rig.vy[int(w[1:])])), mode="deformable")
        fz = res.mean(f"{w}.Fz", 2.0)
        assert fz == pytest.approx(30e3, rel=2e-3)
        assert res.mean(f"{w}.Fx", 2.0) == pytest.approx(ss.Fx, abs=0.01 * fz)
        assert res.mean(f"{w}.Fy", 2.0) == pytest.approx(ss.Fy, abs=0.01 * fz)
        assert res.mean(f"{w}.sinkage", 2.0) == pytest.approx(ss.sinkage, rel=0.01)


def test_soil_damping_shortens_and_reduces_drop_oscillation():
    # seed ch. 4.3.1: with soil damping the sinkage oscillation of the drop is smaller and shorter
    from solver.cosim.scenario import oscillation_metrics

    soil = Soil.upland_sandy_loam()
    out = {}
    for damp in (True, False):
        b = DirectTire(TIRE, soil, ModelConfig(mode="rigid", soil_damping=damp))
        res = run(DropDriveTest(t_drive=1.0), [b], 1.0, MasterConfig())
        out[damp] = oscillation_metrics(res, "wheel.sinkage", 0.0, 1.0)
    assert out[True]["overshoot"] < out[False]["overshoot"]
    assert out[True]["amplitude"] < out[False]["amplitude"]
    assert out[True]["settling_time"] <= out[False]["settling_time"]


def test_all_scenarios_load():
    files = sorted((REPO / "scenarios").glob("*.toml"))
    assert len(files) >= 8
    names = {load_scenario(f).name for f in files}
    for need in ("single_wheel_34kN_500kPa", "single_wheel_41kN_700kPa", "adams_drop_drive", "excavator_drive_off"):
        assert need in names


def test_bad_scenarios_name_the_field(tmp_path):
    good = (REPO / "scenarios" / "single_wheel_34kN_700kPa.toml").read_text()
    p = tmp_path / "bad.toml"
    p.write_text(good.replace("speed = 0.25", "sped = 0.25"))
    with pytest.raises(KimaFileError, match="sped"):
        load_scenario(p)
    p.write_text(good.replace("macro_step = 1e-3", "macro_step = -1.0"))
    with pytest.raises(KimaValueError, match="macro_step"):
        load_scenario(p)
    p.write_text(good.replace("load = 34000.0", "load = nan"))
    with pytest.raises(KimaValueError, match="load"):
        load_scenario(p)
    p.write_text("[scenario\n")
    with pytest.raises(KimaFileError, match="TOML"):
        load_scenario(p)
    with pytest.raises(KimaFileError, match="not found"):
        load_scenario(tmp_path / "missing.toml")


def test_pressure_stiffness_and_measured_rows():
    assert kt_at_pressure(1050e3, 700e3, 34e3) == 1050e3
    k5 = kt_at_pressure(1050e3, 500e3, 34e3)
    # independent check from seed Table 5.10: delta = (F / a)^(1/n), F in kN, delta in mm
    sec = lambda a, n: 34.0 / ((34.0 / a) ** (1 / n))
    assert k5 == pytest.approx(1050e3 * sec(0.378, 1.405) / sec(0.434, 1.506), rel=1e-12)
    with pytest.raises(KimaValueError, match="inflation_pressure"):
        kt_at_pressure(1050e3, 600e3, 34e3)
    row = measured_rolling_test(41e3, 700e3)
    assert row["Fx_measured"] == pytest.approx(10.08e3) and row["rut_depth_measured"] == pytest.approx(0.0392)
    assert measured_rolling_test(30e3, 700e3) is None


def test_sweep_points_follow_the_slip_definition():
    L, vx, vy, om, slip, alpha = sweep_points({"load": 20e3, "omega": 2.0, "slips": [-0.5, 0.0, 0.5],
                                               "slip_angles_deg": [0.0, 10.0]}, 0.5)
    assert vx.size == 6
    # eq. 4.22 inverted with R = r: braking i = R w / v - 1, driving i = 1 - v / (R w)
    assert vx[0] == pytest.approx(1.0 / 0.5) and vx[4] == pytest.approx(0.5)
    assert vy[1] == pytest.approx(vx[1] * math.tan(math.radians(10)))


def test_run_scenario_writes_outputs(tmp_path):
    summary = run_scenario(REPO / "scenarios" / "single_wheel_34kN_500kPa.toml", tmp_path, backend="direct",
                           progress=False)
    for f in ("result.csv", "summary.json", "rolling_test.png", "time_histories.png"):
        assert (tmp_path / f).is_file(), f
    c = summary["comparison"]
    assert c["resisting_force_measured_N"] == pytest.approx(6.23e3)
    assert summary["steady"]["Fz"] == pytest.approx(34e3, rel=0.01)
    # 500 kPa: the assumed (FE-scaled) carcass stiffness is used
    assert summary["variants"]["base"]["tire"]["Kt"] == pytest.approx(kt_at_pressure(1050e3, 500e3, 34e3))


def test_excavator_scenario_without_timing_leaves_the_shares_out(tmp_path):
    # [master] timing = false selects the untimed compiled loop; summary.json must then not claim
    # per-FMU time shares (only the Jacobian probes would have been timed)
    src = (REPO / "scenarios" / "excavator_drive_off.toml").read_text()
    src = src.replace("record_every = 10", "record_every = 10\ntiming = false", 1)
    src = src.replace("t_end = 10.0", "t_end = 1.2", 1).replace("steady_window = [8.0, 10.0]",
                                                                "steady_window = [1.0, 1.2]", 1)
    path = tmp_path / "exc.toml"
    path.write_text(src)
    summary = run_scenario(path, tmp_path / "out", backend="direct", progress=False, plots=False)
    v = summary["variants"]["base"]
    assert "per_fmu_time_share" not in v and v["tire_time_s"] is None
    assert v["static"]["Fz_front"] == pytest.approx(v["static"]["Fz_rear"], rel=0.05)   # CG mid-wheelbase


def test_shared_ruts_wire_rear_tires_into_the_front_ruts(tmp_path):
    from solver.cosim.scenario import build_variant

    src = (REPO / "scenarios" / "excavator_drive_off.toml").read_text().replace(
        "[rig]\n", "[rig]\nshared_ruts = true\n", 1)
    path = tmp_path / "exc.toml"
    path.write_text(src)
    scn = load_scenario(path)
    _name, tables = scn.variants[0]
    v = build_variant(scn, tables, backend="direct")
    mech, tires = v["mech"], v["make_tires"]()
    assert mech.shared_ruts
    left = [t.model.mem_z for t, tr in zip(tires, mech.rut_tracks) if tr == "left"]
    right = [t.model.mem_z for t, tr in zip(tires, mech.rut_tracks) if tr == "right"]
    assert left[0] is left[1] and right[0] is right[1] and left[0] is not right[0]
    # x starts at the wheel positions along the body: front and rear in one frame per side
    x0 = mech.initial()[2]
    assert x0[0] - x0[2] == pytest.approx(mech.p.wheelbase)


def test_coupler_update_is_the_linearly_implicit_step():
    """solver.cosim.coupling.Coupler against the update solved by hand for a 2-DOF model."""
    from solver.cosim.base import Mechanics
    from solver.cosim.coupling import Coupler

    class Toy(Mechanics):
        wheel_names, dof_names = ("w",), ("a", "b")
        M = np.diag([2.0, 3.0])
        mz_map = np.array([[0.0, 0.5]])

        def qdot(self, t, q, u):
            return u

        def forces(self, t, q, u, y):
            return np.array([-1.0 * q[0], t])            # a spring on DOF a, a time force on b

    mech, h = Toy(), 0.01
    G = np.zeros((1, 4, 2))
    G[0, 0, 0], G[0, 2, 1], G[0, 3, 0] = 1.0, 1.0, 0.3   # vx = u_a, vz = u_b, omega = 0.3 u_a
    Jd = np.zeros((1, 4, 4))
    Jd[0] = np.diag([-50.0, 0.0, -20.0, -7.0])
    q, u, x = np.array([0.1, -0.2]), np.array([1.0, 0.5]), np.array([0.0])
    Y = np.zeros((1, len(CHANNELS)))
    Y[0, :5] = (10.0, 0.0, 30.0, 4.0, 8.0)                # Fx, Fy, Fz, My, Mz
    V = (G.reshape(4, 2) @ u).reshape(1, 4)
    c = Coupler(mech, h, Jd)
    qn, un, xn = c.step(0.0, q, u, x, Y, G, V=V, gauss=True)
    q_new = q + h * u
    Q = np.array([-q_new[0], h]) + G[0].T @ Y[0, :4] + 8.0 * mech.mz_map[0]
    A = mech.M - h * G[0].T @ Jd[0] @ G[0]
    np.testing.assert_allclose(un, u + h * np.linalg.solve(A, Q), rtol=1e-14)
    np.testing.assert_allclose(qn, q_new, rtol=0)
    assert xn[0] == h * V[0, 0]
    # Jacobi: forces at (t, q); a locked DOF keeps its velocity
    lock = np.array([False, True])
    qj, uj, _ = c.step(0.0, q, u, x, Y, G, lock=lock, V=V, gauss=False)
    Qj = np.array([-q[0], 0.0]) + G[0].T @ Y[0, :4] + 8.0 * mech.mz_map[0]
    assert uj[1] == u[1]
    assert uj[0] == pytest.approx(u[0] + h * Qj[0] / A[0, 0], rel=1e-14)
