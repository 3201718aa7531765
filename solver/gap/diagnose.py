"""The gap diagnosis: null model, folds, candidate fits, acceptance, forward selection, verdict.

Models compared (all fitted on training folds, judged on held-out folds):

* **null** = base model + nuisance re-calibration: relative scales of the
  soil's pressure-sinkage moduli, strength and shear moduli (``GapConfig.recalibrate``),
  linearised around a full-data Gauss-Newton fit (re-linearised up to 3 times).
  A candidate that only bends what these parameters can bend gains nothing.
* **null + selected effects + candidate**, all parameters fitted jointly.

A candidate is *accepted* when (i) its held-out error on its channels is lower
than the current model's in more than ``fold_majority`` of the informative
folds (folds where its prediction differs at all on the held-out rows; at
least 2), (ii) a one-sided row-level paired test (sign-flip permutation test of the
mean difference) of the held-out squared errors, pooled over all folds, has
p < ``alpha_paired``,
(iii) the pooled held-out gain is at least ``min_gain``, and (iv) the
full-data BIC drops by at least ``-bic_threshold`` (per-channel unknown
variance).  Forward selection adds the best accepted candidate and re-tests
every other one against the model with the selected effects, until none is
accepted or ``max_effects`` are selected.

The gap is *significant* when a generic smoother of the operating variables
explains at least ``min_structure`` of the null residual with an F-test p-value
below ``alpha_sig`` (Bonferroni over channels), or, when a noise level is given,
when the null residual's chi-square exceeds it at that level.
"""

import math
from dataclasses import dataclass

import numpy as np
from scipy import optimize, stats

from ..errors import KimaValueError
from .base import Evaluator, NUISANCE
from .candidates import registry

__all__ = ["GapConfig", "diagnose", "make_folds", "channel_scale", "paired_test"]


@dataclass(frozen=True)
class GapConfig:
    """Options of :func:`diagnose`.

    Parameters
    ----------
    candidates : tuple of str or None
        Candidate keys (``solver.gap.candidates.registry()``) or effect names
        (``"lateral_bulldozing"`` selects both its forms); None: all.
    recalibrate : tuple of str
        Nuisance groups re-fitted with every model (``"stiffness"``, ``"friction"``,
        ``"shear_modulus"``); ``()`` compares against the base model as given.
    max_effects : int
        Most effects forward selection may add.
    max_folds : int
        Most held-out folds.
    min_gain : float
        Smallest pooled held-out gain (fraction of held-out MSE removed,
        1 - (E_after / E_before)^2) to accept.
    fold_majority : float
        The fraction of informative folds that improve must exceed this (a majority).
    alpha_paired : float
        Level of the one-sided row-level paired (sign-flip permutation) test of the
        held-out squared errors, pooled over folds.
    bic_threshold : float
        Largest (most negative) BIC change to accept.
    alpha_sig : float
        Significance level of the gap test.
    min_structure : float
        Smallest fraction of the null residual a generic smoother must explain.
    min_structure_remaining : float
        The same for the gap that remains after the selected effects
        (``partly_explained``): a larger fraction, so that a candidate whose form
        differs a little from the truth does not leave a "significant" gap.
    noise_frac : float or None
        Known measurement noise as a fraction of each channel's RMS (enables the
        chi-square gap test for small campaigns).
    n_starts : int
        Starts of each nonlinear fit.
    """

    candidates: tuple = None
    recalibrate: tuple = tuple(NUISANCE)
    max_effects: int = 2
    max_folds: int = 10
    min_gain: float = 0.1
    fold_majority: float = 0.5
    alpha_paired: float = 0.01
    bic_threshold: float = -10.0
    alpha_sig: float = 1e-3
    min_structure: float = 0.1
    min_structure_remaining: float = 0.75
    noise_frac: float = None
    n_starts: int = 2

    def __post_init__(self):
        for name in self.recalibrate:
            if name not in NUISANCE:
                raise KimaValueError("recalibrate", f"unknown nuisance group {name!r}; "
                                     f"choose from {list(NUISANCE)}")
        if self.candidates is not None:
            known = registry()
            for k in self.candidates:
                if k not in known and not any(q.startswith(k + ":") for q in known):
                    raise KimaValueError("candidates", f"unknown candidate {k!r}; choose from {list(known)}")
        if self.noise_frac is not None and not (0.0 < float(self.noise_frac) < 1.0):
            raise KimaValueError("noise_frac", f"must be in (0, 1), got {self.noise_frac}")
        if int(self.max_folds) < 2:
            raise KimaValueError("max_folds", "must be >= 2")


def channel_scale(y):
    """Normaliser of a channel: RMS of its measured values (1 if that is 0)."""
    y = y[np.isfinite(y)]
    s = float(np.sqrt(np.mean(y * y))) if y.size else 1.0
    return s if s > 0 else 1.0


# ------------------------------------------------------------------ folds
def _level_key(x, tol):
    """Map values to the mean of their cluster (values closer than ``tol`` share a level)."""
    x = np.asarray(x, float)
    if x.size == 0:
        return x
    order = np.argsort(x)
    xs = x[order]
    cid = np.concatenate([[0], np.cumsum(np.diff(xs) > tol)])
    means = np.array([xs[cid == k].mean() for k in range(cid[-1] + 1)])
    out = np.empty_like(x)
    out[order] = means[cid]
    return out


def make_folds(camp, max_folds=10):
    """Held-out folds: leave-one-load-out, leave-the-extreme-bin-out, leave-one-group-out.

    Returns
    -------
    list of (name, test_mask)
        Masks of held-out rows; each leaves >= 2 training rows.
    """
    n = camp.n
    folds = []
    load = camp.ops["load_N"]
    lv = _level_key(load, max(1.0, 1e-3 * float(np.max(load))))
    levels = np.unique(lv)
    if 2 <= levels.size <= 6:
        for v in levels:
            folds.append((f"load={v:g} N out", lv == v))
    elif levels.size > 6:
        q = np.quantile(load, [1 / 3, 2 / 3])
        b = np.digitize(load, q)
        for j in range(3):
            folds.append((f"load bin {j + 1}/3 out", b == j))
    for var, absval, tol in (("slip", True, 0.01), ("slip_angle_deg", True, 0.5),
                             ("speed_mps", False, 0.05), ("pass", False, 0.5),
                             ("inflation_kPa", False, 1.0)):
        x = camp.ops[var]
        if not np.isfinite(x).all():
            continue
        x = np.abs(x) if absval else x
        act = x >= tol if absval else np.ones(n, bool)
        lev = np.unique(_level_key(x[act], tol))
        if lev.size < 3 and not (var in ("inflation_kPa", "pass") and lev.size >= 2):
            continue
        thr = np.quantile(x[act], 0.8) if lev.size >= 5 else lev[-1]
        folds.append((f"extreme {var} >= {thr:g} out", act & (x >= thr - 1e-12)))
    if "group" in camp.given:
        g = np.unique(camp.group)
        if 2 <= g.size <= 8:
            for v in g:
                folds.append((f"group={v} out", camp.group == v))
    out, seen = [], set()
    for name, m in folds:
        key = m.tobytes()
        if m.sum() < 1 or (~m).sum() < 2 or key in seen:
            continue
        seen.add(key)
        out.append((name, m))
    return out[:max_folds]


# ------------------------------------------------------------------ context
class _Ctx:
    """What candidates see: operating arrays, base outputs at the linearisation point, soil."""

    def __init__(self, camp, base_out, soil, evaluator, at):
        self.ops = camp.ops
        self.alpha = np.radians(camp.ops["slip_angle_deg"])
        self.slip = camp.ops["slip"]
        self.base = base_out
        self.soil = soil
        self.evaluator = evaluator
        self.at = at
        self.n = camp.n
        self.cache = {}


class _Problem:
    """Measured data, normalisers and the linearised null of one diagnosis."""

    def __init__(self, camp, y0, jac, nuis, channels):
        self.camp = camp
        self.channels = channels
        self.y = {c: camp.meas[c] for c in channels}
        self.mask = {c: camp.mask(c) for c in channels}
        self.scale = {c: channel_scale(camp.meas[c]) for c in channels}
        self.y0 = y0
        self.jac = jac
        self.nuis = list(nuis)
        self.P = len(nuis)

    def predict(self, cands, x, ctx):
        pred = {c: self.y0[c].copy() for c in self.channels}
        k = 0
        for cand in cands:
            p = len(cand.params)
            d = cand.delta(x[k:k + p], ctx)
            for c, v in d.items():
                if c in pred:
                    pred[c] = pred[c] + v
            k += p
        nu = x[k:k + self.P]
        if self.P:
            for c in self.channels:
                pred[c] = pred[c] + self.jac[c] @ nu
        return pred

    def resid(self, pred, rows):
        return np.concatenate([((pred[c] - self.y[c]) / self.scale[c])[self.mask[c] & rows]
                               for c in self.channels])


@dataclass
class _Fit:
    x: np.ndarray
    pred: dict
    cost: float
    jac: np.ndarray = None
    m: int = 0


def _fit(prob, cands, ctx, rows, n_starts=2, x0=None):
    """Least-squares fit of candidate parameters and nuisance on ``rows``.

    The nuisance enters linearly and is eliminated by variable projection: for
    each trial of the candidate parameters it is the linear least-squares
    solution, so the nonlinear search runs over the few candidate parameters only.
    """
    plist = [p for c in cands for p in c.params]
    zero_nu = np.zeros(prob.P)
    if prob.P:
        A = np.concatenate([(prob.jac[c] / prob.scale[c])[prob.mask[c] & rows] for c in prob.channels])
        pinv = np.linalg.pinv(A)
    else:
        A = pinv = None

    def project(theta):
        r0 = prob.resid(prob.predict(cands, np.concatenate([theta, zero_nu]), ctx), rows)
        if A is None:
            return r0, zero_nu
        nu = np.clip(-pinv @ r0, -1.0, 1.0)
        return r0 + A @ nu, nu

    if not plist:
        r, nu = project(np.zeros(0))
        return _Fit(nu, prob.predict(cands, nu, ctx), 0.5 * float(r @ r), None, r.size)
    lo = np.array([p.lo for p in plist])
    hi = np.array([p.hi for p in plist])
    starts = [np.clip(x0[:len(plist)], lo, hi)] if x0 is not None else []
    starts.append(np.array([p.init for p in plist]))
    starts.append(np.array([p.lo + 0.35 * (p.hi - p.lo) for p in plist]))
    starts = starts[:max(1, n_starts)]
    best = None
    for s0 in starts:
        try:
            res = optimize.least_squares(lambda th: project(th)[0], s0, bounds=(lo, hi), method="trf",
                                         x_scale=np.maximum(hi - lo, 1e-6) * 0.1, max_nfev=100 * (1 + s0.size))
        except ValueError:
            continue
        if best is None or res.cost < best.cost:
            best = res
    _, nu = project(best.x)
    x = np.concatenate([best.x, nu])
    return _Fit(x, prob.predict(cands, x, ctx), float(best.cost), best.jac, best.fun.size - prob.P)


def _sse(prob, pred, rows, chans):
    """Per-channel (normalised SSE, count) over ``rows``."""
    out = {}
    for c in chans:
        m = prob.mask[c] & rows
        r = ((pred[c] - prob.y[c]) / prob.scale[c])[m]
        out[c] = (float(r @ r), int(m.sum()))
    return out


def _pooled(per_fold, chans):
    s = sum(f[c][0] for f in per_fold for c in chans)
    n = sum(f[c][1] for f in per_fold for c in chans)
    return math.sqrt(s / n) if n else float("nan")


def _rss_full(prob, pred, chans):
    return {c: float(np.sum(((pred[c] - prob.y[c]) / prob.scale[c])[prob.mask[c]] ** 2)) for c in chans}


# ------------------------------------------------------------------ evaluation of a model
class _Evaluated:
    def __init__(self, cands, full, folds_pred, folds_sse, ctx=None):
        self.cands = cands
        self.ctx = ctx
        self.full = full
        self.folds_pred = folds_pred
        self.folds_sse = folds_sse


def _evaluate(prob, cands, ctx, folds, cfg):
    full = _fit(prob, cands, ctx, np.ones(prob.camp.n, bool), cfg.n_starts)
    fp, fs = [], []
    for _, test in folds:
        f = _fit(prob, cands, ctx, ~test, 1, x0=full.x)
        fp.append(f.pred)
        fs.append(_sse(prob, f.pred, test, prob.channels))
    return _Evaluated(list(cands), full, fp, fs, ctx)


def _active_channels(prob, model, cand, rel=0.2):
    """Channels of ``cand`` on which its full-data fitted correction is material."""
    chans = [c for c in cand.channels if c in prob.channels]
    k = sum(len(c.params) for c in model.cands[:-1])
    d = cand.delta(model.full.x[k:k + len(cand.params)], model.ctx)
    size = {c: float(np.sqrt(np.mean((d[c] / prob.scale[c])[prob.mask[c]] ** 2))) if c in d else 0.0 for c in chans}
    top = max(size.values(), default=0.0)
    if top <= 0.0:
        return chans
    return [c for c in chans if size[c] >= rel * top]


def _paired_rows(prob, cur, new, folds, chans):
    """Row-level held-out squared errors (normalised) of ``cur`` and ``new``, pooled over folds.

    A row held out in several folds gets the mean of its errors there.
    Returns (e_cur, e_new) arrays over every held-out measured value of ``chans``.
    """
    e0, e1 = [], []
    for c in chans:
        m = prob.mask[c]
        s0, s1, cnt = np.zeros(prob.camp.n), np.zeros(prob.camp.n), np.zeros(prob.camp.n)
        for j, (_, test) in enumerate(folds):
            t = test & m
            s0[t] += ((cur.folds_pred[j][c] - prob.y[c]) / prob.scale[c])[t] ** 2
            s1[t] += ((new.folds_pred[j][c] - prob.y[c]) / prob.scale[c])[t] ** 2
            cnt[t] += 1
        k = cnt > 0
        e0.append(s0[k] / cnt[k])
        e1.append(s1[k] / cnt[k])
    return (np.concatenate(e0), np.concatenate(e1)) if e0 else (np.zeros(0), np.zeros(0))


def paired_test(e_cur, e_new, n_flips=4000):
    """One-sided sign-flip (paired permutation) p-value that ``e_new`` is below ``e_cur`` on average.

    Statistic: the mean row-level difference d = e_cur - e_new (its mean is the
    held-out MSE gain); under "no improvement" every d is as likely to have either
    sign.  Exact over all 2^m sign patterns for m <= 12 non-zero differences, else
    ``n_flips`` seeded random patterns.  1.0 when fewer than 5 rows differ.

    >>> round(paired_test([1.0, 2.0, 3.0, 4.0, 5.0, 6.0], [0.5, 1.0, 2.0, 3.5, 4.0, 5.0]), 4)
    0.0156
    """
    d = np.asarray(e_cur, float) - np.asarray(e_new, float)
    d = d[np.abs(d) > 1e-12 * (1.0 + np.max(np.abs(d), initial=0.0))]
    m = d.size
    if m < 5:
        return 1.0
    obs = d.sum()
    if m <= 12:
        signs = 1.0 - 2.0 * ((np.arange(2 ** m)[:, None] >> np.arange(m)) & 1)
        return float(np.mean(signs @ d >= obs - 1e-12 * np.abs(d).sum()))
    rng = np.random.default_rng(12345)
    signs = rng.choice([-1.0, 1.0], size=(n_flips, m))
    return float((1 + np.count_nonzero(signs @ d >= obs)) / (1 + n_flips))


def _judge(prob, cur, new, cand, folds, cfg, n_tot):
    """Acceptance statistics of ``new`` (= cur + cand) against ``cur``."""
    chans = _active_channels(prob, new, cand)
    d, informative = [], []
    for j, (_, test) in enumerate(folds):
        e0 = _pooled([cur.folds_sse[j]], chans)
        e1 = _pooled([new.folds_sse[j]], chans)
        if not np.isfinite(e0):
            d.append(float("nan")), informative.append(False)
            continue
        diffs = np.concatenate([((new.folds_pred[j][c] - cur.folds_pred[j][c]) / prob.scale[c])[prob.mask[c] & test]
                                for c in chans])
        change = float(np.sqrt(np.mean(diffs ** 2))) if diffs.size else 0.0
        informative.append(change > 0.1 * e0 and change > 1e-9)
        d.append(1.0 - (e1 / e0) ** 2 if e0 > 0 else 0.0)
    d = np.array(d)
    inf = np.array(informative)
    e0p, e1p = _pooled(cur.folds_sse, chans), _pooled(new.folds_sse, chans)
    gain = 1.0 - (e1p / e0p) ** 2 if e0p > 0 else 0.0     # fraction of held-out MSE removed
    r0, r1 = _rss_full(prob, cur.full.pred, prob.channels), _rss_full(prob, new.full.pred, prob.channels)
    k = len(cand.params)
    dbic = sum(prob.mask[c].sum() * math.log(max(r1[c], 1e-300) / max(r0[c], 1e-300)) for c in prob.channels)
    dbic += k * math.log(max(n_tot, 2))
    n_inf = int(inf.sum())
    frac = float(np.mean(d[inf] > 0.0)) if n_inf else 0.0
    p_row = paired_test(*_paired_rows(prob, cur, new, folds, chans))
    reasons = []
    if n_inf < 2:
        reasons.append(f"only {n_inf} informative fold(s)")
    elif frac <= cfg.fold_majority:
        reasons.append(f"improves held-out error in {frac:.0%} of informative folds "
                       f"(needs more than {cfg.fold_majority:.0%})")
    if p_row >= cfg.alpha_paired:
        reasons.append(f"row-level paired test p = {p_row:.2g} >= {cfg.alpha_paired}")
    if gain < cfg.min_gain:
        reasons.append(f"pooled held-out gain {gain:.3f} < {cfg.min_gain}")
    if dbic > cfg.bic_threshold:
        reasons.append(f"BIC change {dbic:.1f} > {cfg.bic_threshold}")
    return dict(channels=chans, fold_gain=[None if not np.isfinite(v) else float(v) for v in d],
                informative=[bool(v) for v in inf], fold_consistency=frac, paired_p=p_row, gain=float(gain),
                gain_rmse=float(1.0 - e1p / e0p) if e0p > 0 else 0.0, heldout_before=e0p, heldout_after=e1p, delta_bic=float(dbic),
                accepted=not reasons, reasons=reasons)


def _param_ci(fit, cands):
    """95 % intervals from the Jacobian of the full-data fit (s^2 (J^T J)^-1)."""
    plist = [(c, p) for c in cands for p in c.params]
    out = []
    if fit.jac is None:
        return out
    J = np.asarray(fit.jac)
    dof = max(fit.m - J.shape[1], 1)
    s2 = 2.0 * fit.cost / dof
    cov = np.linalg.pinv(J.T @ J) * s2
    sd = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    for j, (c, p) in enumerate(plist):
        v = float(fit.x[j])
        out.append(dict(effect=c.key, name=p.name, value=v, unit=p.unit,
                        ci95=[float(max(p.lo, v - 1.96 * sd[j])), float(min(p.hi, v + 1.96 * sd[j]))]))
    return out


# ------------------------------------------------------------------ gap significance
def _basis(ops, rows):
    cols = []

    def var(x):
        x = x[rows]
        return np.ptp(x) > 1e-12 * (1 + np.abs(x).max())

    s = ops["slip"]
    t = np.tan(np.radians(ops["slip_angle_deg"]))
    L = ops["load_N"] / max(np.abs(ops["load_N"]).max(), 1.0)
    if var(s):
        cols += [s, np.abs(s), s * s, np.sign(s) * np.sqrt(np.abs(s))]
    if var(t):
        cols += [t, np.abs(t), t * t, np.sign(t) * np.sqrt(np.abs(t))]
    if var(L):
        cols += [L, L * L]
        if var(s):
            cols += [L * s, L * np.abs(s)]
        if var(t):
            cols += [L * t, L * np.abs(t)]
    q = ops["inflation_kPa"]
    if np.isfinite(q).all() and var(q):
        qn = q / q.max()
        cols += [qn] + ([qn * s] if var(s) else []) + ([qn * t] if var(t) else [])
    if var(ops["speed_mps"]):
        v = ops["speed_mps"]
        cols += [v, v * v]
    if var(ops["pass"]):
        p = ops["pass"]
        cols += [p, 1.0 / p]
    if not cols:
        return np.zeros((int(rows.sum()), 0))
    return np.stack([c[rows] for c in cols], axis=1)


def _rank(A):
    if A.shape[1] == 0:
        return 0
    s = np.linalg.svd(A, compute_uv=False)
    return int(np.sum(s > 1e-9 * s[0])) if s.size and s[0] > 0 else 0


def gap_test(prob, null_pred, cfg, min_structure=None):
    """Per-channel F-test of structure in the null residual (and chi-square with known noise).

    ``min_structure`` overrides ``cfg.min_structure`` (the remaining-gap test uses
    ``cfg.min_structure_remaining``).
    """
    min_structure = cfg.min_structure if min_structure is None else min_structure
    res = {}
    for c in prob.channels:
        m = prob.mask[c]
        r = ((prob.y[c] - null_pred[c]) / prob.scale[c])[m]
        n = r.size
        X = _basis(prob.camp.ops, m)
        Jc = (prob.jac[c] / prob.scale[c])[m] if prob.P else np.zeros((n, 0))
        base = np.column_stack([np.ones(n), Jc])
        full = np.column_stack([base, X]) if X.shape[1] else base
        rk0, rk1 = _rank(base), _rank(full)
        rss0 = float(r @ r)
        entry = dict(n=n, rss=rss0, testable=False, p_value=None, structure=None, chi2_p=None)
        if rk1 > rk0 and n - rk1 >= 3 and rss0 > 1e-20 * n:    # a numerically zero residual has no structure
            coef, *_ = np.linalg.lstsq(full, r, rcond=None)
            e = r - full @ coef
            rss1 = float(e @ e)
            k, dof = rk1 - rk0, n - rk1
            F = ((rss0 - rss1) / k) / max(rss1 / dof, 1e-300)
            entry.update(testable=True, p_value=float(stats.f.sf(F, k, dof)) if rss1 > 1e-28 else 0.0,
                         structure=float(1.0 - rss1 / rss0) if rss0 > 0 else 0.0)
        if cfg.noise_frac is not None:
            dof = max(n - prob.P, 1)
            chi2 = rss0 / cfg.noise_frac ** 2
            entry["chi2_p"] = float(stats.chi2.sf(chi2, dof))
        res[c] = entry
    nC = max(len(res), 1)
    sig_channels = []
    for c, e in res.items():
        f_sig = e["testable"] and e["p_value"] * nC < cfg.alpha_sig and e["structure"] >= min_structure
        x_sig = e["chi2_p"] is not None and e["chi2_p"] * nC < cfg.alpha_sig
        e["significant"] = bool(f_sig or x_sig)
        if e["significant"]:
            sig_channels.append(c)
    decidable = any(e["testable"] or e["chi2_p"] is not None for e in res.values())
    return dict(channels=res, significant=bool(sig_channels), significant_channels=sig_channels,
                decidable=decidable)


# ------------------------------------------------------------------ main entry
def diagnose(camp, base, config=None, progress=None, extra_candidates=(), reference=None):
    """Diagnose the gap between a campaign and a base model.

    Parameters
    ----------
    camp : Campaign
        Validated data (:func:`solver.gap.load_campaign`).
    base : base model
        :class:`~solver.gap.base.KimaBase`, :class:`~solver.gap.base.ClosedFormBase` or
        any object with the base-model interface.
    config : GapConfig, optional
    progress : callable, optional
        Called with a short text at each stage.
    extra_candidates : sequence of Candidate, optional
        Candidate instances offered besides the registry's (not registered; e.g. the
        measured-effect bound of :mod:`solver.gap.fe_made`). Default none: the
        diagnosis is the registry's alone.
    reference : dict, optional
        A differential null (:func:`solver.gap.control.diagnose_with_control`):
        ``{"at": nuisance log-scales held fixed, "offset": {channel: array (camp.n,)}}``;
        the null's prediction is the base at ``at`` plus ``offset`` (the control's
        measurement at each row's twin) and no nuisance is re-fitted. Candidates see the
        base at ``at`` without the offset. Default None: the ordinary null.

    Returns
    -------
    dict
        The analysis (see :func:`solver.gap.report.build_report` for the report form);
        includes arrays for plotting under ``"_arrays"``.
    """
    cfg = config or GapConfig()
    say = progress or (lambda s: None)
    channels = [c for c in camp.channels if camp.mask(c).sum() >= 1]
    ev = Evaluator(base, camp.ops)
    raw = ev()
    for c in channels:
        if not np.isfinite(raw[c]).all():
            raise KimaValueError(c, "base model returned non-finite values")
    nuis = [n for n in cfg.recalibrate if n in getattr(base, "nuisance", ())]
    if reference is not None:
        nuis = []
    n_obs = int(sum(camp.mask(c).sum() for c in channels))
    recal_note = ""
    if nuis and n_obs < 4 * len(nuis) + 4:
        recal_note = (f"re-calibration of {nuis} skipped: {n_obs} measured values are too few "
                      f"(need >= {4 * len(nuis) + 4})")
        nuis = []
    # ---- null: Gauss-Newton on the nuisance log-scales (all data), then linearise there
    at = dict(reference["at"]) if reference is not None else {}
    prob = None
    for _ in range(4):
        y0, jac = ev.linearise(nuis, at) if nuis else (ev(at), None)
        prob = _Problem(camp, y0, jac, nuis, channels)
        if not nuis:
            break
        ctx0 = _Ctx(camp, y0, base.soil_props(), ev, at)
        f = _fit(prob, [], ctx0, np.ones(camp.n, bool))
        step = f.x
        at = {n: float(np.clip(at.get(n, 0.0) + step[j], -1.5, 1.5)) for j, n in enumerate(nuis)}
        if np.max(np.abs(step)) < 0.01:
            y0, jac = ev.linearise(nuis, at)
            prob = _Problem(camp, y0, jac, nuis, channels)
            break
    ctx = _Ctx(camp, prob.y0, base.soil_props(), ev, at)
    if reference is not None:                  # the null is the control's measurement at the twin rows
        prob.y0 = {c: prob.y0[c] + np.asarray(reference["offset"][c], float) for c in channels}
        raw = dict(raw, **prob.y0)
    folds = make_folds(camp, cfg.max_folds)
    reg = registry()
    keys = list(reg)
    if cfg.candidates is not None:             # a family name selects all its forms
        keys = [k for k in reg if k in cfg.candidates or k.split(":")[0] in cfg.candidates]
    cands, not_ident = [], {}
    offered = [reg[k]() for k in keys] + list(extra_candidates)
    for cand in offered:
        k = cand.key
        why = cand.requirement(camp, base)
        if why is None and not any(c in channels for c in cand.channels):
            why = "acts on no measured channel"
        if why is None:
            why = cand.prepare(ctx)
        if why is None:
            cands.append(cand)
        else:
            not_ident[k] = (cand, why)
    say(f"null model ({len(folds)} folds)")
    n_tot = int(sum(prob.mask[c].sum() for c in channels))
    null = _evaluate(prob, [], ctx, folds, cfg)
    test = gap_test(prob, null.full.pred, cfg)
    cur = null
    selected = []
    results = {}
    remaining = list(cands)
    for rnd in range(cfg.max_effects):
        if not remaining or len(folds) < 2:
            break
        accepted = []
        for cand in remaining:
            say(f"round {rnd + 1}: {cand.key}")
            new = _evaluate(prob, cur.cands + [cand], ctx, folds, cfg)
            j = _judge(prob, cur, new, cand, folds, cfg, n_tot)
            j["round"] = rnd + 1
            j["model"] = new
            if not results.get(cand.key, {}).get("selected"):
                results[cand.key] = j
            if j["accepted"]:
                accepted.append((j["gain"], cand, j))
        if not accepted:
            break
        accepted.sort(key=lambda t: -t[0])
        _, best, jb = accepted[0]
        jb["selected"] = True
        results[best.key] = jb
        selected.append(best)
        cur = jb["model"]
        remaining = [c for c in remaining if c is not best and not (best.family and c.family == best.family)]
    remaining = gap_test(prob, cur.full.pred, cfg, cfg.min_structure_remaining) if selected else test
    return dict(config=cfg, base=base, camp=camp, prob=prob, ctx=ctx, raw=raw, at=at, folds=folds,
                remaining_test=remaining,
                null=null, final=cur, selected=selected, results=results, not_identifiable=not_ident,
                candidates=cands, gap_test=test, evaluator_calls=ev.calls, n_obs=n_tot, recal_note=recal_note)
