"""numba kernels against the independent numpy reference for every model option.

The main comparisons (tests/test_kima_model.py) use the default options; here
the options the default runs do not reach: exact braking kinematics, the seed's
spin moment, auto mode, soil damping off, and a rut memory whose ring buffer
wraps round.  Plus: ``sweep`` equals ``steady_state`` point by point.
"""

import math

import numpy as np
import pytest

from solver import ModelConfig, Soil, Tire, TireModel, steady_state, sweep
from solver.errors import KimaValueError
from solver.kima.reference import RefParams, RefTireModel, ref_steady

TIRE = Tire.bridgestone_10_00_20()
SOIL = Soil.upland_sandy_loam()
KEYS = ("Fx", "Fy", "Fz", "My", "Mz", "Rc", "sinkage", "contact_length", "R", "theta1", "theta2")

OPTIONS = {
    "exact_braking": dict(braking="exact"),
    "seed_spin_moment": dict(spin_moment="seed"),
    "no_damping": dict(soil_damping=False),
    "auto": dict(mode="auto"),
}


def _rel(a, b, scale):
    return abs(a - b) / max(abs(b), scale)


@pytest.mark.parametrize("name", sorted(OPTIONS))
def test_steady_matches_reference(name):
    cfg = ModelConfig(**OPTIONS[name])
    P = RefParams(TIRE, SOIL, cfg)
    rng = np.random.default_rng(11)
    loads = [3e3, 8e3, 20e3, 45e3, 90e3] if name == "auto" else rng.uniform(5e3, 45e3, 5)
    modes = set()
    for load in loads:
        slip = rng.uniform(-0.9, -0.05) if name == "exact_braking" else rng.uniform(-0.9, 0.9)
        alpha, speed = rng.uniform(-0.35, 0.35), rng.uniform(0.1, 2.0)
        a = steady_state(TIRE, SOIL, load, slip, alpha, speed, config=cfg)
        b = ref_steady(P, load, slip, alpha, speed)
        modes.add(a.mode)
        for key in KEYS:
            assert _rel(getattr(a, key), b[key], 1e-6 * load) < 1e-9, (name, load, key)
    if name == "auto":
        assert modes == {"rigid", "deformable"}          # both branches compared


def test_options_change_the_result():
    """The comparisons above would be vacuous if the options did nothing at these points."""
    base = steady_state(TIRE, SOIL, 30e3, -0.3, 0.1, 1.0, mode="deformable")
    for name, key in (("exact_braking", "Fx"), ("seed_spin_moment", "My"), ("no_damping", "sinkage")):
        other = steady_state(TIRE, SOIL, 30e3, -0.3, 0.1, 1.0, config=ModelConfig(**OPTIONS[name]))
        assert abs(getattr(other, key) - getattr(base, key)) > 1e-4 * abs(getattr(base, key)), name


def _drive(cfg, n=200, h=2.5e-3, braking=False):
    """Drop, then roll (braking or driving) with side slip: numba and reference outputs per step."""
    m, ref = TireModel(TIRE, SOIL, cfg), RefTireModel(TIRE, SOIL, cfg)
    x, z, vz = 0.0, TIRE.r, -0.3
    rows = []
    for k in range(n):
        vx = 0.0 if k < 30 else 0.9
        omega = 0.0 if k < 30 else (0.9 * 0.7 if braking else 0.9 * 1.3) / TIRE.r
        if k == 20:
            vz = 0.0
        a = m.step(x, z, vx, 0.05, vz, omega, h).as_dict()
        b = ref.step(x, z, vx, 0.05, vz, omega, h)
        rows.append((a, b))
        x += vx * h
        z += vz * h
    return m, rows


@pytest.mark.parametrize("name", ["exact_braking", "seed_spin_moment", "no_damping"])
def test_dynamic_matches_reference(name):
    cfg = ModelConfig(mode="deformable", **OPTIONS[name])
    _, rows = _drive(cfg, braking=(name == "exact_braking"))
    assert any(a["slip"] < -0.1 for a, _ in rows) == (name == "exact_braking")
    for k, (a, b) in enumerate(rows):
        for key in ("Fx", "Fy", "Fz", "My", "Mz"):
            assert _rel(a[key], b[key], 1e3) < 1e-9, (k, key)
        for key in ("sinkage", "deflection"):
            assert _rel(a[key], b[key], 1e-3) < 1e-9, (k, key)


def test_wrapping_ring_buffer_matches_unbounded_reference_memory():
    """16 nodes of 2 cm (0.32 m of track) under a wheel rolling 1.6 m: the ring wraps five times.

    Rolling forward, a node is only read while the wheel is over it, so a ring that reuses
    slots far behind must give exactly what the reference's unbounded memory (a dict) gives.
    """
    cfg = ModelConfig(mode="rigid", memory_cells=16, memory_dx=0.02)
    m, rows = _drive(cfg, n=740)
    assert m.mem_tag.max() * cfg.memory_dx > 5 * 16 * cfg.memory_dx       # wrapped several times
    assert len(set((m.mem_tag % 16).tolist())) == 16                        # every slot reused
    for k, (a, b) in enumerate(rows):
        for key in ("Fx", "Fz", "My"):
            assert _rel(a[key], b[key], 1e3) < 1e-9, (k, key)


def test_sweep_equals_steady_state_point_by_point():
    loads = np.array([0.0, 4e3, 20e3, 41e3])
    slips = np.array([-0.6, 0.0, 0.3])
    alphas = np.radians([0.0, -8.0])
    L, S, A = np.meshgrid(loads, slips, alphas, indexing="ij")
    for mode in ("rigid", "deformable", "auto"):
        res = sweep(TIRE, SOIL, L, S, A, 1.0, mode=mode)
        for idx in np.ndindex(L.shape):
            r = steady_state(TIRE, SOIL, L[idx], S[idx], A[idx], 1.0, mode=mode)
            for key in KEYS + ("deflection", "rut_depth", "slip", "slip_angle", "flags", "clamped"):
                assert getattr(res, key)[idx] == getattr(r, key), (mode, idx, key)


def test_non_positive_bekker_modulus_is_refused_where_tire_meets_soil():
    soil = SOIL.replace(kc=-SOIL.kphi * TIRE.b * 1.5)         # kc / b + kphi < 0 for this tire
    with pytest.raises(KimaValueError) as ei:
        steady_state(TIRE, soil, 20e3)
    assert ei.value.field == "kphi" and "b = " in str(ei.value)
    wide = TIRE.replace(b=TIRE.b * 2.0)                      # the same soil is fine for a wider tire
    assert math.isfinite(steady_state(wide, soil, 20e3).sinkage)
