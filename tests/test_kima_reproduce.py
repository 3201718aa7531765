"""Seed reproduction and identification of kr, c1, c2 (solver.kima.identify / reproduce / cli).

Fast (~15-25 s): the full multi-start identification is not rerun here; the
shipped preset is checked to be a minimum of the documented objective and to
beat the Table 4.2 defaults, and one short single-start fit must improve on its start.
"""

import json
import math
import tomllib

import numpy as np
import pytest

from solver import KimaFileError, KimaValueError, Soil, Tire, sweep
from solver.cli import main as kima_main
from solver.mf import mf_curve as magic_formula  # the one eq. (4.23) implementation
from solver.kima.identify import (PARAM_NAMES, PRESET_PATH, IdentifyConfig, identify,
                                  residuals, seed_targets)
from solver.kima.reproduce import reproduce

TIRE = Tire.bridgestone_10_00_20()
BASE = Soil.upland_sandy_loam()


@pytest.fixture(scope="module")
def preset():
    return Soil.from_toml(PRESET_PATH)


@pytest.fixture(scope="module")
def targets():
    return seed_targets(IdentifyConfig())


def _cost(theta, targets, cfg=None):
    r = residuals(theta, TIRE, BASE, targets, cfg or IdentifyConfig())
    return 0.5 * float(r @ r)


# ------------------------------------------------------------ the preset file
def test_preset_file_loads_and_only_changes_the_identified_constants(preset):
    with open(PRESET_PATH, "rb") as fh:
        raw = tomllib.load(fh)["soil"]
    assert "Tables 4.3-4.6" in raw["source"]
    assert raw["name"] == preset.name == "upland_sandy_loam_identified"
    for f in ("kc", "kphi", "n", "c", "phi", "Kx", "Ky", "cs", "ku"):
        assert getattr(preset, f) == pytest.approx(getattr(BASE, f), rel=1e-12), f
    cfg = IdentifyConfig()
    for p in PARAM_NAMES:
        lo, hi = cfg.bounds[p]
        assert lo <= getattr(preset, p) <= hi
    assert any(getattr(preset, p) != getattr(BASE, p) for p in PARAM_NAMES)


# ------------------------------------------------------------ seed targets
def test_seed_targets_invert_the_power_laws_and_mf_is_odd(targets):
    laws = {"rigid": (0.01902, 1.494), "deformable": (0.02755, 1.449)}  # seed Table 4.3
    for t in targets:
        if t.name == "sinkage_total":
            a, n = laws[t.mode]
            np.testing.assert_allclose(a * (t.y * 1e3) ** n, t.x / 1e3, rtol=1e-12)
        if t.name == "sinkage_soil":
            np.testing.assert_allclose(0.01746 * (t.y * 1e3) ** 1.631, t.x / 1e3, rtol=1e-12)
    x = np.linspace(-0.3, 0.3, 7)
    np.testing.assert_allclose(magic_formula(x, -0.845, 1.788, 3.421, 1.134),
                               -magic_formula(-x, -0.845, 1.788, 3.421, 1.134), atol=1e-15)
    # BCD is the slope at the origin (seed text after eq. 4.23)
    h = 1e-7
    slope = magic_formula(h, 2.0, 1.3, 4.0, 0.5) / h
    assert slope == pytest.approx(4.0 * 1.3 * 2.0, rel=1e-5)


def test_slip_angle_unit_of_tables_4_5_is_rad(targets):
    """With x in rad |Fy|/Fz rises smoothly to |D| (peak near 20 deg); with x in deg it changes sign."""
    for t in targets:
        if t.name != "fy":
            continue
        assert np.all(np.diff(t.y) < 1e-3) and np.all(t.y < 0.0), t.label  # MF peak near 20 deg
        assert abs(t.y[-1]) < 0.86
    deg = magic_formula(np.array([1.0, 2.0, 3.0]), -0.857, 4.517, 1.155, 2.704)  # rigid 30 kN in deg
    assert np.any(np.sign(deg) != np.sign(deg[0]))


# ------------------------------------------------------------ identification
def test_identified_preset_beats_defaults_on_every_used_group(preset, targets):
    cfg = IdentifyConfig()
    theta = [getattr(preset, p) for p in PARAM_NAMES]
    theta0 = [getattr(BASE, p) for p in PARAM_NAMES]
    assert _cost(theta, targets) < 0.5 * _cost(theta0, targets)
    # sinkage alone: the seed's Table 4.3 is matched much better
    sink_only = IdentifyConfig(w_fx=0.0, w_fy=0.0, w_order=0.0)
    assert _cost(theta, targets, sink_only) < 0.1 * _cost(theta0, targets, sink_only)
    assert cfg.w_mz == 0.0  # Mz/Fz is not fitted (unit of Table 4.6 unknown; docs/reproduction.md)


def test_preset_is_a_minimum_of_the_objective(preset, targets):
    cfg = IdentifyConfig()
    theta = np.array([getattr(preset, p) for p in PARAM_NAMES])
    c0 = _cost(theta, targets)
    for k, p in enumerate(PARAM_NAMES):
        lo, hi = cfg.bounds[p]
        for h in (+0.03, -0.03):
            th = theta.copy()
            th[k] = min(max(th[k] + h, lo), hi)
            if th[k] == theta[k]:
                continue
            assert _cost(th, targets) >= c0 * (1 - 1e-6), (p, h)


def test_single_start_fit_improves_on_its_start():
    cfg = IdentifyConfig(sinkage_loads=(10e3, 25e3, 40e3), slips=(-0.6, -0.3, -0.1, 0.0, 0.1, 0.3, 0.6),
                         slip_angles_deg=(2.0, 8.0, 20.0), order_loads=(30e3,), starts=())
    res = identify(TIRE, BASE.replace(kr=0.8, c1=0.5, c2=0.0), cfg, progress=False)
    assert res.cost < 0.5 * res.cost_default
    assert set(res.params) == set(PARAM_NAMES)
    for b in res.blocks:
        if b["name"].startswith("sinkage"):
            assert b["rms_identified"] < b["rms_default"], b["label"]


def test_bad_identify_config_names_the_field(tmp_path):
    with pytest.raises(KimaValueError, match="w_fx"):
        IdentifyConfig(w_fx=-1.0)
    with pytest.raises(KimaValueError, match="bounds"):
        IdentifyConfig(bounds={"kr": (1.0, 0.0), "c1": (0, 0.9), "c2": (-0.9, 0.9)})
    with pytest.raises(KimaValueError, match="speed"):
        IdentifyConfig(speed=float("nan"))
    (tmp_path / "sinkage_power_laws.csv").write_text("source,tire,inflation_kPa,x,a,n,R2\n"
                                                    "analytical_table_4.3,rigid,700,tire_sinkage,x,1,1\n")
    (tmp_path / "mf_coefficients.csv").write_text("source,quantity\n")
    with pytest.raises(KimaFileError, match="'a'"):
        seed_targets(data_dir=tmp_path)
    with pytest.raises(KimaFileError, match="not found"):
        seed_targets(data_dir=tmp_path / "missing")


# ------------------------------------------------------------ seed findings (ch. 4.3) at the preset
def test_deformable_sinks_less_than_rigid(preset):
    L = np.array([10e3, 20e3, 30e3, 40e3])
    r = sweep(TIRE, preset, L, 0.0, 0.0, 1.0, mode="rigid")
    d = sweep(TIRE, preset, L, 0.0, 0.0, 1.0, mode="deformable")
    assert np.all(d.sinkage + d.deflection < r.sinkage)
    assert np.all(d.sinkage < r.sinkage)
    np.testing.assert_allclose(d.deflection, L / TIRE.Kt, rtol=1e-12)  # static carcass, eq. (4.17)


@pytest.mark.parametrize("mode", ["rigid", "deformable"])
def test_braking_exceeds_drawbar_pull_and_grows_with_load(preset, mode):
    s = np.array([0.3, 0.5, 0.8])
    for load in (20e3, 30e3):
        d = sweep(TIRE, preset, load, s, 0.0, 1.0, mode=mode)
        b = sweep(TIRE, preset, load, -s, 0.0, 1.0, mode=mode)
        assert np.all(d.Fx > 0.0) and np.all(b.Fx < 0.0)
        assert np.all(-b.Fx > d.Fx)
    lo = sweep(TIRE, preset, 20e3, s, 0.0, 1.0, mode=mode)
    hi = sweep(TIRE, preset, 30e3, s, 0.0, 1.0, mode=mode)
    assert np.all(hi.Fx > lo.Fx)


@pytest.mark.parametrize("mode", ["rigid", "deformable"])
def test_sinkage_grows_with_driving_and_falls_with_braking_slip(preset, mode):
    s = np.linspace(-0.8, 0.8, 9)
    r = sweep(TIRE, preset, 30e3, s, 0.0, 1.0, mode=mode)
    assert np.all(np.diff(r.sinkage) > 0.0)


@pytest.mark.parametrize("mode", ["rigid", "deformable"])
def test_combined_slip_fx_falls_with_alpha_and_fy_with_slip(preset, mode):
    a = np.radians([0.0, 5.0, 10.0, 20.0])
    f = sweep(TIRE, preset, 30e3, 0.3, a, 1.0, mode=mode)
    assert np.all(np.diff(f.Fx) < 0.0)
    g = sweep(TIRE, preset, 30e3, np.array([0.0, 0.2, 0.4, 0.6]), math.radians(10.0), 1.0, mode=mode)
    assert np.all(g.Fy < 0.0) and np.all(np.diff(np.abs(g.Fy)) < 0.0)


def test_deformable_gives_more_drawbar_pull(preset):
    s = np.array([0.2, 0.4, 0.6])
    d = sweep(TIRE, preset, 30e3, s, 0.0, 1.0, mode="deformable")
    r = sweep(TIRE, preset, 30e3, s, 0.0, 1.0, mode="rigid")
    assert np.all(d.Fx > r.Fx)


@pytest.mark.xfail(strict=True, reason="known mismatch: the substitute circle (eq. 4.18) gives the "
                   "deformable tire a longer contact and a larger Mz lever; the seed reports the "
                   "opposite (docs/reproduction.md)")
def test_seed_finding_deformable_has_smaller_mz(preset):
    a = np.radians([5.0, 10.0, 20.0])
    d = sweep(TIRE, preset, 30e3, 0.0, a, 1.0, mode="deformable")
    r = sweep(TIRE, preset, 30e3, 0.0, a, 1.0, mode="rigid")
    assert np.all(np.abs(d.Mz) < np.abs(r.Mz))


# ------------------------------------------------------------ reproduce() and the CLI
def test_reproduce_writes_plots_and_difference_table(tmp_path, preset):
    res = reproduce(tmp_path, soil=preset)
    names = {p.rsplit("/", 1)[-1] for p in res["plots"]}
    assert {"table_4_3_sinkage.png", "table_4_4_fx.png", "table_4_5_fy.png",
            "table_4_6_mz.png"} <= names
    for p in res["plots"]:
        with open(p, "rb") as fh:
            assert fh.read(8) == b"\x89PNG\r\n\x1a\n"
    assert (tmp_path / "differences.csv").is_file()
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert len(summary["blocks"]) == 3 + 3 * 4
    # independent check of one row: rigid 30 kN sinkage vs Table 4.3 inverted by hand
    row = next(p for p in res["points"] if p["block"] == "T4.3 total rigid" and p["load_N"] == 30e3)
    assert row["seed"] == pytest.approx((30.0 / 0.01902) ** (1 / 1.494) * 1e-3, rel=1e-12)
    r = sweep(TIRE, preset, 30e3, 0.0, 0.0, 1.0, mode="rigid")
    assert row["model_identified"] == pytest.approx(float(r.sinkage), rel=1e-12)


def test_cli_steady_prints_json(capsys):
    assert kima_main(["model", "steady", "--load", "30e3", "--slip", "0.2", "--slip-angle-deg", "5",
                      "--mode", "rigid", "--soil", "identified"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["Fz"] == pytest.approx(30e3, rel=1e-6)
    assert d["Fy"] < 0.0 and d["Fx"] > 0.0 and d["mode"] == "rigid"
    assert d["slip_angle"] == pytest.approx(math.radians(5.0), rel=1e-12)


def test_cli_steady_bad_input_names_the_argument(capsys):
    assert kima_main(["model", "steady", "--load", "-5"]) == 1
    assert "load" in capsys.readouterr().err
    assert kima_main(["model", "steady", "--load", "1e4", "--slip", "1.5"]) == 1
    assert "slip" in capsys.readouterr().err
    assert kima_main(["model", "steady", "--load", "1e4", "--soil", "/nonexistent.toml"]) == 1
    assert "not found" in capsys.readouterr().err
