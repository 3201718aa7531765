"""The seed's rolling tests (ch. 6.4.2) as co-simulations: the table docs/cosim.md §6 quotes.

Runs the four ``scenarios/single_wheel_*.toml`` (towed wheel on the single-wheel tester, 0.25 m/s)
and prints one Markdown row per test: the model's steady resisting force, rut depth, sinkage and
slip next to the measured values and the seed's FE values (``measured_rolling_tests.csv``), the
relative errors and the energy-audit residual of the run.

Command line (the soil defaults to each scenario's own, the ``test_field`` preset)::

    python -m solver.cosim.rolling_table [--soil PRESET|FILE] [--backend fmu|direct]
"""

import argparse
import sys

from .cli import DEFAULT_SCENARIO

__all__ = ["ROLLING_SCENARIOS", "rolling_rows", "rolling_markdown", "main"]

#: The four rolling-test scenarios, in the order of ``measured_rolling_tests.csv``.
ROLLING_SCENARIOS = tuple(DEFAULT_SCENARIO.with_name(f"single_wheel_{n}.toml")
                          for n in ("34kN_500kPa", "41kN_500kPa", "34kN_700kPa", "41kN_700kPa"))


def rolling_rows(soil=None, backend=None, progress=False):
    """Run the four rolling-test scenarios; one dict per test (SI units).

    Parameters
    ----------
    soil : str or Path, optional
        Soil preset name or ``Soil`` file for every run (default: the scenarios' own).
    backend : str, optional
        ``"fmu"`` or ``"direct"`` (default: the scenarios' ``[master] backend``).
    progress : bool
        Progress bars on stderr.

    Returns
    -------
    list of dict
        ``scenario``, ``inflation_Pa``, ``Kt_N_per_m``, ``soil``, ``backend``, ``Fx_N`` (model, < 0
        resists), ``Fz_N``, ``rut_depth_m``, ``sinkage_m``, ``slip``, the measured and seed-FE values
        (``Fx_measured_N``, ``rut_measured_m``, ``Fx_fe_N``, ``rut_fe_m``, positive magnitudes)
        and the audit's ``residual_rel``.
    """
    from .scenario import run_scenario

    rows = []
    for path in ROLLING_SCENARIOS:
        s = run_scenario(path, None, backend=backend, progress=progress, plots=False, soil=soil)
        (v,) = s["variants"].values()
        st, m = s["steady"], s["measured"]
        rows.append({"scenario": s["scenario"], "inflation_Pa": v["tire"]["inflation_pressure"], "Kt_N_per_m": v["tire"]["Kt"],
                     "soil": v["soil"], "backend": v["backend"], "Fx_N": st["Fx"], "rut_depth_m": st["rut_depth"],
                     "sinkage_m": st["sinkage"], "slip": st["slip"], "Fz_N": st["Fz"],
                     "Fx_measured_N": m["Fx_measured"], "rut_measured_m": m["rut_depth_measured"],
                     "Fx_fe_N": m["Fx_fe"], "rut_fe_m": m["rut_depth_fe"],
                     "residual_rel": v["energy"]["residual_rel"]})
    return rows


def rolling_markdown(rows):
    """The Markdown table and the relative-error lines of :func:`rolling_rows`."""
    lines = ["| load, pressure | −Fx model [kN] | Fx measured [kN] | Fx seed FE [kN] | rut model [mm] | "
             "rut measured [mm] | sinkage model [mm] | slip model | energy residual |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['Fz_N'] / 1e3:.0f} kN, {r['inflation_Pa'] / 1e3:.0f} kPa (K_t {r['Kt_N_per_m'] / 1e3:.0f} "
                     f"kN/m) | {-r['Fx_N'] / 1e3:.2f} | {r['Fx_measured_N'] / 1e3:.2f} | {r['Fx_fe_N'] / 1e3:.2f} | "
                     f"{r['rut_depth_m'] * 1e3:.1f} | {r['rut_measured_m'] * 1e3:.1f} | {r['sinkage_m'] * 1e3:.1f} | "
                     f"{r['slip']:.4f} | {100 * r['residual_rel']:+.2f} % |")
    fx = ", ".join(f"{100 * (-r['Fx_N'] / r['Fx_measured_N'] - 1):+.0f} %" for r in rows)
    rut = ", ".join(f"{100 * (r['rut_depth_m'] / r['rut_measured_m'] - 1):+.0f} %" for r in rows)
    lines += ["", f"Relative errors (model vs measured), soil `{rows[0]['soil']}`, backend {rows[0]['backend']}:", "",
              f"- resisting force: {fx};", f"- rut depth: {rut}."]
    return "\n".join(lines)


def main(argv=None):
    """Run the four rolling-test scenarios and print the docs/cosim.md §6 table."""
    from ..errors import KimaError

    ap = argparse.ArgumentParser(prog="python -m solver.cosim.rolling_table", description=__doc__.splitlines()[0])
    ap.add_argument("--soil", help="soil preset or Soil file for every run (default: the scenarios' own)")
    ap.add_argument("--backend", choices=("fmu", "direct"), help="default: the scenarios' [master] backend")
    ap.add_argument("--quiet", action="store_true", help="no progress bars")
    a = ap.parse_args(argv)
    try:
        rows = rolling_rows(a.soil, a.backend, progress=not a.quiet)
    except KimaError as exc:
        print(f"{ap.prog}: error: {exc}", file=sys.stderr)
        return 1
    print(rolling_markdown(rows))
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
