"""FE soil property files: the shipped files against the seed's tables, validation errors naming the field."""

import math

import numpy as np
import pytest

from solver._io import read_commented_csv
from solver.errors import KimaFileError, KimaValueError
from solver.fe import material as mat
from solver.fe.soilfile import FESoil, load_fe_soil

GOOD = """
[fe_soil]
name = "t"
density = 1700.0
youngs_modulus_MPa = 50.0
poisson = 0.3
cohesion_kPa = 20.0
friction_angle_deg = 30.0
cap_eccentricity = 0.2
transition_alpha = 0.02
flow_stress_ratio = 1.0
initial_vol_plastic_strain = 0.0

[fe_soil.hardening]
vol_plastic_strain = [0.0, 0.01, 0.05]
yield_stress_kPa = [50.0, 200.0, 900.0]
"""


def _write(tmp_path, text, name="soil.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def _row(name):
    return next(r for r in read_commented_csv("fe_soil_mdpc.csv") if r["name"] == name)


def _assert_elastic_plastic_match(s, r):
    """The soil's elasticity and shear/cap parameters equal the seed-table row (unit conversions)."""
    assert s.youngs_modulus == pytest.approx(float(r["youngs_modulus_MPa"]) * 1e6)
    assert s.poisson == pytest.approx(float(r["poisson"]))
    assert s.cohesion == pytest.approx(float(r["cohesion_kPa"]) * 1e3)
    assert s.friction_angle == pytest.approx(math.radians(float(r["friction_angle_beta_deg"])))
    assert s.cap_eccentricity == pytest.approx(float(r["cap_eccentricity_R"]))
    assert s.transition_alpha == pytest.approx(float(r["transition_alpha"]))


def test_chapter5_file_matches_seed_tables():
    s = FESoil.chapter5()
    r = _row("chapter5_soil")
    _assert_elastic_plastic_match(s, r)
    assert s.flow_stress_ratio == pytest.approx(float(r["flow_stress_ratio_K"]))
    assert s.initial_vol_plastic_strain == pytest.approx(float(r["initial_cap_position_vol_strain"]))
    h = read_commented_csv("fe_soil_hardening.csv")
    assert np.allclose(s.hardening_strain, [float(x["volumetric_inelastic_strain"]) for x in h])
    assert np.allclose(s.hardening_yield_stress, [float(x["yield_stress_MPa"]) * 1e6 for x in h])
    m = s.material()
    assert m.props[0] == mat.KIND_MDPC and m.props[2] == pytest.approx(50.5e6)


def test_test_field_file_matches_table_6_6_and_documented_hardening_law():
    s = FESoil.test_field()
    r = _row("test_field_triaxial")
    assert s.density == pytest.approx(float(r["density_kg_m3"]))
    _assert_elastic_plastic_match(s, r)
    # the hardening choice: through P_b (Table 6.6) at eps0, log-slope of the ch.-5 curve (Table 5.8)
    pb0 = np.interp(s.initial_vol_plastic_strain, s.hardening_strain, s.hardening_yield_stress)
    assert pb0 == pytest.approx(float(r["pb_MPa"]) * 1e6, rel=1e-6)
    h = read_commented_csv("fe_soil_hardening.csv")
    e5 = np.array([float(x["volumetric_inelastic_strain"]) for x in h])
    p5 = np.array([float(x["yield_stress_MPa"]) for x in h])
    lam = 1.0 / np.polyfit(e5, np.log(p5), 1)[0]
    e = np.array(s.hardening_strain)
    assert np.allclose(s.hardening_yield_stress, float(r["pb_MPa"]) * 1e6 * np.exp(e / lam), rtol=2e-3)
    assert s.material().props[0] == mat.KIND_MDPC


def test_good_file_seed_units_converted(tmp_path):
    s = load_fe_soil(_write(tmp_path, GOOD))
    assert s.youngs_modulus == 50e6 and s.cohesion == 20e3
    assert s.friction_angle == pytest.approx(math.pi / 6)
    assert s.hardening_yield_stress == (50e3, 200e3, 900e3)
    assert s.tension_cutoff is None and s.flow == "abaqus"
    # round trip through SI keys
    out = tmp_path / "out.toml"
    s.to_toml(out)
    assert load_fe_soil(out) == s


def _bad(tmp_path, old, new):
    assert old in GOOD
    return _write(tmp_path, GOOD.replace(old, new))


@pytest.mark.parametrize("old,new,field", [
    ("poisson = 0.3\n", "", "poisson"),                                        # missing key
    ("cap_eccentricity = 0.2\n", "", "cap_eccentricity"),
    ("vol_plastic_strain = [0.0, 0.01, 0.05]\n", "", "hardening.vol_plastic_strain"),
    ("poisson = 0.3", 'poisson = "0.3"', "poisson"),                           # not a number
    ("poisson = 0.3", "poisson = true", "poisson"),
    ("youngs_modulus_MPa = 50.0", "youngs_modulus_MPa = nan", "youngs_modulus_MPa"),
    ("yield_stress_kPa = [50.0, 200.0, 900.0]", 'yield_stress_kPa = [50.0, "x", 900.0]',
     "hardening.yield_stress_kPa[1]"),
    ("youngs_modulus_MPa = 50.0", "youngs_modulus_MPa = -50.0", "youngs_modulus"),   # negative modulus
    ("density = 1700.0", "density = -1.0", "density"),
    ("poisson = 0.3", "poisson = 0.5", "poisson"),                             # nu outside (-1, 0.5)
    ("poisson = 0.3", "poisson = -1.2", "poisson"),
    ("yield_stress_kPa = [50.0, 200.0, 900.0]", "yield_stress_kPa = [50.0, 200.0, 150.0]",
     "hardening.yield_stress[2]"),                                              # non-monotone curve
    ("vol_plastic_strain = [0.0, 0.01, 0.05]", "vol_plastic_strain = [0.0, 0.05, 0.01]",
     "hardening.vol_plastic_strain[2]"),
    ("friction_angle_deg = 30.0", "friction_angle_deg = 95.0", "friction_angle"),
    ("flow_stress_ratio = 1.0", "flow_stress_ratio = 0.5", "flow_stress_ratio"),
    ("cohesion_kPa = 20.0", "cohesion_kPa = -5.0", "cohesion"),
    ("yield_stress_kPa = [50.0, 200.0, 900.0]", "yield_stress_kPa = [1.0, 200.0, 900.0]",
     "hardening.yield_stress[0]"),                                              # p_b < R d: no cap centre
])
def test_bad_file_refused_naming_the_field(tmp_path, old, new, field):
    with pytest.raises(KimaFileError) as exc:
        load_fe_soil(_bad(tmp_path, old, new))
    assert exc.value.field == field
    assert field in str(exc.value) and "soil.toml" in str(exc.value)


def test_structural_file_errors(tmp_path):
    with pytest.raises(KimaFileError, match="not found"):
        load_fe_soil(tmp_path / "nope.toml")
    with pytest.raises(KimaFileError, match="not valid TOML"):
        load_fe_soil(_write(tmp_path, "[fe_soil\n"))
    with pytest.raises(KimaFileError, match="unknown key 'poison'"):
        load_fe_soil(_bad(tmp_path, "poisson = 0.3", "poisson = 0.3\npoison = 0.3"))
    with pytest.raises(KimaFileError, match="both"):
        load_fe_soil(_bad(tmp_path, "cohesion_kPa = 20.0", "cohesion_kPa = 20.0\ncohesion = 20000.0"))
    with pytest.raises(KimaFileError, match=r"\[fe_soil.hardening\]"):
        load_fe_soil(_write(tmp_path, GOOD.split("[fe_soil.hardening]")[0]))
    with pytest.raises(KimaFileError, match="fe_soil"):
        load_fe_soil(_write(tmp_path, "[soil]\nkc = 1.0\n"))


def test_bare_shipped_name_and_cap_switch():
    s = load_fe_soil("chapter5_soil.toml")
    assert s == FESoil.chapter5()
    m = s.material()
    off = m.with_cap(False)
    assert off.props[13] == 1.0 and np.all(off.props[15 + mat.NHARD:15 + mat.NHARD + 9] == 1e30)
    assert m.with_cap(True) is m


DIL = 'initial_vol_plastic_strain = 0.0\nflow = "dilatancy"\ndilatancy_angle_deg = 10.0\ndilatancy_cutoff = 0.02'


def test_test_field_file_uses_capped_dilatancy():
    """The shipped test-field soil runs the capped-dilatancy flow: psi = phi - 30 deg, cut-off 2 %."""
    s = FESoil.test_field()
    r = _row("test_field_triaxial")
    assert s.flow == "dilatancy"
    assert math.degrees(s.dilatancy_angle) == pytest.approx(float(r["friction_angle_beta_deg"]) - 30.0)
    assert s.dilatancy_cutoff == 0.02
    p = s.material().props
    assert p[13] == mat.FLOW_CODES["dilatancy"]
    assert p[63] == pytest.approx(math.tan(s.dilatancy_angle)) and p[64] == 0.02
    # the other flow rules stay selectable on the same soil
    assert s.replace(flow="associated").material().props[13] == mat.FLOW_CODES["associated"]
    assert s.replace(flow="abaqus").material().props[13] == mat.FLOW_CODES["abaqus"]


def test_dilatancy_keys_round_trip_and_inf_cutoff(tmp_path):
    s = load_fe_soil(_bad(tmp_path, "initial_vol_plastic_strain = 0.0", DIL))
    assert s.flow == "dilatancy" and s.dilatancy_angle == pytest.approx(math.radians(10.0))
    out = tmp_path / "out.toml"
    s.to_toml(out)
    assert load_fe_soil(out) == s
    s2 = load_fe_soil(_write(tmp_path, GOOD.replace("initial_vol_plastic_strain = 0.0",
                                                    DIL.replace("0.02", "inf")), "inf.toml"))
    assert s2.dilatancy_cutoff == math.inf and s2.material().props[64] == mat.NO_CUTOFF
    # a soil switched to another flow writes a file without the dilatancy keys
    s.replace(flow="associated").to_toml(out)
    assert load_fe_soil(out).flow == "associated"


@pytest.mark.parametrize("new,field", [
    (DIL.replace("dilatancy_angle_deg = 10.0\n", ""), "dilatancy_angle"),          # missing with the flow
    (DIL.replace("\ndilatancy_cutoff = 0.02", ""), "dilatancy_cutoff"),
    (DIL.replace("10.0", "31.0"), "dilatancy_angle"),                               # psi > beta = 30 deg
    (DIL.replace("10.0", "-1.0"), "dilatancy_angle"),
    (DIL.replace("10.0", '"ten"'), "dilatancy_angle_deg"),
    (DIL.replace("0.02", "0.0"), "dilatancy_cutoff"),
    (DIL.replace("0.02", "-0.01"), "dilatancy_cutoff"),
    (DIL.replace("0.02", "nan"), "dilatancy_cutoff"),
    (DIL.replace("0.02", "-inf"), "dilatancy_cutoff"),
    (DIL.replace('"dilatancy"', '"associated"'), "dilatancy_angle"),               # keys without the flow
    ('initial_vol_plastic_strain = 0.0\nflow = "capped"', "flow"),
])
def test_bad_dilatancy_keys_refused_naming_the_field(tmp_path, new, field):
    with pytest.raises(KimaFileError) as exc:
        load_fe_soil(_bad(tmp_path, "initial_vol_plastic_strain = 0.0", new))
    assert exc.value.field == field
    assert field in str(exc.value)


def test_dilatancy_constructor_errors():
    kw = dict(E=50e6, nu=0.3, rho=1700.0, cohesion=20e3, beta=math.radians(30), R=0.2, alpha=0.02,
              hardening_strain=[0.0, 0.05], hardening_pb=[50e3, 900e3])
    for extra, field in ((dict(flow="dilatancy", dilatancy_cutoff=0.02), "dilatancy_angle"),
                         (dict(flow="dilatancy", dilatancy_angle=0.1), "dilatancy_cutoff"),
                         (dict(flow="associated", dilatancy_angle=0.1), "dilatancy_angle"),
                         (dict(flow="dilatancy", dilatancy_angle=math.nan, dilatancy_cutoff=0.02), "dilatancy_angle"),
                         (dict(flow="nope"), "flow")):
        with pytest.raises(KimaValueError) as exc:
            mat.mdpc(**kw, **extra)
        assert exc.value.field == field
