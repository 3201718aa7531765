"""Numba kernels of the KIMA tire-soil contact (seed ch. 4.1, docs/model.md).

Layering: scalar kernels (one contact) -> array kernels (``prange`` over
operating points) -> the small public wrappers in :mod:`solver.kima.api`.
Kernels are pure functions of their arguments; the only mutated arguments are
explicit output/state arrays.  All quantities SI.

Parameter vector ``p`` (float64, length :data:`NP`), indices ``P_*``; output
vector ``out`` (float64, length :data:`NO`), indices ``O_*`` and flag bits from
:mod:`solver.contract` (the one definition of the output layout).

One contact evaluation is split into its three parts: :func:`geometry`
(substitute circle, entry/exit angles, theta_m), the shear law
(:func:`shear_displacement`, :func:`shear_stress`) and the integration over
the two contact regions (:func:`integrate`); :func:`contact` assembles them.
What the contact needs of the wheel motion travels in a :data:`Kinematics`
record, the rut memory in a :data:`RutMemory` record.

Geometry: theta is measured from the downward vertical, positive towards the
direction of travel; entry angle theta1 > 0, exit angle theta2 <= 0.  The
wheel surface point at theta lies ``z - R (1 - cos theta)`` below the original
soil surface when the lowest point of the substitute circle of radius R is at
soil sinkage ``z``.
"""

import math
from collections import namedtuple

import numpy as np
from numba import prange

from .._jit import njit, pjit
from ..contract import NE, NO, O_E0, OUTPUT_NAMES, Flag, Mode
from ..contract import (O_ALPHA, O_DEFL, O_FLAG, O_FX, O_FY, O_FZ, O_LCON, O_MY, O_MZ,  # noqa: F401
                        O_RC, O_RSUB, O_RUT, O_SINK, O_SLIP, O_TH1, O_TH2)

__all__ = [
    "NP", "NO", "NS", "OUTPUT_NAMES", "Kinematics", "RutMemory", "Substep",
    "contact", "contact_packed", "NC", "geometry", "shear_displacement", "shear_stress", "integrate",
    "steady", "steady_array", "step", "kinematics", "add_flags",
    "substitute_radius", "mem_lookup", "critical_pressure", "transient_slip",
    "TRANSIENT_V_LOW", "TRANSIENT_TAU", "TRANSIENT_SAT", "TAN_ALPHA_MAX",
]

# ---- parameter indices ---------------------------------------------------
(P_R, P_B, P_KT, P_DT, P_KC, P_KPHI, P_N, P_C, P_PHI, P_KX, P_KY, P_CS, P_KR,
 P_C1, P_C2, P_KU, P_DAMP, P_MODE, P_BRAKE, P_VEPS, P_DMAX, P_HMAX, P_MEMDX, P_PI, P_MYSEED,
 P_SIGX, P_SIGY, P_CH, P_RHO) = range(29)
NP = 29

# ---- dynamic state indices -------------------------------------------------
S_DELTA, S_TIME, S_KSOIL, S_SLIPX, S_BETA, S_GEO = 0, 1, 2, 3, 4, 5
#: first of the NE energy accumulators [J] (solver.contract.ENERGIES order), copied to out[O_E0:]
S_E0 = 6
NS = S_E0 + NE
# the accumulators, offsets from S_E0 / O_E0 (solver.contract.ENERGIES order)
(E_COMP, E_ELAST, E_CS, E_CH, E_SLIP, E_DT, E_KT, E_ROLL, E_LOOP, E_TRAC) = range(10)
assert NE == 10

# ---- records passed between the kernels -------------------------------------
#: What one contact evaluation needs of the wheel motion: ``slip`` [-] (eq. 4.22),
#: ``tan_a`` [-] (eq. 4.25), ``v`` travel speed |v_x| [m/s], ``sv`` rolling factor in
#: [0, 1], ``x0`` travelled distance of the wheel centre [m], ``sdir`` direction of
#: travel (+1 or -1), ``bristle`` (0 the seed's standstill blend, 1 the transient-slip
#: contact; see :func:`contact`).
Kinematics = namedtuple("Kinematics", ("slip", "tan_a", "v", "sv", "x0", "sdir", "bristle"))
#: The rut memory: ``tag`` (int64 node index held by each ring slot), ``z`` (float64
#: largest past sinkage z_A [m] of the slot's node), ``dx`` node spacing [m].  Arrays of
#: size 0: virgin soil everywhere.  With the two-slope reload loop (``p[P_RHO]`` < 1) ``z`` may
#: hold a second block of the same size, ``z[n + slot]``: the reload datum z_f [m] of the slot's
#: node (:func:`reload_secant`); without it every node is taken as fully unloaded.
RutMemory = namedtuple("RutMemory", ("tag", "z", "dx"))
#: One backward-Euler sub-step of the carcass: ``d`` total penetration r - z_centre [m],
#: ``ddot`` its rate [m/s], ``hs`` the sub-step [s], ``delta_n`` the deflection at its start [m].
Substep = namedtuple("Substep", ("d", "ddot", "hs", "delta_n"))

# ---- mode codes and flag bits (solver.contract; plain numbers inside numba) -----------------
MODE_DEFORMABLE = float(Mode.DEFORMABLE)
MODE_AUTO = float(Mode.AUTO)
F_SOIL_CLAMP = int(Flag.SOIL_CLAMP)       # soil sinkage reached R (theta1 = 90 deg): clamped
F_DEFL_CLAMP = int(Flag.DEFL_CLAMP)       # carcass deflection reached the rim: clamped
F_NO_CONTACT = int(Flag.NO_CONTACT)       # wheel above the soil
F_NOT_CONVERGED = int(Flag.NOT_CONVERGED)  # root finder hit its iteration limit

# ---- transient slip (extension beyond the seed, docs/model.md "Transient slip") --------
#: Speed [m/s] below which the low-speed damping of the transient slip fades in
#: (0.5 (1 + cos(pi V / V_low)) of its full value; zero at and above V_low).
TRANSIENT_V_LOW = 0.1
#: Time constant [s] of that damping: at standstill it acts as a damper of
#: coefficient C tau in parallel with the soil's shear stiffness C (Kelvin-Voigt;
#: damping ratio omega_n tau / 2, about 0.65 for the seed's 95 kg wheel).
TRANSIENT_TAU = 0.02
#: Anti-windup of the lateral state: |beta| <= max(TRANSIENT_SAT K_y / sigma_y, |steady beta|),
#: i.e. a standing wheel's lateral shear displacement stops growing at 5 K_y (99.3 % of the
#: shear strength, eq. 4.10), as a saturated brush slides.
TRANSIENT_SAT = 5.0

# ---- numerical constants: the project's own decisions (docs/model.md "Numerical constants") ----
#: Largest |tan alpha| [-]: tan(89 deg) to 16 digits.  Eq. (4.25) divides by |v_x|; a wheel
#: moving sideways at (almost) no forward speed keeps a finite slip angle of 89 deg.
TAN_ALPHA_MAX = 57.28996163075943
#: theta_m is kept this fraction of the contact arc above theta2, so that the rear region
#: [theta2, theta_m] and the map of eq. (2.24) never have zero width (a standing wheel has
#: theta_m = 0 with sv = 0, and eq. 2.23 can fall below theta2 for strong braking).
THETA_M_FLOOR = 1e-9
#: Sinkage [m] under which the deflection/sinkage ratio of eq. (4.18) is not formed (0/0).
Z_TINY = 1e-12
#: Floor of 1 + i in the exact braking factor 1 / (1 + i) (a locked wheel, i = -1, would divide by 0).
BRAKE_FLOOR = 1e-6
#: Steady sinkage solve: first upper bracket at least this [m]; bracket doubled at most
#: ``Z_EXPAND_MAX`` times, up to ``Z_BRACKET_MAX`` r (just below the clamp depth z = R = r).
Z_FIRST = 1e-4
Z_EXPAND_MAX = 60
Z_BRACKET_MAX = 0.999
#: Relative force tolerance of the root finders: |Fz - load| <= 1e-11 load (steady),
#: |g| <= 1e-11 K_t d (carcass step); ~1e-7 N at 10 kN, far below every physical effect.
ROOT_RTOL = 1e-11
#: Bracket width [m] below which a root finder stops (the double-precision limit near 0.5 m).
ROOT_XTOL = 1e-15
#: Iteration limits of the steady sinkage solve and of the carcass step (flag NOT_CONVERGED).
STEADY_MAXIT = 100
DEFL_MAXIT = 80
#: Smallest penetration [m] in the carcass tolerance scale K_t max(d, D_SCALE_MIN).
D_SCALE_MIN = 1e-6
#: Tolerance of the sub-step count ceil(h / h_max - 1e-9): a step of exactly k h_max
#: (up to rounding of the division) is k sub-steps, not k + 1.
NSUB_TOL = 1e-9


@njit
def _mem_node(mem_tag, mem_z, j):
    slot = j % mem_tag.shape[0]
    if mem_tag[slot] == j:
        return mem_z[slot]
    return 0.0


@njit("float64(int64[:], float64[:], float64, float64)")
def mem_lookup(mem_tag, mem_z, xi, dx):
    """Largest past sinkage z_A [m] of the soil column at travelled distance ``xi`` [m].

    The rut memory holds z_A at nodes ``j dx`` in a ring buffer (a node whose
    tag is not its absolute index is virgin soil, 0), interpolated linearly
    (continuous in x, so forces stay smooth as the wheel rolls).  The wheel
    surface is concave, so the interpolant of depths it recorded stays below
    it; only next to the lowest point, where a node recorded behind it holds
    the full depth, a forward-rolling wheel over virgin soil meets memory
    slightly above its surface: an O(dx^3) force error (about 1e-4 of Fx at
    the default dx = 5 mm).
    """
    if mem_tag.shape[0] == 0:
        return 0.0
    u = xi / dx
    j = int(math.floor(u))
    f = u - j
    return (1.0 - f) * _mem_node(mem_tag, mem_z, j) + f * _mem_node(mem_tag, mem_z, j + 1)


@njit
def _mem_store(mem_tag, mem_z, j, zval):
    slot = j % mem_tag.shape[0]
    if mem_tag[slot] != j:
        mem_tag[slot] = j
        mem_z[slot] = max(zval, 0.0)
    elif zval > mem_z[slot]:
        mem_z[slot] = zval


@njit
def _sigma_static(k, n, ku, R, z, cosf, sinf, kin, rut):
    """Static radial stress [Pa] at a contact angle given by its cosine and sine.

    Virgin soil: eq. (4.1) sigma = (kc/b + kphi) (R (cos theta - cos theta1))^n.
    Soil compacted earlier to z_A deeper than the wheel surface here:
    Wong's unloading/reloading line, eq. (2.14) p = k z_A^n - k_u (z_A - z)
    (the rut memory is the project's extension, docs/model.md decision 6).

    Returns
    -------
    sigma : float
        The stress [Pa] (>= 0).
    zline : float
        On the unloading/reloading line the depth z [m] of the wheel surface there (the
        reload damping's ceiling k z^n is formed from it only where that damping acts);
        on virgin soil minus that depth (< 0; the energy split's elastic share).
    """
    zw = z - R * (1.0 - cosf)
    if zw <= 0.0:
        return 0.0, -1.0
    if rut.tag.shape[0] > 0:
        za = mem_lookup(rut.tag, rut.z, kin.x0 + kin.sdir * R * sinf, rut.dx)
        if zw < za:
            s = k * math.exp(n * math.log(za)) - ku * (za - zw)  # eq. (2.14) reloading
            return (s if s > 0.0 else 0.0), zw
    return k * math.exp(n * math.log(zw)), -zw  # eq. (4.1)


@njit
def reload_loop(sig, virgin, ch, vn):
    """Stress [Pa] on the unloading/reloading line with the reload damping.

    ``sig`` [Pa] is the line stress of eq. (2.14), ``virgin`` [Pa] the virgin stress
    k z^n at the same depth, ``ch`` [s/m] the reload damping factor and ``vn``
    [m/s] the soil's vertical compression rate on the normal (> 0 reloading, < 0 unloading):
    sigma (1 + ch vn), at least 0 (the soil does not pull) and, reloading, at most
    the virgin stress (the loop closes continuously where the line meets the
    virgin curve).  The damping stress is proportional to the elastic one, as in
    the contact law of Hunt and Crossley (1975), so it vanishes where the soil
    comes free of the wheel (no force jump at separation or re-contact); a
    coefficient of restitution e at impact speed v corresponds to
    ch = 3 (1 - e) / (2 v).  Virgin soil that unloads within the step
    (``virgin`` = ``sig``) takes the same term, so the stress is continuous where
    the wheel surface crosses the recorded depth z_A.  docs/model.md "Soil
    hysteresis", an extension beyond the seed.  Its work rate is sig ch vn^2 >= 0,
    so every unload-reload cycle dissipates energy; ch = 0 is eq. (2.14).
    """
    s = sig * (1.0 + ch * vn)
    if vn > 0.0:
        top = virgin if virgin > sig else sig
        if s > top:
            s = top
    elif s < 0.0:
        s = 0.0
    return s


@njit
def reload_secant(k, n, ku, rho, za, zf, zw):
    """Two-slope reload loop of a soil column (rate-independent hysteresis, ``rho`` < 1).

    docs/model.md "Soil hysteresis: the two-slope reload loop", an extension beyond the seed.
    A column loaded on the virgin curve to z_A (stress sigma_A = k z_A^n, eq. 4.1) unloads on
    Wong's line, eq. (2.14), sigma = sigma_A - k_u (z_A - z), which reaches 0 at
    z_0 = z_A - sigma_A / k_u.  When the wheel surface rises above z_0 the reload datum z_f
    follows it, at most up to z_A - (z_A - z_0) / rho; reloading then runs on the secant from
    (z_f, 0) to (z_A, sigma_A), whose modulus sigma_A / (z_A - z_f) lies in [rho k_u, k_u], and
    meets the virgin curve at z_A.  ``rho`` = 1 (and any turning point below z_0) is the line.

    Parameters
    ----------
    k, n : float
        Virgin law k z^n [Pa/m^n], [-].
    ku : float
        Unloading modulus k_u [Pa/m] (eq. 2.14).
    rho : float
        Reload stiffness ratio [-] in (0, 1].
    za, zf : float
        The column's largest past sinkage z_A [m] and reload datum z_f [m] (clamped here to
        [z_A - (z_A - z_0) / rho, z_0]).
    zw : float
        Depth of the wheel surface [m].

    Returns
    -------
    sigma : float
        Static radial stress [Pa] (>= 0).
    zline : float
        ``zw`` on the unloading/reloading branch, ``-zw`` on the virgin curve (as
        :func:`_sigma_static`).
    fel : float
        The elastic share of the branch's work, (d sigma / dz) / k_u in [rho, 1] (the rest is
        the loop's dissipation, ``E_reload_loop``); 1 off the secant.
    """
    if za <= 0.0 or zw >= za:
        return k * math.exp(n * math.log(zw)), -zw, 1.0  # eq. (4.1)
    sa = k * math.exp(n * math.log(za))
    z0 = za - sa / ku  # eq. (2.14) at sigma = 0
    lo = za - (za - z0) / rho
    if zf > z0:
        zf = z0
    if zf < lo:
        zf = lo
    if zw <= zf:
        return 0.0, zw, 1.0
    s = sa / (za - zf)  # secant modulus, rho k_u <= s <= k_u
    return s * (zw - zf), zw, s / ku


@njit
def _unload_depth(k, n, ku, z):
    """Depth [m] that Wong's line, eq. (2.14), takes from z_A = ``z`` [m] down to zero stress:
    k z^n / k_u (virgin law k z^n [Pa/m^n], unloading modulus ``ku`` [Pa/m])."""
    return k * math.exp(n * math.log(z)) / ku


@njit
def _sigma_secant(k, n, ku, rho, R, z, cosf, sinf, kin, rut):
    """:func:`_sigma_static` with the two-slope reload loop: (sigma [Pa], zline [m], fel [-]).

    z_A and the reload datum z_f are interpolated linearly between the memory nodes (a node
    without its own z_f, e.g. a memory of one block, is fully unloaded: z_f at its bound).
    """
    zw = z - R * (1.0 - cosf)
    if zw <= 0.0:
        return 0.0, -1.0, 1.0
    nt = rut.tag.shape[0]
    u = (kin.x0 + kin.sdir * R * sinf) / rut.dx
    j = int(math.floor(u))
    f = u - j
    za = 0.0
    zf = 0.0
    ext = rut.z.shape[0] >= 2 * nt
    for side in range(2):
        jj = j + side
        wj = f if side == 1 else 1.0 - f
        slot = jj % nt
        if rut.tag[slot] == jj:
            zaj = rut.z[slot]
            za += wj * zaj
            if ext:
                zf += wj * rut.z[nt + slot]
            elif zaj > 0.0:
                zf += wj * (zaj - _unload_depth(k, n, ku, zaj) / rho)
    return reload_secant(k, n, ku, rho, za, zf, zw)


@njit
def _chord_depth(z, R, x0, sdir, xj):
    """Depth [m] below the original surface of the circle (lowest point at sinkage ``z``) at ``xj`` [m]."""
    s = sdir * (xj - x0) / R
    if s > 1.0:
        s = 1.0
    if s < -1.0:
        s = -1.0
    return z - R * (1.0 - math.sqrt(1.0 - s * s))  # depth of the circle at chord offset s R


@njit
def _mem_update_secant(rut, x0, sdir, z, R, th1, th2, k, n, ku, rho, rw):
    """Record z_A and the reload datum z_f at the memory nodes under the wheel (``rho`` < 1).

    Nodes within the wheel's shadow [x0 - rw, x0 + rw] outside the contact arc [theta2,
    theta1] (or all of them when ``z`` <= 0) are out of contact: their datum follows the wheel
    up to its bound (:func:`reload_secant`).
    """
    nt = rut.tag.shape[0]
    if nt == 0:
        return
    dx = rut.dx
    ext = rut.z.shape[0] >= 2 * nt
    xa = x0 + sdir * R * math.sin(th2)
    xb = x0 + sdir * R * math.sin(th1)
    ia = int(math.ceil(min(xa, xb) / dx))
    ib = int(math.floor(max(xa, xb) / dx))
    ja = int(math.ceil((x0 - rw) / dx))
    jb = int(math.floor((x0 + rw) / dx))
    for j in range(ja, jb + 1):
        zw = -1e300  # out of contact
        if z > 0.0 and ia <= j <= ib:
            zw = _chord_depth(z, R, x0, sdir, j * dx)
            if zw <= 0.0:
                zw = -1e300
        slot = j % nt
        if rut.tag[slot] != j:
            if zw <= 0.0:
                continue
            rut.tag[slot] = j
            rut.z[slot] = zw
            if ext:
                rut.z[nt + slot] = zw - _unload_depth(k, n, ku, zw)  # eq. (2.14) at sigma = 0
            continue
        za = rut.z[slot]
        if zw >= za:  # virgin loading: the datum is the line's zero
            rut.z[slot] = zw
            if ext:
                rut.z[nt + slot] = zw - _unload_depth(k, n, ku, zw)
        elif ext and za > 0.0:
            zf = rut.z[nt + slot]
            if zw < zf:  # the wheel rose above the datum: it follows, at most to its bound
                lo = za - _unload_depth(k, n, ku, za) / rho
                rut.z[nt + slot] = zw if zw > lo else lo


@njit("float64(float64, float64)")
def substitute_radius(r, ratio):
    """Substitute-circle radius R [m] for tire radius ``r`` [m] and ``ratio`` = delta / z [-].

    eq. (4.18) sqrt(R/r) = sqrt(1 + delta/z) + sqrt(delta/z).
    """
    if ratio <= 0.0:
        return r
    s = math.sqrt(1.0 + ratio) + math.sqrt(ratio)
    return r * s * s  # eq. (4.18)


@njit("float64(float64[:], float64)")
def critical_pressure(p, load):
    """Wong's critical ground pressure p_gcr [Pa] for wheel load ``load`` [N], eq. (2.38)."""
    n = p[P_N]
    b = p[P_B]
    k = p[P_KC] / b + p[P_KPHI]
    D = 2.0 * p[P_R]
    return k ** (1.0 / (2.0 * n + 1.0)) * (3.0 * load / ((3.0 - n) * b * math.sqrt(D))) ** (
        2.0 * n / (2.0 * n + 1.0))  # eq. (2.38)


@njit
def geometry(p, z, delta, slip, sv):
    """Contact geometry at soil sinkage ``z`` [m] > 0 and carcass deflection ``delta`` [m].

    Parameters
    ----------
    p : ndarray
        Parameter vector (``P_R``, ``P_KR``, ``P_C1``, ``P_C2``).
    z : float
        Soil sinkage of the substitute circle's lowest point [m], > 0.
    delta : float
        Carcass deflection [m] (0: rigid tire, R = r).
    slip : float
        Longitudinal slip [-] (theta_m, eq. 2.23).
    sv : float
        Rolling factor [0, 1] (0: the symmetric static contact).

    Returns
    -------
    z, R, th1, th2, thm, lcon : float
        Sinkage [m] (clamped at R), substitute radius [m], entry, exit and maximum-stress
        angles [rad], contact length [m].
    flags : int
        ``F_SOIL_CLAMP`` if the sinkage was clamped, else 0.
    """
    r = p[P_R]
    flags = 0
    zz = max(z, Z_TINY)
    R = substitute_radius(r, delta / zz) if delta > 0.0 else r
    if z >= R:  # theta1 would pass 90 deg: clamp (wheel deeper than its radius)
        z = R
        flags |= F_SOIL_CLAMP
    th1 = math.acos(1.0 - z / R)  # eq. (4.5)
    kr = p[P_KR] + (1.0 - p[P_KR]) * (1.0 - sv)  # static contact is symmetric (kr -> 1), docs/model.md
    th2 = -math.acos(1.0 - kr * z / R)  # eq. (4.6), with the sign of docs/design.md "Signs"
    thm = sv * th1 * (p[P_C1] + p[P_C2] * slip)  # eq. (2.23) on theta1
    if thm > th1:
        thm = th1
    if thm < th2 + THETA_M_FLOOR * (th1 - th2):
        thm = th2 + THETA_M_FLOOR * (th1 - th2)
    lcon = R * (math.sin(th1) - math.sin(th2))
    return z, R, th1, th2, thm, lcon, flags


@njit
def shear_displacement(R, th1, sin1, th, sth, kf, tan_a):
    """Shear displacements j_x, j_y [m] at contact angle ``th`` [rad] of a rolling wheel.

    ``kf`` is the kinematic factor v / (omega R) [-]: 1 - i in eq. (4.7), or
    1 / (1 + i) with exact braking; ``sin1`` = sin(theta1), ``sth`` = sin(th).
    """
    jx = R * ((th1 - th) - kf * (sin1 - sth))  # eq. (4.7)
    jy = R * kf * (th1 - th) * tan_a  # eq. (4.8)
    return jx, jy


@njit
def shear_stress(jx, jy, kx, ky, strength):
    """Shear stress components tau_x, tau_y [Pa] for displacements ``jx``, ``jy`` [m].

    One shear vector per point (docs/model.md decision 1): magnitude
    ``strength`` (1 - exp(-j_eff)), j_eff = sqrt((j_x/K_x)^2 + (j_y/K_y)^2), along
    (j_x/K_x, j_y/K_y); ``strength`` [Pa] is the (scaled) Mohr-Coulomb strength
    c + sigma tan(phi).
    """
    jxn = jx / kx
    jyn = jy / ky
    je = math.sqrt(jxn * jxn + jyn * jyn)
    tx = 0.0
    ty = 0.0
    if je > 0.0:
        mag = strength * (1.0 - math.exp(-je))  # eqs. (4.9), (4.10) combined
        tx = mag * jxn / je
        ty = mag * jyn / je
    return tx, ty


@njit
def integrate(p, gx, gw, z, R, th1, th2, thm, lcon, vdown, kin, rut, split):
    """Stress integrals over the two contact regions [theta_m, theta1] and [theta2, theta_m].

    Gauss-Legendre with the nodes ``gx`` and weights ``gw`` on [-1, 1] per region (the
    stress has a kink at theta_m).  Returns the integrals over theta [Pa rad] of
    (tau_x cos - sigma sin, tau_y, tau_x sin + sigma cos, tau_x, tau_x cos, tau_y sin,
    sigma sin): the factors of eqs. (4.11)-(4.16) before b R; then, for the energy split
    (docs/model.md "Energy by mechanism"), tau_x sin and the (sin, cos) moments of three
    parts of sigma: the static stress on the eq. (2.14) line, the reload damping's change of
    it, and the soil damping stress c_s (the rest of sigma is the virgin branch); these eight
    are 0 unless ``split`` (the dynamic step asks for them, the steady solves do not).
    """
    b = p[P_B]
    n = p[P_N]
    k = p[P_KC] / b + p[P_KPHI]
    tphi = math.tan(p[P_PHI])
    c = p[P_C]
    slip = kin.slip
    tan_a = kin.tan_a
    sv = kin.sv
    # kinematic factor v / (w R): eq. (4.7) uses (1 - i); exact braking uses 1 / (1 + i)
    kf = 1.0 - slip
    if slip < 0.0 and p[P_BRAKE] > 0.5:
        kf = 1.0 / max(1.0 + slip, BRAKE_FLOOR)
    damp = p[P_DAMP] > 0.5 and lcon > 0.0
    csd = p[P_CS] / (b * lcon) if damp else 0.0
    sin1 = math.sin(th1)
    kx = p[P_KX]
    ky = p[P_KY]
    ku = p[P_KU]
    ch = p[P_CH]
    rho = p[P_RHO]
    ifx = 0.0
    ify = 0.0
    ifz = 0.0
    imy = 0.0
    imyc = 0.0
    imz = 0.0
    irc = 0.0
    its = 0.0   # energy split: tau_x sin; sin/cos moments of the line, c_h and c_s stresses
    ssl = 0.0
    scl = 0.0
    ssh = 0.0
    sch = 0.0
    ssc = 0.0
    scc = 0.0
    ssp = 0.0   # and of the reload loop's dissipated share
    scp = 0.0
    nq = gx.shape[0]
    hasmem = rut.tag.shape[0] > 0
    secant = hasmem and rho < 1.0  # the two-slope reload loop (docs/model.md "Soil hysteresis")
    tr = kin.bristle > 0.5
    mags = 1.0 if tr else sv  # the seed's blend scales the shear stress
    stx = (1.0 - sv) * slip * p[P_SIGX]  # standing wheel: uniform shear displacement
    sty = (1.0 - sv) * tan_a * p[P_SIGY]
    for region in range(2):
        if region == 0:
            lo, hi = thm, th1
        else:
            lo, hi = th2, thm
        half = 0.5 * (hi - lo)
        mid = 0.5 * (hi + lo)
        if half <= 0.0:
            continue
        for q in range(nq):
            th = mid + half * gx[q]
            w = gw[q] * half
            cth = math.cos(th)
            sth = math.sin(th)
            if region == 0:
                cosf, sinf = cth, sth
            else:
                thf = th1 - (th1 - thm) * (th - th2) / (thm - th2)  # eq. (2.24)
                cosf = math.cos(thf)
                sinf = math.sin(thf) if hasmem else 0.0
            fel = 1.0
            if secant:
                sig, zline, fel = _sigma_secant(k, n, ku, rho, R, z, cosf, sinf, kin, rut)
            else:
                sig, zline = _sigma_static(k, n, ku, R, z, cosf, sinf, kin, rut)  # eqs. (4.1), (4.2)
            if sig <= 0.0:
                continue
            wsth = w * sth
            wcth = w * cth
            if split:
                if zline >= 0.0:  # static stress on the unloading/reloading line (stored, recoverable)
                    # on the reload secant (fel < 1) the share 1 - fel of its work is the loop's loss
                    ssp += wsth * ((1.0 - fel) * sig)
                    scp += wcth * ((1.0 - fel) * sig)
                    ssl += wsth * (fel * sig)
                    scl += wcth * (fel * sig)
                else:  # virgin branch: the share d sigma/dz / k_u = n sigma / (z k_u) of its work is elastic
                    fel = n * sig / (-zline * ku)
                    if fel > 1.0:
                        fel = 1.0
                    ssl += wsth * (fel * sig)
                    scl += wcth * (fel * sig)
            if ch > 0.0 and hasmem:  # reload damping (dynamic contact on the rut memory)
                # the soil's vertical compression rate, on the normal where the stress is taken
                # (the rear region inherits the front point it maps to, eq. 2.24); as the vertical
                # damping of SCM it acts on sinkage changes, not on steady rolling at constant
                # height (docs/model.md "Soil hysteresis")
                vn = vdown * cosf
                s0 = sig
                if zline >= 0.0:  # on the eq. (2.14) line; ceiling: the virgin curve, eq. (4.1)
                    sig = reload_loop(sig, k * math.exp(n * math.log(zline)), ch, vn)
                elif vn < 0.0:  # virgin soil that starts to unload in this step
                    sig = reload_loop(sig, sig, ch, vn)
                if split:
                    ssh += wsth * (sig - s0)
                    sch += wcth * (sig - s0)
            if damp:
                vr = kin.v * sth + vdown * cth  # compressive normal rate, docs/model.md decision 2
                if vr > 0.0:
                    sig += csd * vr  # eq. (4.3) soil damping stress, eq. (4.4)
                    if split:
                        ssc += wsth * (csd * vr)
                        scc += wcth * (csd * vr)
            jx, jy = shear_displacement(R, th1, sin1, th, sth, kf, tan_a)
            if tr:  # transient slip: rolling (eqs. 4.7, 4.8) blended to the standing contact
                jx = sv * jx + stx
                jy = sv * jy + sty
            tx, ty = shear_stress(jx, jy, kx, ky, mags * (c + sig * tphi))
            ifx += w * (tx * cth - sig * sth)  # eq. (4.11)
            ifz += w * (tx * sth + sig * cth)  # eq. (4.12)
            ify += w * ty  # eq. (4.13)
            imz += w * ty * sth  # eq. (4.14)
            imy += w * tx  # eq. (4.15)
            imyc += w * tx * cth
            irc += wsth * sig  # eq. (4.16), with b R (docs/model.md decision 3)
            if split:
                its += wsth * tx
    return ifx, ify, ifz, imy, imyc, imz, irc, its, ssl, scl, ssh, sch, ssc, scc, ssp, scp


#: what :func:`_contact` hands to the energy split of :func:`step` when there is no contact
_NO_PARTS = (0.0,) * 17


@njit
def contact(p, gx, gw, z, delta, vdown, kin, rut, out):
    """Forces of one KIMA contact; writes ``out`` and returns Fz [N].

    Parameters
    ----------
    p : ndarray
        Parameter vector (``P_*`` indices, SI).
    gx, gw : ndarray
        Gauss-Legendre nodes and weights on [-1, 1] (points per contact region).
    z : float
        Soil sinkage of the substitute circle's lowest point [m], >= 0.
    delta : float
        Carcass deflection [m] (0 for the rigid tire).
    vdown : float
        Downward velocity of the contact circle's centre [m/s] (soil damping, eq. 4.3).
    kin : Kinematics
        ``slip`` [-] in [-1, 1] (eq. 4.22), ``tan_a`` [-] (eq. 4.25), ``v`` = |v_x| [m/s]
        (soil damping, eq. 4.3), ``sv`` rolling factor in [0, 1] (0 static: symmetric
        contact, no shear; 1 rolling), ``x0`` travelled distance of the wheel centre [m]
        (rut memory look-up), ``sdir`` direction of travel along x (+1 or -1) and
        ``bristle``: 0 the seed's standstill blend, the shear stress is scaled by ``sv``;
        1 the transient-slip contact of the dynamic step (extension beyond the seed,
        docs/model.md): the shear is not scaled, the shear displacement blends from
        eqs. (4.7), (4.8) (``sv`` = 1) to the uniform displacement of a standing wheel,
        j_x = slip sigma_x, j_y = tan_a sigma_y (``sv`` = 0).  Both are identical for
        ``sv`` = 1 up to rounding.
    rut : RutMemory
        Rut memory (arrays of size 0: virgin soil everywhere).
    out : ndarray
        Output vector (``O_*``), written (the energy accumulators ``out[O_E0:]`` are 0: they
        belong to :func:`step`).
    """
    return _contact(p, gx, gw, z, delta, vdown, kin, rut, out, False)[0]


@njit
def _contact(p, gx, gw, z, delta, vdown, kin, rut, out, split):
    """:func:`contact`; returns (Fz [N], parts), ``parts`` what the energy split needs.

    ``parts`` = (b R [m^2], R [m], e [m], the integrals over theta [Pa rad] of tau_x, tau_x cos,
    tau_x sin, tau_y, sigma sin, sigma cos, and the sin/cos moments of the line, reload-damping
    and soil-damping parts of sigma (:func:`integrate`)); all 0 without contact.
    """
    r = p[P_R]
    b = p[P_B]
    n = p[P_N]
    k = p[P_KC] / b + p[P_KPHI]
    for j in range(NO):
        out[j] = 0.0
    if z <= 0.0:
        out[O_FLAG] = F_NO_CONTACT
        out[O_DEFL] = delta
        out[O_SLIP] = kin.slip
        out[O_ALPHA] = math.atan(kin.tan_a)
        return 0.0, _NO_PARTS
    z, R, th1, th2, thm, lcon, flags = geometry(p, z, delta, kin.slip, kin.sv)
    ifx, ify, ifz, imy, imyc, imz, irc, its, ssl, scl, ssh, sch, ssc, scc, ssp, scp = integrate(
        p, gx, gw, z, R, th1, th2, thm, lcon, vdown, kin, rut, split)
    sdir = kin.sdir
    bR = b * R
    out[O_FX] = sdir * bR * ifx
    out[O_FZ] = bR * ifz
    out[O_FY] = -bR * ify  # opposes the lateral slip
    out[O_MZ] = -sdir * bR * R * imz
    # moment about the wheel centre, which lies e = R - (r - delta) below the substitute
    # circle's centre: lever R - e cos(theta) for the shear (r - delta at the lowest point),
    # and the radial stress acts at arm e; eq. (4.15) is the e = 0 case (rigid tire, or the
    # seed's moment about the substitute centre, p[P_MYSEED] = 1); docs/model.md "spin moment"
    e = R - (r - delta) if (delta > 0.0 and p[P_MYSEED] < 0.5) else 0.0
    out[O_MY] = -sdir * bR * (R * imy - e * imyc + e * irc)  # resists a driven wheel
    out[O_RC] = bR * irc
    out[O_SINK] = z
    out[O_DEFL] = delta
    out[O_SLIP] = kin.slip
    out[O_ALPHA] = math.atan(kin.tan_a)
    out[O_LCON] = lcon
    out[O_TH1] = th1
    out[O_TH2] = th2
    out[O_RSUB] = R
    rut_depth = z - k * z ** n / p[P_KU]  # plastic depth after unloading to p = 0, eq. (2.14)
    out[O_RUT] = rut_depth if rut_depth > 0.0 else 0.0
    out[O_FLAG] = flags
    return out[O_FZ], (bR, R, e, imy, imyc, its, ify, irc, ifz - its, ssl, scl, ssh, sch, ssc, scc, ssp, scp)


#: Layout of the packed contact arguments of :func:`contact_packed` (a float64 array).
(C_Z, C_DELTA, C_VDOWN, C_SLIP, C_TAN, C_V, C_SV, C_X0, C_SDIR, C_BRISTLE) = range(10)
NC = 10


@njit("float64(float64[:], float64[:], float64[:], float64[:], int64[:], float64[:], float64[:])")
def contact_packed(p, gx, gw, c, mem_tag, mem_z, out):
    """:func:`contact` with its scalar arguments packed in one float64 array ``c`` (``C_*``).

    The entry point for callers in Python (:func:`solver.kima.contact_at`, benchmarks): an
    array argument is dispatched by numba in a fraction of the time a record takes.
    ``c`` = [z, delta, vdown, slip, tan_a, v, sv, x0, sdir, bristle] (SI, see :func:`contact`);
    ``mem_tag``, ``mem_z`` the rut memory (size 0: virgin soil).  Returns Fz [N].
    """
    kin = Kinematics(c[C_SLIP], c[C_TAN], c[C_V], c[C_SV], c[C_X0], c[C_SDIR], c[C_BRISTLE])
    return contact(p, gx, gw, c[C_Z], c[C_DELTA], c[C_VDOWN], kin, RutMemory(mem_tag, mem_z, p[P_MEMDX]), out)


@njit("UniTuple(float64, 4)(float64[:], float64, float64, float64, float64)")
def kinematics(p, vx, vy, omega, r_eff):
    """Slip, tan(slip angle), speed and travel direction from the wheel-centre motion.

    Parameters
    ----------
    p : ndarray
        Parameter vector (uses ``P_VEPS``).
    vx, vy : float
        Wheel-centre velocity in the wheel frame [m/s].
    omega : float
        Spin rate [rad/s], > 0 rolling forward.
    r_eff : float
        Effective rolling radius R_e [m] of eq. (4.22).

    Returns
    -------
    slip : float
        eq. (4.22), in [-1, 1], > 0 driving, in the direction of travel.
    tan_a : float
        eq. (4.25) v_y / |v_x| (|v_x| floored at v_eps, |alpha| <= 89 deg).
    sv : float
        Rolling factor in [0, 1] (1 above ``v_eps``).
    sdir : float
        Direction of travel, +1 or -1.
    """
    veps = p[P_VEPS]
    sdir = 1.0
    if vx < 0.0 or (vx == 0.0 and omega < 0.0):
        sdir = -1.0
    v = abs(vx)
    w = sdir * omega * r_eff  # rim speed in the travel direction
    vref = max(v, abs(w), abs(vy))
    sv = min(1.0, vref / veps)
    slip = 0.0
    if w >= v and w > 0.0:
        slip = 1.0 - v / w  # eq. (4.22) driving
    elif v > 0.0:
        slip = w / v - 1.0  # eq. (4.22) braking
    if slip > 1.0:
        slip = 1.0
    if slip < -1.0:
        slip = -1.0
    tan_a = vy / max(v, veps)  # eq. (4.25)
    if tan_a > TAN_ALPHA_MAX:
        tan_a = TAN_ALPHA_MAX
    if tan_a < -TAN_ALPHA_MAX:
        tan_a = -TAN_ALPHA_MAX
    return slip, tan_a, sv, sdir


@njit("void(float64[:], int64)")
def add_flags(out, bits):
    """OR the flag ``bits`` (int) into ``out[O_FLAG]``: a set bit stays one bit, never a sum."""
    out[O_FLAG] = float(int(out[O_FLAG]) | bits)


@njit
def _solve_sinkage(p, gx, gw, load, delta, kin, z0, rut, out):
    """Soil sinkage z [m] with Fz(z; delta) = load [N], steady (no vertical motion).

    Bracketed secant (Illinois) with bisection safeguard on z in [0, zmax].
    Returns (z, flags).
    """
    r = p[P_R]
    zlo = 0.0
    flo = -load
    zhi = max(z0, Z_FIRST)
    # expand the upper bracket until Fz(zhi) >= load (or the clamp depth)
    zmax = Z_BRACKET_MAX * r
    fhi = contact(p, gx, gw, zhi, delta, 0.0, kin, rut, out) - load
    it = 0
    while fhi < 0.0 and it < Z_EXPAND_MAX:
        zlo, flo = zhi, fhi
        zhi = min(2.0 * zhi, zmax)
        fhi = contact(p, gx, gw, zhi, delta, 0.0, kin, rut, out) - load
        it += 1
        if zhi >= zmax:
            break
    if fhi < 0.0:
        return zhi, F_SOIL_CLAMP
    side = 0
    zc = zhi
    for it in range(STEADY_MAXIT):
        # Illinois regula falsi
        zc = (zlo * fhi - zhi * flo) / (fhi - flo)
        if not (zlo < zc < zhi):
            zc = 0.5 * (zlo + zhi)
        fc = contact(p, gx, gw, zc, delta, 0.0, kin, rut, out) - load
        if abs(fc) <= ROOT_RTOL * load or (zhi - zlo) < ROOT_XTOL:
            return zc, 0
        if fc > 0.0:
            zhi, fhi = zc, fc
            if side == 1:
                flo *= 0.5
            side = 1
        else:
            zlo, flo = zc, fc
            if side == -1:
                fhi *= 0.5
            side = -1
    return zc, F_NOT_CONVERGED


@njit("void(float64[:], float64[:], float64[:], float64, float64, float64, float64, float64[:])")
def steady(p, gx, gw, load, slip, tan_a, speed, out):
    """Steady rolling at wheel load ``load`` [N]: vertical equilibrium Fz = load.

    Rigid mode (``p[P_MODE] == 0``): delta = 0, R = r.  Deformable mode: the
    static carcass gives delta = load / K_t (eq. 4.17 with v_t = 0, clamped at
    the rim), R from eq. (4.18).  Auto mode (``Mode.AUTO``): Wong's critical
    pressure, eq. (2.38), picks one of them.  Writes the outputs to ``out``;
    the flags are the OR of the contact's and the solvers' bits.

    Parameters
    ----------
    p, gx, gw : ndarray
        Parameters and quadrature (see :func:`contact`).
    load : float
        Wheel load [N], > 0.
    slip : float
        Longitudinal slip [-].
    tan_a : float
        tan of the slip angle [-].
    speed : float
        Travel speed [m/s] (soil damping; below ``v_eps`` the contact blends
        to the static, symmetric one of a standing wheel).
    out : ndarray
        Output vector, written.
    """
    if load <= 0.0:
        for j in range(NO):
            out[j] = 0.0
        out[O_FLAG] = F_NO_CONTACT
        return
    mode = p[P_MODE]
    if mode == MODE_AUTO:  # auto: Wong's critical pressure, eq. (2.38)
        mode = 0.0 if p[P_PI] >= critical_pressure(p, load) else MODE_DEFORMABLE
    delta = 0.0
    dflag = 0
    if mode == MODE_DEFORMABLE:
        delta = load / p[P_KT]  # eq. (4.17), static
        if delta > p[P_DMAX]:
            delta = p[P_DMAX]
            dflag = F_DEFL_CLAMP
    n = p[P_N]
    k = p[P_KC] / p[P_B] + p[P_KPHI]
    # Bekker's rigid wheel, eq. (2.22), inverted for the first bracket
    z0 = (3.0 * load / ((3.0 - n) * p[P_B] * k * math.sqrt(2.0 * p[P_R]))) ** (2.0 / (2.0 * n + 1.0))
    rut = RutMemory(np.zeros(0, dtype=np.int64), np.zeros(0), p[P_MEMDX])
    sv = min(1.0, abs(speed) / p[P_VEPS])  # standing wheel: static, symmetric contact
    kin = Kinematics(slip, tan_a, abs(speed), sv, 0.0, 1.0, 0.0)
    z, zflag = _solve_sinkage(p, gx, gw, load, delta, kin, min(z0, 0.5 * p[P_R]), rut, out)
    contact(p, gx, gw, z, delta, 0.0, kin, rut, out)
    add_flags(out, zflag | dflag)


@pjit
def steady_array(p, gx, gw, loads, slips, tans, speeds, out):
    """:func:`steady` over arrays of operating points (parallel); ``out`` is (N, NO).

    Compiled on first use (float64 arrays), so that the FMU, which never
    sweeps, does not load it at import.
    """
    for j in prange(loads.shape[0]):
        steady(p, gx, gw, loads[j], slips[j], tans[j], speeds[j], out[j])


@njit
def _mem_update(rut, x0, sdir, z, R, th1, th2):
    """Record the wheel surface depth [m] under the contact at the memory nodes."""
    if rut.tag.shape[0] == 0:
        return
    dx = rut.dx
    xa = x0 + sdir * R * math.sin(th2)
    xb = x0 + sdir * R * math.sin(th1)
    ja = int(math.ceil(min(xa, xb) / dx))
    jb = int(math.floor(max(xa, xb) / dx))
    for j in range(ja, jb + 1):
        zw = _chord_depth(z, R, x0, sdir, j * dx)
        if zw > 0.0:
            _mem_store(rut.tag, rut.z, j, zw)


@njit
def _carcass_residual(p, gx, gw, delta, sub, kin, rut, out):
    """Backward-Euler residual of the carcass in series with the soil [N].

    g(delta) = K_t delta + D_t (delta - delta_n)/h - F_z,soil(d - delta, ddot - (delta - delta_n)/h)
    (eq. 4.17 with the soil force of eq. 4.12); increasing in delta.  Also returns the
    contact's energy-split parts (:func:`_contact`).
    """
    ddel = (delta - sub.delta_n) / sub.hs
    zdot = sub.ddot - ddel
    fz, parts = _contact(p, gx, gw, sub.d - delta, delta, zdot, kin, rut, out, True)
    if fz < 0.0:
        fz = 0.0
    return p[P_KT] * delta + p[P_DT] * ddel - fz, parts  # eq. (4.17)


@njit
def _solve_deflection(p, gx, gw, state, lo, sub, kin, rut, out):
    """Backward-Euler carcass deflection [m]: root of :func:`_carcass_residual` in (lo, min(d, dmax)].

    Safeguarded Newton-secant: the residual is increasing and nearly linear,
    slope K_t + D_t / h + dFz/dz (the soil part kept in ``state[S_KSOIL]``
    from the last step).  It starts from a predictor, the root of the
    residual linearised about the last step's soil force (``out[O_FZ]`` on
    entry), and stops at |g| <= 1e-11 K_t d: about three evaluations per
    sub-step in the excavator run (four from the previous deflection at
    1e-13).  ``lo`` (free relaxation) has g <= 0.
    Returns (delta, flags, parts); ``out`` and ``parts`` (:func:`_contact`) hold the contact
    at the last evaluation.
    """
    d, ddot, hs, delta_n = sub.d, sub.ddot, sub.hs, sub.delta_n
    dmax = p[P_DMAX]
    hi = min(d, dmax)
    hi_checked = False
    slope = p[P_KT] + p[P_DT] / hs + state[S_KSOIL]
    scale = p[P_KT] * max(d, D_SCALE_MIN)
    # predictor: the last step's soil force out[O_FZ] moved by the soil stiffness over this sub-step
    pred = delta_n - (p[P_KT] * delta_n - out[O_FZ] - state[S_KSOIL] * ddot * hs) / slope
    delta = pred if lo < pred < hi else (delta_n if lo < delta_n < hi else 0.5 * (lo + hi))
    dprev = delta
    gprev = 0.0
    parts = _NO_PARTS
    for it in range(DEFL_MAXIT):
        g, parts = _carcass_residual(p, gx, gw, delta, sub, kin, rut, out)
        if delta >= hi and g <= 0.0:  # the root lies beyond the rim (or at z = 0)
            return hi, (F_DEFL_CLAMP if hi >= dmax else 0), parts
        if abs(g) <= ROOT_RTOL * scale or (hi - lo) < ROOT_XTOL:
            ks = slope - p[P_KT] - p[P_DT] / hs
            state[S_KSOIL] = ks if ks > 0.0 else 0.0
            return delta, 0, parts
        if g > 0.0:
            hi = delta
            hi_checked = True
        else:
            lo = delta
        if it > 0 and delta != dprev:
            snew = (g - gprev) / (delta - dprev)
            if snew > 0.0:
                slope = snew
        dprev, gprev = delta, g
        dnew = delta - g / slope
        if dnew >= hi:
            dnew = hi if not hi_checked else 0.5 * (lo + hi)
            hi_checked = True
        elif dnew <= lo:
            dnew = 0.5 * (lo + hi)
        delta = dnew
    return delta, F_NOT_CONVERGED, parts


@njit
def _energy_split(state, parts, r, vt, wt, vy, zdot, hs):
    """Add one sub-step's work [J] of the contact's stress parts to the accumulators in ``state``.

    docs/model.md "Energy by mechanism".  The wheel surface point at contact angle theta moves
    into the soil (along the outward normal) at v_n = v_t sin theta + zdot cos theta and its
    tread slips over it (along the tangent) at v_s = w_t r - v_t cos theta + zdot sin theta,
    the tread speed w_t r of the shear law (eqs. 4.7, 4.22); the work rate of the normal stress is
    b R int sigma v_n dtheta, of the shear b R int (tau_x v_s + tau_y v_y) dtheta.  The rest of
    the spin work, w_t b R int (tau_x (R - e cos theta - r) + sigma e sin theta) dtheta, comes from
    the levers of the spin moment about the wheel centre (:func:`contact`: e below the
    substitute circle's centre) against that tread speed: the deformable carcass's rolling work
    (``E_ROLL``; 0 for the rigid tire, R = r, e = 0).

    Parameters
    ----------
    state : ndarray
        Dynamic state; the accumulators ``S_E0 + E_*`` are updated.
    parts : tuple
        :func:`_contact`'s energy-split parts at the accepted sub-step.
    r : float
        Unloaded tire radius [m].
    vt : float
        Wheel-centre speed along the contact's travel direction, sdir v_x [m/s].
    wt : float
        Spin rate in that direction, sdir omega [rad/s].
    vy : float
        Lateral velocity [m/s].
    zdot : float
        Sinkage rate of the contact circle's lowest point [m/s] (> 0 sinking).
    hs : float
        Sub-step [s]; the rates are taken at its end (backward Euler, as the forces).
    """
    bR, R, e, t, tc, ts, ty, ss, sc, ssl, scl, ssh, sch, ssc, scc, ssp, scp = parts
    if bR == 0.0:
        return
    ve = vt
    w = bR * hs
    # the virgin branch is the rest of sigma
    ssv = ss - ssl - ssh - ssc - ssp
    scv = sc - scl - sch - scc - scp
    state[S_E0 + E_COMP] += w * (ssv * ve + scv * zdot)
    state[S_E0 + E_ELAST] += w * (ssl * ve + scl * zdot)
    state[S_E0 + E_CH] += w * (ssh * ve + sch * zdot)
    state[S_E0 + E_CS] += w * (ssc * ve + scc * zdot)
    state[S_E0 + E_LOOP] += w * (ssp * ve + scp * zdot)
    state[S_E0 + E_SLIP] += w * (wt * r * t - vt * tc + zdot * ts + vy * ty)
    state[S_E0 + E_ROLL] += w * wt * ((R - r) * t - e * tc + e * ss)
    state[S_E0 + E_TRAC] += w * vt * tc


@njit("float64(float64)")
def _low_speed_fade(v):
    """Weight [-] of the low-speed damping: 0.5 (1 + cos(pi v / V_low)) below V_low, else 0."""
    if v >= TRANSIENT_V_LOW:
        return 0.0
    return 0.5 * (1.0 + math.cos(math.pi * v / TRANSIENT_V_LOW))


@njit("UniTuple(float64, 4)(float64[:], float64[:], float64, float64, float64, float64, float64, float64, float64, float64)")
def transient_slip(p, state, vx, vy, omega, r_eff, sdir_i, hs, slip_i, tan_i):
    """One backward-Euler sub-step of the transient slip; returns what the contact needs.

    Extension beyond the seed (the first-order relaxation-length tire model,
    e.g. Pacejka, *Tire and Vehicle Dynamics*, ch. 7): instead of eqs. (4.22)
    and (4.25) evaluated from the instantaneous velocities, a longitudinal
    state q (slip in the wheel frame) and a lateral state beta = tan(alpha) obey

        sigma_x dq/dt + V_ref q = omega r_eff - v_x,   V_ref = max(|v_x|, |omega r_eff|)
        sigma_y dbeta/dt + |v_x| beta = v_y

    whose steady solutions are eq. (4.22) (driving 1 - v/w, braking w/v - 1)
    and eq. (4.25).  Each is integrated with backward Euler over the sub-step
    ``hs`` (unconditionally stable).  A standing wheel (V_ref = 0) integrates
    the slip displacement: sigma_x q is the rim's displacement over the soil
    (a bristle).  Anti-windup: |q| <= min(1, max(5 K_x / sigma_x, |slip_i|)),
    |beta| <= min(tan 89 deg, max(5 K_y / sigma_y, |tan_i|)) with the
    instantaneous values ``slip_i``, ``tan_i`` of :func:`kinematics` (both
    bounds lie above the steady solutions, so these are unchanged).  Below
    ``TRANSIENT_V_LOW`` a damping term fades in, the slip that the slip
    velocity would accumulate in ``TRANSIENT_TAU``.

    The rolling shape of the contact (exit angle eq. 4.6 with k_r, theta_m
    eq. 2.23, the shear of eq. 4.7) replaces the symmetric contact of a
    standing wheel over the travelled distance, not by the instantaneous
    speed: a signed state g moves towards sign(v_x) by |v_x| dt / sigma_x
    (so it reaches +-1 exactly after sigma_x of travel and stays there);
    |g| is the rolling factor and sign(g) the side of the entry angle, so
    both pass continuously through the symmetric contact (g = 0) when the
    travel direction reverses.

    Parameters
    ----------
    p : ndarray
        Parameters (``P_SIGX``, ``P_SIGY`` relaxation lengths [m], 0 = off; ``P_KX``, ``P_KY`` [m]).
    state : ndarray
        Dynamic state; ``S_SLIPX``, ``S_BETA`` and ``S_GEO`` updated.
    vx, vy : float
        Wheel-centre velocity in the wheel frame [m/s].
    omega : float
        Spin rate [rad/s].
    r_eff : float
        Rolling radius [m] of eq. (4.22).
    sdir_i : float
        Direction of travel of :func:`kinematics` (used while g = 0).
    hs : float
        Sub-step [s].
    slip_i, tan_i : float
        Instantaneous slip [-] and tan(alpha) [-] (:func:`kinematics`); returned for a
        direction whose relaxation length is 0.

    Returns
    -------
    slip : float
        Longitudinal slip [-] for the forces, in [-1, 1], positive driving in the direction ``sdir``.
    tan_a : float
        tan(slip angle) [-] for the forces, |alpha| <= 89 deg.
    sv : float
        Rolling factor |g| in [0, 1].
    sdir : float
        Side of the entry angle, +1 or -1.
    """
    tmax = TAN_ALPHA_MAX
    sigx = p[P_SIGX]
    sigy = p[P_SIGY]
    # rolling shape: g moves towards sign(vx) by |vx| hs / sigma (reaches it after sigma of travel)
    sg = sigx if sigx > 0.0 else sigy
    g = state[S_GEO]
    dg = abs(vx) * hs / sg
    target = 1.0 if vx > 0.0 else (-1.0 if vx < 0.0 else g)
    g = min(g + dg, target) if target > g else max(g - dg, target)
    state[S_GEO] = g
    sdir = sdir_i
    if g > 0.0:
        sdir = 1.0
    elif g < 0.0:
        sdir = -1.0
    slip = sdir * sdir_i * slip_i  # eq. (4.22) on the entry side
    tan_a = tan_i
    if sigx > 0.0:
        wr = omega * r_eff
        us = wr - vx  # slip velocity, wheel frame [m/s]
        vref = max(abs(vx), abs(wr))
        a = hs / sigx
        q = (state[S_SLIPX] + a * us) / (1.0 + a * vref)  # backward Euler; steady: eq. (4.22)
        cap = min(1.0, max(TRANSIENT_SAT * p[P_KX] / sigx, abs(slip_i)))
        q = min(cap, max(-cap, q))
        state[S_SLIPX] = q
        slip = sdir * (q + _low_speed_fade(vref) * TRANSIENT_TAU / sigx * us)
        slip = min(1.0, max(-1.0, slip))
    if sigy > 0.0:
        v = abs(vx)
        a = hs / sigy
        b = (state[S_BETA] + a * vy) / (1.0 + a * v)  # backward Euler; steady: eq. (4.25)
        cap = min(tmax, max(TRANSIENT_SAT * p[P_KY] / sigy, abs(tan_i)))
        b = min(cap, max(-cap, b))
        state[S_BETA] = b
        tan_a = b + _low_speed_fade(v) * TRANSIENT_TAU / sigy * vy
        tan_a = min(tmax, max(-tmax, tan_a))
    return slip, tan_a, abs(g), sdir


@njit("void(float64[:], float64[:], float64[:], float64[:], int64[:], float64[:], float64, float64, float64, float64, float64, float64, float64, float64[:])")
def step(p, gx, gw, state, mem_tag, mem_z, x, zc, vx, vy, vz, omega, h, out):
    """Advance the dynamic contact over a communication step ``h`` [s].

    Parameters
    ----------
    p, gx, gw : ndarray
        Parameters and quadrature.
    state : ndarray
        Internal state (``S_DELTA`` carcass deflection [m], ``S_TIME`` [s],
        ``S_KSOIL`` last soil stiffness estimate [N/m] for the Newton start,
        ``S_SLIPX``, ``S_BETA``, ``S_GEO`` the transient slip states [-], see
        :func:`transient_slip`); updated.
    mem_tag, mem_z : ndarray
        Rut memory (plastic sinkage along x; with ``p[P_RHO]`` < 1 ``mem_z`` may hold the
        reload datum block of :data:`RutMemory`); updated.
    x : float
        Travelled distance of the wheel centre at the step start [m].
    zc : float
        Wheel-centre height above the undisturbed soil surface at the step start [m].
    vx, vy, vz : float
        Wheel-centre velocity in the wheel frame [m/s] (vz up).
    omega : float
        Spin rate [rad/s].
    h : float
        Step size [s], > 0.
    out : ndarray
        Outputs at the end of the step, written.

    Notes
    -----
    Positions are advanced with the velocities inside the step (x + vx t,
    zc + vz t); the step is split into ``ceil(h / h_max)`` sub-steps.  The
    deformable carcass (K_t, D_t) in series with the soil is integrated with
    backward Euler; its residual is monotone in delta, so a bracketed secant
    finds the unique root.  The rigid tire has no state but the rut memory
    (and the transient slip).

    With a relaxation length ``p[P_SIGX]`` or ``p[P_SIGY]`` > 0 (extension
    beyond the seed, docs/model.md "Transient slip") the slip and slip angle
    are the states of :func:`transient_slip` (advanced per sub-step, also
    while the wheel is out of contact) and the contact is evaluated with
    ``bristle = 1`` (see :func:`contact`); with both 0 the step is the seed's
    instantaneous one, eqs. (4.22), (4.25), and the transient states are not
    touched.

    Every sub-step adds its work [J] by mechanism to the accumulators ``state[S_E0:]``
    (:func:`_energy_split` and the carcass terms; docs/model.md "Energy by mechanism"),
    copied to ``out[O_E0:]`` at the end of the step.
    """
    r = p[P_R]
    nsub = max(1, math.ceil(h / p[P_HMAX] - NSUB_TOL))
    hs = h / nsub
    slip_i, tan_i, sv, sdir_i = kinematics(p, vx, vy, omega, r)
    slip, tan_a, sdir = slip_i, tan_i, sdir_i
    transient = p[P_SIGX] > 0.0 or p[P_SIGY] > 0.0
    bristle = 1.0 if transient else 0.0
    v = abs(vx)
    ddot = -vz
    deformable = p[P_MODE] == MODE_DEFORMABLE
    rut = RutMemory(mem_tag, mem_z, p[P_MEMDX])
    kt = p[P_KT]
    dt = p[P_DT]
    for ks in range(1, nsub + 1):
        t = ks * hs
        xs = x + vx * t
        d = r - (zc + vz * t)
        delta_n = state[S_DELTA]
        flags = 0
        if transient:
            slip, tan_a, sv, sdir = transient_slip(p, state, vx, vy, omega, r, sdir_i, hs, slip_i, tan_i)
        kin = Kinematics(slip, tan_a, v, sv, xs, sdir, bristle)
        zdot = ddot
        if not deformable:
            z = d
            delta = 0.0
            parts = _contact(p, gx, gw, z, 0.0, ddot, kin, rut, out, True)[1]
        else:
            # free carcass relaxation (no soil force) bounds the root from below
            dfree = delta_n * dt / (dt + kt * hs)
            if d <= dfree:
                delta = dfree
                parts = _contact(p, gx, gw, 0.0, delta, 0.0, kin, rut, out, True)[1]
            else:
                delta, fl, parts = _solve_deflection(p, gx, gw, state, dfree, Substep(d, ddot, hs, delta_n),
                                                     kin, rut, out)
                flags |= fl
            z = d - delta
            zdot = ddot - (delta - delta_n) / hs
            if out[O_DEFL] != delta:  # outputs of the last residual are not at the accepted root
                parts = _contact(p, gx, gw, z, delta, zdot, kin, rut, out, True)[1]
            ddel = delta - delta_n  # carcass, eq. (4.17) by backward Euler: K_t delta + D_t ddel / hs
            state[S_E0 + E_KT] += kt * delta * ddel
            state[S_E0 + E_DT] += dt * ddel * ddel / hs
        _energy_split(state, parts, r, sdir * vx, sdir * omega, vy, zdot, hs)
        state[S_DELTA] = delta
        add_flags(out, flags)
        if p[P_RHO] < 1.0:  # the two-slope reload loop also unloads the nodes the wheel left
            _mem_update_secant(rut, xs, sdir, out[O_SINK] if z > 0.0 else 0.0, out[O_RSUB] if z > 0.0 else r,
                               out[O_TH1], out[O_TH2], p[P_KC] / p[P_B] + p[P_KPHI], p[P_N], p[P_KU], p[P_RHO],
                               max(out[O_RSUB], r))
        elif z > 0.0:
            _mem_update(rut, xs, sdir, out[O_SINK], out[O_RSUB], out[O_TH1], out[O_TH2])
    state[S_TIME] += h
    for j in range(NE):
        out[O_E0 + j] = state[S_E0 + j]
