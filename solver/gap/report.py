"""Report of a gap diagnosis: ``report.json`` (keys of docs/design.md §8), ``report.md`` and PNG plots."""

import json
import math
import textwrap
from pathlib import Path

import numpy as np

from .._version import __version__
from .data import OPERATING_VARIABLES
from .regimes import dependence, gap_map

__all__ = ["build_report", "write_report", "verdict_of", "STATUSES", "exit_text"]


def _f(x):
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def _nrmse(prob, pred, chans, rows=None):
    out = {}
    for c in chans:
        m = prob.mask[c] if rows is None else prob.mask[c] & rows
        r = ((pred[c] - prob.y[c]) / prob.scale[c])[m]
        out[c] = _f(np.sqrt(np.mean(r * r))) if r.size else None
    return out


def _heldout(prob, ev):
    from .diagnose import _pooled

    return {c: _f(_pooled(ev.folds_sse, [c])) for c in prob.channels}


#: Verdict statuses: effects selected and no significant gap left (``explained``), effects
#: selected but a significant gap left (``partly_explained``), a significant gap no candidate
#: explains (``unexplained``), no significant gap (``no_gap``).
STATUSES = ("explained", "partly_explained", "unexplained", "no_gap")


def verdict_of(an):
    """The verdict dict of an analysis (see docs/design.md §8 and :data:`STATUSES`)."""
    from .diagnose import _pooled

    prob, sel = an["prob"], an["selected"]
    test = an["gap_test"]

    before = _heldout(prob, an["null"])
    after = _heldout(prob, an["final"])
    v = dict(effect=None, form=None, effects=[], shrink=0.0, status="no_gap",
             decidable=bool(test["decidable"]), gap_significant=bool(test["significant"]),
             significant_channels=list(test["significant_channels"]),
             heldout_nrmse_before=before, heldout_nrmse_after=after, note="")
    if sel:
        chans = sorted({c for s in sel for c in an["results"][s.key]["channels"]})
        e0, e1 = _pooled(an["null"].folds_sse, chans), _pooled(an["final"].folds_sse, chans)
        v.update(status="explained", effect=sel[0].name, form=sel[0].form or None,
                 effects=[s.name for s in sel], forms=[s.form or None for s in sel],
                 shrink=_f(1.0 - (e1 / e0) ** 2) if e0 > 0 else 0.0,
                 shrink_rmse=_f(1.0 - e1 / e0) if e0 > 0 else 0.0, channels=chans)
        rest = an.get("remaining_test") or test
        v["remaining_gap_significant"] = bool(rest["significant"])
        v["remaining_significant_channels"] = list(rest["significant_channels"])
        if rest["significant"]:
            v["status"] = "partly_explained"
            v["note"] = ("partly explained: a significant gap remains on "
                         f"{', '.join(rest['significant_channels'])} after the selected effect(s)")
        if not test["significant"]:
            v["note"] = ("a candidate passed the held-out and BIC tests although the generic gap test "
                         "was not significant")
    elif test["significant"]:
        v["status"] = "unexplained"
        v["note"] = "a significant gap that no identifiable candidate explains"
    elif not test["decidable"]:
        raw = an["raw_nrmse"]
        big = [c for c, x in raw.items() if x is not None and x > 0.1]
        v["status"] = "unexplained" if big else "no_gap"
        v["note"] = ("too few points to test the gap statistically (give --noise-frac); "
                     + (f"raw NRMSE > 0.1 on {big}" if big else "raw NRMSE <= 0.1 on all channels"))
    return v


def exit_text(v):
    """One-line verdict text of ``kima gap`` (the verdict dict of a report)."""
    msg = f"verdict: {v['status']}"
    if v.get("effect"):
        msg += f" ({', '.join(v.get('effects') or [v['effect']])}; held-out shrink {v['shrink']:.2f})"
    if v["status"] == "partly_explained":
        msg += f"; a significant gap remains on {', '.join(v.get('remaining_significant_channels', []))}"
    return msg


def build_report(an):
    """JSON-serialisable report dict of an analysis from :func:`solver.gap.diagnose`."""
    prob, camp, cfg = an["prob"], an["camp"], an["config"]
    chans = prob.channels
    raw = an["raw"]
    an["raw_nrmse"] = _nrmse(prob, raw, chans)
    null_full = an["null"].full.pred
    resid_raw = {c: camp.meas[c] - raw[c] for c in chans}
    resid_null = {c: camp.meas[c] - null_full[c] for c in chans}
    effects = []
    for cand in an["candidates"]:
        j = an["results"].get(cand.key)
        if j is None:
            effects.append(dict(name=cand.name, form=cand.form or None, key=cand.key, channels=list(cand.channels),
                                identifiable=True, accepted=False, selected=False, params={},
                                status="not evaluated (fewer than 2 folds)", heldout_nrmse_after={}, shrink=0.0,
                                params_ci95={}, units={}, fold_consistency=None, paired_p=None, delta_bic=None,
                                reasons=["fewer than 2 folds"]))
            continue
        model = j["model"]
        ci = [p for p in _ci(model, cand)]
        effects.append(dict(
            name=cand.name, form=cand.form or None, key=cand.key, channels=j["channels"], identifiable=True,
            params={p["name"]: p["value"] for p in ci},
            params_ci95={p["name"]: p["ci95"] for p in ci}, units={p["name"]: p["unit"] for p in ci},
            heldout_nrmse_after=_heldout(prob, model), shrink=_f(j["gain"]), shrink_rmse=_f(j["gain_rmse"]),
            accepted=bool(j["accepted"]), selected=bool(j.get("selected", False)), round=j["round"],
            fold_gain=j["fold_gain"], fold_informative=j["informative"],
            fold_consistency=_f(j["fold_consistency"]), paired_p=_f(j["paired_p"]), delta_bic=_f(j["delta_bic"]),
            status="selected" if j.get("selected") else ("accepted" if j["accepted"] else "rejected"),
            reasons=j["reasons"]))
    for key, (cand, why) in an["not_identifiable"].items():
        effects.append(dict(name=cand.name, form=cand.form or None, key=key, channels=list(cand.channels),
                            identifiable=False, accepted=False, selected=False, params={},
                            heldout_nrmse_after={}, shrink=None,
                            status=f"not identifiable from this data: {why}", reasons=[why]))
    verdict = verdict_of(an)
    rep = {
        "tool": "kima gap", "version": __version__, "sources": camp.sources, "n_points": camp.n,
        "channels": chans, "channel_scale": {c: prob.scale[c] for c in chans},
        "base": {"name": an["base"].name, "recalibrate": list(an["prob"].nuis), "recalibration_note": an["recal_note"],
                 "recalibrated_scales": {k: math.exp(v) for k, v in an["at"].items()},
                 "evaluations": an["evaluator_calls"]},
        "folds": [{"name": n, "n_test": int(m.sum())} for n, m in an["folds"]],
        "baseline": {"heldout_nrmse": _heldout(prob, an["null"]), "raw_nrmse": an["raw_nrmse"],
                     "recalibrated_nrmse": _nrmse(prob, null_full, chans)},
        "gap_test": an["gap_test"],
        "gap_map": gap_map(camp, raw, prob.scale, null_full),
        "dependence": {"raw": dependence(camp, resid_raw, prob.scale),
                       "recalibrated": dependence(camp, resid_null, prob.scale)},
        "effects": effects,
        "verdict": verdict,
        "settings": {k: (list(v) if isinstance(v, tuple) else v) for k, v in cfg.__dict__.items()},
    }
    if an.get("control"):
        ctl = an["control"]
        rc = build_report(ctl["analysis"])
        rep["control"] = {
            "sources": rc["sources"], "n_points": rc["n_points"], "verdict": rc["verdict"],
            "named": ctl["named"], "params": ctl["params"], "shared": ctl["shared"],
            "recalibrated_scales": rc["base"]["recalibrated_scales"],
            "rule": "null = the control's measurement at each row's twin (its model: base at its re-calibration + "
                    "its named effects at their control-fitted parameters, held fixed, + its residual); "
                    "no nuisance re-fitted on the effect campaign",
            "effects": [{k: e.get(k) for k in ("key", "status", "params", "shrink", "paired_p", "delta_bic")}
                        for e in rc["effects"] if e["identifiable"]]}
        rep["base"]["recalibrated_scales"] = rc["base"]["recalibrated_scales"]
    return rep


def _ci(model, cand):
    from .diagnose import _param_ci

    return [p for p in _param_ci(model.full, model.cands) if p["effect"] == cand.key]


# ------------------------------------------------------------------ writing
def _md(rep):
    v = rep["verdict"]
    L = [f"# Gap diagnosis: {', '.join(Path(s).name for s in rep['sources'])}", ""]
    head = f"**Verdict: `{v['status']}`**" + (" (a significant gap remains)" if v["status"] == "partly_explained" else "")
    if v["effect"]:
        head += f" — effect `{v['effect']}`" + (f" ({v['form']})" if v.get("form") else "")
        if len(v.get("effects", [])) > 1:
            head += f" (effects in selection order: {', '.join(v['effects'])})"
        head += f", held-out shrink {v['shrink']:.2f} (MSE; {v.get('shrink_rmse') or 0:.2f} in RMSE)"
    L.append(head)
    if v.get("note"):
        L += ["", f"Note: {v['note']}"]
    if rep.get("control"):
        ct = rep["control"]
        named = ", ".join(f"`{k}` ({'; '.join(f'{n} = {x:.4g}' for n, x in ct['params'].get(k, {}).items())})"
                          for k in ct["named"]) or "nothing"
        L += ["", f"Control-aware: control {', '.join(Path(s).name for s in ct['sources'])} "
              f"(verdict `{ct['verdict']['status']}`) names {named}; {ct['rule']}."]
        if ct["shared"]:
            L.append(f"Also named on the control (a shared effect whose size differs here, not the withheld "
                     f"cause): {', '.join(ct['shared'])}.")
    L += ["", f"{rep['n_points']} operating points, channels {', '.join(rep['channels'])}; base `{rep['base']['name']}`; "
          f"re-calibrated nuisance: {rep['base']['recalibrated_scales'] or 'none'}.", "",
          "## Baseline error (NRMSE, normalised by the channel's RMS)", "",
          "| channel | raw base | re-calibrated (in-sample) | held-out null | held-out final |", "|---|---|---|---|---|"]
    b = rep["baseline"]
    for c in rep["channels"]:
        L.append(f"| {c} | {_s(b['raw_nrmse'][c])} | {_s(b['recalibrated_nrmse'][c])} | {_s(b['heldout_nrmse'][c])} | "
                 f"{_s(v['heldout_nrmse_after'].get(c))} |")
    L += ["", "## Gap test (structure of the null residual)", "", "| channel | n | F-test p | structure | chi2 p | significant |",
          "|---|---|---|---|---|---|"]
    for c, e in rep["gap_test"]["channels"].items():
        L.append(f"| {c} | {e['n']} | {_s(e['p_value'], '.2g')} | {_s(e['structure'])} | {_s(e['chi2_p'], '.2g')} | "
                 f"{e['significant']} |")
    L += ["", "## Where: variables the residual depends on (raw base, adjusted eta^2)", ""]
    for c, rows in rep["dependence"]["raw"].items():
        L.append(f"- {c}: " + ", ".join(f"{r['variable']} ({r['eta2_adj']:.2f})" for r in rows[:4]))
    worst = sorted(rep["gap_map"], key=lambda e: -e["nrmse"])[:8]
    L += ["", "Largest regime cells (raw base):", "", "| channel | regime | n | bias | NRMSE | R^2 |", "|---|---|---|---|---|---|"]
    for e in worst:
        (var, (lo, hi)), = e["regime"].items()
        L.append(f"| {e['channel']} | {var} in [{lo:g}, {hi:g}] | {e['n']} | {e['bias']:+.3f} | {e['nrmse']:.3f} | {_s(e['r2'])} |")
    L += ["", "## Which: candidate effects", "",
          "| effect | status | held-out gain | folds improved | paired p | dBIC | parameters (95 % CI) |",
          "|---|---|---|---|---|---|---|"]
    for e in rep["effects"]:
        name = e["name"] + (f" ({e['form']})" if e.get("form") else "")
        if not e["identifiable"]:
            L.append(f"| {name} | {e['status']} | | | | | |")
            continue
        ps = "; ".join(f"{k} = {val:.4g} [{e['params_ci95'][k][0]:.3g}, {e['params_ci95'][k][1]:.3g}] {e['units'][k]}"
                       for k, val in e["params"].items())
        st = e["status"] + ("" if not e["reasons"] else ": " + "; ".join(e["reasons"]))
        L.append(f"| {name} | {st} | {_s(e['shrink'])} | {_s(e['fold_consistency'])} | {_s(e.get('paired_p'), '.2g')} | "
                 f"{_s(e['delta_bic'], '.1f')} | {ps} |")
    L += ["", "Folds: " + "; ".join(f"{f['name']} ({f['n_test']} rows)" for f in rep["folds"]), "",
          "Plots: `gap_heatmap_<channel>.png`, `parity.png`, `candidates.png`, `residuals.png`.", ""]
    return "\n".join(L)


def _s(x, fmt=".3f"):
    return "–" if x is None else format(x, fmt)


def write_report(an, out, plots=True):
    """Write ``report.json``, ``report.md`` and the PNG plots of an analysis into ``out``.

    Returns
    -------
    dict
        The report.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    rep = build_report(an)
    (out / "report.json").write_text(json.dumps(rep, indent=1, default=_json_default))
    (out / "report.md").write_text(_md(rep))
    if plots:
        _plots(an, rep, out)
    return rep


def _json_default(o):
    if isinstance(o, (np.floating,)):
        return float(o)
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (np.bool_,)):
        return bool(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)


def _plots(an, rep, out):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    prob, camp = an["prob"], an["camp"]
    chans = prob.channels
    raw, final = an["raw"], an["final"].full.pred
    # heatmap per channel
    for c in chans:
        cells = [e for e in rep["gap_map"] if e["channel"] == c]
        vars_ = [v for v in OPERATING_VARIABLES if any(v in e["regime"] for e in cells)]
        ncol = max([sum(1 for e in cells if v in e["regime"]) for v in vars_] + [1])
        M = np.full((len(vars_), ncol), np.nan)
        fig, ax = plt.subplots(figsize=(1.6 * ncol + 2, 0.7 * len(vars_) + 1.5))
        for i, v in enumerate(vars_):
            for j, e in enumerate([e for e in cells if v in e["regime"]]):
                M[i, j] = e["nrmse"]
        vmax = float(np.nanmax(M)) if np.isfinite(M).any() else 1.0
        cmap = plt.get_cmap("magma_r")
        for i, v in enumerate(vars_):
            for j, e in enumerate([e for e in cells if v in e["regime"]]):
                lo, hi = e["regime"][v]
                ax.text(j, i, f"[{lo:g},{hi:g}]\n{e['nrmse']:.2f} ({e['bias']:+.2f})", ha="center", va="center",
                        fontsize=7, color=_text_colour(cmap(e["nrmse"] / max(vmax, 1e-12))))
        im = ax.imshow(M, cmap=cmap, aspect="auto", vmin=0, vmax=max(vmax, 1e-12))
        ax.set_yticks(range(len(vars_)), vars_)
        ax.set_xticks([])
        ax.set_title(f"{c}: NRMSE (bias) of the " + ("control's model" if an.get("control") else "base model")
                     + " by regime")
        fig.colorbar(im, ax=ax, label="NRMSE")
        fig.tight_layout()
        fig.savefig(out / f"gap_heatmap_{c}.png", dpi=90)
        plt.close(fig)
    # parity
    fig, axs = plt.subplots(1, len(chans), figsize=(4 * len(chans), 4), squeeze=False)
    for ax, c in zip(axs[0], chans):
        m = prob.mask[c]
        y = prob.y[c][m]
        ax.plot(y, raw[c][m], "o", ms=3, color="0.6",
                label="control at the twin (before)" if an.get("control") else "base (before)")
        ax.plot(y, final[c][m], ".", ms=4, color="C3", label="null + effects (after)")
        lim = [min(y.min(), raw[c][m].min()), max(y.max(), raw[c][m].max())]
        ax.plot(lim, lim, "k-", lw=0.8)
        ax.set_xlabel(f"measured {c}")
        ax.set_ylabel(f"model {c}")
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "parity.png", dpi=90)
    plt.close(fig)
    # candidates
    eff = [e for e in rep["effects"] if e["identifiable"] and e.get("fold_gain")]
    if not eff:
        _no_candidate_plot(plt, rep, out / "candidates.png")
    else:
        _candidate_plot(plt, eff, out / "candidates.png")
    _residual_plot(plt, an, out)


def _text_colour(rgba):
    """White text on dark cells, black on light ones (relative luminance of the cell colour)."""
    r, g, b = rgba[:3]
    return "white" if 0.2126 * r + 0.7152 * g + 0.0722 * b < 0.45 else "black"


def _no_candidate_plot(plt, rep, path):
    """``candidates.png`` when no candidate could be judged: say so and why."""
    why = [f"{e['key']}: {e['status']}" for e in rep["effects"] if not e["identifiable"]]
    fig, ax = plt.subplots(figsize=(9, 0.22 * len(why) + 0.8))
    ax.axis("off")
    ax.set_title("candidates: none identifiable from this data", fontsize=10)
    txt = "\n".join(textwrap.shorten(w, 120) for w in why) or "no candidate registered"
    ax.text(0.0, 1.0, txt, va="top", ha="left", fontsize=7.5, family="monospace", transform=ax.transAxes)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def _candidate_plot(plt, eff, path):
    fig, ax = plt.subplots(figsize=(max(6, 1.2 * len(eff) + 2), 4.4))
    for j, e in enumerate(eff):
        g = np.array([x for x, i in zip(e["fold_gain"], e["fold_informative"]) if i and x is not None])
        mean = g.mean() if g.size else 0.0
        err = [[mean - g.min()], [g.max() - mean]] if g.size else [[0], [0]]
        ax.bar(j, mean, color="C2" if e["selected"] else ("C0" if e["accepted"] else "0.7"))
        ax.errorbar(j, mean, yerr=err, color="k", capsize=4)
        ax.plot(j, e["shrink"] or 0.0, "kD", ms=5)
    ax.axhline(0, color="k", lw=0.8)
    ax.set_xticks(range(len(eff)), [e["key"] for e in eff], rotation=30, ha="right", fontsize=8)
    ax.set_ylabel("held-out MSE gain")
    ax.set_title("candidates: bar = mean over informative folds, whiskers = fold range, diamond = pooled\n"
                 "green: selected, blue: accepted, grey: rejected", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def _residual_plot(plt, an, out):
    """``residuals.png``: residual vs every varying operating variable, before and after."""
    prob, camp = an["prob"], an["camp"]
    chans = prob.channels
    raw, final = an["raw"], an["final"].full.pred
    vars_ = [v for v in OPERATING_VARIABLES if np.isfinite(camp.ops[v]).all() and camp.varying(v)]
    fig, axs = plt.subplots(len(chans), max(len(vars_), 1), figsize=(3 * max(len(vars_), 1), 2.4 * len(chans)),
                            squeeze=False)
    for i, c in enumerate(chans):
        m = prob.mask[c]
        for j, v in enumerate(vars_):
            ax = axs[i][j]
            x = camp.ops[v][m]
            ax.plot(x, (prob.y[c] - raw[c])[m] / prob.scale[c], "o", ms=3, color="0.6", label="base")
            ax.plot(x, (prob.y[c] - final[c])[m] / prob.scale[c], ".", ms=4, color="C3", label="after")
            ax.axhline(0, color="k", lw=0.6)
            if i == len(chans) - 1:
                ax.set_xlabel(v)
            if j == 0:
                ax.set_ylabel(f"{c} resid / scale")
    if vars_:
        axs[0][0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "residuals.png", dpi=80)
    plt.close(fig)
