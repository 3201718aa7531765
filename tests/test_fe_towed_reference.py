"""The towed FE runs' summary (solver.fe.towed_gap.summarise_run) and the decomposition of KIMA against
the measured towed tests with the FE as reference (solver.gap.fe_reference)."""

import math

import numpy as np
import pytest

from solver.errors import KimaFileError, KimaValueError
from solver.fe import towed_gap as tg
from solver.gap import fe_reference as fr
from solver.model import Soil

TESTS = [(34e3, 500e3), (41e3, 500e3), (34e3, 700e3), (41e3, 700e3)]


def _synthetic_run(tmp_path, zi=0.12, a=0.08, lam=0.35, travel=1.0, fz=-32e3, fx=-7e3, omega=0.4):
    x = np.linspace(0.0, travel, 801)
    z = zi - a * np.exp(-x / lam)
    n = x.size
    hist = tmp_path / "h.csv"
    cols = dict(time_s=x / 0.25, x_m=x, Fx_N=np.full(n, fx), Fy_N=np.zeros(n), Fz_N=np.full(n, fz),
                My_Nm=np.zeros(n), Mz_Nm=np.zeros(n), sinkage_m=z, omega_rad_s=np.full(n, omega))
    np.savetxt(hist, np.column_stack(list(cols.values())), delimiter=",", header=",".join(cols), comments="")
    xr = np.linspace(-0.5, travel + 0.5, 301)
    rut = tmp_path / "r.csv"
    depth = np.where((xr >= 0) & (xr <= travel), 0.05 + 0.01 * xr, 0.0)
    np.savetxt(rut, np.column_stack([xr, depth]), delimiter=",", header="x_m,rut_depth_m", comments="")
    return hist, rut, (zi, a, lam)


def test_summarise_run_recovers_the_closed_form(tmp_path):
    hist, rut, (zi, a, lam) = _synthetic_run(tmp_path)
    soil = Soil.test_field()
    r = tg.summarise_run(hist, rut, 34e3, 500e3, soil)
    assert r["sinkage_inf_m"] == pytest.approx(zi, rel=1e-4) and r["sinkage_decay_m"] == pytest.approx(lam, rel=1e-4)
    # linear fit over the last 0.2 m of an exponential: close to the secant slope
    secant = (a * math.exp(-0.8 / lam) - a * math.exp(-1.0 / lam)) / 0.2
    assert r["sinkage_rate_end"] == pytest.approx(secant, rel=0.02)
    assert r["status"] == ("steady" if secant < 0.02 else "not_steady")
    assert r["Fx_N"] == pytest.approx(7e3) and r["Fz_N"] == pytest.approx(32e3)
    assert r["slip"] == pytest.approx(1 - 0.25 / (0.531 * 0.4))                     # seed eq. 4.22
    reach = math.sqrt(2 * 0.531 * r["sinkage_m"])
    assert r["rut_m"] == pytest.approx(0.05 + 0.01 * (1.0 - reach) / 2, rel=1e-3)    # mean of a linear profile
    assert r["rut_late_m"] == pytest.approx(0.05 + 0.01 * 0.45, rel=1e-3)             # over 0.3 ... 0.6 m
    pf = r["front_pressure_Pa"]
    assert pf == pytest.approx(32e3 / (0.28 * reach))
    assert (soil.kc / 0.28 + soil.kphi) * r["plate_sinkage_m"] ** soil.n == pytest.approx(pf)


def test_summarise_run_refuses_a_short_run(tmp_path):
    hist, rut, _ = _synthetic_run(tmp_path, travel=0.25)
    with pytest.raises(KimaValueError, match="history_csv"):
        tg.summarise_run(hist, rut, 34e3, 500e3, Soil.test_field())


def _fe_table(tmp_path, rows=None, drop=None, bad=None):
    rows = rows or [dict(load_N=l, inflation_Pa=p, Fx_N=6e3 + l / 10, Fz_N=0.95 * l, slip=-0.2, sinkage_m=0.1,
                         rut_m=0.04, rut_late_m=0.06 + l / 1e7, sinkage_rate_end=0.05, travel_m=1.0)
                    for l, p in TESTS]
    cols = [c for c in rows[0] if c != drop]
    path = tmp_path / "fe.csv"
    with open(path, "w") as fh:
        fh.write("# synthetic\n" + ",".join(cols) + "\n")
        for i, r in enumerate(rows):
            fh.write(",".join(("nan" if (bad == c and i == 1) else str(r[c])) for c in cols) + "\n")
    return path


def test_decomposition_adds_up(tmp_path):
    fe = fr.load_fe_towed(_fe_table(tmp_path))
    kima = fr.kima_rows(Soil.test_field(), "deformable")
    rows = fr.decompose(fe, kima)
    assert len(rows) == 2 * len(TESTS)
    for r in rows:
        assert r["total"] == pytest.approx(r["kima_vs_fe"] + r["fe_vs_measured"], rel=1e-12, abs=1e-15)
        assert r["total_rel"] == pytest.approx(r["kima_vs_fe_rel"] + r["fe_vs_measured_rel"], rel=1e-12)
        assert r["measured"] > 0 and r["kima"] > 0                                  # resisting force, depth
    fx = [r for r in rows if r["channel"] == "Fx"]
    assert [r["fe"] for r in fx] == [6e3 + l / 10 for l, _ in TESTS]


def test_stiffness_fit_recovers_a_known_factor():
    soil = Soil.test_field()
    s_true = 1.7
    truth = fr.kima_rows(soil.replace(kc=soil.kc * s_true, kphi=soil.kphi * s_true), "rigid")
    targets = {k: v["rut"] for k, v in truth.items()}
    f = fr.fit_stiffness(soil, "rigid", targets)
    assert f["s"] == pytest.approx(s_true, rel=5e-3)
    for k in targets:
        assert f["s_loo"][k] == pytest.approx(s_true, rel=5e-3)
        assert f["pred_loo"][k] == pytest.approx(targets[k], rel=1e-2)
    # stiffer soil, shallower rut (the rigid wheel's eq. 2.22 sinkage falls with k)
    assert all(truth[k]["rut"] < fr.kima_rows(soil, "rigid")[k]["rut"] for k in targets)


@pytest.mark.parametrize("kw, field", [(dict(drop="rut_late_m"), "rut_late_m"), (dict(bad="Fx_N"), "Fx_N")])
def test_bad_fe_table_names_the_field(tmp_path, kw, field):
    with pytest.raises(KimaFileError, match=field):
        fr.load_fe_towed(_fe_table(tmp_path, **kw))


def test_cli_bad_file_exits_nonzero(tmp_path, capsys):
    assert fr.main([str(tmp_path / "o"), "--fe", str(_fe_table(tmp_path, drop="Fx_N"))]) == 2
    assert "Fx_N" in capsys.readouterr().err


#: The shipped FE towed tables and the KIMA soil calibrated on each one's FE soil (None: the preset).
SHIPPED = [(None, None), ("fe_towed_steady_fitted.csv", "soil_test_field_fitted_fe_deep.toml"),
           ("fe_towed_steady_uniform.csv", "soil_test_field_fitted_fe_deep.toml"),
           ("fe_towed_steady_floor_default.csv", "soil_test_field_fitted_fe_deep.toml")]


@pytest.mark.parametrize("table, _soil", SHIPPED)
def test_shipped_fe_table_structure(table, _soil):
    """The shipped FE runs: the four tests, resisting force and sinkage positive, the free-rolling tire
    skidding (slip < 0), the rut not deeper than the wheel's sinkage, the vertical reaction within 15 % of
    the load."""
    from solver._io import DATA_DIR
    fe = fr.load_fe_towed(None if table is None else DATA_DIR / table)
    assert sorted((r["load_N"], r["inflation_Pa"]) for r in fe) == sorted(TESTS)
    for r in fe:
        assert r["Fx_N"] > 0 and r["sinkage_m"] > 0 and r["slip"] < 0
        assert 0 < r["rut_late_m"] <= r["sinkage_m"] and 0 < r["rut_m"] <= r["sinkage_m"]
        assert abs(r["Fz_N"] / r["load_N"] - 1) < 0.15
        assert r["travel_m"] >= 0.4


@pytest.mark.parametrize("table, soil", SHIPPED)
def test_fe_reference_end_to_end(tmp_path, table, soil):
    """On the shipped FE tables: one row per test and channel, the split adds up, the factors fitted with
    a test held out stay near the all-test fit, and the files are written."""
    from solver._io import DATA_DIR
    r = fr.fe_reference(tmp_path, None if table is None else DATA_DIR / table,
                        soil=None if soil is None else Soil.from_toml(DATA_DIR / soil))
    assert len(r["rows"]) == 2 * len(TESTS)
    for row in r["rows"]:
        assert row["total"] == pytest.approx(row["kima_vs_fe"] + row["fe_vs_measured"], rel=1e-12, abs=1e-15)
        assert row["auto_mode"] in ("rigid", "deformable")
    for f in r["fits"].values():
        assert f["s"] > 0 and all(abs(v / f["s"] - 1) < 0.5 for v in f["s_loo"].values())
    assert r["csv"].is_file() and r["png"].is_file() and "KIMA − FE" in r["md"].read_text()


def test_cli_takes_the_fitted_tables(tmp_path, capsys):
    from solver._io import DATA_DIR
    assert fr.main([str(tmp_path / "o"), "--fe", str(DATA_DIR / "fe_towed_steady_fitted.csv"),
                    "--soil", str(DATA_DIR / "soil_test_field_fitted_fe_deep.toml")]) == 0
    assert "KIMA − FE" in capsys.readouterr().out
    assert fr.main([str(tmp_path / "o"), "--soil", str(tmp_path / "none.toml")]) == 2
