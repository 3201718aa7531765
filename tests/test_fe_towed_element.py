"""Single-element tests of the FE test-field soil along a passing tire's stress path
(solver.fe.towed_gap): closed forms of the oedometric state, the first yield in simple shear, the
cap law's bound on compaction, and the plate / rigid-wheel laws of seed eqs. 2.11 and 2.22."""

import math

import numpy as np
import pytest

from solver.errors import KimaValueError
from solver.fe import towed_gap as tg
from solver.fe.soilfile import FESoil


@pytest.fixture(scope="module")
def field():
    return FESoil.test_field().material()


@pytest.fixture(scope="module")
def soft():
    return tg.soft_cap_variant().material()


def test_oedometer_matches_k0_closed_form(field):
    sv = 300e3
    sig, st = tg.oedometer_load(field, sv, n=10)
    k0 = tg.k0_state(field, sv)
    nu = FESoil.test_field().poisson
    assert k0["elastic"]
    assert sig[2] == pytest.approx(-sv, rel=1e-6)
    assert sig[0] == pytest.approx(-sv * nu / (1 - nu), rel=1e-6) and sig[1] == pytest.approx(sig[0], rel=1e-9)
    assert np.allclose(sig[3:], 0.0) and st[1] == 0.0 and st[3] == 0.0      # elastic: no plastic strain


def test_first_yield_in_simple_shear_is_the_closed_form(field):
    """The first increment with plastic deviatoric strain brackets tau_y = sqrt((q_f^2 - q0^2) / 3)."""
    sv, ga, n = 300e3, 0.004, 200
    r = tg.cyclic_simple_shear(field, sv, ga, cycles=1, n=n)
    ty = tg.simple_shear_first_yield(field, sv)
    k = int(np.argmax(r["eqdev"] > 1e-12))
    assert k > 0
    g = FESoil.test_field().youngs_modulus / (2 * (1 + FESoil.test_field().poisson))
    dtau = g * ga / n                                                       # elastic shear stress step
    assert r["tau"][k - 1] <= ty + 1e-6 * sv
    assert r["tau"][k - 1] + dtau >= ty - 1e-6 * sv
    # elastic part: tau = G gamma exactly, p unchanged
    assert np.allclose(r["tau"][:k], g * r["gamma"][:k], rtol=1e-9)
    assert np.allclose(r["p"][:k], tg.k0_state(field, sv)["p"], rtol=1e-9)


def test_test_field_soil_cannot_compact_below_its_cap(field):
    """The path stays far below the cap's start p_a: the cap law allows no compaction, so every cycle's
    volumetric plastic strain is <= 0 (dilation) and stops at the dilatancy cut-off."""
    sv = 350e3
    r = tg.cyclic_simple_shear(field, sv, 0.01, cycles=10, n=40)
    cut = FESoil.test_field().dilatancy_cutoff
    assert r["p"].max() < tg.cap_start_pressure(field)
    assert tg.cap_bound_kappa(field, r["p"], r["q"]) == 0.0
    assert np.all(r["d_kappa"] <= 1e-15)
    assert r["kappa"].min() >= -cut - 1e-12
    assert r["kappa"][-1] == pytest.approx(-cut, abs=1e-12)                 # 10 cycles reach the cut-off


def test_soft_cap_compaction_bounded_by_the_cap_law(soft):
    sv = 250e3
    r = tg.cyclic_simple_shear(soft, sv, 0.01, cycles=6, n=40)
    s0 = r["sigma0"]
    p0, q0 = -s0[:3].sum() / 3, abs(s0[2] - s0[0])
    bound = tg.cap_bound_kappa(soft, np.r_[p0, r["p"]], np.r_[q0, r["q"]])
    assert r["state0"][1] > 0.0                                             # the oedometric loading compacts
    assert 0.0 < r["kappa"][-1] <= bound + 1e-9
    assert np.all(r["d_kappa"] >= -1e-12)
    assert r["d_kappa"][-1] < 0.1 * r["d_kappa"][0]                         # volumetric shakedown


@pytest.mark.parametrize("which", ["field", "soft"])
def test_no_shakedown_in_shear(which, field, soft):
    """The MDPC shear surface does not harden: every cycle beyond the elastic range adds plastic shear,
    at least the strain amplitude minus the elastic strain of the peak stress (per quarter, times 4/3
    for the equivalent measure is not needed for the bound: > 0 and not decaying)."""
    m = field if which == "field" else soft
    r = tg.cyclic_simple_shear(m, 300e3, 0.01, cycles=5, n=40)
    assert np.all(r["d_eqdev"] > 0.0)
    assert r["d_eqdev"][-1] > 0.5 * r["d_eqdev"][1]
    assert np.all(r["d_diss"] > 0.0)


def test_plate_and_rigid_wheel_laws_invert_eqs_2_11_and_2_22():
    kc, kphi, n, b, r = 56e3, 430e3, 0.224, 0.28, 0.531
    z = tg.plate_law_sinkage(300e3, kc, kphi, n, b)
    assert (kc / b + kphi) * z ** n == pytest.approx(300e3, rel=1e-12)
    zw = tg.rigid_wheel_sinkage(34e3, kc, kphi, n, b, r)
    fz = b * (kc / b + kphi) * math.sqrt(2 * zw * r) / 3 * zw ** n * (3 - n)     # seed eq. 2.22
    assert fz == pytest.approx(34e3, rel=1e-12)
    # monotone in the load, and the front-contact pressure of that sinkage is the plate pressure
    # times 3 / (3 - n) (eq. 2.22 over the chord b sqrt(2 r z))
    assert tg.rigid_wheel_sinkage(41e3, kc, kphi, n, b, r) > zw
    pf = tg.front_contact_pressure(34e3, b, r, zw)
    assert pf == pytest.approx((kc / b + kphi) * zw ** n * (3 - n) / 3, rel=1e-12)


@pytest.mark.parametrize("call", [
    lambda m: tg.k0_state(m, float("nan")),
    lambda m: tg.cyclic_simple_shear(m, 300e3, -0.01),
    lambda m: tg.cyclic_simple_shear(m, 300e3, 0.01, cycles=0),
    lambda m: tg.plate_law_sinkage(-1.0, 1.0, 1.0, 0.5, 0.2),
    lambda m: tg.rigid_wheel_sinkage(1e3, 1.0, 1.0, 3.5, 0.2, 0.5),
])
def test_bad_input_is_refused(call, field):
    with pytest.raises(KimaValueError):
        call(field)


def test_not_mdpc_refused():
    from solver.fe.material import linear_elastic
    with pytest.raises(KimaValueError, match="material"):
        tg.k0_state(linear_elastic(1e6, 0.3, 1000.0), 1e3)


def test_element_study_files(tmp_path):
    r = tg.element_study(tmp_path, sigma_v=(300e3,), cycles=3, n=20)
    assert len(r["rows"]) == 2 * 1 * 3
    assert r["csv"].is_file() and r["png"].is_file()
    field_rows = [x for x in r["rows"] if x["soil"] == "test-field file"]
    assert all(x["d_kappa"] <= 1e-15 for x in field_rows)                  # no compaction below the cap
    assert math.isfinite(r["closed"]["test-field file"]["tau_y"][300e3])
    assert math.isnan(r["closed"]["same, Table 5.8 cap"]["tau_y"][300e3])  # on the cap from the start
