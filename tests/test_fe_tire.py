"""Reduced deformable FE tire (solver/fe/tire.py, docs/fe_tire.md).

Closed forms (the follower pressure's work on a cube, the tie springs, the inflated slab ring),
symmetry (the full 3-D ring inflates without a resultant and stays round), conservation (the
engine's energy balance with the pressure work, the rim reaction against the plate load), the
physical trends of the plate test and the seed's Table 5.10 band.
"""

import math

import numpy as np
import pytest

from solver.errors import KimaValueError
from solver.fe.contact import Motion, Plate, RigidBody
from solver.fe.material import neo_hookean_c10
from solver.fe.tire import (MASS_SCALING_3D, InflationPressure, RimTie, TireGeometry, TireSpec,
                            cord_membrane_stiffness, inflate, plate_test, seed_deflection, seed_load,
                            seed_soil_sinkage, slab_ring_growth, static_sinking, tire_mesh)

CUBE_FACES = np.array([[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4], [1, 2, 6, 5], [2, 3, 7, 6], [3, 0, 4, 7]])
CUBE = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]], float)


def test_pressure_on_a_box_is_self_equilibrated_and_does_p_dv():
    # the cube's faces, seen from inside a cavity: area vectors must point into the cavity, i.e.
    # out of the surrounding solid = into the cube -> reverse the cube's outward faces
    faces = CUBE_FACES[:, ::-1].copy()
    p = 2.0e5
    pr = InflationPressure(faces, p)
    f = np.zeros((8, 3))
    x0 = CUBE - 0.5
    pr.apply(0.0, 1e-3, x0, np.zeros((8, 3)), f)
    assert np.allclose(f.sum(axis=0), 0.0, atol=1e-9)            # closed surface: no resultant
    # every corner is pushed outwards (diagonally) by p * 3 faces * 1/4 of a unit face
    assert np.allclose(np.abs(f), 0.25 * p)
    assert np.all(np.sign(f) == np.sign(x0))
    # grow the cube uniformly in small steps: W = p dV (trapezoidal work of the follower load)
    s_end = 1.1
    for k, s in enumerate(np.linspace(1.0, s_end, 51)[1:]):
        pr.apply(1e-3 * (k + 1), 1e-3, x0 * s, np.zeros((8, 3)), np.zeros((8, 3)))
    assert pr.work == pytest.approx(p * (s_end ** 3 - 1.0), rel=1e-4)
    assert pr.volume - pr.volume0 == pytest.approx(s_end ** 3 - 1.0, rel=1e-12)


def test_rim_tie_springs_and_rigid_body_force_control():
    X = np.array([[0.3, 0.0, 0.0], [-0.3, 0.0, 0.0], [0.0, 0.0, 0.3]])
    body = RigidBody("rim", Plate(0.1, 0.1), position=(0, 0, 0))
    tie = RimTie(body, [0, 1, 2], X, k=1e6, mass=np.ones(3))
    x = X.copy()
    x[2, 0] += 1e-3                                     # the top node pulled 1 mm in +x
    f = np.zeros((3, 3))
    tie.apply(0.0, 1e-4, x, np.zeros((3, 3)), f)
    assert f[2] == pytest.approx([-1e3, 0.0, 0.0])      # spring back to the anchor
    assert body.force[0] == pytest.approx(1e3)          # the rim feels the opposite force
    assert body.force[4] == pytest.approx(0.3 * 1e3)    # and its moment about the axle, r x F
    assert tie.energy()["rim_tie_elastic"] == pytest.approx(0.5 * 1e6 * 1e-6)
    # force control: a free rim under a load moves until the ties carry it (statics, k_total dz = F)
    body = RigidBody("rim", Plate(0.1, 0.1), position=(0, 0, 0),
                     motion=Motion(free=("z",), mass=1.0, load=(0, 0, -300.0, 0, 0, 0)))
    tie = RimTie(body, [0, 1, 2], X, k=1e6, mass=np.ones(3))
    dt, t = 1e-4, 0.0
    for _ in range(20000):                               # damped by hand: only the body moves
        tie.apply(t, dt, X, np.zeros((3, 3)), np.zeros((3, 3)))
        body.v[2] *= 0.99
        t += dt
    assert body.c[2] - body.X0[2] == pytest.approx(-300.0 / 3e6, rel=1e-3)
    with pytest.raises(KimaValueError, match="k"):
        RimTie(body, [0], X, k=-1.0)


def test_meshes_sets_and_orientation():
    tm = tire_mesh("3d", half_ring=True, half_width=True, n_path=5, d_theta_fine=math.radians(10),
                   d_theta_coarse=math.radians(30))
    m = tm.mesh
    assert np.all(m.volumes() > 0)
    assert tm.factor == 4.0
    r = np.hypot(m.X[:, 0], m.X[:, 2])
    assert r.max() == pytest.approx(0.531, abs=1e-9)                      # Table 4.1 outer radius
    assert 0.135 < np.abs(m.X[:, 1]).max() <= 0.14 + 1e-12                # width 0.28 m (on the contour)
    assert np.allclose(r[m.node_sets["tread"]].max(), 0.531)
    assert np.all(np.abs(m.X[m.node_sets["sym_x"], 0]) < 1e-12)
    assert np.all(m.X[m.node_sets["sym_y"], 1] == 0.0)
    # inner faces point into the cavity: towards the section's inside (smaller radius at the crown)
    xf = m.X[tm.inner_faces]
    A = 0.5 * np.cross(xf[:, 2] - xf[:, 0], xf[:, 3] - xf[:, 1])
    crown = np.abs(xf[:, :, 1]).max(axis=1) < 0.05
    c = xf[crown].mean(axis=1)
    radial = np.stack([c[:, 0], np.zeros(len(c)), c[:, 2]], axis=1)
    assert np.all(np.einsum("ij,ij->i", A[crown], radial) < 0.0)
    slab = tire_mesh("slab", half_ring=False)
    assert slab.mesh.plane_strain and slab.factor == pytest.approx(1.0)
    assert np.all(slab.mesh.volumes() > 0)


def test_full_3d_ring_inflates_round_without_resultant():
    p = 500e3
    r, tm, press, tie = inflate(p, "3d", mesh_options=dict(half_ring=False, half_width=False, n_path=4,
                                                           d_theta_fine=math.radians(20),
                                                           d_theta_coarse=math.radians(20),
                                                           fine_angle=math.radians(40)),   # uniform
                                t_inflate=0.02, t_settle=0.02, mass_scaling_dt=MASS_SCALING_3D)
    xf = tm.mesh.X[tm.inner_faces]
    area = float(np.sum(0.5 * np.linalg.norm(np.cross(xf[:, 2] - xf[:, 0], xf[:, 3] - xf[:, 1]), axis=1)))
    scale = p * area
    # symmetry (a uniform ring, symmetric top-bottom, left-right and front-back): no net pressure force
    assert np.linalg.norm(press.resultant) < 1e-6 * scale
    assert np.linalg.norm(tie.body.force[:3]) < 1e-3 * scale      # so the rim carries nothing net
    tread = tm.mesh.node_sets["tread"]
    X = tm.mesh.X[tread]
    crown = np.abs(X[:, 1]) < 1e-9
    x = X + r.u[tread]
    growth = np.hypot(x[crown, 0], x[crown, 2]) - np.hypot(X[crown, 0], X[crown, 2])
    assert growth.mean() > 0.0                                      # it grows
    assert growth.std() < 0.01 * growth.mean()                      # and stays round
    e = r.energies
    assert e["balance_error"] < 1e-3
    # the provider's own trapezoidal work equals integral p dV of the cavity (rim held)
    h = r.history
    pv, dv = h["inflation_p_Pa"], h["inflation_dV_m3"]
    w_pdv = float(np.sum(0.5 * (pv[1:] + pv[:-1]) * np.diff(dv)))
    assert e["pressure_work"] == pytest.approx(w_pdv, rel=0.02)


def test_slab_ring_growth_closed_form():
    p = 50e3                                           # small strains: the linear closed form
    opts = dict(half_ring=False, d_theta_fine=math.radians(7.5), d_theta_coarse=math.radians(7.5))
    # slow ramp and strong mass damping: the ring's breathing mode (~430 rad/s) has settled at the end
    r, tm, press, tie = inflate(p, "slab", mesh_options=opts, t_inflate=0.04, t_settle=0.04, rayleigh_alpha=250.0)
    inner = tm.mesh.node_sets["inner"]                  # the ring's inner surface (pressure, annulus)
    X = tm.mesh.X[inner]
    x = X + r.u[inner]
    growth = np.hypot(x[:, 0], x[:, 2]) - np.hypot(X[:, 0], X[:, 2])
    assert growth.std() < 1e-3 * growth.mean()          # the full ring stays round
    # small-strain closed form: the follower load on the grown radius (+0.8 %), the annulus of three
    # one-point elements (about 9 % of the stiffness) and the polygon of 48 segments ((pi/48)^2 / 6)
    # are outside it: 3 %
    assert growth.mean() == pytest.approx(slab_ring_growth(p), rel=0.03)
    assert np.linalg.norm(press.resultant) < 1e-9 * p
    assert r.energies["balance_error"] < 1e-3


@pytest.fixture(scope="module")
def slab_runs():
    return {p: plate_test(p, kind="slab", travel=0.035) for p in (500e3, 700e3)}


def test_slab_plate_test_trends_balance_and_membrane_band(slab_runs):
    for p, res in slab_runs.items():
        # conservation: the rim carries what the plate pushes (quasi-static), energy balance
        ok = res.load_N > 5e3
        assert np.allclose(res.rim_load_N[ok], res.load_N[ok], rtol=0.03, atol=300.0)
        assert res.energies["balance_error"] < 1e-3
        # the deflection grows with the load
        d = [res.deflection_at(F) for F in (10e3, 20e3, 30e3)]
        assert d[0] < d[1] < d[2]
        # membrane check: the load over the contact area is about the inflation pressure or more
        # (F = p A for a membrane tire; the carcass and tread carry more: the seed's steel-plate
        # contact stresses are 1.3-2.0 MPa at 500-700 kPa, ch. 6.2.2, i.e. 2.2-2.8 p). The area
        # counts the faces of 4 deg (37 mm) by their nodes in contact, so it jumps by half a face at
        # each end of a 200-300 mm patch: averaged over 15-45 kN the band is 0.7 p ... 4 p.
        sel = (res.load_N > 15e3) & (res.load_N < 45e3)
        q = float(np.mean(res.load_N[sel] / res.contact_area_m2[sel]))
        assert 0.7 * p < q < 4.0 * p, (p, q)
    # the deflection falls with the pressure
    for F in (10e3, 20e3, 30e3):
        assert slab_runs[700e3].deflection_at(F) < slab_runs[500e3].deflection_at(F)


def test_force_controlled_rim_settles_on_the_displacement_controlled_curve(slab_runs):
    """The rim driven as a rolling run drives its wheel (free z, a load) lands where the
    displacement-controlled plate test has that load: two load paths, one tire."""
    F = 30e3
    res = plate_test(500e3, kind="slab", load=F, gap=0.025)
    assert res.load_N[-1] == pytest.approx(F, rel=0.01)            # statics: the plate carries the load
    assert res.rim_load_N[-1] == pytest.approx(F, rel=0.01)
    assert res.deflection_m[-1] == pytest.approx(slab_runs[500e3].deflection_at(F), rel=0.02)
    assert res.energies["balance_error"] < 1e-3


#: Band of the calibrated slab against Table 5.10 at 25-35 kN (docs/fe_tire.md) ...
SLAB_BAND = 0.05
#: ... and at 20 kN, where the coarse contact (4 deg = 37 mm, nodes entering one by one) and the
#: plate's approach speed move the deflection by a few per cent (measured -3.3 % and -6.1 % at
#: 700 kPa for plate travels of 45 and 35 mm).
SLAB_BAND_LOW_LOAD = 0.08


def test_slab_follows_seed_table_5_10(slab_runs):
    """The calibrated slab against the seed's load-deflection laws (Table 5.10, eqs. 5.16/5.17)."""
    for p, res in slab_runs.items():
        for F, d, s, err in res.compare_seed([25e3, 30e3, 35e3]):
            assert abs(err) <= SLAB_BAND, (p, F, d, s)
        (F, d, s, err), = res.compare_seed([20e3])
        assert abs(err) <= SLAB_BAND_LOW_LOAD, (p, F, d, s)


def test_static_sinking_on_fe_soil_statics_trends_and_softer_support(slab_runs):
    """Coarse static sinking of the slab tire into the chapter-5 FE soil (seed ch. 5.5.4)."""
    F = 30e3
    r = static_sinking(500e3, load=F, soil_length=0.5, h_soil=0.05, t_load=0.2)
    h = r.fe.history
    assert r.load_N[-1] == pytest.approx(F, rel=0.01)                     # the rim carries the load ...
    assert h["tire_soil_contact_N"][-1] * 2.0 == pytest.approx(F, rel=0.03)   # ... through the soil (half model)
    s = [r.at(x) for x in (10e3, 20e3, 30e3)]
    assert s[0][0] < s[1][0] < s[2][0] and s[0][1] < s[1][1] < s[2][1]    # sinkage and deflection grow
    assert s[2][0] > 0.0
    # a yielding support spreads the load over a longer patch: less tire deflection than on steel
    assert s[2][1] < slab_runs[500e3].deflection_at(F)
    assert r.energies["balance_error"] < 1e-3
    assert seed_soil_sinkage(F, 700e3) > seed_soil_sinkage(F, 500e3)      # the seed's laws: eqs. 5.18, 5.19


def test_geometry_is_the_models_tire():
    from solver.model import Tire
    t, g = Tire.bridgestone_10_00_20(), TireGeometry()
    assert (g.outer_radius, g.width, g.rim_radius) == (t.r, t.b, t.rim_radius)   # Table 4.1, one tire


def test_seed_laws_and_cords():
    assert seed_load(seed_deflection(30e3, 500e3), 500e3) == pytest.approx(30e3)
    assert seed_deflection(30e3, 700e3) < seed_deflection(30e3, 500e3)
    c, m = cord_membrane_stiffness(("carcass", "belt"))
    cb, mb = cord_membrane_stiffness(("belt",))
    assert c > cb > 0.0 and m > mb > 0.0


@pytest.mark.parametrize("call, field", [
    (lambda: plate_test(float("nan")), "inflation"),
    (lambda: plate_test(500e3, kind="2d"), "kind"),
    (lambda: plate_test(500e3, travel=-0.01), "travel"),
    (lambda: tire_mesh("3d", spec=TireSpec(carcass_poisson=0.6)), "carcass_poisson"),
    (lambda: tire_mesh("3d", geometry=TireGeometry(width=0.0)), "width"),
    (lambda: seed_deflection(30e3, 600e3), "inflation"),
    (lambda: cord_membrane_stiffness(("bead",)), "plies"),
    (lambda: tire_mesh("3d", spec=TireSpec(cords="steel")), "cords"),
    (lambda: tire_mesh("3d", spec=TireSpec(cord_scale=0.0)), "cord_scale"),
    (lambda: tire_mesh("3d", spec=TireSpec(cord_exponent=float("nan"))), "cord_exponent"),
    (lambda: tire_mesh("3d", spec=TireSpec(tread_land_ratio=1.5)), "tread_land_ratio"),
    (lambda: tire_mesh("3d", spec=TireSpec(carcass_angle=120.0)), "carcass_angle"),
    (lambda: tire_mesh("3d", spec=TireSpec(cord_compression=-0.1)), "cord_compression"),
    (lambda: tire_mesh("3d", carcass_layers=0), "carcass_layers"),
    (lambda: tire_mesh("3d", geometry=TireGeometry(side_carcass_thickness=-0.01)), "side_carcass_thickness"),
])
def test_bad_input_names_the_field(call, field):
    with pytest.raises(KimaValueError, match=field):
        call()


def test_cli_refuses_bad_pressure(tmp_path, capsys):
    from solver.cli import main
    assert main(["fe", "tire", "--inflation", "nan", "--out", str(tmp_path / "o")]) == 1
    assert "inflation" in capsys.readouterr().err


# ---- the cord-rubber material kind (solver/fe/material.py, neo_hookean_cords) ------------------

def _cord_mat(ef=80e6, a=(1.0, 0.0, 0.0), comp=0.0, ef2=0.0, a2=(0.0, 1.0, 0.0)):
    from solver.fe.material import neo_hookean_cords
    return neo_hookean_cords(0.503e6, 0.04e-6, 1100.0, [(ef, a), (ef2, a2)], compression=comp)


def _stress(mat, F):
    from solver.fe.material import NSTATE, update_stress
    sig = np.zeros(6)
    update_stress(mat.props, sig, np.zeros(NSTATE), np.zeros(6), np.ascontiguousarray(F, float), 1e-6)
    return sig


def _full(s):
    return np.array([[s[0], s[3], s[5]], [s[3], s[1], s[4]], [s[5], s[4], s[2]]])


def test_cord_material_uniaxial_along_and_across_the_cords_closed_form():
    from scipy.optimize import brentq
    mu, K, Ef = 2 * 0.503e6, 2 / 0.04e-6, 80e6
    m = _cord_mat(Ef)

    def sig_closed(l, lt, along):
        # neo-Hookean (seed eqs. 5.1-5.5) in F = diag(l, lt, lt) plus the cord's E (l_c - 1) l_c / J
        J = l * lt * lt
        f = mu * J ** (-5.0 / 3.0)
        i1 = (l * l + 2 * lt * lt) / 3.0
        sx, sy = f * (l * l - i1) + K * (J - 1), f * (lt * lt - i1) + K * (J - 1)
        lc = l if along else lt
        cord = Ef * (lc - 1) * lc / J if lc > 1 else 0.0
        return (sx + cord, sy) if along else (sx, sy + cord)

    for l in (1.001, 1.05, 1.2):
        # along the cords (x): uniaxial stress, the lateral stretch from sigma_yy = 0
        lt = brentq(lambda q: _stress(m, np.diag([l, q, q]))[1], 0.5, 1.0 + 1e-12, xtol=1e-14)
        s = _stress(m, np.diag([l, lt, lt]))
        sx, sy = sig_closed(l, lt, True)
        assert s[0] == pytest.approx(sx, rel=1e-10) and abs(sy) < 1e-6 * sx
        if l == 1.001:    # small strain: E_matrix + E_f (the cords take axial strain only)
            Em = 9 * K * mu / (3 * K + mu)
            assert s[0] / (l - 1) == pytest.approx(Em + Ef, rel=2e-3)
        # across the cords: pull along y; x (the cord) contracts and the slack cord carries nothing
        lx = brentq(lambda q: _stress(m, np.diag([q, l, q]))[0], 0.5, 1.0 + 1e-12, xtol=1e-14)
        s = _stress(m, np.diag([lx, l, lx]))
        s_nh = _stress(neo_hookean_c10(0.503e6, 0.04e-6, 1100.0), np.diag([lx, l, lx]))
        assert s[1] == pytest.approx(s_nh[1], rel=1e-12)
        if l == 1.001:
            assert s[1] / (l - 1) == pytest.approx(9 * K * mu / (3 * K + mu), rel=2e-3)
    # cords that keep their stiffness in compression stiffen the cross direction (Poisson)
    mc = _cord_mat(Ef, comp=1.0)
    lc = brentq(lambda q: _stress(mc, np.diag([q, 1.05, q]))[0], 0.5, 1.0 + 1e-12, xtol=1e-14)
    lx = brentq(lambda q: _stress(m, np.diag([q, 1.05, q]))[0], 0.5, 1.0 + 1e-12, xtol=1e-14)
    assert lx < lc < 1.0                                  # the stiff cord contracts less
    assert _stress(mc, np.diag([lc, 1.05, lc]))[1] > 1.01 * _stress(m, np.diag([lx, 1.05, lx]))[1]


def test_cord_material_objective_energy_consistent_and_wave_modulus():
    from solver.fe.material import KIND_CORD_NH, wave_modulus
    rng = np.random.default_rng(3)
    a1, a2 = np.array([0.6, 0.8, 0.0]), np.array([0.6, -0.8, 0.0])
    m = _cord_mat(300e6, a1, comp=0.2, ef2=200e6, a2=a2)
    assert int(m.props[0]) == KIND_CORD_NH and m.kind == "neo_hookean_cords"
    mu, K = 2 * 0.503e6, 2 / 0.04e-6
    assert float(wave_modulus(m.props)) == pytest.approx(K + 4 * mu / 3 + 500e6, rel=1e-12)
    # objectivity: sigma(Q F) = Q sigma(F) Q^T for a rotation Q
    F = np.eye(3) + 0.15 * rng.standard_normal((3, 3))
    q, _ = np.linalg.qr(rng.standard_normal((3, 3)))
    Q = q * np.sign(np.linalg.det(q))
    assert np.allclose(_full(_stress(m, Q @ F)), Q @ _full(_stress(m, F)) @ Q.T, atol=1e-6 * 300e6 * 0.15)

    # energy: the stress power J sigma : D along a path F(s) = I + s H equals the strain energy
    # W = C10 (I1bar - 3) + (J - 1)^2 / D1 + sum E_f / 2 (lam - 1)^2 (E_f scaled in compression)
    def W(F):
        J = np.linalg.det(F)
        w = 0.503e6 * (J ** (-2 / 3) * np.trace(F @ F.T) - 3) + (J - 1) ** 2 / 0.04e-6
        for ef, a in ((300e6, a1), (200e6, a2)):
            lam = np.linalg.norm(F @ a)
            w += 0.5 * ef * (1.0 if lam >= 1 else 0.2) * (lam - 1) ** 2
        return w
    H = np.array([[0.12, 0.05, 0.0], [-0.03, -0.1, 0.02], [0.0, 0.04, 0.05]])
    n, work = 4000, 0.0
    for k in range(n):
        Fa, Fb = np.eye(3) + H * k / n, np.eye(3) + H * (k + 1) / n
        Fm = 0.5 * (Fa + Fb)
        L = (Fb - Fa) @ np.linalg.inv(Fm)
        work += np.linalg.det(Fm) * np.sum(_full(_stress(m, Fm)) * 0.5 * (L + L.T))
    assert work == pytest.approx(W(np.eye(3) + H), rel=1e-5)


@pytest.mark.parametrize("kw, field", [
    (dict(comp=1.5), "compression"),
    (dict(a=(0.0, 0.0, 0.0)), "cords[0].direction"),
    (dict(ef=float("nan")), "cords[0].E_f"),
    (dict(ef=-1.0), "cords[0].E_f"),
])
def test_cord_material_bad_input(kw, field):
    with pytest.raises(KimaValueError, match=field.replace("[", r"\[").replace("]", r"\]")):
        _cord_mat(**kw)


def test_3d_mesh_carcass_layers_and_cord_directions():
    """Two carcass element layers with Table 5.4's plies: belts on the crown's outer carcass layer,
    cords tangent to the wall at +-alpha to the circumference, the plies' E A_R / S conserved."""
    geo = TireGeometry()
    tm = tire_mesh("3d", geometry=geo, n_path=6, d_theta_fine=math.radians(10), d_theta_coarse=math.radians(30))
    m = tm.mesh
    assert np.all(m.volumes() > 0)
    cord = np.flatnonzero(m.elem_mat >= 5)
    assert cord.size == 2 * m.n_elements // 3                 # 2 of the 3 layers through the wall
    k_car, k_belt = 550e6 * 0.385e-6 / 1.27e-3, 4950e6 * 0.332e-6 / 1.27e-3     # seed Table 5.4, one ply
    crown_sum = 0.0
    for e in cord:
        mat = tm.materials[m.elem_mat[e]]
        x = m.X[m.conn[e]]
        ec = (x[1] - x[0]) + (x[2] - x[3])                       # circumferential (i) edges
        em = (x[3] - x[0]) + (x[2] - x[1])                       # meridional (j) edges
        ec, em = ec / np.linalg.norm(ec), em / np.linalg.norm(em)
        nrm = np.cross(ec, em)
        nrm /= np.linalg.norm(nrm)
        a1, a2 = mat.props[7:10], mat.props[11:14]
        alpha = math.radians(40.0 if mat.name.startswith("belt") else 50.0)
        for a in (a1, a2):
            assert abs(a @ nrm) < 0.03                          # in the wall's plane
            assert a @ ec == pytest.approx(math.cos(alpha), abs=0.03)
        assert a1 @ em == pytest.approx(-(a2 @ em), abs=1e-9)   # the crossed pair
        if e in (0, 1):                                          # the column at the bottom, crown centre
            crown_sum += (mat.props[6] + mat.props[10]) * 0.5 * geo.carcass_thickness
    assert crown_sum == pytest.approx((4 * k_car + 2 * k_belt) * TireSpec().cord_factor(0.0), rel=1e-9)


def test_3d_plate_test_coarse_conservation_growth_and_contact():
    """A coarse quarter of the 3-D cord tire on the plate: the rim carries the plate's load, the
    energy balances, the inflated crown grows, the deflection grows with the load, and the load
    over the contact area is of the order of the pressure or more (docs/fe_tire.md)."""
    p = 500e3
    res = plate_test(p, kind="3d", travel=0.02, t_load=0.15, mass_scaling_dt=MASS_SCALING_3D,
                     mesh_options=dict(n_path=5, d_theta_fine=math.radians(8), d_theta_coarse=math.radians(30)))
    ok = res.load_N > 3e3
    assert ok.sum() > 20
    # statics at the end of the half-cosine ramp (plate at rest): the rim carries the plate's load;
    # while the plate moves, the mass-scaled tire's inertia and mass damping make the rim lag
    assert res.rim_load_N[-1] == pytest.approx(res.load_N[-1], rel=0.03)
    assert np.max(np.abs(res.rim_load_N[ok] - res.load_N[ok])) < 0.15 * res.load_N.max()
    assert res.energies["balance_error"] < 1e-3
    assert res.inflation_growth_m > 0.0
    d = [res.deflection_at(F) for F in (3e3, 6e3, 9e3)]
    assert d[0] < d[1] < d[2]
    q = res.load_N[ok] / res.contact_area_m2[ok]
    assert 0.5 * p < float(np.median(q)) < 4.0 * p


@pytest.fixture(scope="module")
def tire3d_runs():
    return {p: plate_test(p, kind="3d", mass_scaling_dt=MASS_SCALING_3D) for p in (500e3, 700e3)}


def test_3d_tire_follows_seed_table_5_10(tire3d_runs):
    """The calibrated 3-D tire (default mesh and TireSpec) against the seed's load-deflection laws
    (Table 5.10, eqs. 5.16/5.17) on the rigid plate: within 5 % from 20 to 40 kN at both pressures;
    the rim carries the load and the energy balances."""
    for p, res in tire3d_runs.items():
        for F, d, s, err in res.compare_seed([20e3, 25e3, 30e3, 35e3, 40e3]):
            assert abs(err) <= 0.05, (p, F, d, s)
        # statics at the end of the ramp (plate at rest); during it the mass-scaled tire's inertia and
        # mass damping make the rim lag the plate by a few kN (docs/fe_tire.md)
        assert res.rim_load_N[-1] == pytest.approx(res.load_N[-1], rel=0.02)
        ok = res.load_N > 5e3
        assert np.max(np.abs(res.rim_load_N[ok] - res.load_N[ok])) < 0.05 * res.load_N.max()
        assert res.energies["balance_error"] < 1e-3
    for F in (20e3, 30e3, 40e3):
        assert tire3d_runs[700e3].deflection_at(F) < tire3d_runs[500e3].deflection_at(F)


def test_cord_material_strain_path_needs_the_deformation_gradient():
    from solver.fe.material import run_strain_path
    with pytest.raises(KimaValueError, match="F_path"):
        run_strain_path(_cord_mat(), np.zeros((3, 6)))
    F = np.array([np.diag([1.0 + 0.01 * k, 1.0, 1.0]) for k in (1, 2, 3)])
    sig, _ = run_strain_path(_cord_mat(), np.zeros((3, 6)), F_path=F)
    assert np.all(np.diff(sig[:, 0]) > 0.0)
