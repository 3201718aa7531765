"""Why the FE test-field soil keeps yielding under the rolling tire: single-element tests of the MDPC
soil file along the stress path a soil element sees under a passing tire, and the plate law at the
wheel's contact pressure (docs/fe_rolling.md "The towed tests of ch. 6.4.2 against the measurements").

The stress path of an element under a towed tire: vertical loading to the contact pressure with no
lateral strain (the soil under the middle of a wide contact is close to oedometric), then the
principal-stress rotation of the passing contact, here as cyclic simple shear at constant vertical
stress (the shear reverses between the front and the rear of the contact, and the skidding tread,
slip -0.18 ... -0.21, keeps shearing the surface layer).

* :func:`oedometer_load` and :func:`cyclic_simple_shear`: the two stages on one material point,
  mixed control (:func:`solver.fe.material.run_mixed_path`: the vertical strain free, the vertical
  stress held).
* Closed forms they are checked against: :func:`k0_state` (the elastic oedometric state),
  :func:`simple_shear_first_yield` (the shear stress at which simple shear from that state reaches
  the Drucker-Prager surface, seed eq. 5.6), :func:`cap_start_pressure` (below it the stress path
  cannot touch the cap, so the element cannot compact, seed eq. 5.7).
* :func:`plate_law_sinkage` (seed eq. 2.11 inverted), :func:`rigid_wheel_sinkage` (seed eq. 2.22
  inverted) and :func:`front_contact_pressure`: the plate-calibrated law at the wheel's load and its
  mean pressure on the front contact.
* :func:`element_study`: the test-field soil file against the same shear surface on the chapter-5
  cap (seed Table 5.8, a cap that starts at 20 kPa), CSV and PNG.

>>> from solver.fe.soilfile import FESoil
>>> m = FESoil.test_field().material()
>>> k0 = k0_state(m, 300e3)
>>> round(k0["sigma_h"] / 300e3, 3)          # K0 = nu / (1 - nu), nu = 0.328
0.488
>>> cap_start_pressure(m) > 1e6                # the cap starts above 1 MPa: far above the contact pressure
True
"""

import math
from pathlib import Path

import numpy as np

from ..errors import KimaValueError
from ..model import check_finite
from .fit import save_png
from .material import NHARD, Material, initial_state, mdpc_surfaces, run_mixed_path

__all__ = ["k0_state", "simple_shear_first_yield", "cap_start_pressure", "oedometer_load",
           "cyclic_simple_shear", "cap_bound_kappa", "plate_law_sinkage", "rigid_wheel_sinkage", "front_contact_pressure",
           "soft_cap_variant", "element_study", "STEADY_COLUMNS", "summarise_run",
           "write_steady_table", "plot_runs", "transfer_estimate", "TRANSFER_CHANNELS", "main"]

# property indices of an MDPC row (solver/fe/material.py module docstring)
_E, _NU, _D, _TANB, _KFLOW, _EPS0 = 2, 3, 6, 7, 10, 11


def _mdpc(material):
    if not isinstance(material, Material) or material.kind != "mdpc":
        raise KimaValueError("material", f"must be an MDPC Material, got {getattr(material, 'kind', material)!r}")
    return material.props


def _pos(name, v):
    v = check_finite(name, v)
    if v <= 0.0:
        raise KimaValueError(name, f"must be > 0, got {v}")
    return float(v)


def k0_state(material, sigma_v):
    """Elastic oedometric state under the vertical compressive stress ``sigma_v`` [Pa].

    Parameters
    ----------
    material : Material
        MDPC soil.
    sigma_v : float
        Vertical stress, compression positive [Pa].

    Returns
    -------
    dict
        ``sigma_h`` horizontal stress K0 sigma_v with K0 = nu / (1 - nu) [Pa] (compression positive),
        ``p`` mean and ``q`` Mises stress [Pa], ``eps_z`` vertical strain sigma_v / M (M = K + 4G/3)
        [-], ``elastic`` (True if the state is inside the Drucker-Prager surface q <= d + p tan(beta),
        seed eq. 5.6 with t = q, and below the initial cap's start p_a, :func:`cap_start_pressure`).
    """
    pr = _mdpc(material)
    sv = _pos("sigma_v", sigma_v)
    E, nu = pr[_E], pr[_NU]
    k0 = float(nu / (1.0 - nu))
    sh = k0 * sv
    p = (sv + 2.0 * sh) / 3.0
    q = sv - sh
    m = float(E * (1.0 - nu) / ((1.0 + nu) * (1.0 - 2.0 * nu)))
    return {"sigma_h": sh, "p": p, "q": q, "eps_z": sv / m, "elastic": bool(q <= pr[_D] + p * pr[_TANB] and p <= cap_start_pressure(material))}


def simple_shear_first_yield(material, sigma_v):
    """Shear stress [Pa] at which simple shear from the oedometric state reaches the shear surface.

    While elastic, simple shear at constant vertical stress leaves the normal stresses (and so p)
    unchanged and raises q^2 = q0^2 + 3 tau^2; the Drucker-Prager surface q = d + p tan(beta) (seed
    eq. 5.6, t = q for the flow stress ratio K = 1) is reached at tau_y = sqrt((q_f^2 - q0^2) / 3).

    Raises
    ------
    KimaValueError
        ``material``: K != 1 (t is not q) or the oedometric state is already plastic.
    """
    pr = _mdpc(material)
    if pr[_KFLOW] != 1.0:
        raise KimaValueError("material", f"the closed form needs the flow stress ratio K = 1, got {pr[_KFLOW]}")
    s = k0_state(material, sigma_v)
    if not s["elastic"]:
        raise KimaValueError("sigma_v", "the oedometric state is already plastic (shear surface or cap)")
    qf = pr[_D] + s["p"] * pr[_TANB]                           # seed eq. 5.6
    return math.sqrt((qf * qf - s["q"] * s["q"]) / 3.0)


def cap_start_pressure(material, eps_vol=None):
    """Mean pressure p_a [Pa] where the cap (seed eq. 5.7) meets the shear surface at the cap position
    ``eps_vol`` (default the initial one): a stress path with p below it cannot compact the element."""
    _mdpc(material)
    return float(mdpc_surfaces(material, eps_vol=eps_vol, n=2)["pa"])


def cap_bound_kappa(material, p, t):
    """Largest volumetric plastic strain (compaction, from the initial cap) [-] the cap law allows
    for a stress path that visits the points ``(p, t)`` [Pa]: the cap (seed eq. 5.7) only moves while
    the stress is on it, so it ends at most at the position through the outermost point, and the
    hardening curve p_b(eps) gives the strain of that position.

    Parameters
    ----------
    material : Material
        MDPC soil.
    p, t : array_like
        Mean stress (compression positive) and the deviatoric measure t (= q for K = 1) [Pa].

    Returns
    -------
    float
        kappa_max >= 0 [-] (0 when no point lies outside the initial cap).
    """
    from scipy.optimize import brentq
    pr = _mdpc(material)
    d, tb, r, al = pr[_D], pr[_TANB], pr[8], pr[9]
    cc = 1.0 + al - al * math.sqrt(1.0 + tb * tb)             # 1 + alpha - alpha / cos(beta)
    nh = int(pr[14])
    eps_tab, pb_tab = pr[15:15 + nh], pr[15 + NHARD:15 + NHARD + nh]

    def pb_through(pp, tt):
        # cap through (p, t): sqrt((p - p_a)^2 + (R t / c)^2) = R (d + p_a tan b), p_b = p_a + R (d + p_a tan b)
        g = lambda pa: math.hypot(pp - pa, r * tt / cc) - r * (d + pa * tb)       # noqa: E731  seed eq. 5.7
        lo, hi = -d / tb + 1e-9, max(pp, 1.0)
        if g(hi) > 0.0:                      # outside the shear surface: not a cap state
            return -math.inf
        if g(lo) < 0.0:
            return -math.inf
        pa = brentq(g, lo, hi, xtol=1e-6)
        return pa + r * (d + pa * tb)
    need = max((pb_through(float(a), float(b)) for a, b in zip(np.ravel(p), np.ravel(t))), default=-math.inf)
    eps0 = pr[_EPS0]
    pb0 = float(np.interp(eps0, eps_tab, pb_tab))
    if need <= pb0:
        return 0.0
    if need >= pb_tab[-1]:
        return math.inf
    return float(np.interp(need, pb_tab, eps_tab)) - eps0


def oedometer_load(material, sigma_v, n=40):
    """Oedometric loading (no lateral strain) of one material point to the vertical stress ``sigma_v``
    [Pa] in ``n`` steps of held vertical stress.

    Returns
    -------
    sig : ndarray (6,)
        Stress [Pa], tension positive (Voigt ``xx yy zz xy yz zx``).
    state : ndarray (NSTATE,)
    """
    sv = _pos("sigma_v", sigma_v)
    if int(n) < 1:
        raise KimaValueError("n", f"must be >= 1, got {n}")
    pr = _mdpc(material)
    guess = np.zeros((1, 6))
    guess[0, 2] = -max(4.0 * sv / pr[_E], 0.05) / int(n)     # only bounds the free strain (run_mixed_path)
    sig, st = np.zeros(6), initial_state()
    for k in range(1, int(n) + 1):
        s, ss, _ = run_mixed_path(material, guess, 2, -sv * k / int(n), sig0=sig, state0=st)
        sig, st = s[-1], ss[-1]
    return sig, st


def cyclic_simple_shear(material, sigma_v, gamma_amp, cycles=6, n=50):
    """Oedometric loading to ``sigma_v``, then strain-controlled cyclic simple shear (engineering shear
    gamma_xz = 0 -> +amp -> -amp -> 0 per cycle) at constant vertical stress, no lateral strain.

    Parameters
    ----------
    material : Material
        MDPC soil.
    sigma_v : float
        Vertical stress, compression positive [Pa].
    gamma_amp : float
        Engineering shear strain amplitude [-].
    cycles, n : int
        Cycles, and increments per quarter cycle.

    Returns
    -------
    dict
        Per increment: ``gamma`` [-], ``tau`` = sigma_xz [Pa], ``p``, ``q`` [Pa], ``eps_z`` vertical
        strain from the start of the shear (extension positive) [-], ``kappa`` volumetric plastic
        strain (compaction positive) [-], ``eqdev`` equivalent deviatoric plastic strain [-], ``diss``
        plastic dissipation [J/m^3]; per cycle (arrays of ``cycles``): ``tau_peak`` [Pa], and the
        increments ``d_eqdev``, ``d_kappa``, ``d_eps_z`` [-] and ``d_diss`` [J/m^3]; ``sigma0``,
        ``state0`` the oedometric start.
    """
    sv = _pos("sigma_v", sigma_v)
    ga = _pos("gamma_amp", gamma_amp)
    cycles, n = int(cycles), int(n)
    if cycles < 1 or n < 1:
        raise KimaValueError("cycles/n", f"must be >= 1, got {cycles}, {n}")
    sig0, st0 = oedometer_load(material, sv)
    per = 4 * n
    path = np.zeros((cycles * per, 6))
    step = 0.5 * ga / n                              # tensor component eps_xz = gamma / 2
    quarter = np.array([1.0, -1.0, -1.0, 1.0])
    for c in range(cycles):
        for j in range(4):
            path[c * per + j * n:c * per + (j + 1) * n, 5] = quarter[j] * step
    sig, st, de = run_mixed_path(material, path, 2, sig0[2], sig0=sig0, state0=st0, strict=False)
    if not np.allclose(sig[:, 2], sig0[2], rtol=1e-5):
        raise KimaValueError("sigma_v", "the vertical stress could not be held (the element cannot carry it)")
    p = -sig[:, :3].sum(axis=1) / 3.0
    s = sig.copy()
    s[:, :3] += p[:, None]
    q = np.sqrt(1.5 * (s[:, :3] ** 2).sum(axis=1) + 3.0 * (s[:, 3:] ** 2).sum(axis=1))
    ends = np.arange(1, cycles + 1) * per - 1

    def inc(a, a0):
        v = np.concatenate([[a0], a[ends]])
        return np.diff(v)
    eps_z = np.cumsum(de[:, 2])
    return {"gamma": 2.0 * np.cumsum(path[:, 5]), "tau": sig[:, 5], "p": p, "q": q, "eps_z": eps_z,
            "kappa": st[:, 1], "eqdev": st[:, 3], "diss": st[:, 0],
            "tau_peak": np.abs(sig[:, 5]).reshape(cycles, per).max(axis=1),
            "d_eqdev": inc(st[:, 3], st0[3]), "d_kappa": inc(st[:, 1], st0[1]), "d_eps_z": inc(eps_z, 0.0),
            "d_diss": inc(st[:, 0], st0[0]), "sigma0": sig0, "state0": st0}


def plate_law_sinkage(pressure, kc, kphi, n, b):
    """Sinkage [m] at which the pressure-sinkage law p = (kc / b + kphi) z^n (seed eq. 2.11) carries
    ``pressure`` [Pa]; kc [Pa/m^(n-1)], kphi [Pa/m^n], n [-], b the smaller plate side [m].

    >>> round(plate_law_sinkage(200e3, 0.0, 1e6, 0.5, 0.2), 6)      # (0.2)^2
    0.04
    """
    p = _pos("pressure", pressure)
    k = kc / _pos("b", b) + kphi
    return (p / _pos("k", k)) ** (1.0 / _pos("n", n))       # seed eq. 2.11 inverted


def rigid_wheel_sinkage(load, kc, kphi, n, b, radius):
    """Sinkage [m] of a rigid wheel of width ``b`` [m] and radius ``radius`` [m] under ``load`` [N] on
    the law of seed eq. 2.11: seed eq. 2.22, F_z = b k sqrt(2 z r) z^n (3 - n) / 3, solved for z.

    >>> z = rigid_wheel_sinkage(30e3, 50e3, 800e3, 0.5, 0.3, 0.5)
    >>> k = 50e3 / 0.3 + 800e3
    >>> round(0.3 * k * math.sqrt(2 * z * 0.5) * z ** 0.5 * 2.5 / 3 / 30e3, 9)   # eq. 2.22 back
    1.0
    """
    w, bb, r = _pos("load", load), _pos("b", b), _pos("radius", radius)
    n = _pos("n", n)
    k = _pos("k", kc / bb + kphi)
    if n >= 3.0:
        raise KimaValueError("n", f"must be < 3 for eq. 2.22, got {n}")
    return (3.0 * w / ((3.0 - n) * bb * k * math.sqrt(2.0 * r))) ** (2.0 / (2.0 * n + 1.0))   # seed eq. 2.22


def front_contact_pressure(load, b, radius, sinkage):
    """Mean normal pressure [Pa] on the front contact of a wheel sunk by ``sinkage`` [m]: the load [N]
    over b sqrt(2 r z), the chord of the entry arc (the part of the contact that loads the soil)."""
    return _pos("load", load) / (_pos("b", b) * math.sqrt(2.0 * _pos("radius", radius) * _pos("sinkage", sinkage)))


def soft_cap_variant(soil=None):
    """The test-field FE soil with the chapter-5 cap hardening (seed Table 5.8: the cap starts at 20 kPa)
    in place of its own, every other parameter kept: the reference that shows what a compacting cap does
    on the same shear surface (docs/fe_calibration.md tested the same variant on the plates)."""
    from .soilfile import FESoil
    soil = FESoil.test_field() if soil is None else soil
    c5 = FESoil.chapter5()
    return soil.replace(name=soil.name + "+table5.8_cap", hardening_strain=tuple(c5.hardening_strain),
                        hardening_yield_stress=tuple(c5.hardening_yield_stress))


def element_study(out, sigma_v=(250e3, 350e3), gamma_amp=0.01, cycles=10, n=50):
    """Cyclic simple shear of the test-field soil file and of its soft-cap variant at the wheel's contact
    pressures; ``fe_towed_element.csv`` (per cycle) and ``fe_towed_element.png`` in ``out``.

    Returns
    -------
    dict
        ``rows`` (one per soil, pressure and cycle), ``csv``, ``png``, and per soil the closed forms
        (``tau_y`` first-yield shear stress [Pa] per pressure, ``p_a`` cap start [Pa]).
    """
    from .rolling import _pyplot
    from .soilfile import FESoil
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    soils = {"test-field file": FESoil.test_field(), "same, Table 5.8 cap": soft_cap_variant()}
    runs, rows, closed = {}, [], {}
    for label, soil in soils.items():
        m = soil.material()
        closed[label] = {"p_a": cap_start_pressure(m), "tau_y": {}}
        for sv in sigma_v:
            r = cyclic_simple_shear(m, sv, gamma_amp, cycles, n)
            runs[(label, sv)] = r
            try:
                closed[label]["tau_y"][sv] = simple_shear_first_yield(m, sv)
            except KimaValueError:
                closed[label]["tau_y"][sv] = math.nan
            for c in range(cycles):
                rows.append(dict(soil=label, sigma_v_Pa=sv, gamma_amp=gamma_amp, cycle=c + 1,
                                 tau_peak_Pa=float(r["tau_peak"][c]), tau_peak_over_sigma_v=float(r["tau_peak"][c] / sv),
                                 d_eqdev=float(r["d_eqdev"][c]), d_kappa=float(r["d_kappa"][c]),
                                 d_eps_z=float(r["d_eps_z"][c]), d_diss_J_m3=float(r["d_diss"][c]),
                                 tau_y_closed_Pa=closed[label]["tau_y"][sv], p_a_closed_Pa=closed[label]["p_a"]))
    csv = out / "fe_towed_element.csv"
    cols = list(rows[0])
    with open(csv, "w") as fh:
        fh.write("# cyclic simple shear at constant vertical stress after oedometric loading, per cycle "
                 "(solver.fe.towed_gap.element_study); SI units, kappa compaction positive, eps_z extension positive\n")
        fh.write(",".join(cols) + "\n")
        for r in rows:
            fh.write(",".join(str(r[c]) for c in cols) + "\n")
    plt = _pyplot()
    fig, ax = plt.subplots(2, 2, figsize=(12, 8.5))
    styles = {"test-field file": "-", "same, Table 5.8 cap": "--"}
    colors = dict(zip(sigma_v, ("tab:blue", "tab:red", "tab:green", "tab:purple")))
    cyc = np.arange(1, cycles + 1)
    for (label, sv), r in runs.items():
        kw = dict(ls=styles[label], color=colors[sv], label=f"{label}, {sv / 1e3:.0f} kPa")
        ax[0, 0].plot(100 * r["gamma"], r["tau"] / sv, lw=1, **kw)
        ax[0, 1].plot(cyc, 100 * r["d_eqdev"], marker="o", **kw)
        ax[1, 0].plot(cyc, 100 * np.cumsum(r["d_kappa"]), marker="o", **kw)
        ax[1, 1].plot(r["p"] / 1e3, r["q"] / 1e3, lw=1, **kw)
    for label, soil in soils.items():
        srf = mdpc_surfaces(soil.material(), n=100)
        for key in ("shear", "transition", "cap"):
            pp, tt = srf[key]
            sel = pp < 1.3 * max(sigma_v)
            ax[1, 1].plot(pp[sel] / 1e3, tt[sel] / 1e3, color="k", ls=styles[label], lw=0.8)
    ax[1, 1].plot([], [], color="k", lw=0.8, label="yield surfaces (initial cap)")
    ax[0, 0].set(xlabel="shear strain gamma_xz [%]", ylabel="tau_xz / sigma_v [-]",
                 title="stress-strain loops (vertical stress held)")
    ax[0, 1].set(xlabel="cycle", ylabel="equivalent deviatoric plastic strain per cycle [%]",
                 title="plastic shear per cycle: no shakedown on the shear surface", ylim=(0, None))
    ax[1, 0].set(xlabel="cycle", ylabel="volumetric plastic strain since the shear began (compaction +) [%]",
                 title="during the shear: no compaction below the cap, dilation to the cut-off")
    ax[1, 1].set(xlabel="mean stress p [kPa]", ylabel="Mises q [kPa]", title="stress paths and yield surfaces",
                 xlim=(0, 1.3 * max(sigma_v) / 1e3), ylim=(0, None))
    for a in ax.flat:
        a.grid(alpha=0.3)
        a.legend(fontsize=7)
    fig.suptitle(f"single element: oedometric loading, then cyclic simple shear +-{100 * gamma_amp:g} % at constant "
                 "vertical stress (a soil element under a passing, skidding tire)", fontsize=9)
    png = out / "fe_towed_element.png"
    save_png(fig, png)
    return {"rows": rows, "csv": csv, "png": png, "closed": closed}


# ---- the towed FE runs: steadiness, extrapolation, the plate law at the wheel's pressure ----------

#: Columns of ``solver/data/fe_towed_steady.csv`` (one row per towed test; SI; docs/fe_rolling.md).
STEADY_COLUMNS = ("load_N", "inflation_Pa", "mesh", "travel_m", "Fx_N", "Fz_N", "slip", "sinkage_m",
                  "sinkage_rate_end", "sinkage_inf_m", "sinkage_decay_m", "rut_m", "rut_late_m",
                  "front_pressure_Pa", "plate_sinkage_m", "rigid_wheel_sinkage_m", "cpu_s", "status", "source")

#: Channels :func:`transfer_estimate` scales (the others are taken from the short run); the late rut
#: is scaled from the short runs' whole-track rut.
TRANSFER_CHANNELS = ("Fx_N", "sinkage_m", "rut_m", "rut_late_m")


def _read_csv(path):
    d = np.genfromtxt(path, delimiter=",", names=True, comments="#")
    if d.dtype.names is None or d.size < 2:
        raise KimaValueError(str(path), "not a CSV history with a header and rows")
    return d


def summarise_run(history_csv, rut_csv, load, inflation, plate_soil, speed=0.25, radius=0.531, width=0.28,
                  window=0.4, tail=0.2, start=0.1, rear=0.4, late=0.3):
    """One towed FE run (``kima fe tiresoil --towed`` / :func:`solver.fe.tiresoil.towed_test` outputs) as
    a row of :data:`STEADY_COLUMNS`.

    Parameters
    ----------
    history_csv, rut_csv : path
        The run's ``*_history.csv`` (``x_m``, ``Fx_N``, ``Fz_N``, ``sinkage_m``, ``omega_rad_s``) and
        ``*_rut.csv`` (``x_m``, ``rut_depth_m``).
    load, inflation : float
        Wheel load [N] and gauge pressure [Pa] of the run.
    plate_soil : Soil
        The plate-calibrated KIMA soil (kc, kphi, n of seed eq. 2.11) whose law is evaluated at the
        wheel's front-contact pressure.
    speed, radius, width : float
        Centre speed [m/s], outer radius and width [m] of the tire.
    window, tail, start : float
        Mean window of the forces at the end [m]; the end stretch of the sinkage-rate fit [m]; the
        start of the exponential fit z = z_inf - A exp(-x / L) [m].
    rear, late : float
        The rear contact's reach behind the centre [m] (on the test-field soil the deflected tire's
        rear contact ends ≈ 0.4 m behind the centre: the rut profile's rise) and the length [m] of the
        track stretch before it that gives ``rut_late_m``.

    Returns
    -------
    dict
        ``Fx_N`` the resisting force (> 0) and ``Fz_N`` means over the window; ``slip`` =
        1 - v / (r omega) (seed eq. 4.22) of the window's mean spin; ``sinkage_m`` at the end;
        ``sinkage_rate_end`` dz/dx over the last ``tail`` [m/m]; ``sinkage_inf_m`` and
        ``sinkage_decay_m`` (z_inf, L) of the exponential fit (NaN if it does not converge);
        ``rut_m`` the mean depth of the passed track behind the front contact (0 ... x_end - sqrt(2 r z), as
        :func:`solver.fe.rolling.roll` reports it), ``rut_late_m`` the mean over
        [x_end - rear - late, x_end - rear] (NaN if that starts before x = 0.1 m); ``front_pressure_Pa`` (:func:`front_contact_pressure` at the end sinkage),
        ``plate_sinkage_m`` (:func:`plate_law_sinkage` at that pressure, b = ``width``),
        ``rigid_wheel_sinkage_m`` (:func:`rigid_wheel_sinkage` at the mean Fz); ``status``
        ``steady`` if the end rate is below 0.02 m/m, else ``not_steady``.
    """
    from scipy.optimize import curve_fit
    h = _read_csv(history_csv)
    x, z = h["x_m"], h["sinkage_m"]
    roll = x >= start
    if roll.sum() < 10 or x[-1] - start < tail:
        raise KimaValueError("history_csv", f"{history_csv}: fewer than {tail} m of travel after {start} m")
    win = x >= x[-1] - window
    fx, fz = -float(h["Fx_N"][win].mean()), -float(np.mean(h["Fz_N"][win])) if h["Fz_N"][win].mean() < 0 \
        else float(h["Fz_N"][win].mean())
    om = float(h["omega_rad_s"][win].mean())
    slip = 1.0 - speed / (radius * om) if om > 0 else math.nan                         # seed eq. 4.22
    end = x >= x[-1] - tail
    rate = float(np.polyfit(x[end], z[end], 1)[0])
    try:
        (zi, a, lam), _ = curve_fit(lambda s, zi, a, lam: zi - a * np.exp(-s / lam), x[roll], z[roll],
                                    p0=(z[-1] * 1.2, z[-1], 0.3), maxfev=5000)
        if not (lam > 0 and zi > 0 and math.isfinite(zi)):
            zi, lam = math.nan, math.nan
    except RuntimeError:
        zi, lam = math.nan, math.nan
    r = _read_csv(rut_csv)
    xr, dr = r["x_m"], r["rut_depth_m"]
    zend = float(z[-1])
    reach = math.sqrt(2.0 * radius * max(zend, 1e-6))
    track = (xr >= 0.0) & (xr <= x[-1] - reach)
    rut = float(np.interp(np.linspace(0.0, x[-1] - reach, 200), xr, dr).mean()) if track.any() else math.nan
    a0, a1 = x[-1] - rear - late, x[-1] - rear
    rut_late = float(np.interp(np.linspace(a0, a1, 100), xr, dr).mean()) if a0 >= start else math.nan
    pf = front_contact_pressure(fz, width, radius, zend)
    kc, kphi, n = plate_soil.kc, plate_soil.kphi, plate_soil.n
    return dict(load_N=float(load), inflation_Pa=float(inflation), Fx_N=fx, Fz_N=fz, slip=slip, sinkage_m=zend,
                sinkage_rate_end=rate, sinkage_inf_m=float(zi), sinkage_decay_m=float(lam), rut_m=rut,
                rut_late_m=rut_late, front_pressure_Pa=pf, plate_sinkage_m=plate_law_sinkage(pf, kc, kphi, n, width),
                rigid_wheel_sinkage_m=rigid_wheel_sinkage(fz, kc, kphi, n, width, radius),
                travel_m=float(x[-1]), status="steady" if abs(rate) < 0.02 else "not_steady")


def transfer_estimate(short, ref_short, ref_long):
    """Estimate of a long run from a short one: each of :data:`TRANSFER_CHANNELS` of ``short`` times the
    ratio long / short of a reference test run both ways (same load, other inflation, same mesh).

    Parameters
    ----------
    short, ref_short, ref_long : dict
        :func:`summarise_run` rows.

    Returns
    -------
    dict
        ``short`` with the scaled channels, ``travel_m`` of the long reference, ``status`` ``estimate``
        and a ``source`` naming the reference; the plate-law columns recomputed are not (NaN).

    >>> base = dict(sinkage_m=1.0, rut_late_m=float("nan"), travel_m=0.4, load_N=1.0)
    >>> a = dict(base, Fx_N=2.0, rut_m=1.0, inflation_Pa=7.0)
    >>> b = dict(base, Fx_N=1.0, rut_m=2.0, inflation_Pa=5.0)
    >>> c = dict(base, Fx_N=1.5, rut_m=3.0, sinkage_m=1.2, rut_late_m=2.0, travel_m=1.0, inflation_Pa=5.0)
    >>> e = transfer_estimate(a, b, c)
    >>> e["Fx_N"], e["sinkage_m"], e["rut_m"], e["rut_late_m"], e["travel_m"]
    (3.0, 1.2, 1.5, 1.0, 1.0)
    """
    if short["load_N"] != ref_short["load_N"] or ref_short["load_N"] != ref_long["load_N"]:
        raise KimaValueError("load_N", "the transfer needs the same load in the three runs")
    out = dict(short)
    for c in TRANSFER_CHANNELS:
        # a short run has no late rut (its track is still under the contact): its whole-track rut is used
        src = "rut_m" if c == "rut_late_m" else c
        out[c] = short[src] * ref_long[c] / ref_short[src]
    out.update(travel_m=ref_long["travel_m"], status="estimate", front_pressure_Pa=math.nan,
               plate_sinkage_m=math.nan, rigid_wheel_sinkage_m=math.nan, sinkage_rate_end=math.nan,
               sinkage_inf_m=math.nan, sinkage_decay_m=math.nan,
               source=(f"{short['travel_m']:.2f} m run x ({ref_long['travel_m']:.2f} m / {ref_short['travel_m']:.2f} m) "
                       f"of the {ref_long['inflation_Pa'] / 1e3:.0f} kPa runs"))
    return out


def write_steady_table(rows, path, note=""):
    """Write :func:`summarise_run` rows as the CSV of :data:`STEADY_COLUMNS` (``#`` comment header)."""
    path = Path(path)
    with open(path, "w") as fh:
        fh.write("# towed tests of seed ch. 6.4.2 with the calibrated FE tire subcycled on the FE test-field soil "
                 "(solver.fe.towed_gap.summarise_run); SI, Fx the resisting force (> 0), slip 1 - v/(r omega), "
                 "rut_late_m the 0.3 m of track ending 0.4 m behind the centre, sinkage rate dz/dx over the last 0.2 m [m/m]; "
                 "sinkage_inf_m, sinkage_decay_m: fit z = z_inf - A exp(-x/L) from x = 0.1 m\n")
        if note:
            fh.write(f"# {note}\n")
        fh.write(",".join(STEADY_COLUMNS) + "\n")
        for r in rows:
            fh.write(",".join(str(r.get(c, "")) for c in STEADY_COLUMNS) + "\n")
    return path


def plot_runs(runs, png):
    """PNG of the towed runs' sinkage and towed force against the travel, with the exponential fit of
    :func:`summarise_run` extended to 2 m (dashed). ``runs``: list of (label, history_csv, row)."""
    from .rolling import _pyplot
    plt = _pyplot()
    fig, ax = plt.subplots(1, 2, figsize=(12, 4.8))
    for (label, hcsv, row), col in zip(runs, ("tab:blue", "tab:red", "tab:green", "tab:purple", "tab:orange")):
        h = _read_csv(hcsv)
        x = h["x_m"]
        ax[0].plot(x, 1e3 * h["sinkage_m"], color=col, lw=1, label=label)
        if math.isfinite(row.get("sinkage_inf_m", math.nan)):
            zi, lam = row["sinkage_inf_m"], row["sinkage_decay_m"]
            xs = np.linspace(0.1, 2.0, 100)
            zs = h["sinkage_m"][x >= 0.1]
            a = float(np.mean(zi - zs) / np.mean(np.exp(-x[x >= 0.1] / lam)))
            ax[0].plot(xs, 1e3 * (zi - a * np.exp(-xs / lam)), color=col, ls="--", lw=0.8,
                       label=f"fit z_inf {1e3 * zi:.0f} mm, L {lam:.2f} m")
        k = max(1, int(0.05 / max(float(np.median(np.diff(x[x > 0.05]))), 1e-6)))    # 50 mm running mean
        xm = np.convolve(x, np.ones(k) / k, "valid")
        fm = np.convolve(-h["Fx_N"], np.ones(k) / k, "valid")
        ax[1].plot(xm, fm / 1e3, color=col, lw=1, label=label)
    ax[0].set(xlabel="wheel centre x [m]", ylabel="sinkage (lowest tread node) [mm]",
              title="sinkage; dashed: z_inf - A exp(-x/L) fitted from x = 0.1 m")
    ax[1].set(xlabel="wheel centre x [m]", ylabel="towed (resisting) force [kN], 50 mm running mean",
              title="towed force")
    for a in ax:
        a.grid(alpha=0.3)
        a.legend(fontsize=7)
    save_png(fig, png)
    return png


def main(argv=None):
    """``python -m solver.fe.towed_gap OUT [--runs DIR ...] [--table FILE]``: the element study, and the
    summary table and PNG of the towed runs found in the DIRs (``towed_<L>kN_<P>kPa_deformable_*.csv``)."""
    import argparse
    import re
    import sys

    from ..errors import KimaError
    from ..model import Soil
    ap = argparse.ArgumentParser(prog="python -m solver.fe.towed_gap",
                                 description="Why the FE test-field soil keeps yielding under the towed tire: "
                                             "single-element tests, and the towed runs' steadiness table.")
    ap.add_argument("out", help="output folder")
    ap.add_argument("--runs", nargs="*", default=[], help="folders with towed-run histories (kima fe tiresoil --towed)")
    ap.add_argument("--short", nargs="*", default=[], help="folders with shorter runs of the same tests: a test "
                    "without a --runs run is estimated from its short run (transfer_estimate, same-load reference)")
    ap.add_argument("--table", default=None, help="where to write the runs' table (default OUT/fe_towed_steady.csv)")
    ap.add_argument("--mesh", default="coarse", help="mesh label written in the table")
    ap.add_argument("--soil-fe", default="test_field", help="the FE soil the runs used, written in the table's header "
                    "(default test_field)")
    ap.add_argument("--plate-soil", default=None, metavar="FILE", help="KIMA soil file whose plate law gives the "
                    "plate_sinkage_m / rigid_wheel_sinkage_m columns (default: the test_field preset, the FE plates "
                    "of test_field_soil.toml)")
    ap.add_argument("--note", default=None, help="more of the runs' set-up for the table's header (e.g. the tire ring "
                    "and the tread-soil penalty)")
    args = ap.parse_args(argv)
    try:
        print("single-element tests ...", file=sys.stderr)
        el = element_study(args.out)
        for lab, c in el["closed"].items():
            print(f"{lab}: cap start p_a {c['p_a'] / 1e3:.0f} kPa; first yield in simple shear "
                  + ", ".join(f"{v / 1e3:.1f} kPa at {s / 1e3:.0f} kPa" for s, v in c["tau_y"].items()))
        plate = Soil.test_field() if args.plate_soil is None else Soil.from_toml(args.plate_soil)
        pat = re.compile(r"towed_(\d+)kN_(\d+)kPa_deformable_history\.csv$")

        def scan(dirs):
            found = {}
            for d in dirs:
                for h in sorted(Path(d).glob("towed_*kN_*kPa_deformable_history.csv")):
                    m = pat.search(h.name)
                    load, p = float(m.group(1)) * 1e3, float(m.group(2)) * 1e3
                    print(f"summarising {h} ...", file=sys.stderr)
                    r = summarise_run(h, h.with_name(h.name.replace("_history.csv", "_rut.csv")), load, p, plate)
                    r.update(mesh=args.mesh, source=f"{r['travel_m']:.2f} m run")
                    found[(load, p)] = (h, r)
            return found
        long_runs, short_runs = scan(args.runs), scan(args.short)
        rows, runs = [], []
        for key in sorted(set(long_runs) | set(short_runs), key=lambda k: (k[1], k[0])):
            if key in long_runs:
                h, r = long_runs[key]
            else:
                refs = [k for k in long_runs if k[0] == key[0] and k in short_runs]
                if not refs:
                    raise KimaValueError("--short", f"no long and short run at {key[0]} N to transfer from")
                h, r = short_runs[key][0], transfer_estimate(short_runs[key][1], short_runs[refs[0]][1],
                                                             long_runs[refs[0]][1])
            rows.append(r)
            runs.append((f"{key[0] / 1e3:.0f} kN, {key[1] / 1e3:.0f} kPa ({r['source']})", h, r))
        if rows:
            note = (f"FE soil {args.soil_fe}; plate-law columns from "
                    f"{'the test_field KIMA preset' if args.plate_soil is None else Path(args.plate_soil).name}"
                    + (f"; {args.note}" if args.note else ""))
            t = write_steady_table(rows, args.table or Path(args.out) / "fe_towed_steady.csv", note=note)
            plot_runs(runs, Path(args.out) / "fe_towed_runs.png")
            print(t.read_text())
    except KimaError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    import sys
    sys.exit(main())
