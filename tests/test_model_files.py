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
                                          ("test_field_fe_identified", Soil.test_field_seed)])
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
                 "Kx_mm = 61\nKy_mm = 20\ncs_kNs_per_m = 0.28\nkr = 0.15\nc1 = 0.4\nc2 = 0.15\n"
                 "ku_kPa_per_m = 3e4\nreload_damping = 0.5\nreload_ratio = 1.0\n")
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
    p.write_text('[soil]\nbase = "upland_sandy_loam"\nn = -0.5\n')
    with pytest.raises(KimaValueError) as ei:
        Soil.from_toml(p)
    assert ei.value.field == "n"


def test_missing_file(tmp_path):
    with pytest.raises(KimaFileError, match="not found"):
        Soil.from_toml(tmp_path / "nope.toml")


def _complete_soil_text(**change):
    d = {"kc": 65.5e3, "kphi": 1418e3, "n": 0.97, "c": 2.2e3, "phi": 0.6877, "Kx": 0.061, "Ky": 0.02,
         "cs": 280.0, "kr": 0.15, "c1": 0.4, "c2": 0.15, "ku": 3e7, "reload_damping": 0.5, "reload_ratio": 1.0}
    d.update(change)
    return "[soil]\n" + "".join(f"{k} = {v}\n" for k, v in d.items() if v is not None)


def test_complete_file_needs_no_preset(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text(_complete_soil_text())
    s = Soil.from_toml(p)
    assert s.kphi == 1418e3 and s.ku == 3e7 and s.name == "s"


@pytest.mark.parametrize("text, words", [
    ("", ["missing key", "kc", "ku", "base ="]),                                   # empty file
    (_complete_soil_text(ku=None), ["missing key", "ku"]),                        # one key missing
    (_complete_soil_text(kphi='"1.4e6"'), ["'kphi'", "must be a number", "'1.4e6'"]),  # a string
    (_complete_soil_text(n="true"), ["'n'", "must be a number"]),                  # a bool
    ('[soil]\nbase = "clay"\n', ["base", "upland_sandy_loam"]),                  # unknown preset
])
def test_incomplete_or_untyped_soil_file_is_refused(tmp_path, text, words):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(KimaFileError) as ei:
        Soil.from_toml(p)
    for w in words:
        assert w in str(ei.value)


def test_base_preset_is_explicit(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text('[soil]\nbase = "test_field"\nkr = 0.3\n')
    s = Soil.from_toml(p)
    assert s == Soil.test_field(kr=0.3)
    t = tmp_path / "t.toml"
    t.write_text('[tire]\nbase = "bridgestone_10_00_20"\ninflation_pressure_kPa = 500\n')
    assert Tire.from_toml(t) == Tire.bridgestone_10_00_20(inflation_pressure=500e3)
    t.write_text('[tire]\ninflation_pressure_kPa = 500\n')
    with pytest.raises(KimaFileError, match="missing key.*r, b, Kt"):
        Tire.from_toml(t)


def test_shipped_property_file_is_complete():
    # the identified preset reads without a base preset: every key present
    text = (DATA / "soil_upland_sandy_loam_identified.toml").read_text()
    assert "base" not in text
    assert Soil.upland_sandy_loam_identified().name == "upland_sandy_loam_identified"


@pytest.mark.parametrize("cls, field, value", [
    (Tire, "b", 1e9), (Tire, "r", 1e6), (Tire, "inflation_pressure", 7e8), (Tire, "mass", 1e7),
    (Soil, "n", 5.0), (Soil, "Kx", 61.0e3), (Soil, "c", 2.2e9),
])
def test_unphysical_parameters_are_refused(cls, field, value):
    base = Tire.bridgestone_10_00_20() if cls is Tire else Soil.upland_sandy_loam()
    with pytest.raises(KimaValueError) as ei:
        base.replace(**{field: value})
    assert ei.value.field == field and "must be in" in str(ei.value)


def test_string_numbers_are_refused_in_the_api():
    with pytest.raises(KimaValueError) as ei:
        Soil.upland_sandy_loam(kphi="1.4e6")
    assert ei.value.field == "kphi"
