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
