"""The Modified Drucker-Prager/Cap return mapping as it was before the speed work (reference only).

This module keeps the earlier implementation of the MDPC material update of
:mod:`solver.fe.material` unchanged, as an independent reference path: the tests
check that the engine's kernel gives the same stresses and states on random trial
states over every branch, and ``bench/bench_fe_material.py`` times both in one
process.  It is not used by the engine.  The algorithm is described in
``docs/fe_materials.md``; the property row and state vector are those of
:mod:`solver.fe.material`.
"""

import math

import numpy as np

from .._jit import njit
from .material import (NHARD, _ALPHA, _COSB, _CC, _D, _ECUT, _EPS0, _FLOW, _G, _H0, _KB, _KFLOW, _LODE,
                       _NH, _R, _S_BRANCH, _S_DISS, _S_EQDEV, _S_EVOL, _S_ITER, _S_PB, _SINB, _SPSI,
                       _TANB, _TANPSI, _TCF, _TCUT, _det3, _elastic_trial)

__all__ = ["update_stress_ref"]

_MAXIT = 60

# ---------------------------------------------------------------------------
# Modified Drucker-Prager/Cap (seed eqs. 5.6-5.11)
# ---------------------------------------------------------------------------
@njit
def _hard_pb(props, eps):
    """Hydrostatic yield stress p_b(eps_vol^pl) [Pa]: piecewise linear, constant outside the table.

    (A linear search: an O(1) index for uniformly spaced tables was measured slower in the kernel,
    docs/fe_materials.md.)"""
    n = int(props[_NH])
    e0 = props[_H0]
    if eps <= e0:
        return props[_H0 + NHARD]
    for i in range(1, n):
        ei = props[_H0 + i]
        if eps <= ei:
            ea = props[_H0 + i - 1]
            pa = props[_H0 + NHARD + i - 1]
            pb = props[_H0 + NHARD + i]
            return pa + (pb - pa) * (eps - ea) / (ei - ea)
    return props[_H0 + NHARD + n - 1]


@njit
def _cap_pa(props, kap):
    """Cap centre p_a(kappa) = (p_b - R d) / (1 + R tan(beta)) [Pa] (Abaqus DP/Cap)."""
    pb = _hard_pb(props, props[_EPS0] + kap)
    return (pb - props[_R] * props[_D]) / (1.0 + props[_R] * props[_TANB])


@njit
def _lode_factor(props, s0, s1, s2, s3, s4, s5, q):
    """g = t / q of seed eq. 5.8 with r^3 = 27/2 det(S) (r the third deviatoric invariant)."""
    kf = props[_KFLOW]
    if kf == 1.0 or q <= 0.0:
        return 1.0
    det = (s0 * s1 * s2 + 2.0 * s3 * s4 * s5 - s0 * s4 * s4 - s1 * s5 * s5 - s2 * s3 * s3)
    xi = 13.5 * det / (q * q * q)  # (r / q)^3
    if xi > 1.0:
        xi = 1.0
    elif xi < -1.0:
        xi = -1.0
    return 0.5 * (1.0 + 1.0 / kf - (1.0 - 1.0 / kf) * xi)  # seed eq. 5.8


@njit
def _t_top(props, p, pa):
    """Upper boundary t(p) of the shear surface + transition arc for p <= p_a [Pa]."""
    d = props[_D]
    tb = props[_TANB]
    al = props[_ALPHA]
    sinb = props[_SINB]
    dd = d + pa * tb
    rho = al * dd
    if p <= pa - rho * sinb:
        return d + p * tb                                     # seed eq. 5.6, F_s = 0
    dp = p - pa
    w = rho * rho - dp * dp
    if w < 0.0:
        w = 0.0
    return props[_TCF] * dd + math.sqrt(w)                     # transition surface F_t = 0


@njit
def _cap_t(props, p, pa):
    """t on the cap F_c = 0 (seed eq. 5.7) at pressure p >= p_a [Pa]."""
    tb = props[_TANB]
    r = props[_R]
    al = props[_ALPHA]
    cosb = props[_COSB]
    c = props[_CC]
    rd = r * (props[_D] + pa * tb)
    w = rd * rd - (p - pa) * (p - pa)
    if w < 0.0:
        w = 0.0
    return c / r * math.sqrt(w)


@njit
def _cap_f(props, p, t, pa):
    """Cap yield function F_c of seed eq. 5.7 [Pa]."""
    tb = props[_TANB]
    r = props[_R]
    al = props[_ALPHA]
    cosb = props[_COSB]
    c = props[_CC]
    a = r * t / c
    return math.sqrt((p - pa) * (p - pa) + a * a) - r * (props[_D] + pa * tb)


@njit(inline="always")
def _residual(props, mode, kap, kap_n, p_tr, t_tr, kb, g3):
    """Residual of a one-parameter return (parameter: kappa, the volumetric plastic strain).

    Every return has p = p_tr - K (kappa - kappa_n) (the volumetric part of the
    elastic predictor/plastic corrector).  mode 0: p - p_a(kappa) (the end of
    the bracket, where the flow becomes purely deviatoric); 1: Abaqus potential
    G_s on the shear/transition surfaces, residual t - t_top(p); 2: cap
    (associated), residual F_c; 3: associated transition, residual F_t.
    ``g3`` = 3 G g^2.  The multiplier mu follows from the p equation; where it
    is not positive (at the bracket end) its limit mu -> inf is used.
    """
    p = p_tr - kb * (kap - kap_n)
    pa = _cap_pa(props, kap)
    if mode == 0:
        return p - pa
    return _surface_residual(props, mode, p, _return_t(props, mode, p, pa, kap - kap_n, t_tr, g3), pa)


@njit
def _return_t(props, mode, p, pa, dk, t_tr, g3):
    """t after a return with volumetric plastic strain dk ending at pressure p (cap centre pa).

    The multiplier mu follows from the p equation; where it is not positive (the
    bracket end p -> p_a) its limit mu -> inf is used.
    """
    tb = props[_TANB]
    al = props[_ALPHA]
    cosb = props[_COSB]
    c = props[_CC]
    dp = p - pa
    if dk == 0.0:
        return t_tr
    if mode == 1:
        # G_s = sqrt(((p_a - p) tan b)^2 + (t / c)^2):  (p - p_a)(1 + K tan^2 b mu) = p_tr - p_a,
        # t (1 + 3G g^2 mu / c^2) = t_tr
        if dp < 0.0 and dk < 0.0:
            return t_tr / (1.0 + g3 * (dk / (tb * tb * dp)) / (c * c))
        return 0.0
    if mode == 2:
        # G_c = F_c (associated): (p - p_a)(1 + K mu) = p_tr - p_a, t (1 + 3G g^2 mu R^2 / c^2) = t_tr
        r = props[_R]
        if dp > 0.0 and dk > 0.0:
            return t_tr / (1.0 + g3 * (dk / dp) * (r / c) * (r / c))
        return 0.0
    # mode 3: transition, potential sqrt(s (p - p_a)^2 + (t - t_c)^2) centred on the circle's centre
    # (p_a, t_c), s = tan(psi) / tan(beta) (s = 1: associated): (p - p_a)(1 + K s mu) = p_tr - p_a,
    # (t - t_c)(1 + 3G g^2 mu) = t_tr - t_c
    tc = props[_TCF] * (props[_D] + pa * tb)
    if dp < 0.0 and dk < 0.0:
        return tc + (t_tr - tc) / (1.0 + g3 * dk / (props[_SPSI] * dp))
    return tc


@njit
def _surface_residual(props, mode, p, t, pa):
    """Yield function of the return's surface: 1 shear+transition (t - t_top), 2 cap, 3 transition."""
    if mode == 1:
        return t - _t_top(props, p, pa)
    if mode == 2:
        return _cap_f(props, p, t, pa)
    tb = props[_TANB]
    al = props[_ALPHA]
    cosb = props[_COSB]
    dd = props[_D] + pa * tb
    tc = props[_TCF] * dd
    return math.sqrt((p - pa) * (p - pa) + (t - tc) * (t - tc)) - al * dd


@njit
def _root(props, mode, lo, hi, flo, fhi, kap_n, p_tr, t_tr, kb, g3, xtol, ftol):
    """Bracketed root (Illinois regula falsi) of :func:`_residual` in [lo, hi]; (root, iterations)."""
    if abs(flo) <= ftol:
        return lo, 0
    if abs(fhi) <= ftol:
        return hi, 0
    side = 0
    x = lo
    for it in range(1, _MAXIT + 1):
        x = (lo * fhi - hi * flo) / (fhi - flo)
        if not (x > min(lo, hi) and x < max(lo, hi)):
            x = 0.5 * (lo + hi)
        fx = _residual(props, mode, x, kap_n, p_tr, t_tr, kb, g3)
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
    return x, _MAXIT


@njit
def _shear_solve(props, mode, fy, p_tr, t_tr, kap_n, pa_n, kb, g3, xtol, ftol):
    """Shear/transition return with an elliptic potential centred on the cap (mode 1 Abaqus' G_s,
    3 the transition circle's potential): bracket kappa in [kappa*, kappa_n], solve; (kap, p, t, iters)."""
    d = props[_D]
    tb = props[_TANB]
    alpha = props[_ALPHA]
    cosb = props[_COSB]
    lo0 = kap_n - (pa_n - p_tr) / kb
    fl0 = _residual(props, 0, lo0, kap_n, p_tr, t_tr, kb, g3)
    ks, it0 = _root(props, 0, lo0, kap_n, fl0, p_tr - pa_n, kap_n, p_tr, t_tr, kb, g3, xtol, ftol)
    if mode == 1:
        f0 = fy
    else:
        dd = d + pa_n * tb
        tc = props[_TCF] * dd
        f0 = math.sqrt((p_tr - pa_n) ** 2 + (t_tr - tc) ** 2) - alpha * dd
    fks = _residual(props, mode, ks, kap_n, p_tr, t_tr, kb, g3)
    kap, it1 = _root(props, mode, ks, kap_n, fks, f0, kap_n, p_tr, t_tr, kb, g3, xtol, ftol)
    p = p_tr - kb * (kap - kap_n)
    pa = _cap_pa(props, kap)
    if abs(ks - kap_n) > 1e-9 * (1e-3 + abs(kap_n)):
        t = _return_t(props, mode, p, pa, kap - kap_n, t_tr, g3)
    else:
        t = _t_top(props, p, pa)  # trial at the cap top: no volumetric flow
    return kap, p, t, it0 + it1


@njit(inline="always")
def _mdpc_update(props, sig, state, deps, F):
    kb = props[_KB]
    gm = props[_G]
    d = props[_D]
    tb = props[_TANB]
    tcut = props[_TCUT]
    _elastic_trial(props, sig, deps)
    p_tr = -(sig[0] + sig[1] + sig[2]) / 3.0
    s0 = sig[0] + p_tr
    s1 = sig[1] + p_tr
    s2 = sig[2] + p_tr
    s3 = sig[3]
    s4 = sig[4]
    s5 = sig[5]
    q_tr = math.sqrt(1.5 * (s0 * s0 + s1 * s1 + s2 * s2 + 2.0 * (s3 * s3 + s4 * s4 + s5 * s5)))
    g = _lode_factor(props, s0, s1, s2, s3, s4, s5, q_tr)
    t_tr = g * q_tr
    kap_n = state[_S_EVOL]
    pa_n = _cap_pa(props, kap_n)
    ftol = 1e-11 * (d + abs(p_tr) * (1.0 + tb) + t_tr + 1.0)
    # --- elastic check against the composite surface at kappa_n
    if p_tr >= pa_n:
        fy = _cap_f(props, p_tr, t_tr, pa_n)
    else:
        fy = t_tr - _t_top(props, p_tr, pa_n)
    if fy <= ftol and p_tr >= -tcut - ftol:
        state[_S_BRANCH] = 0.0
        state[_S_PB] = _hard_pb(props, props[_EPS0] + kap_n)
        state[_S_ITER] = 0.0
        return
    g3 = 3.0 * gm * g * g
    xtol = 1e-16 + 1e-14 * abs(kap_n)
    alpha = props[_ALPHA]
    cosb = props[_COSB]
    iters = 0
    branch = 0
    p = p_tr
    t = t_tr
    kap = kap_n
    if p_tr >= pa_n:
        # ---- cap (associated flow, consistent hardening): kappa in [kappa_n, kappa*]
        branch = 3
        hi0 = kap_n + (p_tr - pa_n) / kb
        fh0 = _residual(props, 0, hi0, kap_n, p_tr, t_tr, kb, g3)
        ks, it0 = _root(props, 0, kap_n, hi0, p_tr - pa_n, fh0, kap_n, p_tr, t_tr, kb, g3, xtol, ftol)
        fks = _residual(props, 2, ks, kap_n, p_tr, t_tr, kb, g3)
        kap, it1 = _root(props, 2, kap_n, ks, fy, fks, kap_n, p_tr, t_tr, kb, g3, xtol, ftol)
        iters = it0 + it1
        p = p_tr - kb * (kap - kap_n)
        pa = _cap_pa(props, kap)
        if abs(ks - kap_n) > 1e-9 * (1e-3 + abs(kap_n)):
            t = _return_t(props, 2, p, pa, kap - kap_n, t_tr, g3)
        else:
            t = _cap_t(props, p, pa)      # trial at the cap top: no volumetric flow
    elif fy > ftol:
        # ---- shear surface / transition surface
        if props[_FLOW] == 0.0:
            # Abaqus' elliptic potential G_s centred on the cap: one bracketed solve
            mode = 1
            kap, p, t, iters = _shear_solve(props, mode, fy, p_tr, t_tr, kap_n, pa_n, kb, g3, xtol, ftol)
        else:
            # associated (psi = beta) or capped dilatancy (psi <= beta, cut-off at -eps_dil)
            tpsi = props[_TANPSI]
            kap_cut = -props[_ECUT]
            if kap_cut > kap_n or tpsi == 0.0:
                kap_cut = kap_n                 # no dilation left (or psi = 0): isochoric return
            if kap_cut == kap_n:
                kap = kap_n
                p = p_tr
                t = _t_top(props, p_tr, pa_n)   # F does not move (kappa fixed): closed form
            else:
                # shear line with G = t - p tan(psi): closed form (F_s does not depend on kappa)
                dl = fy / (g3 + kb * tb * tpsi)
                p = p_tr + kb * dl * tpsi
                t = t_tr - g3 * dl
                kap = kap_n - dl * tpsi
                pa = _cap_pa(props, kap)
                if p > pa - alpha * (d + pa * tb) * tb * cosb:
                    # transition: potential sqrt(s (p - p_a)^2 + (t - t_c)^2), s = tan(psi)/tan(beta)
                    kap, p, t, iters = _shear_solve(props, 3, fy, p_tr, t_tr, kap_n, pa_n, kb, g3, xtol, ftol)
                if kap < kap_cut:
                    # dilatancy cut-off reached within the increment: dilation up to -eps_dil, then
                    # isochoric flow; the point returns onto the surface at that cap position
                    kap = kap_cut
                    p = p_tr - kb * (kap - kap_n)
                    t = _t_top(props, p, _cap_pa(props, kap))
        pa = _cap_pa(props, kap)
        branch = 1 if p <= pa - alpha * (d + pa * tb) * tb * cosb else 2
    if p < -tcut:
        # ---- tension cut-off p = -T, or the corner with the shear surface (the apex if T = d/tan b)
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
    state[_S_PB] = _hard_pb(props, props[_EPS0] + kap)
    state[_S_ITER] = iters


@njit
def update_stress_ref(props, sig, state, deps, F, dt):
    """The reference MDPC update (same arguments as :func:`solver.fe.material.update_stress`;
    MDPC rows with the seed's deviatoric section (eq. 5.8) only)."""
    if props[_LODE] != 0.0:
        raise ValueError("the reference update has only the seed's Lode-angle section (lode_form 'seed')")
    _mdpc_update(props, sig, state, deps, F)
