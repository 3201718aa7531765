"""Table 6.6 read as Mohr-Coulomb: the Drucker-Prager match against closed forms and a plane-strain
element test, and the shipped ``test_field_soil_mc.toml`` against the conversion of the seed's table."""

import math

import numpy as np
import pytest

from solver._io import read_commented_csv
from solver.errors import KimaValueError
from solver.fe import material as mat
from solver.fe.soilfile import FESoil, drucker_prager_from_mohr_coulomb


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
