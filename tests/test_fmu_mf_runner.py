"""Mode 2 (MF table) stepping object of the FMU, without building an FMU."""

import numpy as np
import pytest

from solver import ModelConfig, Soil, Tire
from solver.mf.runner import MFRunner
from solver.mf import DEFAULT_TABLE, MFContact, load_table

TIRE = Tire.bridgestone_10_00_20()
SOIL = Soil.upland_sandy_loam()


def _runner():
    return MFRunner(TIRE, SOIL, ModelConfig(), DEFAULT_TABLE, 700e3)


def test_rolling_forces_are_the_table_forces():
    """At rolling speed and no vertical motion the runner is MFContact exactly."""
    run = _runner()
    mf = MFContact(load_table(DEFAULT_TABLE), 700e3)
    d, vx = 0.15, 1.0
    omega = vx / (TIRE.r * (1 - 0.2))
    out = run.step_raw(0.0, TIRE.r - d, vx, 0.0, 0.0, omega, 1e-3)
    slip, alpha, _ = run._kin.kinematics(vx, 0.0, omega)
    fx, fy, fz, mz, sink, _ = mf.contact(d, slip, alpha)
    assert slip == pytest.approx(0.2, rel=1e-12)
    np.testing.assert_allclose(out[[0, 1, 2, 4]], [fx, fy, fz, mz], rtol=1e-12)


def test_standing_wheel_has_no_tangential_force():
    """The table's S_v (rolling resistance at zero slip) must not push a wheel at rest."""
    out = _runner().step_raw(0.0, TIRE.r - 0.15, 0.0, 0.0, 0.0, 0.0, 1e-3)
    assert out[2] > 0.0
    assert out[0] == 0.0 and out[1] == 0.0 and out[4] == 0.0


def test_vertical_damping_is_the_carcass_damping():
    run = _runner()
    a = run.step_raw(0.0, TIRE.r - 0.15, 1.0, 0.0, 0.0, 1.0 / TIRE.r, 1e-3)[2]
    # pressing at 0.1 m/s: the end-of-step penetration is 0.15 + 1e-4 m
    b = run.step_raw(0.0, TIRE.r - 0.15 - 1e-4, 1.0, 0.0, 0.0, 1.0 / TIRE.r, 1e-3)[2]
    c = run.step_raw(0.0, TIRE.r - 0.15, 1.0, 0.0, -0.1, 1.0 / TIRE.r, 1e-3)[2]
    assert c - b == pytest.approx(TIRE.Dt * 0.1, rel=1e-9)
    assert b > a


def test_drop_in_mf_mode_settles():
    """A 95 kg tire under 30 kN dropped at zero clearance settles (no endless bounce)."""
    run = _runner()
    z, vz, h, fz = TIRE.r, 0.0, 1e-4, []
    for _ in range(10000):
        out = run.step_raw(0.0, z, 0.0, 0.0, vz, 0.0, h)
        vz += (out[2] - 30e3) / TIRE.mass * h
        z += vz * h
        fz.append(out[2])
    fz = np.array(fz)
    late = fz[-2000:]
    assert np.max(np.abs(late - 30e3)) < 0.01 * 30e3
