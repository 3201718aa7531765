"""Modified Drucker-Prager/Cap (seed eqs. 5.6-5.11): single material point against closed forms
and against independent scipy solutions of the same return-mapping problems.

The reference functions here are written from the seed's equations in tensor form (numpy
eigen-decomposition for the invariants), not from the kernel's meridional-plane algebra.
"""

import math

import numpy as np
import pytest
from scipy.optimize import minimize, root

from solver.fe import material as mat

# seed Tables 5.7, 5.8 (chapter-5 soil), SI
HS5 = [0, 0.005, 0.01, 0.02, 0.03, 0.04, 0.05, 0.06, 0.1]
HP5 = [v * 1e6 for v in (0.02, 0.025, 0.063, 0.13, 0.24, 0.42, 0.61, 0.93, 2.52)]


def ch5(**kw):
    args = dict(E=50.5e6, nu=0.25, rho=1800.0, cohesion=113e3, beta=math.radians(14.56), R=0.1,
                alpha=0.03, hardening_strain=HS5, hardening_pb=HP5, K=1.0, eps_vol0=0.001)
    args.update(kw)
    return mat.mdpc(**args)


#: the flow rules' extra arguments (the dilatancy flow as in the shipped test-field file)
FLOWKW = {"abaqus": {}, "associated": {},
          "dilatancy": dict(dilatancy_angle=math.radians(9.2), dilatancy_cutoff=0.02)}


def field(**kw):
    """Seed Table 6.6 parameters with a log-linear hardening law through p_b = 2.32 MPa."""
    lam = 0.0207
    hs = np.linspace(-0.06, 0.06, 13)
    args = dict(E=137.1e6, nu=0.328, rho=1742.0, cohesion=12.74e3, beta=math.radians(39.2), R=0.248,
                alpha=0.01, hardening_strain=hs, hardening_pb=2.32e6 * np.exp(hs / lam), K=1.0, eps_vol0=0.0)
    args.update(kw)
    return mat.mdpc(**args)


# ---------------------------------------------------------------- independent reference (tensor form)
def vt(s):
    return np.array([[s[0], s[3], s[5]], [s[3], s[1], s[4]], [s[5], s[4], s[2]]])


def invariants(s, K=1.0):
    S = vt(s)
    p = -np.trace(S) / 3.0
    dev = S + p * np.eye(3)
    q = math.sqrt(1.5 * np.sum(dev * dev))
    r3 = 4.5 * np.trace(dev @ dev @ dev)
    r = math.copysign(abs(r3) ** (1.0 / 3.0), r3)
    x = (r / q) ** 3 if q > 0 else 0.0
    t = 0.5 * q * (1.0 + 1.0 / K - (1.0 - 1.0 / K) * x)        # seed eq. 5.8
    return p, q, t


class Ref:
    """Yield and flow functions of the MDPC model written from seed eqs. 5.6-5.11 / Abaqus."""

    def __init__(self, m):
        pr = m.props
        self.E, self.nu, self.d, self.tb, self.R, self.al, self.K = pr[2], pr[3], pr[6], pr[7], pr[8], pr[9], pr[10]
        self.eps0 = pr[11]
        n = int(pr[14])
        self.hs = pr[15:15 + n].copy()
        self.hp = pr[15 + mat.NHARD:15 + mat.NHARD + n].copy()
        self.beta = math.atan(self.tb)
        self.c = 1 + self.al - self.al / math.cos(self.beta)
        lam = self.E * self.nu / ((1 + self.nu) * (1 - 2 * self.nu))
        mu = self.E / (2 * (1 + self.nu))
        C = np.zeros((6, 6))
        C[:3, :3] = lam
        C[np.arange(3), np.arange(3)] += 2 * mu
        C[3:, 3:] = np.eye(3) * 2 * mu          # tensor shear components
        self.C = C
        # energy norm with tensor components: w = (1, 1, 1, 2, 2, 2)
        self.W = np.diag([1, 1, 1, 2, 2, 2.0])
        self.Cinv = np.linalg.inv(C)

    def pa(self, eps):
        pb = np.interp(eps, self.hs, self.hp)
        return (pb - self.R * self.d) / (1 + self.R * self.tb)

    def Fs(self, s):
        p, q, t = invariants(s, self.K)
        return t - p * self.tb - self.d                                   # seed eq. 5.6

    def Fc(self, s, eps):
        p, q, t = invariants(s, self.K)
        pa = self.pa(eps)
        return math.hypot(p - pa, self.R * t / self.c) - self.R * (self.d + pa * self.tb)   # seed eq. 5.7

    def Ft(self, s, eps):
        p, q, t = invariants(s, self.K)
        pa = self.pa(eps)
        D = self.d + pa * self.tb
        return math.hypot(p - pa, t - (1 - self.al / math.cos(self.beta)) * D) - self.al * D

    def Gs(self, s, eps):
        p, q, t = invariants(s, self.K)
        return math.hypot((self.pa(eps) - p) * self.tb, t / self.c)

    def grad(self, f, s, h=1e-6):
        """Tensor gradient of f (d f / d sigma_ij summed over symmetric pairs) by central differences."""
        g = np.zeros(6)
        sc = max(np.max(np.abs(s)), 1.0)
        for i in range(6):
            e = np.zeros(6)
            e[i] = h * sc
            g[i] = (f(s + e) - f(s - e)) / (2 * h * sc)
        g[3:] *= 0.5          # d f / d sigma_xy counts both xy and yx: the tensor component is half
        return g

    def energy(self, s, s_tr):
        ds = s - s_tr
        return 0.5 * ds @ (self.W @ (self.Cinv @ ds))     # sigma : C^-1 : sigma with tensor shear


def closest_point(ref, s_tr, surf, eps):
    """scipy: minimise the energy-norm distance to the trial stress subject to the surface (fixed cap)."""
    if surf == "shear":
        con = lambda s: ref.Fs(s)
    elif surf == "cap":
        con = lambda s: ref.Fc(s, eps)
    else:
        con = lambda s: ref.Ft(s, eps)
    scale = np.max(np.abs(s_tr))
    for shrink in (1.0, 0.97, 0.9):      # SLSQP may stall on a rank-deficient first step: restart nearer
        x0 = s_tr / scale * shrink
        res = minimize(lambda x: ref.energy(x * scale, s_tr) / scale ** 2 * ref.E, x0, method="SLSQP",
                       constraints=[{"type": "eq", "fun": lambda x: con(x * scale) / scale}],
                       options=dict(ftol=1e-15, maxiter=500))
        if res.success:
            break
    assert res.success, res.message
    return res.x * scale


def kernel_step(m, sig0, deps, eps_run=0.0):
    sig = np.array(sig0, float)
    st = mat.initial_state()
    st[1] = eps_run
    mat.update_stress(m.props, sig, st, np.asarray(deps, float), np.eye(3), 1.0)
    return sig, st


# ---------------------------------------------------------------- closed forms
@pytest.mark.parametrize("make", [ch5, field])
def test_hydrostatic_compression_follows_hardening_curve(make):
    m = make()
    ref = Ref(m)
    n = 400
    ev = -0.09 if make is ch5 else -0.05
    path = np.zeros((n, 6))
    path[:, :3] = ev / 3 / n
    sig, st = mat.run_strain_path(m, path)
    p = -sig[:, :3].mean(axis=1)
    eps = ref.eps0 + st[:, 1]
    plastic = st[:, 2] == 3
    assert plastic.sum() > n // 2
    pb = np.interp(eps[plastic], ref.hs, ref.hp)
    assert np.max(np.abs(p[plastic] / pb - 1)) < 0.01        # the issue asks 1 %
    assert np.max(np.abs(p[plastic] / pb - 1)) < 1e-6        # the kernel's consistent hardening is exact
    # no deviatoric stress, the total volumetric strain = elastic + plastic
    assert np.max(np.abs(sig[:, :3] + p[:, None])) < 1e-6 * p.max()
    ev_tot = -np.cumsum(path[:, :3].sum(axis=1))
    assert np.allclose(ev_tot, p / m.props[4] + st[:, 1], rtol=1e-9, atol=1e-12)


def confine(m, pc, n=50):
    """Hydrostatic compression to p = pc in n increments (volumetric strain by secant iteration)."""
    sig = np.zeros(6)
    st = mat.initial_state()
    Kb = m.props[4]
    for target in np.linspace(pc / n, pc, n):
        e = (target - (-sig[:3].mean())) / Kb
        for _it in range(60):
            s, ss = sig.copy(), st.copy()
            mat.update_stress(m.props, s, ss, np.array([-1, -1, -1, 0, 0, 0.0]) * e / 3, np.eye(3), 1.0)
            r = -s[:3].mean() - target
            if abs(r) < 1e-9 * pc:
                break
            s2, ss2 = sig.copy(), st.copy()
            mat.update_stress(m.props, s2, ss2, np.array([-1, -1, -1, 0, 0, 0.0]) * (e * 1.001 + 1e-12) / 3,
                              np.eye(3), 1.0)
            slope = (-s2[:3].mean() - target - r) / (e * 0.001 + 1e-12)
            e -= r / slope
        sig, st = s, ss
    assert -sig[:3].mean() == pytest.approx(pc, rel=1e-8)
    return sig, st


def _triaxial(m, pc, n=400, de=-2.5e-4):
    """Confine to p = pc hydrostatically, then compress axially (z) with the lateral stress held at -pc."""
    sig, st = confine(m, pc)
    out = []
    for _ in range(n):
        x = 0.0
        for _it in range(40):
            res = []
            for xx in (x, x + 1e-8):
                s, ss = sig.copy(), st.copy()
                mat.update_stress(m.props, s, ss, np.array([xx, xx, de, 0, 0, 0.0]), np.eye(3), 1.0)
                res.append((s[0] + pc, s, ss))
            r = res[0][0]
            if abs(r) < 1e-7 * pc:
                break
            x -= r * 1e-8 / (res[1][0] - r)
        sig, st = res[0][1], res[0][2]
        out.append((sig.copy(), st.copy()))
    return out


@pytest.mark.parametrize("pc", [20e3, 60e3, 150e3])
def test_triaxial_compression_reaches_shear_surface(pc):
    """Test-field soil: the p = pc + q/3 path meets the shear surface; t = q in triaxial compression."""
    m = field()
    ref = Ref(m)
    hist = _triaxial(m, pc)
    sig, st = hist[-1]
    p, q, t = invariants(sig, ref.K)
    assert t == pytest.approx(q, rel=1e-12)                     # eq. 5.8 with r = -q
    q_line = (ref.d + pc * ref.tb) / (1 - ref.tb / 3)            # intersection of the path with F_s = 0
    assert q == pytest.approx(ref.d + p * ref.tb, rel=1e-8)
    assert q == pytest.approx(q_line, rel=1e-6)
    assert st[2] == 1
    assert p == pytest.approx(pc + q / 3, rel=1e-6)


@pytest.mark.parametrize("K", [1.0, 0.8])
def test_triaxial_t_equals_q_and_extension_q_over_K(K):
    """Eq. 5.8 in triaxial compression gives t = q, in triaxial extension t = q / K."""
    ref = Ref(field(K=K))
    comp = np.array([-1e5, -1e5, -3e5, 0, 0, 0])
    ext = np.array([-3e5, -3e5, -1e5, 0, 0, 0])
    assert invariants(comp, K)[2] == pytest.approx(invariants(comp, K)[1])
    assert invariants(ext, K)[2] == pytest.approx(invariants(ext, K)[1] / K)
    assert ref.K == K
    # the kernel returns onto F_s with t of eq. 5.8 (K < 1: the trial Lode angle is kept), both in
    # triaxial extension and for a general deviator, and q in extension is K times q in compression
    m = field(K=K)
    qs = {}
    for name, direction in (("comp", np.array([1, 1, -2, 0, 0, 0.0])), ("ext", np.array([-1, -1, 2, 0, 0, 0.0])),
                            ("gen", np.array([0.7, -1.1, 0.4, 0.5, -0.2, 0.3]))):
        s_tr = np.array([-1e5, -1e5, -1e5, 0, 0, 0]) + 2e5 * direction / 3
        sig, st = kernel_step(m, np.zeros(6), np.linalg.solve(ref.C, s_tr))
        assert st[2] == 1
        p, q, t = invariants(sig, K)
        assert t - p * ref.tb - ref.d == pytest.approx(0.0, abs=1e-8 * ref.d)
        qs[name] = (p, q)
    if K < 1:
        (pc, qc), (pe, qe) = qs["comp"], qs["ext"]
        assert qe == pytest.approx(K * (ref.d + pe * ref.tb), rel=1e-9)
        assert qc == pytest.approx(ref.d + pc * ref.tb, rel=1e-9)


@pytest.mark.parametrize("pc", [50e3, 200e3, 500e3])
def test_triaxial_chapter5_soil_ends_at_critical_state(pc):
    """Chapter-5 soil: the cap is met first; hardening drives the state to the cap top p = p_a,
    where t = (1 + alpha - alpha/cos beta)(d + p tan beta), 0.1 % below the shear line."""
    m = ch5()
    ref = Ref(m)
    hist = _triaxial(m, pc, n=600)
    sig, st = hist[-1]
    p, q, t = invariants(sig)
    eps = ref.eps0 + st[1]
    assert st[2] in (2, 3)
    assert p == pytest.approx(ref.pa(eps), rel=2e-3)
    assert q == pytest.approx(ref.c * (ref.d + p * ref.tb), rel=2e-3)
    assert q == pytest.approx(ref.d + p * ref.tb, rel=3e-3)
    # stress path on the cap all the way
    for s, ss in hist:
        if ss[2] == 3:
            assert abs(ref.Fc(s, ref.eps0 + ss[1])) < 1e-7 * (ref.d + pc)


@pytest.mark.parametrize("make", [ch5, field])
def test_elastic_unloading_has_elastic_slope(make):
    m = make()
    n = 200
    path = np.zeros((n, 6))
    path[:, :3] = -0.03 / 3 / n
    path[:, 2] += -0.01 / n
    sig, st = mat.run_strain_path(m, path)
    assert st[-1, 2] != 0
    un = -path[:20] * 0.05
    sig2, st2 = mat.run_strain_path(m, un, sig0=sig[-1], state0=st[-1])
    assert np.all(st2[:, 2] == 0)
    assert np.all(st2[:, 0] == st[-1, 0]) and np.all(st2[:, 1] == st[-1, 1])
    C = Ref(m).C
    dsig = sig2[-1] - sig[-1]
    assert np.allclose(dsig, C @ un.sum(axis=0), rtol=1e-9, atol=1e-9 * np.abs(dsig).max())


# ---------------------------------------------------------------- return mapping vs scipy
def _flat(make, **kw):
    """Perfectly plastic cap (flat hardening curve at the initial p_b): the closest-point problem."""
    m = make(**kw)
    ref = Ref(m)
    pb0 = float(np.interp(ref.eps0, ref.hs, ref.hp))
    return make(hardening_strain=[-1.0, 1.0], hardening_pb=[pb0, pb0], eps_vol0=0.0, **kw)


def _trial_for(m, p, t, lode=None):
    """A trial stress with mean pressure p and t (K = 1: t = q), deviator direction fixed or random."""
    rng = np.random.default_rng(7)
    if lode is None:
        S = np.diag([1.0, 1.0, -2.0]) / 3.0
        off = rng.normal(size=3) * 0.0
    else:
        A = rng.normal(size=(3, 3))
        S = A + A.T
        S -= np.trace(S) / 3 * np.eye(3)
    q = math.sqrt(1.5 * np.sum(S * S))
    S *= t / q
    s = S - p * np.eye(3)
    return np.array([s[0, 0], s[1, 1], s[2, 2], s[0, 1], s[1, 2], s[0, 2]])


def _branch_cases(m):
    ref = Ref(m)
    pa = ref.pa(ref.eps0)
    pb = float(np.interp(ref.eps0, ref.hs, ref.hp))
    D = ref.d + pa * ref.tb
    return {
        "shear": (0.3 * pa if pa > 3 * ref.d else 0.2 * ref.d, None),
        "transition": (pa - 0.5 * ref.al * D * math.sin(ref.beta), None),
        "cap": (pa + 0.6 * (pb - pa), None),
    }


@pytest.mark.parametrize("make", [ch5, field])
@pytest.mark.parametrize("branch", ["shear", "transition", "cap"])
@pytest.mark.parametrize("lode", [None, 1])
def test_associated_return_is_scipy_closest_point(make, branch, lode):
    m = _flat(make, flow="associated")
    ref = Ref(m)
    pa = ref.pa(0.0)
    D = ref.d + pa * ref.tb
    if branch == "shear":
        p0 = 0.5 * pa
        t0 = ref.d + p0 * ref.tb
        # push outward along the shear-surface normal (so the closest point is on the shear segment)
        s_tr = _trial_for(m, p0 - 0.3 * t0 * ref.tb, t0 * 1.3, lode)
    elif branch == "transition":
        pc_, tc_ = pa, (1 - ref.al / math.cos(ref.beta)) * D
        ang = math.radians(90 - 0.5 * math.degrees(ref.beta))
        s_tr = _trial_for(m, pc_ - 3 * ref.al * D * math.cos(ang), tc_ + 3 * ref.al * D * math.sin(ang), lode)
    else:
        s_tr = _trial_for(m, pa + 0.8 * ref.R * D, 0.9 * ref.c * D, lode)
    C = ref.C
    deps = np.linalg.solve(C, s_tr)
    sig, st = kernel_step(m, np.zeros(6), deps)
    assert mat.BRANCH_NAMES[int(st[2])] == branch
    s_ref = closest_point(ref, s_tr, branch, 0.0)
    scale = np.max(np.abs(s_tr))
    assert np.max(np.abs(sig - s_ref)) < 2e-6 * scale
    # the kernel's point is on the surface (independent evaluation)
    f = {"shear": ref.Fs(sig), "cap": ref.Fc(sig, 0.0), "transition": ref.Ft(sig, 0.0)}[branch]
    assert abs(f) < 1e-8 * scale


def _abaqus_root(ref, s_tr, branch, eps_n, potential=None):
    """scipy root of the full return-mapping equations in tensor form, with hardening:
    sigma = sigma_tr - C : dl dG/dsigma, F(sigma, eps) = 0, eps = eps_n + dl dG/dp (compaction +).
    ``potential(s, e)``: G of the shear/transition branch (default Abaqus' G_s)."""
    if branch == "cap":
        F = lambda s, e: ref.Fc(s, e)
        G = lambda s, e: ref.Fc(s, e)
    elif branch == "shear":
        F = lambda s, e: ref.Fs(s)
        G = potential or (lambda s, e: ref.Gs(s, e))
    else:
        F = lambda s, e: ref.Ft(s, e)
        G = potential or (lambda s, e: ref.Gs(s, e))
    scale = np.max(np.abs(s_tr))

    def fun(x):
        s = x[:6] * scale
        dl, e = x[6], x[7]
        n = ref.grad(lambda y: G(y, e), s)
        dGdp = -np.sum(n[:3])     # dG/dp = -tr(dG/dsigma) (p = -tr sigma / 3)
        r1 = (s - s_tr + ref.C @ (dl * n)) / scale
        r2 = F(s, e) / scale
        r3 = e - eps_n - dl * dGdp
        return np.concatenate([r1, [r2, r3 * 10]])

    x0 = np.concatenate([s_tr / scale, [0.0, eps_n]])
    sol = root(fun, x0, method="lm", options=dict(xtol=1e-14, ftol=1e-14, maxiter=20000))
    return sol.x[:6] * scale, sol.x[7], np.max(np.abs(fun(sol.x)))


@pytest.mark.parametrize("make,branch,p_frac,t_frac", [
    (ch5, "cap", 3.0, 0.3),           # well beyond the cap: hardening over several table segments
    (ch5, "cap", 1.5, 0.8),
    (field, "cap", 1.4, 0.5),
    (field, "shear", 0.1, 1.5),
    (field, "shear", 0.4, 1.2),
    (ch5, "shear", 0.0, 1.4),
    (ch5, "shear", -1.0, 1.2),
    (field, "transition", 0.995, 1.05),
])
def test_abaqus_flow_with_hardening_matches_scipy_root(make, branch, p_frac, t_frac):
    m = make()
    ref = Ref(m)
    pa = ref.pa(ref.eps0)
    D = ref.d + pa * ref.tb
    if branch == "cap":
        s_tr = _trial_for(m, pa + p_frac * ref.R * D, t_frac * ref.c * D, 1)
    elif branch == "shear":
        p0 = p_frac * pa
        s_tr = _trial_for(m, p0, t_frac * (ref.d + p0 * ref.tb), 1)
    else:
        s_tr = _trial_for(m, p_frac * pa, t_frac * ref.c * D, 1)
    deps = np.linalg.solve(ref.C, s_tr)
    sig, st = kernel_step(m, np.zeros(6), deps)
    assert mat.BRANCH_NAMES[int(st[2])] == branch
    s_ref, e_ref, res = _abaqus_root(ref, s_tr, branch, ref.eps0)
    assert res < 1e-8
    scale = np.max(np.abs(s_tr))
    assert np.max(np.abs(sig - s_ref)) < 1e-5 * scale
    assert ref.eps0 + st[1] == pytest.approx(e_ref, abs=1e-8)


@pytest.mark.parametrize("tcut_frac", [1.0, 0.3])
def test_tension_and_apex_returns(tcut_frac):
    m0 = field()
    ref = Ref(m0)
    T = tcut_frac * ref.d / ref.tb
    m = field(tension_cutoff=T)
    Kb = m.props[4]
    # hydrostatic tension beyond the cut-off: returns to p = -T, t = 0 (apex or tension cut-off)
    sig, st = kernel_step(m, np.zeros(6), np.full(3, 2 * T / (3 * Kb)).tolist() + [0, 0, 0])
    p, q, t = invariants(sig)
    assert p == pytest.approx(-T, rel=1e-12) and q < 1e-9 * T
    assert mat.BRANCH_NAMES[int(st[2])] == ("corner" if tcut_frac == 1.0 else "tension")
    assert st[1] == pytest.approx(-T / Kb, rel=1e-12)     # dilation: (p_tr - p) / K with p_tr = -2T
    if tcut_frac < 1.0:
        # a trial in the cone of the two flow directions at the corner (p, t) = (-T, d - T tan b):
        # trial = corner + K l1 (dilation of the cut-off) + (K l2 dG_s/dp, 3G l2 dG_s/dt)
        pa, tc = ref.pa(0.0), ref.d - T * ref.tb
        gs = math.hypot((pa + T) * ref.tb, tc / ref.c)
        gp, gt = -(pa + T) * ref.tb ** 2 / gs, tc / ref.c ** 2 / gs
        G = m.props[5]
        l2 = 0.2 * tc / (3 * G * gt)
        s_tr = _trial_for(m, -T - Kb * 1e-4 + Kb * l2 * gp, tc + 3 * G * l2 * gt, 1)
        sig, st = kernel_step(m, np.zeros(6), np.linalg.solve(ref.C, s_tr))
        p, q, t = invariants(sig)
        assert mat.BRANCH_NAMES[int(st[2])] == "corner"
        assert p == pytest.approx(-T) and t == pytest.approx(tc, rel=1e-10)
        assert ref.Fs(sig) == pytest.approx(0.0, abs=1e-8 * ref.d)
        # the same trial without a separate cut-off (apex model) returns onto the shear surface
        sig, st = kernel_step(m0, np.zeros(6), np.linalg.solve(ref.C, s_tr))
        assert mat.BRANCH_NAMES[int(st[2])] == "shear"
        assert ref.Fs(sig) == pytest.approx(0.0, abs=1e-8 * ref.d)


# ---------------------------------------------------------------- robustness, energy
def _random_path(m, n=400, bias=0.0005, seed=11):
    """Large random strain increments (1 % per increment, hundreds of yield strains) with slow net compaction."""
    rng = np.random.default_rng(seed)
    sig = np.zeros(6)
    st = mat.initial_state()
    for _ in range(n):
        deps = rng.normal(size=6) * 0.01
        deps[:3] -= bias
        st_old = st.copy()
        mat.update_stress(m.props, sig, st, deps, np.eye(3), 1.0)
        yield sig, st, st_old


@pytest.mark.parametrize("make", [ch5, field])
@pytest.mark.parametrize("flow", ["abaqus", "associated", "dilatancy"])
def test_yield_satisfied_after_large_increments(make, flow):
    m = make(flow=flow, **FLOWKW[flow])
    ref = Ref(m)
    worst = 0.0
    counts = np.zeros(6, int)
    for sig, st, _ in _random_path(m):
        assert np.all(np.isfinite(sig))
        counts[int(st[2])] += 1
        eps = ref.eps0 + st[1]
        p, q, t = invariants(sig)
        scale = ref.d + abs(p) * ref.tb + 1.0
        pa = ref.pa(eps)
        # inside or on the composite surface
        if p >= pa:
            worst = max(worst, ref.Fc(sig, eps) / scale)
        else:
            worst = max(worst, ref.Fs(sig) / scale)
            D = ref.d + pa * ref.tb
            if p > pa - ref.al * D * math.sin(ref.beta) and t > (1 - ref.al / math.cos(ref.beta)) * D:
                worst = max(worst, ref.Ft(sig, eps) / scale)      # F_t is the surface above its centre
        assert p >= -m.props[12] * (1 + 1e-12)
        assert st[5] < 60          # the bracketed solver converged
    assert worst < 1e-8
    assert counts[1] > 0 and counts[3] > 0


@pytest.mark.parametrize("make", [ch5, field])
@pytest.mark.parametrize("flow", ["associated", "dilatancy"])
def test_dissipation_nonnegative_associated_flow(make, flow):
    """With associated flow and with the capped dilatancy the plastic dissipation increment
    sigma : d eps^p is >= 0 on every path."""
    m = make(flow=flow, **FLOWKW[flow])
    for sig, st, old in _random_path(m):
        assert st[0] - old[0] >= -1e-9 * (1.0 + abs(old[0]))
    for pc in (30e3, 300e3):
        diss = np.array([h[1][0] for h in _triaxial(m, pc, n=100)])
        assert np.all(np.diff(diss) >= -1e-9 * (1 + diss.max())) and diss[-1] > 0
    ref = Ref(m)
    amp = 3 * np.interp(ref.eps0, ref.hs, ref.hp) / m.props[4] / 50       # peaks at 3 x the initial p_b
    path = np.zeros((300, 6))
    path[:, :3] = (-1.0) ** (np.arange(300) // 50)[:, None] * -amp       # hydrostatic load/unload cycles
    path[:, 2] *= 1.5
    _, st = mat.run_strain_path(m, path)
    assert np.all(np.diff(st[:, 0]) >= -1e-12) and st[-1, 0] > 0


@pytest.mark.parametrize("make", [ch5, field])
def test_dissipation_abaqus_flow_sign_follows_potential(make):
    """Abaqus flow: >= 0 on the cap (associated there); on the shear/transition surfaces the increment is
    dl (p dG_s/dp + t dG_s/dt), negative exactly where the elliptic potential dilates faster than the
    friction angle: t^2 / c^2 < p (p_a - p) tan^2 beta (p well below the cap centre p_a)."""
    m = make()
    ref = Ref(m)
    seen_neg = 0
    for sig, st, old in _random_path(m):
        dw = st[0] - old[0]
        b = int(st[2])
        tol = 1e-9 * (1.0 + abs(old[0]))
        if b in (0, 3):
            assert dw >= -tol
        elif b in (1, 2):
            p, q, t = invariants(sig)
            pa = ref.pa(ref.eps0 + st[1])
            sgn = t ** 2 / ref.c ** 2 - p * (pa - p) * ref.tb ** 2
            if abs(dw) > tol and abs(sgn) > 1e-6 * t ** 2:
                assert np.sign(dw) == np.sign(sgn)
            seen_neg += dw < -tol
    assert seen_neg > 0            # the property is real for both soils on this path


@pytest.mark.parametrize("pc", [30e3, 300e3])
def test_dissipation_nonnegative_chapter5_triaxial_and_cycles(pc):
    m = ch5()
    diss = np.array([h[1][0] for h in _triaxial(m, pc, n=150)])
    assert np.all(np.diff(diss) >= -1e-9 * max(diss.max(), 1.0)) and diss[-1] > 0
    path = np.zeros((300, 6))
    path[:, :3] = (-1.0) ** (np.arange(300) // 50)[:, None] * -1e-4
    _, st = mat.run_strain_path(m, path)
    assert np.all(np.diff(st[:, 0]) >= -1e-12)


def test_cap_off_is_drucker_prager():
    m = field().with_cap(False)
    ref = Ref(field())
    pc = 5e6                                   # far beyond the cap of the cap-on model
    hist = _triaxial(m, pc, n=200, de=-1e-3)
    sig, st = hist[-1]
    p, q, t = invariants(sig)
    assert q == pytest.approx(ref.d + p * ref.tb, rel=1e-8)
    assert st[2] == 1


def test_nan_strain_gives_nan_stress():
    m = ch5()
    sig, st = kernel_step(m, np.full(6, -1e4) * [1, 1, 1, 0, 0, 0], [np.nan, 0, 0, 0, 0, 0])
    assert np.isnan(sig).any()


def test_wave_modulus_cap():
    m = ch5()
    E, nu = 50.5e6, 0.25
    assert mat.wave_modulus(m.props) == pytest.approx(E * (1 - nu) / ((1 + nu) * (1 - 2 * nu)))


# ---------------------------------------------------------------- capped dilatancy flow
def dil(make, psi_deg=9.2, cut=0.02, **kw):
    return make(flow="dilatancy", dilatancy_angle=math.radians(psi_deg), dilatancy_cutoff=cut, **kw)


def _potentials(ref, tpsi):
    """The dilatancy flow's potentials written in tensor form: shear G = t - p tan(psi); transition
    G = sqrt(s (p - p_a)^2 + (t - t_c)^2), s = tan(psi) / tan(beta) (an ellipse through the same centre)."""
    s_ = tpsi / ref.tb

    def shear(s, e):
        p, q, t = invariants(s, ref.K)
        return t - p * tpsi

    def trans(s, e):
        p, q, t = invariants(s, ref.K)
        pa = ref.pa(e)
        tc = (1 - ref.al / math.cos(ref.beta)) * (ref.d + pa * ref.tb)
        return math.sqrt(s_ * (p - pa) ** 2 + (t - tc) ** 2)

    return shear, trans


def _metric_ref(m, tpsi):
    """Ref whose energy norm has the bulk modulus K tan(psi)/tan(beta): the non-associated return with
    these potentials is the closest point in this metric (the correction C : m is normal to F in it)."""
    ref = Ref(m)
    mu = ref.E / (2 * (1 + ref.nu))
    kb = ref.E / (3 * (1 - 2 * ref.nu)) * tpsi / ref.tb
    C = np.zeros((6, 6))
    C[:3, :3] = kb - 2 * mu / 3
    C[np.arange(3), np.arange(3)] += 2 * mu
    C[3:, 3:] = np.eye(3) * 2 * mu
    ref.Cinv = np.linalg.inv(C)
    return ref


def test_dilatancy_psi_equal_beta_without_cutoff_is_associated():
    """psi = beta and no cut-off reproduce flow = "associated" (every branch, both soils, bit for bit)."""
    for make in (ch5, field):
        beta = math.degrees(math.atan(Ref(make()).tb))
        a = make(flow="associated")
        b = dil(make, psi_deg=beta, cut=math.inf)
        for seed in (3, 11):
            rng = np.random.default_rng(seed)
            path = rng.normal(size=(300, 6)) * 0.004
            path[:, :3] -= 0.0005
            sa, sta = mat.run_strain_path(a, path)
            sb, stb = mat.run_strain_path(b, path)
            assert len(set(sta[:, 2])) >= 3
            assert np.array_equal(sa, sb) and np.array_equal(sta, stb)


@pytest.mark.parametrize("make", [ch5, field])
@pytest.mark.parametrize("branch", ["shear", "transition"])
@pytest.mark.parametrize("psi_deg", [5.0, 9.2, 25.0])
@pytest.mark.parametrize("lode", [None, 1])
def test_dilatancy_return_is_scipy_closest_point_in_flow_metric(make, branch, psi_deg, lode):
    """Fixed cap: the kernel's shear and transition returns with the dilatancy potentials equal scipy's
    SLSQP minimum of the distance to the trial stress in the metric of the flow (bulk modulus scaled by
    tan(psi)/tan(beta)) subject to the surface; the point lies on the surface."""
    beta = math.degrees(math.atan(Ref(make()).tb))
    psi_deg = min(psi_deg, 0.9 * beta)
    m = _flat(make, flow="dilatancy", dilatancy_angle=math.radians(psi_deg), dilatancy_cutoff=math.inf)
    ref = Ref(m)
    tpsi = math.tan(math.radians(psi_deg))
    Kb, G = m.props[4], m.props[5]
    pa = ref.pa(0.0)
    D = ref.d + pa * ref.tb
    if branch == "shear":
        p0 = 0.5 * pa
        t0 = ref.d + p0 * ref.tb
        dl = 0.3 * t0 / (3 * G)
        p_tr, t_tr = p0 - Kb * dl * tpsi, t0 + 3 * G * dl            # only the placement of the trial
    else:
        th = 0.5 * ref.beta                                           # a point half-way along the arc
        rho = ref.al * D
        tc = (1 - ref.al / math.cos(ref.beta)) * D
        p0, t0 = pa - rho * math.sin(th), tc + rho * math.cos(th)
        dl = 2 * rho / (3 * G)
        p_tr = p0 - Kb * dl * tpsi / ref.tb * math.sin(th)
        t_tr = t0 + 3 * G * dl * math.cos(th)
    s_tr = _trial_for(m, p_tr, t_tr, lode)
    sig, st = kernel_step(m, np.zeros(6), np.linalg.solve(ref.C, s_tr))
    assert mat.BRANCH_NAMES[int(st[2])] == branch
    s_ref = closest_point(_metric_ref(m, tpsi), s_tr, branch, 0.0)
    scale = np.max(np.abs(s_tr))
    assert np.max(np.abs(sig - s_ref)) < 2e-6 * scale
    f = ref.Fs(sig) if branch == "shear" else ref.Ft(sig, 0.0)
    assert abs(f) < 1e-8 * scale
    assert st[1] < 0.0                                               # the shear surfaces dilate


@pytest.mark.parametrize("make,branch,p_frac,t_frac", [
    (field, "shear", 0.1, 1.5),
    (field, "shear", 0.4, 1.2),
    (ch5, "shear", 0.0, 1.4),
    (field, "transition", 0.995, 1.05),
    (ch5, "transition", 0.99, 1.02),
])
def test_dilatancy_flow_with_hardening_matches_scipy_root(make, branch, p_frac, t_frac):
    """Tabulated hardening (the cap softens with the dilation): the kernel equals scipy's root of the full
    8-unknown tensor system with the dilatancy potentials."""
    m = dil(make, psi_deg=9.2, cut=math.inf)
    ref = Ref(m)
    pa = ref.pa(ref.eps0)
    D = ref.d + pa * ref.tb
    if branch == "shear":
        p0 = p_frac * pa
        s_tr = _trial_for(m, p0, t_frac * (ref.d + p0 * ref.tb), 1)
    else:
        s_tr = _trial_for(m, p_frac * pa, t_frac * ref.c * D, 1)
    sig, st = kernel_step(m, np.zeros(6), np.linalg.solve(ref.C, s_tr))
    assert mat.BRANCH_NAMES[int(st[2])] == branch
    shear, trans = _potentials(ref, math.tan(math.radians(9.2)))
    s_ref, e_ref, res = _abaqus_root(ref, s_tr, branch, ref.eps0, shear if branch == "shear" else trans)
    assert res < 1e-8
    scale = np.max(np.abs(s_tr))
    assert np.max(np.abs(sig - s_ref)) < 1e-5 * scale
    assert ref.eps0 + st[1] == pytest.approx(e_ref, abs=1e-8)


@pytest.mark.parametrize("kap_n", [-0.0199, -0.02, -0.03])
def test_dilatancy_cutoff_return_matches_scipy_root(kap_n):
    """Crossing or beyond the cut-off: the kernel dilates at most to -eps_dil and returns onto F_s;
    scipy solves sigma = sigma_tr - C : (dl dt/dsigma + (dv/3) I), F_s = 0 with the dilation dv fixed
    at what the cut-off leaves (tensor form)."""
    m = dil(field, psi_deg=20.0, cut=0.02)
    ref = Ref(m)
    p0 = 80e3
    s_tr = _trial_for(m, p0, 5.0 * (ref.d + p0 * ref.tb), 1)
    sig, st = kernel_step(m, np.zeros(6), np.linalg.solve(ref.C, s_tr), eps_run=kap_n)
    assert mat.BRANCH_NAMES[int(st[2])] == "shear"
    kap = min(kap_n, -0.02)
    # without the cut-off the same increment dilates more than the cut-off leaves (the test means it)
    sig_nc, st_nc = kernel_step(dil(field, psi_deg=20.0, cut=math.inf), np.zeros(6),
                                np.linalg.solve(ref.C, s_tr), eps_run=kap_n)
    assert st_nc[1] < kap - 1e-4
    assert st[1] == pytest.approx(kap, abs=1e-15)
    scale = np.max(np.abs(s_tr))
    dv = -(kap - kap_n)                       # plastic volume change (dilation +)

    def fun(x):
        s = x[:6] * scale
        n = ref.grad(lambda y: invariants(y, ref.K)[2], s)
        dep = x[6] * n + dv / 3 * np.array([1, 1, 1, 0, 0, 0.0])
        return np.concatenate([(s - s_tr + ref.C @ dep) / scale, [ref.Fs(s) / scale]])

    sol = root(fun, np.concatenate([s_tr / scale, [0.0]]), method="lm", options=dict(xtol=1e-14, ftol=1e-14))
    assert np.max(np.abs(fun(sol.x))) < 1e-9
    assert np.max(np.abs(sig - sol.x[:6] * scale)) < 1e-6 * scale
    assert abs(ref.Fs(sig)) < 1e-8 * scale


def test_dilatancy_zero_angle_is_isochoric():
    m = dil(field, psi_deg=0.0, cut=math.inf)
    ref = Ref(m)
    s_tr = _trial_for(m, 100e3, 1.5 * (ref.d + 100e3 * ref.tb), 1)
    sig, st = kernel_step(m, np.zeros(6), np.linalg.solve(ref.C, s_tr))
    assert st[1] == 0.0 and st[2] == 1
    assert invariants(sig)[0] == pytest.approx(100e3, rel=1e-12)
    assert abs(ref.Fs(sig)) < 1e-8 * 1e5


@pytest.mark.parametrize("pc", [20e3, 60e3, 150e3])
def test_dilatancy_triaxial_closed_forms(pc):
    """Triaxial compression (lateral stress held): the path meets the same shear surface at the
    intersection with p = pc + q/3; while dilating, the plastic volumetric strain grows with the
    deviatoric plastic strain at exactly -tan(psi); it stops at the cut-off -eps_dil."""
    psi, cut = 9.2, 0.004
    m = dil(field, psi_deg=psi, cut=cut)
    ref = Ref(m)
    hist = _triaxial(m, pc, n=300, de=-1e-4)
    sig, st = hist[-1]
    p, q, t = invariants(sig)
    q_line = (ref.d + pc * ref.tb) / (1 - ref.tb / 3)
    assert q == pytest.approx(q_line, rel=1e-6) and st[2] == 1
    kap = np.array([h[1][1] for h in hist])
    eqd = np.array([h[1][3] for h in hist])
    flowing = (np.array([h[1][2] for h in hist]) == 1) & (kap > -cut + 1e-12)
    d_k, d_e = np.diff(kap)[flowing[1:] & flowing[:-1]], np.diff(eqd)[flowing[1:] & flowing[:-1]]
    assert len(d_k) > 5
    assert np.allclose(d_k / d_e, -math.tan(math.radians(psi)), rtol=1e-9)
    assert kap.min() == pytest.approx(-cut, abs=1e-14) and kap[-1] == pytest.approx(-cut, abs=1e-14)


@pytest.mark.parametrize("make", [ch5, field])
def test_dilatancy_hydrostatic_compression_follows_hardening_curve(make):
    """The cap stays associated: hydrostatic compression is the same as with the other flow rules."""
    n = 200
    path = np.zeros((n, 6))
    path[:, :3] = (-0.09 if make is ch5 else -0.05) / 3 / n
    sig_a, st_a = mat.run_strain_path(make(), path)
    sig, st = mat.run_strain_path(dil(make), path)
    ref = Ref(dil(make))
    p = -sig[:, :3].mean(axis=1)
    pl = st[:, 2] == 3
    assert pl.sum() > n // 2
    assert np.max(np.abs(p[pl] / np.interp(ref.eps0 + st[pl, 1], ref.hs, ref.hp) - 1)) < 1e-6
    assert np.array_equal(sig, sig_a) and np.array_equal(st, st_a)


def _random_increments(m, rng, n):
    """Random strain path: log-uniform magnitudes 1e-6 .. 1e-2, random direction, random volumetric bias."""
    sig = np.zeros(6)
    st = mat.initial_state()
    bias = rng.uniform(-1.0, 1.5) * 1e-3
    for _ in range(n):
        deps = rng.normal(size=6) * 10.0 ** rng.uniform(-6, -2)
        deps[:3] -= bias * rng.uniform(0, 1)
        old = st.copy()
        mat.update_stress(m.props, sig, st, deps, np.eye(3), 1.0)
        yield sig, st, old


def test_dilatancy_dissipation_nonnegative_property():
    """Property test: on random strain paths (40 paths x 300 increments over both soils, dilatancy angles
    0 ... beta and cut-offs 0.2 % ... none) every dissipation increment is >= 0 and every state
    satisfies the cut-off (shear dilation never takes kappa below -eps_dil unless it was below already)."""
    rng = np.random.default_rng(2026)
    neg = 0
    kinds = np.zeros(6, int)
    for k in range(40):
        make = (ch5, field)[k % 2]
        beta = math.degrees(math.atan(Ref(make()).tb))
        psi = rng.choice([0.0, 0.3 * beta, 9.2, 0.8 * beta, beta])
        cut = rng.choice([0.002, 0.02, math.inf])
        m = dil(make, psi_deg=min(psi, beta), cut=cut)
        for sig, st, old in _random_increments(m, rng, 300):
            dw = st[0] - old[0]
            kinds[int(st[2])] += 1
            neg += dw < -1e-9 * (1.0 + abs(old[0]))
            if int(st[2]) in (1, 2):
                assert st[1] >= min(old[1], -cut) - 1e-15
    assert neg == 0
    assert kinds[1] > 100 and kinds[2] > 0 and kinds[3] > 100


def _rolling_like(m, pc=20e3, cycles=10, n=30):
    """The rolling-like path with the horizontal stress held at -pc: total volumetric strain and kappa
    after each cycle (the vertical strain returns to zero every cycle), and the dissipation increments."""
    sig, st, de = mat.run_mixed_path(m, mat.rolling_like_path(cycles, n), 0, -pc,
                                     sig0=np.array([-pc, -pc, -pc, 0, 0, 0.0]))
    ev = np.cumsum(de[:, :3].sum(axis=1))[3 * n - 1::3 * n]
    assert np.allclose(np.cumsum(de[:, 2])[3 * n - 1::3 * n], 0.0, atol=1e-15)
    assert np.allclose(sig[:, 0], -pc, rtol=1e-6)
    return ev, st[3 * n - 1::3 * n, 1], np.diff(np.concatenate([[0.0], st[:, 0]]))


def test_dilatancy_rolling_like_path_volume_bounded():
    """Single element, compression + shear reversal cycles: with associated flow the soil dilates by the
    same amount every cycle (without bound); with the capped dilatancy the volume stops growing at the
    cut-off, and no increment dissipates negatively."""
    ev_a, kap_a, dw_a = _rolling_like(field(flow="associated"))
    ev_d, kap_d, dw_d = _rolling_like(dil(field, cut=0.01))
    grow_a = np.diff(ev_a)
    assert np.all(grow_a > 0.5 * grow_a[0]) and ev_a[-1] > 0.1        # > 10 % after 10 cycles, still growing
    assert kap_d.min() >= -0.01 - 1e-14 and kap_d[-1] == pytest.approx(-0.01, abs=1e-14)
    assert abs(ev_d[-1] - ev_d[-3]) < 1e-3 * abs(ev_d[-1])              # bounded: no growth once at the cut-off
    assert ev_d[-1] < 0.02
    assert np.all(dw_a >= -1e-9) and np.all(dw_d >= -1e-9)
