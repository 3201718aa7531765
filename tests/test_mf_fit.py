"""MF fitting: the seed's fits refitted, power laws, tables fitted to KIMA and CSV sweeps, `kima mf fit`."""

import csv

import numpy as np
import pytest

from solver import Soil, Tire, sweep
from solver.errors import KimaFileError, KimaValueError
from solver.mf import evaluate, fit_mf, fit_power_law, load_table, mf_curve
from solver.mf.build import FitOptions, SweepData, compare_kima, fit_table, kima_sweep_data
from solver.mf.seed import seed_curves, seed_power_laws

TIRE, SOIL = Tire.bridgestone_10_00_20(), Soil.upland_sandy_loam()


@pytest.mark.parametrize("curve", seed_curves(n=41), ids=lambda c: c.label.replace(" ", "_"))
def test_seed_fits_refit(curve):
    # issue 5: regenerate the published curves and refit them, R^2 >= 0.999 (curves, not coefficients);
    # the fitter starts from its own data-driven guess, never from the published coefficients
    f = fit_mf(curve.x, curve.y, curve.model, n_starts=10)
    assert f.r2 >= 0.999
    x = np.linspace(curve.x.min(), curve.x.max(), 201)           # also between the fitted points
    err = np.max(np.abs(f(x) - mf_curve(x, **curve.coef)))
    assert err <= 0.02 * np.max(np.abs(curve.y))


@pytest.mark.parametrize("law", seed_power_laws(), ids=lambda r: f"{r['source']}_{r['tire']}_{r['x']}")
def test_seed_power_laws_refit(law):
    F = np.linspace(5e3, 40e3, 15)
    d = (F / law["a"]) ** (1 / law["n"])
    g = fit_power_law(d, F)
    assert g.r2 >= 0.999
    assert g.a == pytest.approx(law["a"], rel=1e-6) and g.n == pytest.approx(law["n"], rel=1e-6)


def test_fit_rejects_bad_data():
    with pytest.raises(KimaValueError):
        fit_mf([0, 0.1, 0.2, np.nan], [0, 1, 2, 3])
    with pytest.raises(KimaValueError):
        fit_mf([0, 0.1], [0, 1])
    with pytest.raises(KimaValueError):
        fit_power_law([0.0, 0.1], [1.0, 2.0])


@pytest.fixture(scope="module")
def kima_fit():
    data = kima_sweep_data(TIRE, SOIL, [10e3, 25e3, 40e3], (700e3,))
    table, report = fit_table(data, "kima", FitOptions(n_starts=6))
    return data, table, report


def test_kima_table_reproduces_kima(kima_fit):
    data, table, report = kima_fit
    assert all(r["r2"] > 0.999 for r in report if r["kind"] == "pure")
    # between the nodes too (17.5 and 32.5 kN are not nodes)
    e = compare_kima(table, TIRE, SOIL, [10e3, 17.5e3, 25e3, 32.5e3, 40e3], 700e3)
    assert e["pure_Fx"] < 3.0 and e["pure_Fy"] < 3.0
    assert e["combined_Fx"] < 8.0 and e["combined_Fy"] < 8.0


def test_kima_table_vertical_law(kima_fit):
    from solver.mf import MFContact

    data, table, _ = kima_fit
    c = MFContact(table, 700e3)
    for L in (10e3, 17.5e3, 30e3, 40e3):
        k = sweep(TIRE, SOIL, L, 0.0, 0.0, mode="deformable")
        d = float(k.sinkage + k.deflection)
        assert c.force(d) == pytest.approx(L, rel=0.01)        # Fz(d) inverts KIMA's load-penetration
        assert evaluate(table, L, 0.0, 0.0, 700e3).sinkage == pytest.approx(float(k.sinkage), rel=0.01)


def _write_design8_csv(path, tire, soil, loads, p_kPa):
    s = np.array([-1, -0.6, -0.3, -0.1, -0.02, 0, 0.02, 0.1, 0.2, 0.3, 0.5, 0.7, 1.0])
    a_deg = np.array([0, 0.5, 1, 2, 4, 6, 10, 15, 20])
    rows = []
    for L in loads:
        pts = [(x, 0.0) for x in s] + [(0.0, a) for a in a_deg[1:]] + \
              [(x, a) for x in (-0.5, -0.1, 0.1, 0.3, 0.6) for a in (2.0, 5.0, 10.0, 20.0)]
        ss = np.array([p[0] for p in pts])
        aa = np.array([p[1] for p in pts])
        r = sweep(tire, soil, L, ss, np.radians(aa), mode="deformable")
        for j in range(ss.size):
            rows.append(dict(load_N=L, slip=ss[j], slip_angle_deg=aa[j], inflation_kPa=p_kPa, Fx_N=r.Fx[j],
                             Fy_N=r.Fy[j], Mz_Nm=r.Mz[j], sinkage_m=r.sinkage[j], speed_mps=1.0, group="a"))
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    return path


def test_cli_fit_from_csv(tmp_path):
    from solver.cli import main

    data = _write_design8_csv(tmp_path / "sweep.csv", TIRE, SOIL, [15e3, 30e3], 700)
    out = tmp_path / "fit" / "table.csv"
    assert main(["mf", "fit", "--source", "csv", str(data), "--label", "measured", "--starts", "4",
                 "--out", str(out)]) == 0
    t = load_table(out)
    assert t.source == "measured" and t.loads() == [15e3, 30e3]
    for q in ("fx", "fy", "mz", "combined", "vertical"):
        assert (tmp_path / "fit" / f"table_{q}.png").stat().st_size > 1000
    assert (tmp_path / "fit" / "table_report.json").is_file()
    # the fitted table reproduces the data points it came from
    d = SweepData.from_csv(data, tire=TIRE)
    pure = (d.slip == 0) | (d.slip_angle == 0)
    r = evaluate(t, d.load[pure], d.slip[pure], d.slip_angle[pure], 700e3)
    assert np.max(np.abs(r.Fx - d.Fx[pure]) / d.load[pure]) < 0.03
    assert np.max(np.abs(r.Fy - d.Fy[pure]) / d.load[pure]) < 0.03
    # deflection from the tire's K_t (the CSV has no deflection_m): total penetration law
    from solver.mf import MFContact

    k = sweep(TIRE, SOIL, 30e3, 0.0, 0.0, mode="deformable")
    assert MFContact(t, 700e3).force(float(k.sinkage + k.deflection)) == pytest.approx(30e3, rel=0.01)


def test_csv_errors_name_the_column(tmp_path):
    f = tmp_path / "bad.csv"
    f.write_text("load_N,slip,slip_angle_deg,Fx_N,Fy_N,sinkage_m\n1e4,0.1,0,abc,0,0.05\n")
    with pytest.raises(KimaFileError, match="'Fx_N'"):
        SweepData.from_csv(f, inflation=7e5)
    f.write_text("load_N,slip,Fx_N,Fy_N,sinkage_m\n1e4,0.1,1,0,0.05\n")
    with pytest.raises(KimaFileError, match="slip_angle_deg"):
        SweepData.from_csv(f, inflation=7e5)
    f.write_text("load_N,slip,slip_angle_deg,Fx_N,Fy_N,sinkage_m\n1e4,0.1,0,1,0,0.05\n")
    with pytest.raises(KimaFileError, match="inflation_kPa"):
        SweepData.from_csv(f)


def test_default_table_is_reproducible():
    # solver/data/mf_default.csv comes from `python -m solver.mf.make_default`; refit one of its nodes
    # from fresh KIMA sweeps and compare the curves (not the coefficients)
    from solver.mf import DEFAULT_TABLE
    from solver.mf.make_default import DEFAULT_INFLATIONS, DEFAULT_LOADS

    assert 25e3 in DEFAULT_LOADS and 700e3 in DEFAULT_INFLATIONS
    shipped = load_table(DEFAULT_TABLE)
    data = kima_sweep_data(TIRE, SOIL, [25e3], (700e3,))
    fresh, _ = fit_table(data, "kima")
    S, A = np.meshgrid(np.linspace(-1, 1, 21), np.radians(np.linspace(0, 20, 11)), indexing="ij")
    a, b = evaluate(shipped, 25e3, S, A, 700e3), evaluate(fresh, 25e3, S, A, 700e3)
    for q in ("Fx", "Fy"):
        assert np.max(np.abs(getattr(a, q) - getattr(b, q))) < 0.005 * 25e3, q


def test_cli_fit_from_kima(tmp_path, capsys):
    import json

    from solver.cli import main

    out = tmp_path / "k.csv"
    assert main(["mf", "fit", "--source", "kima", "--loads", "20e3", "--inflation", "500e3", "700e3",
                 "--starts", "4", "--no-plots", "--out", str(out)]) == 0
    t = load_table(out)
    assert t.inflations == [500e3, 700e3] and t.loads() == [20e3]
    rep = json.loads((tmp_path / "k_report.json").read_text())
    assert rep["errors_vs_kima_percent_of_load"]["700000.0"]["pure_Fx"] < 3.0
    assert main(["mf", "fit", "--source", "csv", "--out", str(out)]) == 1      # no data file: clean error
    assert "data" in capsys.readouterr().err


# ---------------------------------------------------------------- campaigns with a subset of the channels
GAP_DATA = __import__("pathlib").Path(__file__).resolve().parents[1] / "solver" / "data" / "gap"


@pytest.mark.parametrize("name, q, extra", [("fe_longitudinal", "fx", []), ("fe_lateral", "fy", ["--bulldozing"])])
def test_cli_fits_a_campaign_with_one_force_channel(tmp_path, capsys, name, q, extra):
    """Seed Tables 5.11 / 5.12 as campaigns (Fx_N only, Fy_N only, no sinkage): a partial table."""
    from solver.cli import main
    from solver.errors import KimaModeError

    src = GAP_DATA / f"{name}.csv"
    out = tmp_path / "t.csv"
    assert main(["mf", "fit", "--source", "csv", str(src), "--label", "fe", "--starts", "4", *extra,
                 "--out", str(out)]) == 0
    assert "partial table" in capsys.readouterr().out
    with pytest.raises(KimaFileError, match="partial=True"):         # not a table MF mode can run
        load_table(out)
    assert main(["mf", "check", str(out)]) == 1
    assert main(["mf", "check", "--partial", str(out)]) == 0 and "partial: no" in capsys.readouterr().out
    t = load_table(out, partial=True)
    other = {"fx": "fy", "fy": "fx"}[q]
    assert t.missing == (f"{other} rows", "vertical law")
    assert {r["quantity"] for r in t.records} == {q} and len(t.records) == 4   # 2 loads x 2 pressures
    with pytest.raises(KimaModeError, match="partial MF table"):
        evaluate(t, 20e3, 0.1, 0.0, 500e3)
    # the fitted curves reproduce the seed's published curves (the campaign's points) to 0.2 % of the load
    d = SweepData.from_csv(src)
    for r in t.records:
        sel = (d.load == r["load_N"]) & (d.inflation == r["inflation_Pa"])
        x = d.slip[sel] if q == "fx" else d.slip_angle[sel]
        y = (d.Fx if q == "fx" else d.Fy)[sel]
        fit = mf_curve(x, *(r[c] for c in ("D", "C", "B", "E", "Ea", "Sh", "Sv", "A", "nb"))) * r["load_N"]
        assert np.max(np.abs(fit - y)) < 2e-3 * r["load_N"]
    assert (tmp_path / f"t_{q}.png").stat().st_size > 1000
    assert not (tmp_path / "t_vertical.png").exists()


def test_shipped_example_campaign_gives_a_complete_table(tmp_path):
    from solver.cli import main

    src = GAP_DATA.parent / "mf_example_campaign.csv"
    out = tmp_path / "t.csv"
    assert main(["mf", "fit", "--source", "csv", str(src), "--starts", "2", "--no-plots",
                 "--out", str(out)]) == 0
    t = load_table(out)                                   # complete: fx, fy, mz and the vertical law
    assert t.missing == () and t.loads() == [20e3, 30e3]
    d = SweepData.from_csv(src, tire=TIRE)
    # the example is KIMA itself (its header says so): the file still matches the model ...
    k = sweep(TIRE, SOIL, d.load, d.slip, d.slip_angle, 1.0, mode="deformable")
    np.testing.assert_allclose(d.Fx, k.Fx, atol=0.01)
    np.testing.assert_allclose(d.Fy, k.Fy, atol=0.01)
    # ... and the table reproduces its pure-slip and pure-cornering points (no combined points in the
    # example: Fx under a slip angle is not fitted, G = 1)
    px, py = d.slip_angle == 0, d.slip == 0
    r = evaluate(t, d.load, d.slip, d.slip_angle, 700e3)
    assert np.max(np.abs(r.Fx - d.Fx)[px] / d.load[px]) < 0.03
    assert np.max(np.abs(r.Fy - d.Fy)[py] / d.load[py]) < 0.03


def test_campaign_files_with_different_channels_and_bad_files(tmp_path):
    with pytest.raises(KimaFileError, match="channel 'Fx' is in some files only"):
        SweepData.from_csv([GAP_DATA / "fe_longitudinal.csv", GAP_DATA / "fe_lateral.csv"])
    f = tmp_path / "none.csv"
    f.write_text("load_N,slip,slip_angle_deg,inflation_kPa,sinkage_m\n1e4,0.1,0,700,0.05\n")
    with pytest.raises(KimaFileError, match="no force channel.*Fx_N, Fy_N"):
        SweepData.from_csv(f)
    b = tmp_path / "binary.csv"
    b.write_bytes(bytes(range(256)) * 8)
    with pytest.raises(KimaFileError, match="not a text CSV file"):
        SweepData.from_csv(b)
