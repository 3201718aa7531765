"""Base models of the gap diagnosis and the cached evaluator.

A base model is anything with

* ``name`` (str), ``damping`` (bool: does it run with soil damping),
* ``nuisance`` (tuple of names of relative scale parameters it can re-calibrate),
* ``soil_props()`` -> dict with ``c`` [Pa], ``phi`` [rad], ``n`` [-], ``gamma`` [N/m^3],
  ``b`` [m], ``r`` [m], ``cs`` [N s/m],
* ``evaluate(ops, scales=None, cs=None[, variant=None])`` -> dict of arrays (see :data:`OUTPUTS`),
  ``ops`` the campaign's operating dict (see :class:`~solver.gap.data.Campaign`),
  ``scales`` a dict ``{nuisance name: factor}``, ``cs`` a soil damping coefficient
  [N s/m] to run *with* soil damping (None: the model's own setting), ``variant``
  a model variant (only bases with ``supports_variants = True``; see :class:`KimaBase`).

:class:`KimaBase` is the KIMA model (``solver.sweep`` at the campaign's operating
points); :class:`ClosedFormBase` is a cheap closed-form Bekker/Janosi rigid wheel
used as a stand-in in tests and for quick benchmark runs.
"""

import math

import numpy as np

from ..contract import column
from ..errors import KimaValueError
from ..model import ModelConfig, Soil, Tire

__all__ = ["OUTPUTS", "NUISANCE", "KimaBase", "ClosedFormBase", "Evaluator"]

#: Output arrays of a base model: measured channels plus auxiliary contact state.
#: (the contact outputs of :mod:`solver.contract` with their unit tags, ``Fx_N``, ``Mz_Nm``)
_OUTPUT_FIELDS = ("Fx", "Fy", "Mz", "My", "sinkage", "rut_depth", "Fz", "Rc", "contact_length", "R")
OUTPUTS = tuple(column(n) for n in _OUTPUT_FIELDS)

#: Nuisance (re-calibration) parameters: relative scales of soil parameter groups.
NUISANCE = {
    "stiffness": ("kc", "kphi"),          # pressure-sinkage moduli, eq. (2.11)
    "friction": ("c", "tan_phi"),         # Mohr-Coulomb strength, eq. (2.20)
    "shear_modulus": ("Kx", "Ky"),        # Janosi-Hanamoto moduli, eqs. (4.9, 4.10)
}

_G = 9.81


def _scaled_soil(soil, scales):
    """Soil with the nuisance groups scaled by ``scales`` (dict name -> factor)."""
    if not scales:
        return soil
    ch = {}
    for name, f in scales.items():
        if name == "stiffness":
            ch["kc"], ch["kphi"] = soil.kc * f, soil.kphi * f
        elif name == "friction":
            ch["c"] = soil.c * f
            ch["phi"] = math.atan(min(math.tan(soil.phi) * f, 50.0))
        elif name == "shear_modulus":
            ch["Kx"], ch["Ky"] = soil.Kx * f, soil.Ky * f
        else:
            raise KeyError(name)
    return soil.replace(**ch)


def _soil_props(tire, soil, density):
    """Soil and tire constants the candidates use (SI): c [Pa], phi [rad], n [-], gamma [N/m^3],
    b, r [m], cs [N s/m], kr [-]; ``density`` [kg/m^3]."""
    return dict(c=soil.c, phi=soil.phi, n=soil.n, gamma=density * _G, b=tire.b, r=tire.r, cs=soil.cs,
                kr=soil.kr)


def _store(out, rows, res):
    """Write a sweep result (object with fields, or dict) into the OUTPUTS arrays at ``rows``."""
    get = res.get if isinstance(res, dict) else (lambda f: getattr(res, f))
    for f, k in zip(_OUTPUT_FIELDS, OUTPUTS):
        out[k][rows] = get(f)


class KimaBase:
    """The KIMA steady-state model (``solver.sweep``) as base model.

    Parameters
    ----------
    tire : Tire
        Tire (SI) at its own ``inflation_pressure``.  Rows with ``inflation_kPa``
        get ``tire.at_pressure(p, load)`` (the tire preset's pressure law: K_t, D_t
        from seed Table 5.10, 500/700 kPa) when ``pressure_law`` is on, else only
        the pressure replaced (which matters for ``mode="auto"`` only).
    soil : Soil, optional
        Soil (SI); default ``Soil.test_field_seed()`` (seed Tables 7.1/7.2, docs/gap.md).
    config : ModelConfig, optional
        Mode and soil damping switch of the base (default ``ModelConfig()``).
    density : float
        Soil bulk density [kg/m^3] for candidates that need a unit weight
        (sidewall bulldozing); default 1742 (seed Table 6.6, test field).
    pressure_law : bool
        Use the pressure-dependent tire preset (default True).

    ``evaluate(..., variant=...)`` runs a model variant: a dict with optional
    ``"config"`` (``ModelConfig`` changes, e.g. ``{"spin_moment": "seed"}``),
    ``"soil"`` (``Soil`` changes), ``"rut_retain"`` f in [0, 1]: rows with
    ``pass`` k > 1 roll over the rut of their own earlier passes, the soil
    compressed to f times the deepest earlier sinkage (:mod:`solver.gap.passes`),
    and ``"later_scales"`` (nuisance-group factors, e.g. ``{"friction": 1.3}``) of the
    soil the passes k > 1 meet (the compacted soil).
    """

    nuisance = tuple(NUISANCE)
    supports_variants = True

    def __init__(self, tire=None, soil=None, config=None, density=1742.0, pressure_law=True):
        self.tire = tire or Tire.bridgestone_10_00_20()
        self.soil = soil or Soil.test_field_seed()
        self.config = config or ModelConfig()
        self.damping = bool(self.config.soil_damping)
        self.density = float(density)
        self.pressure_law = bool(pressure_law)
        self._first_pass = {}
        self.name = f"kima({self.config.mode}, damping={'on' if self.damping else 'off'})"

    def soil_props(self):
        """Soil and tire constants the candidates use (SI)."""
        return _soil_props(self.tire, self.soil, self.density)

    def _sweep(self, tire, soil, load, slip, alpha, speed, damping, config=None):
        from ..kima import sweep

        config = config or self.config
        return sweep(tire, soil, load, slip, alpha, speed, mode=config.mode, config=config,
                     soil_damping=damping)

    def tire_at(self, inflation_kPa, load):
        """The tire of a row: pressure law at ``inflation_kPa`` [kPa] and ``load`` [N] (NaN: as given)."""
        if not math.isfinite(inflation_kPa):
            return self.tire
        if self.pressure_law:
            return self.tire.at_pressure(inflation_kPa * 1e3, load)
        return self.tire.replace(inflation_pressure=inflation_kPa * 1e3)

    def evaluate(self, ops, scales=None, cs=None, variant=None):
        """Evaluate at the campaign's operating points; see the module docstring."""
        variant = variant or {}
        soil = _scaled_soil(self.soil, scales)
        if variant.get("soil"):
            soil = soil.replace(**variant["soil"])
        config = self.config.replace(**variant["config"]) if variant.get("config") else self.config
        damping = self.damping
        if cs is not None:
            soil, damping = soil.replace(cs=float(cs)), True
        load = ops["load_N"]
        slip = np.array(ops["slip"], dtype=float)
        alpha = np.radians(ops["slip_angle_deg"])
        speed = ops["speed_mps"]
        infl = ops["inflation_kPa"]
        towed = ops["towed"] > 0.5
        out = {k: np.empty(load.size) for k in OUTPUTS}
        pkey = np.where(np.isfinite(infl), infl, -1.0)
        lkey = load if self.pressure_law else np.zeros(load.size)
        keys = np.stack([pkey, np.where(pkey < 0, 0.0, lkey)], axis=1)
        passes = bool(variant.get("rut_retain") or variant.get("later_scales"))
        first_out = {k: np.empty(load.size) for k in OUTPUTS}
        memo_key = (id(ops), repr(sorted((scales or {}).items())), cs, repr(variant.get("soil")),
                    repr(variant.get("config")))
        memo = self._first_pass.get(memo_key) if passes else None
        for key in np.unique(keys, axis=0):
            rows = np.flatnonzero((keys == key).all(axis=1))
            tire = self.tire_at(key[0] if key[0] >= 0 else math.nan, float(key[1]) if key[1] > 0 else None)
            if memo is not None and memo[0] is ops:     # first pass of the same point already run
                first, slips = memo[1], memo[2]
                s = slips[rows]
                for k in OUTPUTS:
                    out[k][rows] = first[k][rows]
            else:
                s = slip[rows]
                tw = towed[rows]
                if tw.any():
                    s = s.copy()
                    s[tw] = self._free_rolling_slip(tire, soil, load[rows][tw], alpha[rows][tw],
                                                    speed[rows][tw], damping, config)
                r = self._sweep(tire, soil, load[rows], s, alpha[rows], speed[rows], damping, config)
                _store(out, rows, r)
                slip[rows] = s
            for k in OUTPUTS:
                first_out[k][rows] = out[k][rows]
            later = _scaled_soil(soil, variant.get("later_scales"))
            if variant.get("rut_retain") or variant.get("later_scales"):
                self._later_passes(out, rows, tire, later, load[rows], s, alpha[rows], speed[rows], damping,
                                   config, ops["pass"][rows], float(variant.get("rut_retain", 0.0)))
        if passes and memo is None:                     # keep the first pass for the next variant
            self._first_pass = {memo_key: (ops, {k: v.copy() for k, v in first_out.items()}, slip.copy())}
        return out

    def _later_passes(self, out, rows, tire, soil, load, slip, alpha, speed, damping, config, passes, retain):
        """Rows of pass k > 1: pass after pass over the rut of the earlier ones (towed rows keep
        their first-pass slip)."""
        from .passes import sweep_on_rut

        zmax = out["sinkage_m"][rows].copy()            # deepest sinkage so far (pass 1)
        for k in range(2, int(passes.max()) + 1):
            m = passes >= k
            if not m.any():
                break
            r = sweep_on_rut(tire, soil, load[m], slip[m], alpha[m], speed[m], retain * zmax[m],
                             config=config, mode=config.mode, soil_damping=damping)
            zmax[m] = np.maximum(zmax[m], r["sinkage"])
            last = passes[m] == k
            _store(out, rows[m][last], {f: v[last] for f, v in r.items()})

    def _free_rolling_slip(self, tire, soil, load, alpha, speed, damping, config=None, lo=-0.6, hi=0.4,
                           tol=1e-7):
        """Slip with My = 0 (towed, free-rolling wheel): vectorised Illinois regula falsi.

        My falls with the slip (it resists a driven wheel, docs/design.md §2); the
        bracket [lo, hi] is widened to [-0.95, 0.95] if it does not hold a root.
        """
        f = lambda s: self._sweep(tire, soil, load, s, alpha, speed, damping, config).My
        a, b = np.full(load.size, lo), np.full(load.size, hi)
        fa, fb = f(a), f(b)
        bad = fa * fb > 0
        if bad.any():
            a, b = np.where(bad, -0.95, a), np.where(bad, 0.95, b)
            fa, fb = f(a), f(b)
        side = np.zeros(load.size)
        for _ in range(60):
            c = np.where(np.abs(fb - fa) > 0, (a * fb - b * fa) / (fb - fa), 0.5 * (a + b))
            c = np.clip(c, np.minimum(a, b), np.maximum(a, b))
            fc = f(c)
            left = fc * fb > 0                     # root between a and c
            a_new = np.where(left, a, c)
            fa_new = np.where(left, fa, fc)
            b_new = np.where(left, c, b)
            fb_new = np.where(left, fc, fb)
            # Illinois: halve the retained end's value when the same side is kept twice
            fa_new = np.where(left & (side == 1), 0.5 * fa_new, fa_new)
            fb_new = np.where(~left & (side == -1), 0.5 * fb_new, fb_new)
            side = np.where(left, 1, -1)
            a, b, fa, fb = a_new, b_new, fa_new, fb_new
            if np.all(np.abs(b - a) < tol) or np.all(np.abs(fc) < 1e-6 * np.maximum(load, 1.0)):
                break
        return c


class ClosedFormBase:
    """Closed-form rigid wheel on Bekker/Janosi soil (cheap stand-in base model).

    Sinkage from Bekker's rigid-wheel formula with D = 2 r (soil damping adds a
    support c_s v z / l, eq. 4.3 averaged), contact arc l = r acos(1 - z/r),
    compaction resistance R_c = b k z^(n+1)/(n+1), shear from the mean of the
    Janosi-Hanamoto law over the arc with one shear vector for combined slip
    (j_x = i l, j_y = l tan a).  ``My = -r Fx_gross``, ``Mz = Fy l / 4``.
    Not the KIMA model: only for tests and fast runs.

    Parameters
    ----------
    tire : Tire, optional
        Uses ``r`` and ``b`` [m].
    soil : Soil, optional
        Bekker, Mohr-Coulomb, Janosi, damping parameters (SI); default
        ``Soil.test_field_seed()``.
    damping : bool
        Run with soil damping.
    density : float
        Soil bulk density [kg/m^3].
    """

    nuisance = tuple(NUISANCE)
    supports_variants = False

    def __init__(self, tire=None, soil=None, damping=False, density=1742.0):
        self.tire = tire or Tire.bridgestone_10_00_20()
        self.soil = soil or Soil.test_field_seed()
        self.damping = bool(damping)
        self.density = float(density)
        self.name = f"closed_form(damping={'on' if self.damping else 'off'})"

    def soil_props(self):
        """Soil and tire constants the candidates use (SI)."""
        return _soil_props(self.tire, self.soil, self.density)

    def evaluate(self, ops, scales=None, cs=None, variant=None):
        """Evaluate at the campaign's operating points; see the module docstring (no variants)."""
        if variant:
            raise KimaValueError("variant", "the closed-form base has no model variants")
        s = _scaled_soil(self.soil, scales)
        damping = self.damping if cs is None else True
        cs = s.cs if cs is None else float(cs)
        r, b = self.tire.r, self.tire.b
        W = np.asarray(ops["load_N"], dtype=float)
        i = np.asarray(ops["slip"], dtype=float)
        t = np.tan(np.radians(ops["slip_angle_deg"]))
        v = np.asarray(ops["speed_mps"], dtype=float)
        k, n = s.kc / b + s.kphi, s.n
        static = lambda z: (3.0 - n) / 3.0 * b * k * math.sqrt(2 * r) * z ** (n + 0.5)  # Bekker
        lo, hi = np.full(W.size, 1e-6), np.full(W.size, 0.9 * r)
        for _ in range(50):                       # bisection in log z: W = static + damping support
            z = np.sqrt(lo * hi)
            l = r * np.arccos(1.0 - z / r)
            sup = static(z) + (cs * v * z / l if damping else 0.0)
            big = sup > W
            hi = np.where(big, z, hi)
            lo = np.where(big, lo, z)
        z = np.sqrt(lo * hi)
        l = r * np.arccos(1.0 - z / r)
        Rc = b * k * z ** (n + 1.0) / (n + 1.0)
        hmax = b * l * s.c + W * math.tan(s.phi)
        jx, jy = i * l / s.Kx, t * l / s.Ky
        je = np.hypot(jx, jy)
        with np.errstate(invalid="ignore", divide="ignore"):
            g = np.where(je > 1e-9, 1.0 - (1.0 - np.exp(-je)) / je, 0.0)
            ux = np.where(je > 1e-9, jx / je, 0.0)
            uy = np.where(je > 1e-9, jy / je, 0.0)
        fxg = hmax * g * ux
        fy = -hmax * g * uy
        return {"Fx_N": fxg - Rc, "Fy_N": fy, "Mz_Nm": 0.25 * fy * l, "My_Nm": -r * fxg,
                "sinkage_m": z, "rut_depth_m": (1.0 - s.kr) * z, "Fz_N": W.copy(), "Rc_N": Rc,
                "contact_length_m": l, "R_m": np.full(W.size, r)}


class Evaluator:
    """Cache of base-model evaluations at one campaign's operating points.

    Every evaluation is keyed by its nuisance scales and damping coefficient,
    so the candidates and folds of one diagnosis share them.

    Parameters
    ----------
    base : base model
        See the module docstring.
    ops : dict
        Operating arrays of the campaign.
    """

    def __init__(self, base, ops):
        self.base = base
        self.ops = ops
        self._cache = {}
        self.calls = 0

    def __call__(self, log_scales=None, cs=None, variant=None):
        """Outputs at nuisance log-scales (dict or None), damping ``cs`` (None: base setting)
        and model ``variant`` (None: the base; see :class:`KimaBase`)."""
        ls = tuple(sorted((k, round(float(v), 12)) for k, v in (log_scales or {}).items() if v != 0.0))
        vkey = None if not variant else repr(sorted((k, sorted(v.items()) if isinstance(v, dict) else v)
                                                    for k, v in variant.items()))
        key = (ls, None if cs is None else round(float(cs), 9), vkey)
        if key not in self._cache:
            self.calls += 1
            scales = {k: math.exp(v) for k, v in ls}
            if variant:
                self._cache[key] = self.base.evaluate(self.ops, scales or None, cs, variant=variant)
            else:
                self._cache[key] = self.base.evaluate(self.ops, scales or None, cs)
        return self._cache[key]

    def linearise(self, names, at=None, step=0.04):
        """Outputs at ``at`` and their central-difference Jacobian in the log-scales ``names``.

        Returns
        -------
        y0 : dict of ndarray
        jac : dict of ndarray (n, len(names))
        """
        at = dict(at or {})
        y0 = self(at)
        jac = {k: np.zeros((self.ops["load_N"].size, len(names))) for k in y0}
        for j, name in enumerate(names):
            up, dn = dict(at), dict(at)
            up[name] = at.get(name, 0.0) + step
            dn[name] = at.get(name, 0.0) - step
            yu, yd = self(up), self(dn)
            for k in y0:
                jac[k][:, j] = (yu[k] - yd[k]) / (2.0 * step)
        return y0, jac
