"""Where the gap lies: regime cells, per-cell statistics and dependence ranking.

Residual convention: ``r = measured - model`` [channel units]; statistics are
normalised by the channel's RMS of measured values (:func:`channel_scale`):

* ``bias`` = mean(r) / scale, ``nrmse`` = sqrt(mean(r^2)) / scale,
* ``r2`` = 1 - SS_res / SS_tot of the model within the cell (None if the
  measured values in the cell do not vary or the cell has < 3 points).

Regimes are one-variable bins of the operating variables (fixed edges for
slip and slip angle, the distinct levels or terciles for the others).  The
dependence ranking orders the operating variables by the adjusted correlation
ratio (eta^2) of the residual over the variable's bins, with the Spearman rank
correlation as second figure.
"""

import numpy as np
from scipy import stats

from .data import OPERATING_VARIABLES

__all__ = ["bins_for", "gap_map", "dependence", "cell_stats"]

_EDGES = {
    "slip": [-1.0, -0.2, -0.05, 0.05, 0.2, 0.5, 1.0],
    "slip_angle_deg": [-90.0, -20.0, -10.0, -2.0, 2.0, 10.0, 20.0, 90.0],
}


def bins_for(var, x):
    """Bins of variable ``var`` over values ``x``: list of (lo, hi, mask)."""
    x = np.asarray(x, float)
    ok = np.isfinite(x)
    if not ok.any():
        return []
    if var in _EDGES:
        e = _EDGES[var]
        out = []
        for j in range(len(e) - 1):
            lo, hi = e[j], e[j + 1]
            m = ok & (x >= lo) & ((x < hi) if j < len(e) - 2 else (x <= hi))
            if m.any():
                out.append((lo, hi, m))
        return out
    lev = np.unique(np.round(x[ok], 9))
    if lev.size <= 6:
        return [(float(v), float(v), ok & (np.abs(x - v) <= 1e-9 * max(1.0, abs(v)))) for v in lev]
    q = np.quantile(x[ok], [0.0, 1 / 3, 2 / 3, 1.0])
    out = []
    for j in range(3):
        m = ok & (x >= q[j]) & ((x < q[j + 1]) if j < 2 else (x <= q[j + 1]))
        if m.any():
            out.append((float(q[j]), float(q[j + 1]), m))
    return out


def cell_stats(meas, model, scale):
    """Bias, NRMSE and R^2 of ``model`` against ``meas`` (arrays of one cell)."""
    r = meas - model
    out = dict(n=int(r.size), bias=float(np.mean(r) / scale), nrmse=float(np.sqrt(np.mean(r * r)) / scale),
               r2=None)
    if r.size >= 3:
        sst = float(np.sum((meas - meas.mean()) ** 2))
        if sst > 1e-12 * max(float(np.sum(meas * meas)), 1e-300):
            out["r2"] = float(1.0 - np.sum(r * r) / sst)
    return out


def gap_map(camp, pred, scales, recal=None):
    """Cells of the gap map: one entry per channel, operating variable and bin.

    Parameters
    ----------
    camp : Campaign
    pred : dict of ndarray
        Model outputs compared (the base model as given).
    scales : dict
        Channel normalisers.
    recal : dict of ndarray, optional
        Re-calibrated null predictions; adds ``bias_recal`` and ``nrmse_recal``.

    Returns
    -------
    list of dict
        ``{"channel", "regime": {var: [lo, hi]}, "n", "bias", "nrmse", "r2", ...}``.
    """
    cells = []
    for c in scales:
        m = camp.mask(c)
        for var in OPERATING_VARIABLES:
            x = camp.ops[var]
            if var == "inflation_kPa" and not np.isfinite(x[m]).all():
                continue
            for lo, hi, bm in bins_for(var, np.where(m, x, np.nan)):
                sel = bm & m
                e = cell_stats(camp.meas[c][sel], pred[c][sel], scales[c])
                e = {"channel": c, "regime": {var: [lo, hi]}, **e}
                if recal is not None:
                    r = camp.meas[c][sel] - recal[c][sel]
                    e["bias_recal"] = float(np.mean(r) / scales[c])
                    e["nrmse_recal"] = float(np.sqrt(np.mean(r * r)) / scales[c])
                cells.append(e)
    return cells


def dependence(camp, resid, scales):
    """Rank the operating variables by how much of the residual they explain.

    Parameters
    ----------
    camp : Campaign
    resid : dict of ndarray
        Residuals measured - model per channel.
    scales : dict
        Channel normalisers.

    Returns
    -------
    dict channel -> list of {"variable", "eta2_adj", "spearman", "levels"} (best first)
    """
    out = {}
    for c in scales:
        m = camp.mask(c)
        r = resid[c][m] / scales[c]
        rows = []
        for var in OPERATING_VARIABLES:
            x = camp.ops[var][m]
            if not np.isfinite(x).all() or np.unique(np.round(x, 9)).size < 2:
                continue
            bins = bins_for(var, x)
            k = len(bins)
            n = r.size
            sst = float(np.sum((r - r.mean()) ** 2))
            if k < 2 or n <= k or sst <= 0:
                continue
            ssb = sum(bm.sum() * (r[bm].mean() - r.mean()) ** 2 for _, _, bm in bins)
            eta2 = ssb / sst
            adj = 1.0 - (1.0 - eta2) * (n - 1) / (n - k)
            rho = stats.spearmanr(x, r).statistic if n >= 3 else float("nan")
            rows.append(dict(variable=var, eta2_adj=float(adj), spearman=None if not np.isfinite(rho) else float(rho),
                             levels=k))
        rows.sort(key=lambda d: -d["eta2_adj"])
        out[c] = rows
    return out
