"""Table 6.6 read as Mohr-Coulomb: the Drucker-Prager match against closed forms and a plane-strain
element test, and the shipped ``test_field_soil_mc.toml`` against the conversion of the seed's table."""

import math

import numpy as np
import pytest

from solver._io import read_commented_csv
from solver.errors import KimaValueError
from solver.fe import material as mat
from solver.fe.soilfile import FE_SOIL_FILES, FESoil, drucker_prager_from_mohr_coulomb, load_fe_soil


def _table66():
    row = next(r for r in read_commented_csv("fe_soil_mdpc.csv") if r["name"] == "test_field_triaxial")
    return float(row["cohesion_kPa"]) * 1e3, math.radians(float(row["friction_angle_beta_deg"]))


@pytest.mark.parametrize("phi_deg", [20.0, 30.0, 39.2])
def test_triaxial_compression_match_passes_through_the_mohr_coulomb_failure_state(phi_deg):
    # MC failure in triaxial compression at confining s3: s1 = s3 Np + 2 c sqrt(Np), Np = (1+sin)/(1-sin)
    c, phi = 12.74e3, math.radians(phi_deg)
    d, beta, _ = drucker_prager_from_mohr_coulomb(c, phi, match="triaxial_compression")
    npsi = (1 + math.sin(phi)) / (1 - math.sin(phi))
    for s3 in (0.0, 50e3, 300e3):
        s1 = s3 * npsi + 2 * c * math.sqrt(npsi)
        q, p = s1 - s3, (s1 + 2 * s3) / 3
        assert q == pytest.approx(d + p * math.tan(beta), rel=1e-12)


def test_plane_strain_match_gives_the_mohr_coulomb_limit_in_a_plane_strain_element_test():
    # independent path: one associated Drucker-Prager material point in plane-strain compression
    # (eps_yy = 0, sigma_xx held at -s3, eps_zz driven) until it flows; at steady plastic flow the
    # in-plane principal stresses satisfy Mohr-Coulomb (s1 - s3)/2 = c cos(phi) + (s1 + s3)/2 sin(phi)
    c, phi = _table66()
    fes = FESoil.test_field_mc()
    assert fes.cohesion == pytest.approx(drucker_prager_from_mohr_coulomb(c, phi, match="plane_strain")[0])
    m = fes.replace(flow="associated").material().with_cap(False)
    for s3 in (20e3, 80e3):
        n = 400
        deps = np.zeros((n, 6))
        deps[:, 2] = -2.5e-5                    # vertical compression, 1 % in all
        sig, _, _ = mat.run_mixed_path(m, deps, free=0, sig_held=-s3, sig0=np.full(6, -s3) * [1, 1, 1, 0, 0, 0])
        s1, s3_run = -sig[-1, 2], -sig[-1, 0]
        assert s3_run == pytest.approx(s3, rel=1e-6)
        assert abs(sig[-1, 2] - sig[-50, 2]) < 1e-6 * s1          # flowing: the stress stays put
        lhs, rhs = 0.5 * (s1 - s3), c * math.cos(phi) + 0.5 * (s1 + s3) * math.sin(phi)
        assert lhs == pytest.approx(rhs, rel=2e-3)
    # the Table 6.6 numbers read as d, beta directly (test_field_soil.toml) are much weaker
    weak = FESoil.test_field()
    assert weak.friction_angle == pytest.approx(phi) and fes.friction_angle > weak.friction_angle + math.radians(6)


def test_shipped_mc_file_is_the_plane_strain_conversion_of_table_6_6():
    c, phi = _table66()
    psi_mc = phi - math.radians(30.0)           # the file's rule of thumb psi = phi - 30 deg
    d, beta, psi = drucker_prager_from_mohr_coulomb(c, phi, psi_mc, match="plane_strain")
    fes, base = FESoil.test_field_mc(), FESoil.test_field()
    assert (fes.cohesion, fes.friction_angle, fes.dilatancy_angle) == pytest.approx((d, beta, psi), rel=1e-12)
    # everything else is the Table 6.6 file's
    for k in ("density", "youngs_modulus", "poisson", "cap_eccentricity", "transition_alpha", "flow_stress_ratio",
              "initial_vol_plastic_strain", "hardening_strain", "hardening_yield_stress", "flow", "dilatancy_cutoff"):
        assert getattr(fes, k) == getattr(base, k), k


def test_plane_strain_match_lies_inside_the_compression_cone():
    c, phi = _table66()
    dps, bps, _ = drucker_prager_from_mohr_coulomb(c, phi)
    dtc, btc, _ = drucker_prager_from_mohr_coulomb(c, phi, match="triaxial_compression")
    assert dps < dtc and bps < btc


@pytest.mark.parametrize("kw, field", [
    (dict(cohesion=-1.0, friction_angle=0.5), "cohesion"),
    (dict(cohesion=1e3, friction_angle=float("nan")), "friction_angle"),
    (dict(cohesion=1e3, friction_angle=0.0), "friction_angle"),
    (dict(cohesion=1e3, friction_angle=1.6), "friction_angle"),
    (dict(cohesion=1e3, friction_angle=0.5, dilatancy_angle=0.6), "dilatancy_angle"),
    (dict(cohesion=1e3, friction_angle=0.5, match="triaxial"), "match"),
])
def test_bad_input_is_refused_naming_the_field(kw, field):
    with pytest.raises(KimaValueError) as e:
        drucker_prager_from_mohr_coulomb(**kw)
    assert e.value.field == field


# ---- the cap fitted to the static sinking tests (test_field_soil_fitted.toml) ------------------------

def _sinking_fit_rows(name="fe_static_sinking_fit.csv"):
    return read_commented_csv(name)


def _fitted_pb0(rows):
    """p_b0 [Pa] from two search runs at 500 kPa: the minimum of the RMS relative footprint error of the
    three tests, the footprints interpolated linearly in ln p_b0 between the two searched values, rounded
    to 10 kPa (the procedure of docs/fe_materials.md)."""
    by = {}
    for r in rows:
        by.setdefault(float(r["p_b0_kPa"]), {})[float(r["load_kN"])] = (float(r["plastic_mm"]), float(r["measured_mm"]))
    (lo, a), (hi, b) = sorted(by.items())
    loads = sorted(a)
    meas = np.array([a[L][1] for L in loads])
    fa, fb = np.array([a[L][0] for L in loads]), np.array([b[L][0] for L in loads])
    ts = np.linspace(0.0, 1.0, 2001)
    rms = [np.sqrt(np.mean(((fa + (fb - fa) * t) / meas - 1.0) ** 2)) for t in ts]
    t = ts[int(np.argmin(rms))]
    assert 0.0 < t < 1.0                                   # an interior minimum: the two runs bracket it
    return round(math.exp(math.log(lo) + (math.log(hi) - math.log(lo)) * t), -1) * 1e3


def _lambda_star(soil):
    # slope of eps against ln p_b of a log-linear hardening table [-]
    eps, pb = np.asarray(soil.hardening_strain), np.asarray(soil.hardening_yield_stress)
    return np.polyfit(np.log(pb), eps, 1)[0], eps, pb


def test_fitted_cap_is_the_documented_fit_of_the_500_kpa_static_tests():
    # p_b0 from the search rows: the minimum of the RMS relative footprint error of the three 500 kPa tests,
    # the footprints interpolated linearly in ln p_b0 between the two searched values, rounded to 10 kPa
    rows = [r for r in _sinking_fit_rows() if r["role"] == "search" and float(r["inflation_kPa"]) == 500.0]
    fitted = FESoil.test_field_fitted()
    lam, eps, pb = _lambda_star(fitted)
    assert np.interp(0.0, eps, pb) == pytest.approx(_fitted_pb0(rows), rel=1e-9)
    # log-linear with the compressibility of the Table 6.6 file's curve
    lam_base = _lambda_star(FESoil.test_field())[0]
    assert lam == pytest.approx(lam_base, rel=2e-3)
    assert np.allclose(np.log(pb), np.log(np.interp(0.0, eps, pb)) + eps / lam, atol=1e-6)
    # the measured column is the project's copy of ch. 6.4.1
    from solver.fe.tiresoil import measured_static_tests
    meas_seed = measured_static_tests()
    for r in _sinking_fit_rows():
        m = meas_seed[(float(r["load_kN"]) * 1e3, float(r["inflation_kPa"]) * 1e3)]
        assert float(r["measured_mm"]) == pytest.approx(1e3 * m[1], rel=1e-9)


def test_triaxial_soil_is_the_documented_reading_and_fit_for_the_tangent_control():
    """test_field_soil_triaxial.toml: Table 6.6's c, phi, psi = phi - 30 deg matched on the triaxial
    compression meridian, its cap's p_b0 the fit of the two tangent-control search runs at 500 kPa,
    log-linear with the Table 6.6 file's compressibility, the table starting where the cap centre
    is at p > 0; everything else test_field_soil_mc.toml's."""
    soil, mc = load_fe_soil(FE_SOIL_FILES["test_field_triaxial"]), FESoil.test_field_mc()
    c, phi = _table66()
    d, beta, psi = drucker_prager_from_mohr_coulomb(c, phi, phi - math.radians(30.0), match="triaxial_compression")
    assert (soil.cohesion, soil.friction_angle, soil.dilatancy_angle) == pytest.approx((d, beta, psi), rel=1e-12)
    rows = [r for r in _sinking_fit_rows("fe_static_sinking_fit_tangent.csv") if r["role"] == "search"]
    assert {r["match"] for r in rows} == {"triaxial_compression"} and {r["hourglass"] for r in rows} == {"tangent_0.1"}
    lam, eps, pb = _lambda_star(soil)
    assert np.interp(0.0, eps, pb) == pytest.approx(_fitted_pb0(rows), rel=1e-9)
    assert lam == pytest.approx(_lambda_star(FESoil.test_field())[0], rel=2e-3)
    assert pb[0] > soil.cap_eccentricity * soil.cohesion
    for k in ("density", "youngs_modulus", "poisson", "cap_eccentricity", "transition_alpha", "flow_stress_ratio",
              "flow", "dilatancy_cutoff"):
        assert getattr(soil, k) == getattr(mc, k), k


def test_lode_soil_is_the_triaxial_cone_with_the_mohr_coulomb_section_and_its_refitted_cap():
    """test_field_soil_lode.toml: test_field_soil_triaxial.toml's cone with Willam-Warnke's section at
    the Mohr-Coulomb K of Table 6.6's phi, its cap's p_b0 the fit of its own two search runs at 500 kPa
    (same procedure and compressibility); everything else the triaxial file's."""
    from solver.fe.soilfile import mohr_coulomb_flow_stress_ratio
    soil, tri = load_fe_soil(FE_SOIL_FILES["test_field_lode"]), load_fe_soil(FE_SOIL_FILES["test_field_triaxial"])
    c, phi = _table66()
    assert soil.lode_form == "willam_warnke" and tri.lode_form == "seed"
    assert soil.flow_stress_ratio == pytest.approx((3 - math.sin(phi)) / (3 + math.sin(phi)), rel=1e-12)
    assert soil.flow_stress_ratio == mohr_coulomb_flow_stress_ratio(phi)
    rows = [r for r in _sinking_fit_rows("fe_static_sinking_fit_tangent.csv") if r["role"] == "lode_search"]
    assert {r["match"] for r in rows} == {"triaxial_compression_lode"} and len(rows) == 6
    lam, eps, pb = _lambda_star(soil)
    assert np.interp(0.0, eps, pb) == pytest.approx(_fitted_pb0(rows), rel=1e-9)
    assert lam == pytest.approx(_lambda_star(tri)[0], rel=1e-9)
    assert soil.hardening_strain == tri.hardening_strain
    # the shipped file run by name: each footprint between the two search runs' (deeper with the softer cap)
    check = {float(r["load_kN"]): float(r["plastic_mm"]) for r in _sinking_fit_rows("fe_static_sinking_fit_tangent.csv")
             if r["role"] == "lode_check"}
    for L, got in check.items():
        lo, hi = (float(r["plastic_mm"]) for p0 in ("70", "40") for r in rows
                  if r["p_b0_kPa"] == p0 and float(r["load_kN"]) == L)
        assert lo < got < hi, L
    assert sorted(check) == [20.0, 30.0, 40.0]
    for k in ("density", "youngs_modulus", "poisson", "cohesion", "friction_angle", "cap_eccentricity",
              "transition_alpha", "flow", "dilatancy_angle", "dilatancy_cutoff", "initial_vol_plastic_strain"):
        assert getattr(soil, k) == getattr(tri, k), k


def test_fitted_soil_keeps_the_mohr_coulomb_shear_line():
    fitted, mc = FESoil.test_field_fitted(), FESoil.test_field_mc()
    for k in ("density", "youngs_modulus", "poisson", "cohesion", "friction_angle", "cap_eccentricity",
              "transition_alpha", "flow_stress_ratio", "flow", "dilatancy_angle", "dilatancy_cutoff"):
        assert getattr(fitted, k) == getattr(mc, k), k


def test_fitted_cap_compacts_at_the_wheel_pressure_and_the_table_6_6_cap_does_not():
    # one element loaded oedometrically to a wheel's contact pressure: the fitted cap yields and
    # compacts (positive volumetric plastic strain), the P_b = 2.32 MPa cap stays elastic
    from solver.fe.towed_gap import cap_start_pressure, oedometer_load
    for sv in (200e3, 400e3):
        _, st_fit = oedometer_load(FESoil.test_field_fitted().material(), sv)
        _, st_mc = oedometer_load(FESoil.test_field_mc().material(), sv)
        assert st_fit[1] > 1e-3 and st_mc[1] == 0.0       # state[1]: volumetric plastic strain, compaction > 0
    assert cap_start_pressure(FESoil.test_field_fitted().material()) < 100e3 < 1e6 < \
        cap_start_pressure(FESoil.test_field_mc().material())
