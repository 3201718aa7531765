"""Core of solver.gap: candidates, folds, fitting, statistics, verdict logic (cheap closed-form base)."""

import math

import numpy as np
import pytest

from solver.gap import ClosedFormBase, Evaluator, GapConfig, diagnose, make_folds, registry
from solver.gap.candidates import LateralBulldozingSidewall
from solver.gap.data import Campaign
from solver.gap.diagnose import _Ctx
from solver.gap.regimes import cell_stats, dependence
from solver.gap.report import build_report

REQUIRED = {"lateral_bulldozing", "tread_lugs", "slip_sinkage", "multi_pass", "soil_damping"}


def _ops(n_rep=1, speeds=(1.0,), passes=(1.0,)):
    L, S, A = [], [], []
    for load in (15e3, 25e3, 35e3):
        for r in range(n_rep):
            for s in (-0.3, -0.1, 0.05, 0.15, 0.3, 0.5):
                L.append(load), S.append(s), A.append(0.0)
            for a in (-15.0, -8.0, -3.0, 3.0, 8.0, 15.0):
                L.append(load), S.append(0.0), A.append(a)
    n = len(L)
    rng = np.random.default_rng(0)
    return {"load_N": np.array(L), "slip": np.array(S), "slip_angle_deg": np.array(A),
            "inflation_kPa": np.full(n, np.nan), "speed_mps": rng.choice(speeds, n),
            "pass": rng.choice(passes, n), "towed": np.zeros(n)}


def _camp(ops, meas, given=("speed_mps", "pass")):
    return Campaign(ops, np.array([""] * ops["load_N"].size), meas, set(given), ["test"])


def test_registry_has_the_required_effects_with_bounded_params():
    reg = registry()
    names = {cls().name for cls in reg.values()}
    assert REQUIRED <= names
    forms = {cls().form for cls in reg.values() if cls().name == "lateral_bulldozing"}
    assert forms == {"eq5.20", "sidewall"}
    for cls in reg.values():
        c = cls()
        # model forms have no parameter of their own (the alternate form as it is)
        assert c.channels and (0 if c.name == "model_form" else 1) <= len(c.params) <= 3
        for p in c.params:
            assert p.lo <= p.init <= p.hi


def test_eq520_candidate_matches_the_formula_and_vanishes_at_zero():
    base = ClosedFormBase()
    ops = _ops()
    camp = _camp(ops, {})
    ev = Evaluator(base, ops)
    ctx = _Ctx(camp, ev(), base.soil_props(), ev, {})
    cand = registry()["lateral_bulldozing:eq5.20"]()
    d = cand.delta([0.3, 1.4], ctx)["Fy_N"]
    a = np.radians(ops["slip_angle_deg"])
    # eq. (5.20) term A (tan x)^n on Fy/Fz, opposing the slip (alpha > 0 -> more negative Fy)
    expect = np.array([-math.copysign(1.0, x) * 0.3 * W * abs(math.tan(x)) ** 1.4 if x else 0.0
                       for x, W in zip(a, ops["load_N"])])
    np.testing.assert_allclose(d, expect, rtol=1e-12, atol=1e-9)
    for cls in registry().values():
        c = cls()
        if c.requirement(camp, base) and not getattr(base, "supports_variants", False):
            continue              # needs a base with model variants (KIMA; tested in test_gap_round2.py)
        c.prepare(ctx)
        zero = [p.lo if p.lo == 0.0 else p.init for p in c.params]
        if c.name in ("tread_lugs", "lateral_bulldozing", "slip_sinkage", "multi_pass", "soil_damping",
                      "pressure_sinkage"):
            zero[0] = 0.0
        for ch, v in c.delta(zero, ctx).items():
            np.testing.assert_allclose(v, 0.0, atol=1e-9, err_msg=f"{c.key} {ch}")


def test_sidewall_bearing_factors_match_textbook_values():
    # Vesic / Prandtl-Reissner factors at phi = 30 deg: Nq = 18.40, Nc = 30.14, Ngamma = 22.40
    phi = math.radians(30.0)
    class C:
        pass

    ctx = C()
    ctx.soil = dict(c=1.0, phi=phi, gamma=0.0, b=0.3, r=0.5, n=1.0)
    ctx.base = {"sinkage_m": np.array([1.0]), "contact_length_m": np.array([1.0])}
    ctx.cache = {}
    cand = LateralBulldozingSidewall()
    cand.prepare(ctx)
    assert ctx.cache[cand.key][0] == pytest.approx(30.14, rel=2e-3)      # c z Nc with c = z = l = 1
    ctx.soil.update(c=0.0, gamma=2.0)
    cand.prepare(ctx)
    assert ctx.cache[cand.key][0] == pytest.approx(22.40, rel=2e-3)      # gamma z^2 Ng / 2


def test_identifiability_is_declared_from_the_data():
    base = ClosedFormBase(damping=True)
    ops = _ops()
    ops["slip_angle_deg"][:] = 0.0
    y = base.evaluate(ops)
    camp = _camp(ops, {"Fx_N": y["Fx_N"], "Fy_N": y["Fy_N"]}, given=())
    an = diagnose(camp, base, GapConfig(max_effects=1))
    why = {k: w for k, (c, w) in an["not_identifiable"].items()}
    assert "slip angle" in why["lateral_bulldozing:eq5.20"]
    assert "pass" in why["multi_pass:rut_memory"]
    assert "damping" in why["soil_damping"]
    assert "slip_sinkage" not in why and "tread_lugs" not in why     # slip varies: identifiable
    rep = build_report(an)
    st = {e["key"]: e["status"] for e in rep["effects"]}
    assert st["multi_pass:rut_memory"].startswith("not identifiable from this data")


def test_folds_leave_one_load_out_and_extreme_bins():
    ops = _ops(speeds=(0.5, 1.0, 2.0), passes=(1.0, 2.0, 3.0))
    camp = _camp(ops, {"Fx_N": np.ones(ops["load_N"].size)})
    folds = dict(make_folds(camp, max_folds=10))
    for load in (15e3, 25e3, 35e3):
        m = folds[f"load={load:g} N out"]
        np.testing.assert_array_equal(m, ops["load_N"] == load)
    ext = [k for k in folds if k.startswith("extreme slip ")]
    assert ext and np.all(np.abs(ops["slip"][folds[ext[0]]]) >= 0.3)
    assert any(k.startswith("extreme pass") for k in folds)
    assert len(make_folds(camp, max_folds=5)) == 5


def test_fit_recovers_an_injected_candidate_exactly_without_noise():
    base = ClosedFormBase()
    ops = _ops()
    y = base.evaluate(ops)
    a = np.radians(ops["slip_angle_deg"])
    meas = {c: y[c].copy() for c in ("Fx_N", "Fy_N")}
    meas["Fy_N"] += -np.sign(a) * 0.25 * y["Fz_N"] * np.abs(np.tan(a)) ** 1.3      # eq. (5.20) truth
    camp = _camp(ops, meas, given=())
    an = diagnose(camp, base, GapConfig(recalibrate=(), candidates=("lateral_bulldozing:eq5.20", "tread_lugs"),
                                        max_effects=1))
    assert [c.key for c in an["selected"]] == ["lateral_bulldozing:eq5.20"]
    x = an["final"].full.x
    np.testing.assert_allclose(x[:2], [0.25, 1.3], rtol=1e-5)
    rep = build_report(an)
    assert rep["verdict"]["status"] == "explained" and rep["verdict"]["shrink"] > 0.999
    assert rep["verdict"]["effect"] == "lateral_bulldozing"


def test_recalibration_absorbs_a_pure_parameter_change():
    """Truth = base with a stiffer, stronger soil and no effect: the null absorbs it, nothing is accepted."""
    base = ClosedFormBase()
    ops = _ops()
    truth = base.evaluate(ops, {"stiffness": 1.06, "friction": 0.95})
    camp = _camp(ops, {c: truth[c] for c in ("Fx_N", "Fy_N", "sinkage_m")}, given=())
    an = diagnose(camp, base, GapConfig(max_effects=1))
    assert an["selected"] == []
    assert math.exp(an["at"]["stiffness"]) == pytest.approx(1.06, rel=0.02)
    assert math.exp(an["at"]["friction"]) == pytest.approx(0.95, rel=0.02)
    # without re-calibration the same data shows a gap and a candidate bends to it or it stays unexplained
    an2 = diagnose(camp, base, GapConfig(recalibrate=(), max_effects=1))
    assert build_report(an2)["verdict"]["status"] != "no_gap"


def test_cell_stats_and_dependence_against_hand_computation():
    meas = np.array([1.0, 2.0, 4.0, 3.0])
    model = np.array([1.5, 2.0, 3.0, 3.5])
    s = cell_stats(meas, model, 2.0)
    r = meas - model
    assert s["bias"] == pytest.approx(r.mean() / 2.0)
    assert s["nrmse"] == pytest.approx(math.sqrt(np.mean(r ** 2)) / 2.0)
    assert s["r2"] == pytest.approx(1 - np.sum(r ** 2) / np.sum((meas - meas.mean()) ** 2))
    ops = _ops(speeds=(0.5, 2.0))
    n = ops["load_N"].size
    resid = {"Fx_N": 0.1 * ops["slip"] + 0.001 * np.random.default_rng(1).normal(size=n)}
    camp = _camp(ops, {"Fx_N": np.ones(n)})
    dep = dependence(camp, resid, {"Fx_N": 1.0})["Fx_N"]
    assert dep[0]["variable"] == "slip" and dep[0]["spearman"] > 0.5


def test_evaluator_caches_base_runs():
    base = ClosedFormBase()
    ops = _ops()
    ev = Evaluator(base, ops)
    ev(), ev(), ev({"stiffness": 0.0})
    assert ev.calls == 1
    y0, jac = ev.linearise(["stiffness"])
    assert ev.calls == 3
    # central difference against a direct evaluation
    yp = base.evaluate(ops, {"stiffness": math.exp(1e-4)})
    np.testing.assert_allclose(jac["sinkage_m"][:, 0], (yp["sinkage_m"] - y0["sinkage_m"]) / 1e-4, rtol=2e-3)
