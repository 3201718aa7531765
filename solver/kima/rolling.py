"""The seed's measured rolling tests (ch. 6.4.2) re-predicted by ``steady_state`` for given soils.

For comparing soil property files (e.g. the FE calibrations of ``kima fe calibrate``,
docs/fe_calibration.md) with the seed's Table 7.1/7.2 soil on the four towed tests.

Command line: ``python -m solver.kima.rolling SOIL.toml [MORE.toml ...]``.
"""

import argparse
import math
import sys

from .._io import read_commented_csv
from ..model import Soil, Tire
from .api import steady_state

__all__ = ["repredict_rolling", "main"]


def repredict_rolling(soils, speed=0.25, mode="deformable"):
    """The seed's measured rolling tests (ch. 6.4.2) re-predicted by ``steady_state``.

    Towed, free-rolling wheel (My = 0, slip solved by Brent's method), tire of
    seed Table 4.1 at the test's inflation pressure, 0.25 m/s.

    Parameters
    ----------
    soils : dict
        label -> :class:`Soil`.
    speed : float
        Travel speed [m/s].
    mode : str
        KIMA tire mode.

    Returns
    -------
    list of dict
        One row per test: load [N], inflation [Pa], measured Fx [N] (resisting,
        < 0) and rut depth [m], and per soil ``Fx_N``, ``rut_depth_m``,
        ``sinkage_m``, ``slip``.
    """
    from scipy.optimize import brentq

    rows = []
    for r in read_commented_csv("measured_rolling_tests.csv"):
        load, infl = float(r["load_kN"]) * 1e3, float(r["inflation_kPa"]) * 1e3
        row = {"load_N": load, "inflation_Pa": infl, "Fx_measured_N": -float(r["Fx_measured_kN"]) * 1e3,
               "rut_measured_m": float(r["rut_depth_measured_mm"]) * 1e-3,
               "Fx_fe_seed_N": -float(r["Fx_fe_kN"]) * 1e3, "rut_fe_seed_m": float(r["rut_depth_fe_mm"]) * 1e-3}
        tire = Tire.bridgestone_10_00_20(inflation_pressure=infl)
        for label, soil in soils.items():
            def my(s):
                return steady_state(tire, soil, load, slip=s, speed=speed, mode=mode, allow_clamped=True).My

            lo, hi = -0.6, 0.4
            try:
                slip = brentq(my, lo, hi, xtol=1e-8) if my(lo) * my(hi) < 0 else float("nan")
            except ValueError:
                slip = float("nan")
            res = steady_state(tire, soil, load, slip=slip if math.isfinite(slip) else 0.0, speed=speed, mode=mode,
                               allow_clamped=True)
            row[label] = {"slip": slip, "Fx_N": res.Fx, "rut_depth_m": res.rut_depth, "sinkage_m": res.sinkage,
                          "clamped": bool(res.clamped)}
        rows.append(row)
    return rows



def main(argv=None):
    """Print the rolling tests next to the predictions with each soil file (and the seed's soil)."""
    ap = argparse.ArgumentParser(prog="python -m solver.kima.rolling", description=__doc__.splitlines()[0])
    ap.add_argument("soils", nargs="+", help="Soil property files (TOML)")
    a = ap.parse_args(argv)
    soils = {p: Soil.from_toml(p) for p in a.soils}
    soils["seed Tables 7.1/7.2"] = Soil.test_field()
    for r in repredict_rolling(soils):
        print(f"{r['load_N'] / 1e3:.0f} kN {r['inflation_Pa'] / 1e3:.0f} kPa: measured Fx {r['Fx_measured_N'] / 1e3:.2f} kN "
              f"rut {r['rut_measured_m'] * 1e3:.1f} mm | " + " | ".join(
                  f"{k}: Fx {r[k]['Fx_N'] / 1e3:.2f} kN rut {r[k]['rut_depth_m'] * 1e3:.1f} mm sinkage "
                  f"{r[k]['sinkage_m'] * 1e3:.1f} mm" for k in soils))
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
