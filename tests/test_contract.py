"""The seam contracts of solver.contract: flag bits, mode codes, output layout.

Each stage that crosses a seam must derive from the one table: these tests
check the combinations of the flag bits (integer OR, never a sum), that one
mode code means one mode in the kernels, the FMU runner and the masters, and
that every stage's view of the output vector is the contract's.
"""

import itertools
import math

import numpy as np
import pytest

from solver import Soil, Tire, steady_state, sweep
from solver.contract import (CHANNELS, CLAMPED, FMU_OUTPUTS, FMU_PARAMETERS, INPUT_NAMES, NO,
                             OUTPUT_NAMES, WRENCH, Flag, Mode, column, fmu_units, fmu_variables)
from solver.errors import KimaValueError
from solver.kima import kernels as K
from solver.kima.api import FLAG_BITS, pack_params

TIRE = Tire.bridgestone_10_00_20()
SOIL = Soil.upland_sandy_loam()
BITS = (Flag.SOIL_CLAMP, Flag.DEFL_CLAMP, Flag.NO_CONTACT, Flag.NOT_CONVERGED)


# ------------------------------------------------------------------ flags
def test_flag_bits_are_distinct_powers_of_two():
    values = [int(b) for b in BITS]
    assert sorted(values) == [1, 2, 4, 8]
    assert set(FLAG_BITS) == set(values)                      # the API's table is the contract's


def test_kernel_flag_merge_is_a_bitwise_or():
    """Every combination of set bits and new bits: the kernel's merge is the set union."""
    for a, b in itertools.product(range(16), range(16)):
        out = np.zeros(K.NO)
        out[K.O_FLAG] = float(a)
        K.add_flags(out, b)
        got = int(out[K.O_FLAG])
        assert got == int(Flag(a) | Flag(b))
        expected = {f.name for f in BITS if (a & int(f)) or (b & int(f))}
        assert set(Flag(got).names()) == expected, (a, b)     # decoded bit by bit


def test_a_repeated_flag_stays_one_flag_not_another():
    """The bug the bits fix: 1 + 1 = 2 would read as "deflection clamped"."""
    out = np.zeros(K.NO)
    K.add_flags(out, int(Flag.SOIL_CLAMP))
    K.add_flags(out, int(Flag.SOIL_CLAMP))
    assert Flag(int(out[K.O_FLAG])) == Flag.SOIL_CLAMP
    K.add_flags(out, int(Flag.NOT_CONVERGED))
    assert Flag(int(out[K.O_FLAG])) == Flag.SOIL_CLAMP | Flag.NOT_CONVERGED
    assert Flag(9).clamped and not Flag(8).clamped and Flag(2).clamped


def test_soil_and_rim_clamp_together():
    """A load the soil cannot carry, deformable: rim and soil clamp both set, and only those."""
    load = 2.0e6
    r = steady_state(TIRE, SOIL, load, 0.1, 0.0, 1.0, mode="deformable", allow_clamped=True)
    assert r.deflection == pytest.approx(TIRE.max_deflection, abs=0)      # held at the rim
    assert r.Fz < load                                                     # could not carry it
    assert Flag(r.flags) == Flag.SOIL_CLAMP | Flag.DEFL_CLAMP and r.clamped


def test_flags_of_a_sweep_are_valid_combinations():
    """Over loads from 0 to beyond the soil's capacity: every flag value decodes, no-contact
    stands alone, and 'clamped' is exactly the clamp bits."""
    loads = np.array([0.0, 1e3, 30e3, 3e5, 2e6])
    res = sweep(TIRE, SOIL, loads[:, None], np.array([-0.5, 0.0, 0.5])[None, :], mode="deformable",
                allow_clamped=True)
    for fl, cl, fz, ld in zip(res.flags.ravel(), res.clamped.ravel(), res.Fz.ravel(),
                              np.broadcast_to(loads[:, None], res.Fz.shape).ravel()):
        f = Flag(int(fl))
        assert 0 <= int(fl) <= 15
        assert cl == bool(f & CLAMPED)
        if f & Flag.NO_CONTACT:
            assert f == Flag.NO_CONTACT and ld == 0.0 and fz == 0.0
        if not cl and ld > 0:
            assert fz == pytest.approx(ld, rel=1e-9)                     # converged: Fz = load


# ------------------------------------------------------------------ modes
def test_mode_codes_are_one_table():
    from solver.cosim.backends import fmu_parameters
    from solver.fmu.runtime import make_runner
    from solver.model import MODES

    assert [int(m) for m in Mode] == [0, 1, 2, 3]
    assert MODES == {"rigid": 0, "deformable": 1, "mf": 2}       # the FMU's `mode` parameter
    for name in ("rigid", "deformable", "auto"):                  # the kernels' modes
        assert pack_params(TIRE, SOIL, mode=name)[K.P_MODE] == float(Mode.from_name(name))
    assert pack_params(TIRE, SOIL, mode="auto")[K.P_MODE] != float(Mode.MF)
    for name in ("rigid", "deformable", "mf"):                    # the masters' FMU parameter
        assert fmu_parameters(TIRE, SOIL, mode=name)["mode"] == int(Mode.from_name(name))
    assert type(make_runner({"mode": int(Mode.MF)})).__name__ == "MFRunner"
    assert type(make_runner({"mode": int(Mode.RIGID)})).__name__ == "TireModel"
    with pytest.raises(KimaValueError, match="mode"):              # auto is not an FMU mode
        make_runner({"mode": int(Mode.AUTO)})
    with pytest.raises(KimaValueError, match="mode"):
        pack_params(TIRE, SOIL, mode="mf")                        # MF is not a kernel mode


def test_auto_mode_follows_wongs_critical_pressure():
    """Auto picks rigid when p_i + p_c >= p_gcr (eq. 2.38, evaluated here independently)."""
    n, b, k = SOIL.n, TIRE.b, SOIL.kc / TIRE.b + SOIL.kphi
    pi = TIRE.inflation_pressure + TIRE.carcass_pressure
    seen = set()
    for load in (2e3, 10e3, 30e3, 60e3, 120e3):
        pgcr = k ** (1 / (2 * n + 1)) * (3 * load / ((3 - n) * b * math.sqrt(2 * TIRE.r))) ** (2 * n / (2 * n + 1))
        want = "rigid" if pi >= pgcr else "deformable"
        r = steady_state(TIRE, SOIL, load, 0.1, mode="auto")
        assert r.mode == want
        ref = steady_state(TIRE, SOIL, load, 0.1, mode=want)
        assert (r.Fx, r.sinkage, r.deflection, r.flags) == (ref.Fx, ref.sinkage, ref.deflection, ref.flags)
        seen.add(want)
    assert seen == {"rigid", "deformable"}                        # both branches exercised


# ------------------------------------------------------------------ output layout
def test_output_layout_views_agree():
    from solver.cosim.backends import INPUTS, OUTPUTS
    from solver.gap.base import OUTPUTS as GAP_OUTPUTS
    from solver.kima import OUTPUT_NAMES as KIMA_NAMES, TireModel

    from solver.contract import ENERGY_NAMES, O_E0

    # 16 contact outputs, then the dynamic step's energy accumulators (docs/model.md)
    assert NO == K.NO == len(OUTPUT_NAMES) == 16 + len(ENERGY_NAMES) and KIMA_NAMES == OUTPUT_NAMES
    assert O_E0 == 16 and OUTPUT_NAMES[O_E0:] == ENERGY_NAMES and all(n.startswith("E_") for n in ENERGY_NAMES)
    assert TireModel.OUTPUT_NAMES == OUTPUT_NAMES
    for i, name in enumerate(("Fx", "Fy", "Fz", "My", "Mz", "Rc", "sinkage", "deflection", "slip",
                              "slip_angle", "contact_length", "theta1", "theta2", "R", "rut_depth",
                              "flags")):
        assert OUTPUT_NAMES[i] == name                                      # the kernels' O_* order
    assert getattr(K, "O_FLAG") == OUTPUT_NAMES.index("flags")
    assert OUTPUTS == CHANNELS and OUTPUTS[:5] == WRENCH and INPUTS == INPUT_NAMES
    assert set(GAP_OUTPUTS) == {column(n) for n in ("Fx", "Fy", "Mz", "My", "sinkage", "rut_depth",
                                                    "Fz", "Rc", "contact_length", "R")}
    assert "Mz_Nm" in GAP_OUTPUTS and "R_m" in GAP_OUTPUTS
    assert [o.fmu for o in FMU_OUTPUTS][13] == "substitute_radius"


def test_steady_result_fields_follow_the_output_vector():
    """SteadyResult reads the kernel vector by the contract's order: check against contact_at."""
    from solver.kima import contact_at

    r = contact_at(TIRE, SOIL, 0.05, 0.02, 0.2, 0.05, 1.0)
    assert r.sinkage == 0.05 and r.deflection == 0.02 and r.slip == 0.2
    assert r.slip_angle == pytest.approx(0.05, abs=1e-15)
    assert r.contact_length == pytest.approx(r.R * (math.sin(r.theta1) - math.sin(r.theta2)), rel=1e-14)


def test_fmu_table_is_complete_and_has_si_units():
    table = fmu_variables()
    assert [i[0] for i in table["inputs"]] == list(INPUT_NAMES)
    assert len(table["outputs"]) == NO - 1 and "flags" not in [o[0] for o in table["outputs"]]
    names = [p.name for p in FMU_PARAMETERS]
    assert len(names) == len(set(names))
    units = fmu_units()
    assert units["Fz"] == "N" and units["My"] == "N.m" and units["omega"] == "rad/s"
    assert "slip" not in units and "flags" not in units                 # dimensionless
