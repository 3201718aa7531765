"""The ``kima`` command on bad input: a non-zero exit and a message naming the field, never a traceback
or a silently different answer (unreachable operating points, incomplete property files, mistyped paths,
binary data files, unknown benchmark scenarios, angles in the unit the user typed)."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from solver.cli import main

ROOT = Path(__file__).resolve().parents[1]


def _run(capsys, *argv):
    rc = main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


def test_unreachable_steady_point_exits_nonzero_in_a_real_process():
    # seed tire and soil at 300 kN: the wheel sinks to its radius and the carcass to the rim
    res = subprocess.run([sys.executable, "-m", "solver.cli", "model", "steady", "--load", "300e3"],
                         capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert res.returncode == 1 and res.stdout == ""
    assert "kima: error: load: 300000 N" in res.stderr and "not a reachable steady state" in res.stderr
    assert "Traceback" not in res.stderr


def test_clamped_point_only_on_request_and_loudly(capsys):
    rc, out, err = _run(capsys, "model", "steady", "--load", "300e3", "--allow-clamped")
    assert rc == 0 and json.loads(out)["clamped"] is True
    assert "warning: not a reachable steady state" in err
    rc, out, err = _run(capsys, "model", "steady", "--load", "30e3")
    assert rc == 0 and not json.loads(out)["clamped"] and err == ""


@pytest.mark.parametrize("deg", ["120", "-90", "nan"])
def test_slip_angle_error_is_in_degrees(capsys, deg):
    rc, out, err = _run(capsys, "model", "steady", "--load", "30e3", "--slip-angle-deg", deg)
    assert rc == 1 and "--slip-angle-deg" in err and "rad" not in err


def test_incomplete_or_untyped_soil_file_is_refused_by_the_cli(capsys, tmp_path):
    soil = tmp_path / "soil.toml"
    soil.write_text("[soil]\nkc = 65.5e3\nkphi = 1418e3\n")
    rc, _, err = _run(capsys, "model", "steady", "--load", "30e3", "--soil", str(soil))
    assert rc == 1 and "missing key(s) n, c, phi" in err and 'base = ' in err
    soil.write_text('[soil]\nbase = "upland_sandy_loam"\nkphi = "1.4e6"\n')
    rc, _, err = _run(capsys, "model", "steady", "--load", "30e3", "--soil", str(soil))
    assert rc == 1 and "'kphi' must be a number" in err
    soil.write_text("")
    rc, _, err = _run(capsys, "model", "steady", "--load", "30e3", "--soil", str(soil))
    assert rc == 1 and "missing key(s) kc" in err
    soil.write_text('[soil]\nbase = "upland_sandy_loam"\nkphi = 1.4e6\n')     # explicit base: fine
    rc, out, _ = _run(capsys, "model", "steady", "--load", "30e3", "--soil", str(soil))
    assert rc == 0 and json.loads(out)["Fz"] == pytest.approx(30e3, rel=1e-6)


def test_mistyped_fmu_path_is_an_error_not_a_build(capsys, tmp_path):
    wrong = tmp_path / "mistyped" / "path.fmu"
    rc, _, err = _run(capsys, "run", str(ROOT / "scenarios" / "single_wheel_34kN_500kPa.toml"),
                      "--out", str(tmp_path / "o"), "--backend", "fmu", "--fmu", str(wrong), "--quiet")
    assert rc == 1 and f"{wrong}: FMU not found" in err
    assert not wrong.exists() and not wrong.parent.exists()


def test_binary_data_files_are_refused_cleanly(capsys, tmp_path):
    b = tmp_path / "data.csv"
    b.write_bytes(bytes(range(256)) * 16)
    rc, _, err = _run(capsys, "gap", str(b), "--out", str(tmp_path / "g"), "--base", "closed_form")
    assert rc == 1 and str(b) in err and "cannot read" in err
    rc, _, err = _run(capsys, "mf", "fit", "--source", "csv", str(b), "--out", str(tmp_path / "t.csv"))
    assert rc == 1 and str(b) in err and "not a text CSV file" in err


def test_unknown_benchmark_scenario_is_refused_before_anything_is_written(capsys, tmp_path):
    out = tmp_path / "bench"
    rc, _, err = _run(capsys, "gap-benchmark", "--only", "negative_control,foo", "--seeds", "1",
                      "--out", str(out), "--base", "closed_form")
    assert rc == 1 and "--only" in err and "['foo']" in err and "tread_lugs" in err
    assert not out.exists()


@pytest.mark.parametrize("old, new, words", [
    ("load = 34000.0", 'load = "34e3"', ["[rig] load must be a number", "'34e3'"]),
    ('preset = "test_field"', "", ["[soil] preset or file missing"]),
])
def test_scenario_values_are_typed_and_the_soil_is_named(capsys, tmp_path, old, new, words):
    text = (ROOT / "scenarios" / "single_wheel_34kN_500kPa.toml").read_text()
    assert old in text
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace(old, new, 1))
    rc, _, err = _run(capsys, "run", str(bad), "--out", str(tmp_path / "o"), "--backend", "direct", "--quiet")
    assert rc == 1 and all(w in err for w in words), err
