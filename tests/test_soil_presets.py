"""The test-field soil presets (docs/model.md "Soil presets"): ``test_field`` is the project's deep FE
calibration read from its package file, ``test_field_seed`` the seed's Tables 7.1/7.2, and each place
that means one of them names it (gap defaults: the seed's; scenarios, demo, rolling tests: the project's).

Expectations come from the shipped files themselves (read here with ``tomllib``, not through
``Soil.from_toml``), from seed tables or from ``steady_state``: the calibration file may be
regenerated, so no value of it is written here."""

import json
import math
import tomllib
from pathlib import Path

import pytest
from scipy.optimize import brentq

from solver import steady_state
from solver._io import DATA_DIR
from solver.model import TEST_FIELD_FILE, Soil, Tire

REPO = Path(__file__).resolve().parents[1]
SOIL_FIELDS = ("kc", "kphi", "n", "c", "phi", "Kx", "Ky", "cs", "kr", "c1", "c2", "ku", "reload_damping")
ROLLING = ("34kN_500kPa", "41kN_500kPa", "34kN_700kPa", "41kN_700kPa")


def _file_values():
    with open(DATA_DIR / TEST_FIELD_FILE, "rb") as fh:
        return tomllib.load(fh)["soil"]


def test_test_field_preset_is_the_shipped_deep_calibration():
    raw = _file_values()
    s = Soil.test_field()
    for f in SOIL_FIELDS:
        assert getattr(s, f) == raw[f], f                 # SI keys, taken as the file gives them
    assert s.name == "test_field"                          # the preset's name, not the file's label
    assert "deep" in raw["source"] and TEST_FIELD_FILE.endswith("_deep.toml")
    # overrides act on the file's soil; the seed's soil is a different one
    assert Soil.test_field(kr=0.3) == s.replace(kr=0.3)
    seed = Soil.test_field_seed()
    assert seed.name == "test_field_seed"
    assert (s.kc, s.kphi, s.n, s.Kx) != (seed.kc, seed.kphi, seed.n, seed.Kx)


def test_property_files_name_either_test_field_preset(tmp_path):
    for base in ("test_field", "test_field_seed"):
        p = tmp_path / f"{base}.toml"
        p.write_text(f'[soil]\nbase = "{base}"\nc_kPa = 7.0\n')
        assert Soil.from_toml(p) == Soil.presets()[base](c=7e3)


def test_fmu_soil_file_of_the_test_field_is_the_preset():
    from solver.fmu.runtime import load_soil_file

    assert load_soil_file(TEST_FIELD_FILE).replace(name="test_field") == Soil.test_field()


def test_gap_defaults_are_the_seed_soil(tmp_path):
    """The documented gap cases diagnose the seed's model: their default base soil is named
    ``test_field_seed`` (docs/gap.md); ``--soil test_field`` gives the project's calibration."""
    import argparse

    from solver.gap.base import ClosedFormBase, KimaBase
    from solver.gap.cli import make_base_from_args, register

    assert KimaBase().soil == Soil.test_field_seed() and ClosedFormBase().soil == Soil.test_field_seed()
    ap = argparse.ArgumentParser()
    register(ap.add_subparsers())
    args = ap.parse_args(["gap", "x.csv", "--out", str(tmp_path)])
    assert make_base_from_args(args).soil == Soil.test_field_seed()
    args = ap.parse_args(["gap", "x.csv", "--out", str(tmp_path), "--soil", "test_field"])
    assert make_base_from_args(args).soil == Soil.test_field()


@pytest.mark.parametrize("name", ROLLING)
def test_rolling_scenarios_run_on_the_test_field_preset(name):
    from solver.cosim.scenario import build_variant, load_scenario

    scn = load_scenario(REPO / "scenarios" / f"single_wheel_{name}.toml")
    (tables,) = [t for _, t in scn.variants]
    assert build_variant(scn, tables, backend="direct")["soil"] == Soil.test_field()


def _free_rolling(tire, soil, load, speed):
    def my(s):
        return steady_state(tire, soil, load, slip=s, speed=speed, mode="deformable").My

    return brentq(my, -0.6, 0.4, xtol=1e-10)


def test_towed_41kN_700kPa_reaches_the_free_rolling_steady_state():
    """With the scenario's master settings the towed wheel on the test_field soil settles on the
    free-rolling steady state of ``steady_state`` and stays there (a calibration whose Fx(slip) is
    nearly a step made this wheel chatter: docs/cosim.md §6)."""
    import numpy as np

    from solver.cosim.scenario import run_scenario

    s = run_scenario(REPO / "scenarios" / "single_wheel_41kN_700kPa.toml", None, backend="direct",
                     progress=False, plots=False)
    res = s["results"]["base"]
    fx = np.asarray(res["wheel.Fx"])[res.window(6.0)]
    tire = Tire.bridgestone_10_00_20(inflation_pressure=700e3)
    slip = _free_rolling(tire, Soil.test_field(), 41e3, 0.25)
    ref = steady_state(tire, Soil.test_field(), 41e3, slip=slip, speed=0.25, mode="deformable")
    assert s["steady"]["Fx"] == pytest.approx(ref.Fx, rel=0.01)
    assert s["steady"]["rut_depth"] == pytest.approx(ref.rut_depth, rel=0.02)
    assert np.ptp(fx) < 0.01 * abs(ref.Fx)                      # no chatter in the steady window
    assert abs(s["variants"]["base"]["energy"]["residual_rel"]) < 0.01


def test_rolling_repredict_command_names_the_soils(capsys):
    from solver.kima.rolling import main

    assert main(["--preset", "test_field", "--markdown"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert "test_field: Fx / rut / sinkage" in out[0] and "seed Tables 7.1/7.2" in out[0]   # the seed always shown
    table = [ln for ln in out if ln.startswith("|")]
    assert len(table) == 2 + 4 and "| 41 kN, 700 kPa | -10.08 kN / 39.2 mm |" in table[-1]  # seed ch. 6.4.2 values
    assert [ln.split(":")[0] for ln in out if ln.startswith("- ")] == ["- test_field", "- seed Tables 7.1/7.2"]
    assert main(["--preset", "test_field_seed", "--markdown"]) == 0
    assert "seed Tables 7.1/7.2" not in capsys.readouterr().out                          # not twice
    assert main(["--preset", "nope"]) == 1
    err = capsys.readouterr().err
    assert "--preset" in err and "test_field_seed" in err


def test_kima_model_steady_takes_both_presets(capsys):
    from solver.cli import main

    for name in ("test_field", "test_field_seed"):
        assert main(["model", "steady", "--load", "30e3", "--slip", "0.1", "--soil", name]) == 0
        d = json.loads(capsys.readouterr().out)
        ref = steady_state(Tire.bridgestone_10_00_20(), Soil.presets()[name](), 30e3, slip=0.1, speed=1.0,
                           mode="deformable")
        assert d["Fx"] == pytest.approx(ref.Fx, rel=1e-9) and d["sinkage"] == pytest.approx(ref.sinkage, rel=1e-9)
        assert math.isfinite(d["Fz"])


def test_rolling_table_rows_and_errors(capsys):
    """The docs/cosim.md §6 table: relative errors are model / measured - 1 of the rows given; an
    unknown soil is a one-line error (exit 1)."""
    from solver.cosim.rolling_table import ROLLING_SCENARIOS, main, rolling_markdown

    assert [p.name for p in ROLLING_SCENARIOS] == [f"single_wheel_{n}.toml" for n in ROLLING]
    assert all(p.is_file() for p in ROLLING_SCENARIOS)
    row = {"Fz_N": 34e3, "inflation_Pa": 500e3, "Kt_N_per_m": 773e3, "Fx_N": -12e3, "Fx_measured_N": 8e3,
           "Fx_fe_N": 6.38e3, "rut_depth_m": 0.015, "rut_measured_m": 0.030, "sinkage_m": 0.02, "slip": -0.01,
           "residual_rel": 0.001, "soil": "x", "backend": "direct"}
    md = rolling_markdown([row])
    assert "- resisting force: +50 %;" in md and "- rut depth: -50 %." in md
    assert "| 34 kN, 500 kPa (K_t 773 kN/m) | 12.00 | 8.00 | 6.38 | 15.0 | 30.0 | 20.0 | -0.0100 | +0.10 % |" in md
    assert main(["--soil", "no_such_soil", "--quiet"]) == 1
    assert "no_such_soil" in capsys.readouterr().err
