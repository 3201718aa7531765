"""Presets against the seed's tables (CSV copies) and TOML property files."""

import csv
import math
from pathlib import Path

import pytest

from solver import KimaFileError, KimaValueError, Soil, Tire

DATA = Path(__file__).resolve().parents[1] / "solver" / "data"


def _rows(name):
    with open(DATA / name) as fh:
        return list(csv.DictReader(line for line in fh if not line.startswith("#")))


@pytest.mark.parametrize("name, preset", [("upland_sandy_loam", Soil.upland_sandy_loam),
                                          ("test_field_fe_identified", Soil.test_field)])
def test_soil_presets_match_seed_tables(name, preset):
    row = next(r for r in _rows("soil_sets.csv") if r["name"] == name)
    s = preset()
    assert s.kc == pytest.approx(float(row["kc"]) * 1e3)      # kPa/m^(n-1) -> Pa/m^(n-1)
    assert s.kphi == pytest.approx(float(row["kphi"]) * 1e3)
    assert s.n == pytest.approx(float(row["n"]))
    assert s.c == pytest.approx(float(row["c"]) * 1e3)
    assert s.phi == pytest.approx(math.radians(float(row["phi"])))
    assert s.Kx == pytest.approx(float(row["Kx"]) * 1e-3)    # mm -> m
    assert s.Ky == pytest.approx(float(row["Ky"]) * 1e-3)
    assert s.cs == pytest.approx(float(row["cs"]))           # N s/m in the CSV


def test_tire_preset_matches_table_4_1():
    rows = {r["parameter"]: float(r["value"]) for r in _rows("tire_bridgestone_10.00-20.csv")}
    t = Tire.bridgestone_10_00_20()
    assert t.r == rows["unloaded_radius"] and t.b == rows["width"]
    assert t.Kt == pytest.approx(rows["vertical_stiffness"] * 1e3)
    assert t.Dt == pytest.approx(rows["damping_coefficient"] * 1e3)
    assert t.Iy == rows["inertia_y_spin"] and t.mass == rows["mass"]


def test_toml_roundtrip(tmp_path):
    s = Soil.test_field(kr=0.2, c1=0.3, c2=0.1)
    s.to_toml(tmp_path / "s.toml", source="test")
    assert Soil.from_toml(tmp_path / "s.toml") == s
    t = Tire.bridgestone_10_00_20(inflation_pressure=500e3)
    t.to_toml(tmp_path / "t.toml")
    assert Tire.from_toml(tmp_path / "t.toml") == t


def test_toml_seed_units_are_converted(tmp_path):
    p = tmp_path / "seed.toml"
    p.write_text("[soil]\nkc_kPa = 65.5\nkphi_kPa = 1418\nn = 0.97\nc_kPa = 2.2\nphi_deg = 39.4\n"
                 "Kx_mm = 61\nKy_mm = 20\ncs_kNs_per_m = 0.28\n")
    s = Soil.from_toml(p)
    ref = Soil.upland_sandy_loam()
    for f in ("kc", "kphi", "n", "c", "phi", "Kx", "Ky", "cs"):
        assert getattr(s, f) == pytest.approx(getattr(ref, f), rel=1e-12), f


@pytest.mark.parametrize("text, word", [
    ("[soil]\nkc = 1.0\nkc_kPa = 1.0\n", "kc"),          # both forms
    ("[soil]\nkphi = 1.0\nfoo = 2\n", "foo"),             # unknown key
    ("[soil]\nkc = \n", "TOML"),                          # malformed
])
def test_bad_property_files_name_the_problem(tmp_path, text, word):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(KimaFileError, match=word):
        Soil.from_toml(p)


def test_bad_value_in_file_names_field(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text("[soil]\nn = -0.5\n")
    with pytest.raises(KimaValueError) as ei:
        Soil.from_toml(p)
    assert ei.value.field == "n"


def test_missing_file(tmp_path):
    with pytest.raises(KimaFileError, match="not found"):
        Soil.from_toml(tmp_path / "nope.toml")
