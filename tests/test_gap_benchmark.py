"""A few seeds of the synthetic identification benchmark (the full one is `kima gap-benchmark`, bench/bench_gap.py)."""

import numpy as np
import pytest

from solver.gap.benchmark import EFFECTS, PRIMARY, make_base, run_benchmark, synthetic_campaign
from solver.gap.transient import diagnose_transient, synthetic_runs


def test_truth_forms_differ_from_the_candidates_and_have_the_requested_size():
    base = make_base("closed_form")
    camp = synthetic_campaign(base, ("lateral_bulldozing",), (3.5,), seed=3, noise=0.04)
    neg = synthetic_campaign(base, (), (), seed=3, noise=0.04)
    d = camp.meas["Fy_N"] - neg.meas["Fy_N"]            # same seed: same noise, same perturbation
    # size = RMS of the effect / noise on the primary channel, the noise being 4 % of the noise-free
    # base RMS; the measured (noisy) RMS differs from that by well under 1 % at 4 % noise
    sig = 0.04 * np.sqrt(np.mean(neg.meas["Fy_N"] ** 2))
    assert np.sqrt(np.mean(d ** 2)) / sig == pytest.approx(3.5, rel=0.02)
    for c in ("Fx_N", "My_Nm", "sinkage_m"):
        np.testing.assert_allclose(camp.meas[c], neg.meas[c])          # acts on Fy only
    # the injected Fy effect is sin^1.5 * sqrt(sinkage), not the candidate's tan^n: at fixed load and
    # slip 0 no power of tan(alpha) fits it (a tan^n truth would leave a round-off residual in log-log)
    m = (camp.ops["load_N"] == 15e3) & (camp.ops["slip_angle_deg"] > 0) & (camp.ops["slip"] == 0)
    assert np.unique(camp.ops["slip_angle_deg"][m]).size >= 3
    x, y = np.log(np.tan(np.radians(camp.ops["slip_angle_deg"][m]))), np.log(np.abs(d[m]))
    resid = y - np.polyval(np.polyfit(x, y, 1), x)
    assert np.max(np.abs(resid)) > 0.01
    for e in EFFECTS:
        assert PRIMARY[e] in ("Fx_N", "Fy_N", "sinkage_m")


def test_benchmark_one_seed_closed_form():
    res = run_benchmark(1, base="closed_form", progress=False, first_seed=1)
    s, per = res["summary"], res["per_scenario"]
    assert s["negative_control"]["correct"] == 1.0
    # the closed-form base has no rut memory: multi-pass is not identifiable there, so its truth
    # must come out unexplained, never as a wrong effect
    for lab in ("lateral_bulldozing", "tread_lugs", "slip_sinkage", "soil_damping"):
        assert per[f"{lab}/large"]["correct"] == 1.0, lab
    mp = [r for r in res["runs"] if r["scenario"].startswith("multi_pass")]
    assert all(r["status"] == "unexplained" and not r["wrong"] for r in mp)
    assert s["small"]["wrong"] <= 0.1
    assert s["out_of_library"]["correct"] == 1.0
    assert per["two_effects"]["correct"] == 1.0
    right_large = [r["shrink"] for r in res["runs"] if r["scenario"].endswith("/large") and r["correct"]]
    assert np.median(right_large) >= 0.5


def test_benchmark_kima_base_one_seed_subset():
    res = run_benchmark(1, base="kima", progress=False, only=("negative_control", "lateral_bulldozing/large",
                                                              "out_of_library"))
    per = res["per_scenario"]
    assert per["negative_control"]["correct"] == 1.0
    assert per["lateral_bulldozing/large"]["correct"] == 1.0
    assert per["out_of_library"]["correct"] == 1.0


def test_transient_candidate_found_and_negative_control():
    base = make_base("closed_form")
    fast = diagnose_transient(synthetic_runs(base, kappa_true=0.4, seed=1), base)["report"]
    assert fast["verdict"]["status"] == "explained"
    lo, hi = fast["effects"][0]["params_ci95"]["kappa"]
    assert lo <= 0.4 <= hi or abs(fast["effects"][0]["params"]["kappa"] - 0.4) < 0.03
    same = diagnose_transient(synthetic_runs(base, kappa_true=1.0, seed=2), base)["report"]
    assert same["verdict"]["status"] == "no_gap"
