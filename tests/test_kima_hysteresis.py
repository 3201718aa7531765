"""Soil hysteresis on the unloading/reloading line (docs/model.md "Soil hysteresis").

The reload damping sigma = line (1 + c_h v_n) is an extension beyond the seed:
checked here against its defining properties (c_h = 0 is the seed's eq. 2.14 bit
for bit, the loop term never does negative work, continuity where the line meets
the virgin curve), against the numpy reference path, and on the seed's drop test
(ch. 4.3.1), where the elastic line alone lets the wheel bounce.
"""

import math

import numpy as np
import pytest

from solver import ModelConfig, Soil, Tire, TireModel
from solver.kima import kernels as K
from solver.kima.reference import RefTireModel

TIRE = Tire.bridgestone_10_00_20()
SOIL = Soil.upland_sandy_loam()
LOAD = 30e3


# ------------------------------------------------------------------ scalar law
def test_reload_loop_defining_properties():
    sig, virgin = 2.0e5, 2.6e5
    assert K.reload_loop(sig, virgin, 0.0, 0.3) == sig          # c_h = 0: eq. (2.14)
    assert K.reload_loop(sig, virgin, 0.0, -0.3) == sig
    for vn in (1e-4, 0.01, 0.1, 0.5):
        up = K.reload_loop(sig, virgin, 0.5, vn)
        down = K.reload_loop(sig, virgin, 0.5, -vn)
        assert sig < up <= virgin                                # reloading above the line
        assert 0.0 <= down < sig                                 # unloading below it
        assert (up - sig) * vn > 0.0 and (down - sig) * (-vn) > 0.0  # loop work > 0
    assert K.reload_loop(sig, virgin, 0.5, 10.0) == virgin       # at most the virgin curve
    assert K.reload_loop(sig, virgin, 0.5, -10.0) == 0.0         # the soil does not pull
    # continuous across v_n = 0 and across the virgin boundary (virgin = sig there)
    assert K.reload_loop(sig, virgin, 0.5, 1e-12) == pytest.approx(sig, rel=1e-11)
    assert K.reload_loop(sig, virgin, 0.5, -1e-12) == pytest.approx(sig, rel=1e-11)
    assert K.reload_loop(sig, sig, 0.5, 0.2) == sig


def _bounce_history(soil, model_cls):
    """Drop, lift, press again and roll (elastic line and virgin soil): outputs per step."""
    m = model_cls(TIRE, soil, ModelConfig(mode="deformable"))
    z, h, hist = TIRE.r, 1e-3, []
    for k in range(400):
        vz = -0.4 if k < 100 else (0.3 if k < 150 else -0.2)
        o = m.step(0.002 * k, z, 0.5 if k > 200 else 0.0, 0.0, vz, 1.0 if k > 200 else 0.0, h)
        o = o.as_dict() if hasattr(o, "as_dict") else o
        hist.append([o[key] for key in ("Fx", "Fz", "My", "sinkage", "deflection")])
        z += vz * h
    return np.array(hist)


def test_zero_reload_damping_is_the_seed_line():
    """c_h = 0 takes the seed's elastic line (the numpy reference without the damping term),
    while the default c_h changes the same bounce history."""
    seed = SOIL.replace(reload_damping=0.0)
    a = _bounce_history(seed, TireModel)
    b = _bounce_history(seed, RefTireModel)
    scale = np.array([1e3, 1e3, 1e3, 1e-3, 1e-3])
    assert np.all(np.abs(a - b) <= 1e-9 * np.maximum(np.abs(b), scale))
    c = _bounce_history(SOIL, TireModel)  # default c_h = 0.5 s/m
    assert np.max(np.abs(c[:, 1] - a[:, 1])) > 0.01 * LOAD
    # and the kernel parameter is the Soil field
    from solver.kima.api import pack_params
    assert pack_params(TIRE, SOIL)[K.P_CH] == SOIL.reload_damping


def test_reload_damping_must_be_finite_and_non_negative():
    from solver.errors import KimaValueError
    for bad in (-0.1, float("nan"), float("inf")):
        with pytest.raises(KimaValueError) as ei:
            SOIL.replace(reload_damping=bad)
        assert ei.value.field == "reload_damping"


@pytest.mark.parametrize("mode", ["rigid", "deformable"])
def test_numba_matches_numpy_reference_with_reload_damping(mode):
    """Load, unload, reload and roll: the kernels and the numpy reference agree."""
    soil = SOIL.replace(reload_damping=1.0)
    cfg = ModelConfig(mode=mode)
    m, ref = TireModel(TIRE, soil, cfg), RefTireModel(TIRE, soil, cfg)
    x, z, h = 0.0, TIRE.r, 2.5e-3
    for k in range(200):
        vz = -0.3 if k < 60 else (0.15 if k < 90 else -0.1)
        vx, omega = (0.0, 0.0) if k < 120 else (0.6, 1.4)
        a = m.step(x, z, vx, 0.02, vz, omega, h).as_dict()
        b = ref.step(x, z, vx, 0.02, vz, omega, h)
        for key in ("Fx", "Fy", "Fz", "My", "Mz"):
            assert abs(a[key] - b[key]) <= 1e-9 * max(abs(b[key]), 1e3), (k, key)
        for key in ("sinkage", "deflection"):
            assert abs(a[key] - b[key]) <= 1e-9 * max(abs(b[key]), 1e-3), (k, key)
        x += vx * h
        z += vz * h


# ------------------------------------------------------------ energy of a cycle
def _cycle_work(reload_damping, amplitude=0.004, period=0.2, cycles=3):
    """Work [J] the soil absorbs over load cycles of the standing rigid wheel.

    First pressed to 80 mm (virgin loading), lifted by ``amplitude`` and pressed
    back, sinusoidally: all on the unloading/reloading line.  Returns the work of
    each full cycle, -sum(Fz dz_centre) with the force at the middle of the step.
    """
    m = TireModel(TIRE, SOIL.replace(reload_damping=reload_damping), ModelConfig(mode="rigid"))
    h = 1e-4
    z0 = TIRE.r - 0.08
    z = TIRE.r
    while z > z0:  # press in at 0.2 m/s
        m.step(0.0, z, 0.0, 0.0, -0.2, 0.0, h)
        z -= 0.2 * h
    w = 2.0 * math.pi / period
    n = int(round(period / h))
    work = []
    fz_prev = m.outputs[K.O_FZ]
    for c in range(cycles):
        wc = 0.0
        for k in range(n):
            t = (c * n + k) * h
            vz = amplitude * w * math.sin(w * t)  # up first, back to z0 each period
            zz = z0 + amplitude * (1.0 - math.cos(w * t))
            o = m.step(0.0, zz, 0.0, 0.0, vz, 0.0, h)
            fz = o["Fz"]
            wc += -0.5 * (fz + fz_prev) * vz * h  # work done on the soil [J]
            fz_prev = fz
        work.append(wc)
    return np.array(work)


def test_every_cycle_dissipates_and_the_elastic_line_does_not():
    elastic = _cycle_work(0.0)
    loop = _cycle_work(0.5)
    fz_scale = LOAD * 0.004                           # force x amplitude [J]
    assert np.all(np.abs(elastic) < 2e-3 * fz_scale)  # the seed's line stores and returns
    assert np.all(loop > 0.02 * fz_scale)             # every cycle loses energy
    # the loss grows with the damping factor (twice c_h: more, at most about twice)
    loop2 = _cycle_work(1.0)
    assert np.all(loop2 > 1.3 * loop) and np.all(loop2 < 2.2 * loop)


# ------------------------------------------------------------ the seed's drop
def _drop(mode, damping, reload_damping, h=1e-3, t_end=1.0):
    """Seed ch. 4.3.1 phase 1: the 95 kg tire under 30 kN from zero clearance (m, m/s)."""
    soil = SOIL.replace(reload_damping=reload_damping)
    m = TireModel(TIRE, soil, ModelConfig(mode=mode, soil_damping=damping))
    z, vz = TIRE.r, 0.0
    fz, sink = [], []
    for k in range(int(round(t_end / h))):
        o = m.step(0.0, z, 0.0, 0.0, vz, 0.0, h)
        vz += (o["Fz"] - LOAD) / TIRE.mass * h
        z += vz * h
        fz.append(o["Fz"])
        sink.append(o["sinkage"] + o["deflection"])
    return np.arange(1, len(fz) + 1) * h, np.array(fz), np.array(sink)


def _settle_time(t, fz, tol=0.05):
    """First time [s] after which |Fz - load| stays below ``tol`` load."""
    bad = np.nonzero(np.abs(fz - LOAD) > tol * LOAD)[0]
    return t[bad[-1]] if bad.size else 0.0


@pytest.mark.parametrize("mode", ["rigid", "deformable"])
def test_drop_settles_within_0_3_s_and_soil_damping_shortens_it(mode):
    """Below 5 % of the load within 0.3 s; c_s (eq. 4.3) lowers the overshoot and the rest.

    The reload damping dominates the decay, so the 5 % settling time hardly changes
    with c_s (0.086 s either way at 0.1 ms); the overshoot and the RMS deviation after
    the impact fall by about 4-5 % with it (docs/model.md "Soil hysteresis").
    """
    res = {}
    for damping in (False, True):
        t, fz, _ = _drop(mode, damping, SOIL.reload_damping, h=1e-4, t_end=0.4)
        assert _settle_time(t, fz) < 0.3, (mode, damping)
        after = t > 0.03
        res[damping] = (fz.max(), np.sqrt(np.mean((fz[after] - LOAD) ** 2)))
    assert res[True][0] < 0.98 * res[False][0]          # smaller overshoot
    assert res[True][1] < 0.97 * res[False][1]          # less oscillation after impact


@pytest.mark.parametrize("mode", ["rigid", "deformable"])
def test_drop_settled_depth_converges_under_step_halving(mode):
    """First order in the step: the differences of the settled depth halve with h."""
    finals = []
    for h in (1e-3, 5e-4, 2.5e-4, 1.25e-4):
        _, _, d = _drop(mode, True, SOIL.reload_damping, h=h, t_end=0.4)
        finals.append(d[-1])
    diffs = np.diff(finals)
    ratios = diffs[:-1] / diffs[1:]
    assert np.all((ratios > 1.7) & (ratios < 2.3)), ratios
    # Richardson estimate of the error left at the finest step (first order: about the last
    # difference): ~1 mm of ~0.2 m at 0.125 ms, ~7 mm at 1 ms (the impact's penetration)
    assert abs(diffs[-1]) < 6e-3 * finals[-1]


# ------------------------------------------- the two-slope reload loop (reload_ratio)
def _lift_cycles(model_cls, rho, period=0.2, amp=0.01, steps=1000, cycles=2, ch=0.0):
    """Rigid wheel pressed to 80 mm, then lifted off by ``amp`` and pressed back (cosine), ``cycles`` times.

    Returns per step (z_centre, Fz, E_reload_loop, work done on the soil since the cycles began).
    """
    m = model_cls(TIRE, SOIL.replace(reload_ratio=rho, reload_damping=ch), ModelConfig(mode="rigid"))
    h = 2e-4
    z0, z = TIRE.r - 0.08, TIRE.r
    while z > z0:
        m.step(0.0, z, 0.0, 0.0, -0.2, 0.0, h)
        z -= 0.2 * h
    w, h = 2.0 * math.pi / period, period / steps
    hist, work, zprev = [], 0.0, z0
    fprev = m.step(0.0, z0, 0.0, 0.0, 0.0, 0.0, h)["Fz"]
    for k in range(1, cycles * steps + 1):
        t = k * h
        zz = z0 + amp * (1.0 - math.cos(w * t))
        o = m.step(0.0, zz - amp * w * math.sin(w * t) * h, 0.0, 0.0, amp * w * math.sin(w * t), 0.0, h)
        fz = o["Fz"]
        e = o["E_reload_loop"] if hasattr(o, "as_dict") else o["energy"]["reload_loop"]
        work += -0.5 * (fz + fprev) * (zz - zprev)
        hist.append((zz, fz, e, work))
        fprev, zprev = fz, zz
    return np.array(hist)


def test_reload_ratio_one_is_the_line():
    m = TireModel(TIRE, SOIL, ModelConfig(mode="rigid"))
    assert SOIL.reload_ratio == 1.0 and m.mem_z.size == m.mem_tag.size     # no datum block
    assert m.get_state().size == K.NS + 2 * m.mem_tag.size + K.NO
    a = _lift_cycles(TireModel, 1.0, cycles=1)
    assert np.all(a[:, 2] == 0.0)                                            # no loop term at all
    assert abs(a[-1, 3]) < 1e-3 * LOAD * 0.01                                # the line returns its work
    # the law itself at rho = 1 is eq. (2.14): k z_A^n - k_u (z_A - z)
    k, n, ku, za = 1.6e6, 0.97, 3e7, 0.08
    for zw in (0.0755, 0.077, 0.079):
        s, zl, fel = K.reload_secant(k, n, ku, 1.0, za, za - 0.01, zw)
        assert s == pytest.approx(k * za ** n - ku * (za - zw), rel=1e-12) and fel == pytest.approx(1.0) and zl == zw


def test_reload_secant_closed_form_loop_energy_and_continuity():
    k, n, ku, za = 1.6e6, 0.97, 3e7, 0.08
    sa = k * za ** n
    z0 = za - sa / ku
    for rho in (0.2, 0.5, 0.9):
        lo = za - (za - z0) / rho
        # unload on the line (datum z_0) to lift-off, the datum follows to its bound, reload on the secant
        zu = np.linspace(za, lo - 0.002, 4001)
        su = np.array([K.reload_secant(k, n, ku, rho, za, z0, zw)[0] for zw in zu])
        zr = zu[::-1]
        sr = np.array([K.reload_secant(k, n, ku, rho, za, lo, zw)[0] for zw in zr])
        W = np.trapezoid(sr, zr) + np.trapezoid(su, zu)   # reload work in - unload work out
        assert W == pytest.approx(sa ** 2 / (2 * ku) * (1.0 / rho - 1.0), rel=1e-5)
        assert np.all(sr[zr > lo] >= su[::-1][zr > lo] - 1e-9)        # reload above unload: W > 0
        # continuity: at the turning point (datum), where reload meets the virgin curve (z_A), in z_f
        assert K.reload_secant(k, n, ku, rho, za, lo, lo + 1e-12)[0] == pytest.approx(0.0, abs=1e-3)
        top = K.reload_secant(k, n, ku, rho, za, lo, za - 1e-12)[0]
        assert top == pytest.approx(sa, rel=1e-9) and K.reload_secant(k, n, ku, rho, za, lo, za)[0] == sa
        mid = 0.5 * (lo + za)
        assert K.reload_secant(k, n, ku, rho, za, lo + 1e-12, mid)[0] == pytest.approx(
            K.reload_secant(k, n, ku, rho, za, lo, mid)[0], rel=1e-8)
        fel = K.reload_secant(k, n, ku, rho, za, lo, mid)[2]
        assert fel == pytest.approx(rho, rel=1e-12)                    # softest secant: rho k_u


@pytest.mark.parametrize("rho", [0.3, 0.6])
def test_kernel_matches_reference_and_the_loop_closes_the_energy(rho):
    a = _lift_cycles(TireModel, rho, cycles=1)
    b = _lift_cycles(RefTireModel, rho, cycles=1)
    nb = len(b)
    assert np.max(np.abs(a[:nb, 1] - b[:, 1])) < 1e-9 * LOAD
    assert a[nb - 1, 2] == pytest.approx(b[-1, 2], rel=1e-9)
    # the wheel lifts off completely: each cycle loses (1/rho - 1) of the elastic energy, all in E_reload_loop,
    # and the work done on the soil over the cycle is that loss (the line part is returned)
    per = a[nb - 1, 2]
    assert per > 0.0 and a[nb - 1, 3] == pytest.approx(per, rel=2e-2)  # trapezoid work sampling
    # rho and 1 - rho of the secant's work: twice the loss factor (1/rho - 1) ratio between two ratios
    c = _lift_cycles(TireModel, 0.5, cycles=1)
    assert per / c[-1, 2] == pytest.approx((1.0 / rho - 1.0) / (1.0 / 0.5 - 1.0), rel=2e-2)


def test_loop_energy_does_not_depend_on_the_rate():
    base = _lift_cycles(TireModel, 0.5, period=0.2, cycles=1)[-1, 2]
    for period in (0.1, 0.4):   # twice and half the speed
        assert _lift_cycles(TireModel, 0.5, period=period, cycles=1)[-1, 2] == pytest.approx(base, rel=1e-6)
    # with c_h it composes: the Hunt-Crossley part on top is rate dependent, the loop term is not
    assert _lift_cycles(TireModel, 0.5, period=0.1, cycles=1, ch=0.5)[-1, 2] > 0.0


def test_reload_ratio_bad_input_names_the_field():
    from solver.errors import KimaValueError
    for bad in (float("nan"), 0.0, -0.2, 1.5, float("inf")):
        with pytest.raises(KimaValueError) as ei:
            SOIL.replace(reload_ratio=bad)
        assert ei.value.field == "reload_ratio"


def test_state_save_restore_carries_the_reload_datum():
    m = TireModel(TIRE, SOIL.replace(reload_ratio=0.4), ModelConfig(mode="rigid"))
    assert m.mem_z.size == 2 * m.mem_tag.size                                 # z_A and the datum z_f
    rows = [(0.0, TIRE.r - 0.06 + 0.012 * (1 - math.cos(2 * math.pi * k / 100)), 0.0, 0.0,
             0.012 * 2 * math.pi / 0.1 * math.sin(2 * math.pi * k / 100), 0.0) for k in range(150)]
    for r in rows[:60]:
        m.step(*r, 1e-3)
    s = m.get_state()
    assert s.size == K.NS + 3 * m.mem_tag.size + K.NO
    first = np.array([m.step(*r, 1e-3)["E_reload_loop"] for r in rows[60:]])
    m.set_state(s)
    again = np.array([m.step(*r, 1e-3)["E_reload_loop"] for r in rows[60:]])
    assert first[-1] > 0.0 and np.array_equal(first, again)
    with pytest.raises(Exception) as ei:                                       # a state of the one-block model
        m.set_state(TireModel(TIRE, SOIL, ModelConfig(mode="rigid")).get_state())
    assert getattr(ei.value, "field", None) == "state"
    with pytest.raises(Exception) as ei:                                       # sharing needs the same law
        m.share_rut_memory(TireModel(TIRE, SOIL, ModelConfig(mode="rigid")))
    assert getattr(ei.value, "field", None) == "reload_ratio"


def _fmu_run(fmu, unzipdir, rows, params, h=1e-3):
    """The FMU (fmpy FMU2Slave) over input rows; its Real outputs per step."""
    fmpy = pytest.importorskip("fmpy")
    from fmpy import read_model_description
    from fmpy.fmi2 import FMU2Slave

    from solver.contract import FMU_OUTPUTS, INPUT_NAMES

    md = read_model_description(str(fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    f = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir, instanceName="reload",
                  modelIdentifier=md.coSimulation.modelIdentifier)
    f.instantiate()
    f.setupExperiment(startTime=0.0)
    f.enterInitializationMode()
    for k, v in params.items():
        f.setReal([vr[k]], [v])
    f.exitInitializationMode()
    vin, vout = [vr[n] for n in INPUT_NAMES], [vr[o.fmu] for o in FMU_OUTPUTS]
    out, t = [], 0.0
    for r in rows:
        f.setReal(vin, list(r))
        f.doStep(currentCommunicationPoint=t, communicationStepSize=h)
        t += h
        out.append(f.getReal(vout))
    f.terminate()
    f.freeInstance()
    return np.array(out)


def test_fmu_takes_reload_ratio_and_matches_the_direct_model(fmu, unzipped):
    from solver.contract import FMU_OUTPUTS, FMU_PARAMETERS, OUTPUT_NAMES, SOIL_PARAMETERS

    assert "reload_ratio" in SOIL_PARAMETERS and "reload_ratio" in {p.name for p in FMU_PARAMETERS}
    # pressed in, lifted off and pressed again twice, then rolled over the rut
    rows = []
    for k in range(500):
        t = k * 1e-3
        z = TIRE.r - 0.06 + (0.012 * (1 - math.cos(2 * math.pi * t / 0.1)) if t > 0.2 else 0.0)
        vz = 0.012 * 2 * math.pi / 0.1 * math.sin(2 * math.pi * t / 0.1) if t > 0.2 else 0.0
        vx = 0.5 if t > 0.4 else 0.0
        rows.append((0.5 * max(t - 0.4, 0.0), z if t > 0.06 else TIRE.r - t, vx, 0.0, vz if t > 0.06 else -1.0,
                     vx / (0.8 * TIRE.r)))
    got = _fmu_run(fmu, unzipped, rows, {"reload_ratio": 0.4})
    m = TireModel(TIRE, SOIL.replace(reload_ratio=0.4), ModelConfig(mode="deformable"))
    idx = [OUTPUT_NAMES.index(o.name) for o in FMU_OUTPUTS]
    ref = []
    for r in rows:
        m.step(*r, 1e-3)
        ref.append(m.outputs[idx].copy())
    ref = np.array(ref)
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-12 * np.abs(ref).max())
    loop = [o.fmu for o in FMU_OUTPUTS].index("E_reload_loop")
    assert got[-1, loop] > 0.0                                                 # the loop term reached the FMU
    base = _fmu_run(fmu, unzipped, rows, {})
    assert np.all(base[:, loop] == 0.0) and np.abs(got[:, 2] - base[:, 2]).max() > 1.0
