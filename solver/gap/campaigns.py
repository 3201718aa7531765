"""The seed's real cases rebuilt as gap campaigns (files under ``solver/data/gap/``).

* ``rolling_tests_measured.csv``: seed ch. 6.4.2, single-wheel tester pushed at
  0.25 m/s (towed, free rolling) on the test field; stabilised longitudinal
  force (resisting: Fx < 0 in docs/design.md §2 signs) and average rut depth, 4 tests.
  ``rolling_tests_fe.csv``: the seed's FE results for the same 4 tests.
* ``static_tests_measured.csv``: seed ch. 6.4.1, the wheel pressed into the
  test field at rest, 20/30/40 kN x 500/700 kPa; maximum soil plastic
  deformation (``rut_depth_m``); ``static_tests_fe.csv``: the seed's FE values.
* ``fe_longitudinal.csv``: seed Table 5.11 (eq. 4.23 fits of the FE pure
  longitudinal slip runs, Fx/Fz vs slip), 20/30 kN x 500/700 kPa, slip -0.5..0.3.
* ``fe_lateral.csv``: seed Table 5.12 (eq. 5.20 fits of the FE pure lateral slip
  runs), same conditions, slip angle 1..25 deg.

Open questions of Table 5.12 and the choice made (docs/gap.md):
the unit of x and whether Y is normalised.  Default ``"rad_normalised"``:
x in rad and Y = Fy/Fz, as eqs. (4.26) and the analytical Table 4.5 (D about
-0.85, normalised, rad).  It is the reading under which the seed's own
statements hold: Fy grows with the load and falls with the inflation pressure
(ch. 5.5.6), and the FE run at 6.4 deg stabilises near 3.72 kN (this reading
gives 3.4-5.6 kN over the four conditions).  The alternative ``"deg_kN"``
(x in degrees, Y in kN, tan evaluated on the angle in rad) makes Fy *fall* with
load and saturate by 5 deg; it is written as ``fe_lateral_deg_kN.csv`` to test
the sensitivity of the finding.  The FE tables' positive Fy is the lateral
force magnitude; the campaigns use docs/design.md §2 signs (a > 0 gives Fy < 0).

Table 5.11's slip unit is taken as the fraction (eq. 4.22) and Y = Fx/Fz
(eq. 4.24); its 700 kPa fits (C of 7.9/10.5, E of 112/166) turn back beyond
slip 0.3 and below -0.5, so the campaigns stay in [-0.5, 0.3].
Speeds: the FE runs turned the wheel at 2 rad/s (ch. 5.5.5) with r = 0.531 m,
so v = r w (1 - i) when driving and r w / (1 + i) when braking (seed slip
definitions); the lateral runs used 1.05 m/s (ch. 5.5.6).
"""

import csv
import math
from pathlib import Path

import numpy as np

from ..errors import KimaFileError
from ..mf import mf_curve
from ..seed_data import DATA_DIR, mf_fits, rolling_tests, static_tests

__all__ = ["DATA_DIR", "fe_rows", "build_all", "campaign_path", "run_real_cases"]

GAP_DIR = DATA_DIR / "gap"
_SLIPS = np.round(np.arange(-0.5, 0.3001, 0.05), 4)
_ANGLES = np.array([1.0, 2.0, 3.0, 4.0, 6.0, 8.0, 10.0, 12.5, 15.0, 17.5, 20.0, 22.5, 25.0])
_R, _OMEGA, _V_LAT = 0.531, 2.0, 1.05


def campaign_path(name):
    """Path of a shipped campaign file, e.g. ``campaign_path("fe_lateral")``."""
    p = GAP_DIR / f"{name}.csv"
    if not p.is_file():
        raise KimaFileError(f"{p}: campaign file not found")
    return p


def fe_rows(kind, interpretation="rad_normalised"):
    """Campaign rows of the FE sweeps from Tables 5.11/5.12 (list of dicts)."""
    out = []
    for r in mf_fits():
        src = r.source
        if kind == "longitudinal" and src == "fe_table_5.11":
            p, L = float(r.inflation_kPa), r.load_N
            for s in _SLIPS:
                v = _R * _OMEGA * (1 - s) if s >= 0 else _R * _OMEGA / (1 + s)
                fx = L * float(mf_curve(s, r.D, r.C, r.B, r.E, Sh=r.Sh, Sv=r.Sv))   # eq. (4.24): Fx = Fz * fx
                out.append(dict(load_N=L, slip=float(s), slip_angle_deg=0.0, inflation_kPa=p,
                                speed_mps=round(v, 6), group=f"{L / 1e3:g}kN_{p:g}kPa", Fx_N=round(fx, 3)))
        if kind == "lateral" and src == "fe_table_5.12":
            p, L = float(r.inflation_kPa), r.load_N
            for a in _ANGLES:
                if interpretation == "rad_normalised":
                    mag = L * float(mf_curve(math.radians(a), r.D, r.C, r.B, r.E, A=r.A, nb=r.n))  # eq. (5.20)
                elif interpretation == "deg_kN":
                    # eq. (4.23) in degrees plus the bulldozing term A (tan x)^n of the angle in rad
                    # (the same implementation with D = 0 gives that term alone)
                    mag = 1e3 * float(mf_curve(a, r.D, r.C, r.B, r.E)
                                      + mf_curve(math.radians(a), 0.0, r.C, r.B, r.E, A=r.A, nb=r.n))
                else:
                    raise ValueError(interpretation)
                out.append(dict(load_N=L, slip=0.0, slip_angle_deg=float(a), inflation_kPa=p, speed_mps=_V_LAT,
                                group=f"{L / 1e3:g}kN_{p:g}kPa", Fy_N=round(-mag, 3)))
    return out


def _rolling_rows(which):
    out = []
    for r in rolling_tests():
        fx = r.Fx_measured_N if which == "measured" else r.Fx_fe_N
        rut = r.rut_depth_measured_m if which == "measured" else r.rut_depth_fe_m
        out.append(dict(load_N=r.load_N, slip=0.0, slip_angle_deg=0.0, inflation_kPa=r.inflation_Pa / 1e3,
                        speed_mps=0.25, towed=1, group=f"{r.load_N / 1e3:g}kN_{r.inflation_Pa / 1e3:g}kPa",
                        Fx_N=round(-fx, 3), rut_depth_m=rut))
    return out


def _static_rows(which):
    out = []
    for r in static_tests():
        if r.test != "soil_max_plastic_deformation":
            continue
        L, p = r.load_N, r.inflation_Pa / 1e3
        rut = r.measured if which == "measured" else r.fe
        out.append(dict(load_N=L, slip=0.0, slip_angle_deg=0.0, inflation_kPa=p, speed_mps=0.0, towed=0,
                        group=f"static_{L / 1e3:g}kN_{p:g}kPa", rut_depth_m=round(rut, 6)))
    return out


_HEAD = {
    "rolling_tests_measured": ["seed ch. 6.4.2 rolling tests, measured: single-wheel tester pushed at 0.25 m/s, towed",
                               "(free rolling: towed=1, the base solves My = 0 for the slip), test-field soil.",
                               "Fx_N: stabilised longitudinal force, resisting (< 0); rut_depth_m: average footprint depth.",
                               "Built by solver.gap.campaigns.build_all() from solver/data/measured_rolling_tests.csv."],
    "static_tests_measured": ["seed ch. 6.4.1 static sinking tests, measured (Kinect scan): the wheel pressed into the",
                              "test field at rest (speed 0: the base's static, symmetric contact), 20/30/40 kN x 500/700 kPa.",
                              "rut_depth_m: maximum soil plastic deformation after unloading. The total deformation vs load",
                              "(seed Fig. 6.26) is a figure only, not tabulated, so it is not part of the campaign.",
                              "Built by solver.gap.campaigns.build_all() from solver/data/measured_static_tests.csv."],
    "static_tests_fe": ["seed ch. 6.4.1 static sinking tests, the seed's FE results (see static_tests_measured)."],
    "rolling_tests_fe": ["seed ch. 6.4.2 rolling tests, the seed's FE results for the same 4 tests (see rolling_tests_measured)."],
    "fe_longitudinal": ["seed Table 5.11 (eq. 4.23 fits of the FE pure-longitudinal-slip runs), Fx = Fz fx(slip),",
                        "slip as a fraction, -0.5..0.3 (the 700 kPa fits turn back outside). speed = r w (1-i) or r w/(1+i),",
                        "w = 2 rad/s. Built by solver.gap.campaigns.build_all()."],
    "fe_lateral": ["seed Table 5.12 (eq. 5.20 fits of the FE pure-lateral-slip runs), reading x in rad and Y = Fy/Fz",
                   "(see solver/gap/campaigns.py and docs/gap.md); Fy_N in docs/design.md §2 signs (alpha > 0 -> Fy < 0).",
                   "Built by solver.gap.campaigns.build_all()."],
    "fe_lateral_deg_kN": ["seed Table 5.12 read the other way: x in degrees, Y in kN (tan of the angle in rad).",
                          "Sensitivity case only; see docs/gap.md. Built by solver.gap.campaigns.build_all()."],
}


def _write(path, rows, head):
    cols = list(rows[0])
    with open(path, "w", newline="") as fh:
        for h in head:
            fh.write(f"# {h}\n")
        w = csv.DictWriter(fh, fieldnames=cols, lineterminator="\n")
        w.writeheader()
        for r in rows:
            w.writerow(r)


def build_all(out=None):
    """Write every campaign file into ``out`` (default ``solver/data/gap``); returns the paths."""
    out = Path(out) if out is not None else GAP_DIR
    out.mkdir(parents=True, exist_ok=True)
    files = {
        "rolling_tests_measured": _rolling_rows("measured"),
        "rolling_tests_fe": _rolling_rows("fe"),
        "static_tests_measured": _static_rows("measured"),
        "static_tests_fe": _static_rows("fe"),
        "fe_longitudinal": fe_rows("longitudinal"),
        "fe_lateral": fe_rows("lateral", "rad_normalised"),
        "fe_lateral_deg_kN": fe_rows("lateral", "deg_kN"),
    }
    paths = []
    for name, rows in files.items():
        p = out / f"{name}.csv"
        _write(p, rows, _HEAD[name])
        paths.append(p)
    return paths


def run_real_cases(out, show_plot=False, cases=("measured", "rolling", "fe", "fe_deg_kN")):
    """Diagnose the seed's real cases against KIMA and write their reports (docs/gap.md).

    Parameters
    ----------
    out : str or Path
        Folder; each case writes ``out/<case>/report.json``, ``report.md`` and PNGs.
    show_plot : bool
        Show the parity plot of each case on screen (needs a GUI backend).
    cases : tuple of str
        ``"measured"`` (measured rolling + static sinking tests, base as given with the
        pressure-dependent tire, 3 % noise level), ``"rolling"`` (rolling tests only),
        ``"fe"`` (Tables 5.11 + 5.12, default settings), ``"fe_deg_kN"`` (the other reading of
        Table 5.12, sensitivity).

    Returns
    -------
    dict
        Case name -> report dict.
    """
    from . import run_gap
    from .base import KimaBase
    from .diagnose import GapConfig

    out = Path(out)
    runs = {
        "rolling": ([campaign_path("rolling_tests_measured")], GapConfig(recalibrate=(), noise_frac=0.03)),
        "measured": ([campaign_path("rolling_tests_measured"), campaign_path("static_tests_measured")],
                     GapConfig(recalibrate=(), noise_frac=0.03)),
        "fe": ([campaign_path("fe_longitudinal"), campaign_path("fe_lateral")], GapConfig()),
        "fe_deg_kN": ([campaign_path("fe_longitudinal"), campaign_path("fe_lateral_deg_kN")], GapConfig()),
    }
    reps = {}
    for name in cases:
        paths, cfg = runs[name]
        reps[name] = run_gap(paths, out / name, base=KimaBase(), config=cfg)
        if show_plot:  # pragma: no cover - interactive only
            import matplotlib.image as mpimg
            import matplotlib.pyplot as plt

            plt.imshow(mpimg.imread(out / name / "parity.png"))
            plt.axis("off")
            plt.show()
    return reps
