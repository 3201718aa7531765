"""Numba kernels of the KIMA tire-soil contact (seed ch. 4.1, DESIGN.md §3).

Layering (as numba-stats): scalar kernels (one contact) -> array kernels
(``prange`` over operating points) -> the small public wrappers in
:mod:`solver.kima.api`.  Kernels are pure functions of their arguments; the
only mutated arguments are explicit output/state arrays.  All quantities SI.

Parameter vector ``p`` (float64, length :data:`NP`), indices ``P_*``; output
vector ``out`` (float64, length :data:`NO`), indices ``O_*``.

Geometry: theta is measured from the downward vertical, positive towards the
direction of travel; entry angle theta1 > 0, exit angle theta2 <= 0.  The
wheel surface point at theta lies ``z - R (1 - cos theta)`` below the original
soil surface when the lowest point of the substitute circle of radius R is at
soil sinkage ``z``.
"""

import math

import numpy as np
from numba import prange

from .._jit import njit, pjit

__all__ = [
    "NP", "NO", "NS", "OUTPUT_NAMES",
    "contact", "contact_array", "steady", "steady_array", "step", "kinematics",
    "substitute_radius", "mem_lookup", "critical_pressure",
]

# ---- parameter indices ---------------------------------------------------
(P_R, P_B, P_KT, P_DT, P_KC, P_KPHI, P_N, P_C, P_PHI, P_KX, P_KY, P_CS, P_KR,
 P_C1, P_C2, P_KU, P_DAMP, P_MODE, P_BRAKE, P_VEPS, P_DMAX, P_HMAX, P_MEMDX, P_PI, P_MYSEED) = range(25)
NP = 25

# ---- output indices --------------------------------------------------------
(O_FX, O_FY, O_FZ, O_MY, O_MZ, O_RC, O_SINK, O_DEFL, O_SLIP, O_ALPHA, O_LCON,
 O_TH1, O_TH2, O_RSUB, O_RUT, O_FLAG) = range(16)
NO = 16
OUTPUT_NAMES = ("Fx", "Fy", "Fz", "My", "Mz", "Rc", "sinkage", "deflection", "slip",
                "slip_angle", "contact_length", "theta1", "theta2", "R", "rut_depth", "flags")

# ---- dynamic state indices -------------------------------------------------
S_DELTA, S_TIME, S_KSOIL = 0, 1, 2
NS = 3

#: flag bits
F_SOIL_CLAMP = 1.0      # soil sinkage reached R (theta1 = 90 deg): clamped
F_DEFL_CLAMP = 2.0      # carcass deflection reached the rim: clamped
F_NO_CONTACT = 4.0      # wheel above the soil
F_NOT_CONVERGED = 8.0   # root finder hit its iteration limit

_TINY = 1e-12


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
def _sigma_static(k, n, ku, R, z, cosf, sinf, x0, sdir, mem_tag, mem_z, dx):
    """Static radial stress [Pa] at a contact angle given by its cosine and sine.

    Virgin soil: eq. (4.1) sigma = (kc/b + kphi) (R (cos theta - cos theta1))^n.
    Soil compacted earlier to z_A deeper than the wheel surface here:
    Wong's unloading/reloading line, eq. (2.14) p = k z_A^n - k_u (z_A - z).
    """
    zw = z - R * (1.0 - cosf)
    if zw <= 0.0:
        return 0.0
    if mem_tag.shape[0] > 0:
        za = mem_lookup(mem_tag, mem_z, x0 + sdir * R * sinf, dx)
        if zw < za:
            s = k * math.exp(n * math.log(za)) - ku * (za - zw)  # eq. (2.14) reloading
            return s if s > 0.0 else 0.0
    return k * math.exp(n * math.log(zw))  # eq. (4.1)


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


@njit("float64(float64[:], float64[:], float64[:], float64, float64, float64, float64, float64, float64, float64, float64, float64, int64[:], float64[:], float64[:])")
def contact(p, gx, gw, z, delta, slip, tan_a, v, vdown, sv, x0, sdir, mem_tag, mem_z, out):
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
    slip : float
        Longitudinal slip i [-] in [-1, 1], eq. (4.22).
    tan_a : float
        tan of the slip angle [-], eq. (4.25).
    v : float
        Travel speed |v_x| [m/s] (soil damping, eq. 4.3).
    vdown : float
        Downward velocity of the contact circle's centre [m/s].
    sv : float
        Rolling factor in [0, 1]: 0 static (symmetric contact, no shear), 1 rolling.
    x0 : float
        Travelled distance of the wheel centre [m] (rut memory look-up).
    sdir : float
        Direction of travel along x, +1 or -1.
    mem_tag, mem_z : ndarray
        Rut memory (size 0: virgin soil everywhere).
    out : ndarray
        Output vector (``O_*``), written.
    """
    r = p[P_R]
    b = p[P_B]
    n = p[P_N]
    k = p[P_KC] / b + p[P_KPHI]
    tphi = math.tan(p[P_PHI])
    c = p[P_C]
    flags = 0.0
    for j in range(NO):
        out[j] = 0.0
    if z <= 0.0:
        out[O_FLAG] = F_NO_CONTACT
        out[O_DEFL] = delta
        out[O_SLIP] = slip
        out[O_ALPHA] = math.atan(tan_a)
        return 0.0
    zz = max(z, _TINY)
    R = substitute_radius(r, delta / zz) if delta > 0.0 else r
    if z >= R:  # theta1 would pass 90 deg: clamp (wheel deeper than its radius)
        z = R
        flags += F_SOIL_CLAMP
    th1 = math.acos(1.0 - z / R)  # eq. (4.5)
    kr = p[P_KR] + (1.0 - p[P_KR]) * (1.0 - sv)  # static contact is symmetric (kr -> 1)
    th2 = -math.acos(1.0 - kr * z / R)  # eq. (4.6), with the sign of DESIGN.md §2
    thm = sv * th1 * (p[P_C1] + p[P_C2] * slip)  # eq. (2.23) on theta1
    if thm > th1:
        thm = th1
    if thm < th2 + 1e-9 * (th1 - th2):
        thm = th2 + 1e-9 * (th1 - th2)
    lcon = R * (math.sin(th1) - math.sin(th2))
    # kinematic factor v / (w R): eq. (4.7) uses (1 - i); exact braking uses 1 / (1 + i)
    kf = 1.0 - slip
    if slip < 0.0 and p[P_BRAKE] > 0.5:
        kf = 1.0 / max(1.0 + slip, 1e-6)
    damp = p[P_DAMP] > 0.5 and lcon > 0.0
    csd = p[P_CS] / (b * lcon) if damp else 0.0
    sin1 = math.sin(th1)
    kx = p[P_KX]
    ky = p[P_KY]
    dx = p[P_MEMDX]
    ku = p[P_KU]
    ifx = 0.0
    ify = 0.0
    ifz = 0.0
    imy = 0.0
    imyc = 0.0
    imz = 0.0
    irc = 0.0
    nq = gx.shape[0]
    hasmem = mem_tag.shape[0] > 0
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
                sig = _sigma_static(k, n, ku, R, z, cth, sth, x0, sdir, mem_tag, mem_z, dx)  # eq. (4.1)
            else:
                thf = th1 - (th1 - thm) * (th - th2) / (thm - th2)  # eq. (2.24)
                sinf = math.sin(thf) if hasmem else 0.0
                sig = _sigma_static(k, n, ku, R, z, math.cos(thf), sinf, x0, sdir, mem_tag, mem_z, dx)  # eq. (4.2)
            if sig <= 0.0:
                continue
            if damp:
                vr = v * sth + vdown * cth  # DESIGN.md §3.2 compressive normal rate
                if vr > 0.0:
                    sig += csd * vr  # eq. (4.3) soil damping stress, eq. (4.4)
            jx = R * ((th1 - th) - kf * (sin1 - sth))  # eq. (4.7)
            jy = R * kf * (th1 - th) * tan_a  # eq. (4.8)
            jxn = jx / kx
            jyn = jy / ky
            je = math.sqrt(jxn * jxn + jyn * jyn)
            tx = 0.0
            ty = 0.0
            if je > 0.0:
                mag = sv * (c + sig * tphi) * (1.0 - math.exp(-je))  # eqs. (4.9), (4.10) combined
                tx = mag * jxn / je
                ty = mag * jyn / je
            ifx += w * (tx * cth - sig * sth)  # eq. (4.11)
            ifz += w * (tx * sth + sig * cth)  # eq. (4.12)
            ify += w * ty  # eq. (4.13)
            imz += w * ty * sth  # eq. (4.14)
            imy += w * tx  # eq. (4.15)
            imyc += w * tx * cth
            irc += w * sig * sth  # eq. (4.16), with b R (DESIGN.md §3.3)
    bR = b * R
    out[O_FX] = sdir * bR * ifx
    out[O_FZ] = bR * ifz
    out[O_FY] = -bR * ify  # opposes the lateral slip
    out[O_MZ] = -sdir * bR * R * imz
    # moment about the wheel centre, which lies e = R - (r - delta) below the substitute
    # circle's centre: lever R - e cos(theta) for the shear (r - delta at the lowest point),
    # and the radial stress acts at arm e; eq. (4.15) is the e = 0 case (rigid tire, or the
    # seed's moment about the substitute centre, p[P_MYSEED] = 1)
    e = R - (r - delta) if (delta > 0.0 and p[P_MYSEED] < 0.5) else 0.0
    out[O_MY] = -sdir * bR * (R * imy - e * imyc + e * irc)  # resists a driven wheel
    out[O_RC] = bR * irc
    out[O_SINK] = z
    out[O_DEFL] = delta
    out[O_SLIP] = slip
    out[O_ALPHA] = math.atan(tan_a)
    out[O_LCON] = lcon
    out[O_TH1] = th1
    out[O_TH2] = th2
    out[O_RSUB] = R
    rut = z - k * z ** n / ku  # plastic depth after unloading to p = 0, eq. (2.14)
    out[O_RUT] = rut if rut > 0.0 else 0.0
    out[O_FLAG] = flags
    return out[O_FZ]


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
    tmax = 57.28996163075943  # tan(89 deg)
    if tan_a > tmax:
        tan_a = tmax
    if tan_a < -tmax:
        tan_a = -tmax
    return slip, tan_a, sv, sdir


@njit
def _solve_sinkage(p, gx, gw, load, delta, slip, tan_a, v, sv, z0, out, mem_tag, mem_z):
    """Soil sinkage z [m] with Fz(z; delta) = load [N], steady (no vertical motion).

    Bracketed secant (Illinois) with bisection safeguard on z in [0, zmax].
    """
    r = p[P_R]
    zlo = 0.0
    flo = -load
    zhi = max(z0, 1e-4)
    # expand the upper bracket until Fz(zhi) >= load (or the clamp depth)
    zmax = 0.999 * r
    fhi = contact(p, gx, gw, zhi, delta, slip, tan_a, v, 0.0, sv, 0.0, 1.0, mem_tag, mem_z, out) - load
    it = 0
    while fhi < 0.0 and it < 60:
        zlo, flo = zhi, fhi
        zhi = min(2.0 * zhi, zmax)
        fhi = contact(p, gx, gw, zhi, delta, slip, tan_a, v, 0.0, sv, 0.0, 1.0, mem_tag, mem_z, out) - load
        it += 1
        if zhi >= zmax:
            break
    if fhi < 0.0:
        return zhi, F_SOIL_CLAMP
    side = 0
    zc = zhi
    for it in range(100):
        # Illinois regula falsi
        zc = (zlo * fhi - zhi * flo) / (fhi - flo)
        if not (zlo < zc < zhi):
            zc = 0.5 * (zlo + zhi)
        fc = contact(p, gx, gw, zc, delta, slip, tan_a, v, 0.0, sv, 0.0, 1.0, mem_tag, mem_z, out) - load
        if abs(fc) <= 1e-11 * load or (zhi - zlo) < 1e-15:
            return zc, 0.0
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
    the rim), R from eq. (4.18).  Writes the outputs to ``out``.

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
    if mode > 1.5:  # auto: Wong's critical pressure, eq. (2.38)
        mode = 0.0 if p[P_PI] >= critical_pressure(p, load) else 1.0
    delta = 0.0
    dflag = 0.0
    if mode > 0.5:
        delta = load / p[P_KT]  # eq. (4.17), static
        if delta > p[P_DMAX]:
            delta = p[P_DMAX]
            dflag = F_DEFL_CLAMP
    n = p[P_N]
    k = p[P_KC] / p[P_B] + p[P_KPHI]
    # Bekker's rigid wheel, eq. (2.22), inverted for the first bracket
    z0 = (3.0 * load / ((3.0 - n) * p[P_B] * k * math.sqrt(2.0 * p[P_R]))) ** (2.0 / (2.0 * n + 1.0))
    mem_tag = np.zeros(0, dtype=np.int64)
    mem_z = np.zeros(0)
    sv = min(1.0, abs(speed) / p[P_VEPS])  # standing wheel: static, symmetric contact
    z, zflag = _solve_sinkage(p, gx, gw, load, delta, slip, tan_a, abs(speed), sv,
                              min(z0, 0.5 * p[P_R]), out, mem_tag, mem_z)
    contact(p, gx, gw, z, delta, slip, tan_a, abs(speed), 0.0, sv, 0.0, 1.0, mem_tag, mem_z, out)
    if zflag > 0.0 and out[O_FLAG] < F_SOIL_CLAMP:
        out[O_FLAG] += zflag
    out[O_FLAG] += dflag


@pjit
def steady_array(p, gx, gw, loads, slips, tans, speeds, out):
    """:func:`steady` over arrays of operating points (parallel); ``out`` is (N, NO).

    Compiled on first use (float64 arrays), so that the FMU, which never
    sweeps, does not load it at import.
    """
    for j in prange(loads.shape[0]):
        steady(p, gx, gw, loads[j], slips[j], tans[j], speeds[j], out[j])


@pjit
def contact_array(p, gx, gw, zs, deltas, slips, tans, speeds, out):
    """:func:`contact` at given sinkages over arrays (parallel, virgin soil); ``out`` is (N, NO)."""
    for j in prange(zs.shape[0]):
        contact(p, gx, gw, zs[j], deltas[j], slips[j], tans[j], speeds[j], 0.0, 1.0, 0.0, 1.0,
                np.zeros(0, dtype=np.int64), np.zeros(0), out[j])


@njit
def _mem_update(dx, x0, sdir, z, R, th1, th2, mem_tag, mem_z):
    """Record the wheel surface depth [m] under the contact at the memory nodes."""
    if mem_tag.shape[0] == 0:
        return
    xa = x0 + sdir * R * math.sin(th2)
    xb = x0 + sdir * R * math.sin(th1)
    ja = int(math.ceil(min(xa, xb) / dx))
    jb = int(math.floor(max(xa, xb) / dx))
    for j in range(ja, jb + 1):
        s = sdir * (j * dx - x0) / R
        if s > 1.0:
            s = 1.0
        if s < -1.0:
            s = -1.0
        zw = z - R * (1.0 - math.cos(math.asin(s)))
        if zw > 0.0:
            _mem_store(mem_tag, mem_z, j, zw)


@njit
def _carcass_residual(p, gx, gw, delta, delta_n, d, ddot, hs, slip, tan_a, v, sv, x0, sdir,
                      mem_tag, mem_z, out):
    """Backward-Euler residual of the carcass in series with the soil [N].

    g(delta) = K_t delta + D_t (delta - delta_n)/h - F_z,soil(d - delta, ddot - (delta - delta_n)/h)
    (eq. 4.17 with the soil force of eq. 4.12); increasing in delta.
    """
    ddel = (delta - delta_n) / hs
    zdot = ddot - ddel
    fz = contact(p, gx, gw, d - delta, delta, slip, tan_a, v, zdot, sv, x0, sdir, mem_tag, mem_z, out)
    if fz < 0.0:
        fz = 0.0
    return p[P_KT] * delta + p[P_DT] * ddel - fz  # eq. (4.17)


@njit
def _solve_deflection(p, gx, gw, state, delta_n, lo, d, ddot, hs, slip, tan_a, v, sv, xs, sdir,
                      mem_tag, mem_z, out):
    """Backward-Euler carcass deflection [m]: root of :func:`_carcass_residual` in (lo, min(d, dmax)].

    Safeguarded Newton-secant started at the previous deflection: the residual
    is increasing and nearly linear, slope K_t + D_t / h + dFz/dz (the soil
    part kept in ``state[S_KSOIL]`` from the last step), so two or three
    evaluations usually suffice.  ``lo`` (free relaxation) has g <= 0.
    Returns (delta, flags); ``out`` holds the contact at the last evaluation.
    """
    dmax = p[P_DMAX]
    hi = min(d, dmax)
    hi_checked = False
    slope = p[P_KT] + p[P_DT] / hs + state[S_KSOIL]
    scale = p[P_KT] * max(d, 1e-6)
    delta = delta_n if lo < delta_n < hi else 0.5 * (lo + hi)
    dprev = delta
    gprev = 0.0
    for it in range(80):
        g = _carcass_residual(p, gx, gw, delta, delta_n, d, ddot, hs, slip, tan_a, v, sv, xs, sdir,
                              mem_tag, mem_z, out)
        if delta >= hi and g <= 0.0:  # the root lies beyond the rim (or at z = 0)
            return hi, (F_DEFL_CLAMP if hi >= dmax else 0.0)
        if abs(g) <= 1e-13 * scale or (hi - lo) < 1e-15:
            ks = slope - p[P_KT] - p[P_DT] / hs
            state[S_KSOIL] = ks if ks > 0.0 else 0.0
            return delta, 0.0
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
    return delta, F_NOT_CONVERGED


@njit("void(float64[:], float64[:], float64[:], float64[:], int64[:], float64[:], float64, float64, float64, float64, float64, float64, float64, float64[:])")
def step(p, gx, gw, state, mem_tag, mem_z, x, zc, vx, vy, vz, omega, h, out):
    """Advance the dynamic contact over a communication step ``h`` [s].

    Parameters
    ----------
    p, gx, gw : ndarray
        Parameters and quadrature.
    state : ndarray
        Internal state (``S_DELTA`` carcass deflection [m], ``S_TIME`` [s],
        ``S_KSOIL`` last soil stiffness estimate [N/m] for the Newton start); updated.
    mem_tag, mem_z : ndarray
        Rut memory (plastic sinkage along x); updated.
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
    finds the unique root.  The rigid tire has no state but the rut memory.
    """
    r = p[P_R]
    nsub = int(math.ceil(h / p[P_HMAX] - 1e-9))
    if nsub < 1:
        nsub = 1
    hs = h / nsub
    slip, tan_a, sv, sdir = kinematics(p, vx, vy, omega, r)
    v = abs(vx)
    ddot = -vz
    deformable = p[P_MODE] > 0.5
    for ks in range(1, nsub + 1):
        t = ks * hs
        xs = x + vx * t
        d = r - (zc + vz * t)
        delta_n = state[S_DELTA]
        flags = 0.0
        if not deformable:
            z = d
            delta = 0.0
            contact(p, gx, gw, z, 0.0, slip, tan_a, v, ddot, sv, xs, sdir, mem_tag, mem_z, out)
        else:
            # free carcass relaxation (no soil force) bounds the root from below
            dfree = delta_n * p[P_DT] / (p[P_DT] + p[P_KT] * hs)
            if d <= dfree:
                delta = dfree
                contact(p, gx, gw, 0.0, delta, slip, tan_a, v, 0.0, sv, xs, sdir, mem_tag, mem_z, out)
            else:
                delta, fl = _solve_deflection(p, gx, gw, state, delta_n, dfree, d, ddot, hs, slip,
                                              tan_a, v, sv, xs, sdir, mem_tag, mem_z, out)
                flags += fl
            z = d - delta
            if out[O_DEFL] != delta:  # outputs of the last residual are not at the accepted root
                zdot = ddot - (delta - delta_n) / hs
                contact(p, gx, gw, z, delta, slip, tan_a, v, zdot, sv, xs, sdir, mem_tag, mem_z, out)
        state[S_DELTA] = delta
        out[O_FLAG] += flags
        if z > 0.0:
            _mem_update(p[P_MEMDX], xs, sdir, out[O_SINK], out[O_RSUB], out[O_TH1], out[O_TH2],
                        mem_tag, mem_z)
    state[S_TIME] += h
