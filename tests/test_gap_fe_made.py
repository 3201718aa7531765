"""The gap diagnosis on FE-made withheld-effect campaigns (solver.gap.fe_made, the candidate
``tread_lugs:penetration``; docs/gap.md "FE-made campaigns", docs/fe_rolling.md).

The synthetic checks use the closed-form base (independent of KIMA) with an effect of known
size injected by hand; the FE checks use the shipped campaigns ``solver/data/gap/fe_made_*.csv``
(no FE run here) and physical references only: the lug height of the FE wheel
(``solver.fe.rolling.LUG_DEFAULTS``), the controls of the gap tests (swapped roles, an
effect-free file, a candidate whose cause is not in the data).
"""

from pathlib import Path

import numpy as np
import pytest

from solver.gap import ClosedFormBase, GapConfig, diagnose, load_campaign
from solver.gap.candidates import TreadLugPenetration
from solver.gap.data import Campaign
from solver.gap.fe_made import MeasuredEffect, effect_bound, effect_size, paired_effect

DATA = Path(__file__).resolve().parents[1] / "solver" / "data" / "gap"


def _ops(loads=(15e3, 25e3, 35e3), slips=(-0.3, -0.15, -0.05, 0.05, 0.15, 0.3, 0.45), passes=(1,)):
    L, S, P = [], [], []
    for p in passes:
        for ld in loads:
            for s in slips:
                L.append(ld), S.append(s), P.append(float(p))
    n = len(L)
    return {"load_N": np.array(L), "slip": np.array(S), "slip_angle_deg": np.zeros(n),
            "inflation_kPa": np.full(n, np.nan), "speed_mps": np.full(n, 0.25), "pass": np.array(P),
            "towed": np.zeros(n)}


def _synthetic(base, ops, extra=None, noise=0.02, seed=3, given=("speed_mps",)):
    """Closed-form truth (+ ``extra`` {channel: array}) with ``noise`` x RMS Gaussian noise."""
    rng = np.random.default_rng(seed)
    y = base.evaluate(ops, {"stiffness": 1.05})            # a nuisance offset the null must absorb
    meas = {}
    for c in ("Fx_N", "My_Nm", "sinkage_m"):
        t = y[c] + (extra or {}).get(c, 0.0)
        meas[c] = t + rng.normal(0.0, noise * float(np.sqrt(np.mean(y[c] ** 2))), t.size)
    n = ops["load_N"].size
    return Campaign(dict(ops), np.array([""] * n), meas, set(given), ["synthetic"])


# ---- paired_effect / effect_size -----------------------------------------------------------------

def test_paired_effect_by_pass_and_by_reference():
    ops = _ops(loads=(15e3, 25e3), slips=(0.1, 0.3), passes=(1, 2))
    z = np.array([10.0, 12.0, 20.0, 24.0, 13.0, 16.0, 26.0, 31.0]) * 1e-3
    camp = Campaign(ops, np.array([""] * 8), {"sinkage_m": z}, {"pass"}, ["t"])
    d = paired_effect(camp, by_pass=True)["sinkage_m"]
    assert np.allclose(d[:4], 0.0)                       # pass 1 carries no effect
    assert np.allclose(d[4:], z[4:] - z[:4])             # pass 2 minus pass 1 at the same point
    # against a twin campaign, rows matched by operating point (not by order)
    first = Campaign(_ops(loads=(15e3, 25e3), slips=(0.1, 0.3)), np.array([""] * 4), {"sinkage_m": z[:4]},
                     set(), ["a"])
    order = [3, 1, 0, 2]
    second = Campaign({k: v[4:][order] for k, v in ops.items()}, np.array([""] * 4), {"sinkage_m": z[4:][order]},
                      set(), ["b"])
    d2 = paired_effect(second, first)["sinkage_m"]
    assert np.allclose(d2, (z[4:] - z[:4])[order])
    size = effect_size(second, {"sinkage_m": d2})["sinkage_m"]
    rms = np.sqrt(np.mean(z[4:] ** 2))
    assert size[1] == 4 and size[0] == pytest.approx(np.sqrt(np.mean((z[4:] - z[:4]) ** 2)) / rms)


# ---- the measured-effect bound ---------------------------------------------------------------------

def test_bound_finds_an_injected_effect_and_nothing_in_an_effect_free_campaign():
    """With the closed-form base, an injected second-pass sinkage effect of 6 mm (noise 2 %) is
    accepted by the bound at a = 1 (its true scale); with no effect in the data the bound is
    rejected (a = 0)."""
    base = ClosedFormBase()
    ops = _ops(passes=(1, 2))
    later = ops["pass"] > 1
    true = {"sinkage_m": np.where(later, 6e-3, 0.0)}
    cfg = GapConfig(max_folds=6)
    withheld = _synthetic(base, ops, true, given=("speed_mps", "pass"))
    r = effect_bound(withheld, base, true, cfg)
    assert r["accepted"] and r["a"] == pytest.approx(1.0, abs=0.15)
    assert r["size"]["sinkage_m"][1] == int(later.sum())
    clean = _synthetic(base, ops, None, given=("speed_mps", "pass"))
    r0 = effect_bound(clean, base, true, cfg)
    assert not r0["accepted"] and r0["a"] < 0.3


def test_bound_is_never_offered_by_the_registry():
    from solver.gap.candidates import registry

    assert MeasuredEffect().key not in registry()
    assert MeasuredEffect().requirement(None, None) is not None      # no effect given: not identifiable


# ---- the lug-penetration candidate ---------------------------------------------------------------------

def test_lug_penetration_named_with_its_depth_on_synthetic_data():
    """Lug tips 20 mm below the body's contact (closed-form truth + 2 % noise): the candidate is
    selected with d within 3 mm of 20 mm; on the same data without it, it is not."""
    base = ClosedFormBase()
    ops = _ops()
    cfg = GapConfig(candidates=("tread_lugs", "slip_sinkage"), max_folds=6)
    an = diagnose(_synthetic(base, ops, {"sinkage_m": np.full(ops["load_N"].size, 0.02)}), base, cfg)
    assert [c.key for c in an["selected"]] == ["tread_lugs:penetration"]
    d = an["results"]["tread_lugs:penetration"]["model"].full.x[0]
    assert d == pytest.approx(0.02, abs=3e-3)
    an0 = diagnose(_synthetic(base, ops), base, cfg)
    assert "tread_lugs:penetration" not in [c.key for c in an0["selected"]]


def test_lug_penetration_requirement():
    base = ClosedFormBase()
    cand = TreadLugPenetration()
    one_load = _synthetic(base, _ops(loads=(20e3,)))
    assert "2 distinct loads" in cand.requirement(one_load, base)
    no_sink = Campaign(_ops(), np.array([""] * 21), {"Fx_N": np.ones(21)}, set(), ["t"])
    assert "not measured" in cand.requirement(no_sink, base)
    assert cand.requirement(_synthetic(base, _ops()), base) is None


def test_lug_penetration_is_not_offered_on_the_measured_and_seed_campaigns():
    """Registered last and identifiable only with a measured sinkage: on the measured tests and the
    seed's FE tables (no ``sinkage_m``) it is not identifiable, so their diagnoses are those of
    the library without it (docs/gap.md, real cases 1 and 2)."""
    base = ClosedFormBase()
    for name in ("rolling_tests_measured.csv", "static_tests_measured.csv", "fe_longitudinal.csv",
                 "fe_lateral.csv"):
        assert TreadLugPenetration().requirement(load_campaign(DATA / name), base) is not None, name
        from solver.gap.candidates import MultiPassFillable, NoSideEscape

        for cand in (NoSideEscape(), MultiPassFillable()):    # the FE-made additions: not offered either
            assert cand.requirement(load_campaign(DATA / name), base) is not None, (name, cand.key)
    from solver.gap.candidates import candidate_names

    names = candidate_names()
    assert names.index("tread_lugs:penetration") == len(names) - 3      # then the two FE-made additions


# ---- the shipped FE-made campaigns -------------------------------------------------------------------

def _shipped(name):
    import csv

    path = DATA / f"fe_made_{name}.csv"
    if not path.is_file():
        pytest.skip(f"{path.name} not shipped")
    with open(path) as fh:
        return path, list(csv.DictReader(ln for ln in fh if not ln.startswith("#")))


@pytest.mark.parametrize("pair", [("passes", "passes"), ("passes_3d", "passes_3d"), ("smooth", "lugs"),
                                  ("no_side_flow", "side_flow")])
def test_shipped_fe_made_pairs_are_paired_campaigns_with_provenance(pair):
    """Every shipped FE-made file is a gap campaign with the provenance columns; the two sides of a
    pair hold the same operating points (one cause differs), on the FE model the docs name."""
    from solver.fe.campaigns import PROVENANCE_COLUMNS

    sides = []
    for name in pair:
        path, rows = _shipped(name)
        camp = load_campaign(path)
        assert camp.n == len(rows) >= 24 if name.startswith("passes") else camp.n == len(rows) >= 12
        assert set(PROVENANCE_COLUMNS) <= set(rows[0])
        assert {r["fe_status"] for r in rows} <= {"ok", "not_steady"}          # per-row status on every row
        assert {r["fe_soil"] for r in rows} == {"chapter5"}
        sides.append(rows)
    if pair[0].startswith("passes"):
        rows = sides[0]
        one = sorted((r["load_N"], r["slip"]) for r in rows if r["pass"] == "1")
        two = sorted((r["load_N"], r["slip"]) for r in rows if r["pass"] == "2")
        assert one == two and len({r["load_N"] for r in rows}) == 3
        model = "3d_half_strip" if pair[0] == "passes_3d" else "plane_strain_slab"
        assert {r["fe_model"] for r in rows} == {model}
        return
    a, b = sides
    assert sorted((r["load_N"], r["slip"]) for r in a) == sorted((r["load_N"], r["slip"]) for r in b)
    if pair[1] == "lugs":
        assert {r["fe_lugs"] for r in a} == {"0"} and {r["fe_lugs"] for r in b} == {"1"}
    else:
        assert {r["fe_model"] for r in a} == {"plane_strain_slab"} and {r["fe_model"] for r in b} == {"3d_half_strip"}


def _kima_seed_base():
    from solver.gap.base import KimaBase
    from solver.model import ModelConfig, Soil, Tire

    return KimaBase(Tire.bridgestone_10_00_20(), Soil.test_field_seed(), ModelConfig(mode="rigid"))


def _kima_fe_soil_base():
    """KIMA with the soil identified on the chapter-5 FE soil by the virtual tests (shipped
    ``fe_made_base_soil_chapter5.toml``, ``kima fe calibrate --soil-fe chapter5 --quick``): the
    KIMA soil of the FE campaigns' own soil, identified from plate and shear tests, not from them."""
    from solver.gap.base import KimaBase
    from solver.model import ModelConfig, Soil, Tire

    return KimaBase(Tire.bridgestone_10_00_20(), Soil.from_toml(DATA / "fe_made_base_soil_chapter5.toml"),
                    ModelConfig(mode="rigid"))


def test_fe_lugs_against_the_fe_soil_base_transport_first_then_the_lug_height():
    """On the FE lugged wheel (shipped ``fe_made_lugs.csv``, a plane-strain slab) with the FE soil's
    KIMA base ``kima gap`` names the slab's soil transport first (the lugged wheel's rut ends up
    to 28 mm above the original surface), larger than what the same form fits on the smooth twin
    (the lugs shovel soil back); the lug penetration fitted jointly with it is about the FE wheel's
    lug height (``LUG_DEFAULTS``, a geometric reference the base does not know; docs/fe_rolling.md
    says why it now misses the paired test); the smooth twin (control) names nothing; the
    measured-effect bound with the roles swapped fits no effect."""
    from solver.fe.rolling import LUG_DEFAULTS
    from solver.gap import run_gap

    lugs, _ = _shipped("lugs")
    smooth, _ = _shipped("smooth")
    base = _kima_fe_soil_base()
    rep = run_gap(lugs, None, base=base, plots=False)
    v = rep["verdict"]
    assert v["effect"] == "no_side_escape" and v["shrink"] > 0.5
    eff = {e["key"]: e for e in rep["effects"]}
    rep0 = run_gap(smooth, None, base=base, plots=False)
    assert rep0["verdict"]["effect"] is None
    eff0 = {e["key"]: e for e in rep0["effects"]}
    k, k0 = (e["no_side_escape:soil_transport"]["params"]["kappa_r"] for e in (eff, eff0))
    assert k > 1.5 * k0
    h = LUG_DEFAULTS["lug_height"]
    assert 0.5 * h <= eff["tread_lugs:penetration"]["params"]["d"] <= 1.5 * h
    assert not eff0["tread_lugs:penetration"]["accepted"]
    cs, cl = load_campaign(smooth), load_campaign(lugs)
    sw = effect_bound(cs, base, paired_effect(cs, cl), channels=("sinkage_m",))
    assert not sw["accepted"] and sw["a"] < 0.1


def test_fe_lugs_with_the_seed_soil_base_fit_the_lug_height_but_smooth_fits_none():
    """With the seed's test-field soil as base the lug penetration fitted on all channels is
    about the lug height (its acceptance is decided by the paired test, docs/fe_rolling.md); on
    the smooth wheel it is 0."""
    from solver.fe.rolling import LUG_DEFAULTS
    from solver.gap.diagnose import GapConfig

    base = _kima_seed_base()
    cfg = GapConfig(candidates=("tread_lugs",), max_effects=1)
    h = LUG_DEFAULTS["lug_height"]
    got = {}
    for name in ("lugs", "smooth"):
        path, _ = _shipped(name)
        an = diagnose(load_campaign(path), base, cfg)
        got[name] = an["results"]["tread_lugs:penetration"]["model"].full.x[0]
    assert 0.5 * h <= got["lugs"] <= 1.5 * h and got["smooth"] < 0.1 * h


def test_fe_second_pass_controls():
    """The shipped second-pass campaign: nothing named either way round; the measured second-pass
    effect is identifiable as such (bound a > 0.5 on all channels) and not with the pass labels
    swapped (a = 0)."""
    from solver.gap.fe_made import _relabel_passes
    from solver.gap.diagnose import GapConfig

    import tempfile

    path, _ = _shipped("passes")
    base = _kima_seed_base()
    cfg = GapConfig(candidates=("multi_pass",))
    camp = load_campaign(path)
    an = diagnose(camp, base, cfg)
    assert an["selected"] == []
    b = effect_bound(camp, base, paired_effect(camp, by_pass=True))
    assert b["a"] > 0.5 and b["gain"] > 0.1
    with tempfile.TemporaryDirectory() as d:
        sw = load_campaign(_relabel_passes(path, Path(d) / "swapped.csv"))
    assert diagnose(sw, base, cfg)["selected"] == []
    bs = effect_bound(sw, base, paired_effect(sw, by_pass=True))
    assert not bs["accepted"] and bs["a"] < 0.05


def test_fe_side_flow_is_already_in_the_base():
    """The lateral pair the first version's way round: with the 3-D side flow as the effect the
    bound fits none (a ~ 0); with the slab's missing side escape as the effect it is identified
    (the KIMA base is nearer the 3-D strip: docs/fe_rolling.md)."""
    p3, _ = _shipped("side_flow")
    ps, _ = _shipped("no_side_flow")
    base = _kima_seed_base()
    c3, cs = load_campaign(p3), load_campaign(ps)
    b = effect_bound(c3, base, paired_effect(c3, cs))
    assert not b["accepted"] and b["a"] < 0.1
    bs = effect_bound(cs, base, paired_effect(cs, c3))
    assert bs["a"] > 0.5 and bs["gain"] > 0.1


# ---- the soil-transport candidate (no side escape) and the fillable rut ------------------------------

def test_rear_shear_displacement_is_eq_4_7_integrated():
    """j_x at the rear contact angle (seed eq. 4.7) against the direct quadrature of its integrand
    R [1 - (1 - i) cos theta] from theta_2 to theta_1 (an independent path), and its limits:
    zero at zero sinkage, linear in the slip."""
    from scipy.integrate import quad

    from solver.gap.candidates import rear_shear_displacement

    R = 0.53
    for z, i, kr in ((0.045, 0.3, 0.0), (0.028, 0.05, 0.15), (0.07, 0.45, 0.3)):
        t1, t2 = np.arccos(1 - z / R), np.arccos(1 - kr * z / R)
        ref = quad(lambda t: R * (1 - (1 - i) * np.cos(t)), t2, t1)[0]
        assert rear_shear_displacement(z, R, i, kr) == pytest.approx(ref, rel=1e-10)
    assert rear_shear_displacement(0.0, R, 0.3) == 0.0
    j = rear_shear_displacement(0.04, R, np.array([0.0, 0.2, 0.4]))
    assert j[2] - j[1] == pytest.approx(j[1] - j[0], rel=1e-12)


def _transport_truth(base, ops, kappa):
    y = base.evaluate(ops, {"stiffness": 1.05})
    from solver.gap.candidates import rear_shear_displacement

    j = rear_shear_displacement(y["sinkage_m"], y["R_m"], ops["slip"], base.soil_props()["kr"])
    return np.where(ops["slip"] > 0, -kappa * j, 0.0)


def _with_rut(camp, base, ops, extra_rut, noise=0.02, seed=5):
    rng = np.random.default_rng(seed)
    y = base.evaluate(ops, {"stiffness": 1.05})
    t = y["rut_depth_m"] + extra_rut
    meas = dict(camp.meas, rut_depth_m=t + rng.normal(0.0, noise * float(np.sqrt(np.mean(y["rut_depth_m"] ** 2))),
                                                      t.size))
    return Campaign(camp.ops, camp.group, meas, camp.given, camp.sources)


def test_soil_transport_named_with_its_size_on_synthetic_data_and_not_on_a_null():
    """A driven wheel's track refilled by 0.6 x its rear drag displacement (closed-form truth,
    2 % noise): ``no_side_escape:soil_transport`` is selected with kappa_r within 0.1 of 0.6; the
    same data without the fill names nothing; a braked-only campaign cannot identify it."""
    from solver.gap.candidates import NoSideEscape

    base = ClosedFormBase()
    ops = _ops()
    cfg = GapConfig(candidates=("no_side_escape", "slip_sinkage", "tread_lugs"), max_folds=6)
    camp = _with_rut(_synthetic(base, ops), base, ops, _transport_truth(base, ops, 0.6))
    an = diagnose(camp, base, cfg)
    assert [c.key for c in an["selected"]][:1] == ["no_side_escape:soil_transport"]
    assert an["results"]["no_side_escape:soil_transport"]["model"].full.x[0] == pytest.approx(0.6, abs=0.1)
    clean = _with_rut(_synthetic(base, ops), base, ops, 0.0)
    assert "no_side_escape:soil_transport" not in [c.key for c in diagnose(clean, base, cfg)["selected"]]
    braked = _ops(slips=(-0.3, -0.15, -0.05))
    assert "driving slips" in NoSideEscape().requirement(_with_rut(_synthetic(base, braked), base, braked, 0.0), base)


def test_fillable_rut_named_on_a_planted_second_pass_and_not_on_a_single_pass_world():
    """KIMA base (seed soil, rigid): a second pass over a rut retained at f = 0.4 whose driven rows
    are refilled by 0.8 x the rear drag displacement (the truth made with the base's own rut
    memory, 2 % noise on every channel): ``multi_pass:fillable_rut`` is selected with kappa
    within 0.2 of 0.8; with the truth of a world without memory (every pass on virgin soil) no
    multi-pass form is selected."""
    from solver.gap.candidates import rear_shear_displacement

    base = _kima_seed_base()
    ops = _ops(slips=(-0.3, -0.1, 0.05, 0.15, 0.3, 0.45), passes=(1, 2))
    y1 = base.evaluate(ops)
    y2 = base.evaluate(ops, variant={"rut_retain": 0.4})
    j = rear_shear_displacement(y1["sinkage_m"], y1["R_m"], ops["slip"], base.soil_props()["kr"])
    fill = np.where((ops["slip"] > 0) & (ops["pass"] > 1), -0.8 * j, 0.0)
    rng = np.random.default_rng(11)

    def camp(y, extra):
        meas = {}
        for c in ("Fx_N", "My_Nm", "sinkage_m", "rut_depth_m"):
            t = y[c] + (extra if c == "rut_depth_m" else 0.0)
            meas[c] = t + rng.normal(0.0, 0.02 * float(np.sqrt(np.mean(y[c] ** 2))), t.size)
        return Campaign(dict(ops), np.array([""] * ops["load_N"].size), meas, {"speed_mps", "pass"}, ["s"])

    cfg = GapConfig(candidates=("multi_pass",), max_folds=6)
    an = diagnose(camp(y2, fill), base, cfg)
    assert [c.key for c in an["selected"]] == ["multi_pass:fillable_rut"]
    f, kappa = an["results"]["multi_pass:fillable_rut"]["model"].full.x[:2]
    assert kappa == pytest.approx(0.8, abs=0.2) and f > 0.1
    assert diagnose(camp(y1, 0.0), base, cfg)["selected"] == []


def test_fe_side_escape_named_on_the_slab_not_on_its_3d_twin():
    """The side-escape pair the right way round (docs/fe_rolling.md): the 3-D half strip (soil free
    to flow sideways, as under the plate KIMA's laws come from) is the twin, the plane-strain slab
    (no side escape) carries the effect. Seed-soil base: the slab names the soil transport, the
    3-D twin (control) names nothing, and the slab's fitted transport is larger than what the
    same form fits on the 3-D strip; the measured-effect bound of the slab's effect is accepted,
    the first version's direction (3-D side flow as the effect) fits none."""
    from solver.gap import run_gap

    ps, _ = _shipped("no_side_flow")
    p3, _ = _shipped("side_flow")
    base = _kima_seed_base()
    rs, r3 = run_gap(ps, None, base=base, plots=False), run_gap(p3, None, base=base, plots=False)
    assert rs["verdict"]["effect"] == "no_side_escape" and rs["verdict"]["shrink"] > 0.3
    assert r3["verdict"]["effect"] is None
    k = {n: [e for e in r["effects"] if e["key"] == "no_side_escape:soil_transport"][0]["params"]["kappa_r"]
         for n, r in (("slab", rs), ("3d", r3))}
    assert k["slab"] > 1.5 * k["3d"]
    cs, c3 = load_campaign(ps), load_campaign(p3)
    b = effect_bound(cs, base, paired_effect(cs, c3))
    assert b["accepted"] and 0.5 < b["a"] < 2.0
    assert effect_bound(c3, base, paired_effect(c3, cs))["a"] < 0.1


def test_fe_second_pass_3d_reloads_and_transports_less_than_the_slab():
    """The shipped 3-D second-pass set (``fe_made_passes_3d.csv``): the second pass sinks deeper
    below the original surface than the first at every point (it reloads the rut and the
    compacted soil), and the driven wheel's second-pass rut change is far smaller than on the slab
    (where the soil it drags back cannot escape sideways): docs/fe_rolling.md."""
    p3, _ = _shipped("passes_3d")
    ps, _ = _shipped("passes")
    c3, cs = load_campaign(p3), load_campaign(ps)
    d3, ds = paired_effect(c3, by_pass=True), paired_effect(cs, by_pass=True)
    later = c3.ops["pass"] > 1
    assert np.all(d3["sinkage_m"][later] > 0.0)
    drive3 = later & (c3.ops["slip"] > 0)
    drives = (cs.ops["pass"] > 1) & (cs.ops["slip"] > 0)
    assert np.max(np.abs(d3["rut_depth_m"][drive3])) < np.max(np.abs(ds["rut_depth_m"][drives])) / 3


def test_plot_transport_writes_a_png(tmp_path):
    from solver.gap.fe_made import plot_transport

    p3, _ = _shipped("side_flow")
    ps, _ = _shipped("no_side_flow")
    png = plot_transport(tmp_path / "t.png", load_campaign(p3), load_campaign(ps), ClosedFormBase(), 0.5)
    assert png.is_file() and png.stat().st_size > 5000
