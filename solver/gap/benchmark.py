"""Synthetic identification benchmark of the gap diagnosis (``kima gap-benchmark``).

Synthetic truth = the base model with perturbed soil parameters (every nuisance
group scaled by a factor in [0.92, 1.08]) + one injected effect whose
functional form differs from the candidate's + Gaussian noise of 3-5 % of each
channel's RMS.  The model is the unperturbed base without the effect.

Truth forms (candidate forms in parentheses):

================  =========================================================  =====================================
effect            injected truth                                             candidate
================  =========================================================  =====================================
lateral_bulld.    dFy = -sgn(a) a Fz sin|a|^1.5 sqrt(z / z_med)              A Fz tan|a|^n; sidewall wedge
tread_lugs        dFx = sgn(i) a Fz (1 - exp(-(|i|/0.15)^1.5)), dMy = -R dFx  kappa H (1 - exp(-|i| l / K_l))
slip_sinkage      z (1 + a tanh(|i| / 0.3))                                  z (1 + |i|)^s
multi_pass        a x (rut memory run with k_u / 2, f = 0.7, strength x 1.15)  rut memory: f, strength 1 + g
soil_damping      base with damping at the warped speed v0 (v / v0)^0.6       base with damping (linear rate)
out of library    dFy = a Fz (even in a, ply-steer-like) or dMy = -a r Fz       (none)
out of lib., hard dFx = -a sqrt(max(-i, 0)) Fz sqrt(Fz / Fz_med) (braking only)  (none; lugs + slip sinkage
                                                                             together can mimic it)
================  =========================================================  =====================================

Scenarios per seed: every effect large (RMS of the effect on its primary
channel = 3.5 x the noise) and small (1.5 x), a negative control, the
out-of-library effect (large), two effects at once (a random large pair;
lateral + longitudinal in both orders, the first large, the second small), a
partial scenario (out-of-library + in-library, both large), and a harder
out-of-library effect (braking-only resistance) that is not part of the
issue's targets and is reported separately.  Scoring: see :func:`score`
(``partly_explained`` is not fully right for in-library truths).
"""

import json
import math
from pathlib import Path

import numpy as np

from ..model import ModelConfig
from .base import NUISANCE, ClosedFormBase, KimaBase
from .data import Campaign
from .diagnose import GapConfig, diagnose
from .report import _text_colour, verdict_of

__all__ = ["EFFECTS", "design", "synthetic_campaign", "run_benchmark", "scenarios", "score", "make_base",
           "format_summary", "summarise"]

EFFECTS = ("lateral_bulldozing", "tread_lugs", "slip_sinkage", "multi_pass", "soil_damping")
PRIMARY = {"lateral_bulldozing": "Fy_N", "tread_lugs": "Fx_N", "slip_sinkage": "sinkage_m",
           "multi_pass": "sinkage_m", "soil_damping": "sinkage_m", "ool_fy": "Fy_N", "ool_my": "My_Nm",
           "ool_brake": "Fx_N"}
LARGE, SMALL = 3.5, 1.5
CHANNELS = ("Fx_N", "Fy_N", "Mz_Nm", "My_Nm", "sinkage_m")


def design(rng, loads=(15e3, 22.5e3, 30e3), blocks=2):
    """Operating points of a synthetic campaign: slip and slip-angle sweeps per load.

    Each row gets a random speed in {0.5, 1.5, 3} m/s and pass in {1, 2, 3}.

    Returns
    -------
    dict of ndarray
        Campaign ``ops`` (SI, slip angle in degrees).
    """
    slips = np.array([-0.4, -0.2, -0.08, -0.03, 0.03, 0.08, 0.15, 0.25, 0.4, 0.6])
    angles = np.array([-20.0, -12.0, -6.0, -2.0, 2.0, 6.0, 12.0, 20.0])
    L, S, A = [], [], []
    for load in loads:
        for _ in range(blocks):
            L += [load] * (slips.size + angles.size)
            S += list(slips) + [0.0] * angles.size
            A += [0.0] * slips.size + list(angles)
    n = len(L)
    return {"load_N": np.array(L), "slip": np.array(S), "slip_angle_deg": np.array(A),
            "inflation_kPa": np.full(n, np.nan), "speed_mps": rng.choice([0.5, 1.5, 3.0], n),
            "pass": rng.choice([1.0, 2.0, 3.0], n), "towed": np.zeros(n)}


def _compaction(yb, soil_n, f):
    return {"sinkage_m": yb["sinkage_m"] * (f - 1.0), "rut_depth_m": yb["rut_depth_m"] * (f - 1.0),
            "Fx_N": -yb["Rc_N"] * (f ** (soil_n + 1.0) - 1.0)}


def _truth_shape(effect, ops, yb, base, scales, rng):
    """Unit-amplitude truth correction (dict channel -> array) of ``effect``."""
    a = np.radians(ops["slip_angle_deg"])
    i = ops["slip"]
    n_soil = base.soil.n
    if effect == "lateral_bulldozing":
        z = yb["sinkage_m"]
        return {"Fy_N": -np.sign(a) * yb["Fz_N"] * np.abs(np.sin(a)) ** 1.5 * np.sqrt(z / np.median(z))}
    if effect == "tread_lugs":
        dfx = np.sign(i) * yb["Fz_N"] * (1.0 - np.exp(-(np.abs(i) / 0.15) ** 1.5))
        return {"Fx_N": dfx, "My_Nm": -yb["R_m"] * dfx}
    if effect == "slip_sinkage":
        return _compaction(yb, n_soil, 1.0 + 0.3 * np.tanh(np.abs(i) / 0.3))
    if effect == "multi_pass":
        if getattr(base, "supports_variants", False):
            # the rut memory with a softer reloading modulus (k_u / 2) than the candidate's, 70 % of
            # the earlier rut retained and the compacted soil 15 % stronger, scaled linearly
            var = {"rut_retain": 0.7, "soil": {"ku": 0.5 * base.soil.ku}, "later_scales": {"friction": 1.15}}
            ym = base.evaluate(ops, scales, variant=var)
            return {c: ym[c] - yb[c] for c in CHANNELS + ("rut_depth_m",)}
        # closed-form base (no rut memory): accumulated rut z_p = z_1 (1 + a (1 - 1/p)), the
        # later passes with less compaction resistance, dFx = +R_c a (1 - 1/p)
        g = 1.0 - 1.0 / ops["pass"]
        return {"sinkage_m": yb["sinkage_m"] * g, "rut_depth_m": yb["rut_depth_m"] * g, "Fx_N": yb["Rc_N"] * g}
    if effect == "soil_damping":
        warped = dict(ops)
        v0 = 1.5
        warped["speed_mps"] = v0 * (ops["speed_mps"] / v0) ** 0.6
        yd = base.evaluate(warped, scales, cs=4e4)
        yu = base.evaluate(warped, scales)
        return {c: yd[c] - yu[c] for c in CHANNELS + ("rut_depth_m",)}
    if effect == "ool_fy":
        return {"Fy_N": yb["Fz_N"] * np.ones_like(a)}
    if effect == "ool_my":
        return {"My_Nm": -base.tire.r * yb["Fz_N"]}
    if effect == "ool_brake":
        # extra resistance only when braking (a soil wedge pushed ahead of a braked wheel), growing with load^1.5
        return {"Fx_N": -np.clip(-i, 0.0, None) ** 0.5 * yb["Fz_N"] * (yb["Fz_N"] / np.median(yb["Fz_N"])) ** 0.5}
    raise KeyError(effect)


def synthetic_campaign(base, effects, sizes, seed, noise=None, ops=None, blocks=2):
    """Build one synthetic campaign.

    Parameters
    ----------
    base : base model
        Model whose perturbed version is the truth.
    effects : sequence of str
        Injected effects (:data:`EFFECTS`, ``"ool_fy"``, ``"ool_my"``); empty: negative control.
    sizes : sequence of float
        RMS of each effect on its primary channel in units of that channel's noise.
    seed : int
        Random seed.
    noise : float, optional
        Noise fraction; default uniform in [0.03, 0.05].
    ops : dict, optional
        Operating points; default :func:`design`.
    blocks : int
        Repetitions of the sweeps per load in the default design (2: 108 points, 1: 54).

    Returns
    -------
    Campaign
    """
    rng = np.random.default_rng(seed)
    ops = ops if ops is not None else design(rng, blocks=blocks)
    nf = float(noise) if noise is not None else float(rng.uniform(0.03, 0.05))
    scales = {k: float(np.exp(rng.uniform(math.log(0.92), math.log(1.08)))) for k in NUISANCE}
    yb = base.evaluate(ops, scales)
    truth = {c: yb[c].copy() for c in CHANNELS}
    sig = {c: nf * float(np.sqrt(np.mean(yb[c] ** 2))) for c in CHANNELS}
    for eff, size in zip(effects, sizes):
        d = _truth_shape(eff, ops, yb, base, scales, rng)
        p = PRIMARY[eff]
        amp = size * sig[p] / max(float(np.sqrt(np.mean(d[p] ** 2))), 1e-300)
        for c in CHANNELS:
            if c in d:
                truth[c] += amp * d[c]
    n = ops["load_N"].size
    meas = {c: truth[c] + rng.normal(0.0, sig[c], n) for c in CHANNELS}
    return Campaign(dict(ops), np.array([""] * n), meas, {"speed_mps", "pass"}, [f"synthetic(seed={seed})"])


def scenarios(rng, small=SMALL):
    """List of (label, effects, sizes) of one benchmark seed (``small``: size of the small effects).

    Two-effect scenarios: a random pair, both large; lateral + longitudinal
    (bulldozing large, lugs small) and the other order (lugs large, bulldozing
    small).  Partial: an out-of-library effect plus an in-library one, both large.
    """
    out = [("negative_control", (), ())]
    for e in EFFECTS:
        out.append((f"{e}/large", (e,), (LARGE,)))
        out.append((f"{e}/small", (e,), (small,)))
    out.append(("out_of_library", (str(rng.choice(["ool_fy", "ool_my"])),), (LARGE,)))
    pair = tuple(rng.choice(EFFECTS, 2, replace=False))
    out.append(("two_effects", pair, (LARGE, LARGE)))
    out.append(("two_effects_lat_lon", ("lateral_bulldozing", "tread_lugs"), (LARGE, small)))
    out.append(("two_effects_lon_lat", ("tread_lugs", "lateral_bulldozing"), (LARGE, small)))
    inlib = str(rng.choice(["tread_lugs", "slip_sinkage", "multi_pass"]))
    out.append(("partial", (str(rng.choice(["ool_fy", "ool_my"])), inlib), (LARGE, LARGE)))
    out.append(("out_of_library_hard", ("ool_brake",), (LARGE,)))
    return out


def score(label, effects, verdict):
    """Outcome of one run: dict with ``correct``, ``wrong`` and the prediction label.

    A run whose effects are named right but with a significant remaining gap
    (``partly_explained``) is not fully right where the truth is in the library;
    for out-of-library truths ``unexplained`` and ``partly_explained`` are right;
    for the partial scenario (out-of-library + in-library) only
    ``partly_explained`` naming the in-library effect is.
    """
    st, eff = verdict["status"], verdict["effect"]
    named = set(verdict.get("effects", []))
    sel = st in ("explained", "partly_explained")
    pred = (eff + ("+gap" if st == "partly_explained" else "")) if sel else st
    if label == "negative_control":
        return dict(pred=pred, correct=st == "no_gap", wrong=sel)
    if label.startswith("out_of_library"):
        return dict(pred=pred, correct=st in ("unexplained", "partly_explained"), wrong=st == "explained")
    lib = [e for e in effects if not e.startswith("ool_")]
    if label == "partial":
        return dict(pred=pred, correct=st == "partly_explained" and set(lib) <= named,
                    wrong=st == "explained" or bool(named - set(lib)))
    if label.startswith("two_effects"):
        return dict(pred=pred, correct=st == "explained" and set(effects) <= named, wrong=bool(named - set(effects)))
    return dict(pred=pred, correct=st == "explained" and eff == effects[0], wrong=sel and eff != effects[0])


def make_base(kind="kima"):
    """Base model of the benchmark: KIMA (deformable, no soil damping) or the closed form."""
    if kind == "kima":
        return KimaBase(config=ModelConfig(mode="deformable", soil_damping=False))
    if kind == "closed_form":
        return ClosedFormBase(damping=False)
    raise ValueError(kind)


def run_benchmark(seeds=20, out=None, base="kima", config=None, only=None, progress=True, first_seed=0,
                  lean=False, small=SMALL):
    """Run the benchmark and return (and optionally write) its summary.

    Parameters
    ----------
    seeds : int
        Number of seeds.
    out : str or Path, optional
        Folder for ``benchmark.json``, ``benchmark.md``, ``confusion.png``.
    base : str or base model
        ``"kima"`` or ``"closed_form"`` or an object.
    config : GapConfig, optional
    only : sequence of str, optional
        Scenario labels to run (``"tread_lugs"`` matches ``tread_lugs/large`` and ``/small``), default all.
    progress : bool
        Show a tqdm bar.
    first_seed : int
        First seed.
    lean : bool
        Harder variant: 54 points (one block) and 5 % noise instead of 108 points and 3-5 %.
    small : float
        Size of the "small" effects in noise units (default 1.5, the issue's).

    Returns
    -------
    dict
        ``runs`` (one per seed and scenario), ``summary`` per scenario class and
        ``targets`` (issue targets met or not).
    """
    from tqdm import tqdm

    b = make_base(base) if isinstance(base, str) else base
    cfg = config or GapConfig()
    jobs = []
    for s in range(first_seed, first_seed + seeds):
        rng = np.random.default_rng(10_000 + s)
        for j, (label, effs, sizes) in enumerate(scenarios(rng, small)):
            if only and not any(label == o or label.startswith(o + "/") for o in only):
                continue
            jobs.append((s, j, label, effs, sizes))
    runs = []
    for s, j, label, effs, sizes in tqdm(jobs, disable=not progress, desc="gap-benchmark"):
        camp = synthetic_campaign(b, effs, sizes, seed=1000 * s + j, blocks=1 if lean else 2,
                                  noise=0.05 if lean else None)
        an = diagnose(camp, b, cfg)
        an["raw_nrmse"] = {}
        v = verdict_of(an)
        sc = score(label, effs, v)
        runs.append(dict(seed=s, scenario=label, effects=list(effs), status=v["status"], effect=v["effect"],
                         effects_found=v.get("effects", []), shrink=v["shrink"], **sc))
    res = summarise(runs)
    if out is not None:
        _write(res, Path(out))
    return res


def summarise(runs):
    """Rates per scenario class, confusion matrix and target checks."""
    def rate(rows, key):
        return float(np.mean([r[key] for r in rows])) if rows else None

    classes = {"negative_control": [r for r in runs if r["scenario"] == "negative_control"],
               "large": [r for r in runs if r["scenario"].endswith("/large")],
               "small": [r for r in runs if r["scenario"].endswith("/small")],
               "out_of_library": [r for r in runs if r["scenario"] == "out_of_library"],
               "out_of_library_hard": [r for r in runs if r["scenario"] == "out_of_library_hard"],
               "two_effects": [r for r in runs if r["scenario"].startswith("two_effects")],
               "partial": [r for r in runs if r["scenario"] == "partial"]}
    sel = ("explained", "partly_explained")
    summ = {k: dict(n=len(v), correct=rate(v, "correct"), wrong=rate(v, "wrong"),
                    shrink_median=float(np.median([r["shrink"] for r in v if r["status"] in sel]))
                    if any(r["status"] in sel for r in v) else None)
            for k, v in classes.items()}
    large_ok = [r for r in classes["large"] if r["correct"]]
    shrink_large = [r["shrink"] for r in large_ok]
    targets = {
        "negative_control_no_gap>=0.95": _ge(summ["negative_control"]["correct"], 0.95),
        "large_right_first>=0.95": _ge(summ["large"]["correct"], 0.95),
        "large_shrink>=0.5 (median of right runs)": _ge(float(np.median(shrink_large)) if shrink_large else None, 0.5),
        "large_shrink>=0.5 (in >= 0.95 of right runs)": _ge(float(np.mean(np.array(shrink_large) >= 0.5))
                                                           if shrink_large else None, 0.95),
        "small_right>=0.80": _ge(summ["small"]["correct"], 0.80),
        "small_wrong<=0.10": None if summ["small"]["wrong"] is None else bool(summ["small"]["wrong"] <= 0.10),
        "out_of_library_unexplained>=0.90": _ge(summ["out_of_library"]["correct"], 0.90),
        "two_effects_both>=0.80": _ge(summ["two_effects"]["correct"], 0.80),
        "partial_partly_explained>=0.90": _ge(summ["partial"]["correct"], 0.90),
    }
    labels = sorted({r["scenario"] for r in runs})
    preds = sorted({str(r["pred"]) for r in runs})
    conf = {lab: {p: sum(1 for r in runs if r["scenario"] == lab and str(r["pred"]) == p) for p in preds}
            for lab in labels}
    per = {lab: dict(n=sum(1 for r in runs if r["scenario"] == lab),
                     correct=rate([r for r in runs if r["scenario"] == lab], "correct"),
                     shrink_median=float(np.median([r["shrink"] for r in runs if r["scenario"] == lab]))
                     ) for lab in labels}
    return dict(runs=runs, summary=summ, per_scenario=per, confusion=conf, targets=targets)


def _ge(x, t):
    return None if x is None else bool(x >= t)


def format_summary(res):
    """Plain-text confusion matrix and summary (what ``kima gap-benchmark`` prints)."""
    conf = res["confusion"]
    labels = list(conf)
    preds = sorted({p for row in conf.values() for p in row})
    w = max(len(l) for l in labels) + 2
    lines = ["confusion matrix (rows: truth scenario, columns: verdict / first effect)",
             " " * w + " ".join(f"{p[:14]:>14s}" for p in preds)]
    for lab in labels:
        lines.append(f"{lab:<{w}s}" + " ".join(f"{conf[lab].get(p, 0):>14d}" for p in preds))
    lines.append("")
    for k, s in res["summary"].items():
        sh = "-" if s["shrink_median"] is None else f"{s['shrink_median']:.2f}"
        lines.append(f"{k:<18s} n={s['n']:<4d} correct={_pc(s['correct'])} wrong={_pc(s['wrong'])} "
                     f"median shrink (explained)={sh}")
    lines.append("")
    for k, ok in res["targets"].items():
        lines.append(f"target {k:<45s} {'met' if ok else ('n/a' if ok is None else 'NOT met')}")
    return "\n".join(lines)


def _pc(x):
    return "  -  " if x is None else f"{100 * x:5.1f}%"


def _write(res, out):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    (out / "benchmark.json").write_text(json.dumps(res, indent=1))
    (out / "benchmark.md").write_text("# gap-benchmark\n\n```\n" + format_summary(res) + "\n```\n")
    conf = res["confusion"]
    labels = list(conf)
    preds = sorted({p for row in conf.values() for p in row})
    M = np.array([[conf[l].get(p, 0) for p in preds] for l in labels], float)
    M = M / np.maximum(M.sum(axis=1, keepdims=True), 1)
    fig, ax = plt.subplots(figsize=(1.1 * len(preds) + 3, 0.45 * len(labels) + 2))
    ax.imshow(M, cmap="Blues", vmin=0, vmax=1, aspect="auto")
    ax.set_xticks(range(len(preds)), preds, rotation=35, ha="right", fontsize=8)
    ax.set_yticks(range(len(labels)), labels, fontsize=8)
    for i in range(len(labels)):
        for j in range(len(preds)):
            if M[i, j] > 0:   # white on the dark cells, black on the light ones
                ax.text(j, i, f"{M[i, j]:.2f}", ha="center", va="center", fontsize=7,
                        color=_text_colour(plt.get_cmap("Blues")(M[i, j])))
    ax.set_title("gap-benchmark: fraction of seeds")
    fig.tight_layout()
    fig.savefig(out / "confusion.png", dpi=90)
    plt.close(fig)
