"""The frontal bulldozing (bow-wave) resistance (solver.gap.bulldozing), its gap candidate and its use in
the FE-reference split of the measured towed tests (solver.gap.fe_reference)."""

import math
import tomllib

import numpy as np
import pytest

from solver._io import DATA_DIR
from solver.errors import KimaValueError
from solver.gap import fe_reference as fr
from solver.gap.base import ClosedFormBase, Evaluator
from solver.gap.bulldozing import bearing_factors, frontal_bulldozing_resistance, passive_coefficients
from solver.gap.candidates import FrontalBulldozing, registry
from solver.gap.data import Campaign
from solver.gap.diagnose import _Ctx
from solver.model import Soil

PHI30 = math.radians(30.0)


def test_hand_computation_at_one_point():
    # Wong's R_b = b (0.67 c z K_pc + 0.5 z^2 gamma K_pgamma), K_pc = (N_c - tan phi) cos^2 phi,
    # K_pgamma = (2 N_gamma / tan phi + 1) cos^2 phi; at phi = 30 deg Terzaghi's table gives N_c = 37.16,
    # N_q = 22.46 and Coduto's fit N_gamma = 2 (N_q + 1) tan phi / (1 + 0.4 sin 120 deg):
    ng = 2.0 * (22.46 + 1.0) * 0.577350 / (1.0 + 0.4 * 0.866025)          # = 20.12
    kpc = (37.16 - 0.577350) * 0.75                                          # cos^2 30 deg = 3/4
    kpg = (2.0 * ng / 0.577350 + 1.0) * 0.75
    b, c, z, gam = 0.30, 10.0e3, 0.05, 17.0e3
    hand = b * (0.67 * c * z * kpc + 0.5 * z * z * gam * kpg)               # ~ 3.10 kN
    assert hand == pytest.approx(3095.0, rel=2e-3)
    assert float(frontal_bulldozing_resistance(z, b, c, PHI30, gam)) == pytest.approx(hand, rel=1e-3)


@pytest.mark.parametrize("deg, nc, nq", [(20.0, 17.69, 7.44), (30.0, 37.16, 22.46), (35.0, 57.75, 41.44)])
def test_terzaghi_factors_match_the_textbook_table(deg, nc, nq):
    c, q, _ = bearing_factors(math.radians(deg))
    assert float(c) == pytest.approx(nc, abs=0.01) and float(q) == pytest.approx(nq, abs=0.01)


def test_vesic_factors_agree_with_the_sidewall_candidate():
    # the sidewall form of lateral_bulldozing computes Vesic's factors itself: the two must agree
    class Ctx:
        soil = dict(c=1.0, phi=PHI30, gamma=0.0)
        base = {"sinkage_m": np.array([1.0]), "contact_length_m": np.array([1.0])}
        cache = {}

    cand = registry()["lateral_bulldozing:sidewall"]()
    cand.prepare(Ctx)
    nc, _, _ = bearing_factors(PHI30, "vesic")
    assert float(Ctx.cache[cand.key][0]) == pytest.approx(float(nc), rel=1e-12)       # l c z N_c with l = z = c = 1


def test_limits_and_scaling():
    kw = dict(c=9.65e3, phi=0.526, gamma=1742 * 9.81)
    assert float(frontal_bulldozing_resistance(0.0, 0.28, **kw)) == 0.0
    assert float(frontal_bulldozing_resistance(0.04, 0.28, c=0.0, phi=0.526, gamma=0.0)) == 0.0
    r1 = float(frontal_bulldozing_resistance(0.04, 0.28, **kw))
    assert float(frontal_bulldozing_resistance(0.04, 0.56, **kw)) == pytest.approx(2.0 * r1, rel=1e-14)   # linear in b
    g1 = float(frontal_bulldozing_resistance(0.03, 0.28, c=0.0, phi=0.526, gamma=1.7e4))
    assert float(frontal_bulldozing_resistance(0.06, 0.28, c=0.0, phi=0.526, gamma=1.7e4)) == pytest.approx(4 * g1)
    c1 = float(frontal_bulldozing_resistance(0.03, 0.28, c=1e4, phi=0.526, gamma=0.0))
    assert float(frontal_bulldozing_resistance(0.06, 0.28, c=1e4, phi=0.526, gamma=0.0)) == pytest.approx(2 * c1)
    # the two parts add up; arrays broadcast
    assert r1 == pytest.approx(float(frontal_bulldozing_resistance(0.04, 0.28, c=9.65e3, phi=0.526, gamma=0.0))
                               + float(frontal_bulldozing_resistance(0.04, 0.28, c=0.0, phi=0.526, gamma=1742 * 9.81)))
    z = np.array([0.0, 0.02, 0.04])
    r = frontal_bulldozing_resistance(z, 0.28, **kw)
    assert r.shape == (3,) and np.all(np.diff(r) > 0) and r[2] == pytest.approx(r1)
    # passive coefficients grow with the friction angle
    k20, k35 = passive_coefficients(math.radians(20.0)), passive_coefficients(math.radians(35.0))
    assert k35[0] > k20[0] and k35[1] > k20[1]


@pytest.mark.parametrize("field, kw", [
    ("z", dict(z=math.nan)), ("z", dict(z=-0.01)), ("b", dict(b=0.0)), ("b", dict(b=math.inf)),
    ("c", dict(c=-1.0)), ("gamma", dict(gamma=math.nan)), ("phi", dict(phi=0.0)), ("phi", dict(phi=math.nan)),
    ("phi", dict(phi=2.0)), ("form", dict(form="hansen")), ("z", dict(z=np.array([0.01, math.nan])))])
def test_bad_input_names_the_field(field, kw):
    args = dict(z=0.03, b=0.28, c=1e4, phi=0.5, gamma=1.7e4)
    args.update(kw)
    with pytest.raises(KimaValueError) as e:
        frontal_bulldozing_resistance(**args)
    assert e.value.field == field


def _ctx(z):
    base = ClosedFormBase()
    n = len(z)
    ops = {"load_N": np.linspace(20e3, 40e3, n), "slip": np.zeros(n), "slip_angle_deg": np.zeros(n),
           "speed_mps": np.full(n, 1.0), "inflation_kPa": np.full(n, np.nan), "pass": np.ones(n),
           "towed": np.ones(n)}
    camp = Campaign(ops, np.array([""] * n), {"Fx_N": np.zeros(n)}, {"speed_mps"}, ["test"])
    ev = Evaluator(base, ops)
    y = dict(ev())
    y["sinkage_m"] = np.asarray(z, float)
    return base, camp, _Ctx(camp, y, base.soil_props(), ev, {})


def test_candidate_is_the_closed_form_against_the_travel_and_is_not_registered():
    base, camp, ctx = _ctx([0.01, 0.03, 0.05])
    cand = FrontalBulldozing()
    assert cand.key == "frontal_bulldozing:wong" and cand.key not in registry()
    assert cand.requirement(camp, base) is None and cand.prepare(ctx) is None
    sp = base.soil_props()
    rb = frontal_bulldozing_resistance(ctx.base["sinkage_m"], sp["b"], sp["c"], sp["phi"], sp["gamma"])
    np.testing.assert_allclose(cand.delta([1.0], ctx)["Fx_N"], -rb, rtol=1e-14)      # resisting: Fx more negative
    np.testing.assert_allclose(cand.delta([2.5], ctx)["Fx_N"], -2.5 * rb, rtol=1e-14)
    np.testing.assert_allclose(cand.delta([0.0], ctx)["Fx_N"], 0.0)
    _, _, flat = _ctx([0.001, 0.001, 0.001])                                           # no depth: not identifiable
    assert "sinks" in cand.prepare(flat)


def test_fe_soil_density_is_the_shipped_fe_soil_files():
    for name in ("test_field_soil.toml", "test_field_soil_fitted.toml"):
        with open(DATA_DIR / "fe" / name, "rb") as fh:
            assert tomllib.load(fh)["fe_soil"]["density"] == fr.FE_SOIL_DENSITY


def test_fe_reference_bow_wave_columns_on_the_shipped_table(tmp_path):
    soil = Soil.from_toml(DATA_DIR / "soil_test_field_fitted_fe_deep.toml")
    r = fr.fe_reference(tmp_path, DATA_DIR / "fe_towed_steady_fitted.csv", soil=soil)
    gamma = fr.FE_SOIL_DENSITY * 9.81
    fx = [x for x in r["rows"] if x["channel"] == "Fx"]
    assert len(fx) == 4
    for x in fx:
        rb = float(frontal_bulldozing_resistance(x["kima_rigid_sinkage_loo"], 0.28, soil.c, soil.phi, gamma))
        assert x["bulldozing_N"] == pytest.approx(rb, rel=1e-12)
        assert x["kima_rigid_fe_fit_loo_bulldozing"] == pytest.approx(x["kima_rigid_fe_fit_loo"] + rb, rel=1e-12)
        # KIMA rigid (rut fitted to the FE) lacks force against the FE; the term closes part of it, not more
        assert x["kima_rigid_fe_fit_loo"] < x["kima_rigid_fe_fit_loo_bulldozing"] < x["fe"]
    for x in (x for x in r["rows"] if x["channel"] == "rut"):                      # the rut is not touched
        assert x["kima_rigid_fe_fit_loo_bulldozing"] == x["kima_rigid_fe_fit_loo"]
    s = r["summary"]["Fx"]
    before = s["KIMA rigid, s fitted to FE ruts (held out) vs FE"]
    after = s["KIMA rigid (s fitted to FE ruts, held out) + frontal bulldozing (Wong, nothing fitted) vs FE"]
    assert after < 0.75 * before
    # the K_b sensitivity: fitted on one test it reproduces that test's FE force exactly
    kt = r["bow_wave"]["kb_test"]
    fe_kt = next(x["fe"] for x in fx if (x["load_N"], x["inflation_Pa"]) == kt)
    assert r["bow_wave"]["Fx_kb"][kt] == pytest.approx(fe_kt, rel=1e-12) and r["bow_wave"]["K_b"] > 1.0
    head = (tmp_path / "fe_reference.csv").read_text().splitlines()[1].split(",")
    assert {"bulldozing_N", "kima_rigid_fe_fit_loo_bulldozing", "kima_rigid_fe_fit_loo_bulldozing_kb"} <= set(head)
    assert r["png_bowwave"].stat().st_size > 10_000 and "With the bow wave" in r["md"].read_text()


def test_bow_wave_refuses_bad_density_and_unknown_fit_test():
    rows = {(34e3, 500e3): {"Fx": 3e3, "sinkage": 0.03}}
    soil = Soil.test_field()
    with pytest.raises(KimaValueError, match="density"):
        fr.bow_wave(soil, rows, {(34e3, 500e3): 6e3}, density=math.nan)
    with pytest.raises(KimaValueError, match="kb_test"):
        fr.bow_wave(soil, rows, {(34e3, 500e3): 6e3}, kb_test=(41e3, 700e3))


def test_fe_campaign_is_the_fe_table_as_measured(tmp_path):
    from solver.gap import load_campaign

    src = DATA_DIR / "fe_towed_steady_fitted.csv"
    camp = load_campaign(fr.fe_campaign([src], tmp_path / "c.csv"))
    fe = fr.load_fe_towed(src)
    np.testing.assert_array_equal(camp.meas["Fx_N"], [-r["Fx_N"] for r in fe])          # resisting: Fx < 0
    np.testing.assert_array_equal(camp.meas["rut_depth_m"], [r["rut_late_m"] for r in fe])
    assert np.all(camp.ops["towed"] == 1) and len(set(camp.group)) == len(fe)


def test_diagnosis_with_the_fe_as_measured_names_the_bow_wave(tmp_path):
    # the two shipped FE tables of the fitted soil pooled (8 rows): KIMA rigid lacks force, the diagnosis
    # must pick frontal_bulldozing out of the library and fit a positive scale of the closed form
    d = fr.diagnose_fe_reference(tmp_path, [DATA_DIR / "fe_towed_steady_fitted.csv",
                                            DATA_DIR / "fe_towed_steady_uniform.csv"],
                                 soil=Soil.from_toml(DATA_DIR / "soil_test_field_fitted_fe_deep.toml"))
    rep = d["report"]
    assert rep["verdict"]["effects"] == ["frontal_bulldozing"] and rep["verdict"]["shrink"] > 0.5
    eff = next(e for e in rep["effects"] if e["key"] == "frontal_bulldozing:wong")
    assert eff["selected"] and eff["params"]["K_b"] > 1.0          # the FE pushes more than Wong's R_b at KIMA's z
    assert 1.0 < d["s"] < 1.5 and (tmp_path / "candidates.png").is_file()


def test_cli_bad_bulldozing_strength_exits_nonzero_naming_the_field(tmp_path, capsys):
    rc = fr.main([str(tmp_path), "--fe", str(DATA_DIR / "fe_towed_steady_fitted.csv"),
                  "--soil", str(DATA_DIR / "soil_test_field_fitted_fe_deep.toml"), "--bulldozing-strength", "-1", "30"])
    assert rc == 2 and "c: must be >= 0" in capsys.readouterr().err
