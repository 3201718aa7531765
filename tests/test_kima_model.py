"""KIMA model: closed forms, reference path, symmetries, seed findings, bad input."""

import functools
import math

import numpy as np
import pytest
from scipy.integrate import quad

from solver import KimaClampedError, KimaValueError, ModelConfig, Soil, Tire, TireModel, steady_state, sweep
from solver.contract import O_E0
from solver.kima import contact_at
from solver.kima.reference import RefParams, RefTireModel, ref_steady

TIRE = Tire.bridgestone_10_00_20()
SOIL = Soil.upland_sandy_loam()
KEYS = ("Fx", "Fy", "Fz", "My", "Mz", "Rc", "sinkage", "deflection", "contact_length")


def _rel(a, b, floor):
    return abs(a - b) / max(abs(b), floor)


# --------------------------------------------------------------- closed forms
@pytest.mark.parametrize("n", [0.6, 0.97, 1.0, 1.3])
def test_bekker_rigid_wheel_limit(n):
    """k_r = 0, theta_m -> 0, no shear: eqs. (2.21), (2.22) as z/r -> 0.

    Eq. (2.22) itself expands (1 - s^2)^n to first order; the exact shallow
    limit is b k z^n sqrt(2 z r) * sqrt(pi) Gamma(n+1) / (2 Gamma(n+3/2)),
    which equals eq. (2.22) at n = 1.  The model must approach the exact limit
    for every n, and eq. (2.22) within the binomial error for n near 1.
    """
    soil = SOIL.replace(n=n, kr=0.0, c1=0.0, c2=0.0, c=0.0, phi=1e-12)
    cfg = ModelConfig(soil_damping=False, n_quad=48)
    k = soil.k_eq(TIRE.b)
    shape = math.sqrt(math.pi) * math.gamma(n + 1) / (2 * math.gamma(n + 1.5))
    errs = []
    for z in (0.04, 0.01, 0.0025):
        r = contact_at(TIRE, soil, z, config=cfg)
        fz_bekker = TIRE.b * k * math.sqrt(2 * z * TIRE.r) * z ** n * (3 - n) / 3  # eq. (2.22)
        fz_limit = TIRE.b * k * math.sqrt(2 * z * TIRE.r) * z ** n * shape
        rc_bekker = TIRE.b * k * z ** (n + 1) / (n + 1)  # eq. (2.21)
        errs.append(_rel(r.Fz, fz_limit, 1.0))
        # Rc = b R int sigma sin(theta) = b int_0^z k u^n du exactly: quadrature error only
        assert _rel(r.Rc, rc_bekker, 1.0) < 2e-3
        assert r.Fx == pytest.approx(-r.Rc, rel=1e-12)
        if abs(n - 1.0) < 0.05:
            assert _rel(r.Fz, fz_bekker, 1.0) < errs[-1] + abs(shape - (3 - n) / 3) / shape + 1e-3
    assert errs[0] > errs[1] > errs[2]
    assert errs[2] < 2e-3


def test_quadrature_converges():
    """Force integrals converge with the number of Gauss points per region."""
    vals = []
    for nq in (4, 8, 16, 32, 64):
        r = steady_state(TIRE, SOIL, 25e3, slip=0.3, slip_angle=0.1, config=ModelConfig(n_quad=nq))
        vals.append(np.array([r.Fx, r.Fy, r.Mz, r.sinkage]))
    ref = vals[-1]
    errs = [np.max(np.abs(v - ref) / np.abs(ref)) for v in vals[:-1]]
    assert errs[0] > errs[2]
    assert errs[1] < 1e-4   # the default (8 per region) within 0.01 % of 64 points
    assert errs[3] < errs[1]


def _seed_pure_longitudinal(z, slip, soil, tire, delta=0.0):
    """Independent quadrature of eqs. (4.1), (4.2), (4.5)-(4.7), (4.9), (4.11), (4.12), (4.18).

    My is the y component of r x f about the wheel centre, which lies
    e = R - (r - delta) below the substitute circle's centre (e = 0 rigid: eq. 4.15).
    """
    b = tire.b
    R = tire.r * (math.sqrt(1 + delta / z) + math.sqrt(delta / z)) ** 2  # eq. (4.18)
    e = R - (tire.r - delta)
    k, n = soil.k_eq(b), soil.n
    th1 = math.acos(1 - z / R)
    th2 = -math.acos(1 - soil.kr * z / R)
    thm = th1 * (soil.c1 + soil.c2 * slip)

    def sigma(t):
        if t >= thm:
            return k * (R * (math.cos(t) - math.cos(th1))) ** n
        tf = th1 - (th1 - thm) * (t - th2) / (thm - th2)
        return k * (R * (math.cos(tf) - math.cos(th1))) ** n

    def tau(t):
        jx = R * ((th1 - t) - (1 - slip) * (math.sin(th1) - math.sin(t)))
        return (soil.c + sigma(t) * math.tan(soil.phi)) * (1 - math.exp(-jx / soil.Kx))

    opts = dict(points=[thm], limit=200, epsabs=1e-12, epsrel=1e-12)
    fx = b * R * quad(lambda t: tau(t) * math.cos(t) - sigma(t) * math.sin(t), th2, th1, **opts)[0]
    fz = b * R * quad(lambda t: tau(t) * math.sin(t) + sigma(t) * math.cos(t), th2, th1, **opts)[0]

    def my_density(t):
        rx, rz = R * math.sin(t), -R * math.cos(t) + e          # contact point from the wheel centre
        fxp = tau(t) * math.cos(t) - sigma(t) * math.sin(t)
        fzp = tau(t) * math.sin(t) + sigma(t) * math.cos(t)
        return rz * fxp - rx * fzp                              # (r x f)_y

    my = b * R * quad(my_density, th2, th1, **opts)[0]
    my_seed = -b * R * R * quad(tau, th2, th1, **opts)[0]        # eq. (4.15) as written
    return fx, fz, my, my_seed


@pytest.mark.parametrize("slip", [0.05, 0.3, 0.9])
@pytest.mark.parametrize("delta", [0.0, 0.02])
def test_pure_longitudinal_slip_is_eq_4_9(slip, delta):
    """With alpha = 0 the combined shear vector is exactly eq. (4.9) (j_x >= 0 when driving)."""
    z = 0.08
    cfg = ModelConfig(soil_damping=False, n_quad=64)
    r = contact_at(TIRE, SOIL, z, delta, slip=slip, config=cfg)
    fx, fz, my, my_seed = _seed_pure_longitudinal(z, slip, SOIL, TIRE, delta)
    assert r.Fx == pytest.approx(fx, rel=2e-4)
    assert r.Fz == pytest.approx(fz, rel=2e-4)
    assert r.My == pytest.approx(my, rel=2e-4)
    r_seed = contact_at(TIRE, SOIL, z, delta, slip=slip, config=cfg.replace(spin_moment="seed"))
    assert r_seed.My == pytest.approx(my_seed, rel=2e-4)
    assert r_seed.Fx == r.Fx
    assert r.Fy == 0.0 and r.Mz == 0.0


def test_pure_lateral_slip_is_eq_4_10():
    """As j_x / K_x -> 0 the lateral shear is eq. (4.10) and Fy, Mz follow eqs. (4.13), (4.14)."""
    soil = SOIL.replace(Kx=1e3)   # the largest admitted: no longitudinal shear deformation
    z, alpha = 0.08, math.radians(8)
    r = contact_at(TIRE, soil, z, slip=0.0, slip_angle=alpha, config=ModelConfig(soil_damping=False, n_quad=64))
    R, b = TIRE.r, TIRE.b
    k, n = soil.k_eq(b), soil.n
    th1, th2 = math.acos(1 - z / R), -math.acos(1 - soil.kr * z / R)
    thm = th1 * soil.c1

    def sigma(t):
        tf = t if t >= thm else th1 - (th1 - thm) * (t - th2) / (thm - th2)
        return k * (R * (math.cos(tf) - math.cos(th1))) ** n

    def tau_y(t):
        jy = R * (th1 - t) * math.tan(alpha)  # eq. (4.8), i = 0
        return (soil.c + sigma(t) * math.tan(soil.phi)) * (1 - math.exp(-jy / soil.Ky))  # eq. (4.10)

    opts = dict(points=[thm], limit=200, epsabs=1e-12, epsrel=1e-12)
    fy = -b * R * quad(tau_y, th2, th1, **opts)[0]
    mz = -b * R * R * quad(lambda t: tau_y(t) * math.sin(t), th2, th1, **opts)[0]
    assert r.Fy == pytest.approx(fy, rel=2e-4)
    assert r.Mz == pytest.approx(mz, rel=2e-4)


# ---------------------------------------------------------- reference path
@pytest.mark.parametrize("mode", ["rigid", "deformable"])
def test_numba_matches_numpy_reference_steady(mode):
    rng = np.random.default_rng(7)
    P = RefParams(TIRE, SOIL, ModelConfig(mode=mode))
    for _ in range(8):
        load, slip = rng.uniform(5e3, 45e3), rng.uniform(-0.9, 0.9)
        alpha, speed = rng.uniform(-0.35, 0.35), rng.uniform(0.1, 2.0)
        a = steady_state(TIRE, SOIL, load, slip, alpha, speed, mode=mode)
        b = ref_steady(P, load, slip, alpha, speed)
        for key in KEYS:
            assert _rel(getattr(a, key), b[key], 1e-6 * load) < 1e-9, key


@pytest.mark.parametrize("mode", ["rigid", "deformable"])
def test_numba_matches_numpy_reference_dynamic(mode):
    """Drop, roll with slip and slip angle, bounce and lift: same states on both paths."""
    cfg = ModelConfig(mode=mode)
    m, ref = TireModel(TIRE, SOIL, cfg), RefTireModel(TIRE, SOIL, cfg)
    x, z, vz = 0.0, TIRE.r, -0.3
    h = 2.5e-3
    for k in range(240):
        vx = 0.0 if k < 40 else 0.8
        omega = 0.0 if k < 40 else 1.9
        if k == 120:
            vz = 0.2
        a = m.step(x, z, vx, 0.05, vz, omega, h).as_dict()
        b = ref.step(x, z, vx, 0.05, vz, omega, h)
        # relative to the force scale of the run (1 kN): near lift-off the forces pass zero
        for key in ("Fx", "Fy", "Fz", "My", "Mz"):
            assert _rel(a[key], b[key], 1e3) < 1e-9, (k, key)
        for key in ("sinkage", "deflection"):
            assert _rel(a[key], b[key], 1e-3) < 1e-9, (k, key)
        x += vx * h
        z += vz * h


# ---------------------------------------------------------------- symmetry
@pytest.mark.parametrize("mode", ["rigid", "deformable"])
def test_parity_in_slip_angle(mode):
    alphas = np.radians([1.0, 5.0, 12.0, 20.0])
    pos = sweep(TIRE, SOIL, 30e3, 0.2, alphas, mode=mode)
    neg = sweep(TIRE, SOIL, 30e3, 0.2, -alphas, mode=mode)
    np.testing.assert_allclose(neg.Fy, -pos.Fy, rtol=1e-12)
    np.testing.assert_allclose(neg.Mz, -pos.Mz, rtol=1e-12)
    np.testing.assert_allclose(neg.Fx, pos.Fx, rtol=1e-12)
    np.testing.assert_allclose(neg.sinkage, pos.sinkage, rtol=1e-12)
    assert np.all(pos.Fy < 0.0)   # alpha > 0 (v_y > 0): the lateral force opposes the slip


@pytest.mark.parametrize("relax", [0.0, 0.25])       # the seed's slip and the transient slip
def test_reversing_is_the_mirror_of_forward_rolling(relax):
    """x -> -x mirror: Fx, My, Mz change sign; Fy, Fz do not (at every step)."""
    cfg = ModelConfig(mode="rigid", relaxation_length=relax, relaxation_length_lateral=1.4 * relax)
    fwd, bwd = TireModel(TIRE, SOIL, cfg), TireModel(TIRE, SOIL, cfg)
    z = TIRE.r - 0.06
    for k in range(80):
        a = fwd.step(0.01 * k, z, 1.0, 0.2, 0.0, 2.1, 1e-2).as_dict()
        b = bwd.step(-0.01 * k, z, -1.0, 0.2, 0.0, -2.1, 1e-2).as_dict()
        for key, sign in (("Fx", -1), ("My", -1), ("Mz", -1), ("Fy", 1), ("Fz", 1)):
            assert b[key] == pytest.approx(sign * a[key], rel=1e-12, abs=1e-9), (k, key)


# ---------------------------------------------------------------- damping
def test_damping_only_compressive_and_zero_at_rest():
    cfg = ModelConfig(soil_damping=True)
    base = contact_at(TIRE, SOIL, 0.08, speed=0.0, config=cfg, soil_damping=False)
    rest = contact_at(TIRE, SOIL, 0.08, speed=0.0, vdown=0.0, config=cfg)
    pressing = contact_at(TIRE, SOIL, 0.08, speed=0.0, vdown=0.3, config=cfg)
    lifting = contact_at(TIRE, SOIL, 0.08, speed=0.0, vdown=-0.3, config=cfg)
    assert rest.Fz == base.Fz
    assert lifting.Fz == base.Fz          # no tensile damping stress
    # the damping force of eq. (4.3) integrates to about c_s v over the contact
    extra = pressing.Fz - base.Fz
    assert 0.5 * SOIL.cs * 0.3 < extra < 1.0 * SOIL.cs * 0.3 + 1e-9


# -------------------------------------------------------------- deformable
def test_static_deformable_deflection_is_load_over_kt():
    for load in (10e3, 25e3, 40e3):
        r = steady_state(TIRE, SOIL, load, speed=0.0, mode="deformable")
        assert r.deflection == pytest.approx(load / TIRE.Kt, rel=1e-12)
        assert r.Fz == pytest.approx(load, rel=1e-9)


@pytest.mark.parametrize("cells", [0, 4096])
def test_dynamic_settles_to_static_equilibrium(cells):
    """A slowly pressed deformable tire ends at delta = Fz / K_t and the steady sinkage.

    With soil memory the carcass creep after the press (D_t) lets the soil
    unload a little along Wong's k_u line, so the force ends slightly lower.
    """
    m = TireModel(TIRE, SOIL, ModelConfig(mode="deformable", memory_cells=cells))
    target = steady_state(TIRE, SOIL, 30e3, speed=0.0, mode="deformable")
    d_end = target.sinkage + target.deflection
    n = 4000
    for k in range(n + 500):
        d = d_end * min(1.0, (k + 1) / n)
        rate = d_end / (n * 1e-3) if k < n else 0.0
        o = m.step(0.0, TIRE.r - d, 0.0, 0.0, -rate, 0.0, 1e-3)
    assert o["deflection"] == pytest.approx(o["Fz"] / TIRE.Kt, rel=1e-6)
    if cells == 0:
        assert o["Fz"] == pytest.approx(30e3, rel=2e-3)
        assert o["sinkage"] == pytest.approx(target.sinkage, rel=2e-3)
    else:
        assert 0.97 * 30e3 < o["Fz"] < 30e3
        assert o["sinkage"] == pytest.approx(target.sinkage, rel=0.02)


@functools.lru_cache(maxsize=None)
def _press_and_roll(step):
    """Deformable tire pressed 0.12 m in 0.1 s, then rolled, with communication step ``step`` [s]."""
    m = TireModel(TIRE, SOIL, ModelConfig(mode="deformable"))
    out = []
    nsteps = int(round(0.3 / step))
    nramp = int(round(0.1 / step))
    for k in range(nsteps):
        t = k * step
        d = 0.12 * min(1.0, k / nramp)
        vz = -1.2 if k < nramp else 0.0
        o = m.step(0.5 * t, TIRE.r - d, 0.5, 0.0, vz, 0.9, step)
        out.append((t + step, o["Fz"], o["deflection"]))
    out = np.array(out)
    out.setflags(write=False)
    return out


@pytest.mark.parametrize("h", [5e-4, 1e-3, 1e-2])
def test_dynamic_step_size_independence(h):
    """Communication steps 0.5-10 ms give the history of 0.1 ms steps (sub-stepping at h_max = 1 ms)."""
    ref = _press_and_roll(1e-4)
    got = _press_and_roll(h)
    fz_ref = np.interp(got[:, 0], ref[:, 0], ref[:, 1])
    assert np.all(np.isfinite(got))
    assert abs(got[-1, 1] - ref[-1, 1]) / ref[-1, 1] < 0.01
    assert np.max(np.abs(got[:, 1] - fz_ref)) / np.max(ref[:, 1]) < 0.05


def _drop(mode, damping, cs=None, reload_damping=0.0):
    """Seed ch. 4.3.1 first phase: 30 kN on the tire mass, zero clearance, 1 s.

    ``reload_damping`` 0: the seed's elastic reload line, on which only the soil
    damping c_s of eq. (4.3) acts (the default law: tests/test_kima_hysteresis.py).
    """
    soil = SOIL.replace(reload_damping=reload_damping)
    soil = soil if cs is None else soil.replace(cs=cs)
    m = TireModel(TIRE, soil, ModelConfig(mode=mode, soil_damping=damping))
    z, vz, h = TIRE.r, 0.0, 1e-4
    hist = []
    for k in range(10000):
        o = m.step(0.0, z, 0.0, 0.0, vz, 0.0, h)
        acc = (o["Fz"] - 30e3) / TIRE.mass
        vz += acc * h
        z += vz * h
        hist.append(o["sinkage"])
    return np.array(hist)


@pytest.mark.parametrize("mode", ["rigid", "deformable"])
def test_damping_shrinks_and_shortens_drop_oscillation(mode):
    a, b = _drop(mode, False), _drop(mode, True)
    late = slice(5000, None)
    amp_a = a[late].max() - a[late].min()
    amp_b = b[late].max() - b[late].min()
    assert b.max() < a.max()                  # smaller overshoot
    assert amp_b < amp_a                      # oscillation dies out sooner


def test_deformable_sinks_less_than_rigid():
    for load in (10e3, 20e3, 30e3, 40e3):
        rig = steady_state(TIRE, SOIL, load, mode="rigid")
        dfm = steady_state(TIRE, SOIL, load, mode="deformable")
        assert dfm.sinkage < rig.sinkage


@pytest.mark.parametrize("mode", ["rigid", "deformable"])
def test_braking_exceeds_drawbar_pull(mode):
    """Seed ch. 4.3.5: towards full spin / full lock the braking force exceeds the drawbar pull."""
    for s in (0.5, 0.8, 1.0):
        drive = steady_state(TIRE, SOIL, 30e3, slip=s, mode=mode)
        brake = steady_state(TIRE, SOIL, 30e3, slip=-s, mode=mode)
        assert -brake.Fx > drive.Fx


@pytest.mark.parametrize("mode", ["rigid", "deformable"])
def test_combined_slip_interaction(mode):
    """Fx falls with the slip angle; |Fy| falls with the slip (seed figs. 4.19, 4.22)."""
    alphas = np.radians([0.0, 5.0, 10.0, 20.0])
    fx = sweep(TIRE, SOIL, 30e3, 0.4, alphas, mode=mode).Fx
    assert np.all(np.diff(fx) < 0.0)
    slips = np.array([0.0, 0.2, 0.5, 0.8])
    fy = sweep(TIRE, SOIL, 30e3, slips, math.radians(10.0), mode=mode).Fy
    assert np.all(np.diff(np.abs(fy)) < 0.0)


def test_exact_braking_kinematics():
    """Driving: both forms equal; braking: exact v / w = R / (1 + i) mobilises more shear."""
    seed, exact = ModelConfig(braking="seed"), ModelConfig(braking="exact")
    d1 = steady_state(TIRE, SOIL, 20e3, slip=0.3, config=seed)
    d2 = steady_state(TIRE, SOIL, 20e3, slip=0.3, config=exact)
    assert d1.Fx == d2.Fx
    b1 = steady_state(TIRE, SOIL, 20e3, slip=-0.3, config=seed)
    b2 = steady_state(TIRE, SOIL, 20e3, slip=-0.3, config=exact)
    assert b2.Fx < b1.Fx < 0.0


def test_wong_critical_pressure_mode_selection():
    """eq. (2.38): a hard tire runs rigid, a soft one deformable."""
    hard = TIRE.replace(inflation_pressure=5e6)
    soft = TIRE.replace(inflation_pressure=50e3)
    assert steady_state(hard, SOIL, 30e3, mode="auto").mode == "rigid"
    assert steady_state(soft, SOIL, 30e3, mode="auto").mode == "deformable"
    assert steady_state(soft, SOIL, 30e3, mode="auto").Fx == steady_state(soft, SOIL, 30e3, mode="deformable").Fx


# -------------------------------------------------------------- rut memory
def test_single_pass_with_memory_equals_virgin_contact():
    """Rolling at a fixed height over virgin soil: memory records only what is passed.

    The only error is the O(dx^3) one next to the lowest point (see
    ``kernels.mem_lookup``): below 0.1 % of the load at the default node
    spacing, and gone at a fine one.
    """
    for mode in ("rigid", "deformable"):
        for dx, tol in ((0.005, 1e-3), (0.00125, 1e-9)):
            m = TireModel(TIRE, SOIL, ModelConfig(mode=mode, memory_dx=dx, memory_cells=32768))
            for k in range(300):
                o = m.step(0.005 * k, TIRE.r - 0.07, 0.5, 0.0, 0.0, 1.0, 1e-2).as_dict()
            ref = contact_at(TIRE, SOIL, o["sinkage"], o["deflection"], slip=o["slip"], speed=0.5)
            assert abs(o["Fz"] - ref.Fz) < tol * ref.Fz, (mode, dx)
            assert abs(o["Fx"] - ref.Fx) < tol * ref.Fz, (mode, dx)


def test_second_pass_sinks_less():
    """Multi-pass: the second pass over the rut adds less sinkage than the first (eq. 2.14)."""
    def roll(model, x0, n=300, load=25e3):
        z, vz, h, x = TIRE.r, 0.0, 1e-3, x0
        m_eff = load / 9.81
        for k in range(n * 10):
            o = model.step(x, z, 1.0, 0.0, vz, 1.0 / TIRE.r, h)
            vz += ((o["Fz"] - load) / m_eff - 0.0) * h
            vz *= 0.995
            z += vz * h
            x += 1.0 * h
        return o["sinkage"]

    m = TireModel(TIRE, SOIL, ModelConfig(mode="rigid"))
    z1 = roll(m, 0.0)
    z2 = roll(m, 0.0)       # same track again
    assert z2 > z1          # deeper in total
    assert z2 - z1 < z1     # but the increment is smaller than the first pass
    xs, za = m.rut_profile(0.5, 2.5)
    assert np.all(za > 0.0)


# --------------------------------------------------------------- bad input
@pytest.mark.parametrize("kw, field", [
    (dict(load=float("nan")), "load"), (dict(load=-1.0), "load"), (dict(slip=1.2), "slip"),
    (dict(slip=float("inf")), "slip"), (dict(slip_angle=math.pi / 2), "slip_angle"),
    (dict(speed=-1.0), "speed"),
])
def test_bad_operating_point_names_field(kw, field):
    args = dict(load=20e3, slip=0.0, slip_angle=0.0, speed=1.0)
    args.update(kw)
    with pytest.raises(KimaValueError) as ei:
        steady_state(TIRE, SOIL, **args)
    assert ei.value.field == field


@pytest.mark.parametrize("kw, field", [
    (dict(n=0.0), "n"), (dict(n=-1.0), "n"), (dict(phi=0.0), "phi"), (dict(phi=math.pi / 2), "phi"),
    (dict(kr=1.5), "kr"), (dict(Kx=float("nan")), "Kx"), (dict(cs=-1.0), "cs"),
])
def test_bad_soil_names_field(kw, field):
    with pytest.raises(KimaValueError) as ei:
        SOIL.replace(**kw)
    assert ei.value.field == field


@pytest.mark.parametrize("kw, field", [(dict(b=0.0), "b"), (dict(r=-0.5), "r"), (dict(Kt=float("inf")), "Kt")])
def test_bad_tire_names_field(kw, field):
    with pytest.raises(KimaValueError) as ei:
        TIRE.replace(**kw)
    assert ei.value.field == field


def test_too_deep_is_refused_unless_clamping_is_allowed():
    soft = SOIL.replace(kphi=1e3, kc=1.0)
    with pytest.raises(KimaClampedError) as ei:
        steady_state(TIRE, soft, 40e3, mode="rigid")
    assert ei.value.field == "load" and "not a reachable steady state" in str(ei.value)
    r = steady_state(TIRE, soft, 40e3, mode="rigid", allow_clamped=True)
    assert r.clamped and math.isfinite(r.Fx) and r.Fz < 40e3     # what the clamped contact carries
    assert ei.value.result == r
    # the seed's tire at 300 kN: deflection at the rim (300e3 / Kt > r - rim) and the soil too soft
    with pytest.raises(KimaClampedError, match="deflection clamped at the rim"):
        steady_state(TIRE, SOIL, 300e3)
    loads = np.array([30e3, 40e3])
    with pytest.raises(KimaClampedError, match="2 of 2 points") as ei:
        sweep(TIRE, soft, loads, 0.0, 0.0, mode="rigid")
    sw = sweep(TIRE, soft, loads, 0.0, 0.0, mode="rigid", allow_clamped=True)
    assert sw.clamped.all() and ei.value.result.Fz.tolist() == sw.Fz.tolist()
    # a reachable point is untouched by the check: Fz is the load
    assert steady_state(TIRE, SOIL, 30e3).Fz == pytest.approx(30e3, rel=1e-9)
    m = TireModel(TIRE, SOIL, ModelConfig(mode="rigid"))
    o = m.step(0.0, -0.2, 0.0, 0.0, 0.0, 0.0, 1e-3)
    assert int(o["flags"]) & 1 and math.isfinite(o["Fz"])
    # (an inconsistent input: the centre jumps to z = 0 at zero velocity; the reload damping
    # would read the carcass deflection rate as soil unloading, so it is off here)
    m = TireModel(TIRE, SOIL.replace(kphi=1e9, reload_damping=0.0), ModelConfig(mode="deformable"))
    o = m.step(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1e-1)
    assert int(o["flags"]) & 2 and o["deflection"] == pytest.approx(TIRE.max_deflection)


def test_dynamic_bad_input_names_field():
    m = TireModel(TIRE, SOIL)
    with pytest.raises(KimaValueError) as ei:
        m.step(0.0, float("nan"), 0.0, 0.0, 0.0, 0.0, 1e-3)
    assert ei.value.field == "z"


def test_state_roundtrip_restores_history():
    m = TireModel(TIRE, SOIL)
    for k in range(50):
        m.step(0.01 * k, TIRE.r - 0.002 * k, 1.0, 0.0, -0.2, 2.0, 1e-2)
    s = m.get_state()
    a = [m.step(0.5 + 0.01 * k, TIRE.r - 0.1, 1.0, 0.1, 0.0, 2.0, 1e-2).as_dict() for k in range(30)]
    m.set_state(s)
    b = [m.step(0.5 + 0.01 * k, TIRE.r - 0.1, 1.0, 0.1, 0.0, 2.0, 1e-2).as_dict() for k in range(30)]
    assert a == b


def _pass(model, x0, n=300, h=2e-3, v=0.5, z=None):
    """Tow the wheel at speed v [m/s] over n steps from x0 at a fixed hub height; outputs per step."""
    z = TIRE.r - 0.08 if z is None else z
    out = []
    for k in range(n):
        model.step(x0 + v * h * k, z, v, 0.0, 0.0, 0.9 * v / TIRE.r, h)
        out.append(model.outputs.copy())
    return np.array(out)


def test_shared_rut_memory_is_a_second_pass_over_the_same_track():
    # a rigid wheel has no state but the soil: a follower sharing the leader's rut memory must see
    # exactly what the leader itself sees on a second pass over its own track
    cfg = ModelConfig(mode="rigid")
    solo = TireModel(TIRE, SOIL, cfg)
    first = _pass(solo, 0.0)
    second = _pass(solo, 0.0)                      # the same x range again: its own rut
    lead, follow = TireModel(TIRE, SOIL, cfg), TireModel(TIRE, SOIL, cfg)
    follow.share_rut_memory(lead)
    np.testing.assert_array_equal(_pass(lead, 0.0), first)
    got = _pass(follow, 0.0)
    e0 = O_E0                                      # the energy accumulators count from each model's reset
    np.testing.assert_array_equal(got[:, :e0], second[:, :e0])
    np.testing.assert_allclose(got[:, e0:], second[:, e0:] - first[-1, e0:], rtol=0,
                               atol=1e-9 * np.abs(first[-1, e0:]).max())
    # and the second pass is physically different: the rut is already there (reloading, eq. 2.14)
    i_fz = TireModel.OUTPUT_NAMES.index("Fz")
    assert second[100:, i_fz].mean() < 0.9 * first[100:, i_fz].mean()
    # reset of either clears the shared soil: the follower's next pass is a first pass again
    lead.reset()
    follow.state[:] = 0.0
    np.testing.assert_array_equal(_pass(follow, 0.0), first)


def test_shared_rut_memory_needs_the_same_layout():
    a = TireModel(TIRE, SOIL, ModelConfig(memory_cells=4096))
    with pytest.raises(KimaValueError, match="memory_cells"):
        TireModel(TIRE, SOIL, ModelConfig(memory_cells=8192)).share_rut_memory(a)
    with pytest.raises(KimaValueError, match="no rut memory"):
        TireModel(TIRE, SOIL, ModelConfig(memory_cells=0)).share_rut_memory(
            TireModel(TIRE, SOIL, ModelConfig(memory_cells=0)))
