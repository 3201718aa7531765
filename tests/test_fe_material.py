"""Elastic and neo-Hookean material kernels against closed forms (no mesh: scalar kernel, strain paths)."""

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from solver.errors import KimaValueError
from solver.fe import material as mat


def test_linear_elastic_uniaxial_strain_and_shear():
    E, nu = 20e6, 0.3
    m = mat.linear_elastic(E, nu, 1800.0)
    lam = E * nu / ((1 + nu) * (1 - 2 * nu))
    G = E / (2 * (1 + nu))
    n, e = 50, 1e-3
    path = np.zeros((n, 6))
    path[:, 0] = e / n
    path[:, 3] = 0.5 * e / n          # tensor shear: engineering gamma = e
    sig, st = mat.run_strain_path(m, path)
    assert sig[-1, 0] == pytest.approx((lam + 2 * G) * e, rel=1e-12)
    assert sig[-1, 1] == pytest.approx(lam * e, rel=1e-12)
    assert sig[-1, 2] == pytest.approx(lam * e, rel=1e-12)
    assert sig[-1, 3] == pytest.approx(G * e, rel=1e-12)
    assert np.all(st == 0.0)
    assert mat.wave_modulus(m.props) == pytest.approx(lam + 2 * G, rel=1e-12)


def test_elastic_unloading_returns_to_zero():
    m = mat.linear_elastic(5e6, 0.2, 1500.0)
    rng = np.random.default_rng(1)
    path = rng.normal(size=(20, 6)) * 1e-4
    sig, _ = mat.run_strain_path(m, np.vstack([path, -path[::-1]]))
    assert np.max(np.abs(sig[-1])) < 1e-9 * np.max(np.abs(sig))


def _nh_closed_uniaxial_strain(lam_, mu, K):
    # F = diag(l, 1, 1): J = l, Bbar = l^(-2/3) diag(l^2, 1, 1)
    f = mu / lam_ * lam_ ** (-2.0 / 3.0)
    tr3 = (lam_ ** 2 + 2.0) / 3.0
    return f * (lam_ ** 2 - tr3) + K * (lam_ - 1.0), f * (1.0 - tr3) + K * (lam_ - 1.0)


@pytest.mark.parametrize("stretch", [0.7, 0.9, 1.2, 1.6])
def test_neo_hookean_uniaxial_strain_closed_form(stretch):
    m = mat.neo_hookean_c10(0.981e6, 0.03e-6, 850.0)   # seed Table 5.3, tread
    mu, K = 2 * 0.981e6, 2 / 0.03e-6
    F = np.diag([stretch, 1.0, 1.0])[None]
    sig, _ = mat.run_strain_path(m, np.zeros((1, 6)), F_path=F)
    s11, s22 = _nh_closed_uniaxial_strain(stretch, mu, K)
    assert sig[0, 0] == pytest.approx(s11, rel=1e-12)
    assert sig[0, 1] == pytest.approx(s22, rel=1e-12)
    assert sig[0, 2] == pytest.approx(s22, rel=1e-12)
    assert np.all(sig[0, 3:] == 0.0)


@pytest.mark.parametrize("stretch", [0.8, 1.3])
def test_neo_hookean_uniaxial_stress(stretch):
    """Lateral stretch from sigma_22 = 0 (brentq on the closed form), then the kernel's sigma_11."""
    mu, K = 1.0e6, 20.0e6
    E = 9 * K * mu / (3 * K + mu)
    nu = (3 * K - 2 * mu) / (2 * (3 * K + mu))
    m = mat.neo_hookean(E, nu, 1000.0)

    def lateral(l2):
        J = stretch * l2 * l2
        f = mu / J * J ** (-2.0 / 3.0)
        tr3 = (stretch ** 2 + 2 * l2 ** 2) / 3.0
        return f * (l2 ** 2 - tr3) + K * (J - 1.0), f * (stretch ** 2 - tr3) + K * (J - 1.0)

    l2 = brentq(lambda x: lateral(x)[0], 0.5, 1.5, xtol=1e-15)
    F = np.diag([stretch, l2, l2])[None]
    sig, _ = mat.run_strain_path(m, np.zeros((1, 6)), F_path=F)
    assert abs(sig[0, 1]) < 1e-6 * abs(sig[0, 0])
    assert sig[0, 0] == pytest.approx(lateral(l2)[1], rel=1e-10)
    # small stretch limit: Young's modulus
    if abs(stretch - 1) < 0.25:
        assert sig[0, 0] / (stretch - 1) == pytest.approx(E, rel=0.5)


@pytest.mark.parametrize("gamma", [0.1, 0.5, 1.0])
def test_neo_hookean_simple_shear_closed_form(gamma):
    mu, K = 0.452e6, 2 / 0.10e-6       # seed Table 5.3, sidewall
    m = mat.neo_hookean_c10(0.226e6, 0.10e-6, 890.0)
    F = np.eye(3)
    F[0, 1] = gamma
    sig, _ = mat.run_strain_path(m, np.zeros((1, 6)), F_path=F[None])
    # J = 1: sigma = mu dev(B), B = [[1 + g^2, g, 0], [g, 1, 0], [0, 0, 1]]
    assert sig[0, 3] == pytest.approx(mu * gamma, rel=1e-12)
    assert sig[0, 0] == pytest.approx(mu * 2 * gamma ** 2 / 3, rel=1e-12)
    assert sig[0, 1] == pytest.approx(-mu * gamma ** 2 / 3, rel=1e-12)
    assert sig[0, 0] - sig[0, 1] == pytest.approx(mu * gamma ** 2, rel=1e-12)   # normal stress difference
    assert abs(sig[0, 4]) + abs(sig[0, 5]) == 0.0


def test_neo_hookean_small_strain_matches_linear():
    E, nu = 3e6, 0.45
    nh = mat.neo_hookean(E, nu, 1000.0)
    le = mat.linear_elastic(E, nu, 1000.0)
    e = np.array([1e-6, -3e-7, 2e-7, 4e-7, 0.0, -1e-7])
    F = np.eye(3) + np.array([[e[0], e[3], e[5]], [e[3], e[1], e[4]], [e[5], e[4], e[2]]])
    s_nh, _ = mat.run_strain_path(nh, np.zeros((1, 6)), F_path=F[None])
    s_le, _ = mat.run_strain_path(le, e[None])
    assert np.allclose(s_nh[0], s_le[0], rtol=1e-4, atol=1e-4 * np.abs(s_le).max())
    assert mat.wave_modulus(nh.props) == pytest.approx(mat.wave_modulus(le.props))


def test_neo_hookean_inverted_element_gives_nan():
    m = mat.neo_hookean(1e6, 0.3, 1000.0)
    sig, _ = mat.run_strain_path(m, np.zeros((1, 6)), F_path=np.diag([-0.5, 1, 1])[None])
    assert np.all(np.isnan(sig))


def test_array_kernel_matches_scalar_kernel():
    table = np.vstack([mat.linear_elastic(1e7, 0.3, 1800).props, mat.neo_hookean(2e6, 0.4, 900).props])
    ne = 7
    rng = np.random.default_rng(3)
    elem_mat = np.array([0, 1, 0, 1, 1, 0, 0], dtype=np.int64)
    deps = rng.normal(size=(ne, 6)) * 1e-4
    F = np.eye(3)[None].repeat(ne, 0) + rng.normal(size=(ne, 3, 3)) * 1e-2
    sig = np.zeros((ne, 6))
    state = mat.initial_state(ne)
    mat.update_stress_all(table, elem_mat, sig, state, deps, F, 1e-6)
    for e in range(ne):
        s1 = np.zeros(6)
        mat.update_stress(table[elem_mat[e]], s1, np.zeros(mat.NSTATE), deps[e], F[e], 1e-6)
        assert np.array_equal(s1, sig[e])


@pytest.mark.parametrize("kw,field", [
    (dict(E=-1.0, nu=0.3, rho=1000.0), "E"),
    (dict(E=1e6, nu=0.5, rho=1000.0), "nu"),
    (dict(E=1e6, nu=-1.0, rho=1000.0), "nu"),
    (dict(E=1e6, nu=0.3, rho=0.0), "rho"),
    (dict(E=float("nan"), nu=0.3, rho=1000.0), "E"),
    (dict(E="abc", nu=0.3, rho=1000.0), "E"),
])
def test_constructor_rejects_bad_values(kw, field):
    for ctor in (mat.linear_elastic, mat.neo_hookean):
        with pytest.raises(KimaValueError) as exc:
            ctor(**kw)
        assert exc.value.field == field


def test_props_layout_constants():
    assert mat.NSTATE == 8
    m = mat.linear_elastic(1e6, 0.25, 1000.0)
    assert m.props.shape == (mat.NPROPS,)
    assert m.props[0] == mat.KIND_ELASTIC and m.props[1] == 1000.0
    assert m.props[2] == 1e6 and m.props[3] == 0.25
    assert math.isclose(m.rho, 1000.0)
