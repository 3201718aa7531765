"""The deviatoric (Lode-angle) section of the MDPC shear surface: seed eq. 5.8 and Willam-Warnke's
elliptic form, checked against closed forms written here from principal stresses (numpy), not from
the kernel's invariant algebra.

The Willam-Warnke section exists to match a Mohr-Coulomb soil on both meridians
(docs/fe_materials.md, "The Lode-angle section").
"""

import math

import numpy as np
import pytest

from solver.errors import KimaFileError, KimaValueError
from solver.fe import material as mat
from solver.fe._mdpc_reference import update_stress_ref
from solver.fe.soilfile import (FESoil, drucker_prager_from_mohr_coulomb, load_fe_soil,
                                mohr_coulomb_flow_stress_ratio)

PHI = math.radians(39.2)       # seed Table 6.6 read as Mohr-Coulomb
C_MC = 12.74e3


def soil(K, form, d=25e3, beta=math.radians(58.0), pb0=40e3):
    hs = np.linspace(-0.03, 0.15, 10)
    return mat.mdpc(E=137.1e6, nu=0.328, rho=1742.0, cohesion=d, beta=beta, R=0.248, alpha=0.01,
                    hardening_strain=hs, hardening_pb=pb0 * np.exp(hs / 0.0202), K=K, lode_form=form,
                    flow="dilatancy", dilatancy_angle=math.radians(18.66), dilatancy_cutoff=0.02)


def deviator(omega):
    """Unit-q principal deviator [-] (tension positive) at the Lode angle omega [rad] from the
    extension meridian: omega = 0 triaxial extension, pi/3 triaxial compression."""
    return 2.0 / 3.0 * np.array([math.cos(omega), math.cos(omega - 2 * math.pi / 3), math.cos(omega + 2 * math.pi / 3)])


def g_of(K, form, omega):
    s = deviator(omega)
    return mat._lode_factor(K, float(mat.LODE_FORMS[form]), s[0], s[1], s[2], 0.0, 0.0, 0.0, 1.0)


@pytest.mark.parametrize("form", sorted(mat.LODE_FORMS))
@pytest.mark.parametrize("K", [1.0, 0.9, 0.8, 0.778])
def test_meridians(form, K):
    """Both sections: t = q on the compression meridian, t = q / K on the extension meridian."""
    assert g_of(K, form, math.pi / 3) == pytest.approx(1.0, rel=1e-12)
    assert g_of(K, form, 0.0) == pytest.approx(1.0 / K, rel=1e-12)


def _convex(K, form, n=721):
    """The section r(omega) = 1 / g in the deviatoric plane is convex: the turning of the polygon
    through its points never changes sign over the whole 2 pi (six-fold symmetric copies)."""
    om = np.linspace(0.0, math.pi / 3, n)
    r = np.array([1.0 / g_of(K, form, w) for w in om])
    full = np.concatenate([r, r[::-1][1:]])                     # 0..pi/3..2pi/3 (mirror symmetry)
    ang = np.linspace(0.0, 2 * math.pi / 3, full.size)
    x, y = full * np.cos(ang), full * np.sin(ang)
    dx, dy = np.diff(x), np.diff(y)
    cross = dx[:-1] * dy[1:] - dy[:-1] * dx[1:]
    return bool(np.all(cross > -1e-12))


def test_convexity_limits():
    """The ranges of K the constructor takes are the ranges where the section is convex: the seed's
    form down to 0.778 (not 0.70), Willam-Warnke's down to 0.5."""
    assert mat.LODE_K_MIN == {"seed": 0.778, "willam_warnke": 0.5}
    assert _convex(0.778, "seed") and not _convex(0.70, "seed")
    for K in (0.5, 0.652, 0.8, 1.0):
        assert _convex(K, "willam_warnke")
    for form, K in (("seed", 0.77), ("willam_warnke", 0.49)):
        with pytest.raises(KimaValueError) as e:
            soil(K, form)
        assert e.value.field == "K"
    with pytest.raises(KimaValueError) as e:
        soil(0.8, "mohr_coulomb")
    assert e.value.field == "lode_form"


def _q_mohr_coulomb(p, omega, c, phi):
    """Mises stress q [Pa] at failure of Mohr-Coulomb (c [Pa], phi [rad]) at mean pressure p [Pa] and
    Lode angle omega: (s1 - s3) = 2 c cos(phi) + (s1 + s3) sin(phi) in compressive principal stresses,
    linear in q along the ray."""
    cs = -deviator(omega)                           # compressive principal deviator at q = 1
    a, b = cs.max(), cs.min()
    return (2 * c * math.cos(phi) + 2 * p * math.sin(phi)) / ((a - b) - (a + b) * math.sin(phi))


@pytest.mark.parametrize("p", [0.0, 50e3, 400e3])
def test_willam_warnke_encloses_mohr_coulomb(p):
    """The cone matched on the compression meridian with K = (3 - sin phi)/(3 + sin phi) and the
    elliptic section meets Mohr-Coulomb on both meridians and lies outside its hexagon between them
    (a convex arc through the hexagon's two corners); the seed's form cannot reach that K."""
    d, beta, _ = drucker_prager_from_mohr_coulomb(C_MC, PHI, match="triaxial_compression")
    K = mohr_coulomb_flow_stress_ratio(PHI)
    assert K == pytest.approx((3 - math.sin(PHI)) / (3 + math.sin(PHI)))
    assert K < mat.LODE_K_MIN["seed"]
    for w in np.linspace(0.0, math.pi / 3, 31):
        q_ww = (d + p * math.tan(beta)) / g_of(K, "willam_warnke", w)
        q_mc = _q_mohr_coulomb(p, w, C_MC, PHI)
        if w == 0.0 or abs(w - math.pi / 3) < 1e-12:
            assert q_ww == pytest.approx(q_mc, rel=1e-9)
        else:
            assert q_ww >= q_mc * (1 - 1e-12)


def test_kernel_returns_onto_the_section():
    """A shear return with the elliptic section ends on t = g q = d + p tan(beta) with g of the
    trial's Lode angle (computed here from the principal stresses), for random deviators at one mean
    pressure, the cap far away (p_b0 = 2 MPa) so that every trial returns on the shear surface."""
    K = mohr_coulomb_flow_stress_ratio(PHI)
    m = soil(K, "willam_warnke", pb0=2e6)
    pr = m.props
    tb, d, G, kb = pr[7], pr[6], pr[5], pr[4]
    rng = np.random.default_rng(3)
    n = 0
    for _ in range(12):
        dirn = rng.normal(size=6)
        dirn[:3] -= dirn[:3].mean()                              # deviatoric direction
        s_tr = np.array([-60e3, -60e3, -60e3, 0, 0, 0]) + 4e5 * dirn / np.linalg.norm(dirn)
        # strain increment that gives s_tr from zero (tensor shear components)
        ev = (s_tr[0] + s_tr[1] + s_tr[2]) / (3 * kb)
        dev = s_tr.copy()
        dev[:3] -= (s_tr[0] + s_tr[1] + s_tr[2]) / 3
        deps = dev / (2 * G)
        deps[:3] += ev / 3
        sig = np.zeros(6)
        st = mat.initial_state()
        mat.update_stress(pr, sig, st, deps, np.eye(3), 1.0)
        assert st[2] == 1                                        # a shear return
        n += 1
        S = np.array([[sig[0], sig[3], sig[5]], [sig[3], sig[1], sig[4]], [sig[5], sig[4], sig[2]]])
        pv = -np.trace(S) / 3
        ev_ = np.linalg.eigvalsh(S + pv * np.eye(3))
        q = math.sqrt(1.5 * np.sum(ev_ ** 2))
        xi = np.clip(13.5 * np.prod(ev_) / q ** 3, -1, 1)       # cos(3 omega)
        om = math.acos(xi) / 3
        # Willam-Warnke written with the Lode angle from the extension meridian
        e = K
        c = math.cos(om)
        num = 2 * (1 - e * e) * c + (2 * e - 1) * math.sqrt(4 * (1 - e * e) * c * c + 5 * e * e - 4 * e)
        den = 4 * (1 - e * e) * c * c + (1 - 2 * e) ** 2
        t = q * den / num
        assert t == pytest.approx(d + pv * tb, rel=1e-8)
    assert n == 12


def test_reference_update_refuses_the_elliptic_section():
    """The reference update implements only eq. 5.8: an elliptic row is refused, not run as eq. 5.8."""
    m = soil(0.652, "willam_warnke")
    with pytest.raises(ValueError, match="Lode"):
        update_stress_ref(m.props, np.zeros(6), mat.initial_state(), np.full(6, -1e-3), np.eye(3), 1.0)
    seed = soil(0.8, "seed")
    assert seed.props[70] == 0.0 and m.props[70] == 1.0


def test_soil_file_lode_form(tmp_path):
    """``lode_form`` in an FE soil file: read, written back, and a wrong value named."""
    base = load_fe_soil("test_field_soil_triaxial.toml")
    assert base.lode_form == "seed"
    ww = base.replace(lode_form="willam_warnke", flow_stress_ratio=mohr_coulomb_flow_stress_ratio(PHI))
    ww.to_toml(tmp_path / "ww.toml")
    back = load_fe_soil(tmp_path / "ww.toml")
    assert back == ww and back.material().props[70] == 1.0
    text = (tmp_path / "ww.toml").read_text()
    (tmp_path / "bad.toml").write_text(text.replace('"willam_warnke"', '"hexagon"'))
    with pytest.raises(KimaFileError) as e:
        load_fe_soil(tmp_path / "bad.toml")
    assert e.value.field == "lode_form"
    (tmp_path / "num.toml").write_text(text.replace('"willam_warnke"', "1"))
    with pytest.raises(KimaFileError) as e:
        load_fe_soil(tmp_path / "num.toml")
    assert e.value.field == "lode_form"
    with pytest.raises(KimaValueError) as e:
        FESoil.test_field().replace(flow_stress_ratio=0.652)
    assert e.value.field == "flow_stress_ratio"


def test_plane_strain_strength_near_mohr_coulomb():
    """Independent path, one material point in plane-strain compression (eps_yy = 0, sigma_xx held,
    eps_zz driven, associated flow, cap off) against Mohr-Coulomb's closed form
    s1 = (2 c cos(phi) + s3 (1 + sin(phi))) / (1 - sin(phi)).  With the cone matched on the
    compression meridian, eq. 5.8 at K = 1 is far too strong in plane strain (over twice Mohr-Coulomb
    after 1 % strain, still hardening through its dilation against the constraint), while the
    elliptic section with K of Mohr-Coulomb flows at a steady stress at or above Mohr-Coulomb's (it
    encloses the hexagon) and within 10 % of it."""
    d, beta, _ = drucker_prager_from_mohr_coulomb(C_MC, PHI, match="triaxial_compression")
    base = FESoil.test_field_mc().replace(flow="associated", cohesion=d, friction_angle=beta)
    ww = base.replace(lode_form="willam_warnke", flow_stress_ratio=mohr_coulomb_flow_stress_ratio(PHI))
    n = 400
    deps = np.zeros((n, 6))
    deps[:, 2] = -2.5e-5
    for s3 in (20e3, 80e3):
        s1_mc = (2 * C_MC * math.cos(PHI) + s3 * (1 + math.sin(PHI))) / (1 - math.sin(PHI))
        out = {}
        for name, s in (("cone", base), ("ww", ww)):
            sig, _, _ = mat.run_mixed_path(s.material().with_cap(False), deps, free=0, sig_held=-s3,
                                           sig0=np.full(6, -s3) * [1, 1, 1, 0, 0, 0])
            assert -sig[-1, 0] == pytest.approx(s3, rel=1e-6)
            out[name] = (-sig[-1, 2], abs(sig[-1, 2] - sig[-50, 2]) / -sig[-1, 2])
        assert out["cone"][0] > 2.0 * s1_mc
        s1, drift = out["ww"]
        assert drift < 1e-4                                   # flowing: the stress stays put
        assert 1.0 - 1e-3 <= s1 / s1_mc <= 1.10
