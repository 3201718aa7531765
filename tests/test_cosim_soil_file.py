"""Scenarios take a ``Soil`` property file (``[soil] file``, ``kima run --soil``), e.g. the
output of ``kima fe calibrate`` (docs/cosim.md, scenario tables)."""

import subprocess
import sys
from pathlib import Path

import pytest

from solver.cosim.scenario import build_variant, load_scenario, run_scenario, with_soil
from solver.errors import KimaFileError
from solver.model import Soil

REPO = Path(__file__).resolve().parents[1]
SRC = (REPO / "scenarios" / "single_wheel_34kN_500kPa.toml").read_text()


def _scenario(tmp_path, soil_table, name="s.toml", short=False):
    src = SRC.replace('[soil]\npreset = "test_field"\n', soil_table, 1)
    assert src != SRC or soil_table == '[soil]\npreset = "test_field"\n'
    if short:
        src = src.replace("t_end = 9.0", "t_end = 2.0", 1).replace("steady_window = [6.0, 9.0]",
                                                                   "steady_window = [1.6, 2.0]", 1)
    path = tmp_path / name
    path.write_text(src)
    return path


def _soil_of(path):
    scn = load_scenario(path)
    return build_variant(scn, scn.variants[0][1], backend="direct")["soil"]


def test_soil_file_relative_to_the_scenario_and_overrides_on_top(tmp_path):
    stiff = Soil.test_field().replace(kphi=2.0 * Soil.test_field().kphi, name="stiff")
    (tmp_path / "soils").mkdir()
    stiff.to_toml(tmp_path / "soils" / "stiff.toml", source="test")
    sub = tmp_path / "elsewhere"
    sub.mkdir()
    # the path is relative to the scenario file's folder, not to the working directory
    path = _scenario(tmp_path, '[soil]\nfile = "soils/stiff.toml"\nc_kPa = 7.0\n')
    soil = _soil_of(path)
    assert soil.kphi == pytest.approx(stiff.kphi) and soil.n == pytest.approx(stiff.n)
    assert soil.c == pytest.approx(7e3)                      # the override is applied on the file's soil
    assert soil.kphi != pytest.approx(Soil.test_field().kphi)


@pytest.mark.parametrize("table, words", [
    ('[soil]\npreset = "test_field"\nfile = "x.toml"\n', "either preset or file"),
    ('[soil]\nfile = "missing.toml"\n', "does not exist"),
    ('[soil]\nfile = 3\n', "must be a path"),
    ('[soil]\nkc = 1.0\n', "preset or file missing"),
])
def test_bad_soil_tables_are_refused_naming_the_field(tmp_path, table, words):
    with pytest.raises(KimaFileError, match=words):
        load_scenario(_scenario(tmp_path, table))


def test_with_soil_replaces_the_preset_and_keeps_variant_overrides(tmp_path):
    soft = Soil.test_field().replace(kphi=0.5 * Soil.test_field().kphi, name="soft")
    soft.to_toml(tmp_path / "soft.toml")
    src = SRC + '\n[[variants]]\nname = "a"\n\n[[variants]]\nname = "b"\nsoil = { c_kPa = 9.0 }\n'
    path = tmp_path / "v.toml"
    path.write_text(src)
    scn = with_soil(load_scenario(path), tmp_path / "soft.toml")
    soils = [build_variant(scn, t, backend="direct")["soil"] for _, t in scn.variants]
    assert all(s.kphi == pytest.approx(soft.kphi) for s in soils)
    assert soils[0].c == pytest.approx(soft.c) and soils[1].c == pytest.approx(9e3)
    with pytest.raises(KimaFileError, match="does not exist"):
        with_soil(load_scenario(path), tmp_path / "nope.toml")


def test_run_with_a_stiffer_soil_file_sinks_less(tmp_path):
    # physics, not a copied number: doubling k_phi at the same load must reduce the sinkage
    stiff = Soil.test_field().replace(kphi=2.0 * Soil.test_field().kphi, name="stiff")
    stiff.to_toml(tmp_path / "stiff.toml")
    path = _scenario(tmp_path, '[soil]\npreset = "test_field"\n', short=True)
    base = run_scenario(path, None, backend="direct", progress=False, plots=False)
    other = run_scenario(path, None, backend="direct", progress=False, plots=False, soil=tmp_path / "stiff.toml")
    z0, z1 = base["steady"]["sinkage"], other["steady"]["sinkage"]
    assert 0 < z1 < z0
    assert other["variants"]["base"]["soil"] == "stiff"


def test_kima_run_soil_option_refuses_a_missing_file(tmp_path):
    path = _scenario(tmp_path, '[soil]\npreset = "test_field"\n', short=True)
    r = subprocess.run([sys.executable, "-m", "solver.cli", "run", str(path), "--backend", "direct",
                        "--soil", str(tmp_path / "missing.toml"), "--out", str(tmp_path / "o"), "--quiet"],
                       capture_output=True, text=True, cwd=REPO)
    assert r.returncode != 0
    assert "missing.toml" in r.stderr and "does not exist" in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "o" / "summary.json").exists()
