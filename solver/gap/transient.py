"""Time-series campaigns: the force build-up of a run, with a transient candidate.

Format: one CSV per run, the steady columns of :mod:`solver.gap.data` plus
``time_s`` (strictly increasing, >= 0 at the start of rolling).  The operating
columns (``load_N``, ``slip``, ``slip_angle_deg``, ``speed_mps``, ...) must be
constant within a run; the measured channels are time histories.

Base transient: the steady KIMA value approached over the travelled distance
x = v t as ``F(t) = g_c F_ss (1 - exp(-x / L0))`` with L0 the base contact
length (the soil under the contact is loaded and sheared over about one
contact length), and a level gain g_c per channel as nuisance (fitted with
every model).  This first-order law stands in for stepping the dynamic
``TireModel``.

Transient candidate ``soil_heterogeneity`` (seed ch. 6.4.2: gravel in the
test field makes the soil stiffer and the measured force build up faster
than the homogeneous model): L = kappa L0, kappa in [0.05, 1.5].
Terrain unevenness (the other explanation of ch. 6.4.2, oscillations) is
reported as a diagnostic only: the RMS of the residual in the steady phase
relative to the steady value and its dominant wavelength; a random surface
profile is not fitted.

Folds: leave-one-run-out.  Acceptance: as for steady campaigns (held-out
MSE gain >= 0.1 in >= 80 % of the runs, BIC).
"""

import json
import math
from pathlib import Path

import numpy as np
from scipy import optimize, stats

from ..errors import KimaFileError
from .data import load_campaign

__all__ = ["is_timeseries", "load_runs", "diagnose_transient", "write_transient_report", "synthetic_runs"]

_CONST = ("load_N", "slip", "slip_angle_deg", "speed_mps", "inflation_kPa", "pass", "towed")


def is_timeseries(path):
    """True if the CSV file's header has a ``time_s`` column."""
    try:
        with open(path, encoding="utf-8-sig") as fh:
            for line in fh:
                if line.strip() and not line.lstrip().startswith("#"):
                    return "time_s" in [c.strip() for c in line.split(",")]
    except (OSError, UnicodeDecodeError):  # not a readable text file: load_campaign says why
        return False
    return False


def load_runs(paths):
    """Read time-series runs (one CSV each); validates constant operating columns and time."""
    runs = []
    for p in paths:
        c = load_campaign(p, allow_time=True)
        if "time_s" not in c.ops:
            raise KimaFileError(f"{p}: missing column 'time_s' (all runs of a transient campaign need it)")
        t = c.ops["time_s"]
        bad = np.flatnonzero(np.diff(t) <= 0)
        if bad.size:
            raise KimaFileError(f"{p}: data row {bad[0] + 2}, column 'time_s': time must increase strictly")
        if t[0] < 0:
            raise KimaFileError(f"{p}: data row 1, column 'time_s': must be >= 0")
        for k in _CONST:
            v = c.ops[k]
            if np.isfinite(v).all() and np.ptp(v) > 1e-9 * max(1.0, np.abs(v).max()):
                row = int(np.flatnonzero(np.abs(v - v[0]) > 1e-9 * max(1.0, abs(v[0])))[0]) + 1
                raise KimaFileError(f"{p}: data row {row}, column {k!r}: must be constant within a run")
        if c.n < 8:
            raise KimaFileError(f"{p}: a run needs >= 8 samples, got {c.n}")
        runs.append(c)
    return runs


def _steady(runs, base):
    from .data import combine

    first = combine([r.subset(np.array([0])) for r in runs]) if len(runs) > 1 else runs[0].subset(np.array([0]))
    return base.evaluate(first.ops)


class _TProblem:
    def __init__(self, runs, base):
        self.runs = runs
        ss = _steady(runs, base)
        self.channels = [c for c in runs[0].channels if all(c in r.meas for r in runs)]
        self.L0 = ss["contact_length_m"]
        self.ss = {c: ss[c] for c in self.channels}
        self.x = [r.ops["speed_mps"] * r.ops["time_s"] for r in runs]
        allm = {c: np.concatenate([r.meas[c] for r in runs]) for c in self.channels}
        self.scale = {c: float(np.sqrt(np.mean(allm[c] ** 2))) or 1.0 for c in self.channels}

    def predict(self, j, kappa, gains):
        x, L = self.x[j], max(kappa, 1e-6) * self.L0[j]
        shape = 1.0 - np.exp(-x / L)
        return {c: gains[k] * self.ss[c][j] * shape for k, c in enumerate(self.channels)}

    def resid(self, runs_idx, kappa, gains):
        out = []
        for j in runs_idx:
            p = self.predict(j, kappa, gains)
            out += [(p[c] - self.runs[j].meas[c]) / self.scale[c] for c in self.channels]
        return np.concatenate(out)

    def fit(self, runs_idx, free_kappa):
        C = len(self.channels)
        if free_kappa:
            x0, lo, hi = np.r_[0.5, np.ones(C)], np.r_[0.05, np.full(C, 0.2)], np.r_[1.5, np.full(C, 5.0)]
            best = None
            for k0 in (0.3, 1.0):
                x0[0] = k0
                res = optimize.least_squares(lambda p: self.resid(runs_idx, p[0], p[1:]), x0, bounds=(lo, hi))
                if best is None or res.cost < best.cost:
                    best = res
            return best.x[0], best.x[1:], best
        res = optimize.least_squares(lambda p: self.resid(runs_idx, 1.0, p), np.ones(C),
                                     bounds=(np.full(C, 0.2), np.full(C, 5.0)))
        return 1.0, res.x, res


def diagnose_transient(runs, base, min_gain=0.1, fold_consistency=0.8, bic_threshold=-10.0, alpha_sig=1e-3):
    """Diagnose the build-up of time-series runs (see the module docstring).

    Parameters
    ----------
    runs : list of Campaign
        From :func:`load_runs`.
    base : base model
        Gives the steady values and contact lengths.

    Returns
    -------
    dict
        Analysis with ``report`` (the JSON-ready dict) and arrays for plots.
    """
    prob = _TProblem(runs, base)
    R = len(runs)
    idx = list(range(R))
    k0, g0, r0 = prob.fit(idx, False)
    k1, g1, r1 = prob.fit(idx, True)
    # identifiability: build-up sampled (>= 5 samples at x < 2 L0 in some run)
    ident = any(np.count_nonzero(prob.x[j] < 2 * prob.L0[j]) >= 5 for j in idx)
    why = None if ident else "needs >= 5 samples within the first 2 contact lengths of travel in a run"
    if R < 2:
        why = (why + "; " if why else "") + "needs >= 2 runs (leave-one-run-out)"
    fold_gain, e0s, e1s = [], [], []
    if why is None:
        for j in idx:
            tr = [i for i in idx if i != j]
            _, ga, _ = prob.fit(tr, False)
            kb, gb, _ = prob.fit(tr, True)
            e0 = prob.resid([j], 1.0, ga)
            e1 = prob.resid([j], kb, gb)
            e0s.append(float(e0 @ e0)), e1s.append(float(e1 @ e1))
            fold_gain.append(1.0 - e1s[-1] / e0s[-1] if e0s[-1] > 0 else 0.0)
    n = r0.fun.size
    rss0, rss1 = float(r0.fun @ r0.fun), float(r1.fun @ r1.fun)
    dbic = n * math.log(max(rss1, 1e-300) / max(rss0, 1e-300)) + math.log(n)
    gain = 1.0 - sum(e1s) / sum(e0s) if e0s and sum(e0s) > 0 else 0.0
    frac = float(np.mean(np.array(fold_gain) > 0)) if fold_gain else 0.0
    reasons = []
    if why:
        reasons.append(why)
    else:
        if frac < fold_consistency:
            reasons.append(f"improves {frac:.0%} of held-out runs")
        if gain < min_gain:
            reasons.append(f"held-out gain {gain:.3f} < {min_gain}")
        if dbic > bic_threshold:
            reasons.append(f"BIC change {dbic:.1f} > {bic_threshold}")
    accepted = not reasons
    # gap test: structure of the null residual in the build-up (basis exp(-x/(c L0)), x/L0)
    resid0 = []
    X = []
    for j in idx:
        p = prob.predict(j, 1.0, g0)
        u = prob.x[j] / prob.L0[j]
        for c in prob.channels:
            resid0.append((prob.runs[j].meas[c] - p[c]) / prob.scale[c])
            X.append(np.stack([np.exp(-u / 0.1), np.exp(-u / 0.3), np.exp(-u / 3.0), np.ones_like(u)], 1))
    r = np.concatenate(resid0)
    X = np.concatenate(X)
    coef, *_ = np.linalg.lstsq(X, r, rcond=None)
    e = r - X @ coef
    rs0, rs1 = float(r @ r), float(e @ e)
    kdf, ddf = X.shape[1], r.size - X.shape[1]
    F = ((rs0 - rs1) / kdf) / max(rs1 / ddf, 1e-300)
    p_value = float(stats.f.sf(F, kdf, ddf))
    structure = 1.0 - rs1 / rs0 if rs0 > 0 else 0.0
    significant = p_value < alpha_sig and structure >= 0.1
    status = "explained" if accepted else ("unexplained" if significant else "no_gap")
    # oscillation diagnostic (steady phase x > 3 L)
    osc = []
    for j in idx:
        L = (k1 if accepted else 1.0) * prob.L0[j]
        p = prob.predict(j, k1 if accepted else 1.0, g1 if accepted else g0)
        m = prob.x[j] > 3 * L
        for c in prob.channels:
            if m.sum() >= 8:
                res = prob.runs[j].meas[c][m] - p[c][m]
                ss = abs(prob.ss[c][j]) or 1.0
                spec = np.abs(np.fft.rfft(res - res.mean()))
                dx = float(np.mean(np.diff(prob.x[j][m])))
                freqs = np.fft.rfftfreq(res.size, dx)
                kmax = int(np.argmax(spec[1:]) + 1) if spec.size > 1 else 0
                osc.append(dict(run=j, channel=c, rms_rel=float(np.std(res) / ss),
                                wavelength_m=float(1.0 / freqs[kmax]) if kmax and freqs[kmax] > 0 else None))
    before = math.sqrt(sum(e0s) / max(sum(prob.runs[j].n for j in idx) * len(prob.channels), 1)) if e0s else None
    after = math.sqrt(sum(e1s) / max(sum(prob.runs[j].n for j in idx) * len(prob.channels), 1)) if e1s else None
    cov = None
    try:
        J = r1.jac
        s2 = 2 * r1.cost / max(r1.fun.size - J.shape[1], 1)
        cov = np.linalg.pinv(J.T @ J) * s2
    except Exception:  # pragma: no cover
        cov = None
    sd = float(math.sqrt(max(cov[0, 0], 0.0))) if cov is not None else float("nan")
    effect = dict(name="soil_heterogeneity", form="build_up_rate", channels=prob.channels, identifiable=why is None,
                  params={"kappa": float(k1)}, params_ci95={"kappa": [float(max(0.05, k1 - 1.96 * sd)),
                                                                       float(min(1.5, k1 + 1.96 * sd))]},
                  units={"kappa": "-"}, heldout_nrmse_after={"all": after}, shrink=float(gain),
                  fold_gain=fold_gain, delta_bic=float(dbic), accepted=accepted, selected=accepted,
                  status=("selected" if accepted else (f"not identifiable from this data: {why}" if why else "rejected")),
                  reasons=reasons)
    rep = {
        "tool": "kima gap (transient)", "sources": [r.sources[0] for r in runs], "n_runs": R,
        "channels": prob.channels, "base": {"name": base.name, "build_up_length_m": prob.L0.tolist()},
        "baseline": {"heldout_nrmse": {"all": before}, "level_gain": dict(zip(prob.channels, g0.tolist()))},
        "gap_test": {"p_value": p_value, "structure": structure, "significant": bool(significant)},
        "gap_map": [{"channel": c, "regime": {"phase": ph},
                     **_phase_stats(prob, g0, c, ph)} for c in prob.channels for ph in ("build_up", "steady")],
        "effects": [effect],
        "oscillation": osc,
        "verdict": {"effect": "soil_heterogeneity" if accepted else None, "effects": ["soil_heterogeneity"] if accepted else [],
                    "shrink": float(gain) if accepted else 0.0, "status": status},
    }
    return dict(report=rep, prob=prob, g0=g0, g1=g1, k1=k1, accepted=accepted)


def _phase_stats(prob, g0, c, phase):
    rs = []
    for j in range(len(prob.runs)):
        u = prob.x[j] / prob.L0[j]
        m = u < 3 if phase == "build_up" else u >= 3
        p = prob.predict(j, 1.0, g0)[c]
        rs.append((prob.runs[j].meas[c] - p)[m])
    r = np.concatenate(rs) / prob.scale[c]
    if r.size == 0:
        return dict(n=0, bias=None, nrmse=None)
    return dict(n=int(r.size), bias=float(r.mean()), nrmse=float(np.sqrt(np.mean(r * r))))


def write_transient_report(an, out, plots=True):
    """Write ``report.json``, ``report.md`` and ``timeseries.png`` of a transient analysis."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    rep = an["report"]
    (out / "report.json").write_text(json.dumps(rep, indent=1))
    v, e = rep["verdict"], rep["effects"][0]
    md = [f"# Transient gap diagnosis ({rep['n_runs']} runs)", "", f"**Verdict: `{v['status']}`**", "",
          f"soil_heterogeneity: {e['status']}; kappa = {e['params']['kappa']:.3f} "
          f"[{e['params_ci95']['kappa'][0]:.3f}, {e['params_ci95']['kappa'][1]:.3f}] (build-up length / base length); "
          f"held-out gain {e['shrink']:.3f}; dBIC {e['delta_bic']:.1f}", "",
          f"gap test: p = {rep['gap_test']['p_value']:.2g}, structure {rep['gap_test']['structure']:.2f}", ""]
    if rep["oscillation"]:
        md.append("Steady-phase oscillation (terrain unevenness diagnostic, not fitted):")
        for o in rep["oscillation"]:
            wl = "-" if o["wavelength_m"] is None else f"{o['wavelength_m']:.2f} m"
            md.append(f"- run {o['run']} {o['channel']}: RMS {o['rms_rel']:.3f} of steady value, wavelength {wl}")
    (out / "report.md").write_text("\n".join(md) + "\n")
    if plots:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        prob = an["prob"]
        R, C = len(prob.runs), len(prob.channels)
        fig, axs = plt.subplots(C, R, figsize=(3.2 * R, 2.6 * C), squeeze=False)
        for j in range(R):
            t = prob.runs[j].ops["time_s"]
            p0 = prob.predict(j, 1.0, an["g0"])
            p1 = prob.predict(j, an["k1"], an["g1"])
            for i, c in enumerate(prob.channels):
                ax = axs[i][j]
                ax.plot(t, prob.runs[j].meas[c], ".", ms=2, color="0.5", label="measured")
                ax.plot(t, p0[c], "-", color="C0", label="base build-up")
                ax.plot(t, p1[c], "--", color="C3", label="soil_heterogeneity fit")
                ax.set_xlabel("time_s")
                ax.set_ylabel(c)
        axs[0][0].legend(fontsize=7)
        fig.tight_layout()
        fig.savefig(out / "timeseries.png", dpi=80)
        plt.close(fig)
    return rep


def synthetic_runs(base, kappa_true=0.4, noise=0.03, osc=0.03, seed=0, loads=(20e3, 30e3, 40e3), out=None):
    """Synthetic towed-wheel runs: build-up length kappa_true L0, oscillation and noise.

    Parameters
    ----------
    base : base model
    kappa_true : float
        True build-up length relative to the base's (1: no effect).
    noise, osc : float
        White noise and sinusoidal unevenness amplitude, fractions of the steady value.
    seed : int
    loads : tuple of float
        Wheel load of each run [N].
    out : str or Path, optional
        If given, write ``run_<k>.csv`` files there and return their paths.

    Returns
    -------
    list of Campaign or list of Path
    """
    from .data import Campaign

    rng = np.random.default_rng(seed)
    runs, paths = [], []
    for k, load in enumerate(loads):
        v = 0.25
        t = np.arange(0.0, 12.0, 0.05)
        n = t.size
        ops = {"load_N": np.full(n, load), "slip": np.full(n, 0.05), "slip_angle_deg": np.zeros(n),
               "inflation_kPa": np.full(n, np.nan), "speed_mps": np.full(n, v), "pass": np.ones(n),
               "towed": np.zeros(n), "time_s": t}
        ss = base.evaluate({kk: vv[:1] for kk, vv in ops.items()})
        L = kappa_true * ss["contact_length_m"][0]
        x = v * t
        meas = {}
        for c in ("Fx_N", "sinkage_m"):
            F = ss[c][0]
            wl = rng.uniform(0.3, 0.8)
            meas[c] = F * (1 - np.exp(-x / L)) * (1 + osc * np.sin(2 * np.pi * x / wl + rng.uniform(0, 6.3))) \
                + rng.normal(0, noise * abs(F), n)
        camp = Campaign(ops, np.array([f"run{k}"] * n), meas, {"speed_mps", "group"}, [f"synthetic_run_{k}"])
        runs.append(camp)
        if out is not None:
            out = Path(out)
            out.mkdir(parents=True, exist_ok=True)
            p = out / f"run_{k}.csv"
            cols = ["time_s", "load_N", "slip", "slip_angle_deg", "speed_mps", "Fx_N", "sinkage_m"]
            with open(p, "w") as fh:
                fh.write(f"# synthetic towed-wheel run (kima gap transient format), kappa_true={kappa_true}\n")
                fh.write(",".join(cols) + "\n")
                for r in range(n):
                    fh.write(",".join(repr(float((ops | meas)[c][r])) for c in cols) + "\n")
            paths.append(p)
    return paths if out is not None else runs
