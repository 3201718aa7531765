"""The control-aware (differential) gap diagnosis (solver.gap.control, ``kima gap --control``;
docs/gap.md "Control-aware diagnosis").

Synthetic checks: the closed-form base (independent of KIMA) with effects of known size planted
by hand, a shared effect and a shared misfit no candidate describes in both campaigns, the
withheld effect in one. FE checks: the shipped FE-made pairs (no FE run), against physical
references only (the FE wheel's lug height, the pair's own paired difference) and the controls
(a campaign against itself, swapped roles).
"""

from pathlib import Path

import numpy as np
import pytest

from solver.errors import KimaValueError
from solver.gap import ClosedFormBase, GapConfig, diagnose, load_campaign, run_gap
from solver.gap.candidates import rear_shear_displacement
from solver.gap.control import diagnose_with_control, twin_rows
from solver.gap.data import Campaign

DATA = Path(__file__).resolve().parents[1] / "solver" / "data" / "gap"
CFG = GapConfig(candidates=("no_side_escape", "tread_lugs", "slip_sinkage"), max_folds=6)


def _ops(loads=(15e3, 25e3, 35e3), slips=(-0.3, -0.15, -0.05, 0.05, 0.15, 0.3, 0.45)):
    L = np.repeat(np.array(loads, float), len(slips))
    S = np.tile(np.array(slips, float), len(loads))
    n = L.size
    return {"load_N": L, "slip": S, "slip_angle_deg": np.zeros(n), "inflation_kPa": np.full(n, np.nan),
            "speed_mps": np.full(n, 0.25), "pass": np.ones(n), "towed": np.zeros(n)}


def _world(base, ops, kappa=0.6, d=0.0, seed=1, noise=0.01):
    """Closed-form truth at a nuisance offset + the shared soil transport (rut -kappa j_r when
    driven) + a shared sinkage misfit no candidate has (6 mm x (load / 35 kN)^2) + lug tips d
    below the body (sinkage + d); ``noise`` x RMS Gaussian noise."""
    rng = np.random.default_rng(seed)
    y = base.evaluate(ops, {"stiffness": 1.05})
    j = rear_shear_displacement(y["sinkage_m"], y["R_m"], ops["slip"], base.soil_props()["kr"])
    extra = {"rut_depth_m": np.where(ops["slip"] > 0, -kappa * j, 0.0),
             "sinkage_m": 0.006 * (ops["load_N"] / 35e3) ** 2 + d}
    meas = {}
    for c in ("Fx_N", "My_Nm", "sinkage_m", "rut_depth_m"):
        t = y[c] + extra.get(c, 0.0)
        meas[c] = t + rng.normal(0.0, noise * float(np.sqrt(np.mean(y[c] ** 2))), t.size)
    return Campaign(dict(ops), np.array([""] * ops["load_N"].size), meas, {"speed_mps"}, ["synthetic"])


def test_planted_effect_on_top_of_a_planted_control_effect_is_recovered():
    """Control: transport kappa_r = 0.6 + a shared sinkage misfit. Effect campaign: the same +
    lug tips 20 mm deep. The control names the transport (kappa_r within 0.1 of 0.6); the effect
    campaign names the lug penetration with d within 2 mm of 20 mm and not the transport (it is
    the control's, held with its fitted size); d is the mean paired sinkage difference."""
    base, ops = ClosedFormBase(), _ops()
    ctl, eff = _world(base, ops, seed=1), _world(base, ops, d=0.02, seed=2)
    r = np.arange(ctl.n)[::-1]                       # the control's rows in another order: paired by operating point
    ctl = Campaign({k: v[r] for k, v in ctl.ops.items()}, ctl.group, {k: v[r] for k, v in ctl.meas.items()},
                   ctl.given, ["control"])
    an = diagnose_with_control(eff, ctl, base, CFG)
    assert an["control"]["named"] == ["no_side_escape:soil_transport"]
    assert an["control"]["params"]["no_side_escape:soil_transport"]["kappa_r"] == pytest.approx(0.6, abs=0.1)
    keys = [c.key for c in an["selected"]]
    assert keys == ["tread_lugs:penetration"]
    assert an["control"]["shared"] == []
    assert an["prob"].nuis == [] and an["at"] == an["control"]["analysis"]["at"]   # the control's calibration held
    d = an["results"]["tread_lugs:penetration"]["model"].full.x[0]
    assert d == pytest.approx(0.02, abs=2e-3)
    assert d == pytest.approx(float(np.mean(eff.meas["sinkage_m"] - ctl.meas["sinkage_m"][r])), rel=1e-3)


def test_the_control_effect_alone_is_not_reported_as_the_withheld_one():
    """Both campaigns carry only the shared transport and misfit (independent noise): the
    control names the transport, the effect campaign names nothing, and a smaller or larger
    transport on the effect side is flagged as shared, never as a new cause."""
    base, ops = ClosedFormBase(), _ops()
    ctl = _world(base, ops, seed=1)
    an = diagnose_with_control(_world(base, ops, seed=3), ctl, base, CFG)
    assert an["control"]["named"] == ["no_side_escape:soil_transport"]
    assert an["selected"] == []
    # the ordinary diagnosis of the same campaign does name the (shared) transport: the control is what removes it
    assert "no_side_escape:soil_transport" in [c.key for c in diagnose(_world(base, ops, seed=3), base, CFG)["selected"]]
    big = diagnose_with_control(_world(base, ops, kappa=1.2, seed=3), ctl, base, CFG)
    assert [c.key for c in big["selected"]] == ["no_side_escape:soil_transport"]
    assert big["control"]["shared"] == ["no_side_escape:soil_transport"]


def test_a_campaign_against_itself_has_no_gap(tmp_path):
    p = DATA / "fe_made_smooth.csv"
    rep = run_gap(p, tmp_path / "self", base=ClosedFormBase(), config=CFG, plots=False, control=p)
    assert rep["verdict"]["status"] == "no_gap"
    assert rep["verdict"]["effects"] == []
    assert all(v == pytest.approx(0.0, abs=1e-12) for v in rep["baseline"]["recalibrated_nrmse"].values())
    assert "control" in rep and rep["control"]["sources"]


def test_twin_rows_and_bad_controls():
    base, ops = ClosedFormBase(), _ops()
    camp = _world(base, ops)
    order = np.arange(camp.n)[::-1]
    rev = Campaign({k: v[order] for k, v in camp.ops.items()}, camp.group, {k: v[order] for k, v in camp.meas.items()},
                   camp.given, ["r"])
    assert np.array_equal(twin_rows(camp, rev), order)
    short = _world(base, _ops(loads=(15e3, 25e3)))
    with pytest.raises(KimaValueError, match="no twin"):
        twin_rows(camp, short)
    dup = Campaign({k: np.concatenate([v, v[:1]]) for k, v in camp.ops.items()}, np.array([""] * (camp.n + 1)),
                   {k: np.concatenate([v, v[:1]]) for k, v in camp.meas.items()}, camp.given, ["d"])
    with pytest.raises(KimaValueError, match="share the operating point"):
        twin_rows(camp, dup)
    no_rut = Campaign(camp.ops, camp.group, {k: v for k, v in camp.meas.items() if k != "rut_depth_m"},
                      camp.given, ["n"])
    with pytest.raises(KimaValueError, match="rut_depth_m"):
        diagnose_with_control(camp, no_rut, base, CFG)


def test_cli_control_option_and_its_errors(tmp_path, capsys):
    from solver.cli import main

    smooth, lugs = DATA / "fe_made_smooth.csv", DATA / "fe_made_lugs.csv"
    assert main(["gap", str(lugs), "--control", str(smooth), "--out", str(tmp_path / "o"), "--base", "closed_form",
                 "--candidates", "tread_lugs", "--no-plots"]) == 0
    assert "tread_lugs" in capsys.readouterr().out
    assert main(["gap", str(lugs), "--control", str(DATA / "fe_made_passes_3d.csv"), "--out", str(tmp_path / "e"),
                 "--base", "closed_form", "--no-plots"]) != 0
    assert "control" in capsys.readouterr().err


# ---- the shipped FE-made pairs (KIMA base, no FE run) ---------------------------------------------

def _kima(soil):
    from solver.gap.base import KimaBase
    from solver.model import ModelConfig, Soil, Tire

    s = Soil.from_toml(DATA / "fe_made_base_soil_chapter5.toml") if soil == "fe" else Soil.test_field_seed()
    return KimaBase(Tire.bridgestone_10_00_20(), s, ModelConfig(mode="rigid"))


@pytest.mark.parametrize("soil", ["fe", "seed"])
def test_fe_lugs_named_against_the_smooth_control_with_the_lug_height(soil):
    """With the smooth wheel on the same slab as control the lugs are named by their penetration
    with either base; d is the pair's mean sinkage difference and within 5 mm of the FE wheel's
    lug height; the roles swapped (the smooth wheel against the lugged one) name nothing."""
    from solver.fe.rolling import LUG_DEFAULTS

    base = _kima(soil)
    lugs, smooth = load_campaign(DATA / "fe_made_lugs.csv"), load_campaign(DATA / "fe_made_smooth.csv")
    an = diagnose_with_control(lugs, smooth, base)
    assert [c.key for c in an["selected"]][:1] == ["tread_lugs:penetration"]
    d = an["results"]["tread_lugs:penetration"]["model"].full.x[0]
    tw = twin_rows(lugs, smooth)
    assert d == pytest.approx(float(np.mean(lugs.meas["sinkage_m"] - smooth.meas["sinkage_m"][tw])), rel=1e-3)
    assert abs(d - LUG_DEFAULTS["lug_height"]) < 5e-3
    assert diagnose_with_control(smooth, lugs, base)["selected"] == []


def test_fe_passes_swapped_control_names_nothing(tmp_path):
    """The pass labels swapped (the virgin pass labelled as the second), against its own pass 1
    (the original second pass): no effect is named."""
    from solver.gap.fe_made import _pass_only, _relabel_passes

    sw = _relabel_passes(DATA / "fe_made_passes.csv", tmp_path / "sw.csv")
    rep = run_gap(sw, tmp_path / "o", base=_kima("seed"), plots=False,
                  control=_pass_only(sw, tmp_path / "sw1.csv", 1))
    assert rep["verdict"]["effects"] == []
