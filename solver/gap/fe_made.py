"""The FE-made withheld-effect campaigns in the gap diagnosis: how large the effect is, and
whether any candidate could be accepted on them.

The FE campaign pairs (``solver/data/gap/fe_made_*.csv``, docs/fe_rolling.md "FE-made
withheld-effect campaigns") differ by one physical cause: the second pass in the first's rut
(``fe_made_passes.csv``, column ``pass``), the tread lugs (``fe_made_smooth.csv`` /
``fe_made_lugs.csv``) and the soil's side flow (``fe_made_no_side_flow.csv`` /
``fe_made_side_flow.csv``). Whether ``kima gap`` can name such an effect depends on two
sizes: the effect itself (the FE's paired difference at the same operating point) and what
the re-calibrated null (the base) misses on the effect-free twin.

:class:`MeasuredEffect` is the reference ("bound") for every candidate of one effect: its
correction is the measured paired difference itself, times one scale ``a`` (a = 1: exactly the
FE's effect). It is a bound in the sense of the effect's form (no candidate describes the effect
better than the effect itself), not a strict one: a candidate of another form may also lean on
the base's own misfit, which a fitted ``a`` far from 1 shows the bound doing. It is tuned to the data by construction, so it is never a diagnosis (it is not
registered and ``kima gap`` never offers it); :func:`effect_bound` runs the acceptance of
:func:`solver.gap.diagnose.diagnose` on it alone. If even the exact effect is rejected (held-out
gain, paired test, BIC), no candidate of the library can be accepted on that campaign with that
base, whatever its form: the reason is the size of the effect against the base's misfit (or
too few rows / folds), not the candidate's shape. If the bound is accepted but the library's
candidate is not, the candidate's form is what misses.
"""

import math
from pathlib import Path

import numpy as np

from .candidates import Candidate, Param
from .data import CHANNELS

__all__ = ["MeasuredEffect", "paired_effect", "effect_size", "effect_bound", "multi_pass_shape", "fe_made_cases",
           "fe_made_controlled", "plot_transport"]


def _key(ops, j):
    return (round(float(ops["load_N"][j]), 3), round(float(ops["slip"][j]), 6),
            round(float(ops["slip_angle_deg"][j]), 6))


def paired_effect(camp, reference=None, by_pass=False):
    """The measured effect at every row of ``camp``: its value minus the effect-free twin's.

    Parameters
    ----------
    camp : Campaign
        The campaign carrying the effect (with ``by_pass``: both passes in one campaign).
    reference : Campaign, optional
        The effect-free twin (same operating points); not used with ``by_pass``.
    by_pass : bool
        Two-pass campaign: the effect of a row of pass k > 1 is its value minus pass 1's
        at the same (load, slip, slip angle); pass-1 rows have no effect (0).

    Returns
    -------
    dict
        ``channel -> array (camp.n,)`` in the channel's SI unit; rows without a twin are NaN.
    """
    if by_pass:
        first = {_key(camp.ops, j): j for j in range(camp.n) if camp.ops["pass"][j] == 1}
        out = {}
        for c in camp.channels:
            d = np.full(camp.n, np.nan)
            for j in range(camp.n):
                if camp.ops["pass"][j] == 1:
                    d[j] = 0.0
                elif _key(camp.ops, j) in first:
                    d[j] = camp.meas[c][j] - camp.meas[c][first[_key(camp.ops, j)]]
            out[c] = d
        return out
    if reference is None:
        raise ValueError("give the effect-free twin campaign (reference) or by_pass=True")
    ref = {_key(reference.ops, j): j for j in range(reference.n)}
    out = {}
    for c in camp.channels:
        if c not in reference.meas:
            continue
        d = np.full(camp.n, np.nan)
        for j in range(camp.n):
            k = ref.get(_key(camp.ops, j))
            if k is not None:
                d[j] = camp.meas[c][j] - reference.meas[c][k]
        out[c] = d
    return out


class MeasuredEffect(Candidate):
    """The measured paired effect as a candidate: correction ``a * D`` (D = :func:`paired_effect`).

    The upper bound of any candidate of that effect (tuned to the data by construction; never
    registered, never offered by ``kima gap``). ``a`` in [0, 2]; a = 1 is the FE's effect.
    """

    name = "measured_effect"
    form = "bound"
    params = (Param("a", 0.0, 2.0, 1.0),)
    needs = "the FE's paired difference at every row"

    def __init__(self, effect=None, channels=None):
        self.effect = {c: np.nan_to_num(np.asarray(v, float)) for c, v in (effect or {}).items()
                       if channels is None or c in channels}
        self.channels = tuple(c for c in CHANNELS if c in self.effect)

    def requirement(self, camp, base):
        if not self.channels:
            return "no channel with a paired effect"
        return None

    def delta(self, theta, ctx):
        return {c: float(theta[0]) * d for c, d in self.effect.items()}


def effect_size(camp, effect):
    """Per channel: RMS of the effect over the rows that carry it, over the channel's RMS (the
    normaliser of the gap NRMSE, :func:`solver.gap.diagnose.channel_scale`).

    Returns ``{channel: (rms effect / scale, number of rows with a non-zero effect)}``.
    """
    from .diagnose import channel_scale

    out = {}
    for c, d in effect.items():
        m = np.isfinite(d) & (d != 0.0)
        rms = float(np.sqrt(np.mean(d[m] ** 2))) if m.any() else 0.0
        out[c] = (rms / channel_scale(camp.meas[c]), int(m.sum()))
    return out


def effect_bound(camp, base, effect, config=None, channels=None, given=()):
    """Run the acceptance of :func:`solver.gap.diagnose.diagnose` on :class:`MeasuredEffect` alone
    (against the null, or against the null plus the ``given`` effects).

    Parameters
    ----------
    camp : Campaign
    base : base model
    effect : dict
        :func:`paired_effect` of ``camp``.
    config : GapConfig, optional
        Its ``candidates`` are replaced by none (only the bound is offered).
    channels : sequence of str, optional
        Channels the bound acts on (default all with an effect).
    given : sequence of str, optional
        Candidate keys fitted first (forward selection on them alone; those accepted form the
        model the bound is judged against, its parameters refitted jointly with theirs): "is
        there still room for the effect once these are in?". Default none: against the null.

    Returns
    -------
    dict
        ``a`` (fitted scale), ``gain`` (pooled held-out MSE gain), ``paired_p``, ``delta_bic``,
        ``fold_gain``, ``informative``, ``accepted``, ``reasons``, ``null_heldout_nrmse``
        (per channel; with ``given``: of the model with the selected ones), ``size``
        (:func:`effect_size`) and ``given`` (the keys selected before the bound).
    """
    import dataclasses

    from .diagnose import GapConfig, _evaluate, _judge, diagnose
    from .report import _heldout

    cand = MeasuredEffect(effect, channels)
    if given:
        cfg = dataclasses.replace(config or GapConfig(), candidates=tuple(given), max_effects=len(given))
        an = diagnose(camp, base, cfg)
        cur = an["final"]
        res = None
        if cand.requirement(camp, base) is None and len(an["folds"]) >= 2:
            new = _evaluate(an["prob"], cur.cands + [cand], an["ctx"], an["folds"], cfg)
            res = _judge(an["prob"], cur, new, cand, an["folds"], cfg, an["n_obs"])
            res["model"] = new
        null = _heldout(an["prob"], cur)
        sel = [c.key for c in an["selected"]]
    else:
        cfg = dataclasses.replace(config or GapConfig(), candidates=(), max_effects=1)
        an = diagnose(camp, base, cfg, extra_candidates=[cand])
        res = an["results"].get(cand.key)
        null = _heldout(an["prob"], an["null"])
        sel = []
    if res is None:
        why = an["not_identifiable"].get(cand.key, (None, "fewer than 2 folds"))[1]
        return dict(a=math.nan, gain=math.nan, paired_p=math.nan, delta_bic=math.nan, fold_gain=[],
                    informative=[], accepted=False, reasons=[why], null_heldout_nrmse=null,
                    size=effect_size(camp, cand.effect), given=sel)
    x = res["model"].full.x
    ia = sum(len(c.params) for c in res["model"].cands[:-1])     # the bound's a follows the given ones
    return dict(a=float(x[ia]), gain=res["gain"], paired_p=res["paired_p"], delta_bic=res["delta_bic"],
                fold_gain=res["fold_gain"], informative=res["informative"], accepted=res["accepted"],
                reasons=res["reasons"], channels=res["channels"], null_heldout_nrmse=null,
                size=effect_size(camp, cand.effect), given=sel)


def multi_pass_shape(camp, base, effect, config=None):
    """How well the ``multi_pass:rut_memory`` corrections point along the measured second-pass effect.

    For every (f, g) of the candidate's grid and every channel: the cosine between its
    correction and the measured effect over the later-pass rows (1: the same pattern over the
    operating points, 0: unrelated, < 0: opposite) and the ratio of their RMS.

    Returns
    -------
    list of dict
        ``f``, ``g`` and per channel ``{channel: (cosine, rms ratio)}``.
    """
    import dataclasses

    from .candidates import MultiPass
    from .diagnose import GapConfig, diagnose

    cfg = dataclasses.replace(config or GapConfig(), candidates=("multi_pass",), max_effects=1)
    an = diagnose(camp, base, cfg)
    tab = an["ctx"].cache.get(MultiPass().key)
    if tab is None:
        return []
    m = camp.ops["pass"] > 1
    out = []
    for a, f in enumerate(MultiPass.F_GRID):
        for b, g in enumerate(MultiPass.G_GRID):
            if f == 0 and g == 0:
                continue
            row = dict(f=float(f), g=float(g))
            for c, t in tab.items():
                d, e = t[a, b][m], np.nan_to_num(effect[c][m])
                nd, ne = float(np.linalg.norm(d)), float(np.linalg.norm(e))
                row[c] = (float(d @ e) / (nd * ne) if nd > 0 and ne > 0 else 0.0, nd / ne if ne > 0 else math.inf)
            out.append(row)
    return out


def plot_transport(png, twin, withheld, base, kappa=None, title=""):
    """The side-escape effect against the soil-transport form: the paired rut difference
    ``withheld - twin`` [mm] of the driven rows against the base's rear shear displacement j_r
    (eq. 4.7, :func:`solver.gap.candidates.rear_shear_displacement`, at the base as given) [mm],
    one colour per load, with the line -kappa j_r of ``kappa`` [-] (in :func:`fe_made_cases` the
    difference of the kappa_r fitted on the two files); braked rows at j_r = 0.

    Returns the PNG path.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .candidates import rear_shear_displacement

    d = paired_effect(withheld, twin)["rut_depth_m"]
    y = base.evaluate(withheld.ops)
    j = rear_shear_displacement(y["sinkage_m"], y["R_m"], withheld.ops["slip"], base.soil_props()["kr"])
    j = np.where(withheld.ops["slip"] > 0, j, 0.0)
    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    for k, ld in enumerate(sorted(set(withheld.ops["load_N"]))):
        m = withheld.ops["load_N"] == ld
        ax.plot(1e3 * j[m], 1e3 * d[m], "o", color=f"C{k}", label=f"{ld / 1e3:.0f} kN (FE: slab - 3-D strip)")
    if kappa is not None:
        x = np.linspace(0.0, 1e3 * float(np.max(j)), 20)
        ax.plot(x, -float(kappa) * x, "k--", label=f"-kappa j_r, kappa = {float(kappa):.2f} (kappa_r slab - 3-D)")
    ax.axhline(0.0, color="0.6", lw=0.8)
    ax.set_xlabel("rear shear displacement j_r of the base (eq. 4.7) [mm]; braked rows at 0")
    ax.set_ylabel("rut depth difference, no side escape - side escape [mm]")
    ax.set_title(title or "FE-made side-escape pair: the rut refilled by the driven wheel's drag", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(png, dpi=110)
    plt.close(fig)
    return png


def _relabel_passes(src, dst):
    """``src`` with the pass labels 1 <-> 2 swapped (the control: the virgin-soil pass labelled
    as the later one)."""
    import csv

    lines = Path(src).read_text().splitlines()
    body = [ln for ln in lines if not ln.startswith("#")]
    rows = list(csv.reader(body))
    j = rows[0].index("pass")
    with open(dst, "w", newline="") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(rows[0])
        for r in rows[1:]:
            r = list(r)
            r[j] = {"1": "2", "2": "1"}[r[j]]
            w.writerow(r)
    return dst



def _summary(rep, cause):
    v = rep["verdict"]
    eff = {e["key"]: e for e in rep["effects"]}
    cand = {k: dict(status=e.get("status"), params=e.get("params"), shrink=e.get("shrink"),
                    paired_p=e.get("paired_p"), delta_bic=e.get("delta_bic"))
            for k, e in eff.items() if k.split(":")[0] == cause or k == cause}
    return dict(points=rep.get("n_points"), verdict=v["status"], effect=v["effect"], form=v.get("form"),
                effects=v.get("effects"), shrink=v["shrink"], cause_candidates=cand,
                null_heldout_nrmse=rep["baseline"]["heldout_nrmse"])


def _pass_only(src, dst, k):
    """The rows of pass ``k`` of ``src`` (comments dropped), written to ``dst``."""
    import csv

    lines = [ln for ln in Path(src).read_text().splitlines() if not ln.startswith("#")]
    rows = list(csv.DictReader(lines))
    with open(dst, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]), lineterminator="\n")
        w.writeheader()
        w.writerows(r for r in rows if r["pass"] == str(k))
    return dst


def _controlled_summary(rep, cause):
    s = _summary(rep, cause)
    ct = rep["control"]
    named = [e for e in rep["verdict"].get("effects") or []]
    s.update(control=[Path(p).name for p in ct["sources"]], control_verdict=ct["verdict"]["status"],
             control_named=ct["named"], control_params=ct["params"], shared=ct["shared"],
             cause_named=cause in named,
             folds=[f["name"] for f in rep["folds"]])
    for e in rep["effects"]:
        if e["key"] in s["cause_candidates"] and e.get("fold_consistency") is not None:
            s["cause_candidates"][e["key"]].update(fold_consistency=e["fold_consistency"],
                                                   fold_gain=e.get("fold_gain"), ci95=e.get("params_ci95"))
    return s


def fe_made_controlled(out, base=None, config=None, data_dir=None, plots=True):
    """The control-aware diagnosis (:func:`solver.gap.control.diagnose_with_control`) of every
    shipped FE-made pair, and its controls (docs/gap.md "Control-aware diagnosis").

    Cases ``name: (effect file, control, withheld cause)``: ``lugs`` (smooth wheel as control,
    ``tread_lugs``), ``lugs_swapped`` (the smooth wheel against the lugged one: nothing may be
    named), ``smooth_self`` (the smooth wheel against itself), ``no_side_escape`` (the slab
    against the 3-D twin, ``no_side_escape``), ``no_side_escape_swapped``, ``passes`` (both
    passes against pass 1, ``multi_pass``), ``passes_swapped`` (pass labels swapped, against
    its own pass 1, i.e. the original pass 2), ``passes_3d`` (the 3-D set against its pass 1).
    A case whose files are not shipped is skipped.

    Returns
    -------
    dict
        ``{case: summary}``: the :func:`fe_made_cases` summary plus ``control``,
        ``control_verdict``, ``control_named``, ``control_params``, ``shared`` (keys named on
        both), ``cause_named`` (the withheld cause's family selected) and ``folds``.
    """
    from . import run_gap
    from .base import KimaBase
    from ..model import ModelConfig, Soil, Tire

    out = Path(out)
    tmp = out / "inputs"
    tmp.mkdir(parents=True, exist_ok=True)
    data = Path(data_dir) if data_dir else Path(__file__).resolve().parents[1] / "data" / "gap"
    base = base or KimaBase(Tire.bridgestone_10_00_20(), Soil.test_field_seed(), ModelConfig(mode="rigid"))
    f = {n: data / f"fe_made_{n}.csv" for n in ("smooth", "lugs", "side_flow", "no_side_flow", "passes", "passes_3d")}
    cases = {}
    if f["smooth"].is_file() and f["lugs"].is_file():
        cases["lugs"] = (f["lugs"], f["smooth"], "tread_lugs")
        cases["lugs_swapped"] = (f["smooth"], f["lugs"], "tread_lugs")
    if f["smooth"].is_file():
        cases["smooth_self"] = (f["smooth"], f["smooth"], "tread_lugs")
    if f["side_flow"].is_file() and f["no_side_flow"].is_file():
        cases["no_side_escape"] = (f["no_side_flow"], f["side_flow"], "no_side_escape")
        cases["no_side_escape_swapped"] = (f["side_flow"], f["no_side_flow"], "no_side_escape")
    if f["passes"].is_file():
        cases["passes"] = (f["passes"], _pass_only(f["passes"], tmp / "passes_pass1.csv", 1), "multi_pass")
        sw = _relabel_passes(f["passes"], tmp / "passes_swapped.csv")
        cases["passes_swapped"] = (sw, _pass_only(sw, tmp / "passes_swapped_pass1.csv", 1), "multi_pass")
    if f["passes_3d"].is_file():
        cases["passes_3d"] = (f["passes_3d"], _pass_only(f["passes_3d"], tmp / "passes_3d_pass1.csv", 1), "multi_pass")
    res = {}
    for name, (path, ctl, cause) in cases.items():
        rep = run_gap(path, out / f"controlled_{name}", base=base, config=config, plots=plots, control=ctl)
        res[name] = _controlled_summary(rep, cause)
    return res


def fe_made_cases(out, base=None, config=None, data_dir=None, plots=True):
    """``kima gap`` on every shipped FE-made campaign and its controls, plus the measured-effect
    bound of each pair (docs/gap.md "FE-made campaigns"; docs/fe_rolling.md).

    Cases: ``passes`` (both passes; the withheld cause is ``multi_pass``), ``passes_3d`` (the
    same on the 3-D half strip, ``fe_made_passes_3d.csv``, when shipped), ``passes_swapped``
    (pass labels swapped: nothing may be named), ``first_pass`` (pass 1 only: no pass
    variation), ``lugs`` (cause ``tread_lugs``), ``smooth`` (control), ``no_side_flow`` (the
    plane-strain slab: the soil cannot escape sideways, cause ``no_side_escape``) and
    ``side_flow`` (its twin, the 3-D half strip: the control). A file not shipped is skipped.
    Bounds: ``passes``, ``passes_after_transport`` (against the null plus
    ``no_side_escape:soil_transport``, which the slab's passes carry on both passes),
    ``passes_swapped``, ``lugs``, ``lugs_swapped``, ``side_escape`` (the slab's effect against
    the 3-D twin) and ``side_escape_swapped`` (the first version's direction: the 3-D strip's
    side flow as the effect).

    Parameters
    ----------
    out : str or Path
        Folder: one report folder per case (``report.json``, ``report.md``, PNGs) and
        ``fe_made_summary.json``.
    base : base model, optional
        Default: KIMA, rigid wheel, the seed's test-field soil (``Soil.test_field_seed``).
    config : GapConfig, optional
    data_dir : str or Path, optional
        Folder of the campaign files (default the shipped ``solver/data/gap``).
    plots : bool
        Write each report's PNGs.

    Returns
    -------
    dict
        ``{case: summary}`` and ``bounds`` (``{pair: {channels: effect_bound result}}``).
    """
    import json

    from . import run_gap
    from .base import KimaBase
    from .data import load_campaign
    from ..model import ModelConfig, Soil, Tire

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    data = Path(data_dir) if data_dir else Path(__file__).resolve().parents[1] / "data" / "gap"
    base = base or KimaBase(Tire.bridgestone_10_00_20(), Soil.test_field_seed(), ModelConfig(mode="rigid"))
    tmp = out / "inputs"
    tmp.mkdir(exist_ok=True)
    cases = {}
    passes = data / "fe_made_passes.csv"
    if passes.is_file():
        cases["passes"] = (passes, "multi_pass")
        cases["passes_swapped"] = (_relabel_passes(passes, tmp / "passes_swapped.csv"), "multi_pass")
        cases["first_pass"] = (_pass_only(passes, tmp / "first_pass.csv", 1), "multi_pass")
    passes_3d = data / "fe_made_passes_3d.csv"
    if passes_3d.is_file():
        cases["passes_3d"] = (passes_3d, "multi_pass")
    for name, cause in (("lugs", "tread_lugs"), ("smooth", "tread_lugs"), ("no_side_flow", "no_side_escape"),
                        ("side_flow", "no_side_escape")):
        p = data / f"fe_made_{name}.csv"
        if p.is_file():
            cases[name] = (p, cause)
    res = {}
    for name, (path, cause) in cases.items():
        rep = run_gap(path, out / name, base=base, config=config, plots=plots)
        res[name] = _summary(rep, cause)
    bounds = {}
    chan_sets = (None, ("sinkage_m",), ("rut_depth_m",), ("Fx_N", "My_Nm"))

    def run_bounds(camp, eff, given=()):
        got = {}
        for ch in chan_sets:
            if ch is not None and not all(c in camp.meas for c in ch):
                continue
            r = effect_bound(camp, base, eff, config, channels=ch, given=given)
            got["all" if ch is None else "+".join(ch)] = {k: r[k] for k in ("a", "gain", "paired_p", "delta_bic",
                                                                           "accepted", "reasons", "size", "given")}
        return got

    if passes.is_file():
        camp = load_campaign(passes)
        eff = paired_effect(camp, by_pass=True)
        bounds["passes"] = run_bounds(camp, eff)
        # the second pass once the slab's soil transport (present in both passes) is in the model
        bounds["passes_after_transport"] = run_bounds(camp, eff, given=("no_side_escape",))
        res["multi_pass_shape"] = multi_pass_shape(camp, base, eff, config)
        sw = load_campaign(tmp / "passes_swapped.csv")
        bounds["passes_swapped"] = run_bounds(sw, paired_effect(sw, by_pass=True))
    if passes_3d.is_file():
        c3 = load_campaign(passes_3d)
        e3 = paired_effect(c3, by_pass=True)
        bounds["passes_3d"] = run_bounds(c3, e3)
        bounds["passes_3d_after_transport"] = run_bounds(c3, e3, given=("no_side_escape",))
    # (twin, withheld-effect file, pair): the side-escape pair the right way round is the 3-D strip
    # (soil free to flow sideways, as under the plate KIMA's laws come from) as the twin and the
    # slab (no side escape) as the effect; "side_escape_swapped" is the first version's direction
    for a, b, pair in (("smooth", "lugs", "lugs"), ("side_flow", "no_side_flow", "side_escape")):
        if a in cases and b in cases:
            ca, cb = load_campaign(cases[a][0]), load_campaign(cases[b][0])
            bounds[pair] = run_bounds(cb, paired_effect(cb, ca))
            bounds[pair + "_swapped"] = run_bounds(ca, paired_effect(ca, cb))
    if plots and "side_flow" in cases and "no_side_flow" in cases:
        k = [(res[n]["cause_candidates"].get("no_side_escape:soil_transport", {}).get("params") or {}).get("kappa_r")
             for n in ("no_side_flow", "side_flow")]
        plot_transport(out / "side_escape_transport.png", load_campaign(cases["side_flow"][0]),
                       load_campaign(cases["no_side_flow"][0]), base,
                       k[0] - k[1] if None not in k else None,
                       f"side-escape pair against the soil-transport form (base soil: "
                       f"{getattr(getattr(base, 'soil', None), 'name', '?')})")
    res["bounds"] = bounds
    res["controlled"] = fe_made_controlled(out, base, config, data_dir, plots)
    res["base"] = {"name": getattr(base, "name", type(base).__name__), "soil": getattr(getattr(base, "soil", None),
                                                                                       "name", None)}
    (out / "fe_made_summary.json").write_text(json.dumps(res, indent=1, default=float))
    return res


def main(argv=None):
    """``python -m solver.gap.fe_made OUT [--soil NAME|FILE] [--no-plots]``: :func:`fe_made_cases`."""
    import argparse

    from .base import KimaBase
    from ..model import ModelConfig, Soil, Tire

    p = argparse.ArgumentParser(prog="python -m solver.gap.fe_made", description=fe_made_cases.__doc__.split("\n")[0])
    p.add_argument("out")
    p.add_argument("--soil", default="test_field_seed",
                   help="base soil: a preset name, 'chapter5_fe' (the KIMA soil identified on the chapter-5 FE soil, "
                        "solver/data/gap/fe_made_base_soil_chapter5.toml) or a Soil TOML file")
    p.add_argument("--data", default=None, help="folder of the fe_made_*.csv files (default the shipped ones)")
    p.add_argument("--no-plots", action="store_true")
    p.add_argument("--controlled-only", action="store_true",
                   help="only the control-aware cases (fe_made_controlled)")
    a = p.parse_args(argv)
    if a.soil == "chapter5_fe":
        a.soil = str(Path(__file__).resolve().parents[1] / "data" / "gap" / "fe_made_base_soil_chapter5.toml")
    soil = getattr(Soil, a.soil)() if a.soil in Soil.presets() else Soil.from_toml(a.soil)
    base = KimaBase(Tire.bridgestone_10_00_20(), soil, ModelConfig(mode="rigid"))
    if a.controlled_only:
        import json

        ctl = fe_made_controlled(a.out, base=base, data_dir=a.data, plots=not a.no_plots)
        (Path(a.out) / "fe_made_controlled.json").write_text(json.dumps(ctl, indent=1, default=float))
        res = {"controlled": ctl, "bounds": {}}
    else:
        res = fe_made_cases(a.out, base=base, data_dir=a.data, plots=not a.no_plots)
    for k, v in res["controlled"].items():
        print(f"controlled {k}: control names {v['control_named'] or 'nothing'}; verdict {v['verdict']}, "
              f"effects {v['effects'] or 'none'}, shrink {v['shrink']:.3f}, cause named: {v['cause_named']}")
    for k, v in res.items():
        if k in ("bounds", "base", "multi_pass_shape", "controlled"):
            continue
        print(f"{k}: {v['points']} points, verdict {v['verdict']}, effect {v['effect']}"
              f"{':' + v['form'] if v['form'] else ''}, shrink {v['shrink']:.3f}")
    for pair, b in res["bounds"].items():
        for ch, r in b.items():
            print(f"bound {pair} [{ch}]: a = {r['a']:.2f}, gain {r['gain']:.3f}, p {r['paired_p']:.3g}, "
                  f"dBIC {r['delta_bic']:.1f}, {'accepted' if r['accepted'] else 'rejected'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
