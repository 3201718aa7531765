"""Nonlinear least-squares fits of the KIMA soil laws to (virtual) soil tests.

Three laws, each with its closed form, a fit with 95 % confidence intervals
from the Jacobian at the optimum, an identifiability check and a residual plot:

- pressure-sinkage with rate term, seed eq. 7.1
  ``p = (k_c/b + k_phi) z^n + c_s v / A`` (independent variables plate width
  b, sinkage z, sinking speed v; A = b L the plate area) -> k_c, k_phi, n, c_s;
- shear stress-displacement, seed eq. 7.2 (Janosi-Hanamoto eq. 2.16 with
  Mohr-Coulomb eq. 2.20) ``tau = (c + sigma tan phi)(1 - exp(-j/K))`` -> c, phi, K;
- Wong's unloading/reloading line, seed eq. 2.14
  ``p = p_A - k_u (z_A - z)`` (p_A = (k_c/b + k_phi) z_A^n, the pressure where
  the unloading began) -> k_u, and Wong's dependence ``k_u = k_u0 + A_u z_A``;
- the KIMA reload damping on that line (docs/model.md "Soil hysteresis", Hunt-Crossley)
  ``p = p_line (1 + c_h v_n)``, reloading at most the virgin ``k z^n``, unloading at least 0
  -> c_h from the energy lost per load-unload-reload loop (``fit_reload_damping``), and
  the rate-independent alternative ``p = p_line (1 + eta sgn v_n)`` -> eta;
- the KIMA two-slope reload loop (docs/model.md "Soil hysteresis: the two-slope reload loop"):
  unloading on eq. 2.14's k_u, reloading on a secant to (z_A, p_A) from a datum that follows the
  plate up to at most z_A - (p_A / k_u) / rho -> the reload stiffness ratio rho
  (``fit_reload_ratio``, with the path law ``reload_secant_pressure``).

Intervals: ``cov = s^2 (J^T J)^-1`` with ``s^2 = RSS / (m - p)``, half-width
``t_{0.975, m-p} sqrt(diag cov)``. They assume independent errors of equal
variance; FE curves have smooth, correlated misfit, so they measure how well
the data pin the parameters down for this law, not the model error.

Identifiability: the condition number of the Jacobian with columns scaled by
the parameter values, the correlation matrix of the estimates and the relative
interval widths. A fit whose design cannot separate parameters (one plate
width for k_c and k_phi, one speed and a rate term at the noise level, ...)
says so in ``FitResult.warnings``; the numbers are then not to be trusted alone.

>>> import numpy as np
>>> b = np.repeat([0.06, 0.1, 0.2], 20); z = np.tile(np.linspace(1e-3, 0.02, 20), 3)
>>> p = bekker_pressure(b, z, 0.0, 0.28, 51.6e3, 1358.7e3, 0.882, 0.0)
>>> f = fit_pressure_sinkage(b, z, p, v=np.zeros_like(b), fit_cs=False)
>>> [round(v, 3) for v in (f["kc"] / 1e3, f["kphi"] / 1e3, f["n"])]
[51.6, 1358.7, 0.882]
"""

import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import KimaValueError

__all__ = ["richardson_pair", "bekker_pressure", "janosi_shear", "unload_pressure", "reload_line_pressure", "loop_energy",
           "FitResult", "fit_pressure_sinkage", "fit_shear", "fit_unload_reload", "fit_reload_damping",
           "reload_secant_pressure", "fit_reload_ratio", "plot_loop_energies", "loss_rate_exponent", "richardson", "COND_LIMIT", "CORR_LIMIT", "RELWIDTH_LIMIT", "R2_LIMIT"]

#: Scaled-Jacobian condition number above which a fit is flagged ill-conditioned.
COND_LIMIT = 1e4
#: |correlation| of two estimates above which they are flagged not separately identifiable.
CORR_LIMIT = 0.99
#: Relative 95 % half-width above which a parameter is flagged poorly determined.
RELWIDTH_LIMIT = 0.5
#: Coefficient of determination below which a fit is flagged as not describing its data.
R2_LIMIT = 0.9


def bekker_pressure(b, z, v, L, kc, kphi, n, cs):
    """Plate pressure with rate term, seed eq. 7.1 (eq. 2.11 plus c_s v / A).

    Parameters
    ----------
    b : array_like
        Plate width [m] (the smaller side).
    z : array_like
        Sinkage [m], >= 0.
    v : array_like
        Sinking speed [m/s].
    L : array_like
        Plate length [m]; contact area A = b L [m^2].
    kc : float
        Cohesive modulus [Pa/m^(n-1)].
    kphi : float
        Frictional modulus [Pa/m^n].
    n : float
        Sinkage exponent [-].
    cs : float
        Damping coefficient [N s/m].

    Returns
    -------
    ndarray
        Pressure [Pa].

    >>> round(float(bekker_pressure(0.1, 0.02, 0.0, 0.28, 51.6e3, 1358.7e3, 0.882, 0.0)))
    59489
    """
    b, z, v, L = (np.asarray(a, float) for a in (b, z, v, L))
    zn = np.power(np.maximum(z, 0.0), n)
    return (kc / b + kphi) * zn + cs * v / (b * L)  # seed eq. 7.1


def janosi_shear(sigma, j, c, phi, K):
    """Shear stress, seed eq. 7.2 (eqs. 2.16 and 2.20).

    Parameters
    ----------
    sigma : array_like
        Normal pressure [Pa].
    j : array_like
        Shear displacement [m].
    c : float
        Cohesion [Pa].
    phi : float
        Internal friction angle [rad].
    K : float
        Shear deformation modulus [m].

    Returns
    -------
    ndarray
        Shear stress [Pa].

    >>> round(float(janosi_shear(100e3, 1e9, 5.8e3, math.radians(21.6), 0.0437)))
    45393
    """
    sigma, j = np.asarray(sigma, float), np.asarray(j, float)
    return (c + sigma * math.tan(phi)) * (1.0 - np.exp(-j / K))  # seed eq. 7.2


def unload_pressure(zA, pA, z, ku):
    """Pressure on Wong's unloading/reloading line, seed eq. 2.14.

    Parameters
    ----------
    zA : array_like
        Sinkage where the unloading began [m].
    pA : array_like
        Pressure there [Pa] (eq. 2.14: (k_c/b + k_phi) z_A^n).
    z : array_like
        Sinkage [m], <= zA.
    ku : float or array_like
        Unloading/reloading modulus [Pa/m].

    Returns
    -------
    ndarray
        Pressure [Pa] (negative below the rebound depth z_A - p_A/k_u: no
        contact there).

    >>> round(float(unload_pressure(0.02, 60e3, 0.019, 30e6)), 6)
    30000.0
    """
    zA, pA, z = (np.asarray(a, float) for a in (zA, pA, z))
    return pA - np.asarray(ku, float) * (zA - z)  # seed eq. 2.14


def reload_line_pressure(zA, pA, z, ku, vn=0.0, ch=0.0, k=None, n=None):
    """Pressure on the unloading/reloading line with the KIMA reload damping [Pa].

    Seed eq. 2.14 ``p_line = max(0, p_A - k_u (z_A - z))``, damped as the KIMA contact does it
    (docs/model.md "Soil hysteresis", ``solver.kima.kernels.reload_loop``):
    ``p = p_line (1 + c_h v_n)``, at least 0 and, reloading (v_n > 0), at most the virgin
    pressure ``k z^n`` (or ``p_line`` where that is higher).

    Parameters
    ----------
    zA, pA : array_like
        Sinkage where the unloading began [m] and the pressure there [Pa].
    z : array_like
        Sinkage [m], <= zA.
    ku : float or array_like
        Unloading/reloading modulus [Pa/m].
    vn : array_like
        Sinking speed [m/s], > 0 reloading (down), < 0 unloading.
    ch : float
        Reload damping c_h [s/m] (0: eq. 2.14 as it is).
    k, n : float, optional
        Virgin law k z^n [Pa/m^n], [-] (eq. 2.11) for the reloading cap; None: no cap.

    Returns
    -------
    ndarray
        Pressure [Pa].

    >>> round(float(reload_line_pressure(0.02, 60e3, 0.019, 30e6, vn=0.1, ch=0.5)), 6)
    31500.0
    >>> round(float(reload_line_pressure(0.02, 60e3, 0.019, 30e6, vn=-0.1, ch=0.5)), 6)
    28500.0
    """
    zA, pA, z, vn = np.broadcast_arrays(*(np.asarray(a, float) for a in (zA, pA, z, vn)))
    line = np.maximum(pA - np.asarray(ku, float) * (zA - z), 0.0)  # seed eq. 2.14, no tension
    s = line * (1.0 + ch * vn)                                       # Hunt-Crossley damping on the line
    if k is not None:
        virgin = k * np.maximum(z, 0.0) ** n                         # seed eq. 2.11: the cap on reloading
        s = np.where(vn > 0.0, np.minimum(s, np.maximum(virgin, line)), s)
    return np.maximum(s, 0.0)


def loop_energy(z, p):
    """Energy per unit area put into the soil along a sinkage path, ``sum p dz`` [J/m^2].

    For a closed unload-reload loop (from z_A up and back to z_A) this is the energy the
    soil dissipated in the loop (> 0 when reloading lies above unloading).

    >>> loop_energy([0.02, 0.01, 0.02], [60e3, 0.0, 60e3])
    0.0
    """
    z, p = np.asarray(z, float), np.asarray(p, float)
    return float(np.sum(0.5 * (p[1:] + p[:-1]) * np.diff(z)))


@dataclass
class FitResult:
    """A least-squares fit: estimates, 95 % intervals, identifiability, data.

    Attributes
    ----------
    law : str
        Which law (``"eq. 7.1"``, ``"eq. 7.2"``, ``"eq. 2.14"``, ...).
    names, units : tuple of str
        Parameter names and SI units.
    params, stderr, ci_low, ci_high : ndarray
        Estimates, standard errors, 95 % interval bounds (SI).
    corr : ndarray
        Correlation matrix of the estimates.
    cond : float
        Condition number of the Jacobian with columns scaled by the estimates.
    rmse : float
        Root-mean-square residual (units of the dependent variable).
    r2 : float
        Coefficient of determination.
    dof : int
        Degrees of freedom m - p.
    warnings : list of str
        Identifiability findings (empty if none).
    data : dict
        Independent variables (arrays) and ``y``, ``yhat``.
    """

    law: str
    names: tuple
    units: tuple
    params: np.ndarray
    stderr: np.ndarray
    ci_low: np.ndarray
    ci_high: np.ndarray
    corr: np.ndarray
    cond: float
    rmse: float
    r2: float
    dof: int
    warnings: list = field(default_factory=list)
    data: dict = field(default_factory=dict)
    fixed: dict = field(default_factory=dict)
    ylabel: str = ""

    def __getitem__(self, name):
        return float(self.params[self.names.index(name)])

    def interval(self, name):
        """95 % interval (low, high) of parameter ``name`` (SI)."""
        i = self.names.index(name)
        return float(self.ci_low[i]), float(self.ci_high[i])

    @property
    def identifiable(self):
        """True when no identifiability warning was raised."""
        return not self.warnings

    def as_dict(self):
        """JSON-able summary (SI units)."""
        return {"law": self.law, "fixed": self.fixed, "rmse": self.rmse, "r2": self.r2, "dof": self.dof,
                "cond": self.cond, "warnings": list(self.warnings), "identifiable": self.identifiable,
                "n_points": int(len(self.data.get("y", []))),
                "params": {n: {"value": float(v), "stderr": float(s), "ci95": [float(lo), float(hi)], "unit": u}
                           for n, u, v, s, lo, hi in zip(self.names, self.units, self.params, self.stderr,
                                                         self.ci_low, self.ci_high)},
                "corr": {f"{a}~{b}": float(self.corr[i, j]) for i, a in enumerate(self.names)
                         for j, b in enumerate(self.names) if j > i}}

    def plot(self, path, xvar, group_by=(), model=None, title=None, xscale=1e3, yscale=1e-3,
             xlabel=None, ylabel=None, group_units=None):
        """PNG of the data with the fitted law per group, and the residuals.

        Parameters
        ----------
        path : str or Path
            PNG file.
        xvar : str
            Independent variable on the x axis (a key of ``data``).
        group_by : tuple of str
            Variables whose distinct values make the curves.
        model : callable, optional
            ``model(dict of arrays) -> y`` for the fitted lines (default: the
            fitted values joined).
        title, xlabel, ylabel : str
            Labels; x and y are multiplied by ``xscale``/``yscale`` for display.
        group_units : dict, optional
            ``name -> (scale, unit)`` for the legend (default: the SI value).
        """
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        d = self.data
        x, y, yhat = d[xvar], d["y"], d["yhat"]
        keys = [tuple(d[g][i] for g in group_by) for i in range(len(y))] if group_by else [()] * len(y)
        groups = sorted(set(keys))
        fig, (ax, axr) = plt.subplots(1, 2, figsize=(11, 4.6), gridspec_kw={"width_ratios": [1.6, 1]})
        cmap = plt.get_cmap("viridis")
        for gi, g in enumerate(groups):
            idx = np.array([k == g for k in keys])
            col = cmap(gi / max(1, len(groups) - 1))
            order = np.argsort(x[idx], kind="stable")
            gu = group_units or {}
            lab = ", ".join(f"{n} = {_fmt(v * gu.get(n, (1.0, ''))[0])} {gu.get(n, (1.0, ''))[1]}".rstrip()
                            for n, v in zip(group_by, g)) or "data"
            step = max(1, idx.sum() // 25)
            ax.plot(x[idx][order][::step] * xscale, y[idx][order][::step] * yscale, "o", ms=3.5, color=col,
                    mfc="none", label=lab)
            if model is not None:
                xs = np.linspace(x[idx].min(), x[idx].max(), 120)
                arg = {n: np.full_like(xs, v) for n, v in zip(group_by, g)}
                arg[xvar] = xs
                ax.plot(xs * xscale, model(arg) * yscale, "-", color=col, lw=1.3)
            else:
                ax.plot(x[idx][order] * xscale, yhat[idx][order] * yscale, "-", color=col, lw=1.3)
            axr.plot(x[idx] * xscale, (y[idx] - yhat[idx]) * yscale, ".", ms=3, color=col)
        ax.set_xlabel(xlabel or xvar)
        ax.set_ylabel(ylabel or self.ylabel)
        ax.set_title(title or f"{self.law}: data (markers) and fit (lines)", fontsize=10)
        ax.grid(alpha=0.3)
        ncol = 1 if len(groups) <= 8 else 2
        ax.legend(fontsize=7, ncol=ncol, loc="best")
        axr.axhline(0.0, color="k", lw=0.8)
        axr.set_xlabel(xlabel or xvar)
        axr.set_ylabel("residual (data - fit), same unit")
        txt = ", ".join(f"{n}={_fmt(v)}" for n, v in zip(self.names, self.params))
        axr.set_title(f"RMSE {self.rmse * yscale:.3g}, R² {self.r2:.4f}", fontsize=9)
        axr.grid(alpha=0.3)
        fig.suptitle(txt + ("   [" + "; ".join(self.warnings)[:110] + "]" if self.warnings else ""), fontsize=8)
        save_png(fig, path)


def save_png(fig, path, dpi=110):
    """Lay out, write ``fig`` to ``path`` as PNG atomically (:func:`solver.fe.sweep.atomic_write`), close it."""
    import io

    import matplotlib.pyplot as plt

    from .sweep import atomic_write

    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    plt.close(fig)
    atomic_write(path, buf.getvalue())


def _fmt(v):
    v = float(v)
    return f"{v:.4g}"


def _check(name, a):
    a = np.asarray(a, float)
    if a.ndim != 1 or a.size == 0:
        raise KimaValueError(name, "must be a non-empty 1-D array")
    if not np.all(np.isfinite(a)):
        raise KimaValueError(name, "contains NaN or inf")
    return a


def _nls(law, names, units, fun, p0, y, data, lower=None, upper=None, x_scale=None, fixed=None, ylabel="",
         design_notes=()):
    """Least squares of ``fun(params) -> yhat`` against ``y``; intervals and identifiability."""
    from scipy import optimize, stats

    p0 = np.asarray(p0, float)
    npar = p0.size
    m = y.size
    if m <= npar:
        raise KimaValueError("data", f"{law}: {m} points for {npar} parameters")
    yscale = max(float(np.max(np.abs(y))), 1e-300)
    lower = np.full(npar, -np.inf) if lower is None else np.asarray(lower, float)
    upper = np.full(npar, np.inf) if upper is None else np.asarray(upper, float)
    xs = np.where(np.abs(p0) > 0, np.abs(p0), 1.0) if x_scale is None else np.asarray(x_scale, float)
    # solve in scaled unknowns u = q / xs: finite-difference steps and tolerances then act on O(1) numbers
    res = optimize.least_squares(lambda u: (fun(u * xs) - y) / yscale, np.clip(p0, lower, upper) / xs,
                                 bounds=(lower / xs, upper / xs), method="trf", xtol=1e-12, ftol=1e-12, gtol=1e-12,
                                 max_nfev=4000)
    q = res.x * xs
    yhat = fun(q)
    r = y - yhat
    J = res.jac * yscale / xs  # d yhat / d q
    dof = m - npar
    rss = float(r @ r)
    s2 = rss / dof
    U, S, Vt = np.linalg.svd(J, full_matrices=False)
    tol = S.max() * max(J.shape) * np.finfo(float).eps if S.size else 0.0
    Sinv = np.where(S > tol, 1.0 / np.where(S > tol, S, 1.0), np.inf)
    cov = (Vt.T * Sinv ** 2) @ Vt * s2 if np.all(np.isfinite(Sinv)) else np.full((npar, npar), np.inf)
    se = np.sqrt(np.abs(np.diag(cov)))
    tq = float(stats.t.ppf(0.975, dof))
    with np.errstate(invalid="ignore", divide="ignore"):
        c0 = (Vt.T * Sinv ** 2) @ Vt if np.all(np.isfinite(Sinv)) else np.full((npar, npar), np.inf)
        d0 = np.sqrt(np.abs(np.diag(c0)))
        corr = c0 / np.outer(d0, d0)  # independent of s^2 (also for an exact fit)
    scale = np.where(np.abs(q) > 0, np.abs(q), xs)
    Ss = np.linalg.svd(J * scale, compute_uv=False)
    cond = float(Ss.max() / Ss.min()) if Ss.min() > 0 else math.inf
    warns = list(design_notes)
    if not math.isfinite(cond) or cond > COND_LIMIT:
        warns.append(f"ill-conditioned: scaled-Jacobian condition number {cond:.3g} > {COND_LIMIT:g}")
    for i in range(npar):
        for j in range(i + 1, npar):
            cij = corr[i, j]
            if not np.isfinite(cij) or abs(cij) > CORR_LIMIT:
                warns.append(f"{names[i]} and {names[j]} not separately identifiable (correlation "
                             f"{cij:+.4f})")
    for i, n in enumerate(names):
        rel = tq * se[i] / abs(q[i]) if q[i] != 0 else math.inf
        if not np.isfinite(rel) or rel > RELWIDTH_LIMIT:
            lo, hi = q[i] - tq * se[i], q[i] + tq * se[i]
            if lo <= 0.0 <= hi:
                warns.append(f"{n} not significantly different from 0 (95 % interval [{lo:.4g}, {hi:.4g}] {units[i]})")
            else:
                warns.append(f"{n} poorly determined (95 % half-width {100 * rel:.0f} % of the value)")
    sst = float(np.sum((y - y.mean()) ** 2))
    data = dict(data)
    data["y"], data["yhat"] = y, yhat
    r2 = 1.0 - rss / sst if sst > 0 else float("nan")
    if not r2 >= R2_LIMIT:
        warns.append(f"the law does not describe the data (R² {r2:.3f} < {R2_LIMIT})")
    if not res.success:
        warns.append(f"optimizer did not converge: {res.message}")
    return FitResult(law=law, names=tuple(names), units=tuple(units), params=q, stderr=se, ci_low=q - tq * se,
                     ci_high=q + tq * se, corr=corr, cond=cond, rmse=math.sqrt(rss / m),
                     r2=1.0 - rss / sst if sst > 0 else float("nan"), dof=dof, warnings=warns, data=data,
                     fixed=dict(fixed or {}), ylabel=ylabel)


def _bekker_start(b, z, p):
    """Start values (kc, kphi, n) from per-width log-log fits and a line k(1/b)."""
    ks, ns, bs = [], [], []
    for bb in np.unique(b):
        i = (b == bb) & (z > 0) & (p > 0)
        if i.sum() >= 2:
            A = np.vstack([np.ones(i.sum()), np.log(z[i])]).T
            (lk, nn), *_ = np.linalg.lstsq(A, np.log(p[i]), rcond=None)
            ks.append(math.exp(lk)), ns.append(nn), bs.append(bb)
    if not ks:
        return 1e3, float(np.max(p) / max(np.max(z), 1e-6)), 1.0
    n0 = float(np.clip(np.median(ns), 0.1, 2.5))
    # refit k per width with the common n, then k = kc/b + kphi
    kk = np.array([np.median(p[(b == bb) & (z > 0)] / z[(b == bb) & (z > 0)] ** n0) for bb in bs])
    if len(bs) >= 2:
        A = np.vstack([1.0 / np.array(bs), np.ones(len(bs))]).T
        (kc0, kphi0), *_ = np.linalg.lstsq(A, kk, rcond=None)
    else:
        kc0, kphi0 = 0.1 * kk[0] * bs[0], 0.9 * kk[0]
    return float(kc0), float(kphi0), n0


def fit_pressure_sinkage(b, z, p, v=None, L=0.28, fit_cs=True, cs=0.0, min_sinkage=0.0):
    """Fit seed eq. 7.1 to plate-sinkage curves (k_c, k_phi, n and c_s).

    Parameters
    ----------
    b : array_like
        Plate width of each point [m].
    z : array_like
        Sinkage [m]; points with z <= ``min_sinkage`` are left out (z^n has no
        slope in n at 0).
    p : array_like
        Plate pressure [Pa] (force / plate area).
    v : array_like, optional
        Sinking speed [m/s] (default 0: no rate term).
    L : float or array_like
        Plate length [m] (A = b L).
    fit_cs : bool
        Fit c_s (needs speeds); False fixes it at ``cs``.
    cs : float
        Fixed damping coefficient [N s/m] when ``fit_cs`` is False.
    min_sinkage : float
        Smallest sinkage used [m].

    Returns
    -------
    FitResult
        Parameters ``kc`` [Pa/m^(n-1)], ``kphi`` [Pa/m^n], ``n`` [-], ``cs`` [N s/m].
    """
    b, z, p = _check("b", b), _check("z", z), _check("p", p)
    v = np.zeros_like(b) if v is None else _check("v", v)
    L = np.broadcast_to(np.asarray(L, float), b.shape).astype(float)
    if not (b.size == z.size == p.size == v.size):
        raise KimaValueError("b", "b, z, p, v must have the same length")
    if np.any(b <= 0) or np.any(L <= 0):
        raise KimaValueError("b", "plate width and length must be > 0")
    keep = z > min_sinkage
    b, z, p, v, L = b[keep], z[keep], p[keep], v[keep], L[keep]
    kc0, kphi0, n0 = _bekker_start(b, z, p - (0.0 if fit_cs else cs * v / (b * L)))
    notes = []
    nb, nv = np.unique(b).size, np.unique(v).size
    if nb < 2:
        notes.append(f"k_c and k_phi not identifiable: one plate width ({b[0]:.3g} m) fixes only k_c/b + k_phi")
    elif b.max() / b.min() < 1.5:
        notes.append(f"widths {b.min():.3g}-{b.max():.3g} m span less than a factor 1.5: k_c is weakly determined")
    data = {"b": b, "z": z, "v": v, "L": L}
    if fit_cs:
        if nv < 2:
            notes.append(f"one sinking speed ({v[0]:.3g} m/s): c_s is separated from the static law only by "
                         "the width dependence of c_s v/A")
        fun = lambda q: bekker_pressure(b, z, v, L, q[0], q[1], q[2], q[3])  # noqa: E731
        cs0 = 0.0
        return _nls("eq. 7.1", ("kc", "kphi", "n", "cs"), ("Pa/m^(n-1)", "Pa/m^n", "-", "N s/m"), fun,
                    [kc0, kphi0, n0, cs0], p, data, lower=[-np.inf, -np.inf, 0.02, -np.inf],
                    upper=[np.inf, np.inf, 5.0, np.inf],
                    x_scale=[max(abs(kc0), 0.05 * abs(kphi0) * b.mean(), 1.0), max(abs(kphi0), 1.0), 1.0, 100.0],
                    ylabel="plate pressure p [kPa]", design_notes=notes)
    fun = lambda q: bekker_pressure(b, z, v, L, q[0], q[1], q[2], cs)  # noqa: E731
    return _nls("eq. 2.11", ("kc", "kphi", "n"), ("Pa/m^(n-1)", "Pa/m^n", "-"), fun, [kc0, kphi0, n0], p, data,
                lower=[-np.inf, -np.inf, 0.02], upper=[np.inf, np.inf, 5.0],
                x_scale=[max(abs(kc0), 0.05 * abs(kphi0) * b.mean(), 1.0), max(abs(kphi0), 1.0), 1.0],
                fixed={"cs": float(cs)}, ylabel="plate pressure p [kPa]", design_notes=notes)


def fit_shear(sigma, j, tau):
    """Fit seed eq. 7.2 to shear-box curves (c, phi, K).

    Parameters
    ----------
    sigma : array_like
        Normal pressure of each point [Pa].
    j : array_like
        Shear displacement [m].
    tau : array_like
        Shear stress [Pa].

    Returns
    -------
    FitResult
        Parameters ``c`` [Pa], ``phi`` [rad], ``K`` [m].
    """
    sigma, j, tau = _check("sigma", sigma), _check("j", j), _check("tau", tau)
    if not (sigma.size == j.size == tau.size):
        raise KimaValueError("sigma", "sigma, j, tau must have the same length")
    notes = []
    levels = np.unique(sigma)
    if levels.size < 2:
        notes.append(f"c and phi not identifiable: one normal pressure ({levels[0]:.4g} Pa)")
    tmax = np.array([tau[sigma == s].max() for s in levels])
    if levels.size >= 2:
        A = np.vstack([np.ones(levels.size), levels]).T
        (c0, t0), *_ = np.linalg.lstsq(A, tmax, rcond=None)
    else:
        c0, t0 = 0.1 * tmax[0], 0.9 * tmax[0] / levels[0]
    phi0 = float(np.clip(math.atan(max(t0, 1e-3)), 0.02, 1.5))
    # K0: displacement where tau reaches 63 % of its curve maximum
    ks = []
    for s, tm in zip(levels, tmax):
        i = (sigma == s) & (tau >= 0.632 * tm)
        if i.any():
            ks.append(j[i].min())
    K0 = max(float(np.median(ks)) if ks else 0.01, 1e-5)
    fun = lambda q: janosi_shear(sigma, j, q[0], q[1], q[2])  # noqa: E731
    return _nls("eq. 7.2", ("c", "phi", "K"), ("Pa", "rad", "m"), fun, [c0, phi0, K0], tau,
                {"sigma": sigma, "j": j}, lower=[-np.inf, 1e-4, 1e-6], upper=[np.inf, 0.5 * math.pi - 1e-4, 10.0],
                x_scale=[max(abs(c0), 0.02 * tmax.max(), 1.0), 0.1, K0], ylabel="shear stress tau [kPa]",
                design_notes=notes)


def fit_unload_reload(zA, pA, z, p, wong=False, vn=None, ch=0.0, k=None, n=None):
    """Fit Wong's unloading/reloading line, seed eq. 2.14, to repetitive plate loading.

    Parameters
    ----------
    zA : array_like
        For each point, the sinkage where its unloading began [m].
    pA : array_like
        Pressure there [Pa].
    z : array_like
        Sinkage on the unloading or reloading branch [m].
    p : array_like
        Pressure [Pa] (points with p <= 0, out of contact, should be left out).
    wong : bool
        Fit ``k_u = k_u0 + A_u z_A`` (Wong's repetitive-loading dependence)
        instead of one constant k_u (the KIMA model's law).
    vn, ch, k, n : optional
        Sinking speed of each point [m/s] (> 0 reloading), a known reload damping c_h [s/m]
        and the virgin law k z^n of the reloading cap: the line then carries the damping of
        :func:`reload_line_pressure` (the KIMA contact's law) while k_u is fitted.

    Returns
    -------
    FitResult
        ``ku`` [Pa/m], or ``ku0`` [Pa/m] and ``Au`` [Pa/m^2].
    """
    zA, pA, z, p = _check("zA", zA), _check("pA", pA), _check("z", z), _check("p", p)
    if not (zA.size == pA.size == z.size == p.size):
        raise KimaValueError("zA", "zA, pA, z, p must have the same length")
    vn = np.zeros_like(z) if vn is None else _check("vn", vn)
    if vn.size != z.size:
        raise KimaValueError("vn", "must have the length of z")
    dz = zA - z
    if np.any(dz < -1e-12):
        raise KimaValueError("z", "unloading/reloading points must lie at or above z_A (z <= z_A)")
    keep = dz > 0
    zA, pA, z, p, dz, vn = zA[keep], pA[keep], z[keep], p[keep], dz[keep], vn[keep]
    ku0 = float(np.sum((pA - p / (1.0 + ch * vn)) * dz) / np.sum(dz * dz))
    data = {"zA": zA, "pA": pA, "z": z}
    notes = []
    if not wong:
        if ch:
            fun = lambda q: reload_line_pressure(zA, pA, z, q[0], vn, ch, k, n)  # noqa: E731
            return _nls("eq. 2.14 with reload damping c_h (fixed)", ("ku",), ("Pa/m",), fun, [ku0], p, data,
                        x_scale=[abs(ku0) or 1.0], ylabel="plate pressure p [kPa]", fixed={"ch": ch})
        fun = lambda q: unload_pressure(zA, pA, z, q[0])  # noqa: E731
        return _nls("eq. 2.14", ("ku",), ("Pa/m",), fun, [ku0], p, data, x_scale=[abs(ku0) or 1.0],
                    ylabel="plate pressure p [kPa]")
    if np.unique(zA).size < 2:
        notes.append("one unloading depth: A_u (k_u growing with z_A) not identifiable")
    fun = lambda q: unload_pressure(zA, pA, z, q[0] + q[1] * zA)  # noqa: E731
    return _nls("eq. 2.14, k_u = k_u0 + A_u z_A", ("ku0", "Au"), ("Pa/m", "Pa/m^2"), fun,
                [ku0, 0.0], p, data, x_scale=[abs(ku0) or 1.0, (abs(ku0) or 1.0) / max(zA.mean(), 1e-6)],
                ylabel="plate pressure p [kPa]", design_notes=notes)


def fit_reload_damping(loops, ku, k, n, form="rate"):
    """Fit the KIMA reload damping to the energy lost per load-unload-reload loop.

    For each loop (from z_A up and back down to z_A) the KIMA law of
    :func:`reload_line_pressure` is evaluated along the loop's own sinkage path and speeds;
    its loop energy :func:`loop_energy` is fitted to the observed one by least squares.

    Parameters
    ----------
    loops : sequence of dict
        Each with ``zA`` [m], ``z`` (the path [m], unloading then reloading), ``vn`` (sinking
        speed along it [m/s], > 0 down), ``W`` (observed loop energy [J/m^2]) and optionally
        ``pA`` [Pa] (default the virgin ``k zA^n``, as the KIMA kernel starts the line) and
        ``v`` (the test's plate speed [m/s], for the report).
    ku : float
        Unloading/reloading modulus of eq. 2.14 [Pa/m].
    k, n : float
        Virgin law k z^n [Pa/m^n], [-] (eq. 2.11; k = k_c/b + k_phi for the plate).
    form : str
        ``"rate"``: ``p_line (1 + c_h v_n)`` (the KIMA law, Hunt-Crossley) -> ``ch`` [s/m];
        ``"rate-independent"``: ``p_line (1 + eta sgn v_n)`` -> ``eta`` [-] (the loss of a
        rate-independent, plastic loop).

    Returns
    -------
    FitResult
        ``ch`` [s/m] or ``eta`` [-], with 95 % interval over the loops (needs >= 2 loops). The
        misfit is relative (model / observed loop energy - 1, so ``rmse`` is a fraction): the
        loops of a test differ in size by an order of magnitude and their errors with them.

    Examples
    --------
    Loops made by the law itself are fitted back:

    >>> z = np.r_[np.linspace(0.02, 0.014, 30), np.linspace(0.014, 0.02, 30)]
    >>> loops = []
    >>> for v in (0.1, 0.2):
    ...     vn = np.r_[np.full(30, -v), np.full(30, v)]
    ...     pA = 8e5 * 0.02 ** 0.5
    ...     W = loop_energy(z, reload_line_pressure(0.02, pA, z, 3e7, vn, 0.8, 8e5, 0.5))
    ...     loops.append({"zA": 0.02, "z": z, "vn": vn, "W": W})
    >>> round(fit_reload_damping(loops, 3e7, 8e5, 0.5)["ch"], 6)
    0.8
    """
    if form not in ("rate", "rate-independent"):
        raise KimaValueError("form", f"must be 'rate' or 'rate-independent', got {form!r}")
    if len(loops) < 2:
        raise KimaValueError("loops", f"{len(loops)} loop(s): the interval needs >= 2")
    paths = []
    for i, lp in enumerate(loops):
        z, vn = _check(f"loops[{i}].z", lp["z"]), _check(f"loops[{i}].vn", lp["vn"])
        if z.size != vn.size or z.size < 3:
            raise KimaValueError(f"loops[{i}].vn", "needs >= 3 points and the length of z")
        zA = float(lp["zA"])
        pA = float(lp.get("pA", k * zA ** n))
        paths.append((zA, pA, z, vn if form == "rate" else np.sign(vn)))
    W = _check("loops.W", [float(lp["W"]) for lp in loops])
    if np.any(W <= 0.0):
        raise KimaValueError("loops.W", f"loop energies must be > 0 (a loop that dissipates), got {W.tolist()}")

    def fun(q):  # relative misfit: loops of different depth and speed differ by an order of magnitude
        return np.array([loop_energy(z, reload_line_pressure(zA, pA, z, ku, vn, q[0], k, n))
                         for zA, pA, z, vn in paths]) / W

    # start: the small-damping linearisation W = c_h * sum(p_line |v_n| |dz|)
    g = np.array([loop_energy(z, reload_line_pressure(zA, pA, z, ku, vn, 1.0, None, None)
                              - reload_line_pressure(zA, pA, z, ku, vn, 0.0)) for zA, pA, z, vn in paths])
    q0 = float(np.sum(g * W) / np.sum(g * g)) if np.sum(g * g) > 0 else 0.1
    q0 = min(max(q0, 1e-6), 50.0)
    name, unit = ("ch", "s/m") if form == "rate" else ("eta", "-")
    data = {"zA": np.array([p[0] for p in paths]),
            "v": np.array([float(lp.get("v", np.max(np.abs(lp["vn"])))) for lp in loops])}
    fr = _nls(f"loop energy of eq. 2.14 x (1 + {'c_h v_n' if form == 'rate' else 'eta sgn v_n'})", (name,),
              (unit,), fun, [q0], np.ones_like(W), data, lower=[0.0], upper=[1e3], x_scale=[q0],
              ylabel="loop energy, model / observed [-]")
    # R² on the loop energies themselves (the relative misfit's targets are all 1: no variance to explain)
    fr.warnings = [w for w in fr.warnings if not w.startswith("the law does not describe the data")]
    Wm = fun([fr[name]]) * W
    sst = float(np.sum((W - W.mean()) ** 2))
    fr.r2 = 1.0 - float(np.sum((Wm - W) ** 2)) / sst if sst > 0 else float("nan")
    fr.data["W"], fr.data["W_model"] = W, Wm
    if not fr.r2 >= R2_LIMIT and W.size > 2:
        fr.warnings.append(f"the law does not describe the loop energies (R² {fr.r2:.3f} < {R2_LIMIT})")
    if fr[name] > 0 and np.allclose(fun([fr[name]]), fun([2.0 * fr[name]]), rtol=1e-6):
        fr.warnings.append(f"{name}: the loop energy saturates (unloading at 0, reloading at the virgin "
                           "curve): the law cannot lose that much energy; the value is a bound")
    return fr


def reload_secant_pressure(zA, pA, z, ku, rho):
    """Pressure [Pa] along a sinkage path on the KIMA two-slope reload loop (rate-independent).

    The law of ``solver.kima.kernels.reload_secant`` for one soil column, written again here
    from docs/model.md "Soil hysteresis: the two-slope reload loop": from the virgin point
    (z_A, p_A) the column unloads on eq. 2.14, ``p = p_A - k_u (z_A - z)``, which is 0 at
    z_0 = z_A - p_A / k_u; the reload datum z_f (first z_0) follows the plate where it rises
    above it, at most to z_A - (z_A - z_0) / rho; the pressure is the secant from (z_f, 0) to
    (z_A, p_A), at least 0.

    Parameters
    ----------
    zA, pA : float
        Sinkage [m] and pressure [Pa] where the unloading began.
    z : array_like
        The path [m] (<= z_A), in time order.
    ku : float
        Unloading modulus [Pa/m] (eq. 2.14).
    rho : float
        Reload stiffness ratio [-] in (0, 1] (1: eq. 2.14 both ways).

    Returns
    -------
    ndarray
        Pressure [Pa] at each point of the path.

    A full lift-off loop loses (1/rho - 1) times the line's elastic energy p_A^2 / (2 k_u):

    >>> z = np.r_[np.linspace(0.02, 0.0, 201), np.linspace(0.0, 0.02, 201)]
    >>> W = loop_energy(z, reload_secant_pressure(0.02, 6e5, z, 1e8, 0.5))
    >>> round(W / (6e5 ** 2 / 2e8), 6)
    1.0
    """
    z = _check("z", z)
    if not 0.0 < rho <= 1.0:
        raise KimaValueError("rho", f"must be in (0, 1], got {rho}")
    z0 = zA - pA / ku                      # eq. 2.14 at p = 0
    lo = zA - (zA - z0) / rho              # how far the datum may follow the plate up
    zf, out = z0, np.empty_like(z)
    for i, zi in enumerate(z):
        if zi < zf:
            zf = max(zi, lo)
        out[i] = max(pA * (zi - zf) / (zA - zf), 0.0) if zi < zA else pA
    return out


def fit_reload_ratio(loops, ku):
    """Fit the KIMA reload stiffness ratio rho to the energy lost per load-unload-reload loop.

    For each loop the rate-independent law of :func:`reload_secant_pressure` is evaluated along
    the loop's own sinkage path (no speeds: the law has none) and its loop energy
    :func:`loop_energy` fitted to the observed one, relative misfit, as :func:`fit_reload_damping`.

    Parameters
    ----------
    loops : sequence of dict
        Each with ``zA`` [m], ``z`` (the path [m], unloading then reloading, closed at z_A),
        ``W`` (observed loop energy [J/m^2]) and optionally ``pA`` [Pa] (the pressure where the
        unloading began; required) and ``v`` (the plate speed [m/s], for the report).
    ku : float
        Unloading modulus of eq. 2.14 [Pa/m].

    Returns
    -------
    FitResult
        ``rho`` [-] with 95 % interval (>= 2 loops), R² on the loop energies (warning below
        :data:`R2_LIMIT`), and a warning when the loops do not reach the line's zero-stress depth
        z_0 (then no rho makes a loop: the law dissipates only where the soil comes free).

    Examples
    --------
    >>> loops = []
    >>> for zA, zt in ((0.01, 0.0), (0.02, 0.004)):
    ...     z = np.r_[np.linspace(zA, zt, 80), np.linspace(zt, zA, 80)]
    ...     W = loop_energy(z, reload_secant_pressure(zA, 3e7 * zA, z, 1e8, 0.4))
    ...     loops.append({"zA": zA, "pA": 3e7 * zA, "z": z, "W": W})
    >>> round(fit_reload_ratio(loops, 1e8)["rho"], 6)
    0.4
    """
    if len(loops) < 2:
        raise KimaValueError("loops", f"{len(loops)} loop(s): the interval needs >= 2")
    paths = []
    for i, lp in enumerate(loops):
        z = _check(f"loops[{i}].z", lp["z"])
        if z.size < 3:
            raise KimaValueError(f"loops[{i}].z", "needs >= 3 points")
        if "pA" not in lp:
            raise KimaValueError(f"loops[{i}].pA", "the pressure where the unloading began is required")
        paths.append((float(lp["zA"]), float(lp["pA"]), z))
    W = _check("loops.W", [float(lp["W"]) for lp in loops])
    if np.any(W <= 0.0):
        raise KimaValueError("loops.W", f"loop energies must be > 0 (a loop that dissipates), got {W.tolist()}")
    if not (ku > 0.0 and math.isfinite(ku)):
        raise KimaValueError("ku", f"must be > 0 Pa/m, got {ku}")

    def fun(q):
        return np.array([loop_energy(z, reload_secant_pressure(zA, pA, z, ku, min(max(q[0], 1e-6), 1.0)))
                         for zA, pA, z in paths]) / W

    # start: the ratio whose full lift-off loop loses the mean observed share
    el = np.array([pA * pA / (2.0 * ku) for _, pA, _ in paths])
    q0 = float(np.clip(1.0 / (1.0 + np.mean(W / el)), 0.02, 0.98))
    data = {"zA": np.array([p[0] for p in paths]),
            "v": np.array([float(lp.get("v", float("nan"))) for lp in loops])}
    fr = _nls("loop energy of the two-slope reload loop (reload ratio rho)", ("rho",), ("-",), fun, [q0],
              np.ones_like(W), data, lower=[1e-6], upper=[1.0], x_scale=[0.1],
              ylabel="loop energy, model / observed [-]")
    fr.warnings = [w for w in fr.warnings if not w.startswith("the law does not describe the data")]
    Wm = fun([fr["rho"]]) * W
    sst = float(np.sum((W - W.mean()) ** 2))
    fr.r2 = 1.0 - float(np.sum((Wm - W) ** 2)) / sst if sst > 0 else float("nan")
    fr.data["W"], fr.data["W_model"] = W, Wm
    if not fr.r2 >= R2_LIMIT and W.size > 2:
        fr.warnings.append(f"the law does not describe the loop energies (R² {fr.r2:.3f} < {R2_LIMIT})")
    if fr["rho"] < 1.0 and np.allclose(fun([0.8 * fr["rho"]]), fun([fr["rho"]]), rtol=1e-9):
        fr.warnings.append("rho: no loop lifts as far as the datum's bound, so every smaller rho fits as well: "
                           "the value is an upper bound")
    free = [float(np.min(z)) < zA - pA / ku for zA, pA, z in paths]
    if not any(free):
        fr.warnings.append("rho: no loop rises above eq. 2.14's zero-stress depth z_A - p_A/k_u, where the "
                           "two-slope loop dissipates: the loop energies cannot identify rho")
    elif not all(free):
        fr.warnings.append(f"rho: {free.count(False)} of {len(free)} loops stay below the zero-stress depth "
                           "(the law gives them no loss)")
    return fr


def plot_loop_energies(path, labels, observed, models, title="Energy lost per load-unload-reload loop"):
    """PNG of the loop energies [J/m^2] per loop: observed and each model side by side (bars).

    Parameters
    ----------
    path : str or Path
        PNG file.
    labels : sequence of str
        One label per loop (e.g. speed and depth).
    observed : array_like
        Observed loop energies [J/m^2].
    models : dict
        Model name -> loop energies [J/m^2] (same order).
    title : str
        Figure title.

    Returns
    -------
    Path
        The PNG written.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    obs = np.asarray(observed, float)
    series = [("virtual test", obs)] + [(k, np.asarray(v, float)) for k, v in models.items()]
    x = np.arange(obs.size)
    w = 0.8 / len(series)
    fig, ax = plt.subplots(figsize=(max(6.0, 1.6 * obs.size + 2.0), 4.0))
    top = max([float(np.nanmax(v)) for _, v in series if v.size] + [1e-12])
    for i, (name, vals) in enumerate(series):
        bars = ax.bar(x + (i - 0.5 * (len(series) - 1)) * w, vals, w, label=name)
        ax.bar_label(bars, labels=[f"{(0.0 if abs(b) < 0.5 else b):.0f}" for b in vals], fontsize=6)  # 0 shows
    ax.set_xticks(x, labels, fontsize=8)
    ax.set_ylabel("loop energy [J/m²]")
    ax.set_ylim(0.0, 1.45 * top)
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3, axis="y")
    ax.legend(fontsize=7, loc="upper center", ncol=2)
    save_png(fig, path)
    from pathlib import Path

    return Path(path)


def loss_rate_exponent(v, W, group=None):
    """Exponent alpha of ``W ∝ v^alpha`` (loop energy against plate speed), with its 95 % interval.

    Hunt-Crossley damping (c_h) gives alpha ≈ 1 at small c_h v; a rate-independent (plastic)
    loop gives alpha = 0.

    Parameters
    ----------
    v, W : array_like
        Plate speed [m/s] and loop energy [J/m^2] of each loop (> 0).
    group : array_like, optional
        Loops with the same group value (e.g. the depth z_A) share an intercept; the exponent is
        common (``ln W = alpha ln v + ln W0_group``).

    Returns
    -------
    FitResult
        ``alpha`` [-] and ``lnW0_<i>`` per group, fitted in log space.

    >>> f = loss_rate_exponent([0.05, 0.1, 0.2, 0.05, 0.1, 0.2], [1.0, 2.0, 4.0, 3.0, 6.0, 12.0],
    ...                        group=[1, 1, 1, 2, 2, 2])
    >>> round(f["alpha"], 6)
    1.0
    """
    v, W = _check("v", v), _check("W", W)
    if np.any(v <= 0) or np.any(W <= 0):
        raise KimaValueError("W", "speeds and loop energies must be > 0 for a log-log fit")
    if np.unique(v).size < 2:
        raise KimaValueError("v", "needs >= 2 plate speeds")
    g = np.zeros(v.size) if group is None else np.asarray(group, float)
    levels = np.unique(g)
    x, y = np.log(v), np.log(W)
    A = np.c_[x, (g[:, None] == levels[None, :]).astype(float)]
    if A.shape[0] <= A.shape[1]:
        raise KimaValueError("W", f"{A.shape[0]} loops for {A.shape[1]} parameters")
    a0 = np.linalg.lstsq(A, y, rcond=None)[0]
    names = ("alpha",) + tuple(f"lnW0_{i}" for i in range(levels.size))
    return _nls("ln W = alpha ln v + ln W0(group)", names, ("-",) * len(names), lambda q: A @ q, a0, y,
                {"v": v, "group": g}, x_scale=np.maximum(np.abs(a0), 1.0), ylabel="ln loop energy")


def richardson_pair(h, q, order):
    """Richardson extrapolation from two meshes at an assumed order.

    ``q0 = q2 + (q2 - q1) / (r^p - 1)`` with ``r = h1 / h2`` (coarse over fine), and the
    relative error of the fine mesh ``(q2 - q0) / q0``; ``q`` may be arrays (curves sampled
    at the same points).

    Parameters
    ----------
    h : (float, float)
        Element sizes of the coarse and the fine mesh [m], ``h1 > h2 > 0``.
    q : (array_like, array_like)
        The quantity on those meshes.
    order : float
        Assumed convergence order p (> 0), e.g. the observed order of a three-mesh study.

    Returns
    -------
    dict
        ``q0`` (extrapolated, float or array), ``fine_error`` (relative, of the fine mesh),
        ``ratio`` r, ``order``.

    >>> r = richardson_pair([0.02, 0.01], [1.0 + 0.02, 1.0 + 0.01], 1.0)
    >>> round(float(r["q0"]), 12), round(float(r["fine_error"]), 12)
    (1.0, 0.01)
    """
    h1, h2 = (float(x) for x in h)
    if not (h1 > h2 > 0.0 and math.isfinite(h1)):
        raise KimaValueError("h", f"needs a coarse and a fine element size h1 > h2 > 0, got {h}")
    p = float(order)
    if not (math.isfinite(p) and p > 0.0):
        raise KimaValueError("order", f"must be > 0, got {order}")
    q1, q2 = np.asarray(q[0], float), np.asarray(q[1], float)
    r = h1 / h2
    q0 = q2 + (q2 - q1) / (r ** p - 1.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        err = (q2 - q0) / q0
    if q0.ndim == 0:
        q0, err = float(q0), float(err)
    return {"q0": q0, "fine_error": err, "ratio": r, "order": p}


def richardson(h, q):
    """Richardson extrapolation of a mesh-dependent quantity to zero element size.

    Three meshes ``h1 > h2 > h3`` (any ratios): the observed order ``p`` from
    ``(q1 - q2) / (q2 - q3) = (h1^p - h2^p) / (h2^p - h3^p)`` (solved numerically), then
    ``q0 = q3 - (q2 - q3) h3^p / (h2^p - h3^p)`` and Roache's grid-convergence index of the
    finest mesh ``GCI = 1.25 |q2 - q3| / ((h2/h3)^p - 1) / |q3|``.

    Parameters
    ----------
    h : sequence of 3 float
        Element sizes [m], decreasing.
    q : sequence of 3 float
        The quantity on those meshes.

    Returns
    -------
    dict
        ``q0`` (extrapolated), ``order`` p, ``gci`` (relative), ``monotone`` (True when the
        differences have one sign: otherwise no order exists and ``q0`` is None) and
        ``reliable`` (monotone and 0.5 <= p <= 4, the asymptotic range of a first- or
        second-order discretisation).

    >>> r = richardson([0.04, 0.02, 0.01], [1.0 + 0.04**2, 1.0 + 0.02**2, 1.0 + 0.01**2])
    >>> round(r["q0"], 9), round(r["order"], 6), r["reliable"]
    (1.0, 2.0, True)
    """
    from scipy.optimize import brentq

    h = np.asarray(h, float)
    q = np.asarray(q, float)
    if h.shape != (3,) or q.shape != (3,) or not np.all(np.diff(h) < 0) or np.any(h <= 0):
        raise KimaValueError("h", f"needs three decreasing element sizes > 0 and three values, got {h}, {q}")
    d12, d23 = q[0] - q[1], q[1] - q[2]
    out = {"q0": None, "order": None, "gci": None, "monotone": bool(d12 * d23 > 0), "reliable": False,
           "h": h.tolist(), "q": q.tolist()}
    if not out["monotone"]:
        return out
    ratio = d12 / d23

    def g(p):
        return (h[0] ** p - h[1] ** p) / (h[1] ** p - h[2] ** p) - ratio

    lo, hi = 1e-3, 12.0
    if g(lo) * g(hi) > 0:
        return out
    p = float(brentq(g, lo, hi, xtol=1e-12))
    q0 = float(q[2] - d23 * h[2] ** p / (h[1] ** p - h[2] ** p))
    gci = float(1.25 * abs(d23) / ((h[1] / h[2]) ** p - 1.0) / abs(q[2])) if q[2] else float("inf")
    out.update(q0=q0, order=p, gci=gci, reliable=bool(0.5 <= p <= 4.0))
    return out
