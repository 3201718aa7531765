"""The sweep's tire and pressure dimension (solver.fe.roll_sweep: ``--tire deformable --inflation``).

Cheap checks: the refusals of what the deformable tire cannot roll, the pressure column's
contract (empty for the rigid wheel in the sweep's record, a labelled finite number in the
campaign file the MF fit reads, one wheel model per campaign), and one quick deformable sweep
through ``kima fe sweep`` (tiny mesh, a few centimetres, the tire mass scaled to 1e-4 s: not the
calibrated tire, a check of the plumbing and of the sign of Fx with the slip).
The shipped deformable table is checked in tests/test_fe_mf_identified.py.
"""

import csv
import math

import pytest

from solver.errors import KimaValueError
from solver.fe.roll_sweep import DEFORMABLE_RUN, RIGID_INFLATION_LABEL_KPA, sweep_cases, write_rows
from solver.model import Tire


def _rows(path):
    with open(path) as fh:
        return list(csv.DictReader(ln for ln in fh if not ln.startswith("#")))


def test_deformable_cases_carry_the_pressure_dimension():
    c = sweep_cases([20e3, 30e3], [-0.1, 0.2], towed=True, tire="deformable", inflations=[500e3, 700e3],
                    mesh="tiny")
    assert len(c) == 2 * 2 * 3
    assert {(x["inflation"], x["load"]) for x in c} == {(p, ld) for p in (500e3, 700e3) for ld in (20e3, 30e3)}
    for x in c:
        assert x["plane_strain"] is False and x["deformable"] is True
        assert x["subcycle"] == DEFORMABLE_RUN["subcycle"] and x["tire_dt"] == DEFORMABLE_RUN["tire_dt"]
    assert sum(x["slip"] is None for x in c) == 4                    # one towed run per node
    # no inflation given: the tire's own (roll() uses Tire.inflation_pressure), no key in the case
    assert all("inflation" not in x for x in sweep_cases([20e3], [0.0], tire="deformable"))


@pytest.mark.parametrize("kw, field", [
    (dict(tire="deformable", plane_strain=True), "plane_strain"),
    (dict(tire="deformable", lugs=True), "lugs"),
    (dict(tire="deformable", inflations=[]), "inflation"),
    (dict(tire="deformable", inflations=[math.nan]), "inflation"),
    (dict(tire="deformable", inflations=[-5e5]), "inflation"),
    (dict(tire="rigid", inflations=[500e3]), "inflation"),
    (dict(tire="bias-ply"), "tire"),
])
def test_unsupported_combinations_are_refused(kw, field):
    with pytest.raises(KimaValueError) as ei:
        sweep_cases([20e3], [0.0], **kw)
    assert ei.value.field == field


def test_cli_refuses_with_the_field_and_exit_1(tmp_path, capsys):
    from solver.cli import main

    base = ["fe", "sweep", "--loads", "20e3", "--slips", "0", "--mesh", "tiny", "--workers", "0", "--no-progress",
            "--out", str(tmp_path / "fe.csv")]
    assert main(base + ["--tire", "deformable", "--lugs"]) == 1
    assert "lugs" in capsys.readouterr().err
    assert main(base + ["--inflation", "500e3"]) == 1                     # rigid wheel: no inflation
    assert "rigid wheel has no inflation" in capsys.readouterr().err
    assert main(base + ["--tire-dt", "1e-4"]) == 1                        # rigid wheel: no tire step
    assert "tire_dt" in capsys.readouterr().err
    assert not (tmp_path / "fe.csv").exists()


def _row(**kw):
    r = dict(load_N=20e3, slip=0.1, slip_angle_deg=0.0, speed_mps=0.25, towed=0, Fx_N=1e3, Fy_N=0.0, Mz_Nm=0.0,
             My_Nm=-1e3, sinkage_m=0.02, rut_depth_m=0.02, Fz_N=20e3, status="ok", error="")
    r.update(kw)
    return r


def test_pressure_column_contract(tmp_path):
    """Sweep record: a rigid row's inflation cell is empty, a deformable row's is its modelled pressure.
    Campaign (every cell finite, the MF fit's node pressure): the rigid rows' label with a # line
    saying it is one; one wheel model per campaign (a 700 kPa rigid row and a 700 kPa deformable row
    would be one MF node)."""
    rigid = [_row(tire_model="rigid", inflation_kPa=RIGID_INFLATION_LABEL_KPA),
             _row(tire_model="rigid", inflation_kPa=RIGID_INFLATION_LABEL_KPA, slip=0.2, status="not_steady")]
    write_rows(rigid, tmp_path / "rig.csv")
    rec = _rows(tmp_path / "rig.csv")
    assert [r["inflation_kPa"] for r in rec] == ["", ""] and {r["tire_model"] for r in rec} == {"rigid"}
    write_rows(rigid, tmp_path / "rig_mf.csv", statuses=("ok",))
    text = (tmp_path / "rig_mf.csv").read_text()
    assert "not a modelled pressure" in text and "# tire_model: rigid" in text
    camp = _rows(tmp_path / "rig_mf.csv")
    assert len(camp) == 1 and float(camp[0]["inflation_kPa"]) == Tire.bridgestone_10_00_20().inflation_pressure / 1e3
    assert "tire_model" not in camp[0] and "error" not in camp[0]

    deform = [_row(tire_model="deformable", inflation_kPa=500.0), _row(tire_model="deformable", inflation_kPa=700.0)]
    write_rows(deform, tmp_path / "def.csv")
    assert [float(r["inflation_kPa"]) for r in _rows(tmp_path / "def.csv")] == [500.0, 700.0]
    write_rows(deform, tmp_path / "def_mf.csv", statuses=("ok",))
    assert "not a modelled pressure" not in (tmp_path / "def_mf.csv").read_text()
    assert [float(r["inflation_kPa"]) for r in _rows(tmp_path / "def_mf.csv")] == [500.0, 700.0]

    with pytest.raises(KimaValueError) as ei:
        write_rows(rigid[:1] + deform[1:], tmp_path / "mixed_mf.csv", statuses=("ok",))
    assert ei.value.field == "tire_model" and not (tmp_path / "mixed_mf.csv").exists()


def test_quick_deformable_sweep_rows(tmp_path):
    """``kima fe sweep --tire deformable`` end to end at two pressures, one slip each
    (tiny mesh, the settings of the tire's one-step test in tests/test_fe_tiresoil.py: the tire mass
    scaled to 1e-4 s, ramps of a few centiseconds, 4 mm of travel; not the calibrated tire and not a
    steady state): every row deformable with its modelled pressure, a usable status, the tire on the
    soil, and the campaign file with the two pressures as two MF nodes' rows."""
    from solver.cli import main

    out = tmp_path / "fe.csv"
    rc = main(["fe", "sweep", "--tire", "deformable", "--inflation", "500e3", "700e3", "--soil-fe", "chapter5",
               "--loads", "20e3", "--slips", "0.2", "--mesh", "tiny", "--travel", "0.004", "--load-time",
               "0.03", "--ramp-time", "0.01", "--mass-scaling-dt", "1e-4", "--tire-dt", "1e-4", "--workers", "0",
               "--no-progress", "--out", str(out), "--campaign", str(tmp_path / "mf.csv"), "--accept-not-steady"])
    assert rc in (0, 3)
    rows = _rows(out)
    assert len(rows) == 2 and {r["tire_model"] for r in rows} == {"deformable"}
    assert sorted(float(r["inflation_kPa"]) for r in rows) == [500.0, 700.0]
    for r in rows:
        assert r["status"] in ("ok", "not_steady"), r
        assert float(r["Fz_N"]) > 1e3 and float(r["sinkage_m"]) > 0.0, r
    camp = _rows(tmp_path / "mf.csv")
    assert sorted(float(r["inflation_kPa"]) for r in camp) == [500.0, 700.0]
    assert "# tire_model: deformable" in (tmp_path / "mf.csv").read_text()


def test_fe_deformable_assembles_nodes_with_rigid_cornering_and_pressure_deflection(tmp_path):
    """solver.mf.fe_deformable: the rigid wheel's cornering rows are copied to every node pressure
    (marked rigid), only to loads that are fx nodes (>= 4 slips), each row's deflection_m is the load
    over the Table 5.10 secant K_t at its pressure (softer at 500 kPa); a node with the tire's own
    cornering rows keeps them (no rigid rows there); a combined-slip row, a node without cornering
    rows or with fewer than three of its own is refused."""
    from solver.mf.fe_deformable import assemble, main

    deform = [dict(load_N=20e3, slip=s, slip_angle_deg=0.0, inflation_kPa=p, speed_mps=0.25, towed=0,
                   Fx_N=1e4 * s, Fy_N=0.0, Mz_Nm=0.0, My_Nm=-1e3 * s, sinkage_m=0.03, Fz_N=20e3, status="ok")
              for p in (500.0, 700.0) for s in (-0.3, -0.1, 0.0, 0.1)]
    deform.append(dict(deform[2], load_N=30e3, sinkage_m=0.04))        # pure rolling only: not a node
    corner = [dict(load_N=ld, slip=0.0, slip_angle_deg=a, inflation_kPa=700.0, speed_mps=0.25, towed=0, Fx_N=0.0,
                   Fy_N=-100.0 * a, Mz_Nm=-a, My_Nm=0.0, sinkage_m=0.02, Fz_N=ld, status="ok")
              for ld in (20e3, 30e3) for a in (2.0, 5.0, 10.0)]
    rows = assemble(deform, corner)
    side = [r for r in rows if r["slip_angle_deg"] != 0.0]
    assert len(side) == 2 * 3 and all(r["tire_model"] == "rigid" and r["load_N"] == 20e3 for r in side)
    assert sorted({r["inflation_kPa"] for r in side}) == [500.0, 700.0]
    t = Tire.bridgestone_10_00_20()
    for r in rows:
        assert r["deflection_m"] == pytest.approx(r["load_N"] / t.at_pressure(r["inflation_kPa"] * 1e3, r["load_N"]).Kt)
    d = {r["inflation_kPa"]: r["deflection_m"] for r in rows if r["load_N"] == 20e3}
    assert d[500.0] > d[700.0]                                          # the softer tire deflects more
    with pytest.raises(KimaValueError) as ei:                          # combined slip: not this table's
        assemble([dict(deform[0], slip_angle_deg=5.0)] + deform[1:], corner)
    assert ei.value.field == "slip_angle_deg"
    with pytest.raises(KimaValueError) as ei:
        assemble(deform, [r for r in corner if r["load_N"] == 30e3])
    assert ei.value.field == "cornering"
    # the tire's own cornering rows at a node replace the rigid wheel's there (and only there)
    own = [dict(deform[2], slip_angle_deg=a, Fy_N=-80.0 * a, Mz_Nm=-0.5 * a) for a in (2.0, 6.0, 12.0)]
    own = [r for r in own if r["inflation_kPa"] == 500.0]
    rows = assemble(deform + own, corner)
    side = {(r["inflation_kPa"], r["tire_model"]): r for r in rows if r["slip_angle_deg"] != 0.0}
    assert set(side) == {(500.0, "deformable"), (700.0, "rigid")}
    assert sorted(r["Fy_N"] for r in rows if r["slip_angle_deg"] != 0.0 and r["inflation_kPa"] == 500.0) == \
        [-960.0, -480.0, -160.0]
    own7 = [dict(r, inflation_kPa=700.0) for r in own]
    assert all(r["tire_model"] == "deformable" for r in assemble(deform + own + own7, None)
               if r["load_N"] == 20e3)                                  # no rigid rows needed at all
    with pytest.raises(KimaValueError) as ei:                          # half a node's own: refused
        assemble(deform + own[:2], corner)
    assert ei.value.field == "deformable"
    # the command refuses a campaign that is not a deformable-tire one
    f = tmp_path / "rigid.csv"
    f.write_text("# tire_model: rigid\nload_N,slip\n20000,0\n")
    assert main([str(f), "--cornering", str(f), "--out", str(tmp_path / "o.csv")]) == 2
    assert not (tmp_path / "o.csv").exists()


def test_fe_deformable_reads_sweep_run_records(tmp_path):
    """``--runs``: the sweep's run records (the shipped 20 kN / 30 kN deformable runs) become the
    campaign's deformable rows, status ok only unless --accept-not-steady (each row keeps its status);
    a record that is not a deformable tire's is refused naming the file, nothing written."""
    from solver.mf.fe_deformable import main
    from solver._io import DATA_DIR, read_commented_csv
    runs = DATA_DIR / "mf_fe_deformable_runs.csv"
    recs = read_commented_csv(runs)
    cornering = str(DATA_DIR / "mf_fe_identified_sweep.csv")
    for accept, want in ((False, ("ok",)), (True, ("ok", "not_steady"))):
        out = tmp_path / f"c{accept}.csv"
        assert main(["--runs", str(runs), "--cornering", cornering, "--out", str(out)]
                    + (["--accept-not-steady"] if accept else [])) == 0
        got = [r for r in csv.DictReader(out.open()) if r["tire_model"] == "deformable"]
        assert len(got) == sum(r["status"] in want for r in recs)
        assert {r["fe_status"] for r in got} == set(want)
    bad = tmp_path / "rigid.csv"
    bad.write_text(runs.read_text().replace(",deformable,", ",rigid,"))
    assert main(["--runs", str(bad), "--cornering", cornering, "--out", str(tmp_path / "no.csv")]) == 2
    assert not (tmp_path / "no.csv").exists()


def test_fe_deformable_refuses_duplicate_points_and_later_runs_supersede(tmp_path, capsys):
    """Two rows at one operating point are refused (``deformable``), not fitted twice; with several
    ``--runs`` files a later file's row replaces an earlier one's at the same point, and the command
    says which."""
    from solver._io import DATA_DIR, read_commented_csv
    from solver.mf.fe_deformable import assemble, main, supersede
    recs = read_commented_csv(DATA_DIR / "mf_fe_deformable_runs.csv")
    with pytest.raises(KimaValueError) as ei:
        assemble(recs + [dict(recs[3])])
    assert ei.value.field == "deformable" and "same point" in str(ei.value)
    later = [dict(recs[5], Fx_N="-123.0"), dict(recs[0], load_N="25000")]
    rows, replaced = supersede([recs, later])
    assert len(rows) == len(recs) + 1 and replaced == [(500.0, 20e3, 0.0, 0.0, 0.0)]
    assert [float(r["Fx_N"]) for r in rows if r is later[0]] == [-123.0]
    assert not any(r is recs[5] for r in rows)
    # through the command: a second file holding a rerun of one point
    runs = DATA_DIR / "mf_fe_deformable_runs.csv"
    text = runs.read_text().splitlines()
    head = [ln for ln in text if ln.startswith("#")] + [next(ln for ln in text if not ln.startswith("#"))]
    rerun = tmp_path / "rerun.csv"
    cols = head[-1].split(",")
    rerun.write_text("\n".join(head + [",".join(str(dict(recs[5], Fx_N="-123.0")[c]) for c in cols)]) + "\n")
    out = tmp_path / "c.csv"
    assert main(["--runs", str(runs), str(rerun), "--cornering", str(DATA_DIR / "mf_fe_identified_sweep.csv"),
                 "--out", str(out)]) == 0
    assert "replaced by a later --runs file" in capsys.readouterr().err
    got = [r for r in csv.DictReader(out.open()) if r["tire_model"] == "deformable" and float(r["slip"]) == 0.0
           and float(r["load_N"]) == 20e3 and float(r["inflation_kPa"]) == 500.0 and float(r["slip_angle_deg"]) == 0]
    assert [float(r["Fx_N"]) for r in got] == [-123.0]
