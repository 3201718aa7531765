"""The towed test under the converged (tangent-scaled) hourglass control on the readings that fit the
static tests: the shipped runs of ``solver/data/fe_towed_tangent_readings.csv`` (docs/fe_rolling.md,
"The towed tests with the converged element"). What must hold in any such run, and the documented
conclusion against the seed's measured ch. 6.4.2 test."""

import pytest

from solver._io import read_commented_csv
from solver.fe.campaigns import _seed_rolling_tests
from solver.fe.rolling import LUG_DEFAULTS
from solver.fe.soilfile import FE_SOIL_FILES

ROWS = read_commented_csv("fe_towed_tangent_readings.csv")


def _f(r, k):
    return float(r[k])


def test_runs_carry_the_load_and_resist():
    """Every run is steady, carries its load (force control) and is resisted (Fx > 0, skid slip < 0)."""
    assert len(ROWS) == 4
    for r in ROWS:
        assert r["status"] == "ok" and r["mesh"] == "coarse" and _f(r, "travel_m") == 1.0
        assert _f(r, "Fz_N") == pytest.approx(_f(r, "load_N"), rel=0.015)
        assert _f(r, "Fx_N") > 0 and _f(r, "slip") < 0
    assert "test_field_lode" in FE_SOIL_FILES


def test_lugs_reach_their_height_deeper_and_a_stiffer_cap_resists_less():
    """Kinematics and monotonicity: the lugged wheel's lowest point (the lug tips) lies about one lug
    height below the smooth wheel's; the same soil with a stiffer cap (70 against 50 kPa) sinks, ruts
    and resists less."""
    rigid = {int(r["lugs"]): r for r in ROWS if r["tire"] == "rigid"}
    dz = _f(rigid[1], "sinkage_m") - _f(rigid[0], "sinkage_m")
    assert dz == pytest.approx(LUG_DEFAULTS["lug_height"], rel=0.25)
    lode = {int(r["p_b0_kPa"]): r for r in ROWS if r["tire"] == "deformable"}
    for k in ("sinkage_m", "rut_m", "Fx_N"):
        assert _f(lode[70], k) < _f(lode[50], k), k


def test_every_reading_misses_the_measured_towed_force_by_more_than_15_percent():
    """The documented conclusion: on the soil readings that carry the static tests, neither the
    Mohr-Coulomb section nor the stiffest (rigid, lugged) wheel brings the towed force within 15 % of
    the measured 34 kN / 500 kPa test; every run stays below it."""
    meas = {(t.load_N, t.inflation_Pa): t for t in _seed_rolling_tests()}[(34e3, 500e3)]
    for r in ROWS:
        err = _f(r, "Fx_N") / meas.Fx_measured_N - 1.0
        assert err < -0.15, (r["soil"], r["tire"], err)
