"""Transient slip of the dynamic KIMA step (relaxation lengths; an extension beyond the seed).

Oracles: the closed-form first-order response of the relaxation equations and
their backward-Euler discretisation, eqs. (4.22)/(4.25) for the steady slip,
``contact_at`` (the seed's steady contact) for the forces, an independent
``scipy`` quadrature for the standing wheel's shear stiffness, the numpy
reference path, and the instantaneous step rebuilt from the public kernels.
"""

import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import quad

from solver import KimaValueError, ModelConfig, Soil, Tire, TireModel
from solver.kima import contact_at
from solver.kima import kernels as K
from solver.kima.api import pack_params, quadrature
from solver.kima.reference import RefTireModel

TIRE = Tire.bridgestone_10_00_20()
SOIL = Soil.upland_sandy_loam()
SIGX, SIGY = 0.25, 0.35
ON = {"relaxation_length": SIGX, "relaxation_length_lateral": SIGY}


def _history(model, n=400, h=2.5e-3):
    """Drop, stand, turn slowly, roll with side slip, reverse, lift: outputs per step (array)."""
    x, z, vz = 0.0, TIRE.r, -0.3
    out = []
    for k in range(n):
        vx = 0.0 if k < 100 else (0.01 * (k - 100) / 50 if k < 150 else 0.8)
        om = 0.0 if k < 90 else (0.5 if k < 150 else 1.9)
        vy = 0.0 if k < 120 else 0.05
        if k == 250:
            vx, om = -0.3, -0.2
        if k == 330:
            vz = 0.25
        model.step(x, z, vx, vy, vz, om, h)
        out.append(model.outputs.copy())
        x += vx * h
        z += vz * h
    return np.array(out)


# ------------------------------------------------------------------ off = the seed's step
def test_zero_relaxation_rigid_step_equals_the_seed_contact_rebuilt():
    """Rigid, no memory: each step is kernels.contact at the eq. (4.22)/(4.25) kinematics (exact)."""
    cfg = ModelConfig(mode="rigid", memory_cells=0)
    m = TireModel(TIRE, SOIL, cfg)
    p = pack_params(TIRE, SOIL, cfg)
    gx, gw = quadrature(cfg.n_quad)
    none = K.RutMemory(np.zeros(0, dtype=np.int64), np.zeros(0), cfg.memory_dx)
    out = np.zeros(K.NO)
    x, z, h = 0.0, TIRE.r - 0.05, 2.5e-3
    for k in range(120):
        vx, vy, om, vz = 0.004 * k, 0.03, 0.02 * k, -0.02
        got = m.step(x, z, vx, vy, vz, om, h).as_dict()
        slip, tan_a, sv, sdir = K.kinematics(p, vx, vy, om, TIRE.r)
        for ks in (1, 2, 3):        # h / h_max = 2.5: three sub-steps, positions advanced
            t = ks * h / 3
            kin = K.Kinematics(slip, tan_a, abs(vx), sv, x + vx * t, sdir, 0.0)
            K.contact(p, gx, gw, TIRE.r - (z + vz * t), 0.0, -vz, kin, none, out)
        for j, name in enumerate(K.OUTPUT_NAMES[:K.O_FLAG]):  # the contact (the energies are the step's)
            assert got[name] == out[j], (k, name)
        x += vx * h
        z += vz * h


# ------------------------------------------------------------- first-order response
@pytest.mark.parametrize("mode", ["rigid", "deformable"])
@pytest.mark.parametrize("vx, omega, vy", [(1.0, 1.0 / (0.7 * 0.531), 0.08),    # driving, slip 0.3
                                           (1.2, 1.2 * 0.6 / 0.531, -0.10)])     # braking, slip -0.4
def test_constant_motion_relaxes_to_eq_4_22_and_4_25_with_time_constant_sigma_over_v(mode, vx, omega, vy):
    cfg = ModelConfig(mode=mode, memory_cells=0, **ON)
    m = TireModel(TIRE, SOIL, cfg)
    h = 1e-3
    w = omega * TIRE.r
    s_ss = 1.0 - vx / w if w >= vx else w / vx - 1.0            # eq. (4.22)
    b_ss = vy / vx                                               # eq. (4.25)
    vref = max(vx, w)
    ax, ay = h * vref / SIGX, h * vx / SIGY
    z = TIRE.r - 0.15
    checked = 0
    for n in range(1, 12001):
        o = m.step(vx * (n - 1) * h, z, vx, vy, 0.0, omega, h)
        if n in (50, 150, 400, 1000):
            # backward Euler: s_n = s_ss (1 - (1 + a)^-n); the exponential differs by < a / (2e)
            assert o["slip"] == pytest.approx(s_ss * (1.0 - (1.0 + ax) ** -n), rel=1e-12, abs=1e-15)
            assert math.tan(o["slip_angle"]) == pytest.approx(b_ss * (1.0 - (1.0 + ay) ** -n), rel=1e-12)
            exact = s_ss * (1.0 - math.exp(-vref * n * h / SIGX))     # sigma ds/dt + V_ref s = w - v
            assert abs(o["slip"] - exact) <= 0.19 * ax * abs(s_ss)
            exact_b = b_ss * (1.0 - math.exp(-vx * n * h / SIGY))
            assert abs(math.tan(o["slip_angle"]) - exact_b) <= 0.19 * ay * abs(b_ss)
            checked += 1
    assert checked == 4
    assert o["slip"] == pytest.approx(s_ss, rel=1e-9)              # 12 s: within e^-34 of steady
    assert math.tan(o["slip_angle"]) == pytest.approx(b_ss, rel=1e-9)
    # the forces are the seed's steady contact at that sinkage, deflection and operating point
    ref = contact_at(TIRE, SOIL, o["sinkage"], o["deflection"], slip=o["slip"], slip_angle=o["slip_angle"],
                     speed=vx, config=cfg)
    for key in ("Fx", "Fy", "Fz", "My", "Mz"):
        assert o[key] == pytest.approx(getattr(ref, key), rel=1e-9, abs=1e-6 * ref.Fz), key


def test_steady_results_do_not_depend_on_the_relaxation_lengths():
    from solver import steady_state, sweep

    on = ModelConfig(**ON)
    a = steady_state(TIRE, SOIL, 30e3, 0.2, 0.05, 1.0)
    b = steady_state(TIRE, SOIL, 30e3, 0.2, 0.05, 1.0, config=on)
    assert a == b
    sa = sweep(TIRE, SOIL, 30e3, np.array([-0.3, 0.0, 0.4]), 0.1, 0.0)
    sb = sweep(TIRE, SOIL, 30e3, np.array([-0.3, 0.0, 0.4]), 0.1, 0.0, config=on)
    assert np.array_equal(sa.Fx, sb.Fx) and np.array_equal(sa.Fz, sb.Fz)


# ------------------------------------------------------------------ standing wheel
def _static_shear_stiffness(z):
    """dFx/du [N/m] of a standing rigid wheel at sinkage z for a uniform shear displacement u -> 0.

    Symmetric static contact (theta in [-theta1, theta1], sigma = k (r (cos th - cos th1))^n, eq. 4.1)
    and the shear law (c + sigma tan phi)(1 - exp(-j / K_x)) (eq. 4.9) linearised: an independent
    scipy quadrature of b r int (c + sigma tan phi) / K_x cos(theta) dtheta.
    """
    r, b = TIRE.r, TIRE.b
    k = SOIL.kc / b + SOIL.kphi
    th1 = math.acos(1.0 - z / r)

    def f(th):
        sig = k * (r * (math.cos(th) - math.cos(th1))) ** SOIL.n
        return (SOIL.c + sig * math.tan(SOIL.phi)) / SOIL.Kx * math.cos(th)

    return b * r * quad(f, -th1, th1, epsabs=0.0, epsrel=1e-12)[0]


def test_standing_wheel_turned_slightly_gets_a_bristle_force_proportional_to_the_angle():
    z = 0.12
    kx = _static_shear_stiffness(z)
    forces = []
    for phi in (0.002, 0.004):                       # rim displacement r phi = 1.06 mm, 2.12 mm
        m = TireModel(TIRE, SOIL, ModelConfig(mode="rigid", memory_cells=0, **ON))
        h, turn = 1e-3, 200
        for k in range(400):                         # turn at constant rate for 0.2 s, then hold
            om = phi / (turn * h) if k < turn else 0.0
            o = m.step(0.0, TIRE.r - z, 0.0, 0.0, 0.0, om, h)
        forces.append(o["Fx"])
        u = TIRE.r * phi
        # j = sigma_x q = sigma_x (1 - exp(-u / sigma_x)) (V_ref = |w| while turning): linear for u << K_x
        j = SIGX * (1.0 - math.exp(-u / SIGX))
        assert o["Fx"] == pytest.approx(kx * j, rel=0.02)      # (1 - e^-j/K) vs j/K: < 1 % at 2 mm
        assert abs(o["Fz"] - contact_at(TIRE, SOIL, z, speed=0.0).Fz) < 1e-6 * o["Fz"]   # symmetric: no lift
    assert forces[1] / forces[0] == pytest.approx(2.0, rel=0.02)


def test_no_jumps_when_the_travel_speed_crosses_zero_and_v_eps():
    """A turned, standing wheel slid slowly backwards through standstill to forwards (through +-v_eps)."""
    z = 0.12
    kx = _static_shear_stiffness(z)
    h = 1e-3
    res = {}
    for name, cfg in (("transient", ModelConfig(mode="rigid", memory_cells=0, **ON)),
                      ("instantaneous", ModelConfig(mode="rigid", memory_cells=0))):
        m = TireModel(TIRE, SOIL, cfg)
        for k in range(200):
            m.step(0.0, TIRE.r - z, 0.0, 0.0, 0.0, 0.003 / (200 * h), h)
        x, fx, fz = 0.0, [], []
        for k in range(3001):                        # vx from -0.03 to +0.03 m/s in 3 s
            vx = -0.03 + 2e-5 * k
            o = m.step(x, TIRE.r - z, vx, 0.0, 0.0, 0.0, h)
            fx.append(o["Fx"])
            fz.append(o["Fz"])
            x += vx * h
        res[name] = (np.array(fx), np.array(fz))
    fx, fz = res["transient"]
    # the bristle force follows the rim's displacement over the soil: |dFx| <= 2 k_x |vx| h per step
    assert np.max(np.abs(np.diff(fx))) <= 2.0 * kx * 0.03 * h
    assert np.max(np.abs(np.diff(fz))) <= 1e-3 * np.max(fz)
    assert np.all(np.abs(fx) < 0.8 * np.max(fz))     # bounded by the shear strength
    # the instantaneous slip goes from +1 to -1 across |vx| < v_eps: Fx swings by the full traction
    # (about 30 kN here) within 4 cm/s; the transient's force changes by the bristle displacement only
    travel = np.sum(np.abs(-0.03 + 2e-5 * np.arange(3001))) * h      # 0.045 m slid in total
    fx0, _ = res["instantaneous"]
    assert np.ptp(fx) <= 1.05 * kx * travel < np.ptp(fx0)


# -------------------------------------------------------------------- step size
def _drive_off(h, cfg, t_end=0.6):
    """Standing wheel at a fixed height, free in x and spin: 1 kN m drive torque from t = 0.

    Explicit (symplectic) Euler for m dvx/dt = Fx, I_y domega/dt = T + My; inputs held over each
    communication step h [s].  Returns the time, vx, omega and Fx histories.
    """
    m = TireModel(TIRE, SOIL, cfg)
    z = TIRE.r - 0.15
    x = vx = om = 0.0
    out = []
    for k in range(round(t_end / h)):
        o = m.step(x, z, vx, 0.0, 0.0, om, h)
        x += vx * h
        vx += o["Fx"] / TIRE.mass * h
        om += (1000.0 + o["My"]) / TIRE.Iy * h
        out.append(((k + 1) * h, vx, om, o["Fx"]))
    return np.array(out)


def test_step_size_convergence_of_a_drive_off_from_standstill():
    """Coupled to an explicit wheel: vx and omega at 1 ms within 1 % of their range of the 0.1 ms run.

    (The free wheel rocks in its rut: the rolling contact shape lags the travel by sigma_x,
    docs/model.md.)  With the instantaneous slip the same run limit-cycles at 1 ms.
    """
    cfg = ModelConfig(mode="rigid", memory_cells=0, **ON)
    a, b = _drive_off(1e-3, cfg), _drive_off(1e-4, cfg)
    for col in (1, 2):
        ref = np.interp(a[:, 0], b[:, 0], b[:, col])
        assert np.max(np.abs(a[:, col] - ref)) < 0.01 * np.ptp(b[:, col]), col
    assert np.max(b[:, 1]) > 0.5 and np.max(b[:, 3]) > 0.0          # it drives off: thrust, speed
    off = ModelConfig(mode="rigid", memory_cells=0)
    a0, b0 = _drive_off(1e-3, off), _drive_off(1e-4, off)
    assert np.max(np.abs(a0[:, 1] - np.interp(a0[:, 0], b0[:, 0], b0[:, 1]))) > np.ptp(b0[:, 1])


def _prescribed(h, t_end=1.8):
    """Tire outputs [N] under prescribed smooth motion (press, turn, drive off with side slip, brake)."""
    m = TireModel(TIRE, SOIL, ModelConfig(mode="deformable", **ON))
    out = []
    x = 0.0
    for k in range(round(t_end / h)):
        t = k * h
        press = min(t / 0.3, 1.0)                       # pressed 0.17 m in 0.3 s, then turned and driven
        vz = -0.17 / 0.3 if t < 0.3 else 0.0
        ramp = min(1.0, max(0.0, (t - 0.5) / 0.5))
        vx = 1.0 * ramp * ramp * (3.0 - 2.0 * ramp)
        om = (0.4 * min(max(t - 0.3, 0.0) / 0.2, 1.0) + 3.0 * ramp) * (1.0 - 0.5 * max(0.0, t - 1.2))
        vy = 0.05 * vx + 0.002 * min(max(t - 0.3, 0.0) / 0.2, 1.0)
        o = m.step(x, TIRE.r - 0.17 * press, vx, vy, vz, om, h)
        out.append((t + h, o["Fx"], o["Fy"], o["Fz"], o["My"]))
        x += vx * h
    return np.array(out)


def test_step_size_convergence_of_the_transient_under_prescribed_motion():
    """1 ms vs 0.1 ms communication steps: forces within 1 % of their range (first-order, ~h V / sigma)."""
    a, b = _prescribed(1e-3), _prescribed(1e-4)
    for col in (1, 2, 3, 4):
        ref = np.interp(a[:, 0], b[:, 0], b[:, col])
        assert np.max(np.abs(a[:, col] - ref)) < 0.01 * np.ptp(b[:, col]), col


# --------------------------------------------------------------- reference, state
@pytest.mark.parametrize("mode", ["rigid", "deformable"])
def test_numba_matches_numpy_reference_dynamic_with_transient(mode):
    """Drop, stand, slow turn, roll with side slip, reverse: same states on both paths."""
    cfg = ModelConfig(mode=mode, **ON)
    m, ref = TireModel(TIRE, SOIL, cfg), RefTireModel(TIRE, SOIL, cfg)
    x, z, vz = 0.0, TIRE.r, -0.3
    h = 2.5e-3
    for k in range(300):
        vx = 0.0 if k < 40 else (0.01 if k < 60 else 0.8)
        omega = 0.0 if k < 30 else (0.2 if k < 60 else 1.9)
        vy = 0.05 if k > 20 else 0.0
        if k >= 240:
            vx, omega = -0.4, -0.5
        a = m.step(x, z, vx, vy, vz, omega, h).as_dict()
        b = ref.step(x, z, vx, vy, vz, omega, h)
        for key in ("Fx", "Fy", "Fz", "My", "Mz"):
            assert abs(a[key] - b[key]) <= 1e-9 * max(abs(b[key]), 1e3), (k, key)
        for key in ("sinkage", "deflection", "slip", "slip_angle"):
            assert abs(a[key] - b[key]) <= 1e-9 * max(abs(b[key]), 1e-3), (k, key)
        x += vx * h
        z += vz * h if k < 100 else 0.0


# (the x -> -x mirror with the transient on: tests/test_kima_model.py, parametrised)


def test_state_roundtrip_restores_the_transient_history():
    m = TireModel(TIRE, SOIL, ModelConfig(**ON))
    for k in range(50):
        m.step(0.01 * k, TIRE.r - 0.002 * k, 0.5, 0.05, -0.2, 1.5, 1e-2)
    s = m.get_state()
    assert s.size == K.NS + 2 * m.mem_z.size + K.NO and np.any(s[K.S_SLIPX:K.NS] != 0.0)
    a = [m.step(0.5 + 0.01 * k, TIRE.r - 0.1, 1.0, 0.1, 0.0, 2.0, 1e-2).as_dict() for k in range(30)]
    m.set_state(s)
    b = [m.step(0.5 + 0.01 * k, TIRE.r - 0.1, 1.0, 0.1, 0.0, 2.0, 1e-2).as_dict() for k in range(30)]
    assert a == b
    m.reset()
    assert np.all(m.state == 0.0)


# ---------------------------------------------------------------- configuration
@pytest.mark.parametrize("field", ["relaxation_length", "relaxation_length_lateral"])
@pytest.mark.parametrize("value", [float("nan"), float("inf"), -0.1, "long", True])
def test_bad_relaxation_length_names_the_field(field, value):
    with pytest.raises(KimaValueError, match=field):
        ModelConfig(**{field: value})


def test_config_toml_round_trip_and_scenario_key(tmp_path):
    import tomli_w

    from solver.cosim.scenario import build_variant, load_scenario
    from solver.gap.cli import load_base_config

    cfg = ModelConfig(mode="rigid", relaxation_length=0.3, relaxation_length_lateral=0.4)
    p = tmp_path / "cfg.toml"
    p.write_bytes(tomli_w.dumps({"config": dataclasses.asdict(cfg)}).encode())
    assert load_base_config(p) == cfg
    scn = load_scenario(__import__("pathlib").Path(__file__).parents[1] / "scenarios" / "adams_drop_drive.toml")
    for _, tables in scn.variants:
        c = build_variant(scn, tables, check_only=True)["config"]
        assert (c.relaxation_length, c.relaxation_length_lateral) == (SIGX, SIGY)


def test_fmu_parameters_map_into_the_model_config():
    from solver.fmu.runtime import make_runner

    on = make_runner({"relaxation_length": 0.3, "relaxation_length_lateral": 0.2})
    assert (on.config.relaxation_length, on.config.relaxation_length_lateral) == (0.3, 0.2)
    off = make_runner({})
    assert off.config.relaxation_length == ModelConfig().relaxation_length
    with pytest.raises(KimaValueError, match="relaxation_length"):
        make_runner({"relaxation_length": -1.0})
