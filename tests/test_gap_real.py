"""The seed's real cases as gap campaigns: files against the seed tables, and the diagnosis against ch. 7.3."""

import math

import numpy as np
import pytest

from solver.gap import KimaBase, load_campaign
from solver.gap.campaigns import build_all, campaign_path, run_real_cases


def _mf(x, D, C, B, E, Sh=0.0, Sv=0.0):
    # seed eq. (4.23), written out independently of solver.gap.campaigns
    u = B * (x + Sh)
    return D * math.sin(C * math.atan(u - E * (u - math.atan(u)))) + Sv


def test_shipped_files_are_what_the_builder_writes(tmp_path):
    for p in build_all(tmp_path):
        assert p.read_text() == campaign_path(p.stem).read_text(), p.name


def test_rolling_campaign_matches_seed_ch_6_4_2():
    c = load_campaign(campaign_path("rolling_tests_measured"))
    # seed text: 6.23, 9.55, 6.97, 10.08 kN and 27.5, 32.4, 31.8, 39.2 mm (resisting force: Fx < 0)
    np.testing.assert_allclose(c.meas["Fx_N"], [-6230, -9550, -6970, -10080])
    np.testing.assert_allclose(c.meas["rut_depth_m"], [0.0275, 0.0324, 0.0318, 0.0392])
    np.testing.assert_array_equal(c.ops["towed"], 1)
    assert set(c.ops["speed_mps"]) == {0.25}


def test_fe_longitudinal_matches_table_5_11():
    c = load_campaign(campaign_path("fe_longitudinal"))
    # Table 5.11, 500 kPa / 20 kN: D=1.574 C=0.477 B=2.932 E=-0.0955 Sh=0.161 Sv=-0.449
    m = (c.ops["load_N"] == 20e3) & (c.ops["inflation_kPa"] == 500)
    for s, fx in zip(c.ops["slip"][m], c.meas["Fx_N"][m]):
        assert fx == pytest.approx(20e3 * _mf(s, 1.574, 0.477, 2.932, -0.0955, 0.161, -0.449), abs=2e-3)
    assert c.ops["slip"].min() == pytest.approx(-0.5) and c.ops["slip"].max() == pytest.approx(0.3)


def test_table_5_12_reading_rad_normalised_agrees_with_the_seed_text():
    """Ch. 5.5.6: lateral force grows with load and falls with inflation pressure; 3.72 kN at 6.4 deg."""
    c = load_campaign(campaign_path("fe_lateral"))
    a, L, p, fy = c.ops["slip_angle_deg"], c.ops["load_N"], c.ops["inflation_kPa"], c.meas["Fy_N"]
    assert np.all(fy < 0)                                            # docs/design.md §2: alpha > 0 -> Fy < 0
    at20 = {(l, q): -fy[(a == 20) & (L == l) & (p == q)][0] for l in (20e3, 30e3) for q in (500, 700)}
    assert at20[30e3, 500] > at20[20e3, 500] and at20[30e3, 700] > at20[20e3, 700]
    assert at20[20e3, 500] > at20[20e3, 700] and at20[30e3, 500] > at20[30e3, 700]
    # every row of the file is eq. (5.20) with the seed's Table 5.12 coefficients (typed here from the
    # seed, not read from solver/data) in this reading: x in rad, Fy = -Fz Y(x); the file rounds to 1 mN
    table_5_12 = {(20e3, 500): (12.388, 0.338, 0.030, -18470, 0.779, 0.585),
                  (30e3, 500): (11.372, 0.329, 0.023, -36420, 0.676, 0.614),
                  (20e3, 700): (12.400, 0.363, 0.022, -34850, 0.727, 0.700),
                  (30e3, 700): (9.855, 0.339, 0.024, -23300, 0.644, 0.756)}
    assert {(l, q) for l, q in zip(L, p)} == set(table_5_12)
    for ai, li, qi, fi in zip(a, L, p, fy):
        D, C, B, E, A, n = table_5_12[li, qi]
        x = math.radians(ai)
        assert fi == pytest.approx(-li * (_mf(x, D, C, B, E) + A * math.tan(x) ** n), abs=2e-3), (ai, li, qi)
    # the seed's FE run at 6.4 deg stabilises near 3.72 kN: the file's 700 kPa / 30 kN curve, interpolated
    # between its 6 and 8 deg rows, lies within 20 % of it in this reading
    m = (L == 30e3) & (p == 700)
    f64 = -np.interp(6.4, a[m], fy[m])
    assert 0.8 * 3.72e3 < f64 < 1.2 * 3.72e3
    # the other reading (deg, kN; tan on the angle in rad) makes the lateral force fall with load,
    # against the seed's text
    d = load_campaign(campaign_path("fe_lateral_deg_kN"))
    for ai, li, qi, fi in zip(d.ops["slip_angle_deg"], d.ops["load_N"], d.ops["inflation_kPa"], d.meas["Fy_N"]):
        D, C, B, E, A, n = table_5_12[li, qi]
        assert fi == pytest.approx(-1e3 * (_mf(ai, D, C, B, E) + A * math.tan(math.radians(ai)) ** n),
                                   abs=2e-3), (ai, li, qi)
    m20 = d.ops["slip_angle_deg"] == 20
    f500 = {l: -d.meas["Fy_N"][m20 & (d.ops["load_N"] == l) & (d.ops["inflation_kPa"] == 500)][0] for l in (20e3, 30e3)}
    assert f500[30e3] < f500[20e3]


@pytest.fixture(scope="module")
def real(tmp_path_factory):
    out = tmp_path_factory.mktemp("real")
    return out, run_real_cases(out, show_plot=False, cases=("measured", "rolling", "fe"))


def test_fe_case_finds_the_exact_braking_kinematics(real):
    """The FE longitudinal runs were set up with v = r w / (1 + i) when braking (seed ch. 5.5.5 and
    solver.gap.campaigns): the exact braking form must describe them better than the seed's eq. (4.7)."""
    out, reps = real
    rep = reps["fe"]
    v = rep["verdict"]
    assert v["status"] in ("explained", "partly_explained")
    eff = {e["key"]: e for e in rep["effects"]}
    assert eff["model_form:braking"]["selected"]
    assert eff["multi_pass:rut_memory"]["status"].startswith("not identifiable")       # no 'pass' column
    assert eff["pressure_sinkage:stiffening"]["status"].startswith("not identifiable")  # no sinkage/rut
    # seed ch. 7.3: the FE lateral force exceeds KIMA's through bulldozing: the evidence points that way
    assert eff["lateral_bulldozing:eq5.20"]["delta_bic"] < 0 and eff["lateral_bulldozing:eq5.20"]["shrink"] > 0
    assert set(rep["channels"]) == {"Fx_N", "Fy_N"}
    assert (out / "fe" / "parity.png").is_file() and (out / "fe" / "report.json").is_file()


def test_rolling_tests_alone_cannot_decide(real):
    """Four towed tests: no slip, slip-angle, pass or speed variation; the candidates that are identifiable
    (stiffening, model forms) cannot pass the row-level paired test with 4 values per channel."""
    rep = real[1]["rolling"]
    ident = {e["key"] for e in rep["effects"] if e["identifiable"]}
    assert ident <= {"pressure_sinkage:stiffening", "model_form:spin_moment", "model_form:braking",
                     "model_form:theta_m_slip"}
    assert not any(e["selected"] for e in rep["effects"])
    assert rep["verdict"]["status"] == "unexplained" and rep["verdict"]["decidable"]
    # towed: the base solves My = 0 at each point
    camp = load_campaign(campaign_path("rolling_tests_measured"))
    y = KimaBase().evaluate(camp.ops)
    # (the root finder stops at |My| < 1e-6 Fz; at slip 0 the same points have |My| of about 7-9 kN m)
    assert np.all(np.abs(y["My_Nm"]) < 1e-5 * camp.ops["load_N"])


def test_measured_campaign_with_static_tests_names_the_pressure_sinkage_gap(real):
    """Rolling + static tests: the rut is far too deep with the Table 7.1 soil (calibrated to 20 mm plate
    sinkage); the depth-dependent stiffening is identifiable, accepted, and brings the ruts to the seed's values."""
    out, reps = real
    rep = reps["measured"]
    v = rep["verdict"]
    assert v["effects"][:1] == ["pressure_sinkage"]
    eff = {e["key"]: e for e in rep["effects"]}
    s_lo, s_hi = eff["pressure_sinkage:stiffening"]["params_ci95"]["s"]
    assert 0.0 < s_lo <= s_hi <= 3.0
    assert rep["baseline"]["raw_nrmse"]["rut_depth_m"] > 1.0            # KIMA sinks several times deeper
    assert v["heldout_nrmse_after"]["rut_depth_m"] < 0.5 * rep["baseline"]["heldout_nrmse"]["rut_depth_m"]
    assert (out / "measured" / "candidates.png").is_file()
