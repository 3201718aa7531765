"""`kima gap` and `kima gap-benchmark` end to end (report.json keys of docs/design.md §8, plots, errors)."""

import hashlib
import json

import pytest

from solver.cli import main
from solver.gap.benchmark import make_base, synthetic_campaign
from solver.gap.transient import synthetic_runs


def _write_campaign(path, camp):
    cols = ["load_N", "slip", "slip_angle_deg", "speed_mps", "pass"] + camp.channels
    with open(path, "w") as fh:
        fh.write("# synthetic campaign\n" + ",".join(cols) + "\n")
        for i in range(camp.n):
            fh.write(",".join(repr(float((camp.ops | camp.meas)[c][i])) for c in cols) + "\n")


@pytest.fixture(scope="module")
def gap_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("gap")
    camp = synthetic_campaign(make_base("closed_form"), ("lateral_bulldozing",), (3.5,), seed=5)
    data = d / "campaign.csv"
    _write_campaign(data, camp)
    digest = hashlib.sha256(data.read_bytes()).hexdigest()
    rc = main(["gap", str(data), "--out", str(d / "out"), "--base", "closed_form", "--no-damping"])
    return d, rc, digest


def test_gap_cli_writes_the_design_keys_and_plots(gap_run):
    d, rc, digest = gap_run
    assert rc == 0
    assert hashlib.sha256((d / "campaign.csv").read_bytes()).hexdigest() == digest     # input untouched
    rep = json.loads((d / "out" / "report.json").read_text())
    assert set(rep["baseline"]["heldout_nrmse"]) == {"Fx_N", "Fy_N", "Mz_Nm", "My_Nm", "sinkage_m"}
    cell = rep["gap_map"][0]
    assert {"channel", "regime", "bias", "nrmse"} <= set(cell)
    for e in rep["effects"]:
        assert {"name", "params", "heldout_nrmse_after", "shrink", "accepted"} <= set(e)
    v = rep["verdict"]
    assert v["status"] in ("explained", "unexplained", "no_gap")
    assert v["status"] == "explained" and v["effect"] == "lateral_bulldozing" and 0.5 < v["shrink"] <= 1.0
    for png in ("parity.png", "candidates.png", "residuals.png", "gap_heatmap_Fy_N.png"):
        assert (d / "out" / png).stat().st_size > 1000
    assert "lateral_bulldozing" in (d / "out" / "report.md").read_text()


def test_gap_cli_bad_input_names_row_and_column(tmp_path, capsys):
    p = tmp_path / "bad.csv"
    p.write_text("load_N,slip,slip_angle_deg,Fx_N\n1000,0.1,0,5\n1000,0.2,0,nan\n")
    assert main(["gap", str(p), "--out", str(tmp_path / "o"), "--base", "closed_form"]) == 1
    err = capsys.readouterr().err
    assert "data row 2" in err and "'Fx_N'" in err
    p.write_text("load_N,slip,Fx_N\n1000,0.1,5\n")
    assert main(["gap", str(p), "--out", str(tmp_path / "o")]) == 1
    assert "missing required column 'slip_angle_deg'" in capsys.readouterr().err


def test_gap_cli_time_series_runs(tmp_path):
    base = make_base("closed_form")
    paths = synthetic_runs(base, kappa_true=0.4, seed=3, out=tmp_path / "runs")
    assert main(["gap", *map(str, paths), "--out", str(tmp_path / "t"), "--base", "closed_form",
                 "--no-damping"]) == 0
    rep = json.loads((tmp_path / "t" / "report.json").read_text())
    assert rep["verdict"]["status"] == "explained" and rep["verdict"]["effect"] == "soil_heterogeneity"
    assert (tmp_path / "t" / "timeseries.png").is_file()


def test_gap_benchmark_cli(tmp_path, capsys):
    assert main(["gap-benchmark", "--seeds", "1", "--out", str(tmp_path / "b"), "--base", "closed_form",
                 "--only", "negative_control,out_of_library"]) == 0
    out = capsys.readouterr().out
    assert "confusion matrix" in out
    res = json.loads((tmp_path / "b" / "benchmark.json").read_text())
    assert {r["scenario"] for r in res["runs"]} == {"negative_control", "out_of_library"}
    assert (tmp_path / "b" / "confusion.png").is_file()


def test_base_config_toml(tmp_path):
    from solver.errors import KimaFileError
    from solver.gap.cli import load_base_config

    p = tmp_path / "c.toml"
    p.write_text("[config]\nmode = 'rigid'\nsoil_damping = false\n")
    cfg = load_base_config(p)
    assert cfg.mode == "rigid" and cfg.soil_damping is False
    p.write_text("[config]\nmodee = 'rigid'\n")
    with pytest.raises(KimaFileError, match="modee"):
        load_base_config(p)
