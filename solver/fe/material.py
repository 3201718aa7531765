"""Material kernels of the FE module: linear elastic, neo-Hookean, Modified Drucker-Prager/Cap.

Every material is one row ``props`` (length :data:`NPROPS`) of the engine's
``props_table`` and a state vector ``state`` (length :data:`NSTATE`) per
element.  The numba scalar kernels :func:`update_stress` and
:func:`wave_modulus` are what the engine calls inside its element loop; the
Python constructors :func:`linear_elastic`, :func:`neo_hookean`,
:func:`neo_hookean_c10` and :func:`mdpc` build the rows (validated).  The
equations, the return-mapping algorithm and its sources are in
``docs/fe_materials.md``.

Conventions (SI): Cauchy stress ``sig (6,)`` [Pa], tension positive, Voigt
order ``[xx, yy, zz, xy, yz, zx]``; strain increment ``deps (6,)`` = D dt with
tensor shear components; mean pressure ``p = -tr(sig)/3`` (compression
positive); Mises stress ``q``.

Property row (index: meaning):

====  ==================================================================
0     kind code: 0 linear elastic, 1 neo-Hookean, 2 MDPC cap, 3 neo-Hookean
      with cords (:func:`neo_hookean_cords`; its slots 6-14 are listed there)
1     density rho [kg/m^3]
2     Young's modulus E [Pa]
3     Poisson's ratio nu [-]
4     bulk modulus K = E / (3 (1 - 2 nu)) [Pa]
5     shear modulus G = E / (2 (1 + nu)) [Pa]
6     (cap) cohesion d [Pa] (seed eq. 5.6 "c")
7     (cap) tan(beta), beta the friction angle of the shear surface
8     (cap) cap eccentricity R [-]
9     (cap) transition surface parameter alpha [-]
10    (cap) flow stress ratio K [-]: strength in triaxial extension / compression (seed eq. 5.8:
      0.778 <= K <= 1; Willam-Warnke form: 0.5 <= K <= 1)
11    (cap) initial volumetric plastic strain eps_vol^pl|0 [-]
12    (cap) tension cut-off T [Pa]: p >= -T (T = d / tan(beta): the apex)
13    (cap) flow rule: 0 Abaqus (associated on the cap, elliptic
      non-associated potential on the shear and transition surfaces),
      1 associated everywhere, 2 capped dilatancy (associated on the cap,
      dilatancy angle psi <= beta on the shear and transition surfaces,
      dilatancy cut-off)
14    (cap) number n of points of the hardening curve (2 <= n <= NHARD)
15..  (cap) volumetric plastic strains of the curve (n values, increasing)
15+NHARD..  (cap) hydrostatic yield stresses p_b [Pa] of the curve
63    (cap) tan(psi), psi the dilatancy angle of the shear potential
      (flow 1: tan(beta); flow 0: unused)
64    (cap) dilatancy cut-off eps_dil [-]: shear dilation stops once the
      run's volumetric plastic strain reaches -eps_dil (1e30: none)
65    (cap) tan(psi) / tan(beta) (the transition potential's p-scaling)
66..69  (cap) derived constants of the kernels: cos(beta), sin(beta),
      c = 1 + alpha - alpha / cos(beta), 1 - alpha / cos(beta)
70    (cap) form of the deviatoric (Lode-angle) section, :data:`LODE_FORMS`: 0 seed eq. 5.8
      (Abaqus' third-invariant form), 1 Willam-Warnke's elliptic form (convex down to K = 1/2,
      so a Mohr-Coulomb section can be matched on both meridians)
71    reserved (0)
====  ==================================================================

State vector (index: meaning): 0 plastic dissipation per unit reference
volume [J/m^3]; 1 volumetric plastic strain accumulated in the run,
compaction positive (the cap is at ``eps_vol^pl = props[11] + state[1]``);
2 branch of the last update (0 elastic, 1 shear, 2 transition, 3 cap,
4 tension cut-off, 5 corner/apex); 3 equivalent deviatoric plastic strain
(sum of (q_trial - q) / 3G); 4 current cap position p_b [Pa]; 5 solver
iterations of the last return; 6, 7 unused (0).  A fresh element has all
zeros (:func:`initial_state`).

>>> import numpy as np
>>> m = linear_elastic(E=10e6, nu=0.25, rho=1800.0)
>>> sig = np.zeros(6); st = np.zeros(NSTATE)
>>> update_stress(m.props, sig, st, np.array([1e-4, 0, 0, 0, 0, 0.]), np.eye(3), 1e-5)
>>> round(float(sig[0]), 6), round(float(sig[1]), 6)   # (lambda + 2G) eps, lambda eps [Pa]
(1200.0, 400.0)
>>> float(wave_modulus(m.props)) / 1e6   # K + 4G/3 = lambda + 2G [MPa]
12.0
"""

import math
from dataclasses import dataclass

import numpy as np
from numba import prange

from .._jit import FASTMATH_ITER, kjit, njit, pjit
from ..errors import KimaValueError
from ..model import check_finite

__all__ = ["NSTATE", "NPROPS", "NHARD", "KIND_ELASTIC", "KIND_NEO_HOOKEAN", "KIND_MDPC",
           "KIND_CORD_NH", "neo_hookean_cords", "BRANCH_NAMES", "Material",
           "linear_elastic", "neo_hookean", "neo_hookean_c10", "mdpc",
           "initial_state", "update_stress", "wave_modulus", "update_stress_all", "mdpc_surfaces",
           "run_strain_path", "run_mixed_path", "rolling_like_path", "FLOW_CODES", "NO_CUTOFF",
           "PROP_KIND", "PROP_BULK", "PROP_SHEAR"]

#: Length of the per-element state vector.
NSTATE = 8
#: Largest number of points of a tabulated cap hardening curve.
NHARD = 24
#: Length of a material's property row.
NPROPS = 15 + 2 * NHARD + 9
KIND_ELASTIC = 0
KIND_NEO_HOOKEAN = 1
KIND_MDPC = 2
KIND_CORD_NH = 3
#: Names of the return-mapping branches recorded in ``state[2]``.
BRANCH_NAMES = ("elastic", "shear", "transition", "cap", "tension", "corner")

# property and state indices (one definition, used by the kernels)
_KIND, _RHO, _E, _NU, _KB, _G = 0, 1, 2, 3, 4, 5
_D, _TANB, _R, _ALPHA, _KFLOW, _EPS0, _TCUT, _FLOW, _NH, _H0 = 6, 7, 8, 9, 10, 11, 12, 13, 14, 15
_X0 = _H0 + 2 * NHARD
#: slots of the material kind and of the elastic bulk and shear moduli [Pa] in every material's
#: property row (the element kernel's tangent-scaled hourglass control reads them, solver/fe/element.py)
PROP_KIND, PROP_BULK, PROP_SHEAR = _KIND, _KB, _G
_TANPSI, _ECUT, _SPSI, _COSB, _SINB, _CC, _TCF = (_X0, _X0 + 1, _X0 + 2, _X0 + 3, _X0 + 4, _X0 + 5, _X0 + 6)
_LODE = _X0 + 7
_S_DISS, _S_EVOL, _S_BRANCH, _S_EQDEV, _S_PB, _S_ITER = 0, 1, 2, 3, 4, 5
#: deviatoric-section codes (props[70]) and the lowest flow stress ratio K each keeps convex
LODE_FORMS = {"seed": 0, "willam_warnke": 1}
LODE_K_MIN = {"seed": 0.778, "willam_warnke": 0.5}
#: flow-rule codes (props[13])
FLOW_CODES = {"abaqus": 0, "associated": 1, "dilatancy": 2}
#: "no dilatancy cut-off" as stored in props[64]
NO_CUTOFF = 1e30

_MAXIT = 60


# ---------------------------------------------------------------------------
# small helpers (scalar, allocation-free)
# ---------------------------------------------------------------------------
@kjit
def _det3(F):
    return (F[0, 0] * (F[1, 1] * F[2, 2] - F[1, 2] * F[2, 1])
            - F[0, 1] * (F[1, 0] * F[2, 2] - F[1, 2] * F[2, 0])
            + F[0, 2] * (F[1, 0] * F[2, 1] - F[1, 1] * F[2, 0]))


@kjit
def _elastic_trial(props, sig, deps):
    """sig += C : deps (hypoelastic, tensor shear components)."""
    kb = props[_KB]
    g2 = 2.0 * props[_G]
    ev = deps[0] + deps[1] + deps[2]
    lam_ev = (kb - g2 / 3.0) * ev
    sig[0] += lam_ev + g2 * deps[0]
    sig[1] += lam_ev + g2 * deps[1]
    sig[2] += lam_ev + g2 * deps[2]
    sig[3] += g2 * deps[3]
    sig[4] += g2 * deps[4]
    sig[5] += g2 * deps[5]


@kjit
def _neo_hookean_stress(props, sig, F):
    """Cauchy stress of the compressible neo-Hookean solid (Abaqus form) from F."""
    mu = props[_G]
    kb = props[_KB]
    J = _det3(F)
    # B = F F^T
    b00 = F[0, 0] * F[0, 0] + F[0, 1] * F[0, 1] + F[0, 2] * F[0, 2]
    b11 = F[1, 0] * F[1, 0] + F[1, 1] * F[1, 1] + F[1, 2] * F[1, 2]
    b22 = F[2, 0] * F[2, 0] + F[2, 1] * F[2, 1] + F[2, 2] * F[2, 2]
    b01 = F[0, 0] * F[1, 0] + F[0, 1] * F[1, 1] + F[0, 2] * F[1, 2]
    b12 = F[1, 0] * F[2, 0] + F[1, 1] * F[2, 1] + F[1, 2] * F[2, 2]
    b20 = F[2, 0] * F[0, 0] + F[2, 1] * F[0, 1] + F[2, 2] * F[0, 2]
    if not J > 0.0:
        for i in range(6):
            sig[i] = np.nan
        return
    # W = C10 (I1bar - 3) + (J - 1)^2 / D1                      # seed eq. 5.1
    # I1bar = J^(-2/3) I1, J = l1 l2 l3                          # seed eqs. 5.2, 5.3
    # mu = 2 C10, K = 2 / D1                                     # seed eqs. 5.4, 5.5
    # Cauchy: sigma = (2/J) dW/dB B = mu / J dev(Bbar) + K (J - 1) I,  Bbar = J^(-2/3) B
    f = mu / J * J ** (-2.0 / 3.0)
    tr3 = (b00 + b11 + b22) / 3.0
    pv = kb * (J - 1.0)
    sig[0] = f * (b00 - tr3) + pv
    sig[1] = f * (b11 - tr3) + pv
    sig[2] = f * (b22 - tr3) + pv
    sig[3] = f * b01
    sig[4] = f * b12
    sig[5] = f * b20


# ---------------------------------------------------------------------------
# neo-Hookean matrix with two cord families (rebar-like cord-rubber layer)
# ---------------------------------------------------------------------------
# property slots of KIND_CORD_NH (0-5 as every kind: the matrix's small-strain E, nu, K, G):
# 6 smeared cord modulus of family 1 [Pa] (E_cord A_R / (S t): per unit layer volume),
# 7-9 its unit direction a1 in the reference configuration, 10 family 2's modulus,
# 11-13 its direction a2, 14 the cords' modulus fraction in compression (0: slack, 1: as in tension).
_CF1, _CA1, _CF2, _CA2, _CCOMP = 6, 7, 10, 11, 14


@njit
def _cord_family(props, sig, F, kf, ka, J):
    """Add one cord family's Cauchy stress ``E (lam - 1) / (lam J) (F a0) x (F a0)``."""
    ef = props[kf]
    if ef == 0.0:
        return
    a0x, a0y, a0z = props[ka], props[ka + 1], props[ka + 2]
    ax = F[0, 0] * a0x + F[0, 1] * a0y + F[0, 2] * a0z
    ay = F[1, 0] * a0x + F[1, 1] * a0y + F[1, 2] * a0z
    az = F[2, 0] * a0x + F[2, 1] * a0y + F[2, 2] * a0z
    lam = math.sqrt(ax * ax + ay * ay + az * az)
    if lam < 1.0:
        ef *= props[_CCOMP]
    # W_f = E_f / 2 (lam - 1)^2 per reference volume; Kirchhoff tau = lam W_f' n x n, n = F a0 / lam
    c = ef * (lam - 1.0) / (lam * J)
    sig[0] += c * ax * ax
    sig[1] += c * ay * ay
    sig[2] += c * az * az
    sig[3] += c * ax * ay
    sig[4] += c * ay * az
    sig[5] += c * az * ax


@njit
def _cord_stress(props, sig, F):
    """Cauchy stress of the neo-Hookean matrix (seed eqs. 5.1-5.5) plus two cord families."""
    _neo_hookean_stress(props, sig, F)
    J = _det3(F)
    if not J > 0.0:
        return
    _cord_family(props, sig, F, _CF1, _CA1, J)
    _cord_family(props, sig, F, _CF2, _CA2, J)


# ---------------------------------------------------------------------------
# Modified Drucker-Prager/Cap (seed eqs. 5.6-5.11)
#
# Layout for speed (docs/fe_materials.md, "Performance"): the update reads the
# material constants once into the tuple ``c`` (:func:`_consts`) and the current
# segment of the hardening curve into the tuple ``h`` (:func:`_hrec`); the
# surface functions and the root iterations take only these scalars, so the
# iterations do no table search and touch no array.  The expressions are those
# of the earlier implementation (kept as ``solver.fe._mdpc_reference``), so a
# return whose bracket lies in one segment of the curve gives the same bits.
# ---------------------------------------------------------------------------
# positions in the constants tuple c
_CKB, _CG, _CD, _CTB, _CR, _CAL, _CKF, _CEPS0, _CTCUT, _CFLOW = 0, 1, 2, 3, 4, 5, 6, 7, 8, 9
_CTPSI, _CECUT, _CSPSI, _CCOSB, _CSINB, _CCC, _CTCF, _CRD, _CDEN, _CLODE = 10, 11, 12, 13, 14, 15, 16, 17, 18, 19


@kjit(inline="always")
def _consts(props):
    """The MDPC constants of a property row as one tuple (positions ``_C*``); rd = R d, den = 1 + R tan(beta)."""
    r = props[_R]
    return (props[_KB], props[_G], props[_D], props[_TANB], r, props[_ALPHA], props[_KFLOW], props[_EPS0],
            props[_TCUT], props[_FLOW], props[_TANPSI], props[_ECUT], props[_SPSI], props[_COSB],
            props[_SINB], props[_CC], props[_TCF], r * props[_D], 1.0 + r * props[_TANB], props[_LODE])


@kjit
def _hseg(props, eps, i0):
    """Segment of the hardening curve holding eps_vol^pl = eps: 0 below the first point, i in
    1..n-1 for e_(i-1) < eps <= e_i, n beyond the last point.  Segment i0 (the one of the last
    cap position) is checked first; otherwise a linear search (n <= NHARD is small)."""
    n = int(props[_NH])
    if 0 <= i0 <= n and (i0 == 0 or eps > props[_H0 + i0 - 1]) and (i0 == n or eps <= props[_H0 + i0]):
        return i0
    if eps <= props[_H0]:
        return 0
    for i in range(1, n):
        if eps <= props[_H0 + i]:
            return i
    return n


@kjit
def _hrec(props, i):
    """Segment i of the hardening curve as (e_a, e_b, p_a, p_b) [-, -, Pa, Pa]; the constant
    ends as (0, 1, p, p)."""
    n = int(props[_NH])
    if i <= 0:
        v = props[_H0 + NHARD]
        return (0.0, 1.0, v, v)
    if i >= n:
        v = props[_H0 + NHARD + n - 1]
        return (0.0, 1.0, v, v)
    return (props[_H0 + i - 1], props[_H0 + i], props[_H0 + NHARD + i - 1], props[_H0 + NHARD + i])


@kjit(inline="always")
def _pb_seg(h, eps):
    """Hydrostatic yield stress p_b(eps_vol^pl) [Pa] on segment h: piecewise linear, constant outside the table."""
    return h[2] + (h[3] - h[2]) * (eps - h[0]) / (h[1] - h[0])


@kjit(inline="always")
def _pa_seg(c, h, kap):
    """Cap centre p_a(kappa) = (p_b - R d) / (1 + R tan(beta)) [Pa] (Abaqus DP/Cap) on segment h."""
    return (_pb_seg(h, c[_CEPS0] + kap) - c[_CRD]) / c[_CDEN]


@kjit
def _hard_pb(props, eps):
    """Hydrostatic yield stress p_b(eps_vol^pl) [Pa]: piecewise linear, constant outside the table."""
    return _pb_seg(_hrec(props, _hseg(props, eps, 0)), eps)


@kjit
def _cap_pa(props, kap):
    """Cap centre p_a(kappa) [Pa] (:func:`_pa_seg`) with the segment looked up."""
    c = _consts(props)
    return _pa_seg(c, _hrec(props, _hseg(props, c[_CEPS0] + kap, 0)), kap)


@kjit(inline="always")
def _lode_factor(kf, form, s0, s1, s2, s3, s4, s5, q):
    """g = t / q [-] at the deviator s [Pa] (Mises stress q [Pa]): the deviatoric section of the shear
    surface, t = q in triaxial compression and t = q / K in triaxial extension (kf = K).

    ``form`` 0: seed eq. 5.8 with (r/q)^3 = 27/2 det(s) / q^3 (r the third deviatoric invariant);
    1: Willam-Warnke's elliptic section, g = r_c / r(theta) with the Lode angle theta from the
    extension meridian, cos(3 theta) = (r/q)^3 (docs/fe_materials.md, "The Lode-angle section").
    """
    if kf == 1.0 or q <= 0.0:
        return 1.0
    det = (s0 * s1 * s2 + 2.0 * s3 * s4 * s5 - s0 * s4 * s4 - s1 * s5 * s5 - s2 * s3 * s3)
    xi = 13.5 * det / (q * q * q)  # (r / q)^3
    if xi > 1.0:
        xi = 1.0
    elif xi < -1.0:
        xi = -1.0
    if form == 0.0:
        return 0.5 * (1.0 + 1.0 / kf - (1.0 - 1.0 / kf) * xi)  # seed eq. 5.8
    # Willam-Warnke: r / r_c = (2 (1-e^2) cos th + (2e-1) sqrt(4 (1-e^2) cos^2 th + 5e^2 - 4e))
    #                          / (4 (1-e^2) cos^2 th + (1-2e)^2),  e = K, cos 3 th = xi
    c1 = math.cos(math.acos(xi) / 3.0)
    a = 1.0 - kf * kf
    w = 4.0 * a * c1 * c1
    rr = (2.0 * a * c1 + (2.0 * kf - 1.0) * math.sqrt(w + 5.0 * kf * kf - 4.0 * kf)) / (w + (1.0 - 2.0 * kf) ** 2)
    return 1.0 / rr


@kjit(inline="always")
def _t_top(c, p, pa):
    """Upper boundary t(p) of the shear surface + transition arc for p <= p_a [Pa]."""
    d = c[_CD]
    tb = c[_CTB]
    dd = d + pa * tb
    rho = c[_CAL] * dd
    if p <= pa - rho * c[_CSINB]:
        return d + p * tb                                     # seed eq. 5.6, F_s = 0
    dp = p - pa
    w = rho * rho - dp * dp
    if w < 0.0:
        w = 0.0
    return c[_CTCF] * dd + math.sqrt(w)                        # transition surface F_t = 0


@kjit(inline="always")
def _cap_t(c, p, pa):
    """t on the cap F_c = 0 (seed eq. 5.7) at pressure p >= p_a [Pa]."""
    r = c[_CR]
    rd = r * (c[_CD] + pa * c[_CTB])
    w = rd * rd - (p - pa) * (p - pa)
    if w < 0.0:
        w = 0.0
    return c[_CCC] / r * math.sqrt(w)


@kjit(inline="always")
def _cap_f(c, p, t, pa):
    """Cap yield function F_c of seed eq. 5.7 [Pa]."""
    r = c[_CR]
    a = r * t / c[_CCC]
    return math.sqrt((p - pa) * (p - pa) + a * a) - r * (c[_CD] + pa * c[_CTB])


@kjit(inline="always")
def _return_t(c, mode, p, pa, dk, t_tr, g3):
    """t after a return with volumetric plastic strain dk ending at pressure p (cap centre pa).

    The multiplier mu follows from the p equation; where it is not positive (the
    bracket end p -> p_a) its limit mu -> inf is used.
    """
    tb = c[_CTB]
    cc = c[_CCC]
    dp = p - pa
    if dk == 0.0:
        return t_tr
    if mode == 1:
        # G_s = sqrt(((p_a - p) tan b)^2 + (t / c)^2):  (p - p_a)(1 + K tan^2 b mu) = p_tr - p_a,
        # t (1 + 3G g^2 mu / c^2) = t_tr
        if dp < 0.0 and dk < 0.0:
            return t_tr / (1.0 + g3 * (dk / (tb * tb * dp)) / (cc * cc))
        return 0.0
    if mode == 2:
        # G_c = F_c (associated): (p - p_a)(1 + K mu) = p_tr - p_a, t (1 + 3G g^2 mu R^2 / c^2) = t_tr
        r = c[_CR]
        if dp > 0.0 and dk > 0.0:
            return t_tr / (1.0 + g3 * (dk / dp) * (r / cc) * (r / cc))
        return 0.0
    # mode 3: transition, potential sqrt(s (p - p_a)^2 + (t - t_c)^2) centred on the circle's centre
    # (p_a, t_c), s = tan(psi) / tan(beta) (s = 1: associated): (p - p_a)(1 + K s mu) = p_tr - p_a,
    # (t - t_c)(1 + 3G g^2 mu) = t_tr - t_c
    tc = c[_CTCF] * (c[_CD] + pa * tb)
    if dp < 0.0 and dk < 0.0:
        return tc + (t_tr - tc) / (1.0 + g3 * dk / (c[_CSPSI] * dp))
    return tc


@kjit(inline="always")
def _surface_residual(c, mode, p, t, pa):
    """Yield function of the return's surface: 1 shear+transition (t - t_top), 2 cap, 3 transition."""
    if mode == 1:
        return t - _t_top(c, p, pa)
    if mode == 2:
        return _cap_f(c, p, t, pa)
    dd = c[_CD] + pa * c[_CTB]
    tc = c[_CTCF] * dd
    return math.sqrt((p - pa) * (p - pa) + (t - tc) * (t - tc)) - c[_CAL] * dd


@kjit(inline="always")
def _residual(c, h, mode, kap, kap_n, p_tr, t_tr, g3):
    """Residual of a one-parameter return (parameter: kappa, the volumetric plastic strain), the
    hardening curve's segment h holding kappa.

    Every return has p = p_tr - K (kappa - kappa_n) (the volumetric part of the
    elastic predictor/plastic corrector).  mode 0: p - p_a(kappa) (the end of
    the bracket, where the flow becomes purely deviatoric); 1: Abaqus potential
    G_s on the shear/transition surfaces, residual t - t_top(p); 2: cap
    (associated), residual F_c; 3: associated transition, residual F_t.
    ``g3`` = 3 G g^2.
    """
    p = p_tr - c[_CKB] * (kap - kap_n)
    pa = _pa_seg(c, h, kap)
    if mode == 0:
        return p - pa
    return _surface_residual(c, mode, p, _return_t(c, mode, p, pa, kap - kap_n, t_tr, g3), pa)


@kjit(inline="always")
def _residual_d(c, h, mode, kap, kap_n, p_tr, t_tr, g3):
    """:func:`_residual` and its derivative with respect to kappa on segment h of the hardening
    curve (where p_a is linear in kappa); (residual [Pa], d residual / d kappa [Pa])."""
    tb = c[_CTB]
    dk = kap - kap_n
    p = p_tr - c[_CKB] * dk
    pa = _pa_seg(c, h, kap)
    dpa = (h[3] - h[2]) / (h[1] - h[0]) / c[_CDEN]                  # d p_a / d kappa
    dp = p - pa
    ddp = -c[_CKB] - dpa                                            # d (p - p_a) / d kappa
    if mode == 0:
        return dp, ddp
    du = (dp - dk * ddp) / (dp * dp)                                # d (dk / dp) / d kappa
    if mode == 2:
        # cap: t = t_tr / (1 + 3G g^2 (R/c)^2 dk / dp) (_return_t), F_c of seed eq. 5.7
        r = c[_CR]
        rc = r / c[_CCC]
        if dp > 0.0 and dk >= 0.0:
            w = 1.0 + g3 * (dk / dp) * rc * rc
            t = t_tr / w
            dt = -t * g3 * rc * rc * du / w
        else:
            t = t_tr if dk == 0.0 else 0.0
            dt = 0.0
        a = rc * t
        sq = math.sqrt(dp * dp + a * a)
        f = sq - r * (c[_CD] + pa * tb)
        df = (dp * ddp + a * rc * dt) / sq - r * tb * dpa if sq > 0.0 else 0.0
        return f, df
    dd = c[_CD] + pa * tb
    if mode == 1:
        # Abaqus G_s: t = t_tr / (1 + 3G g^2 dk / (tan^2 b c^2 dp)), residual t - t_top(p)
        gam = g3 / (tb * tb) / (c[_CCC] * c[_CCC])
        if dp < 0.0 and dk <= 0.0:
            w = 1.0 + gam * (dk / dp)
            t = t_tr / w
            dt = -t * gam * du / w
        else:
            t = t_tr if dk == 0.0 else 0.0
            dt = 0.0
        rho = c[_CAL] * dd
        if p <= pa - rho * c[_CSINB]:
            return t - (c[_CD] + p * tb), dt + tb * c[_CKB]        # shear line, seed eq. 5.6
        w2 = rho * rho - dp * dp
        if w2 < 0.0:
            w2 = 0.0
        sw = math.sqrt(w2)
        dtop = c[_CTCF] * tb * dpa
        if sw > 0.0:
            dtop += (rho * c[_CAL] * tb * dpa - dp * ddp) / sw
        return t - (c[_CTCF] * dd + sw), dt - dtop                 # transition arc
    # mode 3: transition potential centred on the circle's centre (p_a, t_c)
    tc = c[_CTCF] * dd
    dtc = c[_CTCF] * tb * dpa
    gs = g3 / c[_CSPSI]
    if dp < 0.0 and dk <= 0.0:
        w = 1.0 + gs * (dk / dp)
        t = tc + (t_tr - tc) / w
        dt = dtc - dtc / w - (t_tr - tc) * gs * du / (w * w)
    elif dk == 0.0:
        t = t_tr
        dt = 0.0
    else:
        t = tc
        dt = dtc
    sq = math.sqrt(dp * dp + (t - tc) * (t - tc))
    f = sq - c[_CAL] * dd
    df = (dp * ddp + (t - tc) * (dt - dtc)) / sq - c[_CAL] * tb * dpa if sq > 0.0 else 0.0
    return f, df


@kjit(fastmath=FASTMATH_ITER)
def _newton(c, h, mode, lo, hi, flo, fhi, kap_n, p_tr, t_tr, g3, xtol, ftol, x0):
    """Root of :func:`_residual` in the bracket [lo, hi] on one segment h of the hardening curve;
    (root, iterations).

    Newton steps with the analytic derivative (:func:`_residual_d`) inside the shrinking
    bracket, from x0 if it lies inside (a first Newton step from the trial end), else from the
    regula falsi point; a step that leaves the bracket, or did not halve the residual, is
    replaced by the regula falsi point of the bracket (Illinois-weighted), and that by the
    midpoint where it falls outside.  Stops at |residual| <= ftol or a bracket narrower than xtol.
    """
    if abs(flo) <= ftol:
        return lo, 0
    if abs(fhi) <= ftol:
        return hi, 0
    x = (lo * fhi - hi * flo) / (fhi - flo)
    if not (x > min(lo, hi) and x < max(lo, hi)):
        x = 0.5 * (lo + hi)
    elif mode == 0:
        return x, 1          # p - p_a is linear on one segment: the regula falsi point is its root
    if x0 > min(lo, hi) and x0 < max(lo, hi):
        x = x0
    fold = max(abs(flo), abs(fhi))
    side = 0
    for it in range(1, _MAXIT + 1):
        fx, dfx = _residual_d(c, h, mode, x, kap_n, p_tr, t_tr, g3)
        if abs(fx) <= ftol:
            return x, it
        if (fx > 0.0) == (fhi > 0.0):
            hi, fhi = x, fx
            if side == 1:
                flo *= 0.5
            side = 1
        else:
            lo, flo = x, fx
            if side == -1:
                fhi *= 0.5
            side = -1
        if abs(hi - lo) <= xtol:
            return x, it
        xn = x - fx / dfx if (dfx != 0.0 and abs(fx) <= 0.5 * fold) else lo
        fold = abs(fx)
        if not (xn > min(lo, hi) and xn < max(lo, hi)):
            xn = (lo * fhi - hi * flo) / (fhi - flo)
            if not (xn > min(lo, hi) and xn < max(lo, hi)):
                xn = 0.5 * (lo + hi)
        x = xn
    return x, _MAXIT


@kjit(fastmath=FASTMATH_ITER)
def _root(props, c, mode, lo, hi, flo, fhi, kap_n, p_tr, t_tr, g3, xtol, ftol, i0, x0):
    """Bracketed root of :func:`_residual` in [lo, hi] (lo <= hi); (root, iterations); i0 the
    segment of the hardening curve at kappa_n (checked first), x0 a first guess (NaN: none).

    Where the bracket spans breakpoints of the hardening curve, the residual is
    evaluated at them (one iteration each) up to the first sign change, and
    :func:`_newton` runs on that one segment (the residual is smooth there).
    """
    if abs(flo) <= ftol:
        return lo, 0
    if abs(fhi) <= ftol:
        return hi, 0
    eps0 = c[_CEPS0]
    ia = _hseg(props, eps0 + lo, i0)
    ib = _hseg(props, eps0 + hi, i0)
    its = 0
    while ia < ib:
        kb_ = props[_H0 + ia] - eps0          # kappa at the upper end of segment ia
        if kb_ <= lo:                         # lo on that breakpoint (up to round-off)
            ia += 1
            continue
        if kb_ >= hi:                         # hi on it: [lo, hi] lies in segment ia
            break
        h = _hrec(props, ia)
        fb = _residual(c, h, mode, kb_, kap_n, p_tr, t_tr, g3)
        its += 1
        if abs(fb) <= ftol:
            return kb_, its
        if (fb > 0.0) != (flo > 0.0):
            x, it = _newton(c, h, mode, lo, kb_, flo, fb, kap_n, p_tr, t_tr, g3, xtol, ftol, x0)
            return x, its + it
        lo, flo = kb_, fb
        ia += 1
    x, it = _newton(c, _hrec(props, ia), mode, lo, hi, flo, fhi, kap_n, p_tr, t_tr, g3, xtol, ftol, x0)
    return x, its + it


@kjit(inline="always")
def _res_at(props, c, mode, kap, kap_n, p_tr, t_tr, g3, i0):
    """:func:`_residual` with the segment of kappa looked up (segment i0 checked first)."""
    return _residual(c, _hrec(props, _hseg(props, c[_CEPS0] + kap, i0)), mode, kap, kap_n, p_tr, t_tr, g3)


@kjit(fastmath=FASTMATH_ITER)
def _shear_solve(props, c, mode, fy, p_tr, t_tr, kap_n, pa_n, g3, xtol, ftol, i0):
    """Shear/transition return with an elliptic potential centred on the cap (mode 1 Abaqus' G_s,
    3 the transition circle's potential): bracket kappa in [kappa*, kappa_n], solve; (kap, p, t, iters)."""
    kb = c[_CKB]
    lo0 = kap_n - (pa_n - p_tr) / kb
    fl0 = _res_at(props, c, 0, lo0, kap_n, p_tr, t_tr, g3, i0)
    ks, it0 = _root(props, c, 0, lo0, kap_n, fl0, p_tr - pa_n, kap_n, p_tr, t_tr, g3, xtol, ftol, i0, np.nan)
    if mode == 1:
        f0 = fy
    else:
        dd = c[_CD] + pa_n * c[_CTB]
        tc = c[_CTCF] * dd
        f0 = math.sqrt((p_tr - pa_n) ** 2 + (t_tr - tc) ** 2) - c[_CAL] * dd
    fks = _res_at(props, c, mode, ks, kap_n, p_tr, t_tr, g3, i0)
    _f, df0 = _residual_d(c, _hrec(props, i0), mode, kap_n, kap_n, p_tr, t_tr, g3)   # slope at the trial end
    kap, it1 = _root(props, c, mode, ks, kap_n, fks, f0, kap_n, p_tr, t_tr, g3, xtol, ftol, i0, kap_n - f0 / df0)
    p = p_tr - kb * (kap - kap_n)
    pa = _pa_seg(c, _hrec(props, _hseg(props, c[_CEPS0] + kap, i0)), kap)
    if abs(ks - kap_n) > 1e-9 * (1e-3 + abs(kap_n)):
        t = _return_t(c, mode, p, pa, kap - kap_n, t_tr, g3)
    else:
        t = _t_top(c, p, pa)  # trial at the cap top: no volumetric flow
    return kap, p, t, it0 + it1


@kjit(inline="always")
def _mdpc_update(props, sig, state, deps, F):
    c = _consts(props)
    kb = c[_CKB]
    gm = c[_CG]
    d = c[_CD]
    tb = c[_CTB]
    tcut = c[_CTCUT]
    eps0 = c[_CEPS0]
    _elastic_trial(props, sig, deps)
    p_tr = -(sig[0] + sig[1] + sig[2]) / 3.0
    s0 = sig[0] + p_tr
    s1 = sig[1] + p_tr
    s2 = sig[2] + p_tr
    s3 = sig[3]
    s4 = sig[4]
    s5 = sig[5]
    q_tr = math.sqrt(1.5 * (s0 * s0 + s1 * s1 + s2 * s2 + 2.0 * (s3 * s3 + s4 * s4 + s5 * s5)))
    g = _lode_factor(c[_CKF], c[_CLODE], s0, s1, s2, s3, s4, s5, q_tr)
    t_tr = g * q_tr
    kap_n = state[_S_EVOL]
    i_n = _hseg(props, eps0 + kap_n, 0)
    hn = _hrec(props, i_n)
    pa_n = _pa_seg(c, hn, kap_n)
    ftol = 1e-11 * (d + abs(p_tr) * (1.0 + tb) + t_tr + 1.0)
    # --- elastic check against the composite surface at kappa_n
    if p_tr >= pa_n:
        fy = _cap_f(c, p_tr, t_tr, pa_n)
    else:
        fy = t_tr - _t_top(c, p_tr, pa_n)
    if fy <= ftol and p_tr >= -tcut - ftol:
        state[_S_BRANCH] = 0.0
        state[_S_PB] = _pb_seg(hn, eps0 + kap_n)
        state[_S_ITER] = 0.0
        return
    if math.isnan(fy):
        # NaN in the trial stress or in the cap position: NaN stress, for the engine's check
        for i in range(6):
            sig[i] = np.nan
        return
    g3 = 3.0 * gm * g * g
    xtol = 1e-16 + 1e-14 * abs(kap_n)
    alpha = c[_CAL]
    cosb = c[_CCOSB]
    iters = 0
    branch = 0
    p = p_tr
    t = t_tr
    kap = kap_n
    if p_tr >= pa_n:
        # ---- cap (associated flow, consistent hardening): kappa in [kappa_n, kappa*]
        branch = 3
        hi0 = kap_n + (p_tr - pa_n) / kb
        fh0 = _res_at(props, c, 0, hi0, kap_n, p_tr, t_tr, g3, i_n)
        ks, it0 = _root(props, c, 0, kap_n, hi0, p_tr - pa_n, fh0, kap_n, p_tr, t_tr, g3, xtol, ftol, i_n, np.nan)
        fks = _res_at(props, c, 2, ks, kap_n, p_tr, t_tr, g3, i_n)
        # first Newton step from the trial end kappa_n (F_c = fy there; its slope in closed form,
        # _residual_d at dk = 0 with sqrt((p - p_a)^2 + (R t / c)^2) = fy + R (d + p_a tan b))
        r = c[_CR]
        rc = r / c[_CCC]
        dp0 = p_tr - pa_n
        dpa0 = (hn[3] - hn[2]) / (hn[1] - hn[0]) / c[_CDEN]
        df0 = ((dp0 * (-kb - dpa0) - rc * t_tr * rc * t_tr * g3 * rc * rc / dp0) / (fy + r * (d + pa_n * tb))
               - r * tb * dpa0)
        kap, it1 = _root(props, c, 2, kap_n, ks, fy, fks, kap_n, p_tr, t_tr, g3, xtol, ftol, i_n, kap_n - fy / df0)
        iters = it0 + it1
        p = p_tr - kb * (kap - kap_n)
        pa = _pa_seg(c, _hrec(props, _hseg(props, eps0 + kap, i_n)), kap)
        if abs(ks - kap_n) > 1e-9 * (1e-3 + abs(kap_n)):
            t = _return_t(c, 2, p, pa, kap - kap_n, t_tr, g3)
        else:
            t = _cap_t(c, p, pa)      # trial at the cap top: no volumetric flow
    elif fy > ftol:
        # ---- shear surface / transition surface
        if c[_CFLOW] == 0.0:
            # Abaqus' elliptic potential G_s centred on the cap: one bracketed solve
            kap, p, t, iters = _shear_solve(props, c, 1, fy, p_tr, t_tr, kap_n, pa_n, g3, xtol, ftol, i_n)
        else:
            # associated (psi = beta) or capped dilatancy (psi <= beta, cut-off at -eps_dil)
            tpsi = c[_CTPSI]
            kap_cut = -c[_CECUT]
            if kap_cut > kap_n or tpsi == 0.0:
                kap_cut = kap_n                 # no dilation left (or psi = 0): isochoric return
            if kap_cut == kap_n:
                kap = kap_n
                p = p_tr
                t = _t_top(c, p_tr, pa_n)       # F does not move (kappa fixed): closed form
            else:
                # shear line with G = t - p tan(psi): closed form (F_s does not depend on kappa)
                dl = fy / (g3 + kb * tb * tpsi)
                p = p_tr + kb * dl * tpsi
                t = t_tr - g3 * dl
                kap = kap_n - dl * tpsi
                pa = _cap_pa(props, kap)
                if p > pa - alpha * (d + pa * tb) * tb * cosb:
                    # transition: potential sqrt(s (p - p_a)^2 + (t - t_c)^2), s = tan(psi)/tan(beta)
                    kap, p, t, iters = _shear_solve(props, c, 3, fy, p_tr, t_tr, kap_n, pa_n, g3, xtol, ftol, i_n)
                if kap < kap_cut:
                    # dilatancy cut-off reached within the increment: dilation up to -eps_dil, then
                    # isochoric flow; the point returns onto the surface at that cap position
                    kap = kap_cut
                    p = p_tr - kb * (kap - kap_n)
                    t = _t_top(c, p, _cap_pa(props, kap))
        pa = _pa_seg(c, _hrec(props, _hseg(props, eps0 + kap, i_n)), kap)
        branch = 1 if p <= pa - alpha * (d + pa * tb) * tb * cosb else 2
    if p < -tcut + ftol / tb:
        # ---- tension cut-off p = -T, or the corner with the shear surface (the apex if T = d/tan b);
        # a return that ends within the solver tolerance of p = -T is at the corner
        p = -tcut
        kap = kap_n + (p_tr - p) / kb
        tlim = d - tcut * tb
        if t_tr <= tlim and tlim > ftol:
            t = t_tr
            branch = 4
        else:
            t = tlim if tlim > 0.0 else 0.0
            branch = 5
    # ---- stress, dissipation, state
    q = t / g
    if q < 0.0:
        q = 0.0
    elif q > q_tr:
        q = q_tr
    fac = q / q_tr if q_tr > 0.0 else 0.0
    sig[0] = s0 * fac - p
    sig[1] = s1 * fac - p
    sig[2] = s2 * fac - p
    sig[3] = s3 * fac
    sig[4] = s4 * fac
    sig[5] = s5 * fac
    dkap = kap - kap_n
    dw = q * (q_tr - q) / (3.0 * gm) + p * dkap      # sigma : d eps^p (current volume)
    J = _det3(F)
    state[_S_DISS] += J * dw
    state[_S_EVOL] = kap
    state[_S_BRANCH] = branch
    state[_S_EQDEV] += (q_tr - q) / (3.0 * gm)
    state[_S_PB] = _pb_seg(_hrec(props, _hseg(props, eps0 + kap, i_n)), eps0 + kap)
    state[_S_ITER] = iters


# ---------------------------------------------------------------------------
# public kernels
# ---------------------------------------------------------------------------
@kjit
def update_stress(props, sig, state, deps, F, dt):
    """Update the Cauchy stress and the state of one material point in place.

    Parameters
    ----------
    props : ndarray (NPROPS,)
        Material row (module docstring).
    sig : ndarray (6,)
        Cauchy stress [Pa], tension positive, ``[xx, yy, zz, xy, yz, zx]``; on
        entry the (objectively rotated) stress of the last step, on exit the new one.
    state : ndarray (NSTATE,)
        Material state (module docstring), updated in place.
    deps : ndarray (6,)
        Strain increment D dt [-], tensor shear components.
    F : ndarray (3, 3)
        Deformation gradient at the element centre [-] (neo-Hookean stress;
        det F converts the dissipation to the reference volume).
    dt : float
        Time step [s] (no rate terms in these materials).
    """
    kind = int(props[_KIND])
    if kind == KIND_ELASTIC:
        _elastic_trial(props, sig, deps)
    elif kind == KIND_NEO_HOOKEAN:
        _neo_hookean_stress(props, sig, F)
    elif kind == KIND_CORD_NH:
        _cord_stress(props, sig, F)
    else:
        _mdpc_update(props, sig, state, deps, F)


@kjit
def wave_modulus(props):
    """P-wave modulus M = K + 4G/3 [Pa] of the material's elastic response.

    For the neo-Hookean solid it is the small-strain value (its tangent grows in
    compression: the engine's time-step safety factor covers it).

    Parameters
    ----------
    props : ndarray (NPROPS,)

    Returns
    -------
    float
    """
    if int(props[_KIND]) == KIND_CORD_NH:
        return props[_KB] + 4.0 / 3.0 * props[_G] + props[_CF1] + props[_CF2]
    return props[_KB] + 4.0 / 3.0 * props[_G]


@pjit
def update_stress_all(props_table, elem_mat, sig, state, deps, F, dt):
    """Array kernel: :func:`update_stress` for every element (``prange``).

    Parameters
    ----------
    props_table : ndarray (nmat, NPROPS)
    elem_mat : ndarray (ne,) int64
    sig : ndarray (ne, 6)
        Stress [Pa], updated in place.
    state : ndarray (ne, NSTATE)
    deps : ndarray (ne, 6)
        Strain increments [-].
    F : ndarray (ne, 3, 3)
        Deformation gradients [-].
    dt : float
        Time step [s].
    """
    for e in prange(sig.shape[0]):
        update_stress(props_table[elem_mat[e]], sig[e], state[e], deps[e], F[e], dt)


@njit
def _run_path(props, deps_path, F_path, sig0, state0, sig_out, state_out):
    sig = sig0.copy()
    st = state0.copy()
    for k in range(deps_path.shape[0]):
        update_stress(props, sig, st, deps_path[k], F_path[k], 1.0)
        sig_out[k] = sig
        state_out[k] = st


def run_strain_path(material, deps_path, F_path=None, sig0=None, state0=None):
    """Drive one material point along a path of strain increments (a 'single-element' test).

    Parameters
    ----------
    material : Material or ndarray (NPROPS,)
    deps_path : array_like (n, 6)
        Strain increments [-], tensor shear components.
    F_path : array_like (n, 3, 3), optional
        Deformation gradient after each increment [-]; default: the identity
        (small strain) for the increment materials.  Required for the neo-Hookean solid.
    sig0 : array_like (6,), optional
        Initial stress [Pa] (default 0).
    state0 : array_like (NSTATE,), optional
        Initial state (default zeros).

    Returns
    -------
    sig : ndarray (n, 6)
        Stress after each increment [Pa].
    state : ndarray (n, NSTATE)
        State after each increment.
    """
    props = material.props if isinstance(material, Material) else np.asarray(material, float)
    deps_path = np.ascontiguousarray(np.atleast_2d(np.asarray(deps_path, float)))
    n = deps_path.shape[0]
    if deps_path.shape[1] != 6:
        raise KimaValueError("deps_path", f"must have shape (n, 6), got {deps_path.shape}")
    if F_path is None:
        if int(props[_KIND]) in (KIND_NEO_HOOKEAN, KIND_CORD_NH):
            raise KimaValueError("F_path", "the neo-Hookean solids need the deformation gradients")
        F_path = np.broadcast_to(np.eye(3), (n, 3, 3))
    F_path = np.ascontiguousarray(np.asarray(F_path, float))
    if F_path.shape != (n, 3, 3):
        raise KimaValueError("F_path", f"must have shape ({n}, 3, 3), got {F_path.shape}")
    sig0 = np.zeros(6) if sig0 is None else np.asarray(sig0, float).copy()
    state0 = initial_state() if state0 is None else np.asarray(state0, float).copy()
    sig_out = np.empty((n, 6))
    state_out = np.empty((n, NSTATE))
    _run_path(props, deps_path, F_path, sig0, state0, sig_out, state_out)
    return sig_out, state_out


def run_mixed_path(material, deps_path, free, sig_held, sig0=None, state0=None, tol=1e-7, h=1e-9,
                   strict=True):
    """Drive one material point with one stress component held (mixed control), e.g. a soil element
    free to change volume sideways under a prescribed vertical and shear strain path.

    In every increment the strain component ``free`` is found (secant iteration on the scalar
    kernel) so that ``sig[free] == sig_held``; the other components follow ``deps_path``.

    Parameters
    ----------
    material : Material
    deps_path : array_like (n, 6)
        Strain increments [-] (tensor shear components); column ``free`` is ignored.
    free : int
        Index (0..5) of the strain component left free.
    sig_held : float
        Value [Pa] at which the stress component ``free`` is held.
    sig0, state0 : array_like, optional
        Initial stress [Pa] (default 0) and state (default zeros).
    tol : float
        Relative tolerance on the held stress (of ``max(|sig_held|, 1 Pa)``).
    h : float
        Strain step of the secant slope [-].
    strict : bool
        True: an increment whose held stress is not reached in 40 iterations raises.  False: it
        keeps the last iterate (for flow rules whose dilation the held stress cannot accommodate).

    Returns
    -------
    sig : ndarray (n, 6)
        Stress after each increment [Pa].
    state : ndarray (n, NSTATE)
    deps : ndarray (n, 6)
        The strain increments applied (with the free component solved) [-].

    Raises
    ------
    KimaValueError
        ``free`` out of range, or the held stress not reached in 40 iterations.
    """
    props = material.props if isinstance(material, Material) else np.asarray(material, float)
    if not 0 <= int(free) <= 5:
        raise KimaValueError("free", f"must be a strain component 0..5, got {free}")
    free = int(free)
    path = np.array(np.atleast_2d(np.asarray(deps_path, float)))
    sig = np.zeros(6) if sig0 is None else np.asarray(sig0, float).copy()
    st = initial_state() if state0 is None else np.asarray(state0, float).copy()
    n = path.shape[0]
    sig_out, st_out = np.empty((n, 6)), np.empty((n, NSTATE))
    eye = np.eye(3)
    scale = max(abs(float(sig_held)), 1.0)
    for k in range(n):
        x = 0.0
        xmax = 10.0 * float(np.max(np.abs(path[k]))) + 1e-9     # bound of the free strain per increment
        best = None
        for _it in range(40):
            r = []
            for xx in (x, x + h):
                s_, ss = sig.copy(), st.copy()
                d = path[k].copy()
                d[free] = xx
                update_stress(props, s_, ss, d, eye, 1.0)
                r.append((s_[free] - sig_held, s_, ss))
            if best is None or abs(r[0][0]) < abs(best[0]):
                best = (r[0][0], r[0][1], r[0][2], x)
            if abs(r[0][0]) < tol * scale:
                break
            slope = (r[1][0] - r[0][0]) / h
            if not (slope != 0.0 and math.isfinite(slope)):   # no response (e.g. at the apex)
                break
            x = min(max(x - r[0][0] / slope, -xmax), xmax)
        if abs(best[0]) >= tol * scale and strict:
            raise KimaValueError("sig_held", f"held stress not reached in increment {k}")
        path[k, free] = best[3]
        sig, st = best[1], best[2]
        sig_out[k], st_out[k] = sig, st
    return sig_out, st_out, path


def rolling_like_path(cycles=10, n=30, ez=2e-3, gxz=4e-3):
    """Strain increments of a soil element under a passing wheel (plane strain, x travel, z up).

    Per cycle three phases of ``n`` increments: vertical compression ``ez`` with forward shear
    ``gxz`` (the front of the contact), shear reversal ``-2 gxz`` (the rear), unloading ``ez`` with
    forward shear ``gxz``.  Tensor components; the xx column is 0 (left free by
    :func:`run_mixed_path` with the horizontal stress held).

    Parameters
    ----------
    cycles, n : int
    ez, gxz : float
        Vertical strain and tensor shear strain of a phase [-].

    Returns
    -------
    ndarray (3 n cycles, 6)
    """
    out = np.zeros((3 * n * cycles, 6))
    k = 0
    for _ in range(cycles):
        for dz, dg in ((-ez, gxz), (0.0, -2.0 * gxz), (ez, gxz)):
            out[k:k + n, 2] = dz / n
            out[k:k + n, 5] = dg / n
            k += n
    return out


# ---------------------------------------------------------------------------
# Python constructors
# ---------------------------------------------------------------------------
@dataclass(frozen=True)
class Material:
    """A material row for the engine's ``props_table``.

    Attributes
    ----------
    name : str
        Label.
    kind : str
        ``"linear_elastic"``, ``"neo_hookean"`` or ``"mdpc"``.
    props : ndarray (NPROPS,)
        The property row (module docstring).
    """

    name: str
    kind: str
    props: np.ndarray

    @property
    def rho(self):
        """Density [kg/m^3]."""
        return float(self.props[_RHO])

    @property
    def wave_modulus(self):
        """P-wave modulus K + 4G/3 [Pa]."""
        return float(wave_modulus(self.props))

    def with_cap(self, on):
        """This MDPC material with the cap switched on or off.

        Off: the hardening curve is moved to p_b = 1e30 Pa and Abaqus' flow made
        associated, i.e. the Drucker-Prager shear surface (seed eq. 5.6, with eq.
        5.8 for t) with associated flow and the tension cut-off: the model that
        plain Drucker-Prager codes implement, for comparisons.  (The Abaqus
        shear-surface potential is centred on the cap and has no meaning
        without it.)  The ``dilatancy`` flow is kept (its potential does not
        need the cap): Drucker-Prager with dilatancy angle psi and cut-off.
        """
        if self.kind != "mdpc":
            raise KimaValueError("kind", f"with_cap needs an mdpc material, got {self.kind!r}")
        if on:
            return self
        props = self.props.copy()
        n = int(props[_NH])
        props[_H0 + NHARD:_H0 + NHARD + n] = 1e30
        if props[_FLOW] == FLOW_CODES["abaqus"]:
            props[_FLOW], props[_TANPSI], props[_SPSI] = FLOW_CODES["associated"], props[_TANB], 1.0
        return Material(self.name + "_nocap", self.kind, props)


def _elastic_moduli(E, nu):
    E = check_finite("E", E)
    nu = check_finite("nu", nu)
    if E <= 0.0:
        raise KimaValueError("E", f"Young's modulus must be > 0 Pa, got {E}")
    if not -1.0 < nu < 0.5:
        raise KimaValueError("nu", f"Poisson's ratio must be in (-1, 0.5), got {nu}")
    return E, nu, E / (3.0 * (1.0 - 2.0 * nu)), E / (2.0 * (1.0 + nu))


def _base_row(kind, E, nu, rho):
    E, nu, kb, gm = _elastic_moduli(E, nu)
    rho = check_finite("rho", rho)
    if rho <= 0.0:
        raise KimaValueError("rho", f"density must be > 0 kg/m^3, got {rho}")
    props = np.zeros(NPROPS)
    props[_KIND], props[_RHO], props[_E], props[_NU], props[_KB], props[_G] = kind, rho, E, nu, kb, gm
    return props


def linear_elastic(E, nu, rho, name="linear_elastic"):
    """Linear (hypo)elastic material, increment form d sigma = C : D dt.

    Parameters
    ----------
    E : float
        Young's modulus [Pa], > 0.
    nu : float
        Poisson's ratio, in (-1, 0.5).
    rho : float
        Density [kg/m^3], > 0.
    name : str

    Returns
    -------
    Material
    """
    return Material(name, "linear_elastic", _base_row(KIND_ELASTIC, E, nu, rho))


def neo_hookean(E, nu, rho, name="neo_hookean"):
    """Compressible neo-Hookean solid (Abaqus form) with small-strain moduli E, nu.

    W = C10 (I1bar - 3) + (J - 1)^2 / D1 with mu = 2 C10 = E / (2 (1 + nu)) and
    K = 2 / D1 = E / (3 (1 - 2 nu)); Cauchy stress
    sigma = (mu / J) dev(J^(-2/3) B) + K (J - 1) I.

    Parameters
    ----------
    E : float
        Small-strain Young's modulus [Pa].
    nu : float
        Small-strain Poisson's ratio, in (-1, 0.5).
    rho : float
        Density [kg/m^3].
    name : str

    Returns
    -------
    Material
    """
    return Material(name, "neo_hookean", _base_row(KIND_NEO_HOOKEAN, E, nu, rho))


def neo_hookean_c10(C10, D1, rho, name="neo_hookean"):
    """Neo-Hookean solid from the Abaqus constants (seed Table 5.3).

    Parameters
    ----------
    C10 : float
        [Pa] (mu = 2 C10).
    D1 : float
        [1/Pa] (K = 2 / D1).
    rho : float
        Density [kg/m^3].
    name : str

    Returns
    -------
    Material

    >>> m = neo_hookean_c10(0.981e6, 0.03e-6, 850.0)    # seed Table 5.3, tread
    >>> round(float(m.props[5]) / 1e6, 3), round(float(m.props[4]) / 1e6, 1)   # mu, K [MPa]
    (1.962, 66.7)
    """
    C10 = check_finite("C10", C10)
    D1 = check_finite("D1", D1)
    if C10 <= 0.0:
        raise KimaValueError("C10", f"must be > 0 Pa, got {C10}")
    if D1 <= 0.0:
        raise KimaValueError("D1", f"must be > 0 1/Pa, got {D1}")
    mu, kb = 2.0 * C10, 2.0 / D1
    E = 9.0 * kb * mu / (3.0 * kb + mu)
    nu = (3.0 * kb - 2.0 * mu) / (2.0 * (3.0 * kb + mu))
    return neo_hookean(E, nu, rho, name=name)


def neo_hookean_cords(C10, D1, rho, cords, compression=0.0, name="neo_hookean_cords"):
    """Cord-rubber layer: neo-Hookean matrix (seed Table 5.3) with up to two cord families.

    The cords of a family (Young's modulus ``E``, section ``A_R``, spacing ``S``, seed Table 5.4)
    are smeared over the layer thickness ``t`` into the modulus ``E_f = E A_R / (S t)`` that
    acts along their current direction only (rebar: axial strain of the cords, no bending):
    strain energy ``W_f = E_f / 2 (lam - 1)^2`` per reference volume with the cord stretch
    ``lam = |F a0|``, Cauchy stress ``sigma_f = E_f (lam - 1) / (lam J) (F a0) x (F a0)``. The
    matrix is the compressible neo-Hookean solid (seed eqs. 5.1-5.5). The stress is computed
    from ``F`` (hyperelastic: objective, path independent, no dissipation).

    Parameters
    ----------
    C10 : float
        Matrix constant [Pa] (mu = 2 C10).
    D1 : float
        Matrix constant [1/Pa] (K = 2 / D1).
    rho : float
        Density of the layer [kg/m^3].
    cords : sequence of (E_f, direction)
        One or two families: smeared modulus ``E_f`` [Pa] (>= 0) and the reference direction
        (3 numbers, normalised here).
    compression : float
        Fraction of ``E_f`` the cords keep in compression, in [0, 1] (0: cords buckle, slack).
    name : str

    Returns
    -------
    Material
        Kind ``"neo_hookean_cords"`` (code :data:`KIND_CORD_NH`); the P-wave modulus is
        ``K + 4 mu / 3 + E_f1 + E_f2`` (the stiffest direction, for the time step).

    >>> m = neo_hookean_cords(0.503e6, 0.04e-6, 1100.0, [(80e6, (1, 0, 0))])
    >>> F = np.diag([1.001, 1.0, 1.0]); sig = np.zeros(6); st = np.zeros(NSTATE)
    >>> update_stress(m.props, sig, st, np.zeros(6), F, 1e-6)
    >>> round(float(sig[0]) / 1e3)       # (K + 4 mu / 3 + E_f) 1e-3, about [kPa]
    131
    """
    base = neo_hookean_c10(C10, D1, rho, name=name)
    props = base.props.copy()
    props[_KIND] = KIND_CORD_NH
    fam = list(cords)
    if not 1 <= len(fam) <= 2:
        raise KimaValueError("cords", f"one or two cord families, got {len(fam)}")
    for k, (ef, a) in enumerate(fam):
        ef = check_finite(f"cords[{k}].E_f", ef)
        if ef < 0.0:
            raise KimaValueError(f"cords[{k}].E_f", f"must be >= 0 Pa, got {ef}")
        a = np.asarray(a, dtype=float).ravel()
        n = float(np.linalg.norm(a)) if a.size == 3 and np.all(np.isfinite(a)) else 0.0
        if n == 0.0:
            raise KimaValueError(f"cords[{k}].direction", f"must be 3 finite numbers, not all 0, got {a}")
        props[(_CF1, _CF2)[k]] = ef
        props[(_CA1, _CA2)[k]:(_CA1, _CA2)[k] + 3] = a / n
    c = check_finite("compression", compression)
    if not 0.0 <= c <= 1.0:
        raise KimaValueError("compression", f"must be in [0, 1], got {compression}")
    props[_CCOMP] = c
    return Material(name, "neo_hookean_cords", props)


def mdpc(E, nu, rho, cohesion, beta, R, alpha, hardening_strain, hardening_pb, K=1.0,
         eps_vol0=0.0, tension_cutoff=None, flow="abaqus", dilatancy_angle=None, dilatancy_cutoff=None,
         lode_form="seed", name="mdpc"):
    """Modified Drucker-Prager/Cap soil (seed eqs. 5.6-5.11), validated.

    Parameters
    ----------
    E : float
        Young's modulus [Pa].
    nu : float
        Poisson's ratio, in (-1, 0.5).
    rho : float
        Density [kg/m^3].
    cohesion : float
        Cohesion d of the shear surface [Pa], >= 0 (seed eq. 5.6 "c").
    beta : float
        Friction angle of the shear surface [rad], in (0, pi/2).
    R : float
        Cap eccentricity [-], > 0.
    alpha : float
        Transition surface parameter [-], > 0 (1 + alpha - alpha / cos(beta) > 0).
    hardening_strain : array_like
        Volumetric plastic strains of the hardening curve [-], strictly increasing.
    hardening_pb : array_like
        Hydrostatic compression yield stresses p_b at those strains [Pa],
        non-decreasing, p_b > R d.  Constant outside the table.
    K : float
        Flow stress ratio [-]: the shear surface's strength in triaxial extension over that in
        triaxial compression; in [0.778, 1] with ``lode_form="seed"`` (seed eq. 5.8), in [0.5, 1]
        with ``"willam_warnke"`` (the ranges where the section is convex).
    eps_vol0 : float
        Initial volumetric plastic strain (initial cap position) [-].
    tension_cutoff : float, optional
        Hydrostatic tensile strength T [Pa], in [0, d / tan(beta)]; default the
        apex d / tan(beta) (no separate cut-off).
    flow : str
        ``"abaqus"`` (associated on the cap, elliptic non-associated potential on
        the shear/transition surfaces), ``"associated"``, or ``"dilatancy"``
        (associated on the cap; on the shear surface the potential
        G = t - p tan(psi), on the transition its circle scaled in p by
        tan(psi)/tan(beta); shear dilation stops at the cut-off).
    dilatancy_angle : float, optional
        psi [rad], in [0, beta]: slope of the shear potential in the meridional
        (p, t) plane (the same convention as beta).  Required for (and only
        taken with) ``flow="dilatancy"``; psi = beta without cut-off is the
        associated flow.
    dilatancy_cutoff : float, optional
        eps_dil [-], > 0 or ``math.inf`` (no cut-off): the shear surfaces dilate
        only while the run's volumetric plastic strain is above -eps_dil
        (compaction positive); beyond it the shear flow is isochoric.
        Required for (and only taken with) ``flow="dilatancy"``.
    lode_form : str
        Deviatoric section of the shear surface, a key of :data:`LODE_FORMS`: ``"seed"``
        (seed eq. 5.8) or ``"willam_warnke"`` (elliptic; with K = (3 - sin phi) / (3 + sin phi) it
        meets a Mohr-Coulomb hexagon of friction angle phi on both meridians).
    name : str

    Returns
    -------
    Material
    """
    props = _base_row(KIND_MDPC, E, nu, rho)
    d = check_finite("cohesion", cohesion)
    beta = check_finite("beta", beta)
    R = check_finite("R", R)
    alpha = check_finite("alpha", alpha)
    K = check_finite("K", K)
    eps_vol0 = check_finite("eps_vol0", eps_vol0)
    if d < 0.0:
        raise KimaValueError("cohesion", f"must be >= 0 Pa, got {d}")
    if not 0.0 < beta < 0.5 * math.pi:
        raise KimaValueError("beta", f"friction angle must be in (0, pi/2) rad, got {beta}")
    if R <= 0.0:
        raise KimaValueError("R", f"cap eccentricity must be > 0, got {R}")
    if alpha <= 0.0 or 1.0 + alpha - alpha / math.cos(beta) <= 0.0:
        raise KimaValueError("alpha", f"must be > 0 with 1 + alpha - alpha/cos(beta) > 0, got {alpha}")
    if lode_form not in LODE_FORMS:
        raise KimaValueError("lode_form", f"must be one of {sorted(LODE_FORMS)}, got {lode_form!r}")
    if not LODE_K_MIN[lode_form] <= K <= 1.0:
        raise KimaValueError("K", f"flow stress ratio must be in [{LODE_K_MIN[lode_form]}, 1] (convex "
                                  f"{lode_form!r} section), got {K}")
    tb = math.tan(beta)
    if tension_cutoff is None:
        tcut = d / tb
    else:
        tcut = check_finite("tension_cutoff", tension_cutoff)
        if not 0.0 <= tcut <= d / tb * (1.0 + 1e-12):
            raise KimaValueError("tension_cutoff", f"must be in [0, d/tan(beta) = {d / tb}] Pa, got {tcut}")
    if flow not in FLOW_CODES:
        raise KimaValueError("flow", f"must be one of {sorted(FLOW_CODES)}, got {flow!r}")
    if flow == "dilatancy":
        if dilatancy_angle is None:
            raise KimaValueError("dilatancy_angle", "required with flow = 'dilatancy'")
        if dilatancy_cutoff is None:
            raise KimaValueError("dilatancy_cutoff", "required with flow = 'dilatancy' (math.inf: no cut-off)")
        psi = check_finite("dilatancy_angle", dilatancy_angle)
        if not 0.0 <= psi <= beta * (1.0 + 1e-12):
            raise KimaValueError("dilatancy_angle", f"must be in [0, beta = {beta}] rad, got {psi}")
        psi = min(psi, beta)
        if isinstance(dilatancy_cutoff, (int, float)) and math.isinf(dilatancy_cutoff) and dilatancy_cutoff > 0:
            ecut = NO_CUTOFF
        else:
            ecut = check_finite("dilatancy_cutoff", dilatancy_cutoff)
            if not ecut > 0.0:
                raise KimaValueError("dilatancy_cutoff", f"must be > 0 (or inf: none), got {ecut}")
        tpsi = tb if psi == beta else math.tan(psi)
    else:
        for key, val in (("dilatancy_angle", dilatancy_angle), ("dilatancy_cutoff", dilatancy_cutoff)):
            if val is not None:
                raise KimaValueError(key, f"only taken with flow = 'dilatancy', got flow = {flow!r}")
        tpsi, ecut = (tb if flow == "associated" else 0.0), NO_CUTOFF
    es = [check_finite(f"hardening_strain[{i}]", v) for i, v in enumerate(np.atleast_1d(hardening_strain))]
    ps = [check_finite(f"hardening_pb[{i}]", v) for i, v in enumerate(np.atleast_1d(hardening_pb))]
    if len(es) != len(ps):
        raise KimaValueError("hardening_pb", f"{len(ps)} yield stresses for {len(es)} strains")
    if not 2 <= len(es) <= NHARD:
        raise KimaValueError("hardening_strain", f"needs 2 to {NHARD} points, got {len(es)}")
    for i in range(1, len(es)):
        if not es[i] > es[i - 1]:
            raise KimaValueError(f"hardening_strain[{i}]", f"must be strictly increasing ({es[i - 1]} then {es[i]})")
        if ps[i] < ps[i - 1]:
            raise KimaValueError(f"hardening_pb[{i}]", f"hardening curve must be non-decreasing ({ps[i - 1]} then {ps[i]} Pa)")
    if not ps[0] > R * d:
        raise KimaValueError("hardening_pb[0]", f"must be > R d = {R * d} Pa (cap centre p_a > 0), got {ps[0]}")
    props[_D], props[_TANB], props[_R], props[_ALPHA], props[_KFLOW] = d, tb, R, alpha, K
    props[_EPS0], props[_TCUT], props[_FLOW], props[_NH] = eps_vol0, tcut, FLOW_CODES[flow], len(es)
    props[_H0:_H0 + len(es)] = es
    props[_H0 + NHARD:_H0 + NHARD + len(ps)] = ps
    props[_TANPSI], props[_ECUT], props[_SPSI] = tpsi, ecut, tpsi / tb
    props[_LODE] = LODE_FORMS[lode_form]
    _derived(props)
    return Material(name, "mdpc", props)


def _derived(props):
    """Fill the derived constants (props[66:70]) of an MDPC row from its parameters (the kernels
    evaluate the same expressions, so the results are the same bit for bit)."""
    tb, al = props[_TANB], props[_ALPHA]
    cosb = 1.0 / math.sqrt(1.0 + tb * tb)
    props[_COSB], props[_SINB] = cosb, tb * cosb
    props[_CC], props[_TCF] = 1.0 + al - al / cosb, 1.0 - al / cosb



def initial_state(n=None):
    """Zero state: one vector (NSTATE,) or an array (n, NSTATE) for n elements."""
    return np.zeros(NSTATE) if n is None else np.zeros((int(n), NSTATE))


def mdpc_surfaces(material, eps_vol=None, n=200):
    """The yield surface in the meridional (p, t) plane, for plots and checks.

    Parameters
    ----------
    material : Material
        An MDPC material.
    eps_vol : float, optional
        Volumetric plastic strain of the cap position [-] (default eps_vol0).
    n : int
        Points per segment.

    Returns
    -------
    dict
        ``p``, ``t`` arrays [Pa] of shear, transition and cap segments
        (keys ``shear``, ``transition``, ``cap``), and the scalars ``pa``, ``pb`` [Pa].
    """
    props = material.props
    eps = props[_EPS0] if eps_vol is None else float(eps_vol)
    kap = eps - props[_EPS0]
    pa = _cap_pa(props, kap)
    pb = _hard_pb(props, eps)
    tb, al, d = props[_TANB], props[_ALPHA], props[_D]
    cosb = 1.0 / math.sqrt(1.0 + tb * tb)
    p_tan = pa - al * (d + pa * tb) * tb * cosb
    out = {"pa": pa, "pb": pb}
    ps = np.linspace(-props[_TCUT], p_tan, n)
    c = _consts(props)
    out["shear"] = (ps, np.array([_t_top(c, x, pa) for x in ps]))
    pt = np.linspace(p_tan, pa, n)
    out["transition"] = (pt, np.array([_t_top(c, x, pa) for x in pt]))
    pc = np.linspace(pa, pb, n)
    out["cap"] = (pc, np.array([_cap_t(c, x, pa) for x in pc]))
    return out
