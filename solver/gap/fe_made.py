"""The FE-made withheld-effect campaigns in the gap diagnosis: how large the effect is, and
whether any candidate could be accepted on them.

The FE campaign pairs (``solver/data/gap/fe_made_*.csv``, docs/fe_rolling.md "FE-made
withheld-effect campaigns") differ by one physical cause: the second pass in the first's rut
(``fe_made_passes.csv``, column ``pass``), the tread lugs (``fe_made_smooth.csv`` /
``fe_made_lugs.csv``) and the soil's side flow (``fe_made_no_side_flow.csv`` /
``fe_made_side_flow.csv``). Whether ``kima gap`` can name such an effect depends on two
sizes: the effect itself (the FE's paired difference at the same operating point) and what
the re-calibrated null (the base) misses on the effect-free twin.

:class:`MeasuredEffect` is the *upper bound* of every candidate of one effect: its correction
is the measured paired difference itself, times one scale ``a`` (a = 1: exactly the FE's
effect). It is tuned to the data by construction, so it is never a diagnosis (it is not
registered and ``kima gap`` never offers it); :func:`effect_bound` runs the acceptance of
:func:`solver.gap.diagnose.diagnose` on it alone. If even the exact effect is rejected (held-out
gain, paired test, BIC), no candidate of the library can be accepted on that campaign with that
base, whatever its form: the reason is the size of the effect against the base's misfit (or
too few rows / folds), not the candidate's shape. If the bound is accepted but the library's
candidate is not, the candidate's form is what misses.
"""

import math

import numpy as np

from .candidates import Candidate, Param
from .data import CHANNELS

__all__ = ["MeasuredEffect", "paired_effect", "effect_size", "effect_bound", "FE_MADE_PAIRS"]

#: The shipped FE-made pairs: name -> (file of "what KIMA assumes", file with the withheld effect).
#: The second-pass pair is one file (``pass`` 1 / 2).
FE_MADE_PAIRS = {
    "passes": ("fe_made_passes.csv", "fe_made_passes.csv"),
    "lugs": ("fe_made_smooth.csv", "fe_made_lugs.csv"),
    "lateral": ("fe_made_no_side_flow.csv", "fe_made_side_flow.csv"),
}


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


def effect_bound(camp, base, effect, config=None, channels=None):
    """Run the acceptance of :func:`solver.gap.diagnose.diagnose` on :class:`MeasuredEffect` alone.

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

    Returns
    -------
    dict
        ``a`` (fitted scale), ``gain`` (pooled held-out MSE gain), ``paired_p``, ``delta_bic``,
        ``fold_gain``, ``informative``, ``accepted``, ``reasons``, ``null_heldout_nrmse``
        (per channel) and ``size`` (:func:`effect_size`).
    """
    import dataclasses

    from .diagnose import GapConfig, diagnose
    from .report import _heldout

    cfg = dataclasses.replace(config or GapConfig(), candidates=(), max_effects=1)
    cand = MeasuredEffect(effect, channels)
    an = diagnose(camp, base, cfg, extra_candidates=[cand])
    res = an["results"].get(cand.key)
    null = _heldout(an["prob"], an["null"])
    if res is None:
        why = an["not_identifiable"].get(cand.key, (None, "fewer than 2 folds"))[1]
        return dict(a=math.nan, gain=math.nan, paired_p=math.nan, delta_bic=math.nan, fold_gain=[],
                    informative=[], accepted=False, reasons=[why], null_heldout_nrmse=null,
                    size=effect_size(camp, cand.effect))
    x = res["model"].full.x
    return dict(a=float(x[0]), gain=res["gain"], paired_p=res["paired_p"], delta_bic=res["delta_bic"],
                fold_gain=res["fold_gain"], informative=res["informative"], accepted=res["accepted"],
                reasons=res["reasons"], channels=res["channels"], null_heldout_nrmse=null,
                size=effect_size(camp, cand.effect))
