"""Control-aware (differential) gap diagnosis of a paired withheld-effect campaign.

A paired campaign has a *control*: the same operating points, the same soil and the same
wheel except for one cause (the smooth wheel on the same slab for the lugs; the first pass of
the same runs for the second pass; the 3-D twin for the slab's missing side escape). The
control carries every effect except the withheld one, so whatever the base misses on the
control belongs to the base of the effect campaign, not to the withheld cause.

:func:`diagnose_with_control` therefore works in two steps (docs/gap.md "Control-aware
diagnosis"):

1. the control is diagnosed against the base as usual (nuisance re-calibration, forward
   selection); what it names are the shared effects;
2. the effect campaign is diagnosed against a **differential null**: the control's final model
   (the base at the control's re-calibration plus its named effects, their parameters as
   fitted on the control and **held fixed**) plus the control's remaining residual at each
   row's twin, i.e. the control's measurement at the same operating point. No nuisance is
   re-fitted on the effect campaign (the soil is the control's, already calibrated); the
   candidates see the base at the control's re-calibration. The held-out folds, the paired
   test and the BIC then judge each candidate on the paired difference alone.

Why held fixed and not refitted jointly: refitted, a shared effect whose size the withheld
cause changes (the lugs shovel twice the smooth wheel's soil back into the slab's track) and
the soil re-calibration take up part of the withheld effect, which is the masking this mode
exists to remove; held fixed, that change is part of the paired difference and is reported
there, flagged as a shared effect (``control.shared``), not as the withheld cause.
"""

import dataclasses

import numpy as np

from ..errors import KimaValueError

__all__ = ["twin_rows", "diagnose_with_control"]

_KEY_VARS = (("load_N", 3), ("slip", 6), ("slip_angle_deg", 6), ("inflation_kPa", 3), ("speed_mps", 6))


def _key(ops, j):
    return tuple(None if not np.isfinite(ops[v][j]) else round(float(ops[v][j]), d) for v, d in _KEY_VARS)


def twin_rows(camp, control):
    """Index of each ``camp`` row's twin in ``control``: the row at the same load, slip, slip
    angle, inflation and speed (``pass`` and ``group`` are not part of the key).

    Raises
    ------
    KimaValueError
        ``control``: a row of ``camp`` has no twin, or two control rows share an operating point.

    >>> from solver.gap.data import Campaign
    >>> ops = lambda l: dict(load_N=np.array(l, float), slip=np.zeros(len(l)), slip_angle_deg=np.zeros(len(l)),
    ...                      inflation_kPa=np.full(len(l), np.nan), speed_mps=np.ones(len(l)))
    >>> class C:
    ...     def __init__(self, l): self.ops, self.n = ops(l), len(l)
    >>> twin_rows(C([2e4, 1e4, 2e4]), C([1e4, 2e4])).tolist()
    [1, 0, 1]
    """
    index = {}
    for k in range(control.n):
        key = _key(control.ops, k)
        if key in index:
            raise KimaValueError("control", f"rows {index[key] + 1} and {k + 1} share the operating point "
                                            f"(load, slip, slip angle, inflation, speed) = {key}")
        index[key] = k
    out = np.empty(camp.n, np.int64)
    for j in range(camp.n):
        key = _key(camp.ops, j)
        if key not in index:
            raise KimaValueError("control", f"row {j + 1} of the effect campaign (load, slip, slip angle, "
                                            f"inflation, speed) = {key} has no twin in the control")
        out[j] = index[key]
    return out


def diagnose_with_control(camp, control, base, config=None, progress=None):
    """Diagnose the control, then the effect campaign against the control's differential null.

    Parameters
    ----------
    camp : Campaign
        The campaign carrying the withheld effect.
    control : Campaign
        Its control (every row of ``camp`` must have a twin, :func:`twin_rows`; every channel of
        ``camp`` must be measured at every twin where ``camp`` measures it).
    base : base model
    config : GapConfig, optional
        Used as given for the control; for the effect campaign its ``recalibrate`` is ignored
        (the control's re-calibration is held).
    progress : callable, optional

    Returns
    -------
    dict
        The effect campaign's analysis (:func:`solver.gap.diagnose.diagnose`), with
        ``control``: ``{"analysis": the control's analysis, "twin": twin_rows,
        "named": [keys the control selected], "params": {key: {name: value}},
        "shared": [keys selected on both]}``.
    """
    from .diagnose import GapConfig, _param_ci, diagnose

    cfg = config or GapConfig()
    an_c = diagnose(control, base, cfg, progress)
    twin = twin_rows(camp, control)
    offset = {}
    y_at = None
    for c in camp.channels:
        m = camp.mask(c)
        if not m.any():
            continue
        if c not in control.meas:
            raise KimaValueError("control", f"channel {c} is measured in the effect campaign, not in the control")
        ctl = control.meas[c][twin]
        bad = m & ~np.isfinite(ctl)
        if bad.any():
            j = int(np.flatnonzero(bad)[0])
            raise KimaValueError("control", f"channel {c}: the twin of row {j + 1} is not measured in the control")
        if y_at is None:
            from .base import Evaluator

            y_at = Evaluator(base, camp.ops)(an_c["at"])
        offset[c] = np.where(m, ctl, 0.0) - y_at[c]
    an = diagnose(camp, base, dataclasses.replace(cfg, recalibrate=()), progress,
                  reference={"at": an_c["at"], "offset": offset})
    named = [s.key for s in an_c["selected"]]
    params = {}
    for p in _param_ci(an_c["final"].full, an_c["final"].cands):
        params.setdefault(p["effect"], {})[p["name"]] = p["value"]
    an["control"] = dict(analysis=an_c, twin=twin, named=named, params=params,
                         shared=[s.key for s in an["selected"]
                                 if any(s.name == k.split(":")[0] for k in named)])
    return an
