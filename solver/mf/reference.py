"""Pure-numpy reference path of the MF table look-up (for tests and benchmarks).

Written independently of the numba kernels: vectorised numpy, ``np.interp``
for the load/pressure interpolation, ``scipy.interpolate.CubicHermiteSpline``
for the vertical law.  Same scheme as :mod:`solver.mf.evaluate`.
"""

import numpy as np
from scipy.interpolate import CubicHermiteSpline

from . import kernels as K

__all__ = ["mf_numpy", "weighting_numpy", "evaluate_numpy", "contact_numpy"]


def mf_numpy(x, c):
    """Eq. (4.23) with Ea and the eq. (5.20) term; ``c`` = (D, C, B, E, Ea, Sh, Sv, A, nb)."""
    D, C, B, E, Ea, Sh, Sv, A, nb = c
    u = B * (x + Sh)
    Ee = E * (1.0 - Ea * np.sign(u))
    t = np.tan(x)
    return D * np.sin(C * np.arctan(u - Ee * (u - np.arctan(u)))) + Sv + A * np.sign(t) * np.abs(t) ** nb


def weighting_numpy(q, slip, alpha, w):
    """MF 5.2-style weighting of quantity ``q`` (0 fx, 1 fy, 2 mz); ``w`` = (wB1, wB2, wB3, wC, wE, wS)."""
    wB1, wB2, wB3, wC, wE, wS = w[:6]
    if q == 0:
        xo, xb = np.tan(alpha) * (1.0 - slip), slip
    else:
        xo, xb = slip / np.maximum(1.0 - slip, 1e-9), np.abs(alpha)
    B = wB1 * np.cos(np.arctan(wB2 * (xb - wB3)))

    def f(u):
        return np.cos(wC * np.arctan(u - wE * (u - np.arctan(u))))

    return f(B * (xo + wS)) / f(B * wS)


def _node_curves(row, slip, alpha):
    out = []
    for q, off, own in ((0, K.C_FX, slip), (1, K.C_FY, alpha), (2, K.C_MZ, alpha)):
        c = row[off:off + K.NMF]
        w = row[off + K.NMF:off + K.NQ]
        y0 = mf_numpy(own, c)
        y = (y0 - w[6]) * weighting_numpy(q, slip, alpha, w) + w[6]
        out.append(y)
    if row[K.C_HASMZ] < 0.5:
        out[2] = np.zeros_like(out[2])
    return out


def _level(rows, p):
    return rows[rows[:, K.C_P] == p]


def _level_values(lv, load, slip, alpha):
    """fx, fy, mz, z at one pressure level; arrays over points."""
    Ls = lv[:, K.C_L]
    Lc = np.clip(load, Ls[0], Ls[-1])
    vals = np.array([_node_curves(r, slip, alpha) for r in lv])  # (nodes, 3, npts)
    res = []
    for q in range(3):
        v = vals[:, q, :]
        if len(Ls) == 1:
            res.append(v[0])
            continue
        k = np.clip(np.searchsorted(Ls, Lc) - 1, 0, len(Ls) - 2)
        w = (Lc - Ls[k]) / (Ls[k + 1] - Ls[k])
        cols = np.arange(v.shape[1])
        res.append((1 - w) * v[k, cols] + w * v[k + 1, cols])
    lnz = _loglog(lv[:, K.C_LNL], lv[:, K.C_LNZ], lv[:, K.C_MZS], np.log(np.maximum(load, 1e-300)))
    res.append(np.where(load > 0, np.exp(lnz), 0.0))
    clamped = (load < Ls[0]) | (load > Ls[-1])
    return res, clamped


def _loglog(xk, yk, mk, x):
    """Hermite in log-log, linear (power-law) continuation outside the nodes."""
    x = np.asarray(x, float)
    if len(xk) == 1:
        return yk[0] + mk[0] * (x - xk[0])
    spl = CubicHermiteSpline(xk, yk, mk, extrapolate=False)
    y = spl(np.clip(x, xk[0], xk[-1]))
    y = np.where(x < xk[0], yk[0] + mk[0] * (x - xk[0]), y)
    return np.where(x > xk[-1], yk[-1] + mk[-1] * (x - xk[-1]), y)


def _pressure_weights(rows, p):
    ps = np.unique(rows[:, K.C_P])
    pc = float(np.clip(p, ps[0], ps[-1]))
    if len(ps) == 1:
        return ps[0], ps[0], 0.0, p != ps[0]
    j = int(np.clip(np.searchsorted(ps, pc) - 1, 0, len(ps) - 2))
    wp = (pc - ps[j]) / (ps[j + 1] - ps[j])
    return ps[j], ps[j + 1], wp, bool(p < ps[0] or p > ps[-1])


def evaluate_numpy(rows, load, slip, alpha, p):
    """Fx, Fy, Mz [N, N m], sinkage [m], clamped for arrays of points at one pressure ``p`` [Pa]."""
    load, slip, alpha = (np.atleast_1d(np.asarray(v, float)) for v in np.broadcast_arrays(load, slip, alpha))
    pa, pb, wp, pc = _pressure_weights(rows, p)
    va, ca = _level_values(_level(rows, pa), load, slip, alpha)
    vb, cb = _level_values(_level(rows, pb), load, slip, alpha)
    v = [(1 - wp) * a + wp * b for a, b in zip(va, vb)]
    return load * v[0], load * v[1], load * v[2], v[3], ca | cb | pc


def contact_numpy(rows, p, d, slip, alpha):
    """(Fx, Fy, Fz, Mz, sinkage, flags) at total penetration ``d`` [m] (arrays)."""
    d = np.atleast_1d(np.asarray(d, float))
    pa, pb, wp, pc = _pressure_weights(rows, p)
    fz = np.zeros_like(d)
    pos = d > 0
    for pl, wl in ((pa, 1 - wp), (pb, wp)):
        lv = _level(rows, pl)
        lnF = _loglog(lv[:, K.C_LND], lv[:, K.C_LNL], lv[:, K.C_MD], np.log(np.where(pos, d, 1.0)))
        fz = fz + wl * np.where(pos, np.exp(lnF), 0.0)
    fx, fy, mz, z, cl = evaluate_numpy(rows, fz, slip, alpha, p)
    flags = np.where(pos, np.where(cl, K.FLAG_CLAMPED, 0), K.FLAG_NO_CONTACT)
    z = np.where(pos, z, 0.0)
    return fx, fy, fz, mz, z, flags
