"""Deformable-deformable contact (solver/fe/contact.py ``SurfaceContact``) and its use with
the reduced tire on FE soil.

Every check has an independent reference: the uniaxial-strain closed form of two elastic
layers in series (with the penalty's own compliance), Coulomb's law ``F_t = mu N`` and its
dissipation ``mu N s``, Newton's third law (the contact forces sum to zero), the engine's
energy balance and the symmetry of a centred punch.
"""

import math

import numpy as np
import pytest

from solver.errors import KimaValueError
from solver.fe.contact import SC_FACE, SC_FN, SurfaceContact, project_quad, surface_search
from solver.fe.explicit import ExplicitSettings, FEModel, run
from solver.fe.material import linear_elastic, wave_modulus
from solver.fe.mesh import Mesh, box_mesh


def stack(lower, upper):
    """One mesh of two blocks (materials 0 and 1), node sets prefixed ``lo_`` / ``up_``."""
    n = lower.n_nodes
    em = np.concatenate([np.zeros(lower.n_elements, np.int64), np.ones(upper.n_elements, np.int64)])
    m = Mesh(np.vstack([lower.X, upper.X]), np.vstack([lower.conn, upper.conn + n]), em)
    for pre, blk, off in (("lo_", lower, 0), ("up_", upper, n)):
        for k, v in blk.node_sets.items():
            if k != "all":
                m.add_node_set(pre + k, v + off)
    return m


def _half_cos_velocity(total, T):
    """Velocity [m/s] of a half-cosine-in-velocity ramp that travels ``total`` [m] in ``T`` [s]."""
    return lambda t: total / T * (1.0 - math.cos(2.0 * math.pi * t / T)) if t < T else 0.0


MAT_LO = linear_elastic(10e6, 0.3, 1000.0)
MAT_UP = linear_elastic(20e6, 0.3, 1000.0)


def test_projection_and_bucket_search_against_brute_force():
    rng = np.random.default_rng(1)
    blk = box_mesh(np.linspace(0, 0.2, 9), np.linspace(0, 0.1, 5), np.linspace(-0.05, 0, 3))
    x = blk.X + 2e-3 * rng.standard_normal(blk.X.shape)       # a distorted surface
    faces = blk.surface_faces("zmax")
    pts = np.column_stack([rng.uniform(-0.02, 0.22, 300), rng.uniform(-0.02, 0.12, 300),
                           rng.uniform(-0.01, 0.01, 300)])
    X = np.vstack([x, pts])
    slaves = np.arange(x.shape[0], X.shape[0], dtype=np.int64)
    ptr = np.zeros(slaves.size + 1, np.int64)
    cand = np.zeros(20000, np.int64)
    margin = 0.004
    n = surface_search(X, slaves, faces, margin, ptr, cand, cand.size)
    assert n <= cand.size
    lo = X[faces].min(axis=1) - margin
    hi = X[faces].max(axis=1) + margin
    for j, s in enumerate(slaves):
        brute = np.flatnonzero(np.all((X[s] >= lo) & (X[s] <= hi), axis=1))
        assert sorted(cand[ptr[j]:ptr[j + 1]].tolist()) == brute.tolist()
    # projection: the closest point satisfies orthogonality, the gap is the signed distance
    for j in range(0, 300, 7):
        s = slaves[j]
        for f in cand[ptr[j]:ptr[j + 1]]:
            r, sp, g, n0, n1, n2 = project_quad(X, faces[f], X[s])
            if max(abs(r), abs(sp)) > 1.0:
                continue
            N = 0.25 * np.array([(1 - r) * (1 - sp), (1 + r) * (1 - sp), (1 + r) * (1 + sp), (1 - r) * (1 + sp)])
            xc = N @ X[faces[f]]
            e = X[s] - xc
            nrm = np.array([n0, n1, n2])
            assert abs(np.linalg.norm(e) - abs(g)) < 1e-9
            assert abs(np.linalg.norm(np.cross(e, nrm))) < 1e-9      # e along the normal
            assert nrm[2] > 0.9                                    # the top face's outward normal


MAT_STIFF = linear_elastic(320e6, 0.3, 1000.0)       # the upper layer's step is 6.6x the lower's smaller


def _layers_model(D, T, factor, pf=0.1, up=MAT_STIFF):
    """The two pressed layers with the upper (stiff) one as the subcycled tail (factor None: one step)."""
    lo = box_mesh(np.linspace(0, 0.1, 5), np.linspace(0, 0.1, 5), np.linspace(-0.1, 0, 5))
    upm = box_mesh(np.linspace(0, 0.1, 6), np.linspace(0, 0.1, 6), np.linspace(0, 0.05, 3))
    m = stack(lo, upm)
    model = FEModel(m, [MAT_LO, up])
    model.fix("lo_zmin", "z")
    for s in ("lo_xmin", "lo_xmax", "up_xmin", "up_xmax"):
        model.roller(s, "x")
    for s in ("lo_ymin", "lo_ymax", "up_ymin", "up_ymax"):
        model.roller(s, "y")
    model.prescribe_velocity("up_zmax", "z", _half_cos_velocity(-D, T), name="top")
    c = SurfaceContact.from_model(model, "lo_zmax", "up_zmin", name="ss", penalty_factor=pf)
    model.add_provider(c)
    if factor is not None:
        model.subcycle(lo.n_nodes, lo.n_elements, factor, [c])
    return m, model, c


def _pressed_layers(D, T=0.05):
    m, model, c = _layers_model(D, T, None, pf=1.0, up=MAT_UP)
    r = run(model, ExplicitSettings(t_end=1.5 * T, rayleigh_alpha=200.0, progress=False, output_dir=None))
    return m, c, r


def test_two_elastic_layers_in_uniaxial_strain_against_the_closed_form():
    """Two non-matching elastic layers pressed together between frictionless walls: the stress
    is uniform, ``p = delta / (h1/M1 + h2/M2 + 1/k)`` with ``k`` the two passes' penalty per
    unit area, ``2 min(M1/h1e, M2/h2e)``; the penetration is ``p / k`` (the penalty estimate)."""
    D = 1e-3
    m, c, r = _pressed_layers(D)
    M1 = float(wave_modulus(MAT_LO.props))
    M2 = float(wave_modulus(MAT_UP.props))
    kA = 2.0 * min(M1 / 0.025, M2 / 0.02)
    p = D / (0.1 / M1 + 0.05 / M2 + 1.0 / kA)
    F = -r.history["top_RF_z_N"][-1]
    assert F == pytest.approx(p * 0.01, rel=0.01)
    assert abs(F / (D / (0.1 / M1 + 0.05 / M2) * 0.01) - 1.0) > 0.05      # the penalty's compliance shows
    assert c.max_penetration == pytest.approx(p / kA, rel=0.1)           # no penetration beyond the estimate
    assert -c.force[2] == pytest.approx(F, rel=0.01)                     # the contact carries the load
    e = r.energies
    assert e["balance_error"] < 1e-3
    # the contact's own identity: the work of its forces on the nodes went into its springs
    assert abs(e["ss_work"] + e["ss_friction"] + e["ss_elastic"]) < 1e-3 * e["ss_elastic"]
    assert e["ss_elastic"] == pytest.approx(0.5 * F * p / kA * 0.01 / 0.01, rel=0.03)
    # Newton's third law: the forces of one evaluation sum to zero
    x = m.X + r.u
    f = np.zeros_like(x)
    c.apply(c.t + 1e-6, 1e-6, x, r.v, f)
    assert np.abs(f.sum(axis=0)).max() < 1e-9 * np.abs(f).sum()
    assert np.abs(f).sum() > 0.5 * F


def test_a_penalty_floor_sets_the_penetration_of_two_pressed_layers_by_the_closed_form():
    """The layers of the closed-form test above with a floor F on the penalty's layer stiffness
    at the stiffer layer's ``M / h``: the two passes' penalty per unit area becomes ``2 F``, the
    stress ``p = delta / (h1/M1 + h2/M2 + 1/(2F))`` and the penetration ``p / (2F)``."""
    D, T = 1e-3, 0.05
    M1 = float(wave_modulus(MAT_LO.props))
    M2 = float(wave_modulus(MAT_UP.props))
    floor = max(M1 / 0.025, M2 / 0.02)            # the stiffer layer's: 2.5 x the softer's
    m, model, c = _layers_model(D, T, None, pf=1.0, up=MAT_UP)
    soft = [(p.kslave.copy(), p.kface.copy()) for p in c.passes]
    c.set_penalty_floor(floor)
    for p, (ks, kf) in zip(c.passes, soft):
        assert np.all(p.kslave[:, 1] == np.maximum(ks[:, 1], floor)) and np.all(p.kface[:, 0] == np.maximum(kf[:, 0], floor))
        assert np.array_equal(p.kslave[:, 0], ks[:, 0]) and np.array_equal(p.kface[:, 1], kf[:, 1])
    r = run(model, ExplicitSettings(t_end=1.5 * T, rayleigh_alpha=200.0, progress=False, output_dir=None))
    kA = 2.0 * floor
    p = D / (0.1 / M1 + 0.05 / M2 + 1.0 / kA)
    F = -r.history["top_RF_z_N"][-1]
    assert F == pytest.approx(p * 0.01, rel=0.01)
    assert c.max_penetration == pytest.approx(p / kA, rel=0.1)
    kA0 = 2.0 * min(M1 / 0.025, M2 / 0.02)                                  # without the floor (test above)
    assert c.max_penetration < 0.5 * (D / (0.1 / M1 + 0.05 / M2 + 1.0 / kA0)) / kA0
    e = r.energies
    assert abs(e["ss_work"] + e["ss_friction"] + e["ss_elastic"]) < 1e-3 * e["ss_elastic"]
    # back to no floor: the layers' own arrays, bit for bit
    c.set_penalty_floor(0.0)
    for p, (ks, kf) in zip(c.passes, soft):
        assert np.array_equal(p.kslave, ks) and np.array_equal(p.kface, kf)
    for bad in (-1.0, float("nan")):
        with pytest.raises(KimaValueError) as ei:
            c.set_penalty_floor(bad)
        assert ei.value.field == "penalty_floor"


def test_stable_penalty_floor_is_the_largest_the_step_accepts():
    """``stable_penalty_floor``: at the floor the worst spring ratio is within the allowed one
    (the larger of the ratio without a floor and the target share of the central-difference
    limit) and 1 % more floor exceeds it; the contact's own floor is left unchanged."""
    m, model, c = _layers_model(1e-3, 0.05, None, pf=1.0, up=MAT_UP)
    mass = c.mass
    safety = 0.9
    lo = box_mesh(np.linspace(0, 0.1, 5), np.linspace(0, 0.1, 5), np.linspace(-0.1, 0, 5))
    dt = safety * 0.025 / math.sqrt(float(wave_modulus(MAT_LO.props)) / 1000.0)   # the lower layer's stable step
    node_dt = np.full(m.n_nodes, dt)
    node_dt[lo.n_nodes:] *= 0.5                                                   # the upper part on half steps
    lim = 4.0 * (1.0 - safety ** 2)
    for target in (0.5, 0.9):
        r0 = c.check_stability(safety, 1.0, mass=mass, node_dt=node_dt, limit=1e300)[0]
        allowed = max(r0, target * lim)
        floor = c.stable_penalty_floor(mass, node_dt, safety, target)
        assert c.penalty_floor == 0.0
        c.set_penalty_floor(floor)
        assert c.check_stability(safety, 1.0, mass=mass, node_dt=node_dt, limit=1e300)[0] <= allowed
        c.set_penalty_floor(1.01 * floor)
        assert c.check_stability(safety, 1.0, mass=mass, node_dt=node_dt, limit=1e300)[0] > allowed
        c.set_penalty_floor(0.0)
    with pytest.raises(KimaValueError) as ei:
        c.stable_penalty_floor(mass, node_dt, safety, 1.5)
    assert ei.value.field == "target"
    with pytest.raises(KimaValueError) as ei:                 # massless surfaces: no floor is limited
        c.stable_penalty_floor(np.zeros_like(mass), node_dt, safety)
    assert ei.value.field == "mass"


def test_centred_punch_pressure_patch_is_symmetric():
    lo = box_mesh(np.linspace(-0.1, 0.1, 9), np.linspace(-0.1, 0.1, 9), np.linspace(-0.08, 0, 5))
    up = box_mesh(np.linspace(-0.04, 0.04, 5), np.linspace(-0.04, 0.04, 5), np.linspace(0, 0.04, 3))
    m = stack(lo, up)
    model = FEModel(m, [MAT_LO, MAT_UP])
    model.fix("lo_zmin", "xyz")
    model.prescribe_velocity("up_zmax", "z", _half_cos_velocity(-0.8e-3, 0.04), name="top")
    model.prescribe_velocity("up_zmax", "xy", 0.0)
    c = SurfaceContact.from_model(model, "lo_zmax", "up_zmin", name="ss")
    model.add_provider(c)
    r = run(model, ExplicitSettings(t_end=0.06, rayleigh_alpha=200.0, progress=False, output_dir=None))
    x = m.X
    for p in c.passes:
        on = p.out[:, SC_FACE] >= 0
        fn = np.where(on, p.out[:, SC_FN], 0.0)
        key = {tuple(np.round(x[s, :2], 6)): f for s, f in zip(p.slaves, fn)}
        assert max(key.values()) > 0.0
        scale = max(key.values())
        for (a, b), f in key.items():
            for mirror in ((-a, b), (a, -b), (b, a)):
                assert abs(key[tuple(np.round(mirror, 6) + 0.0)] - f) < 1e-4 * scale     # round-off of the projections
    # the load is carried at the punch: the patch lies under the upper block
    F = -r.history["top_RF_z_N"][-1]
    assert -c.force[2] == pytest.approx(F, rel=0.02)
    assert r.energies["balance_error"] < 2e-2


def test_block_sliding_on_block_coulomb_force_and_dissipation():
    """An elastic block pressed onto another and dragged along it: the tangential contact force
    is mu times the normal force and the friction dissipation is mu N s (s the slip); the
    model's energy balance with the friction booked closes."""
    mu, v = 0.6, 0.5
    lo = box_mesh(np.linspace(0, 0.2, 9), np.linspace(0, 0.1, 5), np.linspace(-0.05, 0, 3))
    up = box_mesh(np.linspace(0.04, 0.08, 5), np.linspace(0.03, 0.07, 5), np.linspace(0, 0.03, 3))
    m = stack(lo, up)
    model = FEModel(m, [MAT_LO, MAT_UP])
    model.fix("lo_zmin", "xyz")
    T1, T2, T3 = 0.02, 0.01, 0.06

    def vx(t):
        s = (t - T1) / T2
        return 0.0 if s < 0 else (v * 0.5 * (1 - math.cos(math.pi * s)) if s < 1 else v)

    model.prescribe_velocity("up_zmax", "z", _half_cos_velocity(-0.5e-3, T1), name="topz")
    model.prescribe_velocity("up_zmax", "x", vx, name="topx")
    model.prescribe_velocity("up_zmax", "y", 0.0)
    c = SurfaceContact.from_model(model, "lo_zmax", "up_zmin", name="ss", mu=mu)
    model.add_provider(c)
    r = run(model, ExplicitSettings(t_end=T1 + T2 + T3, progress=False, output_dir=None, history_interval=1e-3))
    h = r.history
    t = h["time_s"]
    sel = np.flatnonzero(t > T1 + T2 + 0.02)          # steady sliding at v
    Fn = h["ss_F_n_N"][sel]
    Fx = h["ss_F_x_N"][sel]            # force of the slider on the base: dragged forward
    assert Fn.mean() > 100.0
    assert Fx.mean() / Fn.mean() == pytest.approx(mu, rel=0.03)
    i0, i1 = sel[0], sel[-1]
    diss = h["ss_friction_J"][i1] - h["ss_friction_J"][i0]
    assert diss == pytest.approx(mu * np.trapezoid(h["ss_F_n_N"][i0:i1 + 1], t[i0:i1 + 1]) * v, rel=0.06)
    # the driven top does the work the friction dissipates (the elastic state is steady)
    wx = np.trapezoid(h["topx_RF_x_N"][i0:i1 + 1], t[i0:i1 + 1]) * v
    assert diss == pytest.approx(wx, rel=0.06)
    # Newton's third law with friction: one evaluation at the sliding state sums to zero
    x = m.X + r.u
    f = np.zeros_like(x)
    c.apply(c.t + 1e-6, 1e-6, x, r.v, f)
    assert abs(f[:, 0]).sum() > 0.5 * Fx.mean()
    assert np.abs(f.sum(axis=0)).max() < 1e-9 * np.abs(f).sum()
    e = r.energies
    assert e["balance_error"] < 2e-2
    w_other = e["external_work"] - e["ss_work"]       # the BCs' work
    booked = e["internal"] + e["kinetic"] + e["viscous"] + e["ss_friction"] + e["ss_elastic"]
    assert abs(w_other - booked) < 0.02 * w_other
    assert e["ss_friction"] > 0.9 * w_other


def test_bad_input_is_refused_naming_the_field():
    blk = box_mesh(np.linspace(0, 1, 3), np.linspace(0, 1, 3), np.linspace(0, 1, 3))
    top, bot = blk.node_sets["zmax"], blk.node_sets["zmin"]
    cases = [(dict(mu=-0.1), "mu"), (dict(mu=math.nan), "mu"), (dict(penalty_factor=0.0), "penalty_factor"),
             (dict(search_every=0), "search_every"), (dict(wave_modulus=-1.0), "wave_modulus"),
             (dict(surface_b=top), "surface"), (dict(surface_b=[0]), "surface"), (dict(margin=math.inf), "margin")]
    for kw, fld in cases:
        args = dict(X=blk.X, conn=blk.conn, surface_a=top, surface_b=bot, wave_modulus=1e6)
        args.update(kw)
        with pytest.raises(KimaValueError) as ei:
            SurfaceContact(**args)
        assert ei.value.field == fld
    c = SurfaceContact(blk.X, blk.conn, top, bot, 1e6)
    with pytest.raises(KimaValueError) as ei:
        c.check_stability(1e-4, 1e-3)
    assert ei.value.field == "mass"


# ---- the reduced tire on FE soil ------------------------------------------------------------------


def test_outer_surface_of_the_tire_holds_the_tread_and_no_cavity_or_rim_node():
    from solver.fe.tire import tire_mesh
    from solver.fe.tiresoil import outer_surface
    tm = tire_mesh("3d")
    outer = outer_surface(tm)
    m = tm.mesh
    assert np.all(np.isin(m.node_sets["tread"], outer))
    assert not np.isin(m.node_sets["rim"], outer).any()
    # every outer node lies on the outside of the wall: farther from the axle than the cavity's
    # surface at the same meridian position is not simple to state; check instead that no outer
    # node is a node of a pressurised face only (the inner layer)
    inner_only = np.setdiff1d(np.unique(tm.inner_faces), outer)
    assert inner_only.size > 0.5 * np.unique(tm.inner_faces).size


_SINKING = {}


def _coarse_sinking(floor):
    """The coarse 3-D static sinking of the tests below (10 kN, 500 kPa, chapter-5 soil, 50 mm soil
    elements), once per tread-soil penalty floor."""
    if floor not in _SINKING:
        from solver.fe.tire import TireSpec
        from solver.fe.tiresoil import static_sinking_3d
        # the smeared-cord tire (stable step 5.9e-6 s; the calibrated rebar tire's is 1.1e-6 s): with the
        # mass scaling to 2e-5 s its mass grows about 12-fold, so it settles within the hold
        _SINKING[floor] = static_sinking_3d(500e3, loads=(10e3,), soil="chapter5", soil_length=0.4, soil_width=0.3,
                                            soil_depth=0.2, h_soil=0.05, h_coarse=0.1, t_load=0.1, t_hold=0.1,
                                            spec=TireSpec(cords="smeared"), mass_scaling_dt=2e-5,
                                            tread_penalty_floor=floor)
    return _SINKING[floor]


def test_static_sinking_3d_the_contact_carries_the_load_and_the_energy_closes():
    """Coarse 3-D static sinking (quarter model): at the end of the hold the soil carries the rim
    load through the tread-soil contact, the soil sinks and the tire deflects, the engine's energy
    balance closes and the contact's own work went into its springs and friction."""
    r = _coarse_sinking(None)
    c = r.cycles[0]
    # over the hold (about one period of the mass-scaled tire rocking on the soil) the soil carries
    # the rim load on average
    assert c["load_N"] == pytest.approx(10e3, rel=0.05)
    assert 0.0 < c["sinkage_m"] < 0.05 and 0.0 < c["deflection_m"] < 0.05
    e = r.energies
    assert e["balance_error"] < 1e-2
    assert abs(e["tire_soil_work"] + e["tire_soil_friction"] + e["tire_soil_elastic"]) < 0.05 * e["tire_soil_elastic"]
    # the penalty takes the softer layer's stiffness: here the homogenised lug tread's (M/h about
    # 1.1e8 Pa/m against the soil's 1.2e9), so the intrusion is a third of this coarse run's sinkage
    # (with the earlier isotropic tread it was 4 %); it must stay the smaller part
    assert r.params["max_penetration_m"] < 0.5 * c["sinkage_m"]


def test_static_sinking_3d_with_the_stable_floor_keeps_tread_and_soil_apart():
    """The same static sinking with ``tread_penalty_floor="stable"``: the floor lifts the penalty
    above the soft tread foundation, the intrusion falls to a small part of what it was, the load
    is still carried, the engine's balance and the contact's energy identity close; a floor
    that is no stiffness is refused naming the field."""
    from solver.fe.tiresoil import static_sinking_3d
    a, b = _coarse_sinking(None), _coarse_sinking("stable")
    assert "tread_penalty_floor_Pa_m" not in a.params
    # the floor exceeds the softer layer (the tread foundation's M/h about 1.1e8 Pa/m)
    assert b.params["tread_penalty_floor_Pa_m"] > 1e9
    assert b.params["max_penetration_m"] < 0.25 * a.params["max_penetration_m"]
    assert b.cycles[0]["load_N"] == pytest.approx(10e3, rel=0.05)
    assert b.energies["balance_error"] < 1e-2
    assert b.params["tread_contact_energy_error"] < 0.02
    for bad in ("soft", float("nan"), -1.0):
        with pytest.raises(KimaValueError) as e:
            static_sinking_3d(500e3, loads=(10e3,), soil="chapter5", h_soil=0.05, tread_penalty_floor=bad)
        assert e.value.field == "tread_penalty_floor"
    with pytest.raises(KimaValueError) as e:          # engine settings reach the engine's own check
        static_sinking_3d(500e3, loads=(10e3,), soil="chapter5", h_soil=0.05, hourglass_tangent=2.0)
    assert e.value.field == "hourglass_tangent"


def test_roll_refuses_a_deformable_tire_where_it_cannot_roll():
    from solver.fe.rolling import roll
    for kw in (dict(plane_strain=True), dict(plane_strain=False, lugs=True),
               dict(plane_strain=False, passes=2)):
        with pytest.raises(KimaValueError) as ei:
            roll(load=34e3, travel=0.1, deformable=True, progress=False, **kw)
        assert ei.value.field == "deformable"
    with pytest.raises(KimaValueError) as ei:          # a slip angle needs the whole tire on the full strip
        roll(load=34e3, travel=0.1, deformable=True, progress=False, plane_strain=False, slip_angle=0.1,
             full=False)
    assert ei.value.field == "full"


def test_rolling_tire_width_must_match_the_strip():
    """rolling_tire: the whole tire (no symmetry set) on the full strip, the half width (with its
    symmetry set) on the half strip, a mismatch refused naming ``full``."""
    from solver.fe.rolling import _soil, rolling_mesh
    from solver.fe.tiresoil import rolling_tire
    mat = _soil("chapter5", "file")
    half = rolling_mesh(0.05, False, "tiny", full=False)
    full = rolling_mesh(0.05, False, "tiny", full=True)
    a = rolling_tire(half, mat, 500e3, gap=0.01)
    b = rolling_tire(full, mat, 500e3, gap=0.01, full=True)
    assert "tire_sym_y" in a.mesh.node_sets and "tire_sym_y" not in b.mesh.node_sets
    assert a.tm.factor == 2.0 and b.tm.factor == 1.0
    assert b.tm.mesh.n_elements == 2 * a.tm.mesh.n_elements
    yb = b.tm.mesh.X[:, 1]
    assert np.isclose(yb.min(), -yb.max())            # the mirror of the half section
    for m, f in ((half, True), (full, False)):
        with pytest.raises(KimaValueError) as ei:
            rolling_tire(m, mat, 500e3, gap=0.01, full=f)
        assert ei.value.field == "full"


def test_deformable_tire_at_a_slip_angle_mirrors_and_the_whole_tire_is_twice_the_half():
    """The calibrated deformable tire on the chapter-5 soil, 20 kN, 500 kPa, a centimetre after
    the ramps (tiny mesh; not a steady state): the whole tire on the full strip at slip angle 0
    carries the same load, sinkage and Fx as the half tire with its symmetry plane (within 1 % of
    the load, 3 % of the sinkage), with no lateral force; at -alpha it is the mirror image of
    +alpha (Fy and Mz change sign, Fx, Fz and the sinkage do not), and the lateral force opposes
    the lateral slip (docs/design.md section 2: alpha > 0 gives Fy < 0)."""
    from solver.fe.rolling import roll
    kw = dict(soil="chapter5", load=20e3, slip=0.0, plane_strain=False, deformable=True, inflation=500e3,
              mesh="tiny", travel=0.01, load_time=0.15, ramp_time=0.1, mass_scaling_dt=2.2e-4, subcycle="auto",
              tire_dt=1e-5, progress=False, window=0.01)
    half = roll(**kw).steady
    whole = roll(full=True, **kw).steady
    for k in ("Fx_N", "Fz_N"):
        assert abs(whole[k] - half[k]) <= 0.01 * 20e3, (k, whole[k], half[k])
    assert abs(whole["sinkage_m"] - half["sinkage_m"]) <= 0.03 * half["sinkage_m"]
    assert abs(whole["Fy_N"]) <= 1e-6 * 20e3 and abs(whole["Mz_Nm"]) <= 1e-6 * 20e3
    a = roll(slip_angle=math.radians(8.0), **kw)
    b = roll(slip_angle=math.radians(-8.0), **kw)
    sa, sb = a.steady, b.steady
    assert a.params["full_strip"] and a.params["tire_model"] == "deformable"
    assert sa["Fy_N"] < -0.05 * 20e3 < 0.05 * 20e3 < sb["Fy_N"]
    for k, sign in (("Fy_N", -1), ("Mz_Nm", -1), ("Fx_N", 1), ("Fz_N", 1), ("My_Nm", 1)):
        assert abs(sa[k] - sign * sb[k]) <= 1e-6 * 20e3 * (0.5 if k.endswith("Nm") else 1.0), k
    assert abs(sa["sinkage_m"] - sb["sinkage_m"]) <= 1e-9


def test_cli_refuses_bad_input(tmp_path, capsys):
    from solver.cli import main
    assert main(["fe", "tiresoil", "--sinking", "--inflation", "nan", "--out", str(tmp_path / "o")]) == 1
    assert "inflation" in capsys.readouterr().err
    assert main(["fe", "tiresoil", "--towed", "--travel", "-1", "--out", str(tmp_path / "o")]) == 1
    assert "travel" in capsys.readouterr().err
    assert main(["fe", "tiresoil", "--out", str(tmp_path / "o")]) == 1
    assert "--sinking" in capsys.readouterr().err
    assert main(["fe", "tiresoil", "--towed", "--subcycle", "many", "--out", str(tmp_path / "o")]) == 1
    assert "--subcycle" in capsys.readouterr().err
    assert main(["fe", "tiresoil", "--towed", "--tire-dt=-1e-5", "--out", str(tmp_path / "o")]) == 1
    assert "tire_dt" in capsys.readouterr().err
    assert main(["fe", "tiresoil", "--towed", "--mass-rescale-interval", "-3", "--out", str(tmp_path / "o")]) == 1
    assert "--mass-rescale-interval" in capsys.readouterr().err
    assert main(["fe", "tiresoil", "--towed", "--mass-scale-max", "nan", "--out", str(tmp_path / "o")]) == 1
    assert "--mass-scale-max" in capsys.readouterr().err
    assert main(["fe", "tiresoil", "--towed", "--tire-d-theta", "-4", "--out", str(tmp_path / "o")]) == 1
    assert "--tire-d-theta" in capsys.readouterr().err
    for bad in (["--tire-fine-ahead", "wide"], ["--tire-fine-ahead", "140"],       # the mesh's limit: 133 deg
                ["--tire-fine-ahead", "travel", "--travel", "1.5"],                # 1.5 m turns the tire 171 deg
                ["--tire-fine-ahead", "20", "--tire-d-theta", "4"]):
        assert main(["fe", "tiresoil", "--towed", *bad, "--out", str(tmp_path / "o")]) == 1
        assert "--tire-fine-ahead" in capsys.readouterr().err
    for bad in (["--tread-penalty-floor", "stiff"], ["--tread-penalty-floor=-1e9"], ["--tread-penalty-floor", "nan"],
                ["--tread-penalty-floor", "stable", "--subcycle", "none"]):
        assert main(["fe", "tiresoil", "--towed", *bad, "--out", str(tmp_path / "o")]) == 1
        assert "--tread-penalty-floor" in capsys.readouterr().err
    for bad in (["--sinking-h-soil", "0"], ["--sinking-h-soil", "nan"], ["--sinking-h-soil", "0.1"]):
        assert main(["fe", "tiresoil", "--sinking", *bad, "--out", str(tmp_path / "o")]) == 1
        assert "--sinking-h-soil" in capsys.readouterr().err
    for bad in ("0", "1.5", "nan"):
        for run_ in ("--sinking", "--towed"):
            assert main(["fe", "tiresoil", run_, "--hourglass-tangent", bad, "--out", str(tmp_path / "o")]) == 1
            assert "--hourglass-tangent" in capsys.readouterr().err
    assert main(["fe", "tiresoil", "--sinking", "--tread-penalty-floor", "stiff", "--out", str(tmp_path / "o")]) == 1
    assert "--tread-penalty-floor" in capsys.readouterr().err
    assert main(["fe", "tiresoil", "--towed", "--soil-fe", str(tmp_path / "missing.toml"), "--out", str(tmp_path / "o")]) == 1
    assert "missing.toml" in capsys.readouterr().err
    assert not (tmp_path / "o").exists() or not any((tmp_path / "o").iterdir())       # nothing ran


# ---- subcycling (FEModel.subcycle; docs/fe_rolling.md "Subcycling the tire") ------------------------

def test_subcycling_factor_one_is_bit_identical_and_eight_substeps_follow_the_closed_form():
    """Factor 1 reproduces the one-step run bit for bit; 8 substeps of the stiff upper layer (the
    lower layer's step 6.6x the upper's) give the uniaxial-strain closed form of the pressed layers
    (load held for two ramp times, so an unstable interface would show) and the one-step force."""
    D, T, pf = 1e-3, 0.05, 0.1
    runs = {}
    for N in (None, 1, 8):
        m, model, c = _layers_model(D, T, N, pf)
        runs[N] = (c, run(model, ExplicitSettings(t_end=3 * T, progress=False, output_dir=None)))
    r0, r1, r8 = runs[None][1], runs[1][1], runs[8][1]
    for a in ("u", "v", "sig", "state"):
        assert np.array_equal(getattr(r0, a), getattr(r1, a)), a
    assert np.array_equal(r0.history["top_RF_z_N"], r1.history["top_RF_z_N"])
    assert r1.substeps == r1.n_steps and r0.substeps == 0
    # 8 substeps: the main step is the lower layer's (6.6x), the upper takes 8 per step
    assert r8.n_steps < 0.2 * r0.n_steps and r8.substeps == 8 * r8.n_steps
    M1, M2 = float(wave_modulus(MAT_LO.props)), float(wave_modulus(MAT_STIFF.props))
    kA = 2.0 * pf * min(M1 / 0.025, M2 / 0.02)
    p = D / (0.1 / M1 + 0.05 / M2 + 1.0 / kA)
    F0, F8 = (-r.history["top_RF_z_N"][-1] for r in (r0, r8))
    assert F8 == pytest.approx(p * 0.01, rel=0.01)
    assert F8 == pytest.approx(F0, rel=1e-4)
    assert -runs[8][0].force[2] == pytest.approx(F8, rel=0.01)
    e = r8.energies
    assert e["balance_error"] < 1e-6
    # at rest after the ramp: no growing interface mode (measured 6e-8 of the internal energy; the
    # one-step run 3e-11; an unstable interface, e.g. penalty factor 0.2 here, reaches 1)
    assert r8.history["kinetic_J"][-40:].max() < 1e-6 * e["internal"]
    assert abs(e["ss_work"] + e["ss_friction"] + e["ss_elastic"]) < 1e-3 * e["ss_elastic"]


def test_subcycling_conserves_momentum_in_a_free_collision():
    """Two free elastic blocks (no supports, no gravity, frictionless contact): the upper, stiff one
    hits the lower at 0.5 m/s and bounces off. Subcycled (4 substeps) at a constant main step the
    total momentum is the same before and after to round-off, and the outgoing velocities are the
    one-step run's."""
    out = {}
    for N in (None, 4):
        lo = box_mesh(np.linspace(0, 0.1, 3), np.linspace(0, 0.1, 3), np.linspace(-0.1, 0, 3))
        up = box_mesh(np.linspace(0.02, 0.08, 3), np.linspace(0.02, 0.08, 3), np.linspace(0.001, 0.041, 3))
        m = stack(lo, up)
        model = FEModel(m, [MAT_LO, MAT_STIFF])
        c = SurfaceContact.from_model(model, "lo_zmax", "up_zmin", name="ss", penalty_factor=0.05, mu=0.0)
        model.add_provider(c)
        v0 = np.zeros((m.n_nodes, 3))
        v0[lo.n_nodes:, 2] = -0.5
        model.initial_velocity(v0)
        if N:
            model.subcycle(lo.n_nodes, lo.n_elements, N, [c])
        dt_max = 2e-5 if N else None          # the lower block's bound is 2.4e-5 s: a constant step
        s = ExplicitSettings(t_end=0.012, progress=False, output_dir=None,
                             **({"dt_max": dt_max} if dt_max else {}))
        r = run(model, s)
        rho = np.array([MAT_LO.props[1], MAT_STIFF.props[1]])[m.elem_mat]
        mass = np.zeros(m.n_nodes)
        np.add.at(mass, m.conn, np.repeat((rho * m.volumes() / 8.0)[:, None], 8, axis=1))
        out[N] = (r, mass, lo.n_nodes, c)
    for N, (r, mass, n0, c) in out.items():
        P0 = -0.5 * mass[n0:].sum()
        P = float(np.sum(mass * r.v[:, 2]))
        assert c.n_contact == 0 and c.calls > 10          # the blocks have separated
        assert abs(P - P0) < 1e-10 * abs(P0), N
        assert r.energies["balance_error"] < 1e-3
    (ra, ma, n0, _), (rb, mb, _, _) = out[None], out[4]
    va = [float(np.sum(ma[sl] * ra.v[sl, 2]) / ma[sl].sum()) for sl in (slice(None, n0), slice(n0, None))]
    vb = [float(np.sum(mb[sl] * rb.v[sl, 2]) / mb[sl].sum()) for sl in (slice(None, n0), slice(n0, None))]
    assert va[0] < -0.1 and va[1] > -0.45           # momentum went into the lower block
    assert vb == pytest.approx(va, abs=0.02 * 0.5)


def test_subcycling_refuses_bad_input_naming_the_field():
    m, model, c = _layers_model(1e-3, 0.05, None)
    n0 = 25 * 5 // 5 * 5            # 5 x 5 x 5 lower nodes
    n0 = 125
    for kw, field in ((dict(node0=n0 - 1, elem0=64), "node0/elem0"), (dict(node0=n0, elem0=64, factor=2.5), "factor"),
                      (dict(node0=n0, elem0=64, factor=0), "factor"),
                      (dict(node0=n0, elem0=64, providers=[object()]), "providers"),
                      (dict(node0=n0, elem0=64, mass_scaling_dt=-1.0), "mass_scaling_dt")):
        args = dict(factor=2, providers=[c])
        args.update(kw)
        with pytest.raises(KimaValueError) as ei:
            model.subcycle(**args)
        assert ei.value.field == field
    from solver.fe.rolling import roll
    for kw, field in ((dict(tread_penalty_floor="stable"), "tread_penalty_floor"),
                      (dict(deformable=True, tread_penalty_floor="stable"), "tread_penalty_floor"),
                      (dict(deformable=True, subcycle="auto", tread_penalty_floor="stiff"), "tread_penalty_floor"),
                      (dict(deformable=True, subcycle="auto", tread_penalty_floor=-1e9), "tread_penalty_floor"),
                      (dict(deformable=True, subcycle="auto", tread_penalty_floor=float("nan")), "tread_penalty_floor"),
                      (dict(subcycle=4), "subcycle"), (dict(deformable=True, subcycle=0), "subcycle"),
                      (dict(deformable=True, subcycle=2.5), "subcycle"), (dict(deformable=True, tire_dt=1e-5), "tire_dt"),
                      (dict(deformable=True, subcycle="auto", tire_dt=float("nan")), "tire_dt")):
        with pytest.raises(KimaValueError) as ei:
            roll(load=34e3, travel=0.1, plane_strain=False, progress=False, **kw)
        assert ei.value.field == field


def test_rolling_tire_subcycled_once_is_the_one_step_path_bit_for_bit():
    """roll(deformable=True, subcycle=1, tire_dt=dt) is the present one-step path with
    mass_scaling_dt=dt (inflation, load ramp and a few millimetres of towing on the tiny mesh)."""
    from solver.fe.rolling import roll
    kw = dict(soil="test_field", load=34e3, slip=None, plane_strain=False, deformable=True, inflation=500e3,
              mesh="tiny", travel=0.004, load_time=0.03, ramp_time=0.01, progress=False, history_points=400,
              window=0.004)
    a = roll(mass_scaling_dt=1e-4, **kw)
    b = roll(mass_scaling_dt=1e-4, subcycle=1, tire_dt=1e-4, **kw)
    assert b.params["subcycle"] == 1 and b.params["substeps"] == b.params["n_steps"] == a.params["n_steps"]
    for k in ("Fx_N", "Fz_N", "My_Nm", "sinkage_m", "omega_rad_s", "x_m"):
        assert np.array_equal(a.history[k], b.history[k]), k
    assert np.abs(a.history["Fz_N"]).max() > 1e3            # the tire reached the soil and carries load


# ---- the fused substep providers (solver/fe/substep.py; docs/fe_rolling.md "Run times") ------------

def _set_fused(monkeypatch, on):
    from solver.fe.explicit import _Substepper
    from solver.fe.tire import RimTie
    for cls in (SurfaceContact, RimTie, _Substepper):
        monkeypatch.setattr(cls, "FUSED", on)


def test_pairwise_sum_is_numpys_sum_bit_for_bit():
    """The fused kernels' sums reproduce np.sum (NumPy's pairwise order) exactly, over the block
    boundaries (8, 128) and the halving above them, on data spanning ten decades."""
    from solver.fe.substep import pairwise_sum
    rng = np.random.default_rng(7)
    for n in (0, 1, 7, 8, 9, 127, 128, 129, 136, 255, 256, 1000, 3001, 40_003):
        a = rng.normal(size=n) * 10.0 ** rng.uniform(-5, 5, size=n)
        assert pairwise_sum(a, 0, n) == np.sum(a), n
        b = rng.normal(size=(n, 3))
        assert pairwise_sum(b.ravel(), 0, 3 * n) == np.sum(b), n       # np.sum of an (n, 3) array


def test_fused_rim_tie_is_the_numpy_tie_bit_for_bit(monkeypatch):
    """RimTie.apply through tie_forces equals the NumPy path: nodal forces, the rim's wrench, the
    stored energy and the rim work, over steps of a spinning, force-controlled rim."""
    from solver.fe.contact import Motion, RigidBody, Wheel
    from solver.fe.tire import RimTie
    rng = np.random.default_rng(3)
    X = rng.normal(size=(300, 3))
    nodes = np.sort(rng.choice(300, size=150, replace=False))
    out = {}
    for on in (False, True):
        monkeypatch.setattr(RimTie, "FUSED", on)
        body = RigidBody("rim", Wheel(0.5, 0.2), (0.1, 0.0, 0.6),
                         motion=Motion(velocity=(0.25, 0, 0, 0, 0.7, 0), free=("z",), mass=100.0,
                                       load=(0, 0, -1e3, 0, 0, 0)))
        tie = RimTie(body, nodes, X, np.linspace(1e6, 2e6, nodes.size))
        x = X.copy()
        f = np.zeros_like(X)
        rec = []
        for k in range(1, 30):
            x[nodes] += 1e-4 * np.sin(k + X[nodes])          # the tire moving under the rim
            tie.apply(k * 1e-4, 1e-4, x, np.zeros_like(x), f)
            rec.append(np.concatenate([body.force, [tie.elastic, tie.work], body.pose]))
        out[on] = (f, np.array(rec))
    assert np.array_equal(out[False][0], out[True][0])
    assert np.array_equal(out[False][1], out[True][1])
    assert np.abs(out[True][1][:, 2]).max() > 0.0                  # the springs carry load


def test_fused_surface_contact_is_the_numpy_contact_bit_for_bit(monkeypatch):
    """SurfaceContact.apply through surface_step equals the NumPy path (forces on both surfaces,
    friction, stored energy, work, the reported force and penetration), the tire pressed 30 mm
    into the tiny soil strip and towed; and its forces sum to zero (Newton's third law)."""
    from solver.fe.rolling import _soil, rolling_mesh
    from solver.fe.tire import tire_mesh
    from solver.fe.tiresoil import append_tire, tire_soil_contact
    msh = rolling_mesh(0.3, plane_strain=False, preset="tiny")
    tm = tire_mesh("3d", half_ring=False, half_width=True, inflation=500e3)
    ts = append_tire(msh, [_soil("test_field", "file")], tm, (0.0, 0.0, tm.geometry.outer_radius - 0.03))
    model = FEModel(ts.mesh, ts.materials)
    out = {}
    for on in (False, True):
        monkeypatch.setattr(SurfaceContact, "FUSED", on)
        surf = tire_soil_contact(model)
        x = ts.mesh.X.copy()
        v = np.zeros_like(x)
        v[ts.offset:, 0] = 0.25
        f = np.zeros_like(x)
        rec = []
        for k in range(40):
            x[ts.offset:, 0] += 0.25 * 1e-4
            surf.apply(k * 1e-4, 1e-4, x, v, f)
            e = surf.energy()
            rec.append([*surf.force, surf.normal_force, surf.max_penetration, surf.n_contact, *e.values()])
        out[on] = (f, np.array(rec), surf.searches)
    assert np.array_equal(out[False][0], out[True][0])
    assert np.array_equal(out[False][1], out[True][1])
    assert out[False][2] == out[True][2]
    f, rec, _ = out[True]
    assert rec[-1, 3] > 1e3 and rec[-1, 5] > 0                       # in contact, carrying load
    assert np.abs(f.sum(axis=0)).max() < 1e-9 * np.abs(f).sum()


def _tiny_rolling_pair(monkeypatch, switch, **extra):
    """The subcycled deformable tire on the tiny mesh (inflation, load ramp, a few millimetres of
    towing; 4 substeps per soil step) run twice, ``switch(monkeypatch, on)`` before each (on = False,
    then True; it returns extra ``roll`` keywords); the two engine results."""
    import solver.fe.rolling as rolling
    runs = []
    real_run = rolling.run

    def capture(model, settings):
        res = real_run(model, settings)
        runs.append(res)
        return res

    monkeypatch.setattr(rolling, "run", capture)
    kw = dict(soil="test_field", load=34e3, slip=None, plane_strain=False, deformable=True, inflation=500e3,
              mesh="tiny", travel=0.003, load_time=0.02, ramp_time=0.01, progress=False, history_points=200,
              window=0.003, mass_scaling_dt=2.2e-4, subcycle=4, tire_dt=5.5e-5)
    kw.update(extra)
    for on in (False, True):
        rolling.roll(name=f"pair_{on}", **kw, **(switch(monkeypatch, on) or {}))
    a, b = runs
    assert a.substeps == b.substeps == 4 * a.n_steps > 0
    for k in ("u", "v", "sig", "state"):
        assert np.array_equal(getattr(a, k), getattr(b, k)), k
    assert set(a.history) == set(b.history)
    assert np.abs(a.history["wheel_F_z_N"]).max() > 1e3              # the tire carries load on the soil
    return a, b


def test_the_stable_tread_penalty_floor_stops_the_overlap_within_the_step_limits():
    """The tiny subcycled rolling model loaded to 34 kN without and with
    ``tread_penalty_floor="stable"``: the floor lifts the penalty above the tread foundation's
    soft layer, so the largest tread-soil penetration falls well below the one without it,
    while the spring ratios of both steps stay within what the run without a floor already has
    (or half the central-difference limit) and the contact's energy identity holds."""
    from solver.fe.rolling import roll
    from solver.fe.tiresoil import STABLE_FLOOR_TARGET
    kw = dict(soil="test_field", load=34e3, slip=None, plane_strain=False, deformable=True, inflation=500e3,
              mesh="tiny", travel=0.003, load_time=0.02, ramp_time=0.01, progress=False, history_points=200,
              window=0.003, mass_scaling_dt=2.2e-4, subcycle=4, tire_dt=5.5e-5)
    a = roll(name="soft", **kw).params
    b = roll(name="floor", tread_penalty_floor="stable", **kw).params
    assert a["tread_penalty_floor_Pa_m"] == 0.0 < b["tread_penalty_floor_Pa_m"]
    assert b["tread_penetration_max_m"] < 0.25 * a["tread_penetration_max_m"]
    lim = 4.0 * (1.0 - 0.9 ** 2)
    for k in ("tire_penalty_ratio", "soil_penalty_ratio"):
        assert b[k] <= max(a[k], STABLE_FLOOR_TARGET * lim) * (1.0 + 1e-9), k
    assert max(a["tread_contact_energy_error"], b["tread_contact_energy_error"]) < 0.02


def test_fused_substeps_are_the_numpy_substeps_bit_for_bit_on_the_tiny_rolling_model(monkeypatch):
    """The tiny subcycled rolling model run with the fused substep path and with the NumPy path:
    displacements, velocities, stresses, states and every history channel of the engine (forces,
    energies, the providers' columns) are identical; the energy balance closes as before."""
    a, b = _tiny_rolling_pair(monkeypatch, _set_fused)
    for k in a.history:
        assert np.array_equal(a.history[k], b.history[k], equal_nan=True), k
    assert b.energies["balance_error"] < 0.05


def test_overlapped_main_pass_is_the_sequential_step_bit_for_bit(monkeypatch):
    """``overlap=True`` (the soil's element pass on a second thread while the tire substeps) on the
    tiny subcycled rolling model, two numba threads: displacements, velocities, stresses, states and
    every history channel identical to the sequential step; refused without a subcycled tail."""
    import threading
    import numba
    from solver.fe.explicit import _Substepper
    workers = []
    real_pass = _Substepper._worker_pass

    def spy(self, dt):                  # the overlapped passes: on which thread they ran
        workers.append(threading.current_thread() is not threading.main_thread())
        return real_pass(self, dt)

    monkeypatch.setattr(_Substepper, "_worker_pass", spy)
    a, b = _tiny_rolling_pair(monkeypatch, lambda mp, on: dict(overlap=on), travel=0.002, window=0.002,
                              threads=min(2, numba.config.NUMBA_NUM_THREADS))
    # the sequential run used no worker; the overlapped one ran every step's soil pass on a second thread
    assert len(workers) == b.n_steps and all(workers)
    for k in a.history:
        if k in ("energy_stress_work_J", "energy_internal_J", "energy_balance_error"):
            # sums over the element pass's dynamically scheduled chunks: equal to round-off
            assert np.allclose(a.history[k], b.history[k], rtol=1e-9, atol=1e-9), k
        else:
            assert np.array_equal(a.history[k], b.history[k], equal_nan=True), k
    model = FEModel(box_mesh([0.0, 0.01], [0.0, 0.01], [0.0, 0.01]), [linear_elastic(1e7, 0.3, 1e3)])
    for bad, field in ((dict(overlap=True), "overlap"), (dict(overlap="yes"), "overlap")):
        with pytest.raises(KimaValueError) as ei:
            run(model, ExplicitSettings(t_end=1e-4, progress=False, **bad))
        assert ei.value.field == field


def test_rolling_tire_uniform_ring_has_one_circumferential_angle():
    # the rolling ring's default is fine only near the initial bottom; d_theta gives one angle all around
    import math
    from solver.fe.rolling import _soil, rolling_mesh
    from solver.fe.tiresoil import rolling_tire
    from solver.errors import KimaValueError
    msh = rolling_mesh(0.05, plane_strain=False, preset="tiny")
    mat = _soil("test_field", "file")
    tire_nodes = lambda ts: ts.mesh.X[ts.offset:] - np.asarray(ts.axle)        # noqa: E731
    for d_theta, expect_uniform in ((None, False), (math.radians(6.0), True)):
        ts = rolling_tire(msh, mat, 500e3, gap=0.003, d_theta=d_theta)
        x = tire_nodes(ts)
        th = np.unique(np.round(np.degrees(np.arctan2(x[:, 0], -x[:, 2])) % 360.0, 6))
        steps = np.diff(np.concatenate([th, [th[0] + 360.0]]))
        assert np.allclose(steps, steps[0]) == expect_uniform
        if expect_uniform:
            assert steps[0] == pytest.approx(6.0)
    with pytest.raises(KimaValueError) as e:
        rolling_tire(msh, mat, 500e3, gap=0.003, d_theta=-0.1)
    assert e.value.field == "d_theta"


def test_travel_ring_is_fine_from_behind_the_bottom_to_the_run_rotation_ahead():
    """``fine_ahead``: the default ring's 4 deg sector, -32 ... +32 deg, extended on the side x > 0
    (which rolls into contact when the wheel rolls in +x) by the given angle, coarse (<= 15 deg,
    graded) elsewhere; a closed periodic ring; roll's "travel" is the run's rotation; bad input
    refused naming the field (negative, too large, with a uniform ring, half ring, rigid wheel)."""
    from solver.fe.rolling import _soil, roll, rolling_mesh
    from solver.fe.tire import tire_mesh
    from solver.fe.tiresoil import rolling_tire
    msh = rolling_mesh(0.05, plane_strain=False, preset="tiny")
    mat = _soil("test_field", "file")
    ahead = math.radians(100.0)
    base = rolling_tire(msh, mat, 500e3, gap=0.003)
    ts = rolling_tire(msh, mat, 500e3, gap=0.003, fine_ahead=ahead)
    x = ts.mesh.X[ts.offset:] - np.asarray(ts.axle)
    th = np.unique(np.round(np.degrees(np.arctan2(x[:, 0], -x[:, 2])), 6))
    steps = np.diff(np.concatenate([th, [th[0] + 360.0]]))         # periodic: the last step closes the ring
    assert steps.sum() == pytest.approx(360.0)
    fine = (th >= -32.0 - 1e-6) & (th < 132.0 - 1e-6)
    assert np.allclose(steps[fine], steps[fine][0]) and steps[fine][0] == pytest.approx(4.0, abs=0.05)
    assert steps.max() <= 15.0 + 1e-9 and np.all(steps[~fine] > 4.0)
    ratio = steps / np.roll(steps, 1)
    assert np.all((ratio < 1.3 + 1e-6) & (ratio > 1.0 / 1.3 - 1e-6))    # graded, growth 1.3
    n_seg = lambda t: (t.mesh.n_elements - msh.n_elements)          # noqa: E731
    assert n_seg(ts) > n_seg(base)
    for bad, field in ((dict(fine_ahead=-0.1), "fine_ahead"), (dict(fine_ahead=math.radians(150.0)), "fine_ahead"),
                       (dict(fine_ahead=0.5, d_theta=math.radians(4.0)), "fine_ahead")):
        with pytest.raises(KimaValueError) as e:
            rolling_tire(msh, mat, 500e3, gap=0.003, **bad)
        assert e.value.field == field
    with pytest.raises(KimaValueError) as e:
        tire_mesh("3d", half_ring=True, fine_ahead=0.5)
    assert e.value.field == "fine_ahead"
    for bad, field in ((dict(tire_fine_ahead="some"), "tire_fine_ahead"),
                       (dict(tire_fine_ahead=0.5, deformable=None), "tire_fine_ahead"),
                       (dict(tire_d_theta=0.1, deformable=None), "tire_d_theta")):
        kw = dict(soil="test_field", load=34e3, plane_strain=False, deformable=True, inflation=500e3, mesh="tiny",
                  travel=0.01, progress=False)
        kw.update(bad)
        with pytest.raises(KimaValueError) as e:
            roll(**kw)
        assert e.value.field == field
