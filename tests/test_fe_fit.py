"""Fits of eqs. 7.1, 7.2 and 2.14: recovery from closed forms with noise, intervals, identifiability."""

import math

import numpy as np
import pytest

from solver._io import read_commented_csv
from solver.errors import KimaValueError
from solver.fe.fit import (bekker_pressure, fit_pressure_sinkage, fit_shear, fit_unload_reload, janosi_shear,
                           unload_pressure)

WIDTHS = np.array([0.06, 0.08, 0.10, 0.12, 0.14, 0.16, 0.18, 0.20])  # seed ch. 7.1
PRESSURES = np.array([100, 120, 140, 160, 180, 200]) * 1e3  # seed ch. 7.2
L = 0.28


def _seed_table():
    row = next(r for r in read_commented_csv("soil_sets.csv") if r["name"] == "test_field_fe_identified")
    return {"kc": float(row["kc"]) * 1e3, "kphi": float(row["kphi"]) * 1e3, "n": float(row["n"]),
            "cs": float(row["cs"]), "c": float(row["c"]) * 1e3, "phi": math.radians(float(row["phi"])),
            "K": float(row["Kx"]) * 1e-3}


def _bevameter(truth, speeds, widths=WIDTHS, zmax=0.02, npts=25, noise=0.0, rng=None):
    b, z, v = (a.ravel() for a in np.meshgrid(widths, np.linspace(zmax / npts, zmax, npts), speeds, indexing="ij"))
    p = bekker_pressure(b, z, v, L, truth["kc"], truth["kphi"], truth["n"], truth["cs"])
    if noise:
        p = p + rng.normal(0.0, noise, p.size)
    return b, z, v, p


def test_seed_table_7_1_curves_reproduced():
    t = _seed_table()
    b, z, v, p = _bevameter(t, speeds=np.array([0.0]))
    f = fit_pressure_sinkage(b, z, p, v=v, L=L, fit_cs=False)
    for k in ("kc", "kphi", "n"):
        assert f[k] == pytest.approx(t[k], rel=1e-6)
    assert f.rmse < 1e-6 * p.max()
    assert f.identifiable, f.warnings


def test_seed_table_7_2_curves_reproduced():
    t = _seed_table()
    s, j = (a.ravel() for a in np.meshgrid(PRESSURES, np.linspace(0.0, 0.08, 41), indexing="ij"))
    tau = janosi_shear(s, j, t["c"], t["phi"], t["K"])
    f = fit_shear(s, j, tau)
    for k in ("c", "phi", "K"):
        assert f[k] == pytest.approx(t[k], rel=1e-6)
    assert f.identifiable, f.warnings


def test_eq_7_1_recovery_with_noise_interval_covers_truth():
    t = _seed_table()
    rng = np.random.default_rng(7)
    b, z, v, p = _bevameter(t, speeds=np.array([0.01, 0.05, 0.1]), noise=300.0, rng=rng)
    f = fit_pressure_sinkage(b, z, p, v=v, L=L)
    for i, k in enumerate(f.names):  # one replication: truth within 3 standard errors (coverage: below)
        assert abs(f[k] - t[k]) < 3.0 * f.stderr[i], (k, f[k], t[k], f.stderr[i])
        lo, hi = f.interval(k)
        assert hi - lo == pytest.approx(2 * 1.96 * f.stderr[i], rel=0.01)
    assert f.identifiable, f.warnings
    # residual standard deviation is the noise level (intervals are built on it)
    assert f.rmse == pytest.approx(300.0, rel=0.1)


def test_eq_7_1_interval_coverage():
    """Over 40 noisy replications the 95 % intervals cover the truth about 95 % of the time."""
    t = _seed_table()
    rng = np.random.default_rng(11)
    hits = {k: 0 for k in ("kc", "kphi", "n", "cs")}
    reps = 40
    for _ in range(reps):
        b, z, v, p = _bevameter(t, speeds=np.array([0.01, 0.05, 0.1]), npts=10, noise=500.0, rng=rng)
        f = fit_pressure_sinkage(b, z, p, v=v, L=L)
        for k in hits:
            lo, hi = f.interval(k)
            hits[k] += lo < t[k] < hi
    for k, h in hits.items():
        assert 0.85 <= h / reps <= 1.0, (k, h)


def test_one_width_flagged_not_identifiable():
    t = _seed_table()
    b, z, v, p = _bevameter(t, speeds=np.array([0.0]), widths=np.array([0.1]), noise=100.0,
                            rng=np.random.default_rng(1))
    f = fit_pressure_sinkage(b, z, p, v=v, L=L, fit_cs=False)
    assert not f.identifiable
    assert any("k_c and k_phi not identifiable" in w for w in f.warnings)
    assert any("ill-conditioned" in w or "not separately identifiable" in w for w in f.warnings)


def test_narrow_widths_flagged_ill_conditioned():
    t = _seed_table()
    b, z, v, p = _bevameter(t, speeds=np.array([0.0]), widths=np.array([0.19, 0.20]), noise=300.0,
                            rng=np.random.default_rng(2))
    f = fit_pressure_sinkage(b, z, p, v=v, L=L, fit_cs=False)
    assert not f.identifiable
    assert any("k_c is weakly determined" in w for w in f.warnings), f.warnings
    assert any(w.startswith("kc poorly determined") for w in f.warnings), f.warnings
    assert abs(f.corr[0, 1]) > 0.95
    # the sum kc/b + kphi at the widths used is still well determined
    kb = f["kc"] / 0.195 + f["kphi"]
    assert kb == pytest.approx(t["kc"] / 0.195 + t["kphi"], rel=0.02)


def test_eq_7_2_recovery_with_noise():
    t = _seed_table()
    rng = np.random.default_rng(3)
    s, j = (a.ravel() for a in np.meshgrid(PRESSURES, np.linspace(0.002, 0.08, 30), indexing="ij"))
    tau = janosi_shear(s, j, t["c"], t["phi"], t["K"]) + rng.normal(0.0, 500.0, s.size)
    f = fit_shear(s, j, tau)
    for i, k in enumerate(f.names):
        assert abs(f[k] - t[k]) < 3.0 * f.stderr[i], (k, f[k], t[k], f.stderr[i])
    assert f.identifiable, f.warnings
    # single normal pressure: c and phi cannot be separated
    one = s == PRESSURES[0]
    g = fit_shear(s[one], j[one], tau[one])
    assert any("c and phi not identifiable" in w for w in g.warnings)


def _cycles(truth, zAs, ku_of_zA, npts=15, noise=0.0, rng=None):
    zA_all, pA_all, z_all, p_all = [], [], [], []
    for zA in zAs:
        pA = bekker_pressure(0.1, zA, 0.0, L, truth["kc"], truth["kphi"], truth["n"], 0.0)
        ku = ku_of_zA(zA)
        z0 = zA - pA / ku  # rebound depth: p = 0 on the line
        z = np.linspace(z0 + 0.02 * (zA - z0), zA * (1 - 1e-6), npts)
        p = unload_pressure(zA, pA, z, ku)
        if noise:
            p = p + rng.normal(0.0, noise, p.size)
        zA_all += [zA] * npts
        pA_all += [float(pA)] * npts
        z_all += list(z)
        p_all += list(p)
    return (np.array(a) for a in (zA_all, pA_all, z_all, p_all))


def test_unload_reload_constant_ku_recovered():
    t = _seed_table()
    rng = np.random.default_rng(5)
    zA, pA, z, p = _cycles(t, [0.01, 0.02, 0.04, 0.08], lambda _: 3.0e7, noise=400.0, rng=rng)
    f = fit_unload_reload(zA, pA, z, p)
    assert abs(f["ku"] - 3.0e7) < 3.0 * f.stderr[0] and f.stderr[0] < 0.01 * 3.0e7
    assert f.identifiable


def test_unload_reload_wong_dependence_recovered():
    t = _seed_table()
    rng = np.random.default_rng(6)
    ku0, Au = 1.0e7, 8.0e8  # Wong: k_u grows with the depth where unloading begins
    zA, pA, z, p = _cycles(t, [0.01, 0.02, 0.04, 0.08], lambda za: ku0 + Au * za, noise=300.0, rng=rng)
    f = fit_unload_reload(zA, pA, z, p, wong=True)
    for i, (k, true) in enumerate((("ku0", ku0), ("Au", Au))):
        assert abs(f[k] - true) < 3.0 * f.stderr[i], (k, f[k], true, f.stderr[i])
    # one depth: the growth term cannot be identified
    one = zA == 0.02
    g = fit_unload_reload(zA[one], pA[one], z[one], p[one], wong=True)
    assert not g.identifiable


def test_bad_input_names_field():
    with pytest.raises(KimaValueError, match="^p:"):
        fit_pressure_sinkage([0.1, 0.1, 0.1, 0.1, 0.1], [0.001, 0.002, 0.003, 0.004, 0.005],
                             [1.0, 2.0, float("nan"), 4.0, 5.0])
    with pytest.raises(KimaValueError, match="^b:"):
        fit_pressure_sinkage([0.1, -0.1], [0.01, 0.02], [1.0, 2.0])
    with pytest.raises(KimaValueError, match="^z:"):
        fit_unload_reload([0.02], [1e4], [0.03], [1e3])


def test_residual_plot_written(tmp_path):
    t = _seed_table()
    b, z, v, p = _bevameter(t, speeds=np.array([0.01, 0.1]), noise=300.0, rng=np.random.default_rng(9))
    f = fit_pressure_sinkage(b, z, p, v=v, L=L)
    out = tmp_path / "fit.png"

    def model(d):
        return bekker_pressure(d["b"], d["z"], d["v"], L, f["kc"], f["kphi"], f["n"], f["cs"])

    f.plot(out, "z", group_by=("b", "v"), model=model, xlabel="sinkage z [mm]")
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    d = f.as_dict()
    assert set(d["params"]) == {"kc", "kphi", "n", "cs"} and d["identifiable"]


# --------------------------------------------------------------------------- reload damping c_h


def _kernel_loops(truth, ch, speeds, depths=(0.01, 0.02, 0.04), ku=3.0e7, b=0.1, backoff=0.3, npts=40,
                  law="kernel", eta=0.0):
    """Load-unload-reload loops of a plate made by the KIMA kernel's own law.

    ``solver.kima.kernels.reload_loop`` (the function the compiled contact calls) on Wong's line
    (eq. 2.14, no tension), capped by the virgin k z^n; ``law="friction"`` makes a
    rate-independent loop instead (line x (1 + eta sgn v)).  Loop energy by np.trapezoid.
    """
    from solver.kima.kernels import reload_loop

    k, n = truth["kc"] / b + truth["kphi"], truth["n"]
    loops = []
    for v in speeds:
        for zA in depths:
            zu = np.linspace(zA, zA * (1 - backoff), npts)
            z = np.r_[zu, zu[::-1][1:]]
            vn = np.r_[np.full(npts, -v), np.full(npts - 1, v)]
            vn[0] = vn[-1] = 0.0                                        # the plate stands at z_A
            line = np.maximum(k * zA ** n - ku * (zA - z), 0.0)          # seed eq. 2.14
            virgin = k * z ** n
            if law == "kernel":
                p = np.array([reload_loop(s, g, ch, w) for s, g, w in zip(line, virgin, vn)])
            else:
                p = np.array([reload_loop(s, g, eta, np.sign(w)) for s, g, w in zip(line, virgin, vn)])
            W = float(np.trapezoid(p, z))
            loops.append({"zA": zA, "z": z, "vn": vn, "W": W, "v": v})
    return loops, k, n, ku


def test_reload_damping_recovered_from_the_kima_kernel_loops():
    from solver.fe.fit import fit_reload_damping, loss_rate_exponent

    t = _seed_table()
    loops, k, n, ku = _kernel_loops(t, 0.7, speeds=(0.05, 0.1, 0.2))
    assert min(lp["W"] for lp in loops) > 0.0                          # every loop dissipates
    f = fit_reload_damping(loops, ku, k, n)
    assert f["ch"] == pytest.approx(0.7, rel=1e-6)
    # a Hunt-Crossley loop loses energy in proportion to the rate: exponent near 1, not 0
    r = loss_rate_exponent([lp["v"] for lp in loops], [lp["W"] for lp in loops], group=[lp["zA"] for lp in loops])
    lo, hi = r.interval("alpha")
    assert 0.8 < r["alpha"] <= 1.0 + 1e-9 and lo > 0.5


def test_reload_damping_interval_covers_truth_with_noise():
    from solver.fe.fit import fit_reload_damping

    t = _seed_table()
    loops, k, n, ku = _kernel_loops(t, 0.7, speeds=(0.05, 0.2))
    rng = np.random.default_rng(11)
    hits = 0
    for _ in range(30):
        noisy = [dict(lp, W=lp["W"] * (1 + 0.05 * rng.normal())) for lp in loops]
        f = fit_reload_damping(noisy, ku, k, n)
        lo, hi = f.interval("ch")
        hits += lo <= 0.7 <= hi
        assert hi - lo < 0.7                                            # informative
    assert hits >= 24                                                   # nominal 95 %


def test_rate_independent_loop_is_recognised():
    from solver.fe.fit import fit_reload_damping, loss_rate_exponent

    t = _seed_table()
    loops, k, n, ku = _kernel_loops(t, 0.0, speeds=(0.05, 0.1, 0.2), law="friction", eta=0.15)
    W = [lp["W"] for lp in loops]
    r = loss_rate_exponent([lp["v"] for lp in loops], W, group=[lp["zA"] for lp in loops])
    lo, hi = r.interval("alpha")
    assert lo <= 0.0 <= hi and hi < 0.2                                 # no rate dependence
    feta = fit_reload_damping(loops, ku, k, n, form="rate-independent")
    fch = fit_reload_damping(loops, ku, k, n)
    assert feta["eta"] == pytest.approx(0.15, rel=1e-6)
    assert fch.rmse > 0.1 and feta.rmse < 1e-6                          # c_h is the wrong form here


def test_reload_damping_bad_input():
    from solver.fe.fit import fit_reload_damping

    t = _seed_table()
    loops, k, n, ku = _kernel_loops(t, 0.7, speeds=(0.1,), depths=(0.02,))
    with pytest.raises(KimaValueError, match="^loops:"):
        fit_reload_damping(loops, ku, k, n)
    with pytest.raises(KimaValueError, match="^form:"):
        fit_reload_damping(loops * 2, ku, k, n, form="viscous")
    bad = [dict(loops[0], z=loops[0]["z"][:-1])] * 2
    with pytest.raises(KimaValueError, match=r"^loops\[0\]\.vn:"):
        fit_reload_damping(bad, ku, k, n)


# ------------------------------------------------- the two-slope reload loop (reload_ratio)
import solver.fe.fit as F  # noqa: E402
def _secant_loops(rho, ku=1e8, lifts=((0.01, -0.005), (0.02, -0.01), (0.015, 0.006))):
    out = []
    for zA, zt in lifts:
        z = np.r_[np.linspace(zA, zt, 120), np.linspace(zt, zA, 120)]
        pA = 3e7 * zA
        out.append({"zA": zA, "pA": pA, "z": z, "W": F.loop_energy(z, F.reload_secant_pressure(zA, pA, z, ku, rho))})
    return out


def test_reload_secant_pressure_closed_forms():
    zA, pA, ku = 0.02, 6e5, 1e8
    z0 = zA - pA / ku
    # rho = 1: eq. 2.14 both ways (no loop); the turning point above z_0: no loop whatever rho
    z = np.r_[np.linspace(zA, 0.0, 101), np.linspace(0.0, zA, 101)]
    assert F.loop_energy(z, F.reload_secant_pressure(zA, pA, z, ku, 1.0)) == pytest.approx(0.0, abs=1e-9)
    zin = np.r_[np.linspace(zA, z0 + 1e-3, 101), np.linspace(z0 + 1e-3, zA, 101)]
    assert F.loop_energy(zin, F.reload_secant_pressure(zA, pA, zin, ku, 0.3)) == pytest.approx(0.0, abs=1e-9)
    # a turning point between z_0 and the bound: the triangle p_A (z_0 - z_t) / 2
    zt = z0 - 0.002
    zp = np.r_[np.linspace(zA, zt, 2001), np.linspace(zt, zA, 2001)]
    W = F.loop_energy(zp, F.reload_secant_pressure(zA, pA, zp, ku, 0.3))
    assert W == pytest.approx(0.5 * pA * (z0 - zt), rel=1e-6)
    with pytest.raises(KimaValueError) as ei:
        F.reload_secant_pressure(zA, pA, zp, ku, 0.0)
    assert ei.value.field == "rho"


def test_fit_reload_ratio_recovers_the_law_and_flags_bad_data():
    for rho in (0.25, 0.6):
        fr = F.fit_reload_ratio(_secant_loops(rho), 1e8)
        assert fr["rho"] == pytest.approx(rho, rel=1e-6)
        lo, hi = fr.interval("rho")
        assert lo <= rho <= hi and fr.r2 > 0.999
    # loops that lift off but not as far as the datum's bound say only that rho is below a value
    part = F.fit_reload_ratio(_secant_loops(0.25, lifts=((0.01, 0.0), (0.02, 0.004))), 1e8)
    assert part["rho"] >= 0.25 and any("upper bound" in w for w in part.warnings)
    # loops that stay in contact (above eq. 2.14's zero-stress depth) cannot identify rho
    stay = [{"zA": 0.02, "pA": 6e5, "z": np.r_[np.linspace(0.02, 0.018, 50), np.linspace(0.018, 0.02, 50)], "W": w}
            for w in (10.0, 12.0)]
    assert any("cannot identify rho" in w for w in F.fit_reload_ratio(stay, 1e8).warnings)
    # the energies of a rate-dependent loop (half of them twice as large) are not described: R² warning
    bad = _secant_loops(0.5)
    bad[0]["W"] *= 3.0
    assert any("does not describe the loop energies" in w for w in F.fit_reload_ratio(bad, 1e8).warnings)
    for key, loops in (("loops", bad[:1]), ("loops.W", [dict(bad[0], W=-1.0), bad[1]]),
                       ("loops[0].pA", [{k: v for k, v in bad[0].items() if k != "pA"}, bad[1]])):
        with pytest.raises(KimaValueError) as ei:
            F.fit_reload_ratio(loops, 1e8)
        assert ei.value.field == key


def test_calibration_writes_reload_ratio_only_when_the_loops_identify_it():
    from solver import Soil
    from solver.fe.calibrate import fit_cycles_reload_ratio

    k, n, ku, rho = 3e7, 1.0, 1e8, 0.35    # p_A = k z_A^n = 3e7 z_A, as the loops above
    loops = [dict(lp, v=0.2) for lp in _secant_loops(rho, ku)]
    fr, written = fit_cycles_reload_ratio({"paths": loops, "ku": {"ku": ku}}, k, n, Soil.test_field())
    assert written == pytest.approx(rho, rel=1e-6) and fr["rho"] == written
    stay = [{"zA": zA, "z": np.r_[np.linspace(zA, 0.9 * zA, 40), np.linspace(0.9 * zA, zA, 40)], "W": W, "v": 0.2}
            for zA, W in ((0.01, 5.0), (0.02, 9.0))]
    fr, written = fit_cycles_reload_ratio({"paths": stay, "ku": {"ku": ku}}, k, n, Soil.test_field())
    assert written == Soil.test_field().reload_ratio == 1.0 and fr is not None
    assert fit_cycles_reload_ratio({"paths": stay[:1], "ku": {"ku": ku}}, k, n, Soil.test_field()) == (None, 1.0)
