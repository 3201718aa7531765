"""Gap diagnosis, second round: pressure-dependent tire preset, rut-memory multi-pass, pressure-sinkage
stiffening, model-form candidates, paired acceptance test, partly_explained, static sinking tests."""

import math

import numpy as np
import pytest

from solver import ModelConfig, Soil, Tire
from solver.errors import KimaValueError
from solver.gap import KimaBase, load_campaign
from solver.gap.base import ClosedFormBase, Evaluator
from solver.gap.benchmark import make_base, run_benchmark, score, synthetic_campaign
from solver.gap.campaigns import campaign_path
from solver.gap.data import Campaign
from solver.gap.diagnose import GapConfig, _Ctx, diagnose, paired_test
from solver.gap.passes import sweep_on_rut
from solver.gap.candidates import registry
from solver.kima import steady_state, sweep


def _secant(F_kN, a, n):
    # seed Table 5.10 / eqs. (5.16), (5.17): F [kN] = a delta[mm]^n, typed here from the seed
    return F_kN * 1e3 / ((F_kN / a) ** (1.0 / n) * 1e-3)


# ------------------------------------------------------------------ pressure-dependent tire
def test_tire_preset_follows_tables_4_1_and_5_10():
    t7 = Tire.bridgestone_10_00_20()
    assert (t7.Kt, t7.Dt, t7.inflation_pressure) == (1050e3, 48.6e3, 700e3)        # Table 4.1
    for W in (20e3, 34e3, 41e3):
        t5 = Tire.bridgestone_10_00_20(500e3, load=W)
        ratio = _secant(W / 1e3, 0.378, 1.405) / _secant(W / 1e3, 0.434, 1.506)
        assert t5.Kt == pytest.approx(1050e3 * ratio, rel=1e-12)
        assert t5.Dt == pytest.approx(48.6e3 * math.sqrt(ratio), rel=1e-12)
        assert t5.inflation_pressure == 500e3 and t5.r == t7.r
        # and back: the law is relative, so 500 -> 700 kPa restores Table 4.1
        assert t5.at_pressure(700e3, W).Kt == pytest.approx(1050e3, rel=1e-12)
    assert Tire.bridgestone_10_00_20(500e3).Kt < t7.Kt                  # softer at the lower pressure
    with pytest.raises(KimaValueError, match="inflation_pressure"):
        Tire.bridgestone_10_00_20(600e3)
    with pytest.raises(KimaValueError, match="load"):
        t7.at_pressure(500e3, load=-1.0)


def test_every_user_of_the_pressure_takes_the_one_preset():
    from solver.cosim.scenario import kt_at_pressure
    from solver.fmu.runtime import default_parameters, make_runner
    from solver.mf.build import kima_sweep_data

    W = 34e3
    ref = Tire.bridgestone_10_00_20(500e3, load=W)
    # co-simulation
    assert kt_at_pressure(1050e3, 500e3, W) == pytest.approx(ref.Kt, rel=1e-12)
    # FMU: Kt, Dt parameters at 700 kPa, scaled at the preset's reference load
    p = default_parameters()
    p.update(inflation_pressure=500e3, tire_pressure_law=True)
    fmu_tire = make_runner(p).tire
    t30 = Tire.bridgestone_10_00_20(500e3)
    assert (fmu_tire.Kt, fmu_tire.Dt) == pytest.approx((t30.Kt, t30.Dt), rel=1e-12)
    p["tire_pressure_law"] = False
    assert make_runner(p).tire.Kt == 1050e3
    # gap base: a 500 kPa row deflects by W / Kt(500 kPa, W) (static carcass, eq. 4.17)
    base = KimaBase(config=ModelConfig(mode="deformable", soil_damping=False))
    assert base.tire_at(500.0, W).Kt == pytest.approx(ref.Kt, rel=1e-12)
    ops = {"load_N": np.array([W, W]), "slip": np.zeros(2), "slip_angle_deg": np.zeros(2),
           "inflation_kPa": np.array([500.0, 700.0]), "speed_mps": np.ones(2), "pass": np.ones(2),
           "towed": np.zeros(2)}
    y = base.evaluate(ops)
    direct = [steady_state(Tire.bridgestone_10_00_20(q, load=W), Soil.test_field_seed(), W, speed=1.0,
                           config=base.config) for q in (500e3, 700e3)]
    np.testing.assert_allclose(y["sinkage_m"], [d.sinkage for d in direct], rtol=1e-12)
    assert direct[0].deflection == pytest.approx(W / ref.Kt, rel=1e-9)
    # MF table build: the node at 500 kPa deflects by load / Kt(500 kPa, load)
    d = kima_sweep_data(Tire.bridgestone_10_00_20(), Soil.upland_sandy_loam(), [W], (500e3,), n_slip=5,
                        n_angle=3, combined_slips=[0.1], combined_angles_deg=[2.0])
    m = (d.load == W) & (d.slip == 0) & (d.slip_angle == 0)
    np.testing.assert_allclose(d.deflection[m], W / ref.Kt, rtol=1e-9)


# ------------------------------------------------------------------ multi-pass: rut memory
def test_rolling_over_an_earlier_rut_deepens_it_and_keeps_equilibrium():
    # Wong's reloading line (eq. 2.14): the rut memory alone; the reload damping acts on vertical
    # sinkage rates only, so a steady pass does not depend on it (docs/model.md "Soil hysteresis")
    t, s = Tire.bridgestone_10_00_20(), Soil.test_field_seed().replace(ku=2.0e6)
    cfg = ModelConfig(soil_damping=False)
    W = np.array([15e3, 30e3])
    r1 = sweep(t, s, W, 0.0, 0.0, 1.0, config=cfg)
    z, inc = [r1.sinkage], []
    for _ in range(3):
        r = sweep_on_rut(t, s, W, [0.0, 0.0], [0.0, 0.0], [1.0, 1.0], np.max(z, axis=0), config=cfg)
        np.testing.assert_allclose(r["Fz"], W, rtol=1e-8)                     # vertical equilibrium
        inc.append(r["sinkage"] - z[-1])
        z.append(r["sinkage"])
    inc = np.array(inc)
    assert np.all(inc > 0)                    # the rut below the original surface deepens every pass
    assert np.all(np.diff(inc, axis=0) < 0)  # by less each time (soft reloading: compacted soil carries)
    # a rut shallower than the rebound is not felt: virgin-soil result
    r = sweep_on_rut(t, s, W, [0.0, 0.0], [0.0, 0.0], [1.0, 1.0], [0.0, 0.0], config=cfg)
    np.testing.assert_allclose(r["Fx"], r1.Fx, rtol=1e-12)


def _pass_campaign(n=6):
    ops = {"load_N": np.repeat([15e3, 20e3, 25e3], n // 3).astype(float), "slip": np.tile([0.0, 0.1, 0.3], n // 3),
           "slip_angle_deg": np.zeros(n), "inflation_kPa": np.full(n, np.nan), "speed_mps": np.ones(n),
           "pass": np.tile([1.0, 2.0, 3.0], n // 3), "towed": np.zeros(n)}
    return ops, Campaign(ops, np.array([""] * n), {"sinkage_m": np.ones(n)}, {"pass"}, ["t"])


def test_multi_pass_candidate_is_the_rut_memory_and_vanishes_at_zero():
    base = KimaBase(config=ModelConfig(soil_damping=False))
    ops, camp = _pass_campaign()
    ev = Evaluator(base, ops)
    ctx = _Ctx(camp, ev(), base.soil_props(), ev, {})
    cand = registry()["multi_pass:rut_memory"]()
    assert cand.requirement(camp, base) is None
    assert "rut memory" in cand.requirement(camp, ClosedFormBase())
    cand.prepare(ctx)
    for ch, v in cand.delta([0.0, 0.0], ctx).items():
        np.testing.assert_allclose(v, 0.0, atol=1e-12, err_msg=ch)
    # at a grid node the correction is the rut-memory run itself (independent path: pass by pass)
    d = cand.delta([1.0, 0.0], ctx)
    m2, m3 = ops["pass"] == 2, ops["pass"] == 3
    y1 = sweep(base.tire, base.soil, ops["load_N"], ops["slip"], 0.0, 1.0, config=base.config)
    r2 = sweep_on_rut(base.tire, base.soil, ops["load_N"], ops["slip"], np.zeros(6), np.ones(6), y1.sinkage,
                      config=base.config)
    r3 = sweep_on_rut(base.tire, base.soil, ops["load_N"], ops["slip"], np.zeros(6), np.ones(6),
                      np.maximum(y1.sinkage, r2["sinkage"]), config=base.config)
    np.testing.assert_allclose((ctx.base["sinkage_m"] + d["sinkage_m"])[m2], r2["sinkage"][m2], rtol=1e-10)
    np.testing.assert_allclose((ctx.base["sinkage_m"] + d["sinkage_m"])[m3], r3["sinkage"][m3], rtol=1e-10)
    np.testing.assert_allclose(d["sinkage_m"][ops["pass"] == 1], 0.0, atol=1e-15)   # pass 1 is virgin soil
    assert np.all(d["sinkage_m"][~(ops["pass"] == 1)] > 0)


# ------------------------------------------------------------------ pressure-sinkage stiffening
def test_stiffening_scale_solves_its_fixed_point_and_declares_its_range():
    base = KimaBase(config=ModelConfig(soil_damping=False))
    ops, _ = _pass_campaign()
    camp = Campaign(ops, np.array([""] * 6), {"rut_depth_m": np.ones(6)}, set(), ["t"])
    ev = Evaluator(base, ops)
    ctx = _Ctx(camp, ev(), base.soil_props(), ev, {})
    cand = registry()["pressure_sinkage:stiffening"]()
    assert cand.requirement(camp, base) is None
    assert cand.prepare(ctx) is None
    s = 1.5
    lg = cand.scale(s, ctx)
    # independent check: the base re-run at each row's uniform stiffness scale g sinks to z with
    # g = (z / z_cal)^s (the grid interpolation is accurate to a few per cent)
    for j in (0, 5):
        soil = base.soil.replace(kc=base.soil.kc * math.exp(lg[j]), kphi=base.soil.kphi * math.exp(lg[j]))
        z = steady_state(base.tire, soil, ops["load_N"][j], ops["slip"][j], speed=1.0, config=base.config).sinkage
        assert math.exp(lg[j]) == pytest.approx(min((z / 0.02) ** s, 8.0), rel=0.05)
    assert np.all(cand.delta([s], ctx)["sinkage_m"] < 0)             # stiffer: shallower
    np.testing.assert_allclose(cand.delta([0.0], ctx)["sinkage_m"], 0.0, atol=1e-15)
    # identifiability: >= 3 load/pressure conditions, and a base deeper than the calibration range
    two = Campaign({k: v[:2] for k, v in ops.items()}, np.array(["", ""]), {"rut_depth_m": np.ones(2)}, set(), ["t"])
    two.ops["load_N"][:] = 15e3
    assert "conditions" in cand.requirement(two, base)
    stiff = KimaBase(soil=Soil.test_field_seed().replace(kphi=1e9), config=ModelConfig(soil_damping=False))
    ev2 = Evaluator(stiff, ops)
    assert "calibration range" in cand.prepare(_Ctx(camp, ev2(), stiff.soil_props(), ev2, {}))


# ------------------------------------------------------------------ model forms
def test_model_form_candidates_are_the_alternate_forms():
    base = KimaBase(config=ModelConfig(soil_damping=False))
    ops, camp = _pass_campaign()
    ops["slip"][:] = [-0.3, -0.1, 0.2, -0.3, -0.1, 0.2]
    ev = Evaluator(base, ops)
    ctx = _Ctx(camp, ev(), base.soil_props(), ev, {})
    for key, cfg, soil in (("model_form:spin_moment", base.config.replace(spin_moment="seed"), base.soil),
                           ("model_form:braking", base.config.replace(braking="exact"), base.soil),
                           ("model_form:theta_m_slip", base.config, base.soil.replace(c2=0.0))):
        cand = registry()[key]()
        assert cand.requirement(camp, base) is None and cand.params == ()
        assert cand.prepare(ctx) is None
        alt = sweep(base.tire, soil, ops["load_N"], ops["slip"], 0.0, 1.0, config=cfg)
        d = cand.delta([], ctx)
        np.testing.assert_allclose(ctx.base["My_Nm"] + d["My_Nm"], alt.My, rtol=1e-12)
        np.testing.assert_allclose(ctx.base["Fx_N"] + d["Fx_N"], alt.Fx, rtol=1e-12)
    rigid = KimaBase(config=ModelConfig(mode="rigid"))
    assert "rigid" in registry()["model_form:spin_moment"]().requirement(camp, rigid)
    assert "no alternative" in registry()["model_form:braking"]().requirement(camp, ClosedFormBase())


# ------------------------------------------------------------------ acceptance and verdicts
def test_paired_test_is_exact_for_few_rows_and_one_sided():
    # 6 rows all improved: only 1 of the 2^6 sign patterns reaches the observed mean
    assert paired_test([2.0] * 6, [1.0] * 6) == pytest.approx(1 / 64)
    assert paired_test([1.0] * 6, [2.0] * 6) == pytest.approx(1.0)          # all worse
    assert paired_test([1.0, 1.0], [0.0, 0.0]) == 1.0                        # too few rows to test
    rng = np.random.default_rng(0)
    e = rng.exponential(size=400)
    assert paired_test(e, rng.permutation(e)) > 0.01                        # exchangeable: no gain
    assert paired_test(e, 0.8 * e) < 1e-3


def test_scoring_of_partial_verdicts():
    v = lambda st, eff: dict(status=st, effect=eff[0] if eff else None, effects=list(eff))
    assert not score("tread_lugs/large", ("tread_lugs",), v("partly_explained", ["tread_lugs"]))["correct"]
    assert score("tread_lugs/large", ("tread_lugs",), v("explained", ["tread_lugs"]))["correct"]
    assert score("out_of_library", ("ool_fy",), v("partly_explained", ["slip_sinkage"]))["correct"]
    assert score("out_of_library", ("ool_fy",), v("explained", ["slip_sinkage"]))["wrong"]
    p = score("partial", ("ool_my", "tread_lugs"), v("partly_explained", ["tread_lugs"]))
    assert p["correct"] and not p["wrong"]
    assert score("partial", ("ool_my", "tread_lugs"), v("explained", ["tread_lugs"]))["wrong"]


def test_partial_and_two_effect_scenarios_closed_form():
    res = run_benchmark(1, base="closed_form", progress=False, first_seed=1,
                        only=("partial", "two_effects_lat_lon", "two_effects_lon_lat"))
    per = res["per_scenario"]
    assert per["two_effects_lat_lon"]["correct"] == 1.0 and per["two_effects_lon_lat"]["correct"] == 1.0
    runs = {r["scenario"]: r for r in res["runs"]}
    assert runs["partial"]["status"] in ("partly_explained", "unexplained")


def test_kima_multi_pass_scenario_is_named():
    base = make_base("kima")
    camp = synthetic_campaign(base, ("multi_pass",), (3.5,), seed=7)
    an = diagnose(camp, base, GapConfig(candidates=("multi_pass", "slip_sinkage", "pressure_sinkage")))
    assert [c.key for c in an["selected"]][:1] == ["multi_pass:rut_memory"]


# ------------------------------------------------------------------ measured campaign
def test_static_campaign_matches_seed_ch_6_4_1():
    c = load_campaign(campaign_path("static_tests_measured"))
    # seed ch. 6.4.1: 16.8, 19.8, 29.6 mm (500 kPa) and 20.8, 25.5, 34.8 mm (700 kPa) at 20/30/40 kN
    np.testing.assert_allclose(c.meas["rut_depth_m"], [0.0168, 0.0198, 0.0296, 0.0208, 0.0255, 0.0348])
    np.testing.assert_allclose(c.ops["load_N"], [20e3, 30e3, 40e3] * 2)
    assert set(c.ops["speed_mps"]) == {0.0} and "Fx_N" not in c.meas
