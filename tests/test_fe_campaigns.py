"""FE campaigns (solver.fe.campaigns): the ch. 6.4.2 comparison table and the lugs pair as gap campaigns.

Tiny mass-scaled slabs and short runs: these check the tables' contract (the seed's values
read independently from the shipped CSV, the relative errors, one run per load for the rigid
wheel, campaign files the gap reader accepts), not the FE numbers (docs/fe_rolling.md).
"""

import csv
import math

import pytest

from solver.fe.campaigns import lug_campaign, rolling_tests

QUICK = dict(mesh="tiny", plane_strain=True, mass_scaling_dt=4e-4, travel=0.12, progress=False, load_time=0.1,
             ramp_time=0.1)


def _seed_rows():
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "solver" / "data" / "measured_rolling_tests.csv"
    with open(path) as fh:
        return list(csv.DictReader(ln for ln in fh if not ln.startswith("#")))


def test_rolling_tests_table_against_the_seed(tmp_path):
    # the coarse slab: on the tiny one the test-field soil's geostatic start trips the engine's
    # energy blow-up guard (kinetic energy 1e-4 J against ~0 J put in; docs/fe_rolling.md)
    rep = rolling_tests(tmp_path, **dict(QUICK, mesh="coarse"))
    rows = rep["rows"]
    seed = _seed_rows()
    assert len(rows) == len(seed) == 4
    for r, s in zip(rows, seed):
        assert r["load_N"] == float(s["load_kN"]) * 1e3 and r["inflation_kPa"] == float(s["inflation_kPa"])
        assert r["Fx_measured_N"] == pytest.approx(float(s["Fx_measured_kN"]) * 1e3)
        assert r["rut_seed_fe_m"] == pytest.approx(float(s["rut_depth_fe_mm"]) / 1e3)
        assert r["Fx_fe_N"] > 0.0                                   # a resisting force magnitude
        assert r["Fx_err_measured"] == pytest.approx(r["Fx_fe_N"] / r["Fx_measured_N"] - 1.0)
    # the rigid wheel has no inflation: the 500 and 700 kPa tests of a load are one run
    by = {}
    for r in rows:
        by.setdefault(r["load_N"], set()).add(r["Fx_fe_N"])
    assert all(len(v) == 1 for v in by.values()) and len(by) == 2
    with open(rep["files"]["csv"]) as fh:
        got = list(csv.DictReader(ln for ln in fh if not ln.startswith("#")))
    assert len(got) == 4 and math.isclose(float(got[0]["Fx_fe_N"]), rows[0]["Fx_fe_N"], rel_tol=1e-5)
    assert rep["files"]["png"].stat().st_size > 10_000


def test_lug_campaign_pair_is_a_gap_campaign(tmp_path):
    from solver.gap.data import load_campaign

    r = lug_campaign(tmp_path, loads=(34e3,), slips=(0.0, 0.2, 0.4), soil="chapter5", **QUICK)
    for name in ("smooth", "lugs"):
        camp = load_campaign(r[name])                     # the gap reader accepts it
        assert len(r["rows"][name]) == 3
        assert camp is not None
    # one cause differs: the same operating points in both files
    key = lambda rows: [(x["load_N"], x["slip"]) for x in rows]  # noqa: E731
    assert key(r["rows"]["smooth"]) == key(r["rows"]["lugs"])
    assert r["png"].stat().st_size > 10_000


# ---- the second pass in the rut (roll(passes=2)) and the FE-made campaigns ---------------------------

PASS = dict(soil="chapter5", load=20e3, slip=0.0, mesh="tiny", plane_strain=True, mass_scaling_dt=4e-4,
            load_time=0.1, ramp_time=0.1, progress=False)


def test_second_pass_starts_from_the_first_pass_state():
    import numpy as np

    from solver.fe.rolling import roll

    travel, run_out = 0.24, 0.3
    # the reference: one pass over the same bed and the same time line as the first pass
    one = roll(travel=travel + run_out, **PASS)
    two = roll(travel=travel, run_out=run_out, passes=2, lift_time=0.2, settle_time=0.1, **PASS)
    first = two.earlier[0]
    assert len(two.earlier) == 1 and first.params["pass"] == 1 and two.params["pass"] == 2
    # the first pass is the single run, step for step (the same run up to the lift)
    n = min(len(one.history["time_s"]), len(first.history["time_s"])) - 1
    for k in ("time_s", "Fx_N", "Fz_N", "My_Nm", "sinkage_m"):
        np.testing.assert_array_equal(first.history[k][:n], one.history[k][:n])
    # the rut continues: the second pass rolls in the first's rut, deeper below the original surface
    # than that rut, but its own increment is smaller than the first pass's sinkage on virgin soil
    # (the compacted soil is stiffer)
    rut1, z1, z2 = first.rut_depth_m, first.steady["sinkage_m"], two.steady["sinkage_m"]
    assert 0.0 < rut1 < z1 and z2 > rut1
    assert z2 - rut1 < 0.8 * z1
    # the wheel carried the load on both passes
    assert abs(first.steady["Fz_N"] / 20e3 - 1.0) < 0.05 and abs(two.steady["Fz_N"] / 20e3 - 1.0) < 0.05
    # the cap hardening variable (state[:, 1], plastic volume strain, compaction +) is carried over:
    # under the common stretch it is nowhere below the single pass's value (which ends with the wheel
    # at the far end, so that stretch is passed in both), and it grew where the second wheel compacted
    c = one.soil["centroids"]
    assert np.array_equal(c, two.soil["centroids"])            # the same bed
    sel = (c[:, 0] > 0.05) & (c[:, 0] < travel - 0.05) & (c[:, 2] > -0.1)
    e1, e2 = one.soil["state"][sel, 1], two.soil["state"][sel, 1]
    assert e1.max() > 1e-3
    assert np.all(e2 >= e1 - 0.05 * e1.max())
    assert e2.sum() > 1.02 * e1.sum()
    # energy balance of the whole two-pass run (the wheel's return moves no soil node)
    assert two.params["energy_balance_error"] < 1e-3


def test_passes_input_is_checked():
    from solver.errors import KimaValueError
    from solver.fe.rolling import roll

    for bad in (0, 1.5, "2", True):
        with pytest.raises(KimaValueError, match="passes"):
            roll(passes=bad, **dict(PASS, travel=0.1))


def test_pass_campaign_files_load_in_kima_gap(tmp_path):
    from solver.fe.campaigns import GAP_COLUMNS, PROVENANCE_COLUMNS, second_pass_campaign
    from solver.gap.data import load_campaign

    r = second_pass_campaign(tmp_path, loads=(20e3,), slips=(0.0, 0.2), mesh="tiny", travel=0.2, run_out=0.3,
                             load_time=0.1, ramp_time=0.1, lift_time=0.2, progress=False)
    with open(r["passes"]) as fh:
        rows = list(csv.DictReader(ln for ln in fh if not ln.startswith("#")))
    head = list(rows[0])
    assert set(head) >= {"load_N", "slip", "slip_angle_deg", "pass", "Fx_N", "sinkage_m"}
    assert set(head) <= set(GAP_COLUMNS) | set(PROVENANCE_COLUMNS) | {"pass"}
    # provenance: every run's status and set-up (the gap reader ignores these columns)
    assert set(PROVENANCE_COLUMNS) <= set(head) and head[-1] == "pass"
    assert all(x["fe_status"] in ("ok", "not_steady") and x["fe_model"] == "plane_strain_slab"
               and x["fe_mesh"] == "tiny" and x["fe_soil"] == "chapter5" and x["fe_lugs"] == "0"
               and float(x["fe_travel_m"]) == 0.2 for x in rows)
    camp = load_campaign(r["passes"])                          # the gap reader accepts it
    assert camp.n == 4 and sorted(set(camp.ops["pass"])) == [1.0, 2.0]
    for k in ("first", "second"):
        assert load_campaign(r[k]).n == 2
    # paired: the same operating points in both passes
    key = lambda rows: [(x["load_N"], x["slip"]) for x in rows]  # noqa: E731
    assert key(r["rows"]["first pass"]) == key(r["rows"]["second pass"])
    assert r["png"].stat().st_size > 10_000


def _fe_passes_subset(src, dst, swap=False, channels=("sinkage_m",)):
    """The shipped FE campaign with only ``channels`` (and the pass labels 1 <-> 2 swapped)."""
    lines = open(src).read().splitlines()
    rows = list(csv.DictReader(ln for ln in lines if not ln.startswith("#")))
    drop = {"Fx_N", "My_Nm", "sinkage_m", "rut_depth_m"} - set(channels)
    cols = [c for c in rows[0] if c not in drop]
    with open(dst, "w") as fh:
        w = csv.DictWriter(fh, fieldnames=cols, extrasaction="ignore", lineterminator="\n")
        w.writeheader()
        for r in rows:
            w.writerow(dict(r, **{"pass": {"1": "2", "2": "1"}[r["pass"]]}) if swap else r)
    return dst


def test_gap_reads_the_fe_second_pass_the_right_way_round(tmp_path):
    """The FE-made second-pass campaign (shipped, ``solver/data/gap/fe_made_passes.csv``, its
    sinkage channel; docs/fe_rolling.md): the gap tool's multi-pass candidate fits a rut memory
    (f > 0) and lowers the held-out error on it, and fits none (f = 0, no gain) when the pair's
    roles are swapped (the virgin-soil pass labelled as the later one). The tool does not
    *accept* it on this campaign (paired test, docs)."""
    from pathlib import Path

    from solver.gap import run_gap
    from solver.gap.base import KimaBase
    from solver.gap.diagnose import GapConfig
    from solver.model import ModelConfig, Soil, Tire

    data = Path(__file__).resolve().parents[1] / "solver" / "data" / "gap" / "fe_made_passes.csv"
    base = KimaBase(Tire.bridgestone_10_00_20(), Soil.test_field_seed(), ModelConfig().replace(mode="rigid"))
    cfg = GapConfig(candidates=("multi_pass",))

    def fit(path):
        rep = run_gap(path, None, base=base, config=cfg, plots=False)
        (e,) = [e for e in rep["effects"] if e["key"] == "multi_pass:rut_memory"]
        assert e["identifiable"]
        return e

    right = fit(_fe_passes_subset(data, tmp_path / "right.csv"))
    swapped = fit(_fe_passes_subset(data, tmp_path / "swapped.csv", swap=True))
    assert right["params"]["f"] > 0.2 and right["shrink"] > 0.05
    assert swapped["params"]["f"] < 0.05 and swapped["shrink"] < 0.02


def test_cli_passes_bad_value_exits_with_the_field(tmp_path, capsys):
    from solver.cli import main

    assert main(["fe", "roll", "--load", "20e3", "--slip", "0.1", "--passes", "0", "--mesh", "tiny",
                 "--out", str(tmp_path / "bad")]) == 1
    assert "passes" in capsys.readouterr().err
    assert not (tmp_path / "bad").exists()


def test_gap_report_of_a_campaign_too_small_for_folds(tmp_path):
    """A tiny FE campaign (the first pass at one load, four slips) has fewer than 2 folds: the
    candidates are reported as not evaluated and report.md is still written (it used to fail on
    them)."""
    from pathlib import Path

    from solver.gap import run_gap
    from solver.gap.base import ClosedFormBase
    from solver.model import Soil, Tire

    src = Path(__file__).resolve().parents[1] / "solver" / "data" / "gap" / "fe_made_passes.csv"
    lines = [ln for ln in open(src).read().splitlines() if not ln.startswith("#")]
    small = tmp_path / "small.csv"
    first = [ln for ln in lines[1:] if ln.endswith(",1")][:4]   # pass 1, 15 kN, 4 slips
    small.write_text("\n".join([lines[0]] + first) + "\n")
    rep = run_gap(small, tmp_path / "gap", base=ClosedFormBase(Tire.bridgestone_10_00_20(), Soil.test_field_seed()),
                  plots=False)
    assert rep["n_points"] == 4
    text = (tmp_path / "gap" / "report.md").read_text()
    assert "not evaluated (fewer than 2 folds)" in text
