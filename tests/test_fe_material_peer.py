"""Peer comparison with KratosMultiphysics' Drucker-Prager laws (optional, marked ``peer``).

Run: ``python -m pytest -m peer tests/test_fe_material_peer.py`` after
``pip install KratosMultiphysics KratosStructuralMechanicsApplication KratosConstitutiveLawsApplication``.
The default run excludes it (pyproject ``addopts = -m "not peer"``).
"""

import numpy as np
import pytest

from solver.fe.soilfile import FESoil

pytestmark = pytest.mark.peer

from solver.fe import peer_kratos as peer


@pytest.fixture(scope="module", autouse=True)
def _kratos():
    # checked here, not at collection: the default (deselected) run never imports Kratos
    if not peer.kratos_available():
        pytest.skip("KratosMultiphysics not installed")


@pytest.fixture(scope="module")
def result():
    return peer.compare(FESoil.chapter5(), strain=0.2, n=200)


def test_small_strain_law_matches_kernel(result):
    """Same cone, same associated flow, perfect plasticity: both backward-Euler returns are exact."""
    rows = [r for r in result["rows"] if r["law"] == "small"]
    assert rows and all(r["rel_diff"] < 1e-9 for r in rows)
    # the paths are plastic: stress below the elastic value
    c, sk, so = result["curves"][("oedometric", "small")]
    s = FESoil.chapter5()
    M = s.youngs_modulus * (1 - s.poisson) / ((1 + s.poisson) * (1 - 2 * s.poisson))
    assert -sk[-1, 2] < 0.8 * M * c[-1]


def test_finite_strain_law_differs_by_the_volume_ratio(result):
    """Kratos' finite-strain law is hyperelastic-plastic in the Kirchhoff stress (sigma = tau / J); the
    kernel integrates the Cauchy stress with D dt, i.e. gives tau along these coaxial paths."""
    for r in result["rows"]:
        if r["law"] != "finite":
            continue
        if r["path"] == "isochoric":
            assert r["rel_diff"] < 1e-9
        else:
            assert r["ratio"] == pytest.approx(1.0 / r["J"], rel=1e-6)
    c, sk, so = result["curves"][("oedometric", "finite")]
    J = 1.0 - c
    assert np.allclose(sk * J[:, None], so, rtol=1e-6, atol=1e-6 * np.abs(so).max())


def test_dp_parameter_mapping_reproduces_shear_surface():
    s = FESoil.chapter5()
    dp = peer.dp_parameters(s)
    sp = np.sin(np.radians(dp["friction_angle_deg"]))
    assert 6 * sp / (3 - sp) == pytest.approx(np.tan(s.friction_angle))
    # uniaxial tension on the seed's line q = d + p tan(beta): sigma_t = d / (1 + tan(beta)/3)
    assert dp["yield_stress"] == pytest.approx(s.cohesion / (1 + np.tan(s.friction_angle) / 3))


def test_block_kratos_explicit_vs_engine_cap_off():
    """Both explicit engines on the laterally confined block pressed 2 % from the top (cap off):
    homogeneous state, so the engine's stress is Kratos' Kirchhoff stress: ratio 1/J."""
    b = peer.compare_block(FESoil.chapter5(), compression=0.02, t_end=0.02)
    szz = b["engine"]["sig_final"][:, 2]
    assert np.ptp(szz) < 1e-4 * abs(szz.mean())                     # homogeneous (up to the dynamics)
    assert b["szz_engine"][-1] == pytest.approx(szz.mean(), rel=0.01)  # reaction / A = element stress
    assert b["ratio"] == pytest.approx(1.0 / b["J"], rel=2e-3)
    # and plastic: below the elastic oedometric stress M * ln(1/J)
    s = FESoil.chapter5()
    M = s.youngs_modulus * (1 - s.poisson) / ((1 + s.poisson) * (1 - 2 * s.poisson))
    assert -szz.mean() < 0.85 * M * np.log(1 / b["J"])
    assert b["engine"]["energies"]["plastic"] > 0 and b["engine"]["energies"]["balance_error"] < 1e-3
