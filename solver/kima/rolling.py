"""The seed's measured rolling tests (ch. 6.4.2) re-predicted by ``steady_state`` for given soils.

For comparing soil property files (e.g. the FE calibrations of ``kima fe calibrate``,
docs/fe_calibration.md) and soil presets with the seed's Table 7.1/7.2 soil on the four towed tests.

Command line: ``python -m solver.kima.rolling [SOIL.toml ...] [--preset NAME ...] [--markdown]
[--params]``; ``--markdown`` prints the tables docs/model.md "Soil presets" quotes.
"""

import argparse
import math
import sys

from .._io import read_commented_csv
from ..errors import KimaError, KimaValueError
from ..model import Soil, Tire
from .api import steady_state

__all__ = ["repredict_rolling", "params_markdown", "rolling_markdown", "plot_slip_curves", "main"]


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



def _soils_from_args(files, presets):
    """label -> Soil: the files, then the presets, then the seed's soil (always shown)."""
    soils = {p: Soil.from_toml(p) for p in files}
    table = Soil.presets()
    for name in presets:
        if name not in table:
            raise KimaValueError("--preset", f"must be one of {sorted(table)}, got {name!r}")
        soils[name] = table[name]()
    if "test_field_seed" not in presets:
        soils["seed Tables 7.1/7.2"] = Soil.test_field_seed()
    return soils


def params_markdown(soils):
    """Markdown table of the soils' parameters in the seed's units (kPa, mm, degrees).

    >>> print(params_markdown({"seed": Soil.test_field_seed()}).splitlines()[2])
    | seed | 51.6 | 1359 | 0.882 | 5.80 | 21.6 | 43.7 | 43.7 | 413 | 0.15 | 0.40 | 0.15 | 30.0 | 0.50 |
    """
    head = ("| soil | k_c [kPa/m^(n-1)] | k_phi [kPa/m^n] | n | c [kPa] | phi [deg] | K_x [mm] | K_y [mm] "
            "| c_s [N s/m] | k_r | c1 | c2 | k_u [MPa/m] | c_h [s/m] |")
    lines = [head, "|" + "---|" * head.count(" |")]
    for label, s in soils.items():
        lines.append(f"| {label} | {s.kc / 1e3:.1f} | {s.kphi / 1e3:.0f} | {s.n:.3f} | {s.c / 1e3:.2f} | "
                     f"{math.degrees(s.phi):.1f} | {s.Kx * 1e3:.3g} | {s.Ky * 1e3:.3g} | {s.cs:.0f} | {s.kr:.2f} | "
                     f"{s.c1:.2f} | {s.c2:.2f} | {s.ku / 1e6:.1f} | {s.reload_damping:.2f} |")
    return "\n".join(lines)


def rolling_markdown(rows, labels):
    """Markdown table of :func:`repredict_rolling` rows: measured Fx / rut, then per soil
    Fx [kN] / rut depth [mm] / sinkage [mm] (a clamped or unsolved point is marked)."""
    head = "| test | measured Fx / rut | " + " | ".join(f"{k}: Fx / rut / sinkage" for k in labels) + " |"
    lines = [head, "|" + "---|" * (2 + len(labels))]
    for r in rows:
        cells = []
        for k in labels:
            q = r[k]
            mark = " (clamped)" if q["clamped"] else " (no free-rolling slip)" if not math.isfinite(q["slip"]) else ""
            cells.append(f"{q['Fx_N'] / 1e3:.2f} kN / {q['rut_depth_m'] * 1e3:.1f} / {q['sinkage_m'] * 1e3:.1f} mm{mark}")
        lines.append(f"| {r['load_N'] / 1e3:.0f} kN, {r['inflation_Pa'] / 1e3:.0f} kPa | "
                     f"{r['Fx_measured_N'] / 1e3:.2f} kN / {r['rut_measured_m'] * 1e3:.1f} mm | " + " | ".join(cells) + " |")
    lines.append("")
    for k in labels:
        rut = [r[k]["rut_depth_m"] / r["rut_measured_m"] for r in rows]
        fx = [100.0 * (r[k]["Fx_N"] / r["Fx_measured_N"] - 1.0) for r in rows]
        lines.append(f"- {k}: rut / measured {min(rut):.2f}-{max(rut):.2f}, towed force {min(fx):+.0f} … "
                     f"{max(fx):+.0f} % vs measured")
    return "\n".join(lines)


def plot_slip_curves(soils, png, load=34e3, inflation=500e3, speed=0.25, mode="deformable"):
    """PNG of the steady Fx, My and sinkage against the slip for each soil (the rolling tests' tire).

    Shows how the shear modulus K_x shapes the slip curve: Janosi-Hanamoto's
    tau = tau_max (1 - exp(-j / K_x)) (seed eq. 4.9) reaches 95 % of tau_max at
    j = 3 K_x, i.e. at a slip of about 3 K_x / l for a contact of length l.

    Parameters
    ----------
    soils : dict
        label -> :class:`Soil`.
    png : str or Path
        Output file.
    load, inflation, speed : float
        Wheel load [N], inflation pressure [Pa], travel speed [m/s].
    mode : str
        KIMA tire mode.
    """
    import matplotlib
    import numpy as np

    from .api import sweep

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    slips = np.concatenate([-np.geomspace(0.6, 1e-4, 60), [0.0], np.geomspace(1e-4, 0.6, 60)])
    tire = Tire.bridgestone_10_00_20(inflation_pressure=inflation)
    fig, axs = plt.subplots(1, 3, figsize=(13, 4.2), constrained_layout=True)
    for label, soil in soils.items():
        r = sweep(tire, soil, load, slips, 0.0, speed, mode=mode, allow_clamped=True)
        for ax, y, k in zip(axs, (r.Fx / 1e3, r.My / 1e3, r.sinkage * 1e3), ("Fx", "My", "sinkage")):
            ax.plot(slips, y, label=f"{label} (K_x {soil.Kx * 1e3:.3g} mm)")
    for ax, yl in zip(axs, ("Fx [kN]", "My [kN m]", "sinkage [mm]")):
        ax.set_xscale("symlog", linthresh=1e-3)
        ticks = [-0.1, -0.01, -0.001, 0.0, 0.001, 0.01, 0.1]
        ax.set_xticks(ticks, [f"{t:g}" for t in ticks], fontsize=8)
        ax.set_xlabel("slip [-] (linear within ±0.001)")
        ax.set_ylabel(yl)
        ax.grid(alpha=0.3)
        ax.axvline(0.0, color="k", lw=0.5)
    axs[0].legend(fontsize=8)
    fig.suptitle(f"steady state against slip: {load / 1e3:.0f} kN, {inflation / 1e3:.0f} kPa, {speed} m/s, {mode}")
    fig.savefig(png, dpi=110)
    plt.close(fig)
    return png


def main(argv=None):
    """Print the rolling tests next to the predictions with each soil (and the seed's soil)."""
    ap = argparse.ArgumentParser(prog="python -m solver.kima.rolling", description=__doc__.splitlines()[0])
    ap.add_argument("soils", nargs="*", help="Soil property files (TOML)")
    ap.add_argument("--preset", action="append", default=[],
                    help=f"a Soil preset by name, repeatable ({', '.join(sorted(Soil.presets()))})")
    ap.add_argument("--markdown", action="store_true", help="print Markdown tables (the ones the docs quote)")
    ap.add_argument("--params", action="store_true", help="also print the soils' parameters")
    ap.add_argument("--plot", help="also write a PNG of Fx, My, sinkage against the slip at 34 kN, 500 kPa")
    a = ap.parse_args(argv)
    try:
        soils = _soils_from_args(a.soils, a.preset)
    except KimaError as exc:
        print(f"{ap.prog}: error: {exc}", file=sys.stderr)
        return 1
    rows = repredict_rolling(soils)
    if a.plot:
        plot_slip_curves(soils, a.plot)
    if a.params:
        print(params_markdown(soils) + "\n")
    if a.markdown:
        print(rolling_markdown(rows, list(soils)))
        return 0
    for r in rows:
        print(f"{r['load_N'] / 1e3:.0f} kN {r['inflation_Pa'] / 1e3:.0f} kPa: measured Fx {r['Fx_measured_N'] / 1e3:.2f} kN "
              f"rut {r['rut_measured_m'] * 1e3:.1f} mm | " + " | ".join(
                  f"{k}: Fx {r[k]['Fx_N'] / 1e3:.2f} kN rut {r[k]['rut_depth_m'] * 1e3:.1f} mm sinkage "
                  f"{r[k]['sinkage_m'] * 1e3:.1f} mm" for k in soils))
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
