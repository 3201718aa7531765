"""Energy split of the KIMA dynamic step by mechanism (docs/model.md "Energy by mechanism").

Checks: the accumulators sum to the tire's wrench work step by step (from the outputs and the
inputs, an independent formula); the numba kernel equals the numpy reference, which forms every
work rate point by point from the surface velocities; closed forms of Wong's soil (the elastic
energy of a pressed rigid wheel is b R int sigma^2 / (2 k_u) cos(theta) dtheta and comes back on
unloading; the compaction work is the rest of int Fz dz); signs of the dampers; the carcass
spring's work against 1/2 K_t delta^2.
"""

import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import quad

from solver import ModelConfig, Soil, Tire, TireModel
from solver.contract import ENERGY_NAMES, MECHANISMS, NE, O_DEFL, O_E0, O_FX, O_FY, O_FZ, O_MY
from solver.kima.reference import MECHANISMS as REF_MECHANISMS
from solver.kima.reference import RefTireModel

TIRE = Tire.bridgestone_10_00_20()
SOIL = Soil.upland_sandy_loam()
H = 1e-3   # = the default h_max: one sub-step per step


def _motion(k):
    """A drop, a bounce and a re-press while rolling with slip and side slip: (vx, vy, vz, omega)."""
    vz = -0.3 if k < 60 else (0.25 if k < 90 else -0.1)
    return 1.0, 0.1, vz, 2.5


def _run(model, steps, h=H, z0=TIRE.r):
    x, z = 0.0, z0
    rows = []
    for k in range(steps):
        vx, vy, vz, om = _motion(k)
        out = model.step(x, z, vx, vy, vz, om, h)
        rows.append((vx, vy, vz, om, out))
        x += vx * h
        z += vz * h
    return rows


@pytest.mark.parametrize("mode", ["rigid", "deformable"])
def test_mechanisms_sum_to_the_wrench_work_step_by_step(mode):
    m = TireModel(TIRE, SOIL, ModelConfig(mode=mode, relaxation_length=0.25, relaxation_length_lateral=0.35))
    prev = np.zeros(NE)
    total = 0.0
    worst = 0.0
    x, z = 0.0, TIRE.r
    for k in range(150):
        vx, vy, vz, om = _motion(k)
        m.step(x, z, vx, vy, vz, om, H)
        x += vx * H
        z += vz * H
        o = m.outputs
        e = o[O_E0:].copy()
        work = -H * (o[O_FX] * vx + o[O_FY] * vy + o[O_FZ] * vz + o[O_MY] * om)
        worst = max(worst, abs((e - prev)[:len(MECHANISMS)].sum() - work))
        total += abs(work)
        prev = e
    assert total > 10.0                       # the wheel did work on the soil
    assert worst < 1e-9 * total               # sum of the mechanisms = wrench work, every step
    assert ENERGY_NAMES[-1] == "E_traction" and "E_traction" not in MECHANISMS


@pytest.mark.parametrize("mode", ["rigid", "deformable"])
def test_kernel_split_equals_the_numpy_reference(mode):
    cfg = ModelConfig(mode=mode, relaxation_length=0.25, memory_cells=4096)
    m, r = TireModel(TIRE, SOIL, cfg), RefTireModel(TIRE, SOIL, cfg)
    x, z = 0.0, TIRE.r
    for k in range(120):
        vx, vy, vz, om = _motion(k)
        m.step(x, z, vx, vy, vz, om, H)
        res = r.step(x, z, vx, vy, vz, om, H)
        x += vx * H
        z += vz * H
    got = m.outputs[O_E0:]
    want = [res["energy"][k] for k in REF_MECHANISMS + ("traction",)]
    scale = sum(abs(w) for w in want)
    for name, g, w in zip(ENERGY_NAMES, got, want):
        assert abs(g - w) <= 1e-8 * scale, (name, g, w)
    assert abs(got[ENERGY_NAMES.index("E_soil_damping")]) > 1e-3 * scale   # every part took part
    assert abs(got[ENERGY_NAMES.index("E_reload_damping")]) > 1e-3 * scale
    if mode == "deformable":
        assert got[ENERGY_NAMES.index("E_carcass_damping")] > 1e-3 * scale


def test_sub_steps_add_up_like_steps():
    # one step of 3 h_max (three sub-steps) = three steps of h_max (same motion)
    cfg = ModelConfig(mode="deformable", relaxation_length=0.25)
    a, b = TireModel(TIRE, SOIL, cfg), TireModel(TIRE, SOIL, cfg)
    z = TIRE.r - 0.05
    for k in range(20):
        a.step(3 * H * k, z - 0.3 * 3 * H * k, 1.0, 0.0, -0.3, 2.5, 3 * H)
        for j in range(3):
            t = 3 * H * k + j * H
            b.step(t, z - 0.3 * t, 1.0, 0.0, -0.3, 2.5, H)
    ea, eb = a.outputs[O_E0:], b.outputs[O_E0:]
    assert np.abs(ea - eb).max() <= 1e-9 * np.abs(eb).sum()


def _press(h, soil, lift=True):
    """Rigid wheel pressed slowly 80 mm into virgin soil (no damping), then lifted off."""
    m = TireModel(TIRE, soil, ModelConfig(mode="rigid", soil_damping=False, memory_dx=0.002))
    v, zend = 0.05, 0.08
    n = int(round(zend / v / h))
    zc = TIRE.r
    for _ in range(n):
        m.step(0.0, zc, 0.0, 0.0, -v, 0.0, h)
        zc -= v * h
    pressed = dict(zip(ENERGY_NAMES, m.outputs[O_E0:]))
    for _ in range(n):
        m.step(0.0, zc, 0.0, 0.0, v, 0.0, h)
        zc += v * h
    return pressed, dict(zip(ENERGY_NAMES, m.outputs[O_E0:])), zend


def test_pressed_soil_stores_wongs_elastic_energy_and_returns_it():
    soil = dataclasses.replace(SOIL, reload_damping=0.0)
    k = soil.kc / TIRE.b + soil.kphi
    n, R, b = soil.n, TIRE.r, TIRE.b

    def sig(th, z):                     # eq. (4.1)
        zw = z - R * (1.0 - math.cos(th))
        return k * zw ** n if zw > 0.0 else 0.0

    def arc(z):
        return math.acos(1.0 - z / R)

    def fz(z):                          # eq. (4.12), no shear
        return b * R * quad(lambda t: sig(t, z) * math.cos(t), -arc(z), arc(z))[0]

    errs = []
    for h in (1e-3, 5e-4):
        pressed, lifted, zend = _press(h, soil)
        # Wong's unloading line (eq. 2.14): a column at stress sigma stores sigma^2 / (2 k_u)
        u = b * R * quad(lambda t: sig(t, zend) ** 2 / (2.0 * soil.ku) * math.cos(t), -arc(zend), arc(zend))[0]
        work = quad(fz, 0.0, zend)[0]
        assert abs(pressed["E_soil_elastic"] - u) < 2e-3 * u
        assert abs(pressed["E_compaction"] - (work - u)) < 2e-3 * work
        assert abs(lifted["E_soil_elastic"]) < 0.02 * u             # given back on the reload line
        assert abs(lifted["E_compaction"] - (work - u)) < 2e-3 * work  # the plastic work stays
        errs.append(abs(lifted["E_soil_elastic"]))
    assert 1.6 < errs[0] / errs[1] < 2.5                         # first order in the step


def test_dampers_dissipate_in_a_vertical_drop_and_the_carcass_spring_stores_half_k_delta2():
    for h in (1e-3, 5e-4):
        m = TireModel(TIRE, SOIL, ModelConfig(mode="deformable"))
        zc, vz = TIRE.r, -0.5
        prev = np.zeros(NE)
        for k in range(int(0.3 / h)):
            if k == int(0.1 / h):
                vz = 0.3
            m.step(0.0, zc, 0.0, 0.0, vz, 0.0, h)
            zc += vz * h
            e = m.outputs[O_E0:].copy()
            for name in ("E_soil_damping", "E_reload_damping", "E_carcass_damping"):
                j = ENERGY_NAMES.index(name)
                assert e[j] - prev[j] >= -1e-12, (name, k)
            prev = e
            if k == int(0.1 / h) - 1:   # deepest point: the spring's work vs 1/2 K_t delta^2
                es = e[ENERGY_NAMES.index("E_carcass_spring")]
                half = 0.5 * TIRE.Kt * m.outputs[O_DEFL] ** 2
                assert half > 0.0 and 0.0 <= es - half < 0.02 * half   # backward Euler dissipates a little
        assert e[ENERGY_NAMES.index("E_reload_damping")] > 0.0 and e[ENERGY_NAMES.index("E_shear_slip")] == 0.0


def test_steady_state_and_contact_at_leave_the_accumulators_zero():
    from solver.kima import kernels as K
    from solver.kima.api import pack_params, quadrature

    p = pack_params(TIRE, SOIL, ModelConfig())
    gx, gw = quadrature(8)
    out = np.full(K.NO, 7.0)
    K.steady(p, gx, gw, 30e3, 0.2, 0.05, 1.0, out)
    assert np.all(out[O_E0:] == 0.0)
    m = TireModel(TIRE, SOIL, ModelConfig())
    _run(m, 30, z0=TIRE.r - 0.05)
    assert np.any(m.outputs[O_E0:] != 0.0)
    m.reset()
    assert np.all(m.outputs[O_E0:] == 0.0)
    s = m.get_state()
    _run(m, 5, z0=TIRE.r - 0.05)
    e5 = m.outputs[O_E0:].copy()
    m.set_state(s)
    _run(m, 5, z0=TIRE.r - 0.05)
    assert np.array_equal(m.outputs[O_E0:], e5)                  # the accumulators are state
