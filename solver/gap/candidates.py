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
  channel -> array [SI units of the channel].

Corrections act on the base outputs at the diagnosis' linearisation point
(``ctx.base``), so a fit never re-runs the base model; only
:class:`SoilDamping` re-runs it, on a grid of damping coefficients prepared
once per diagnosis (``prepare``) and interpolated.
"""

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["Param", "Candidate", "register", "registry", "candidate_names", "LateralBulldozing",
           "LateralBulldozingSidewall", "TreadLugs", "SlipSinkage", "MultiPass", "SoilDamping"]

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
        """Per-diagnosis set-up (e.g. extra base runs); default nothing."""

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


@register
class MultiPass(Candidate):
    """Multi-pass compaction: pass p meets compacted soil, z_p = z_1 p^(-beta)."""

    name = "multi_pass"
    channels = ("sinkage_m", "rut_depth_m", "Fx_N")
    params = (Param("beta", 0.0, 1.5, 0.2),)
    needs = "column 'pass' with >= 2 distinct values"

    def requirement(self, camp, base):
        if "pass" not in camp.given:
            return "needs column 'pass'"
        if not camp.varying("pass"):
            return "needs >= 2 distinct values of 'pass'"
        if not _measured(camp, self.channels):
            return "none of sinkage_m, rut_depth_m, Fx_N is measured"
        return None

    def delta(self, theta, ctx):
        return _compaction_deltas(ctx, ctx.ops["pass"] ** (-theta[0]))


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
