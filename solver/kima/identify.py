"""Least-squares identification of the soil constants the seed does not give (k_r, c1, c2).

The seed (ch. 4.3, tire Table 4.1, soil Table 4.2, 700 kPa) publishes its KIMA
results only as fits: power laws F[kN] = a x[mm]^n of load against sinkage
(Table 4.3) and Magic Formula coefficients (eq. 4.23) of Fx/Fz against slip
(Table 4.4), Fy/Fz and Mz/Fz against slip angle (Tables 4.5, 4.6).  This module
rebuilds those curves (:func:`seed_targets`), evaluates the model at the same
operating points with the numba-parallel :func:`solver.kima.sweep`, and fits
k_r, c1, c2 with ``scipy.optimize.least_squares`` (bounds, several starts).

Reading of the seed's tables (decided here, documented in ``docs/reproduction.md``):

* Table 4.3: x is the sinkage in mm, F the wheel load in kN; "tire sinkage" is
  deflection + soil sinkage, "soil compaction" the soil sinkage alone.  The
  model side is free rolling (slip 0, 1 m/s) by default
  (:attr:`IdentifyConfig.sinkage_speed`).
* Tables 4.5/4.6: the slip angle x is in **rad**.  With x in degrees the
  published coefficients give curves that change sign between 1 and 3 deg
  (e.g. Table 4.5 rigid 30 kN: Fy/Fz = -0.86 at 1 deg, +0.10 at 2 deg), which no
  lateral-force curve does; in rad they rise smoothly and saturate at
  |D| = 0.84-0.86 (a friction-like limit, tan(phi) = 0.82 for this soil).
* Table 4.6 (Mz/Fz): the seed states no unit.  Read in metres it exceeds the
  geometric bound |Mz/Fy| <= R sin(theta1) of eq. (4.14) by up to a factor 7;
  read in mm it is 25-100 times smaller than the model.  It therefore gets weight 0
  by default (:attr:`IdentifyConfig.w_mz`) and is compared in shape only.

Signs follow docs/design.md §2 (alpha > 0 gives Fy < 0), which is also the sign of
the seed's D < 0 in Tables 4.5/4.6.
"""

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import KimaFileError, KimaValueError
from ..mf.fitting import mf_curve
from ..model import ModelConfig, Soil, Tire
from ..seed_data import DATA_DIR, mf_fits, power_laws

__all__ = ["DATA_DIR", "PRESET_PATH", "IdentifyConfig", "IdentifyResult", "SeedTarget",
           "seed_targets", "model_values", "block_residuals", "residuals", "identify", "write_preset",
           "PARAM_NAMES"]

#: The identified preset written by :func:`write_preset` (read by ``Soil.upland_sandy_loam_identified``).
PRESET_PATH = DATA_DIR / "soil_upland_sandy_loam_identified.toml"
#: Fitted parameters, in the order of the parameter vector.
PARAM_NAMES = ("kr", "c1", "c2")


def _seed_mf(x, D, C, B, E, Sh, Sv):
    """A seed fit, eq. (4.23), on the array ``x`` (slip [-] or slip angle [rad]): :func:`solver.mf.mf_curve`."""
    return mf_curve(np.asarray(x, dtype=float), D, C, B, E, Sh=Sh, Sv=Sv)  # eq. (4.23)


@dataclass(frozen=True)
class SeedTarget:
    """One block of target values rebuilt from a seed fit.

    Attributes
    ----------
    name : str
        ``"sinkage_total"``, ``"sinkage_soil"``, ``"fx"``, ``"fy"`` or ``"mz"``.
    mode : str
        ``"rigid"`` or ``"deformable"``.
    table : str
        Seed table (e.g. ``"4.4"``).
    loads : ndarray
        Wheel loads [N].
    slips : ndarray
        Longitudinal slips [-].
    slip_angles : ndarray
        Slip angles [rad].
    x : ndarray
        The curve's independent variable in SI (load [N], slip [-] or slip angle [rad]).
    y : ndarray
        Seed values in SI: sinkage [m], Fx/Fz and Fy/Fz [-], Mz/Fz [seed unit, see module doc].
    label : str
        Short label for tables and plots.
    """

    name: str
    mode: str
    table: str
    loads: np.ndarray
    slips: np.ndarray
    slip_angles: np.ndarray
    x: np.ndarray
    y: np.ndarray
    label: str


@dataclass(frozen=True)
class IdentifyConfig:
    """Targets, weights and solver options of the identification.

    Parameters
    ----------
    sinkage_loads : tuple of float
        Wheel loads [N] of the Table 4.3 targets.
    force_loads : tuple of float
        Wheel loads [N] of the Table 4.4-4.6 targets (the seed's 20 and 30 kN).
    slips : tuple of float
        Slips [-] of the Table 4.4 targets (the seed's -0.8 ... 0.8).
    slip_angles_deg : tuple of float
        Slip angles [deg] of the Table 4.5/4.6 targets (1-20 deg).
    speed : float
        Travel speed [m/s] of the rolling model points.
    sinkage_speed : float
        Speed [m/s] of the sinkage points (0: standing wheel, static contact).
    w_sinkage, w_fx, w_fy, w_mz, w_order : float
        Group weights.  Each group's blocks share its weight equally and each
        block's points share the block's weight equally; sinkage residuals are
        relative (model/seed - 1), force residuals absolute in Fx/Fz, Fy/Fz [-],
        Mz/Fz residuals in the seed's unit after scaling the seed curve to the
        model's value at the largest slip angle (shape only).  ``w_order``
        weighs a one-sided (hinge) penalty that makes the rolling sinkage grow
        with slip from braking to driving, the seed's finding of ch. 4.3.3
        (Fig. 4.11); a decrease of 0.2 % of the sinkage between neighbouring
        slips gives a residual of 1 before weighting, an increase gives 0.
    order_loads : tuple of float
        Wheel loads [N] of the sinkage-order points (at ``slips``).
    bounds : dict
        Lower/upper bounds per fitted parameter.
    starts : tuple of tuple
        Start points (kr, c1, c2); the Soil's own values are always tried too.
    model_config : ModelConfig
        Numerical options of the model (``mode`` is set per block).
    """

    sinkage_loads: tuple = (10e3, 15e3, 20e3, 25e3, 30e3, 35e3, 40e3)
    force_loads: tuple = (20e3, 30e3)
    slips: tuple = tuple(np.round(np.linspace(-0.8, 0.8, 17), 10))
    slip_angles_deg: tuple = (1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 8.0, 10.0, 12.0, 14.0, 16.0, 18.0, 20.0)
    speed: float = 1.0
    sinkage_speed: float = 1.0
    w_sinkage: float = 1.0
    w_fx: float = 1.0
    w_fy: float = 1.0
    w_mz: float = 0.0
    w_order: float = 1.0
    order_loads: tuple = (20e3, 30e3)
    bounds: dict = field(default_factory=lambda: {"kr": (0.0, 1.0), "c1": (0.0, 0.9),
                                                  "c2": (-0.9, 0.9)})
    starts: tuple = ((0.3, 0.2, 0.2), (0.5, 0.3, 0.3), (0.9, 0.2, 0.4), (0.05, 0.6, 0.0),
                     (0.3, 0.1, -0.2), (0.7, 0.5, 0.6))
    model_config: ModelConfig = field(default_factory=ModelConfig)

    def __post_init__(self):
        for name in ("w_sinkage", "w_fx", "w_fy", "w_mz", "w_order"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise KimaValueError(name, f"must be finite and >= 0, got {v}")
        if self.w_sinkage + self.w_fx + self.w_fy + self.w_mz + self.w_order <= 0.0:
            raise KimaValueError("w_sinkage", "at least one weight must be > 0")
        for name in ("speed", "sinkage_speed"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise KimaValueError(name, f"must be finite and >= 0 m/s, got {v}")
        for p in PARAM_NAMES:
            if p not in self.bounds:
                raise KimaValueError("bounds", f"missing bounds for {p!r}")
            lo, hi = self.bounds[p]
            if not lo < hi:
                raise KimaValueError("bounds", f"{p}: lower {lo} must be < upper {hi}")
        if any(abs(a) >= 90.0 for a in self.slip_angles_deg):
            raise KimaValueError("slip_angles_deg", "|slip angle| must be < 90 deg")
        if any(abs(s) > 1.0 for s in self.slips):
            raise KimaValueError("slips", "slips must be in [-1, 1]")


def seed_targets(config=None, data_dir=None):
    """Rebuild the seed's Table 4.3-4.6 results from their published fits.

    Parameters
    ----------
    config : IdentifyConfig, optional
        Operating points (loads [N], slips [-], slip angles [deg]).
    data_dir : path, optional
        Folder with ``sinkage_power_laws.csv`` and ``mf_coefficients.csv``
        (default: the package's ``solver/data``).

    Returns
    -------
    list of SeedTarget
        Sinkage blocks (rigid total, deformable total, deformable soil), then
        fx, fy, mz blocks per mode and load, then the sinkage-order blocks
        (name ``"order"``, y = 0: a qualitative target, see :class:`IdentifyConfig`).
    """
    config = config or IdentifyConfig()
    data_dir = Path(data_dir) if data_dir else DATA_DIR
    p_pl = data_dir / "sinkage_power_laws.csv"
    p_mf = data_dir / "mf_coefficients.csv"
    # the seed's tables, read (and checked) by solver.seed_data; the laws in their own units
    laws = {(w.tire, w.x): (w.a, w.n) for w in power_laws(p_pl) if w.source == "analytical_table_4.3"}
    mfs = {(f.quantity, f.tire, round(float(f.load_kN))): (f.D, f.C, f.B, f.E, f.Sh, f.Sv)
           for f in mf_fits(p_mf) if f.source.startswith("analytical_table_4.")}
    out = []
    loads = np.asarray(config.sinkage_loads, dtype=float)
    zeros = np.zeros_like(loads)
    for mode, x, name in (("rigid", "tire_sinkage", "sinkage_total"),
                          ("deformable", "tire_sinkage", "sinkage_total"),
                          ("deformable", "soil_sinkage", "sinkage_soil")):
        if (mode, x) not in laws:
            raise KimaFileError(f"{p_pl}: no analytical_table_4.3 row for tire={mode}, x={x}")
        a, n = laws[(mode, x)]
        z_mm = (loads / 1e3 / a) ** (1.0 / n)  # Table 4.3: F[kN] = a z[mm]^n, inverted
        out.append(SeedTarget(name, mode, "4.3", loads, zeros, zeros, loads, z_mm * 1e-3,
                              f"T4.3 {name.split('_')[1]} {mode}"))
    slips = np.asarray(config.slips, dtype=float)
    alphas = np.radians(np.asarray(config.slip_angles_deg, dtype=float))
    for q, table in (("fx", "4.4"), ("fy", "4.5"), ("fz", "4.6")):
        for mode in ("rigid", "deformable"):
            for load in config.force_loads:
                key = (q, mode, round(load / 1e3))
                if key not in mfs:
                    raise KimaFileError(f"{p_mf}: no analytical_table_{table} row for {q} {mode} "
                                        f"{load / 1e3:g} kN")
                c = mfs[key]
                if q == "fx":
                    x = slips
                    s, a = slips, np.zeros_like(slips)
                else:
                    x = alphas
                    s, a = np.zeros_like(alphas), alphas
                name = "mz" if q == "fz" else q
                out.append(SeedTarget(name, mode, table, np.full(x.shape, float(load)), s, a, x,
                                      _seed_mf(x, *c), f"T{table} {name} {mode} {load / 1e3:g} kN"))
    for mode in ("rigid", "deformable"):
        for load in config.order_loads:
            out.append(SeedTarget("order", mode, "fig. 4.11", np.full(slips.shape, float(load)), slips,
                                  np.zeros_like(slips), slips, np.zeros_like(slips),
                                  f"F4.11 sinkage order {mode} {load / 1e3:g} kN"))
    return out


def model_values(tire, soil, targets, config=None):
    """Model values at the targets' operating points (one numba sweep per mode).

    Parameters
    ----------
    tire : Tire
        Tire (SI).
    soil : Soil
        Soil (SI).
    targets : list of SeedTarget
        From :func:`seed_targets`.
    config : IdentifyConfig, optional
        Speeds and model options.

    Returns
    -------
    list of ndarray
        Per target, the model's value in the target's unit (sinkage [m],
        Fx/Fz, Fy/Fz [-], Mz/Fz [m]).
    """
    from .api import sweep

    config = config or IdentifyConfig()
    res = [None] * len(targets)
    for mode in ("rigid", "deformable"):
        idx = [j for j, t in enumerate(targets) if t.mode == mode]
        if not idx:
            continue
        L = np.concatenate([targets[j].loads for j in idx])
        S = np.concatenate([targets[j].slips for j in idx])
        A = np.concatenate([targets[j].slip_angles for j in idx])
        V = np.concatenate([np.full(targets[j].loads.shape,
                                    config.sinkage_speed if targets[j].name.startswith("sinkage")
                                    else config.speed) for j in idx])
        r = sweep(tire, soil, L, S, A, V, mode=mode, config=config.model_config)
        fz = np.where(r.Fz > 0.0, r.Fz, np.nan)
        k0 = 0
        for j in idx:
            t = targets[j]
            sl = slice(k0, k0 + t.x.size)
            k0 += t.x.size
            if t.name == "sinkage_total":
                res[j] = r.sinkage[sl] + r.deflection[sl]
            elif t.name in ("sinkage_soil", "order"):
                res[j] = r.sinkage[sl].copy()
            elif t.name == "fx":
                res[j] = r.Fx[sl] / fz[sl]
            elif t.name == "fy":
                res[j] = r.Fy[sl] / fz[sl]
            else:
                res[j] = r.Mz[sl] / fz[sl]
    return res


def _group(name):
    return "sinkage" if name.startswith("sinkage") else name


def block_residuals(targets, values, config=None):
    """Weighted residual vector per target block (see :class:`IdentifyConfig`).

    Returns
    -------
    list of ndarray
        Weighted residuals per block (empty for zero weight).
    """
    config = config or IdentifyConfig()
    weights = {"sinkage": config.w_sinkage, "fx": config.w_fx, "fy": config.w_fy, "mz": config.w_mz,
               "order": config.w_order}
    nblocks = {}
    for t in targets:
        nblocks[_group(t.name)] = nblocks.get(_group(t.name), 0) + 1
    out = []
    for t, v in zip(targets, values):
        g = _group(t.name)
        w = weights[g]
        if w <= 0.0:
            out.append(np.zeros(0))
            continue
        if g == "sinkage":
            e = v / t.y - 1.0
        elif g == "order":
            dz = np.diff(v) / np.mean(v)
            e = np.maximum(0.0, -dz) / 0.002  # one-sided: sinkage must grow with slip
        elif g == "mz":
            scale = v[-1] / t.y[-1] if t.y[-1] != 0 else 1.0
            e = (v - scale * t.y) / max(abs(v[-1]), 1e-9)
        else:
            e = v - t.y
        e = np.where(np.isfinite(e), e, 10.0)  # a failed point is a large, finite residual
        out.append(math.sqrt(w / nblocks[g] / e.size) * e)
    return out


def residuals(theta, tire, soil, targets, config=None):
    """Weighted residual vector at parameters ``theta`` = (kr, c1, c2) [-].

    Parameters
    ----------
    theta : array_like
        (kr, c1, c2) [-].
    tire, soil : Tire, Soil
        Base model; ``theta`` replaces the soil's kr, c1, c2.
    targets : list of SeedTarget
        Seed targets.
    config : IdentifyConfig, optional
        Weights and options.

    Returns
    -------
    ndarray
        Concatenated weighted residuals; 0.5 * sum(r**2) is the cost.
    """
    s = soil.replace(**dict(zip(PARAM_NAMES, (float(v) for v in theta))))
    vals = model_values(tire, s, targets, config)
    return np.concatenate(block_residuals(targets, vals, config))


@dataclass
class IdentifyResult:
    """Outcome of :func:`identify`.

    Attributes
    ----------
    soil : Soil
        The identified soil (Table 4.2 with the fitted kr, c1, c2).
    params : dict
        Fitted kr, c1, c2 [-].
    cost, cost_default : float
        0.5 * sum of squared weighted residuals at the fit and at the base soil.
    starts : list of dict
        Per start: ``x0``, ``x``, ``cost``, ``nfev``, ``status``.
    blocks : list of dict
        Per target block: label, rms error before (base soil) and after, max error.
    config : IdentifyConfig
        Options used.
    at_bound : list of str
        Fitted parameters that ended on a bound (snapped to it).
    """

    soil: Soil
    params: dict
    cost: float
    cost_default: float
    starts: list
    blocks: list
    config: IdentifyConfig
    at_bound: list = field(default_factory=list)

    def as_dict(self):
        """JSON-serialisable summary."""
        return {"params": self.params, "cost": self.cost, "cost_default": self.cost_default,
                "at_bound": self.at_bound, "starts": self.starts, "blocks": self.blocks}


def _block_table(targets, v0, v1):
    rows = []
    for t, a, b in zip(targets, v0, v1):
        if t.name == "order":
            rows.append({"label": t.label, "name": t.name, "mode": t.mode, "table": t.table,
                         "unit": "largest sinkage decrease between neighbouring slips [m]",
                         "rms_default": float(max(0.0, -np.diff(a).min())),
                         "rms_identified": float(max(0.0, -np.diff(b).min())),
                         "max_abs_identified": float(max(0.0, -np.diff(b).min()))})
            continue
        if t.name.startswith("sinkage"):
            e0, e1 = a / t.y - 1.0, b / t.y - 1.0
            unit = "relative"
        else:
            e0, e1 = a - t.y, b - t.y
            unit = "[-]" if t.name != "mz" else "m vs seed unit"
        rows.append({"label": t.label, "name": t.name, "mode": t.mode, "table": t.table,
                     "unit": unit, "rms_default": float(np.sqrt(np.nanmean(e0 ** 2))),
                     "rms_identified": float(np.sqrt(np.nanmean(e1 ** 2))),
                     "max_abs_identified": float(np.nanmax(np.abs(e1)))})
    return rows


def identify(tire=None, soil=None, config=None, progress=True):
    """Fit kr, c1, c2 to the seed's Table 4.3-4.6 results by bounded least squares.

    Parameters
    ----------
    tire : Tire, optional
        Default seed Table 4.1 tire (700 kPa).
    soil : Soil, optional
        Default seed Table 4.2 soil; its kr, c1, c2 are the first start.
    config : IdentifyConfig, optional
        Targets, weights, bounds and starts.
    progress : bool
        Show a tqdm bar over the starts.

    Returns
    -------
    IdentifyResult
    """
    from scipy.optimize import least_squares

    tire = tire or Tire.bridgestone_10_00_20()
    soil = soil or Soil.upland_sandy_loam()
    config = config or IdentifyConfig()
    targets = seed_targets(config)
    lo = np.array([config.bounds[p][0] for p in PARAM_NAMES], dtype=float)
    hi = np.array([config.bounds[p][1] for p in PARAM_NAMES], dtype=float)
    x_def = np.array([getattr(soil, p) for p in PARAM_NAMES], dtype=float)
    r_def = residuals(x_def, tire, soil, targets, config)
    cost_def = 0.5 * float(r_def @ r_def)
    starts = [x_def] + [np.asarray(s, dtype=float) for s in config.starts]
    it = starts
    if progress:
        from tqdm import tqdm
        it = tqdm(starts, desc="identify kr,c1,c2", unit="start", leave=False)
    runs = []
    best = None
    for x0 in it:
        x0 = np.clip(x0, lo + 1e-6 * (hi - lo), hi - 1e-6 * (hi - lo))
        sol = least_squares(residuals, x0, bounds=(lo, hi), args=(tire, soil, targets, config),
                            method="trf", diff_step=1e-4, x_scale=np.array([0.3, 0.3, 0.3]),
                            xtol=1e-10, ftol=1e-12, gtol=1e-10, max_nfev=400)
        runs.append({"x0": x0.tolist(), "x": sol.x.tolist(), "cost": float(sol.cost),
                     "nfev": int(sol.nfev), "status": int(sol.status)})
        if best is None or sol.cost < best.cost:
            best = sol
    xb = best.x.copy()
    tol = 1e-7 * (hi - lo)
    at_bound = [p for p, v, a, b, t in zip(PARAM_NAMES, xb, lo, hi, tol) if v - a < t or b - v < t]
    xb = np.where(xb - lo < tol, lo, np.where(hi - xb < tol, hi, xb))  # snap to an active bound
    params = {p: float(v) for p, v in zip(PARAM_NAMES, xb)}
    r_best = residuals(xb, tire, soil, targets, config)
    fitted = soil.replace(**params, name="upland_sandy_loam_identified")
    v0 = model_values(tire, soil, targets, config)
    v1 = model_values(tire, fitted, targets, config)
    return IdentifyResult(fitted, params, 0.5 * float(r_best @ r_best), cost_def, runs,
                          _block_table(targets, v0, v1), config, at_bound)


def write_preset(result, path=None):
    """Write the identified soil as a TOML property file (``[soil]``, SI keys, ``source`` line).

    Parameters
    ----------
    result : IdentifyResult
        From :func:`identify`.
    path : path, optional
        Default :data:`PRESET_PATH` (``solver/data/soil_upland_sandy_loam_identified.toml``).

    Returns
    -------
    Path
        The file written.
    """
    import dataclasses

    import tomli_w

    path = Path(path) if path else PRESET_PATH
    d = dataclasses.asdict(result.soil)
    d["name"] = "upland_sandy_loam_identified"
    c = result.config
    d["source"] = ("kima model identify: seed Table 4.2 soil with kr, c1, c2 fitted by least squares "
                   "to seed Tables 4.3-4.6 (rebuilt from their power-law and MF fits), tire Table 4.1, "
                   "700 kPa")
    d["notes"] = (f"weights sinkage={c.w_sinkage:g} fx={c.w_fx:g} fy={c.w_fy:g} mz={c.w_mz:g} "
                  f"sinkage-slip order={c.w_order:g}; "
                  f"cost {result.cost:.6g} (Table 4.2 defaults kr/c1/c2: {result.cost_default:.6g}); "
                  f"speed {c.speed:g} m/s, sinkage speed {c.sinkage_speed:g} m/s, "
                  f"n_quad {c.model_config.n_quad}, braking {c.model_config.braking}; "
                  "ku is not identified (no effect in steady single-pass rolling)"
                  + (f"; on a bound: {', '.join(result.at_bound)}" if result.at_bound else ""))
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "wb") as fh:
        tomli_w.dump({"soil": d}, fh)
    return path
