"""Candidate effects: physical extensions of the base model, as plugins.

A candidate is a subclass of :class:`Candidate` registered with
:func:`register`.  It declares

* ``name`` (the effect, e.g. ``"lateral_bulldozing"``) and ``form`` (a variant),
* ``channels`` it acts on,
* ``params``: few bounded parameters (:class:`Param`),
* ``requirement(camp, base)``: ``None`` if the campaign contains the variation
  that identifies it, else the text of what is missing (the report then says
  "not identifiable from this data: ..."),
* ``delta(theta, ctx)``: additive corrections of the base outputs, a dict
  channel -> array [SI units of the channel],
* optionally ``prepare(ctx)``: per-diagnosis set-up; it may return a text
  (then the candidate is "not identifiable from this data: ..." too).

Corrections act on the base outputs at the diagnosis' linearisation point
(``ctx.base``), so a fit never re-runs the base model; the candidates that
need the model itself (:class:`SoilDamping`, :class:`MultiPass`,
:class:`PressureSinkageStiffening`, the model-form ones) re-run it once per
diagnosis in ``prepare`` (on a parameter grid, interpolated, or at the
alternate form) through the diagnosis' cached evaluator.
"""

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["Param", "Candidate", "register", "registry", "candidate_names", "LateralBulldozing",
           "LateralBulldozingSidewall", "TreadLugs", "TreadLugPenetration", "SlipSinkage", "MultiPass",
           "PressureSinkageStiffening", "SpinMomentForm", "BrakingForm", "ThetaMSlipForm", "SoilDamping",
           "NoSideEscape", "MultiPassFillable", "FrontalBulldozing", "rear_shear_displacement"]

_REGISTRY = {}


@dataclass(frozen=True)
class Param:
    """A bounded candidate parameter.

    Parameters
    ----------
    name : str
        Name in the report.
    lo, hi : float
        Bounds.
    init : float
        Start value of the fit.
    unit : str
        Unit text.
    """

    name: str
    lo: float
    hi: float
    init: float
    unit: str = "-"


class Candidate:
    """Base class of candidate effects (see the module docstring)."""

    name = "candidate"
    form = ""
    channels = ()
    params = ()
    needs = ""
    #: Effects of one family exclude each other in forward selection.
    family = None

    @property
    def key(self):
        """Unique id: ``name`` or ``name:form``."""
        return f"{self.name}:{self.form}" if self.form else self.name

    def requirement(self, camp, base):
        """``None`` if identifiable from ``camp``; else what the data lacks (str)."""
        return None

    def prepare(self, ctx):
        """Per-diagnosis set-up (e.g. extra base runs); may return why it is not identifiable (str)."""

    def delta(self, theta, ctx):
        """Corrections ``{channel: array}`` for parameters ``theta`` (sequence of floats)."""
        raise NotImplementedError


def register(cls):
    """Class decorator: add a candidate class to the registry (by ``key``)."""
    inst = cls()
    _REGISTRY[inst.key] = cls
    return cls


def registry():
    """Dict ``key -> candidate class`` of all registered candidates."""
    return dict(_REGISTRY)


def candidate_names():
    """Registered candidate keys, in registration order."""
    return list(_REGISTRY)


def _measured(camp, channels):
    return [c for c in channels if c in camp.meas and camp.mask(c).any()]


def _levels(x, tol):
    x = np.sort(np.abs(x))
    x = x[x >= tol]
    if x.size == 0:
        return 0
    return int(1 + np.count_nonzero(np.diff(x) > 0.25 * tol))


def _slip_variation(camp, channels, none_measured, too_few):
    """Identifiability of a slip-driven effect: None, or why the data cannot identify it.

    The measured ``channels`` must together hold >= 3 distinct |slip| >= 0.02.
    """
    ch = _measured(camp, channels)
    if not ch:
        return none_measured
    m = np.zeros(camp.n, bool)
    for c in ch:
        m |= camp.mask(c)
    if _levels(camp.ops["slip"][m], 0.02) < 3:
        return too_few
    return None


def _sgn(x):
    return np.sign(x)


# --------------------------------------------------------------------------------------------
@register
class LateralBulldozing(Candidate):
    """Lateral bulldozing in the seed's MF form: Fy/Fz gains A (tan|a|)^n (eq. 5.20)."""

    name = "lateral_bulldozing"
    form = "eq5.20"
    family = "lateral_bulldozing"
    channels = ("Fy_N",)
    params = (Param("A", 0.0, 2.0, 0.1), Param("n", 0.2, 3.0, 1.0))
    needs = "Fy_N measured at >= 3 distinct |slip angle| >= 1 deg"

    def requirement(self, camp, base):
        if not _measured(camp, self.channels):
            return "Fy_N is not measured"
        m = camp.mask("Fy_N")
        if _levels(camp.ops["slip_angle_deg"][m], 1.0) < 3:
            return "needs Fy_N at >= 3 distinct |slip angle| >= 1 deg"
        return None

    def delta(self, theta, ctx):
        A, n = theta
        a = ctx.alpha
        # eq. (5.20): + A (tan x)^n on Fy/Fz, opposing the lateral slip (docs/design.md §2 signs)
        return {"Fy_N": -_sgn(a) * A * ctx.base["Fz_N"] * np.abs(np.tan(a)) ** n}


@register
class LateralBulldozingSidewall(Candidate):
    """Passive earth pressure on the sunken sidewall (physical, sinkage-scaled).

    dFy = -sign(a) K_b sin|a|^m l (c z N_c + gamma z^2 N_g / 2): the soil wedge of
    depth z (base sinkage) pushed sideways along the contact length l, with
    Terzaghi/Vesic bearing factors N_q = e^(pi tan phi) tan^2(45 + phi/2),
    N_c = (N_q - 1) cot phi, N_g = 2 (N_q + 1) tan phi (Wong's bulldozing
    resistance, applied to the side face).
    """

    name = "lateral_bulldozing"
    form = "sidewall"
    family = "lateral_bulldozing"
    channels = ("Fy_N",)
    params = (Param("K_b", 0.0, 5.0, 0.2), Param("m", 0.3, 3.0, 1.0))
    needs = LateralBulldozing.needs
    requirement = LateralBulldozing.requirement

    def prepare(self, ctx):
        sp = ctx.soil
        tp = math.tan(sp["phi"])
        nq = math.exp(math.pi * tp) * math.tan(math.pi / 4 + sp["phi"] / 2) ** 2
        nc = (nq - 1.0) / tp
        ng = 2.0 * (nq + 1.0) * tp
        z = ctx.base["sinkage_m"]
        ctx.cache[self.key] = ctx.base["contact_length_m"] * (sp["c"] * z * nc + 0.5 * sp["gamma"] * z * z * ng)

    def delta(self, theta, ctx):
        kb, m = theta
        a = ctx.alpha
        return {"Fy_N": -_sgn(a) * kb * np.abs(np.sin(a)) ** m * ctx.cache[self.key]}


@register
class TreadLugs(Candidate):
    """Grouser (lug) thrust: soil sheared between the lugs adds drive/brake force.

    dFx = sign(i) kappa (c b l + Fz tan phi) (1 - exp(-|i| l / K_l)),  dMy = -R dFx,
    the lug face shear (Mohr-Coulomb) mobilised over the slip displacement |i| l
    with a lug shear modulus K_l (Janosi form, eq. 4.9, on the lug faces).
    """

    name = "tread_lugs"
    channels = ("Fx_N", "My_Nm")
    params = (Param("kappa", 0.0, 1.0, 0.05), Param("K_l", 0.002, 0.5, 0.05, "m"))
    needs = "Fx_N or My_Nm measured at >= 3 distinct |slip| >= 0.02"

    def requirement(self, camp, base):
        return _slip_variation(camp, self.channels, "neither Fx_N nor My_Nm is measured",
                               "needs Fx_N/My_Nm at >= 3 distinct |slip| >= 0.02")

    def prepare(self, ctx):
        sp = ctx.soil
        l = ctx.base["contact_length_m"]
        ctx.cache[self.key] = (sp["c"] * sp["b"] * l + ctx.base["Fz_N"] * math.tan(sp["phi"]), l)

    def delta(self, theta, ctx):
        kappa, kl = theta
        hmax, l = ctx.cache[self.key]
        i = ctx.slip
        dfx = _sgn(i) * kappa * hmax * (1.0 - np.exp(-np.abs(i) * l / kl))
        return {"Fx_N": dfx, "My_Nm": -ctx.base["R_m"] * dfx}


def _compaction_deltas(ctx, f):
    """Corrections when the soil sinkage is multiplied by ``f`` at the same load.

    Bekker compaction resistance R_c ~ z^(n+1) (eq. 4.16 on a flat-plate law), so
    dFx = -R_c (f^(n+1) - 1); sinkage and rut scale with f.
    """
    n = ctx.soil["n"]
    b = ctx.base
    return {"sinkage_m": b["sinkage_m"] * (f - 1.0), "rut_depth_m": b["rut_depth_m"] * (f - 1.0),
            "Fx_N": -b["Rc_N"] * (f ** (n + 1.0) - 1.0)}


@register
class SlipSinkage(Candidate):
    """Slip sinkage: the soil under a slipping wheel is dug away, z -> z (1 + |i|)^s."""

    name = "slip_sinkage"
    channels = ("sinkage_m", "rut_depth_m", "Fx_N")
    params = (Param("s", 0.0, 4.0, 0.3),)
    needs = "sinkage_m, rut_depth_m or Fx_N measured at >= 3 distinct |slip| >= 0.02"

    def requirement(self, camp, base):
        return _slip_variation(camp, self.channels, "none of sinkage_m, rut_depth_m, Fx_N is measured",
                               "needs >= 3 distinct |slip| >= 0.02 on sinkage/rut/Fx")

    def delta(self, theta, ctx):
        return _compaction_deltas(ctx, (1.0 + np.abs(ctx.slip)) ** theta[0])


def _cell(x, grid):
    """Grid cell ``j`` and weight ``w`` of ``x`` (clipped to the grid): x = (1 - w) g_j + w g_(j+1)."""
    x = min(max(float(x), grid[0]), grid[-1])
    j = int(np.clip(np.searchsorted(grid, x) - 1, 0, grid.size - 2))
    return j, (x - grid[j]) / (grid[j + 1] - grid[j])


@register
class MultiPass(Candidate):
    """Multi-pass: each pass rolls over the rut of the earlier ones (the KIMA rut memory).

    Pass k meets soil compressed to z_A = f max(z_1 .. z_(k-1)) below the
    original surface: above z_A it reloads along eq. (2.14) (the soil's k_u),
    below it the virgin law eq. (4.1) holds (:mod:`solver.gap.passes`); the
    compacted soil of the passes k > 1 is stronger, its cohesion and friction
    (tan phi) scaled by 1 + g.  The rut below the original surface deepens with
    every pass and the later passes' forces are those of the compacted soil.
    f = g = 0 is the base (every pass on virgin soil).  ``sinkage_m`` is measured
    below the original surface.  The base is run once per diagnosis on a grid
    of (f, g) and interpolated bilinearly.
    """

    name = "multi_pass"
    form = "rut_memory"
    family = "multi_pass"
    channels = ("sinkage_m", "rut_depth_m", "Fx_N", "My_Nm")
    params = (Param("f", 0.0, 1.0, 0.3), Param("g", 0.0, 1.0, 0.1))
    needs = "column 'pass' with >= 2 distinct values; a base with a rut memory (KIMA)"
    F_GRID = np.array([0.0, 0.2, 0.4, 0.6, 0.8, 1.0])
    G_GRID = np.array([0.0, 0.15, 0.4, 1.0])

    def requirement(self, camp, base):
        if "pass" not in camp.given:
            return "needs column 'pass'"
        if not camp.varying("pass"):
            return "needs >= 2 distinct values of 'pass'"
        if not _measured(camp, self.channels):
            return "none of sinkage_m, rut_depth_m, Fx_N, My_Nm is measured"
        if not getattr(base, "supports_variants", False):
            return "the base model has no rut memory"
        return None

    def prepare(self, ctx):
        y0 = ctx.base
        tab = {c: np.zeros((self.F_GRID.size, self.G_GRID.size, ctx.n)) for c in self.channels}
        for a, f in enumerate(self.F_GRID):
            for b, g in enumerate(self.G_GRID):
                if f == 0 and g == 0:
                    continue
                var = {"rut_retain": float(f)} if f > 0 else {}
                if g > 0:
                    var["later_scales"] = {"friction": 1.0 + float(g)}
                y = ctx.evaluator(ctx.at, variant=var)
                for c in self.channels:
                    tab[c][a, b] = y[c] - y0[c]
        ctx.cache[self.key] = tab

    def delta(self, theta, ctx):
        (a, wa), (b, wb) = _cell(theta[0], self.F_GRID), _cell(theta[1], self.G_GRID)
        return {c: ((1 - wa) * ((1 - wb) * t[a, b] + wb * t[a, b + 1])
                    + wa * ((1 - wb) * t[a + 1, b] + wb * t[a + 1, b + 1])) for c, t in ctx.cache[self.key].items()}


@register
class PressureSinkageStiffening(Candidate):
    """Pressure-sinkage law beyond its calibration depth: depth-dependent stiffening.

    The seed calibrated the test-field soil (Table 7.1) on plate sinkage tests
    to 20 mm (ch. 7.1); the wheels sink far deeper.  Form: k_c, k_phi scaled by
    g(z) = min(max(1, z / z_cal)^s, G_MAX) at the point's soil sinkage z, with
    z_cal = 0.02 m and G_MAX = 8 (bounded), s >= 0 fitted; s = 0 is the base.
    The scale is applied to the whole contact of the point (a secant law at its
    depth, not a point-wise law along the arc).  The base is run once per
    diagnosis on a grid of uniform stiffness scales; each row's scale solves
    g = g(z(g)) on that grid (unique: z falls as g grows).
    Identifiable when sinkage or rut depth is measured at >= 3 load/pressure
    conditions and the base sinks deeper than 1.25 z_cal on some of them.
    """

    name = "pressure_sinkage"
    form = "stiffening"
    channels = ("sinkage_m", "rut_depth_m", "Fx_N", "My_Nm", "Fy_N", "Mz_Nm")
    params = (Param("s", 0.0, 3.0, 0.5),)
    needs = "sinkage_m or rut_depth_m at >= 3 load/pressure conditions, base sinkage > 25 mm"
    Z_CAL = 0.02                      # [m] plate sinkage of the calibration, seed ch. 7.1
    G_MAX = 8.0
    LOG_G = np.log(np.array([1.0, 1.25, 1.6, 2.0, 2.5, 3.2, 4.0, 5.0, 6.4, 8.0]))

    def requirement(self, camp, base):
        ch = _measured(camp, ("sinkage_m", "rut_depth_m"))
        if not ch:
            return "neither sinkage_m nor rut_depth_m is measured"
        m = np.zeros(camp.n, bool)
        for c in ch:
            m |= camp.mask(c)
        infl = np.where(np.isfinite(camp.ops["inflation_kPa"]), camp.ops["inflation_kPa"], 0.0)
        cond = {(round(float(a), 0), round(float(b), 0)) for a, b in zip(camp.ops["load_N"][m], infl[m])}
        if len(cond) < 3:
            return "needs sinkage_m/rut_depth_m at >= 3 distinct load/pressure conditions"
        return None

    def prepare(self, ctx):
        z = ctx.base["sinkage_m"]
        if not np.any(z > 1.25 * self.Z_CAL):
            return (f"the base sinks at most {1e3 * float(np.max(z)):.1f} mm: inside the calibration range "
                    f"(<= {1.25e3 * self.Z_CAL:.0f} mm)")
        ys = []
        for g in self.LOG_G:
            at = dict(ctx.at)
            at["stiffness"] = at.get("stiffness", 0.0) + float(g)
            ys.append(ctx.evaluator(at))
        ctx.cache[self.key] = {c: np.stack([y[c] - ys[0][c] for y in ys]) for c in self.channels + ("sinkage_m",)}
        ctx.cache[self.key + "/z"] = np.stack([y["sinkage_m"] for y in ys])
        return None

    def scale(self, s, ctx):
        """Per-row log stiffness scale ln g solving ln g = s ln max(1, z(g)/z_cal) on the grid."""
        Z = ctx.cache[self.key + "/z"]                            # (grid, n)
        G = self.LOG_G[:, None]
        H = s * np.log(np.maximum(Z / self.Z_CAL, 1.0)) - G       # decreasing in g
        n = Z.shape[1]
        out = np.full(n, self.LOG_G[-1])
        neg = H <= 0.0
        first = np.where(neg.any(axis=0), np.argmax(neg, axis=0), -1)
        ok = first > 0
        j = first[ok]
        cols = np.flatnonzero(ok)
        h0, h1 = H[j - 1, cols], H[j, cols]
        w = h0 / (h0 - h1)
        out[ok] = self.LOG_G[j - 1] + w * (self.LOG_G[j] - self.LOG_G[j - 1])
        out[first == 0] = 0.0
        return out

    def delta(self, theta, ctx):
        lg = self.scale(float(theta[0]), ctx)
        grid = self.LOG_G
        j = np.clip(np.searchsorted(grid, lg) - 1, 0, grid.size - 2)
        w = (lg - grid[j]) / (grid[j + 1] - grid[j])
        cols = np.arange(lg.size)
        tab = ctx.cache[self.key]
        return {c: (1.0 - w) * tab[c][j, cols] + w * tab[c][j + 1, cols] for c in self.channels}


class _ModelForm(Candidate):
    """An alternative form the model carries (a ``ModelConfig``/``Soil`` switch).

    Prediction = the base run with the alternate form (no parameter of its own:
    a form is either the better description or not; only the nuisance is refitted
    with it).  Judged by held-out error like every candidate.
    """

    name = "model_form"
    channels = ("Fx_N", "Fy_N", "Mz_Nm", "My_Nm", "sinkage_m", "rut_depth_m")
    params = ()
    needs = "a base with model variants (KIMA) whose alternate form changes a measured channel"

    def alternate(self, base):
        """``(variant dict, label)`` of the other form, or ``(None, why)``."""
        raise NotImplementedError

    def requirement(self, camp, base):
        if not getattr(base, "supports_variants", False):
            return "the base model has no alternative forms"
        var, why = self.alternate(base)
        return None if var is not None else why

    def prepare(self, ctx):
        var, label = self.alternate(ctx.evaluator.base)
        y = ctx.evaluator(ctx.at, variant=var)
        d = {c: y[c] - ctx.base[c] for c in self.channels}
        size = max(float(np.sqrt(np.mean(d[c] ** 2)) / max(np.sqrt(np.mean(ctx.base[c] ** 2)), 1e-300))
                   for c in self.channels)
        if size < 1e-4:
            return f"the alternate form ({label}) gives the same outputs at these operating points"
        ctx.cache[self.key] = d
        self.label = label
        return None

    def delta(self, theta, ctx):
        return dict(ctx.cache[self.key])


@register
class SpinMomentForm(_ModelForm):
    """``spin_moment``: My about the wheel centre (``axle``) or eq. (4.15) as written (``seed``)."""

    form = "spin_moment"

    def alternate(self, base):
        other = "seed" if base.config.spin_moment == "axle" else "axle"
        if base.config.mode == "rigid":
            return None, "the two spin-moment forms are identical for the rigid tire"
        return {"config": {"spin_moment": other}}, f"spin_moment={other}"


@register
class BrakingForm(_ModelForm):
    """``braking``: eq. (4.7) with i = R w / v - 1 (``seed``) or v / w = R / (1 + i) (``exact``)."""

    form = "braking"

    def alternate(self, base):
        other = "exact" if base.config.braking == "seed" else "seed"
        return {"config": {"braking": other}}, f"braking={other}"


@register
class ThetaMSlipForm(_ModelForm):
    """The slip term of the maximum-stress angle, theta_m = theta_1 (c1 + c2 i) (eq. 2.23): c2 = 0."""

    form = "theta_m_slip"

    def alternate(self, base):
        if base.soil.c2 == 0.0:
            return None, "the base has no slip term in theta_m (c2 = 0)"
        return {"soil": {"c2": 0.0}}, "c2=0 (theta_m without the slip term)"


@register
class SoilDamping(Candidate):
    """Soil damping sigma_d = c_s v_r / (b l) (eq. 4.3): the base re-run with damping on.

    Only a candidate when the base runs without damping.  The base is run once
    per diagnosis on a grid of c_s and interpolated (piecewise linear in sqrt(c_s)).
    """

    name = "soil_damping"
    channels = ("Fx_N", "Fy_N", "Mz_Nm", "My_Nm", "sinkage_m", "rut_depth_m")
    params = (Param("cs", 0.0, 2.0e5, 2.0e3, "N s/m"),)
    needs = "base without soil damping and >= 2 speeds with max/min >= 1.5"
    GRID = np.array([0.0, 1e3, 4e3, 1e4, 2e4, 4e4, 7e4, 1.2e5, 2.0e5])

    def requirement(self, camp, base):
        if base.damping:
            return "the base model already runs with soil damping"
        v = camp.ops["speed_mps"]
        if "speed_mps" not in camp.given or not camp.varying("speed_mps"):
            return "needs >= 2 distinct speeds (column speed_mps)"
        if v.max() < 1.5 * max(v.min(), 1e-3):
            return "needs a speed range with max/min >= 1.5"
        return None

    def prepare(self, ctx):
        ys = [ctx.evaluator(ctx.at, cs=c) if c > 0 else ctx.evaluator(ctx.at) for c in self.GRID]
        ctx.cache[self.key] = {ch: np.stack([y[ch] - ys[0][ch] for y in ys]) for ch in self.channels}

    def delta(self, theta, ctx):
        g = np.sqrt(self.GRID)
        x = math.sqrt(max(float(theta[0]), 0.0))
        j = int(np.clip(np.searchsorted(g, x) - 1, 0, g.size - 2))
        w = (x - g[j]) / (g[j + 1] - g[j])
        tab = ctx.cache[self.key]
        return {ch: (1.0 - w) * tab[ch][j] + w * tab[ch][j + 1] for ch in self.channels}


# registered last: the order of the earlier candidates (and so every earlier diagnosis) is unchanged
@register
class TreadLugPenetration(Candidate):
    """Lug penetration: the lug tips stand below the soil surface that carries the wheel.

    A lugged wheel of outer radius R carries its load on the lug tips *and* on the soil
    between the lugs that its body (radius R - h, h the lug height) presses down: the lugs
    cut into the soil, so its lowest point, the lug tips, reaches a depth d <= h below the
    contact surface of the body, which sinks like a smooth wheel (its radius is smaller by
    h / R, a few per cent).  The measured sinkage of the lowest point therefore grows by the
    constant dz = d at every operating point (a smooth-wheel model of outer radius R has
    d = 0); d is fitted, bounded by 0.1 m, and should come out near the tire's lug height
    (the base model does not know it).  Acts on ``sinkage_m`` only: what the lugs do to the
    forces is :class:`TreadLugs` (grouser shear), a separate candidate.
    """

    name = "tread_lugs"
    form = "penetration"
    channels = ("sinkage_m",)
    params = (Param("d", 0.0, 0.1, 0.01, "m"),)
    needs = "sinkage_m measured at >= 2 loads"

    def requirement(self, camp, base):
        if not _measured(camp, self.channels):
            return "sinkage_m is not measured"
        m = camp.mask("sinkage_m")
        if len({round(float(v), 0) for v in camp.ops["load_N"][m]}) < 2:
            return "needs sinkage_m at >= 2 distinct loads"
        return None

    def delta(self, theta, ctx):
        return {"sinkage_m": np.full(ctx.n, float(theta[0]))}


def rear_shear_displacement(z, R, slip, kr=0.0):
    """Longitudinal shear displacement of the soil at the rear end of the contact [m].

    Seed eq. (4.7) (eq. 2.28 with the substitute-circle radius) at the rear contact angle:
    j_x(theta_2) = R [(theta_1 - theta_2) - (1 - i)(sin theta_1 - sin theta_2)], with the entry
    angle theta_1 = arccos(1 - z / R) (eq. 2.26) and the rear angle theta_2 = arccos(1 - k_r z / R)
    (eq. 2.27).  It is how far the wheel has dragged a soil element along its contact by the time
    it leaves it: about i (R theta_1) plus the geometric term R (theta_1 - sin theta_1).

    Parameters
    ----------
    z : array_like
        Sinkage [m] (>= 0).
    R : array_like
        Wheel radius [m].
    slip : array_like
        Slip i [-] (eq. 4.22).
    kr : float
        Rebound ratio k_r [-] of the rear contact (eq. 2.27).

    Returns
    -------
    ndarray
        j_x at the rear [m].

    >>> t1 = math.acos(1.0 - 0.045 / 0.5)                    # i = 0, k_r = 0: R (theta_1 - sin theta_1)
    >>> bool(abs(rear_shear_displacement(0.045, 0.5, 0.0) - 0.5 * (t1 - math.sin(t1))) < 1e-15)
    True
    >>> bool(rear_shear_displacement(0.045, 0.5, 0.3) > rear_shear_displacement(0.045, 0.5, 0.1))
    True
    """
    z = np.maximum(np.asarray(z, float), 0.0)
    R = np.asarray(R, float)
    t1 = np.arccos(np.clip(1.0 - z / R, -1.0, 1.0))              # seed eq. 2.26
    t2 = np.arccos(np.clip(1.0 - kr * z / R, -1.0, 1.0))         # seed eq. 2.27
    return R * ((t1 - t2) - (1.0 - np.asarray(slip, float)) * (np.sin(t1) - np.sin(t2)))  # seed eq. 4.7


def _driven_variation(camp, channels):
    """None if the measured ``channels`` hold >= 3 distinct driving slips i >= 0.02 (not towed), else why not."""
    ch = _measured(camp, channels)
    if not ch:
        return "rut_depth_m is not measured"
    m = np.zeros(camp.n, bool)
    for c in ch:
        m |= camp.mask(c)
    s = camp.ops["slip"][m & (camp.ops["towed"] < 0.5)]
    if _levels(s[s > 0], 0.02) < 3:
        return "needs rut_depth_m at >= 3 distinct driving slips i >= 0.02"
    return None


# registered after the lug penetration: the earlier candidates' order is unchanged
@register
class NoSideEscape(Candidate):
    """Soil that cannot escape sideways: what a driven wheel drags backwards stays in its track.

    KIMA's pressure-sinkage and shear laws are plate and shear-box laws of soil that is free to
    flow around the plate (the bevameter, eq. 4.1; the FE soil's base is calibrated on a 3-D
    quarter-model plate), and its rut is the rebound of the sinkage: the soil the wheel's slip
    drags backwards along the contact is assumed to leave the track (side berms).  Where the
    soil cannot leave the wheel's track sideways (a plane-strain slab; a wheel between confining
    walls or in a narrow, deep rut) it is deposited in the wheel's own track behind it: the rut
    is refilled, up to a heave above the original surface (soil transport by slip, the slip
    sinkage models of the seed's refs [71, 73], ch. 2: Harnisch et al., Senatore and Sandu).
    The deposited depth grows with how far the soil is dragged, the shear displacement at the
    rear of the contact j_r (eq. 4.7 at theta_2, :func:`rear_shear_displacement`, at the base's
    sinkage):

        d rut = -kappa_r j_r        (driving, i > 0; 0 when braked or towed)

    kappa_r [-] is the transported soil depth per unit of drag displacement (0: the base, free
    side escape).  A braked wheel (i < 0) drags the soil forwards, ahead of itself, and rolls
    over it again: no correction.  Only the rut is corrected: the slab's extra sinkage under a
    driven wheel and its lower forces are not in this form (the forces' shear-strength part is
    the friction nuisance's).
    """

    name = "no_side_escape"
    form = "soil_transport"
    channels = ("rut_depth_m",)
    params = (Param("kappa_r", 0.0, 2.0, 0.1),)
    needs = "rut_depth_m measured at >= 3 distinct driving slips i >= 0.02"

    def requirement(self, camp, base):
        return _driven_variation(camp, self.channels)

    def prepare(self, ctx):
        b = ctx.base
        drive = (ctx.slip > 0) & (ctx.ops["towed"] < 0.5)
        ctx.cache[self.key] = np.where(drive, rear_shear_displacement(b["sinkage_m"], b["R_m"], ctx.slip,
                                                                      ctx.soil["kr"]), 0.0)

    def delta(self, theta, ctx):
        j = ctx.cache[self.key]
        return {"rut_depth_m": -float(theta[0]) * j}


@register
class MultiPassFillable(MultiPass):
    """Multi-pass over a rut that the later passes can also fill back.

    The rut memory of :class:`MultiPass` (pass k meets soil compressed to
    z_A = f max(z_1 .. z_(k-1)) below the original surface, eq. 2.14 above z_A, the virgin law
    eq. 4.1 below; the base re-run pass by pass, all channels from the model, no strength gain:
    g = 0), plus the soil the later passes' drag carries back into the track: a driven wheel
    (i > 0) whose soil cannot escape sideways deposits behind itself a depth proportional to its
    rear drag displacement j_r (:func:`rear_shear_displacement`, eq. 4.7), and on pass k this
    adds to what the earlier passes left:

        d rut_k = rut-memory correction(f) - (k - 1) kappa j_r     (k > 1; pass 1 unchanged)

    so a later pass's rut can be shallower than the first's (down to a heave above the original
    surface), which the rut memory alone (whose later passes only sink deeper) cannot give.
    The force change comes from the model on the rut (either sign: on a rut the contact is
    shorter and deeper).  The fill of the first pass itself is :class:`NoSideEscape`'s, a
    separate candidate.  f = kappa = 0 is the base.
    """

    form = "fillable_rut"
    params = (Param("f", 0.0, 1.0, 0.3), Param("kappa", 0.0, 2.0, 0.1))
    G_GRID = np.array([0.0])

    def prepare(self, ctx):
        y0 = ctx.base
        tab = {c: np.zeros((self.F_GRID.size, ctx.n)) for c in self.channels}
        for a, f in enumerate(self.F_GRID):
            if f == 0:
                continue
            y = ctx.evaluator(ctx.at, variant={"rut_retain": float(f)})
            for c in self.channels:
                tab[c][a] = y[c] - y0[c]
        later = ctx.ops["pass"] - 1.0
        drive = (ctx.slip > 0) & (ctx.ops["towed"] < 0.5)
        fill = np.where(drive, later * rear_shear_displacement(y0["sinkage_m"], y0["R_m"], ctx.slip,
                                                               ctx.soil["kr"]), 0.0)
        ctx.cache[self.key] = (tab, fill)

    def delta(self, theta, ctx):
        tab, fill = ctx.cache[self.key]
        a, wa = _cell(theta[0], self.F_GRID)
        out = {c: (1 - wa) * t[a] + wa * t[a + 1] for c, t in tab.items()}
        out["rut_depth_m"] = out["rut_depth_m"] - float(theta[1]) * fill
        return out


# not registered: offered only when asked for (``diagnose(..., extra_candidates=[FrontalBulldozing()])``),
# so every diagnosis of the registry's candidates is unchanged
class FrontalBulldozing(Candidate):
    """Frontal bulldozing (bow wave): the passive earth pressure on the front of the sunken wheel.

    dFx = -K_b R_b(z) (opposing the travel), R_b = b (0.67 c z K_pc + 0.5 z^2 gamma K_pgamma),
    Bekker's bulldozing resistance as given by Wong (*Theory of Ground Vehicles*, terramechanics chapter;
    :func:`solver.gap.bulldozing.frontal_bulldozing_resistance`, Terzaghi's factors) at the base's
    sinkage z.  K_b = 1 is the closed form as published; K_b is fitted in [0, 5] (0: the base, which
    like the seed's analytical model has no bulldozing term, seed ch. 4.1).  Only Fx is corrected:
    the moment of the bow-wave force about the axle, the towed wheel's slip change and the extra
    sinkage it may cause are not modelled.  Identifiable when Fx is measured at >= 2 conditions on
    which the base sinks to different depths (R_b grows as z to z^2, the compaction resistance as
    z^(n+1)).
    """

    name = "frontal_bulldozing"
    form = "wong"
    channels = ("Fx_N",)
    params = (Param("K_b", 0.0, 5.0, 1.0),)
    needs = "Fx_N measured at >= 2 conditions with distinct base sinkage (> 2 mm)"
    Z_MIN = 0.002                         # [m] below this the wheel pushes no soil wave worth a term

    def requirement(self, camp, base):
        if not _measured(camp, self.channels):
            return "Fx_N is not measured"
        return None

    def prepare(self, ctx):
        from .bulldozing import frontal_bulldozing_resistance
        z = np.maximum(ctx.base["sinkage_m"], 0.0)
        m = z > self.Z_MIN
        if np.count_nonzero(np.unique(np.round(z[m], 4))) < 2:
            return (f"the base sinks below {1e3 * self.Z_MIN:.0f} mm or to one depth only: the bulldozing "
                    "scale is not separable from the rolling-resistance nuisance")
        sp = ctx.soil
        rb = frontal_bulldozing_resistance(z, sp["b"], sp["c"], sp["phi"], sp["gamma"])
        direction = np.where(ctx.ops["speed_mps"] < 0.0, 1.0, -1.0)     # against the travel
        ctx.cache[self.key] = direction * rb
        return None

    def delta(self, theta, ctx):
        return {"Fx_N": float(theta[0]) * ctx.cache[self.key]}
