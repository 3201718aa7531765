"""Least-squares fits of the seed's empirical laws (eqs. 4.19-4.21, 4.23, 5.20) and of
the combined-slip weighting functions.

Every fit is a bounded ``scipy.optimize.least_squares`` problem started from a
data-driven guess and several pseudo-random starts (fixed seed, so results are
reproducible); the best start wins.  Every fit reports R^2, the RMS and the
largest absolute residual, so a caller can judge it.  MF coefficients are not
unique (the seed's own tables show C = 0.047 with D = 19): compare curves, not
coefficients.
"""

from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import least_squares

from ..errors import KimaValueError
from .kernels import magic_formula_serial, weighting_serial

__all__ = ["MF_NAMES", "W_NAMES", "MFFit", "PowerLawFit", "WeightFit", "fit_mf", "fit_power_law",
           "fit_weighting", "coef_intervals", "weight_values", "mf_curve", "r_squared"]

#: coefficient names of eqs. (4.23)/(5.20), in kernel order
MF_NAMES = ("D", "C", "B", "E", "Ea", "Sh", "Sv", "A", "nb")
#: weighting parameter names (solver.mf.kernels.weighting), then the offset wV
W_NAMES = ("wB1", "wB2", "wB3", "wC", "wE", "wS", "wV")
_MODELS = {
    # eq. (4.23): D, C, B, E, Sh, Sv free
    "4.23": (True, True, True, True, False, True, True, False, False),
    # eq. (4.23) with MF 5.2's asymmetric curvature E (1 - Ea sgn u)
    "4.23a": (True, True, True, True, True, True, True, False, False),
    # eq. (4.23) through the origin (odd curve, as the seed's Tables 4.5/4.6)
    "4.23-odd": (True, True, True, True, False, False, False, False, False),
    # eq. (5.20): eq. (4.23) with Sh = Sv = 0 plus A (tan x)^n
    "5.20": (True, True, True, True, False, False, False, True, True),
}


def r_squared(y, yfit):
    """Coefficient of determination 1 - SS_res / SS_tot of ``yfit`` against ``y``."""
    y = np.asarray(y, float)
    ss_res = float(np.sum((y - yfit) ** 2))
    ss_tot = float(np.sum((y - y.mean()) ** 2))
    if ss_tot == 0.0:
        return 1.0 if ss_res == 0.0 else 0.0
    return 1.0 - ss_res / ss_tot


def mf_curve(x, D, C, B, E, Ea=0.0, Sh=0.0, Sv=0.0, A=0.0, nb=1.0):
    """Evaluate eq. (4.23) (with the eq. 5.20 term if ``A != 0``) on an array.

    Parameters
    ----------
    x : array_like
        Slip [-] or slip angle [rad].
    D, C, B, E, Ea, Sh, Sv, A, nb : float
        Coefficients, see :func:`solver.mf.kernels.magic_formula`.

    Returns
    -------
    ndarray
        Y(x), same shape as ``x``.
    """
    x = np.asarray(x, float)
    flat = np.ascontiguousarray(x.ravel())
    out = np.empty_like(flat)
    magic_formula_serial(flat, np.array([D, C, B, E, Ea, Sh, Sv, A, nb], float), out)
    return out.reshape(x.shape)


@dataclass
class MFFit:
    """Result of :func:`fit_mf`.

    Attributes
    ----------
    coef : dict
        D, C, B, E, Ea, Sh, Sv, A, nb (units of the data: Y per unit, x per unit).
    model : str
        ``"4.23"``, ``"4.23a"``, ``"4.23-odd"`` or ``"5.20"``.
    r2, rmse, max_abs : float
        R^2, RMS residual and largest |residual| [units of Y].
    x_min, x_max : float
        Fitted range of x.
    n_starts : int
        Starts tried; ``success`` whether the best one converged.
    ci95 : dict
        95 % confidence half width of every free coefficient, and of the product
        ``BCD`` (the slope at u = 0) when D, C, B are free (linearised least
        squares: t(0.975, n - k) times the standard error from s^2 (J^T J)^-1 with
        J the residuals' Jacobian in the coefficients); ``inf`` when the data have
        no more points than free coefficients (an interpolant, nothing identified).
    cond : float
        Condition number of the column-scaled Jacobian (each column divided by
        its norm): ~1 well separated coefficients, > 1e3 coefficients that trade
        off against each other.
    at_bound : tuple of str
        Free coefficients that ended on a bound of the fit (their interval is not
        a statistical one).
    """

    coef: dict
    model: str
    r2: float
    rmse: float
    max_abs: float
    x_min: float
    x_max: float
    n_starts: int
    success: bool
    residuals: np.ndarray = field(repr=False, default=None)
    ci95: dict = field(default_factory=dict)
    cond: float = float("nan")
    at_bound: tuple = ()

    def __call__(self, x):
        """The fitted curve at ``x``."""
        return mf_curve(x, **self.coef)

    def vector(self):
        """Coefficients as an array in :data:`MF_NAMES` order."""
        return np.array([self.coef[k] for k in MF_NAMES], float)


def _check_xy(x, y, name="y"):
    x = np.asarray(x, float).ravel()
    y = np.asarray(y, float).ravel()
    if x.shape != y.shape:
        raise KimaValueError(name, f"x has {x.size} points, {name} has {y.size}")
    if x.size < 4:
        raise KimaValueError(name, f"need at least 4 points to fit, got {x.size}")
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y))):
        raise KimaValueError(name, "data contain NaN or inf")
    return x, y


def _mf_guess(x, y, model):
    """A data-driven start: peak -> D, slope at the origin -> B C D."""
    odd = model != "4.23"
    if odd:
        sv = 0.0
        i = np.argmax(np.abs(y))
        D = float(y[i]) if y[i] != 0 else 1.0
    else:
        sv = float(np.interp(0.0, np.sort(x), y[np.argsort(x)]))
        D = float(0.5 * (y.max() - y.min())) or 1.0
    C = 1.3
    order = np.argsort(np.abs(x))
    xs, ys = x[order[:max(3, x.size // 8)]], y[order[:max(3, x.size // 8)]]
    slope = np.polyfit(xs, ys, 1)[0] if np.ptp(xs) > 0 else D / max(np.ptp(x), 1e-9)
    if slope * D <= 0:
        slope = D / max(0.2 * np.max(np.abs(x)), 1e-9)
    B = abs(slope / (C * D))
    return np.array([D, C, B, 0.0, 0.0, 0.0, sv, 0.0, 1.0])


def fit_mf(x, y, model="4.23", n_starts=8, seed=0, r2_stop=0.999999, C_max=20.0, E_max=1e3, starts=()):
    """Fit seed eq. (4.23) or (5.20) to ``y(x)`` with bounded least squares and several starts.

    Parameters
    ----------
    x : array_like
        Slip [-] or slip angle [rad] (eq. 5.20 takes tan x, so x must be in rad there).
    y : array_like
        Normalised force F/Fz [-] or moment Mz/Fz [m] (any unit: the fit is in the data's units).
    model : str
        ``"4.23"`` (the six coefficients of eq. 4.23), ``"4.23a"`` (plus the
        MF 5.2 curvature asymmetry Ea), ``"4.23-odd"`` (Sh = Sv = 0) or
        ``"5.20"`` (Sh = Sv = 0, bulldozing term A (tan x)^nb).
    n_starts : int
        Number of starts (the data-driven guess and ``n_starts - 1`` random ones).
    seed : int
        Seed of the random starts.
    r2_stop : float
        Stop trying further starts once a fit reaches this R^2.
    C_max, E_max : float
        Upper bounds of C and E.  The wide defaults let the fit follow any
        published curve; for tables use C_max = 2, E_max = 1 (a single-hump,
        monotone-rising curve without the wild shapes that C > 2 or E > 1
        allow between the data points).
    starts : sequence of dict
        Extra starting coefficients (e.g. the neighbouring load's fit), tried first.

    Returns
    -------
    MFFit
    """
    if model not in _MODELS:
        raise KimaValueError("model", f"must be one of {sorted(_MODELS)}, got {model!r}")
    x, y = _check_xy(x, y)
    free = np.array(_MODELS[model])
    xs = float(np.max(np.abs(x))) or 1.0
    ys = float(np.max(np.abs(y))) or 1.0
    # internal variables: D/ys, ln C, ln(B xs), E, Ea, Sh/xs, Sv/ys, A/ys, nb
    lo_all = np.array([-10.0, np.log(1e-2), np.log(1e-3), -1e3, -0.99, -0.5, -3.0, -10.0, 0.1])
    hi_all = np.array([10.0, np.log(C_max), np.log(1e4), E_max, 0.99, 0.5, 3.0, 10.0, 4.0])
    fixed = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])
    fixed_default = fixed.copy()

    def to_coef(u):
        v = fixed.copy()
        v[free] = u
        return np.array([v[0] * ys, np.exp(v[1]), np.exp(v[2]) / xs, v[3], v[4], v[5] * xs,
                         v[6] * ys, v[7] * ys, v[8]])

    def to_internal(c):
        v = np.array([c[0] / ys, np.log(max(c[1], 1.1e-2)), np.log(max(c[2] * xs, 1.1e-3)), c[3],
                      c[4], c[5] / xs, c[6] / ys, c[7] / ys, c[8]])
        return np.clip(v, lo_all + 1e-9, hi_all - 1e-9)[free]

    out = np.empty_like(x)

    def resid(u):
        magic_formula_serial(x, to_coef(u), out)
        return out - y

    lo, hi = lo_all[free], hi_all[free]
    rng = np.random.default_rng(seed)
    g = _mf_guess(x, y, model)
    extra = []
    for c0 in starts:
        full = dict(zip(MF_NAMES, fixed_default))
        full.update(c0)
        extra.append(to_internal(np.array([full[k] for k in MF_NAMES])))
    starts = extra + [to_internal(g)]
    for _ in range(max(0, n_starts - 1)):
        c = g.copy()
        c[0] = g[0] * rng.uniform(0.6, 2.0)
        c[1] = np.exp(rng.uniform(np.log(0.05), np.log(5.0)))
        c[2] = g[2] * np.exp(rng.uniform(-2.5, 2.5))
        c[3] = rng.uniform(-3.0, 1.0)
        c[4] = rng.uniform(-0.8, 0.8)
        c[5] = rng.uniform(-0.1, 0.1) * xs
        c[6] = g[6] + rng.uniform(-0.3, 0.3) * ys
        c[7] = rng.uniform(-0.5, 0.5) * ys
        c[8] = rng.uniform(0.4, 2.0)
        if model == "4.23" and rng.uniform() < 0.5:
            c[0] = -c[0] if rng.uniform() < 0.2 else c[0]
        starts.append(to_internal(c))
    best = None
    tried = 0
    for u0 in starts:
        tried += 1
        try:
            sol = least_squares(resid, u0, bounds=(lo, hi), method="trf", x_scale="jac",
                                xtol=1e-12, ftol=1e-12, gtol=1e-12, max_nfev=3000)
        except (ValueError, FloatingPointError):
            continue
        if not np.all(np.isfinite(sol.fun)):
            continue
        if best is None or sol.cost < best.cost:
            best = sol
        if r_squared(y, y + best.fun) >= r2_stop and tried >= 2 + len(extra):
            break
    if best is None:
        raise KimaValueError("y", "the Magic Formula fit failed from every start")
    c = to_coef(best.x)
    yfit = y + best.fun
    ci, cond = coef_intervals(x, best.fun, c, free)
    names = [k for k, f in zip(MF_NAMES, free) if f]
    tol = 1e-6 * np.maximum(1.0, hi - lo)
    at_bound = tuple(k for k, u, a, b, t in zip(names, best.x, lo, hi, tol) if u - a < t or b - u < t)
    return MFFit(coef=dict(zip(MF_NAMES, map(float, c))), model=model, r2=r_squared(y, yfit),
                 rmse=float(np.sqrt(np.mean(best.fun ** 2))), max_abs=float(np.max(np.abs(best.fun))),
                 x_min=float(x.min()), x_max=float(x.max()), n_starts=tried,
                 success=bool(best.success), residuals=best.fun.copy(), ci95=ci, cond=cond,
                 at_bound=at_bound)


def coef_intervals(x, resid, coef, free):
    """Linearised 95 % confidence half widths and conditioning of an MF fit.

    Parameters
    ----------
    x : ndarray
        Abscissae of the fit (slip [-] or slip angle [rad]).
    resid : ndarray
        Residuals at the solution (units of the fitted Y).
    coef : ndarray
        All coefficients in :data:`MF_NAMES` order (the solution).
    free : array of bool
        Which coefficients were fitted.

    Returns
    -------
    ci95 : dict
        Half width per free coefficient name and ``BCD`` (delta method) when D, C
        and B are free (``inf`` if n <= k or J^T J is singular).
    cond : float
        Condition number of the column-scaled Jacobian.

    Examples
    --------
    >>> import numpy as np
    >>> x = np.linspace(-0.5, 0.5, 21)
    >>> c = np.array([0.6, 1.4, 8.0, 0.2, 0, 0, 0, 0, 1.0])
    >>> free = np.array([1, 1, 1, 1, 0, 0, 0, 0, 0], bool)
    >>> ci, cond = coef_intervals(x, np.full(21, 1e-3) * (-1) ** np.arange(21), c, free)
    >>> sorted(ci) == ["B", "BCD", "C", "D", "E"] and all(0 < v < 1 for v in ci.values())
    True
    """
    from scipy.stats import t as student_t
    x = np.asarray(x, float)
    coef = np.asarray(coef, float)
    idx = np.flatnonzero(free)
    names = [MF_NAMES[i] for i in idx]
    out = np.empty_like(x)
    J = np.empty((x.size, idx.size))
    for j, i in enumerate(idx):
        h = 1e-6 * max(abs(coef[i]), 1e-3)
        cp, cm = coef.copy(), coef.copy()
        cp[i] += h
        cm[i] -= h
        magic_formula_serial(x, cp, out)
        yp = out.copy()
        magic_formula_serial(x, cm, out)
        J[:, j] = (yp - out) / (2 * h)
    norms = np.linalg.norm(J, axis=0)
    dof = x.size - idx.size
    if dof <= 0 or np.any(norms == 0) or not np.all(np.isfinite(J)):
        sv = np.linalg.svd(J / np.where(norms > 0, norms, 1.0), compute_uv=False) if np.all(np.isfinite(J)) \
            else np.array([1.0, 0.0])
        cond = float(sv[0] / sv[-1]) if sv[-1] > 0 else float("inf")
        return {k: float("inf") for k in names + ["BCD"] * ({"D", "C", "B"} <= set(names))}, cond
    Js = J / norms
    sv = np.linalg.svd(Js, compute_uv=False)
    cond = float(sv[0] / sv[-1]) if sv[-1] > 0 else float("inf")
    s2 = float(np.sum(np.asarray(resid, float) ** 2) / dof)
    try:
        cov = s2 * np.linalg.inv(Js.T @ Js) / np.outer(norms, norms)
    except np.linalg.LinAlgError:
        return {k: float("inf") for k in names}, cond
    tq = student_t.ppf(0.975, dof)
    half = dict(zip(names, map(float, tq * np.sqrt(np.clip(np.diag(cov), 0.0, None)))))
    if {"D", "C", "B"} <= set(names):
        # the slope at u = 0, B C D: what a curve without a peak in its range still identifies
        # (delta method: gradient (C B, D B, D C) in the D, C, B slots)
        grad = np.zeros(idx.size)
        D, C, B = coef[0], coef[1], coef[2]
        grad[names.index("D")], grad[names.index("C")], grad[names.index("B")] = C * B, D * B, D * C
        half["BCD"] = float(tq * np.sqrt(max(float(grad @ cov @ grad), 0.0)))
    return half, cond


@dataclass
class PowerLawFit:
    """Result of :func:`fit_power_law`: F = a d^n (seed eqs. 4.19-4.21, 5.16-5.19).

    Attributes
    ----------
    a : float
        Coefficient [N/m^n] (SI data) or the data's units.
    n : float
        Exponent [-].
    r2, rmse, max_abs : float
        R^2, RMS and largest |residual| of F [units of F].
    """

    a: float
    n: float
    r2: float
    rmse: float
    max_abs: float

    def __call__(self, d):
        """F at penetration ``d``."""
        return self.a * np.asarray(d, float) ** self.n

    def inverse(self, F):
        """Penetration d at force ``F``."""
        return (np.asarray(F, float) / self.a) ** (1.0 / self.n)


def fit_power_law(d, F):
    """Fit F = a d^n by bounded least squares on F (start: log-log regression).

    Parameters
    ----------
    d : array_like
        Penetration or sinkage [m] (> 0).
    F : array_like
        Wheel load [N] (> 0).

    Returns
    -------
    PowerLawFit
    """
    d, F = np.asarray(d, float).ravel(), np.asarray(F, float).ravel()
    if d.shape != F.shape or d.size < 2:
        raise KimaValueError("d", "need at least 2 (d, F) pairs of equal length")
    if not (np.all(np.isfinite(d)) and np.all(np.isfinite(F))):
        raise KimaValueError("d", "data contain NaN or inf")
    if np.any(d <= 0) or np.any(F <= 0):
        raise KimaValueError("d", "penetration and load must be > 0 for a power law")
    n0, lna0 = np.polyfit(np.log(d), np.log(F), 1) if d.size > 1 else (1.0, np.log(F[0] / d[0]))
    fs = float(F.max())

    def resid(u):
        return (np.exp(u[0]) * d ** u[1] - F) / fs

    n0 = float(np.clip(n0, 0.11, 9.9))
    sol = least_squares(resid, [lna0, n0], bounds=([-np.inf, 0.1], [np.inf, 10.0]), method="trf",
                        xtol=1e-14, ftol=1e-14, gtol=1e-14)
    a, n = float(np.exp(sol.x[0])), float(sol.x[1])
    r = a * d ** n - F
    return PowerLawFit(a=a, n=n, r2=r_squared(F, F + r), rmse=float(np.sqrt(np.mean(r ** 2))),
                       max_abs=float(np.max(np.abs(r))))


@dataclass
class WeightFit:
    """Result of :func:`fit_weighting` (see :func:`solver.mf.kernels.weighting`).

    Attributes
    ----------
    w : dict
        wB1, wB2, wB3, wC, wE, wS, wV.
    r2, rmse, max_abs : float
        Of the combined normalised values [units of Y].
    n : int
        Number of combined-slip points.
    """

    w: dict
    r2: float
    rmse: float
    max_abs: float
    n: int


_QIDX = {"fx": 0, "fy": 1, "mz": 2}


def weight_values(quantity, slip, alpha, w):
    """G of ``quantity`` at arrays ``slip`` [-], ``alpha`` [rad]; ``w`` a dict or sequence of 6+."""
    if isinstance(w, dict):
        w = [w[k] for k in W_NAMES[:6]]
    s = np.ascontiguousarray(np.asarray(slip, float).ravel())
    a = np.ascontiguousarray(np.broadcast_to(np.asarray(alpha, float), np.shape(slip)).ravel())
    out = np.empty_like(s)
    weighting_serial(_QIDX[quantity], s, a, np.asarray(w[:6], float), out)
    return out


def fit_weighting(quantity, slip, alpha, y, y0, shift=None, offset=None, n_starts=6, seed=0):
    """Fit the combined-slip weighting so that ``y ~ (y0 - wV) G + wV``.

    Parameters
    ----------
    quantity : str
        ``"fx"``, ``"fy"`` or ``"mz"`` (sets the kinematic reducing variable,
        :func:`solver.mf.kernels.other_slip`).
    slip : array_like
        Longitudinal slip [-] of the combined-slip points.
    alpha : array_like
        Slip angle [rad].
    y : array_like
        Combined-slip data, normalised like the pure-slip curve (F/Fz [-] or Mz/Fz [m]).
    y0 : array_like
        The pure-slip curve at the point's own slip (fitted MF values).
    shift : bool, optional
        Fit wS (default: for fy and mz; fx keeps wS = 0 so G is even in alpha).
    offset : bool, optional
        Fit the unweighted offset wV (default: for fx only, the compaction
        resistance that slip angle does not reduce; fy, mz keep wV = 0 so they stay odd).
    n_starts : int
        Number of starts.
    seed : int
        Seed of the random starts.

    Returns
    -------
    WeightFit
    """
    if quantity not in _QIDX:
        raise KimaValueError("quantity", f"must be fx, fy or mz, got {quantity!r}")
    shift = quantity != "fx" if shift is None else shift
    offset = quantity == "fx" if offset is None else offset
    s = np.ascontiguousarray(np.asarray(slip, float).ravel())
    a = np.ascontiguousarray(np.asarray(alpha, float).ravel())
    y = np.asarray(y, float).ravel()
    y0 = np.asarray(y0, float).ravel()
    if not (s.shape == a.shape == y.shape == y0.shape):
        raise KimaValueError("y", "slip, alpha, y and y0 must have the same length")
    if s.size < 8:
        raise KimaValueError("y", f"need at least 8 combined-slip points, got {s.size}")
    if not all(np.all(np.isfinite(v)) for v in (s, a, y, y0)):
        raise KimaValueError("y", "data contain NaN or inf")
    ys = float(np.max(np.abs(y))) or 1.0
    q = _QIDX[quantity]
    g = np.empty_like(s)
    # internal: ln wB1, wB2, wB3, wC, wE, wS, wV/ys
    lo = np.array([np.log(1e-3), -60.0, -1.0, 0.0, -5.0, -1.0, -2.0])
    hi = np.array([np.log(1e3), 60.0, 1.0, 1.0, 1.0, 1.0, 2.0])
    free = np.array([True, True, True, True, True, shift, offset])

    def coef(u):
        v = np.zeros(7)
        v[free] = u
        return np.array([np.exp(v[0]), v[1], v[2], v[3], v[4], v[5], v[6] * ys])

    def resid(u):
        c = coef(u)
        weighting_serial(q, s, a, c[:6], g)
        return (y0 - c[6]) * g + c[6] - y

    rng = np.random.default_rng(seed)
    best = None
    for k in range(n_starts):
        if k == 0:
            u0 = np.array([np.log(5.0), 5.0, 0.0, 0.95, 0.0, 0.1 if shift else 0.0,
                           -0.15 if offset else 0.0])
        else:
            u0 = np.array([rng.uniform(np.log(0.3), np.log(50.0)), rng.uniform(-20, 20),
                           rng.uniform(-0.3, 0.3), rng.uniform(0.5, 1.0), rng.uniform(-2, 0.5),
                           rng.uniform(-0.2, 0.3), rng.uniform(-0.3, 0.0)])
        u0 = np.clip(u0[free], lo[free] + 1e-9, hi[free] - 1e-9)
        try:
            sol = least_squares(resid, u0, bounds=(lo[free], hi[free]), method="trf", x_scale="jac",
                                max_nfev=3000)
        except (ValueError, FloatingPointError):
            continue
        if not np.all(np.isfinite(sol.fun)):
            continue
        if best is None or sol.cost < best.cost:
            best = sol
    if best is None:
        raise KimaValueError("y", "the weighting fit failed from every start")
    c = coef(best.x)
    return WeightFit(w=dict(zip(W_NAMES, map(float, c))), r2=r_squared(y, y + best.fun),
                     rmse=float(np.sqrt(np.mean(best.fun ** 2))),
                     max_abs=float(np.max(np.abs(best.fun))), n=int(s.size))
