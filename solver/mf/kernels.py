"""Numba kernels of the Magic Formula table mode (seed eqs. 4.23, 5.20; docs/design.md §7).

Layering: scalar kernels (one curve point, one table look-up) -> array
kernels (``prange``) -> the public wrappers in :mod:`solver.mf.evaluate`.
All quantities SI: loads [N], penetrations [m], slip [-], slip angle [rad].

Packed table rows
-----------------
A table is passed to the kernels as one C-contiguous float64 array ``rows``
of shape ``(nrows, NCOL)``, one row per (inflation, load) node, sorted by
inflation then load.  Columns (indices ``C_*``):

=========  ==================================================================
``C_P``    inflation pressure [Pa]
``C_L``    wheel load of the node [N]
``C_FX``   16 numbers for fx = Fx/Fz vs slip: D, C, B, E, Ea, Sh, Sv, A, nb
           (MF coefficients), then wB1, wB2, wB3, wC, wE, wS, wV (weighting)
``C_FY``   the same 16 for fy = Fy/Fz vs slip angle [rad]
``C_MZ``   the same 16 for mz = Mz/Fz [m] vs slip angle [rad]
``C_HASMZ`` 1.0 if the node has an mz curve, else 0.0 (Mz = 0)
``C_LND``  ln of the total penetration d_k [m] at which the node's vertical law
           gives the node load (d_k = (L_k / a_k)^(1/n_k))
``C_MD``   d ln F / d ln d at the node (n_k, monotonicity-limited)
``C_LNZ``  ln of the soil sinkage z_k [m] at the node load (soil law)
``C_MZS``  d ln z / d ln F at the node (1/n_soil, monotonicity-limited)
``C_LNL``  ln L_k
=========  ==================================================================
"""

import math

from numba import prange

from .._jit import njit, pjit
from ..contract import TABLE_CLAMP, Flag

__all__ = [
    "NCOL", "NQ", "NMF", "FLAG_CLAMPED", "FLAG_NO_CONTACT",
    "magic_formula", "magic_formula_array", "magic_formula_serial", "weighting", "weighting_array",
    "weighting_serial", "other_slip",
    "eval_point", "eval_array", "contact_point", "level_bounds",
]

NQ = 16  # numbers per quantity: 9 MF coefficients + 7 weighting parameters
NMF = 9
C_P, C_L = 0, 1
C_FX, C_FY, C_MZ = 2, 2 + NQ, 2 + 2 * NQ
C_HASMZ = 2 + 3 * NQ
C_LND, C_MD, C_LNZ, C_MZS, C_LNL = C_HASMZ + 1, C_HASMZ + 2, C_HASMZ + 3, C_HASMZ + 4, C_HASMZ + 5
NCOL = C_LNL + 1

#: flag bits of :func:`contact_point` (``flags & FLAG_CLAMPED``: load or pressure
#: outside the table, coefficients held at the nearest node); the bits of solver.contract.Flag
FLAG_CLAMPED = int(TABLE_CLAMP)
#: no contact (d <= 0); the KIMA kernels' no-contact bit
FLAG_NO_CONTACT = int(Flag.NO_CONTACT)


@njit("float64(float64, float64, float64, float64, float64, float64, float64, float64, float64, float64)")
def magic_formula(x, D, C, B, E, Ea, Sh, Sv, A, nb):
    """Magic Formula with the optional bulldozing term, seed eqs. (4.23) and (5.20).

    Parameters
    ----------
    x : float
        Independent variable: longitudinal slip [-] or slip angle [rad].
    D : float
        Peak factor [unit of Y].
    C : float
        Shape factor [-].
    B : float
        Stiffness factor [1/unit of x].
    E : float
        Curvature factor [-].
    Ea : float
        Curvature asymmetry [-] as MF 5.2's p_Ex4: the curvature is
        ``E (1 - Ea sign(x + Sh))`` (0 gives eq. 4.23 exactly).
    Sh : float
        Horizontal shift [unit of x].
    Sv : float
        Vertical shift [unit of Y].
    A : float
        Bulldozing factor [unit of Y] of eq. (5.20) (0 for eq. 4.23).
    nb : float
        Bulldozing exponent [-] of eq. (5.20).

    Returns
    -------
    float
        Y(x) [unit of Y].  The bulldozing term is taken odd,
        ``A sign(tan x) |tan x|^nb``, so that a curve with Sh = Sv = 0 is odd.
    """
    u = B * (x + Sh)
    if Ea != 0.0 and u != 0.0:
        E = E * (1.0 - Ea * math.copysign(1.0, u))
    # eq. (4.23) magic formula
    y = D * math.sin(C * math.atan(u - E * (u - math.atan(u)))) + Sv
    if A != 0.0:
        t = math.tan(x)
        # eq. (5.20) bulldozing term A (tan x)^n
        if t > 0.0:
            y += A * t ** nb
        elif t < 0.0:
            y -= A * (-t) ** nb
    return y


@pjit("void(float64[:], float64[:], float64[:])")
def magic_formula_array(x, c, out):
    """:func:`magic_formula` over ``x`` with coefficients ``c`` = (D, C, B, E, Ea, Sh, Sv, A, nb)."""
    for j in prange(x.shape[0]):
        out[j] = magic_formula(x[j], c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7], c[8])


@njit("void(float64[:], float64[:], float64[:])")
def magic_formula_serial(x, c, out):
    """Serial :func:`magic_formula_array` (for fits on small arrays: no thread start-up)."""
    for j in range(x.shape[0]):
        out[j] = magic_formula(x[j], c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7], c[8])


@njit("float64(float64, float64, float64, float64, float64, float64, float64, float64)")
def weighting(xo, xb, wB1, wB2, wB3, wC, wE, wS):
    """Combined-slip weighting function in the manner of MF 5.2 (Pacejka).

    ``G = f(B (xo + wS)) / f(B wS)``, ``f(u) = cos(wC atan(u - wE (u - atan u)))``,
    ``B = wB1 cos(atan(wB2 (xb - wB3)))``.  The reducing slip ``xo`` is a
    kinematic variable of KIMA's shear displacements (:func:`other_slip`).

    Parameters
    ----------
    xo : float
        Reducing slip variable [-]: tan(alpha)(1 - slip) for Fx, slip/(1 - slip) for Fy, Mz.
    xb : float
        The force's own slip [-] (slip for Fx, |alpha| [rad] for Fy, Mz).
    wB1 : float
        Weighting stiffness [-]; 0 gives G = 1.
    wB2 : float
        Reduction of B with the own slip [1/unit of xb].
    wB3 : float
        Shift of that reduction [unit of xb].
    wC : float
        Weighting shape factor [-], in [0, 1] (G >= 0 for wE <= 1).
    wE : float
        Weighting curvature [-].
    wS : float
        Shift [-] of the reducing variable (G = 1 at xo = 0).

    Returns
    -------
    float
        G [-].
    """
    t = wB2 * (xb - wB3)
    B = wB1 / math.sqrt(1.0 + t * t)  # = wB1 cos(atan(t))
    u = B * (xo + wS)
    g = math.cos(wC * math.atan(u - wE * (u - math.atan(u))))
    if wS != 0.0:
        u0 = B * wS
        g /= math.cos(wC * math.atan(u0 - wE * (u0 - math.atan(u0))))
    return g


@njit("float64(int64, float64, float64)")
def other_slip(q, slip, alpha):
    """Reducing slip variable of quantity ``q`` (0 fx, 1 fy, 2 mz).

    KIMA's shear displacements (eqs. 4.9, 4.10 with docs/model.md decision 1): the lateral
    one grows as (1 - i) tan(alpha), the longitudinal one as i, so Fx is reduced
    through ``tan(alpha) (1 - i)`` and Fy, Mz through ``i / (1 - i)`` (-> inf at
    full spin, where KIMA's lateral force vanishes).

    Parameters
    ----------
    q : int
        Quantity index.
    slip : float
        Longitudinal slip [-].
    alpha : float
        Slip angle [rad].

    Returns
    -------
    float
        The variable [-].
    """
    if q == 0:
        return math.tan(alpha) * (1.0 - slip)
    den = 1.0 - slip
    if den < 1e-9:
        den = 1e-9
    return slip / den


@pjit("void(int64, float64[:], float64[:], float64[:], float64[:])")
def weighting_array(q, slip, alpha, w, out):
    """:func:`weighting` of quantity ``q`` over arrays; ``w`` = (wB1, wB2, wB3, wC, wE, wS)."""
    for j in prange(slip.shape[0]):
        xo = other_slip(q, slip[j], alpha[j])
        xb = slip[j] if q == 0 else abs(alpha[j])
        out[j] = weighting(xo, xb, w[0], w[1], w[2], w[3], w[4], w[5])


@njit("void(int64, float64[:], float64[:], float64[:], float64[:])")
def weighting_serial(q, slip, alpha, w, out):
    """Serial :func:`weighting_array` (for fits)."""
    for j in range(slip.shape[0]):
        xo = other_slip(q, slip[j], alpha[j])
        xb = slip[j] if q == 0 else abs(alpha[j])
        out[j] = weighting(xo, xb, w[0], w[1], w[2], w[3], w[4], w[5])


@njit
def _quantity(rows, i, off, q, slip, alpha):
    """Combined normalised value of quantity ``q`` of node ``i``: (MF - wV) G + wV."""
    x = slip if q == 0 else alpha
    y0 = magic_formula(x, rows[i, off], rows[i, off + 1], rows[i, off + 2], rows[i, off + 3],
                       rows[i, off + 4], rows[i, off + 5], rows[i, off + 6], rows[i, off + 7],
                       rows[i, off + 8])
    w = off + NMF
    if rows[i, w] == 0.0:
        return y0
    xo = other_slip(q, slip, alpha)
    if xo == 0.0:
        return y0
    xb = slip if q == 0 else abs(alpha)
    g = weighting(xo, xb, rows[i, w], rows[i, w + 1], rows[i, w + 2], rows[i, w + 3],
                  rows[i, w + 4], rows[i, w + 5])
    return (y0 - rows[i, w + 6]) * g + rows[i, w + 6]


@njit
def _node_values(rows, i, slip, alpha):
    fx = _quantity(rows, i, C_FX, 0, slip, alpha)
    fy = _quantity(rows, i, C_FY, 1, slip, alpha)
    mz = 0.0
    if rows[i, C_HASMZ] > 0.5:
        mz = _quantity(rows, i, C_MZ, 2, slip, alpha)
    return fx, fy, mz


@njit
def level_bounds(rows, p):
    """Pressure levels bracketing ``p`` [Pa].

    Returns ``(i0a, i1a, i0b, i1b, wp, clamped)``: row ranges of the lower and
    upper level, the linear weight of the upper level and whether ``p`` was
    outside the table's pressures (then both levels are the nearest one).
    """
    n = rows.shape[0]
    # walk the levels (rows are sorted by pressure, then load)
    i0a = 0
    i = 0
    while i < n:
        j = i
        while j < n and rows[j, C_P] == rows[i, C_P]:
            j += 1
        pl = rows[i, C_P]
        if p <= pl:
            if i == 0 or p == pl:
                return i, j, i, j, 0.0, p < pl and i == 0
            pa = rows[i0a, C_P]
            return i0a, i, i, j, (p - pa) / (pl - pa), False
        i0a = i
        i = j
    # above the last level
    return i0a, n, i0a, n, 0.0, p > rows[i0a, C_P]


@njit
def _load_bracket(rows, i0, i1, load):
    """Node k and weight w of ``load`` within rows [i0, i1) sorted by load; clamped flag."""
    if load <= rows[i0, C_L]:
        return i0, 0.0, load < rows[i0, C_L]
    if load >= rows[i1 - 1, C_L]:
        return i1 - 1, 0.0, load > rows[i1 - 1, C_L]
    k = i0
    while rows[k + 1, C_L] < load:
        k += 1
    return k, (load - rows[k, C_L]) / (rows[k + 1, C_L] - rows[k, C_L]), False


@njit
def _hermite(rows, i0, i1, cx, cy, cm, x):
    """Monotone cubic Hermite y(x) through nodes (rows[:, cx], rows[:, cy]) with slopes rows[:, cm].

    Linear extrapolation with the end slopes outside the nodes (in log-log
    space: the end node's power law).
    """
    if x <= rows[i0, cx]:
        return rows[i0, cy] + rows[i0, cm] * (x - rows[i0, cx])
    if x >= rows[i1 - 1, cx]:
        return rows[i1 - 1, cy] + rows[i1 - 1, cm] * (x - rows[i1 - 1, cx])
    k = i0
    while rows[k + 1, cx] < x:
        k += 1
    h = rows[k + 1, cx] - rows[k, cx]
    t = (x - rows[k, cx]) / h
    t2 = t * t
    t3 = t2 * t
    return ((2.0 * t3 - 3.0 * t2 + 1.0) * rows[k, cy] + (t3 - 2.0 * t2 + t) * h * rows[k, cm]
            + (-2.0 * t3 + 3.0 * t2) * rows[k + 1, cy] + (t3 - t2) * h * rows[k + 1, cm])


@njit
def _level_eval(rows, i0, i1, load, slip, alpha):
    k, w, clamped = _load_bracket(rows, i0, i1, load)
    fx, fy, mz = _node_values(rows, k, slip, alpha)
    if w > 0.0:
        fx1, fy1, mz1 = _node_values(rows, k + 1, slip, alpha)
        fx = (1.0 - w) * fx + w * fx1
        fy = (1.0 - w) * fy + w * fy1
        mz = (1.0 - w) * mz + w * mz1
    z = 0.0
    if load > 0.0:
        z = math.exp(_hermite(rows, i0, i1, C_LNL, C_LNZ, C_MZS, math.log(load)))
    return fx, fy, mz, z, clamped


@njit
def _eval_levels(rows, i0a, i1a, i0b, i1b, wp, load, slip, alpha):
    fx, fy, mz, z, ca = _level_eval(rows, i0a, i1a, load, slip, alpha)
    if wp > 0.0:
        fxb, fyb, mzb, zb, cb = _level_eval(rows, i0b, i1b, load, slip, alpha)
        fx = (1.0 - wp) * fx + wp * fxb
        fy = (1.0 - wp) * fy + wp * fyb
        mz = (1.0 - wp) * mz + wp * mzb
        z = (1.0 - wp) * z + wp * zb
        ca = ca or cb
    return fx, fy, mz, z, ca


@njit
def eval_point(rows, load, slip, alpha, p):
    """Table look-up at one operating point.

    Parameters
    ----------
    rows : ndarray
        Packed table (module docstring).
    load : float
        Wheel load Fz [N].
    slip : float
        Longitudinal slip [-].
    alpha : float
        Slip angle [rad].
    p : float
        Inflation pressure [Pa].

    Returns
    -------
    tuple
        (Fx [N], Fy [N], Mz [N m], soil sinkage [m], clamped).
    """
    i0a, i1a, i0b, i1b, wp, pc = level_bounds(rows, p)
    fx, fy, mz, z, lc = _eval_levels(rows, i0a, i1a, i0b, i1b, wp, load, slip, alpha)
    return load * fx, load * fy, load * mz, z, pc or lc


@pjit("void(float64[:, :], float64[:], float64[:], float64[:], float64[:], float64[:, :])")
def eval_array(rows, loads, slips, alphas, ps, out):
    """:func:`eval_point` over arrays; ``out`` is (N, 5): Fx, Fy, Mz, sinkage, clamped."""
    for j in prange(loads.shape[0]):
        fx, fy, mz, z, c = eval_point(rows, loads[j], slips[j], alphas[j], ps[j])
        out[j, 0] = fx
        out[j, 1] = fy
        out[j, 2] = mz
        out[j, 3] = z
        out[j, 4] = 1.0 if c else 0.0


@njit
def _level_force(rows, i0, i1, d):
    # vertical law of one level: ln F as monotone Hermite in ln d through (ln d_k, ln L_k)
    return math.exp(_hermite(rows, i0, i1, C_LND, C_LNL, C_MD, math.log(d)))


@njit("UniTuple(float64, 6)(float64[:, ::1], int64, int64, int64, int64, float64, int64, float64, float64, float64)")
def contact_point(rows, i0a, i1a, i0b, i1b, wp, pflag, d, slip, alpha):
    """MF contact at total penetration ``d`` (the FMU's mode 2), allocation-free.

    Parameters
    ----------
    rows : ndarray
        Packed table (module docstring).
    i0a, i1a, i0b, i1b : int
        Row ranges of the two pressure levels bracketing the inflation (:func:`level_bounds`).
    wp : float
        Weight [-] of the upper pressure level.
    pflag : int
        1 if the inflation pressure was clamped, else 0.
    d : float
        Total penetration [m] = tire deflection + soil sinkage.
    slip : float
        Longitudinal slip [-].
    alpha : float
        Slip angle [rad].

    Returns
    -------
    tuple
        (Fx [N], Fy [N], Fz [N], Mz [N m], soil sinkage [m], flags) with flags
        a float holding the bits FLAG_CLAMPED, FLAG_NO_CONTACT.
    """
    if not d > 0.0:
        return 0.0, 0.0, 0.0, 0.0, 0.0, float(FLAG_NO_CONTACT)
    fz = _level_force(rows, i0a, i1a, d)
    if wp > 0.0:
        fz = (1.0 - wp) * fz + wp * _level_force(rows, i0b, i1b, d)
    fx, fy, mz, z, lc = _eval_levels(rows, i0a, i1a, i0b, i1b, wp, fz, slip, alpha)
    flags = pflag
    if lc:
        flags = flags | FLAG_CLAMPED
    return fz * fx, fz * fy, fz, fz * mz, z, float(flags)
