"""MF table mode: kernels, table file, interpolation, clamping, the contact evaluator (solver.mf)."""

import numpy as np
import pytest

from solver.errors import KimaFileError, KimaValueError
from solver.mf import (DEFAULT_TABLE, FLAG_CLAMPED, FLAG_NO_CONTACT, MFContact, MFTable, evaluate,
                       load_table, mf_curve, write_table)
from solver.mf import kernels as K
from solver.mf.reference import contact_numpy, evaluate_numpy
from solver.mf.seed import fe_records, seed_power_laws


def _mf_closed_form(x, D, C, B, E, Ea=0.0, Sh=0.0, Sv=0.0, A=0.0, nb=1.0):
    # seed eq. (4.23) written out independently, with eq. (5.20)'s term and MF 5.2's E asymmetry
    x = np.asarray(x, float)
    u = B * (x + Sh)
    Ee = np.where(u > 0, E * (1 - Ea), np.where(u < 0, E * (1 + Ea), E))
    y = D * np.sin(C * np.arctan(u - Ee * (u - np.arctan(u)))) + Sv
    return y + A * np.sign(np.tan(x)) * np.abs(np.tan(x)) ** nb


def _rec(q, p, L, D=1.0, C=1.5, B=5.0, E=0.2, a=4e5, n=1.5, **kw):
    r = dict(quantity=q, source="kima", inflation_Pa=p, load_N=L, D=D, C=C, B=B, E=E,
             a_total=a, n_total=n, a_soil=2 * a, n_soil=n)
    r.update(kw)
    return r


def _toy_table(loads=(10e3, 20e3, 40e3), ps=(500e3, 700e3), law=(4e5, 1.5)):
    recs = []
    for p in ps:
        for i, L in enumerate(loads):
            s = 1.0 + 0.1 * i + (p - 500e3) / 1e6
            recs += [_rec("fx", p, L, D=0.6 * s, Sv=-0.1 * s, Sh=0.02, a=law[0], n=law[1],
                          wB1=5.0, wB2=2.0, wC=0.9, wV=-0.1),
                     _rec("fy", p, L, D=-0.8 * s, C=1.4, B=6.0 / s, a=law[0], n=law[1],
                          wB1=4.0, wB2=10.0, wC=0.95, wS=0.1),
                     _rec("mz", p, L, D=-0.05 * s, C=1.2, B=4.0, a=law[0], n=law[1], wB1=3.0)]
    return MFTable.from_records(recs)


def test_kernel_matches_closed_form():
    rng = np.random.default_rng(1)
    x = np.linspace(-1, 1, 101)
    for _ in range(20):
        c = dict(D=rng.uniform(-2, 2), C=rng.uniform(0.1, 2), B=rng.uniform(0.5, 20), E=rng.uniform(-3, 1),
                 Ea=rng.uniform(-0.5, 0.5), Sh=rng.uniform(-0.1, 0.1), Sv=rng.uniform(-0.3, 0.3),
                 A=rng.uniform(-1, 1), nb=rng.uniform(0.3, 2))
        np.testing.assert_allclose(mf_curve(x, **c), _mf_closed_form(x, **c), rtol=1e-12, atol=1e-12)


def test_slope_at_origin_is_BCD():
    # seed ch. 4.3.3: the slope at (-Sh, Sv) is B C D
    D, C, B, E, Sh, Sv = 0.8, 1.4, 7.0, -0.5, 0.03, -0.1
    h = 1e-6
    y = mf_curve(np.array([-Sh - h, -Sh + h]), D, C, B, E, 0.0, Sh, Sv)
    assert (y[1] - y[0]) / (2 * h) == pytest.approx(B * C * D, rel=1e-6)
    assert mf_curve(np.array([-Sh]), D, C, B, E, 0.0, Sh, Sv)[0] == pytest.approx(Sv)


def test_weighting_is_one_without_the_other_slip():
    assert K.weighting(0.0, 0.3, 5.0, 2.0, 0.1, 0.9, -0.5, 0.2) == pytest.approx(1.0)
    assert K.weighting(0.4, 0.3, 0.0, 2.0, 0.1, 0.9, -0.5, 0.0) == pytest.approx(1.0)
    # G decreases with the reducing slip when wS = 0 (cos of a growing angle)
    g = [K.weighting(x, 0.0, 5.0, 0.0, 0.0, 1.0, 0.0, 0.0) for x in (0.1, 0.3, 1.0, 10.0)]
    assert all(a > b for a, b in zip(g, g[1:])) and g[-1] > 0
    # full spin: Fy's reducing variable slip/(1-slip) -> inf, G -> cos(wC pi/2)
    g1 = K.weighting(K.other_slip(1, 1.0, 0.2), 0.2, 5.0, 0.0, 0.0, 1.0, 0.0, 0.0)
    assert g1 == pytest.approx(0.0, abs=1e-6)


def test_table_round_trip(tmp_path):
    t = _toy_table()
    f = write_table(t, tmp_path / "t.csv", comments=["a comment"])
    t2 = load_table(f)
    np.testing.assert_array_equal(t.rows, t2.rows)
    assert t2.inflations == [500e3, 700e3] and t2.loads(500e3) == [10e3, 20e3, 40e3]


def _write(tmp_path, header, rows, name="bad.csv"):
    f = tmp_path / name
    f.write_text("# comment line\n" + header + "\n" + "\n".join(rows) + "\n")
    return f


HDR = "quantity,source,inflation_Pa,load_N,D,C,B,E,a_total,n_total,a_soil,n_soil"
OK_FX = "fx,kima,7e5,2e4,0.8,1.4,5,0.1,4e5,1.5,8e5,1.5"
OK_FY = "fy,kima,7e5,2e4,-0.8,1.4,5,0.1,4e5,1.5,8e5,1.5"


def test_minimal_table_and_suffixed_units(tmp_path):
    t = load_table(_write(tmp_path, HDR, [OK_FX, OK_FY]))
    hdr_kpa = HDR.replace("inflation_Pa", "inflation_kPa").replace("load_N", "load_kN")
    t2 = load_table(_write(tmp_path, hdr_kpa, [OK_FX.replace("7e5,2e4", "700,20"),
                                               OK_FY.replace("7e5,2e4", "700,20")], "k.csv"))
    np.testing.assert_array_equal(t.rows, t2.rows)


@pytest.mark.parametrize("header,rows,words", [
    (HDR + ",Dx", [OK_FX + ",1", OK_FY + ",1"], ["unknown column", "'Dx'"]),
    (HDR.replace(",B,", ","), [OK_FX.replace(",5,", ","), OK_FY.replace(",5,", ",")], ["required", "'B'"]),
    (HDR, [OK_FX.replace("0.8", "abc"), OK_FY], ["line 3", "'D'", "abc"]),
    (HDR, [OK_FX.replace("0.8", "nan"), OK_FY], ["line 3", "'D'", "finite"]),
    (HDR, [OK_FX.replace("fx,", "fz,"), OK_FY], ["line 3", "'quantity'"]),
    (HDR, [OK_FX, OK_FY.replace("kima", "abaqus")], ["line 4", "'source'"]),
    (HDR, [OK_FX, OK_FY, OK_FX], ["line 5", "duplicate", "line 3"]),
    (HDR, [OK_FX], ["no 'fy' row"]),
    (HDR, [OK_FX, OK_FY.replace("4e5,1.5,8e5", "5e5,1.5,8e5")], ["line 4", "'a_total'"]),
    (HDR, [OK_FX.replace("4e5", "-4e5"), OK_FY], ["line 3", "'a_total'", "> 0"]),
    (HDR + ",inflation_kPa", [OK_FX + ",700", OK_FY + ",700"], ["both"]),
    (HDR, [OK_FX + ",1", OK_FY], ["line 3", "cells"]),
])
def test_malformed_tables_name_row_and_column(tmp_path, header, rows, words):
    with pytest.raises(KimaFileError) as exc:
        load_table(_write(tmp_path, header, rows))
    for w in words:
        assert w in str(exc.value)


def test_missing_file():
    with pytest.raises(KimaFileError, match="not found"):
        load_table("/nonexistent/table.csv")


def test_evaluate_matches_numpy_reference():
    t = _toy_table()
    rng = np.random.default_rng(3)
    L = rng.uniform(5e3, 50e3, 200)           # includes loads outside 10-40 kN (clamped)
    s = rng.uniform(-1, 1, 200)
    a = rng.uniform(-0.35, 0.35, 200)
    for p in (450e3, 500e3, 620e3, 700e3, 800e3):
        r = evaluate(t, L, s, a, p)
        ref = evaluate_numpy(t.rows, L, s, a, p)
        for got, want in zip((r.Fx, r.Fy, r.Mz, r.sinkage), ref[:4]):
            np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-9)
        np.testing.assert_array_equal(r.clamped, ref[4])


def test_clamping_outside_load_and_pressure():
    t = _toy_table()
    lo = evaluate(t, 10e3, 0.3, 0.1, 600e3)
    below = evaluate(t, 5e3, 0.3, 0.1, 600e3)
    assert below.clamped and not lo.clamped
    # clamped: the normalised values of the lowest node, not an extrapolation
    assert below.Fx / 5e3 == pytest.approx(lo.Fx / 10e3) and below.Fy / 5e3 == pytest.approx(lo.Fy / 10e3)
    hi = evaluate(t, 30e3, 0.3, 0.1, 700e3)
    above = evaluate(t, 30e3, 0.3, 0.1, 900e3)
    assert above.clamped and not hi.clamped and above.Fx == pytest.approx(hi.Fx)
    c = MFContact(t, 900e3)
    assert c.inflation_clamped and c.contact(0.05, 0.1, 0.0)[5] & FLAG_CLAMPED


def test_interpolation_lies_between_nodes():
    t = _toy_table()
    for s, a in ((0.3, 0.0), (-0.5, 0.1), (0.0, 0.2), (0.7, -0.3)):
        n1 = evaluate(t, 20e3, s, a, 500e3)
        n2 = evaluate(t, 40e3, s, a, 500e3)
        Ls = np.linspace(20e3, 40e3, 11)
        r = evaluate(t, Ls, s, a, 500e3)
        for q, a1, a2 in (("Fx", n1.Fx / 20e3, n2.Fx / 40e3), ("Fy", n1.Fy / 20e3, n2.Fy / 40e3)):
            v = getattr(r, q) / Ls
            assert np.all(v >= min(a1, a2) - 1e-12) and np.all(v <= max(a1, a2) + 1e-12), q
            assert np.all(np.diff(v) * np.sign(a2 - a1) >= -1e-12), q      # monotone in load
        # pressure: between the two levels
        r5, r7, r6 = (evaluate(t, 30e3, s, a, p).Fy for p in (500e3, 700e3, 600e3))
        assert min(r5, r7) - 1e-9 <= r6 <= max(r5, r7) + 1e-9


def test_vertical_law_single_power_law_is_exact():
    a, n = 3.7e5, 1.45
    t = _toy_table(law=(a, n))
    c = MFContact(t, 600e3)
    for d in (0.01, 0.05, 0.08, 0.1, 0.2):          # inside and outside the nodes' range
        assert c.force(d) == pytest.approx(a * d ** n, rel=1e-12)
    z = evaluate(t, np.array([5e3, 15e3, 40e3, 60e3]), 0.0, 0.0, 600e3).sinkage
    np.testing.assert_allclose(z, (np.array([5e3, 15e3, 40e3, 60e3]) / (2 * a)) ** (1 / n), rtol=1e-12)


def test_fe_vertical_law_follows_table_5_10():
    # total penetration of the FE rows = tire deflection + soil sinkage of seed Table 5.10 (500 kPa)
    laws = {r["x"]: r for r in seed_power_laws() if r["source"] == "fe_table_5.10" and r["inflation_Pa"] == 500e3}
    t = MFTable.from_records(fe_records())
    c = MFContact(t, 500e3)
    for F in (15e3, 20e3, 25e3, 30e3, 35e3):
        d = sum((F / laws[k]["a"]) ** (1 / laws[k]["n"]) for k in ("tire_deflection", "soil_sinkage"))
        assert c.force(d) == pytest.approx(F, rel=2e-3)
        zs = (F / laws["soil_sinkage"]["a"]) ** (1 / laws["soil_sinkage"]["n"])
        assert evaluate(t, F, 0.0, 0.0, 500e3).sinkage == pytest.approx(zs, rel=1e-9)


def test_fe_rows_reproduce_seed_formulas():
    t = MFTable.from_records(fe_records())
    s = np.linspace(-1, 1, 21)
    a = np.radians(np.linspace(0, 20, 11))
    # Table 5.11, 500 kPa, 20 kN and Table 5.12 (eq. 5.20, x in rad, sign per docs/design.md §2)
    fx = _mf_closed_form(s, 1.574, 0.477, 2.932, -0.0955, Sh=0.161, Sv=-0.449)
    fy = -_mf_closed_form(a, 12.388, 0.338, 0.030, -18470, A=0.779, nb=0.585)
    np.testing.assert_allclose(evaluate(t, 20e3, s, 0.0, 500e3).Fx, 20e3 * fx, rtol=1e-9)
    np.testing.assert_allclose(evaluate(t, 20e3, 0.0, a, 500e3).Fy, 20e3 * fy, rtol=1e-9, atol=1e-9)
    assert np.all(evaluate(t, 20e3, 0.0, a[1:], 500e3).Fy < 0)


def test_contact_consistent_with_evaluate_and_reference():
    t = _toy_table()
    for p in (500e3, 650e3):
        c = MFContact(t, p)
        for d, s, a in ((0.02, 0.1, 0.05), (0.06, -0.4, -0.2), (0.09, 0.9, 0.3), (0.2, 0.0, 0.1)):
            fx, fy, fz, mz, z, fl = c.contact(d, s, a)
            r = evaluate(t, fz, s, a, p)
            assert (fx, fy, mz, z) == pytest.approx((r.Fx, r.Fy, r.Mz, r.sinkage), rel=1e-12)
            assert bool(fl & FLAG_CLAMPED) == r.clamped
            ref = contact_numpy(t.rows, p, d, s, a)
            assert (fx, fy, fz, mz, z) == pytest.approx(tuple(float(v[0]) for v in ref[:5]), rel=1e-10)
            assert fl == int(ref[5][0])


def test_no_contact_and_bad_input():
    t = _toy_table()
    c = MFContact(t, 700e3)
    assert c.contact(0.0, 0.2, 0.1) == (0.0, 0.0, 0.0, 0.0, 0.0, FLAG_NO_CONTACT)
    assert c.contact(-0.1, 0.2, 0.1)[5] == FLAG_NO_CONTACT
    assert c.contact(float("nan"), 0.2, 0.1)[5] == FLAG_NO_CONTACT
    for kw, field in ((dict(load=float("nan")), "load"), (dict(load=-1.0), "load"),
                      (dict(load=1e4, slip=1.5), "slip"), (dict(load=1e4, slip_angle=2.0), "slip_angle")):
        with pytest.raises(KimaValueError) as exc:
            evaluate(t, inflation=700e3, **kw)
        assert exc.value.field == field
    with pytest.raises(KimaValueError, match="inflation"):
        evaluate(t, 1e4)                      # two pressures in the table: must say which
    with pytest.raises(KimaValueError):
        MFContact(t, float("nan"))


def test_broadcasting_shapes():
    t = _toy_table()
    r = evaluate(t, np.array([[10e3], [20e3]]), np.linspace(-1, 1, 5), 0.1, 700e3)
    assert r.Fx.shape == (2, 5) and r.clamped.shape == (2, 5)
    assert isinstance(evaluate(t, 1e4, 0.1, 0.0, 7e5).Fx, float)


# --- the shipped default table -----------------------------------------------------------

def test_default_table_structure_and_signs():
    t = load_table(DEFAULT_TABLE)
    assert t.source == "kima" and set(t.sources) == {"kima", "fe"}
    assert t.inflations == [500e3, 700e3]
    assert t.loads(700e3)[0] == 10e3 and t.loads(700e3)[-1] == 40e3
    a = np.radians([2.0, 5.0, 10.0, 20.0])
    r = evaluate(t, 30e3, 0.0, a, 700e3)
    rm = evaluate(t, 30e3, 0.0, -a, 700e3)
    assert np.all(r.Fy < 0)                                   # docs/design.md §2: alpha > 0 gives Fy < 0
    np.testing.assert_allclose(rm.Fy, -r.Fy, rtol=1e-12)      # odd in alpha
    np.testing.assert_allclose(rm.Mz, -r.Mz, rtol=1e-12)
    assert evaluate(t, 30e3, 0.5, 0.0, 700e3).Fx > 0 > evaluate(t, 30e3, -0.5, 0.0, 700e3).Fx
    fe = t.select("fe")
    assert fe.inflations == [500e3] and fe.loads() == [20e3, 30e3]


def test_default_table_signs_match_kima():
    from solver import Soil, Tire, steady_state

    t = load_table(DEFAULT_TABLE)
    tire, soil = Tire.bridgestone_10_00_20(), Soil.upland_sandy_loam()
    for s, a in ((0.3, 0.1), (-0.3, 0.2), (0.0, 0.15)):
        k = steady_state(tire, soil, 25e3, s, a, mode="deformable")
        m = evaluate(t, 25e3, s, a, 700e3)
        for q in ("Fx", "Fy", "Mz"):
            assert np.sign(getattr(m, q)) == np.sign(getattr(k, q)), (q, s, a)


def test_default_table_reproduces_kima():
    # issue 5 targets: pure slip within 3 % of the load, combined slip within 8 %, over 10-40 kN,
    # checked at loads between the table's nodes as well as at them
    from solver import Soil, Tire
    from solver.mf.build import compare_kima

    t = load_table(DEFAULT_TABLE)
    e = compare_kima(t, Tire.bridgestone_10_00_20(), Soil.upland_sandy_loam(),
                     [10e3, 12.5e3, 22.5e3, 27.5e3, 37.5e3, 40e3], 700e3)
    assert e["pure_Fx"] < 3.0 and e["pure_Fy"] < 3.0
    assert e["combined_Fx"] < 8.0 and e["combined_Fy"] < 8.0
