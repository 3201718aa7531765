"""The seed's published MF and power-law fits (Tables 4.3-4.6, 5.10-5.12) as curves and table rows.

The package's copies of the seed data are ``solver/data/mf_coefficients.csv``
and ``solver/data/sinkage_power_laws.csv`` (seed units: kN, mm, kPa).

Reconstruction assumptions (docs/mf.md, "The seed's FE rows"):

* Tables 4.4-4.6 (analytical): x = slip [-] or slip angle [rad], Y normalised
  by the wheel load (eqs. 4.24, 4.26, 4.27), Mz/Fz of Table 4.6 in the seed's
  own (unstated) unit; used only as curves for the refit test.
* Table 5.11 (FE, fx): x = slip [-], Y = Fx/Fz [-] (eq. 4.24).
* Table 5.12 (FE, fy, eq. 5.20): x = slip angle in **rad** and Y = |Fy|/Fz
  (eq. 4.26, which the seed says it used).  The alternative reading (x in
  degrees, Y = Fy in kN, suggested by D ~ 10-12) contradicts the seed's text:
  it gives a lateral force that falls with load at 500 kPa and 5-6.7 kN at
  6.4 deg where the seed reports about 3.7 kN; the rad/normalised reading gives
  3.4-5.6 kN, rising with load and falling with pressure as the text says.
  The seed's D > 0 is a magnitude: the FE rows get D, A negated (docs/design.md §2,
  alpha > 0 gives Fy < 0).
"""

import math
from dataclasses import dataclass
import numpy as np

from ..seed_data import DATA_DIR, mf_fits, power_laws

__all__ = ["DATA_DIR", "SeedCurve", "seed_curves", "seed_power_laws", "fe_records"]


@dataclass
class SeedCurve:
    """One published fit regenerated as a curve.

    Attributes
    ----------
    label : str
        ``"<source> <quantity> <tire> <inflation> kPa <load> kN"``.
    quantity : str
        ``fx``, ``fy`` or ``fz`` (the seed's name for Mz/Fz).
    model : str
        Fit model to refit with (``4.23``, ``4.23-odd``, ``5.20``).
    x, y : ndarray
        Independent variable (slip [-] or slip angle [rad]) and the curve.
    coef : dict
        The seed's coefficients.
    r2_seed : float
        The R^2 the seed reports (against its simulation data).
    """

    label: str
    source: str
    quantity: str
    tire: str
    inflation_kPa: float
    load_kN: float
    model: str
    x: np.ndarray
    y: np.ndarray
    coef: dict
    r2_seed: float


def seed_curves(path=None, n=81):
    """Regenerate every fit of ``mf_coefficients.csv`` on its domain.

    fx on slip [-1, 1]; fy and fz on slip angle [0, 20 deg] in rad.

    Parameters
    ----------
    path : path, optional
        The coefficient file (default: the package copy).
    n : int
        Points per curve.

    Returns
    -------
    list of SeedCurve
    """
    from .fitting import mf_curve

    out = []
    for fit in mf_fits(path):
        c = {k: getattr(fit, k) for k in ("D", "C", "B", "E", "Sh", "Sv")}
        c["Ea"] = 0.0
        c["A"] = fit.A
        c["nb"] = fit.n
        q = fit.quantity
        if q == "fx":
            x = np.linspace(-1.0, 1.0, n)
            model = "4.23"
        else:
            x = np.linspace(0.0, math.radians(20.0), n)
            model = "5.20" if c["A"] != 0.0 else "4.23-odd"
        y = mf_curve(x, **c)
        out.append(SeedCurve(label=f"{fit.source} {q} {fit.tire} {fit.inflation_kPa} kPa {fit.load_kN} kN",
                             source=fit.source, quantity=q, tire=fit.tire,
                             inflation_kPa=float(fit.inflation_kPa), load_kN=float(fit.load_kN),
                             model=model, x=x, y=y, coef=c, r2_seed=fit.R2))
    return out


def seed_power_laws(path=None):
    """The seed's F = a x^n laws in SI: list of dicts with a [N/m^n], n, source, tire, inflation_Pa, x."""
    # the SI conversion F[N] = 1e3 a (1e3 d[m])^n is solver.seed_data's
    return [dict(source=w.source, tire=w.tire, inflation_Pa=w.inflation_Pa, x=w.x, a=w.a_SI, n=w.n, R2=w.R2)
            for w in power_laws(path)]


def fe_records(inflations_kPa=(500.0,)):
    """Table rows (source ``fe``) reconstructed from seed Tables 5.10-5.12.

    Only 500 kPa is reconstructed by default: Table 5.11's 700 kPa curves give
    Fx/Fz < 0 at every slip in [-1, 1] (-0.9 at full spin), which contradicts
    the seed's own Fig. 5.36 text (positive drawbar pull when spinning), so no
    consistent slip range can be inferred for them.

    The vertical law: total penetration d = f0 + z_e with the tire-deflection
    and soil-compaction laws of Table 5.10; each node stores the local power
    law through (d_k, L_k) with the exact local exponent
    n_k = d ln F / d ln d = d / (f0 / n_f + z_e / n_z).

    Returns
    -------
    list of dict
        Records in the table schema (:mod:`solver.mf.table`).
    """
    laws = {(r["x"], r["inflation_Pa"]): r for r in seed_power_laws() if r["source"].startswith("fe")}
    recs = []
    for fit in mf_fits():
        if not fit.source.startswith("fe") or float(fit.inflation_kPa) not in inflations_kPa:
            continue
        p = fit.inflation_Pa
        L = fit.load_N
        tl, sl = laws[("tire_deflection", p)], laws[("soil_sinkage", p)]
        f0 = (L / tl["a"]) ** (1.0 / tl["n"])
        ze = (L / sl["a"]) ** (1.0 / sl["n"])
        d = f0 + ze
        n_t = d / (f0 / tl["n"] + ze / sl["n"])
        q = fit.quantity
        sign = -1.0 if q == "fy" else 1.0
        rec = dict(quantity=q, source="fe", inflation_Pa=p, load_N=L,
                   D=sign * fit.D, C=fit.C, B=fit.B, E=fit.E,
                   Sh=fit.Sh, Sv=fit.Sv, A=sign * fit.A,
                   nb=fit.n, Ea=0.0, wB1=0.0,
                   a_total=L / d ** n_t, n_total=n_t, a_soil=sl["a"], n_soil=sl["n"],
                   x_min=-1.0 if q == "fx" else -math.radians(20.0),
                   x_max=1.0 if q == "fx" else math.radians(20.0),
                   R2=fit.R2, rmse=math.nan, max_abs=math.nan,
                   note=f"seed {fit.source.replace('fe_table_', 'Table ')} (rad, normalised; sign per docs/design.md §2)")
        recs.append(rec)
    return recs
