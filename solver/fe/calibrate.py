"""Virtual bevameter, shear box and repetitive loading: the FE soil -> the KIMA ``Soil``.

The seed's ch. 7 converts its FE soil into the analytical soil by simulating
the two bevameter tests and fitting eqs. 7.1 and 7.2 (Tables 7.1, 7.2). This
module does the same, as sweeps of independent FE runs (:mod:`solver.fe.sweep`,
one Dask task per run, cached) fitted with :mod:`solver.fe.fit`:

- pressure-sinkage (seed ch. 7.1): a 1 m x 1 m x 0.5 m soil block, rigid
  plates 280 mm long, eight widths 60-200 mm, 20 mm sinkage, three sinking
  speeds (the rate term c_s of eq. 7.1); the deep variant to 100 mm with plates
  up to the tire width 0.28 m;
- shear box (seed ch. 7.2): normal pressures 100-200 kPa, 80 mm travel;
- repetitive loading (Wong): a plate loaded, unloaded and reloaded at several
  depths and plate speeds, fitted to eq. 2.14 (k_u) and to the KIMA reload damping
  c_h (docs/model.md "Soil hysteresis") from the energy lost per loop;

and writes a :class:`solver.model.Soil` property file with ``source``
provenance (:func:`calibrate`; command ``kima fe calibrate``), a report
(``report.md``, ``report.json``) and a PNG of every curve with its fit.

Runners. ``runner="fe"`` runs the explicit FE engine (the set-ups of
:mod:`solver.fe.virtual_tests`: :func:`solver.fe.plate.plate_sinkage` and a plane-strain
shear box). ``runner="analytic"``
replaces every virtual test by the KIMA soil laws of a given ``Soil`` (eqs.
7.1, 7.2, 2.14): a self-check of the whole pipeline (its fits must return the
soil it was given), not a calibration; its output says so in ``source``.

All quantities SI (m, s, Pa, N).
"""

import dataclasses
import hashlib
import json
import math
import os
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._io import DATA_DIR
from ..errors import KimaError, KimaFileError, KimaModeError, KimaValueError
from ..model import Soil
from . import fit as F
from . import virtual_tests as VT
from .soilfile import FE_SOIL_FILES
from .sweep import atomic_write, code_version, connect, run_sweep

__all__ = ["Plan", "PLANS", "SHIPPED_SOILS_FE", "calibrate", "plan_cases", "load_soil_input", "fit_cycles", "mesh_study", "mesh_report",
           "round_trip", "round_trip_curves", "mesh_check", "SEED_WIDTHS", "SEED_PRESSURES", "PLATE_LENGTH", "DEFAULT_SOIL_FE"]

#: Plate widths of the seed's virtual pressure-sinkage tests [m] (ch. 7.1).
SEED_WIDTHS = (0.06, 0.08, 0.10, 0.12, 0.14, 0.16, 0.18, 0.20)
#: Normal pressures of the seed's virtual shear-box tests [Pa] (ch. 7.2).
SEED_PRESSURES = (100e3, 120e3, 140e3, 160e3, 180e3, 200e3)
#: Plate length [m] (ch. 7.1).
PLATE_LENGTH = 0.28
#: Default FE soil: the test-field soil (seed Table 6.6) shipped by the FE material module.
DEFAULT_SOIL_FE = DATA_DIR / "fe" / "test_field_soil.toml"
#: Shipped FE soils by name (``--soil-fe test_field``, ``test_field_mc`` or ``chapter5``).
SHIPPED_SOILS_FE = {k: DATA_DIR / "fe" / v for k, v in FE_SOIL_FILES.items()}


@dataclass(frozen=True)
class Plan:
    """What a calibration runs (SI).

    Parameters
    ----------
    name : str
        Label (``default``, ``quick``, ``tiny``).
    widths : tuple of float
        Plate widths of the pressure-sinkage test [m].
    speeds : tuple of float
        Constant sinking speeds [m/s] (>= 2 to separate c_s); the first is the main one.
    rate_widths : tuple of float
        Widths run at every speed; the other widths run at ``speeds[0]`` only. Empty
        (default): every width at every speed.
    sinkage : float
        Final sinkage [m].
    deep_widths, deep_sinkage, deep_speed
        Deep variant: widths [m], final sinkage [m], speed [m/s].
    shear_pressures : tuple of float
        Shear-box normal pressures [Pa].
    shear_travel, shear_speed : float
        Shear travel [m] and speed [m/s].
    cycle_width : float
        Plate width of the repetitive loading [m].
    cycle_depths : tuple of float
        Depths z_A where each unloading begins [m], increasing.
    cycle_backoff : float
        Each unloading lifts the plate by this fraction of z_A (past the
        elastic rebound, so the plate leaves the soil) [-].
    cycle_speeds : tuple of float
        Plate speeds of the cycles [m/s], one run each (>= 2 show whether the loop loss
        depends on the rate, which the c_h law assumes).
    h_fine, h_coarse : float
        Element sizes under the plate and far away [m].
    block : tuple of float
        Soil block length, width, depth [m].
    samples : int
        Points kept per curve.
    check_h_fine : float
        Element size under the plate of the Richardson check [m] (0: none): every width's
        main-speed run (and every deep run) again on this coarser mesh; the pair gives the
        extrapolated pressures and the discretisation error of the fine mesh
        (:func:`richardson_pair`) at the assumed ``check_order``.
    check_order : float
        Convergence order assumed for the pair (the 3-D plate's observed order with the plate
        edges between node rows, docs/fe.md "Plate edge").
    deep_h_fine, deep_h_coarse : float
        Element sizes of the deep runs [m] (0: ``h_fine``, ``h_coarse``).
    flow : str
        Flow rule of the MDPC soil in the runs: ``"file"`` (default: as the FE soil file says;
        the shipped test-field soil uses the capped-dilatancy rule), ``"associated"``,
        ``"dilatancy"`` or ``"abaqus"``. Abaqus' non-associated potential dissipates
        negatively at low pressure (docs/fe_materials.md) and makes the plate runs of the
        test-field soil blow up at the plate edge (docs/fe_calibration.md).
    """

    name: str
    widths: tuple
    speeds: tuple
    sinkage: float
    deep_widths: tuple
    deep_sinkage: float
    deep_speed: float
    shear_pressures: tuple
    shear_travel: float
    shear_speed: float
    cycle_width: float
    cycle_depths: tuple
    cycle_backoff: float
    cycle_speeds: tuple
    h_fine: float
    h_coarse: float
    block: tuple = (1.0, 1.0, 0.5)
    plate_length: float = PLATE_LENGTH
    samples: int = 60
    flow: str = "file"
    rate_widths: tuple = ()
    check_h_fine: float = 0.0
    check_order: float = 1.0
    deep_h_fine: float = 0.0
    deep_h_coarse: float = 0.0

    def __post_init__(self):
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            vals = v if isinstance(v, tuple) else (v,)
            if f.name in ("name", "flow") or (f.name == "rate_widths" and not v):
                continue
            if f.name in OPTIONAL_SIZES and v == 0.0:
                continue
            for x in vals:
                if not (isinstance(x, (int, float)) and math.isfinite(x) and x > 0):
                    raise KimaValueError(f"plan.{f.name}", f"must be positive and finite, got {v!r}")
        if len(self.widths) < 2:
            raise KimaValueError("plan.widths", "needs >= 2 plate widths (k_c and k_phi)")
        if len(self.shear_pressures) < 2:
            raise KimaValueError("plan.shear_pressures", "needs >= 2 normal pressures (c and phi)")
        if list(self.cycle_depths) != sorted(self.cycle_depths):
            raise KimaValueError("plan.cycle_depths", "must increase")
        if not self.cycle_backoff < 1.0:
            raise KimaValueError("plan.cycle_backoff", "must be < 1")
        if self.flow not in ("associated", "abaqus", "dilatancy", "file"):
            raise KimaValueError("plan.flow", f"must be file, associated, dilatancy or abaqus, got {self.flow!r}")
        if self.check_h_fine and not self.check_h_fine > self.h_fine:
            raise KimaValueError("plan.check_h_fine", f"must be coarser than h_fine = {self.h_fine} m, got "
                                 f"{self.check_h_fine}")
        if bool(self.deep_h_fine) != bool(self.deep_h_coarse):
            raise KimaValueError("plan.deep_h_fine", "give deep_h_fine and deep_h_coarse together (or neither)")
        if not set(self.rate_widths) <= set(self.widths):
            raise KimaValueError("plan.rate_widths", f"{self.rate_widths} are not all in widths {self.widths}")

    def mesh(self, group="bevameter"):
        """The mesh of a run group: ``{"h_fine", "h_coarse", "block", "flow"}`` [m]."""
        hf, hc = self.h_fine, self.h_coarse
        if group in ("deep", "deep_check") and self.deep_h_fine:
            hf, hc = self.deep_h_fine, self.deep_h_coarse
        if group.endswith("_check"):
            hf = hf * self.check_h_fine / self.h_fine
            hc = max(hc, hf)
        return {"h_fine": hf, "h_coarse": hc, "block": list(self.block), "flow": self.flow}

    def cycle_program(self):
        """Target depths of the repetitive loading: down to z_A, up by backoff z_A, ..., back to the last z_A [m]."""
        prog = []
        for za in self.cycle_depths:
            prog += [za, za * (1.0 - self.cycle_backoff)]
        return prog + [self.cycle_depths[-1]]  # the last reloading back to z_A closes the last loop


#: Plan fields for which 0 means "none" or "as the main mesh".
OPTIONAL_SIZES = ("check_h_fine", "deep_h_fine", "deep_h_coarse")

PLANS = {
    # the seed's set-up (ch. 7.1/7.2) on a pair of meshes, 14 mm and 28 mm under the plate (plate edges
    # between node rows, graded to 80 mm), each plate curve extrapolated to h = 0 at the order the plate
    # study measured on this pair range (docs/fe.md "Plate edge between node rows"); the rate term from a
    # factor-4 speed spread at the narrowest and the widest plate; the deep variant on 20 mm checked from
    # 40 mm; three cycles at two speeds. <= 1 hour on 2 local workers (docs/fe_calibration.md "Benchmark")
    "default": Plan("default", widths=SEED_WIDTHS, speeds=(0.2, 0.4, 0.8), rate_widths=(0.06, 0.2), sinkage=0.02,
                    deep_widths=(0.1, 0.2, 0.28), deep_sinkage=0.1, deep_speed=0.2,
                    shear_pressures=SEED_PRESSURES, shear_travel=0.08, shear_speed=0.2,
                    cycle_width=0.1, cycle_depths=(0.01, 0.02), cycle_backoff=0.3, cycle_speeds=(0.2, 0.4),
                    h_fine=0.014, h_coarse=0.08, check_h_fine=0.028, check_order=0.85,
                    deep_h_fine=0.02, deep_h_coarse=0.08),
    # coarse mesh, few runs: a first look (and CI of the FE path) in <= 3 min on 2 free cores.
    # Three widths at the main speed, the middle one also at half the speed (c_s), two shear
    # pressures, one two-cycle run (k_u, c_h: no rate check, one cycle speed)
    "quick": Plan("quick", widths=(0.06, 0.13, 0.2), speeds=(0.2, 0.1), rate_widths=(0.13,), sinkage=0.02,
                  deep_widths=(0.1, 0.28), deep_sinkage=0.1, deep_speed=0.2,
                  shear_pressures=(100e3, 200e3), shear_travel=0.04, shear_speed=0.2,
                  cycle_width=0.1, cycle_depths=(0.01, 0.02), cycle_backoff=0.3, cycle_speeds=(0.2,),
                  h_fine=0.02, h_coarse=0.08, samples=30),
    # the smallest thing that still identifies every parameter (tests)
    "tiny": Plan("tiny", widths=(0.06, 0.2), speeds=(0.1, 0.2), sinkage=0.02,
                 deep_widths=(0.1, 0.28), deep_sinkage=0.1, deep_speed=0.2,
                 shear_pressures=(100e3, 200e3), shear_travel=0.08, shear_speed=0.2,
                 cycle_width=0.1, cycle_depths=(0.01, 0.02), cycle_backoff=0.3, cycle_speeds=(0.1, 0.2),
                 h_fine=0.04, h_coarse=0.1, block=(0.6, 0.6, 0.3), samples=20),
}
# the default on 10 / 20 mm (about 3x its CPU: a cluster, or a quiet machine with time)
PLANS["fine"] = dataclasses.replace(PLANS["default"], name="fine", h_fine=0.01, check_h_fine=0.02)


# ---------------------------------------------------------------------------------------------
# inputs


def load_soil_input(path, runner="fe"):
    """Read and validate the soil input of a calibration; return ``(name, text, digest)``.

    Parameters
    ----------
    path : str or Path
        FE soil property file (``runner="fe"``, :func:`solver.fe.soilfile.load_fe_soil`;
        ``"test_field"`` or ``"chapter5"`` for the shipped ones) or a KIMA ``Soil`` file
        (``runner="analytic"``).
    runner : str
        ``"fe"`` or ``"analytic"``.

    Raises
    ------
    KimaFileError, KimaValueError
        Missing or malformed file (naming it and the field), before any run starts.
    """
    if runner == "fe" and str(path) in SHIPPED_SOILS_FE:
        path = SHIPPED_SOILS_FE[str(path)]
    path = Path(path)
    if not path.is_file():
        raise KimaFileError(f"{path}: soil file not found")
    text = path.read_text()
    if runner == "fe":
        VT._soilfile().load_fe_soil(path)  # refuses a broken file naming the field
    elif runner == "analytic":
        Soil.from_toml(path)
    else:
        raise KimaValueError("runner", f"must be 'fe' or 'analytic', got {runner!r}")
    return path.stem, text, hashlib.sha256(text.encode()).hexdigest()


def plan_cases(plan, soil_text, runner="fe", deep=False):
    """The runs of a calibration, as sweep cases (dicts of JSON-able inputs).

    Parameters
    ----------
    plan : Plan
        What to run.
    soil_text : str
        Content of the soil file (its content, not its path, enters the cache key).
    runner : str
        ``"fe"`` or ``"analytic"``.
    deep : bool
        Add the deep pressure-sinkage runs.

    Returns
    -------
    list of dict
    """
    mesh = plan.mesh("bevameter")
    base = {"runner": runner, "soil": soil_text, "mesh": mesh, "samples": plan.samples}
    cases = []
    for b in plan.widths:
        for v in (plan.speeds if not plan.rate_widths or b in plan.rate_widths else plan.speeds[:1]):
            cases.append(dict(base, test="plate", group="bevameter", b=b, L=plan.plate_length, v=v,
                              program=[plan.sinkage]))
    if deep:
        for b in plan.deep_widths:
            cases.append(dict(base, mesh=plan.mesh("deep"), test="plate", group="deep", b=b, L=plan.plate_length,
                              v=plan.deep_speed, program=[plan.deep_sinkage]))
    for s in plan.shear_pressures:
        cases.append(dict(base, test="shear", group="shear", sigma=s, travel=plan.shear_travel, v=plan.shear_speed))
    for v in plan.cycle_speeds:
        cases.append(dict(base, samples=3 * plan.samples, test="plate", group="cycles", b=plan.cycle_width,
                          L=plan.plate_length, v=v, program=plan.cycle_program()))
    if plan.check_h_fine and runner == "fe":   # the Richardson check: the coarser mesh of the pair
        for b in plan.widths:
            cases.append(dict(base, mesh=plan.mesh("bevameter_check"), test="plate", group="bevameter_check", b=b,
                              L=plan.plate_length, v=plan.speeds[0], program=[plan.sinkage]))
        if deep:
            for b in plan.deep_widths:
                cases.append(dict(base, mesh=plan.mesh("deep_check"), test="plate", group="deep_check", b=b,
                                  L=plan.plate_length, v=plan.deep_speed, program=[plan.deep_sinkage]))
    return cases


# ---------------------------------------------------------------------------------------------
# post-processing


#: A plate sample enters eq. 7.1 only at the run's full speed: the final deceleration (the
#: plate stopping at the target depth) unloads the soil dynamically, which no term of eq. 7.1 is.
FULL_SPEED = 0.98


def _loading(case, res):
    """Mask of a plate run's first-loading samples at full speed (z > 0, not the final stopping ramp)."""
    zz, ph = np.asarray(res["z"], float), np.asarray(res["phase"])
    keep = (ph == 0) & (zz > 0)
    if "vn" in res:
        vn = np.asarray(res["vn"], float)
        idx = np.flatnonzero(ph == 0)
        if idx.size:
            after = np.cumsum((np.abs(vn[idx]) >= FULL_SPEED * case["v"])[::-1])[::-1] == 0
            keep[idx[after]] = False
    return keep


def _plate_points(recs, group, phase0_only=True):
    b, z, v, p = [], [], [], []
    for case, res in recs:
        if case.get("group") != group or res is None:
            continue
        zz, pp = (np.asarray(res[k], float) for k in ("z", "p"))
        keep = _loading(case, res) if phase0_only else np.ones(zz.size, bool)
        b += [case["b"]] * int(keep.sum())
        v += [case["v"]] * int(keep.sum())
        z += list(zz[keep])
        p += list(pp[keep])
    return (np.array(a, float) for a in (b, z, v, p))


def _cycle_points(res, floor=0.02):
    """Unloading/reloading points and loops of one cycles run.

    Returns ``((zA, pA, z, p, vn), loops)``: the points with p > floor p_A and z < z_A (for
    eq. 2.14), and per unloading leg a loop: its closed sinkage path from z_A up and back down
    to z_A (``z``, ``p``, ``vn`` the plate's sinking speed), the loop energy ``W`` = sum p dz
    [J/m^2] (:func:`solver.fe.fit.loop_energy`), the work of unloading and reloading, and the
    rebound depth where the unloading pressure reaches zero.
    """
    z, p, ph = (np.asarray(res[k], float) for k in ("z", "p", "phase"))
    vn_all = np.asarray(res["vn"], float) if "vn" in res else np.zeros_like(z)
    out = ([], [], [], [], [])
    loops = []
    for k in range(1, int(ph.max()) + 1, 2):  # unloading legs 1, 3, 5, ...
        prev = ph == k - 1
        iA = int(np.argmax(np.where(prev, z, -np.inf)))
        zA, pA = float(z[iA]), float(p[iA])
        unl = ph == k
        rel = (ph == k + 1) & (z < zA)
        sel = (unl | rel) & (p > floor * pA) & (z < zA)
        for lst, val in zip(out, (np.full(sel.sum(), zA), np.full(sel.sum(), pA), z[sel], p[sel], vn_all[sel])):
            lst.extend(val)
        # the closed path: turning point, unloading leg, reloading leg while below z_A, back to the
        # turning point (a closed polygon: its sum p dz is the loop's area)
        zr, pr, vr = z[ph == k + 1], p[ph == k + 1], vn_all[ph == k + 1]
        if zr.size < 2 or zr[0] >= zA or not unl.any():
            continue
        # the reloading leg ends at the plate travel of z_A; the soil sinkage there may stay a little
        # short of z_A (a larger penalty intrusion): close the loop there if it is within 5 % of the loop
        tol = 0.05 * (zA - float(z[unl].min()))
        if zr.max() < zA - tol:
            continue
        j = int(np.flatnonzero(zr >= zA)[0]) if zr.max() >= zA else zr.size
        zp = np.concatenate([[zA], z[unl], zr[:j], [zA]])
        pp = np.concatenate([[pA], p[unl], pr[:j], [pA]])
        vp = np.concatenate([[0.0], vn_all[unl], vr[:j], [0.0]])
        nu = 1 + int(unl.sum())
        w_unl = -F.loop_energy(zp[:nu], pp[:nu])
        w_rel = F.loop_energy(zp[nu - 1:], pp[nu - 1:])  # sum of the two is the loop energy
        # rebound depth: where the unloading pressure first reaches zero (linear interpolation)
        # (the line through the last two points in contact, extrapolated to p = 0: the pressure is
        # clipped at zero once the plate has left the soil)
        zu, pu = zp[:nu], pp[:nu]
        zero = np.flatnonzero(pu <= 0.0)
        if zero.size and zero[0] >= 2:
            i = zero[0]
            z1, z2, p1, p2 = zu[i - 2], zu[i - 1], pu[i - 2], pu[i - 1]
            z0 = float(z2 - p2 * (z2 - z1) / (p2 - p1)) if p2 != p1 else float(z2)
        else:
            z0 = float("nan")
        W = w_rel - w_unl
        loops.append({"zA": zA, "pA": pA, "z": zp, "p": pp, "vn": vp, "W": W, "rebound_depth": z0,
                      "work_unload_J_m2": w_unl, "work_reload_J_m2": w_rel, "loop_J_m2": W,
                      "loop_pct_of_reload_work": 100 * W / w_rel if w_rel else float("nan")})
    return tuple(np.array(a, float) for a in out), loops


def _loop_ch(lp, ku, k, n):
    """c_h [s/m] of one loop alone (the KIMA loop energy equal to the observed one), or NaN."""
    from scipy.optimize import brentq

    def g(c):
        pk = F.reload_line_pressure(lp["zA"], k * lp["zA"] ** n, lp["z"], ku, lp["vn"], c, k, n)
        return F.loop_energy(lp["z"], pk) - lp["W"]

    lo, hi = g(0.0), g(1e3)
    if not (lo <= 0.0 <= hi):
        return float("nan")
    return float(brentq(g, 0.0, 1e3, xtol=1e-10))


def fit_cycles(cycle_runs, k, n, iterations=50):
    """Eq. 2.14's k_u and the KIMA reload damping c_h from repetitive-loading runs.

    Parameters
    ----------
    cycle_runs : list of (case, result)
        Cycles runs (one per plate speed).
    k, n : float
        The plate's virgin law k z^n (k = k_c/b + k_phi of the eq. 7.1 fit) [Pa/m^n], [-].
    iterations : int
        Alternations of the k_u fit (pointwise, with the current c_h in the line) and the c_h fit
        (loop energies, with the current k_u); both are fixed points of the KIMA law's own loops.

    Returns
    -------
    dict
        ``ku`` (FitResult), ``ku_wong`` (or None), ``ch`` (FitResult or None: < 2 loops),
        ``eta`` (rate-independent form, FitResult or None), ``rate`` (loss exponent fit or None:
        < 2 speeds), ``loops`` (per-loop rows), ``points`` (zA, pA, z, p, vn arrays).
    """
    pts, loops = [], []
    for case, res in cycle_runs:
        (zA, _, zc, pc, vnc), lps = _cycle_points(res)
        pA = k * zA ** n  # eq. 2.14 starts at the static law's p_A, as the KIMA kernel does
        pts.append((zA, pA, zc, pc, vnc))
        for lp in lps:
            lp["v"] = float(case["v"])
        loops += [lp for lp in lps if lp["W"] > 0.0]  # a loop that gains energy is no dissipation to fit
    zA, pA, zc, pc, vnc = (np.concatenate([q[i] for q in pts]) for i in range(5))
    ch, fch, feta = 0.0, None, None
    for _ in range(iterations if len(loops) >= 2 else 1):
        fku = F.fit_unload_reload(zA, pA, zc, pc, vn=vnc, ch=ch, k=k, n=n)
        if len(loops) < 2:
            break
        fch = F.fit_reload_damping([{kk: lp[kk] for kk in ("zA", "z", "vn", "W", "v")} for lp in loops],
                                   fku["ku"], k, n)
        done = abs(fch["ch"] - ch) <= 1e-10 * max(abs(ch), 1e-12)
        ch = fch["ch"]
        if done:
            break
    if fch is not None:
        fku = F.fit_unload_reload(zA, pA, zc, pc, vn=vnc, ch=ch, k=k, n=n)
        feta = F.fit_reload_damping([{kk: lp[kk] for kk in ("zA", "z", "vn", "W", "v")} for lp in loops],
                                    fku["ku"], k, n, form="rate-independent")
    fwong = F.fit_unload_reload(zA, pA, zc, pc, wong=True) if np.unique(zA).size >= 2 else None
    ku = fku["ku"]
    rows = []
    for lp in loops:
        pk = F.reload_line_pressure(lp["zA"], k * lp["zA"] ** n, lp["z"], ku, lp["vn"], ch, k, n)
        rows.append({"v": lp["v"], "zA": lp["zA"], "pA": lp["pA"], "rebound_depth": lp["rebound_depth"],
                     "work_unload_J_m2": lp["work_unload_J_m2"], "work_reload_J_m2": lp["work_reload_J_m2"],
                     "loop_J_m2": lp["W"], "loop_pct_of_reload_work": lp["loop_pct_of_reload_work"],
                     "kima_loop_J_m2": F.loop_energy(lp["z"], pk), "ch_this_loop": _loop_ch(lp, ku, k, n),
                     "kima_rebound_depth": lp["zA"] - k * lp["zA"] ** n / ku})  # eq. 2.14 at p = 0
    rate = None
    W = np.array([r["loop_J_m2"] for r in rows])
    V = np.array([r["v"] for r in rows])
    if np.unique(V).size >= 2 and np.all(W > 0):
        zg = np.array([r["zA"] for r in rows])
        try:
            rate = F.loss_rate_exponent(V, W, group=np.round(zg, 4))
        except KimaValueError:   # too few loops for one intercept per depth
            rate = None
    return {"ku": fku, "ku_wong": fwong, "ch": fch, "eta": feta, "rate": rate, "loops": rows,
            "paths": loops, "points": (zA, pA, zc, pc, vnc)}


def _rms(a):
    return float(np.sqrt(np.mean(np.square(a)))) if len(a) else float("nan")


def round_trip(soil, recs, L=PLATE_LENGTH):
    """KIMA predictions with ``soil`` against the virtual-test curves they came from.

    Plate: ``Soil.k_eq(b) z^n + c_s v/(b L)`` (eq. 7.1) per curve, on the samples the fit takes
    (first loading at full speed, :func:`_loading`); shear: eq.
    7.2 with K = K_x. Returns a list of rows (group, case, RMS error [Pa],
    error at the final point [%], RMS relative to the curve's maximum [%]).
    """
    rows = []
    for case, res in recs:
        if res is None:
            continue
        if case["test"] == "plate" and case["group"] in ("bevameter", "deep"):
            z, p = (np.asarray(res[k], float) for k in ("z", "p"))
            m = _loading(case, res)
            z, p = z[m], p[m]
            pred = soil.k_eq(case["b"]) * z ** soil.n + soil.cs * case["v"] / (case["b"] * case["L"])
            label = f"b={case['b'] * 1e3:.0f} mm v={case['v'] * 1e3:.0f} mm/s"
        elif case["test"] == "shear":
            z, p = np.asarray(res["j"], float), np.asarray(res["tau"], float)
            on = z <= case["travel"] - 2.0 * VT.RAMP  # as the fit: not the walls' stopping ramp
            z, p = z[on], p[on]
            pred = (soil.c + case["sigma"] * math.tan(soil.phi)) * (1 - np.exp(-z / soil.Kx))  # seed eq. 7.2
            label = f"sigma={case['sigma'] / 1e3:.0f} kPa"
        else:
            continue
        err = pred - p
        pmax = max(float(np.max(np.abs(p))), 1e-9)
        row = {"group": case["group"], "case": label, "rms_Pa": _rms(err), "rms_pct_of_max": 100 * _rms(err) / pmax,
               "end_err_pct": 100 * float(err[-1] / p[-1]) if p[-1] != 0 else float("nan")}
        if case["group"] == "deep":
            for zq in (0.02, 0.05, 0.1):
                if z.max() >= zq - 1e-9:
                    pq, pp = np.interp(zq, z, p), np.interp(zq, z, pred)
                    row[f"err_pct_at_{zq * 1e3:.0f}mm"] = 100 * float((pp - pq) / pq)
        rows.append(row)
    return rows


# ---------------------------------------------------------------------------------------------
# the calibration


def _h_eff(res, mesh):
    """Node spacing at the plate edge of a run, sqrt(hx hy) [m] (the nominal ``h_fine`` for old runs)."""
    sp = (res.get("meta") or {}).get("spacing")
    return math.sqrt(sp[0] * sp[1]) if sp and len(sp) == 2 else float(mesh["h_fine"])


#: Sinkages at which the mesh check reports the plate pressures [m] (fractions of the final sinkage).
CHECK_FRACTIONS = (0.1, 0.25, 0.5, 0.9)


def mesh_check(recs, plan, fit_fine, L, group="bevameter"):
    """Richardson check of the plate runs from the coarser pair (:attr:`Plan.check_h_fine`).

    Per width: the main-speed run on the plan's mesh and on the check mesh; the pressures at
    :data:`CHECK_FRACTIONS` of the final sinkage and the whole loading curve extrapolated to
    zero element size (:func:`solver.fe.fit.richardson_pair` at ``plan.check_order``, the ratio
    of the runs' node spacings at the plate edge); eq. 2.11 fitted to the extrapolated curves
    (c_s fixed at the fine fit's value) next to the same fit of the fine-mesh curves at that
    speed alone. Returns a dict (``rows``, ``fit_fine_speed``, ``fit_extrapolated``, ``order``).
    """
    v0 = plan.speeds[0] if group == "bevameter" else plan.deep_speed
    sink = plan.sinkage if group == "bevameter" else plan.deep_sinkage
    fine = {c["b"]: (c, r) for c, r in recs if c.get("group") == group and r is not None and c["v"] == v0}
    coarse = {c["b"]: (c, r) for c, r in recs if c.get("group") == group + "_check" and r is not None}
    cs = fit_fine["cs"] if "cs" in fit_fine.names else fit_fine.fixed.get("cs", 0.0)
    rows, bx, zx, vx, px, pf_all = [], [], [], [], [], []
    for b in sorted(set(fine) & set(coarse)):
        (cf, rf), (cc, rc) = fine[b], coarse[b]
        mf, mc = _loading(cf, rf), _loading(cc, rc)
        zf, pf = np.asarray(rf["z"], float)[mf], np.asarray(rf["p"], float)[mf]
        zc, pc = np.asarray(rc["z"], float)[mc], np.asarray(rc["p"], float)[mc]
        if zf.size < 3 or zc.size < 3:
            continue
        oc, of = np.argsort(zc), np.argsort(zf)
        hf, hc = _h_eff(rf, cf["mesh"]), _h_eff(rc, cc["mesh"])
        on = (zf >= zc.min()) & (zf <= zc.max())
        pc_at = np.interp(zf[on], zc[oc], pc[oc])
        ex = F.richardson_pair([hc, hf], [pc_at, pf[on]], plan.check_order)
        bx += [b] * int(on.sum())
        zx += list(zf[on])
        vx += [v0] * int(on.sum())
        px += list(ex["q0"])
        pf_all += list(pf[on])
        row = {"b": b, "v": v0, "L": cf["L"], "h_coarse_mesh": hc, "h_fine_mesh": hf, "ratio": ex["ratio"], "points": {},
               "z": zf[on].tolist(), "p_extrapolated": np.asarray(ex["q0"]).tolist(), "p_fine": pf[on].tolist()}
        for fr in CHECK_FRACTIONS:
            zq = fr * sink
            if zf[on].size and zf[on].min() <= zq <= zf[on].max():
                a = float(np.interp(zq, zc[oc], pc[oc]))
                bq = float(np.interp(zq, zf[of], pf[of]))
                e = F.richardson_pair([hc, hf], [a, bq], plan.check_order)
                row["points"][f"{zq * 1e3:g}"] = {"coarse_Pa": a, "fine_Pa": bq, "extrapolated_Pa": e["q0"],
                                                 "fine_error": e["fine_error"]}
        rows.append(row)
    out = {"group": group, "order": plan.check_order, "speed": v0, "rows": rows}
    if len(set(bx)) >= 2:
        b_, z_, v_ = np.array(bx), np.array(zx), np.array(vx)
        ffs = F.fit_pressure_sinkage(b_, z_, np.array(pf_all), v=v_, L=L, fit_cs=False, cs=cs)
        fex = F.fit_pressure_sinkage(b_, z_, np.array(px), v=v_, L=L, fit_cs=False, cs=cs)
        out["fit_fine_speed"] = ffs.as_dict()
        out["fit_extrapolated"] = fex.as_dict()
    return out


def _order(case, plan):
    """Submission order of a run: the runs that make a calibration first (deep, the narrowest and the
    widest plate with their mesh-check pair, the shear box, the rate runs, the other widths, the
    cycles), so that an interrupted sweep leaves a cache from which a smaller plan calibrates; within a
    rank the longest first (two workers then finish together)."""
    g, b = case["group"], case.get("b")
    ends = (min(plan.widths), max(plan.widths))
    if g.startswith("deep"):
        rank = 0
    elif g.startswith("bevameter") and b in ends and case["v"] == plan.speeds[0]:
        rank = 1
    elif g == "shear":
        rank = 2
    elif g == "bevameter" and b in ends:
        rank = 3
    elif g.startswith("bevameter"):   # the other widths, each with its check run after it
        return 4, -b, int(g.endswith("_check"))
    else:
        rank = 5
    return rank, -_cost(case), 0


def _cost(case):
    """Rough CPU cost of a run (arbitrary units): element count x steps of the explicit run."""
    m = case["mesh"]
    h = float(m["h_fine"])
    if case["test"] == "shear":
        return case["travel"] / case["v"] / h ** 3 * 0.02
    travel = float(np.sum(np.abs(np.diff(np.r_[0.0, case["program"]]))))
    return travel / case["v"] * (case["b"] + 0.1) / h ** 4


def round_trip_curves(soil, rows, group):
    """Eq. 7.1 with ``soil`` against the mesh check's extrapolated plate curves (:func:`mesh_check` rows)."""
    out = []
    for r in rows:
        z, p = np.asarray(r["z"], float), np.asarray(r["p_extrapolated"], float)
        if z.size < 2:
            continue
        pred = soil.k_eq(r["b"]) * z ** soil.n + soil.cs * r["v"] / (r["b"] * r["L"])  # seed eq. 7.1
        err = pred - p
        pmax = max(float(np.max(np.abs(p))), 1e-9)
        row = {"group": group, "case": f"b={r['b'] * 1e3:.0f} mm v={r['v'] * 1e3:.0f} mm/s, h -> 0",
               "rms_Pa": _rms(err), "rms_pct_of_max": 100 * _rms(err) / pmax,
               "end_err_pct": 100 * float(err[-1] / p[-1]) if p[-1] != 0 else float("nan")}
        for zq in (0.02, 0.05, 0.1):
            if group == "mesh_check_deep" and z.min() <= zq <= z.max() + 1e-9:
                pq, pp = np.interp(zq, z, p), np.interp(zq, z, pred)
                row[f"err_pct_at_{zq * 1e3:.0f}mm"] = 100 * float((pp - pq) / pq)
        out.append(row)
    return out


def _fit_plate(b, z, v, p, L, cs=0.0):
    if np.unique(v).size >= 2:
        return F.fit_pressure_sinkage(b, z, p, v=v, L=L)
    return F.fit_pressure_sinkage(b, z, p, v=v, L=L, fit_cs=False, cs=cs)


def _model_plate(f, L):
    cs = f["cs"] if "cs" in f.names else f.fixed.get("cs", 0.0)
    return lambda d: F.bekker_pressure(d["b"], d["z"], d.get("v", 0.0), L, f["kc"], f["kphi"], f["n"], cs)


def calibrate(soil_file=None, out="soil.toml", plan="default", deep=False, scheduler=None, n_workers=None,
              runner="fe", cache_dir=None, report_dir=None, progress=True, base_soil=None, timeout=10.0):
    """Calibrate the KIMA soil from virtual soil tests and write the ``Soil`` file and the report.

    Parameters
    ----------
    soil_file : str or Path, optional
        FE soil property file (default :data:`DEFAULT_SOIL_FE`, seed Table 6.6);
        with ``runner="analytic"`` a ``Soil`` file (default ``Soil.test_field_seed()``).
    out : str or Path
        ``Soil`` property file to write (atomically; nothing is written on error).
    plan : str or Plan
        ``default``, ``quick``, ``tiny`` or a :class:`Plan`.
    deep : bool
        Also run the deep pressure-sinkage variant; its fit (plates to 0.28 m,
        sinkage to 100 mm) then goes into the ``Soil`` file.
    scheduler : str, optional
        Address of a Dask scheduler; default a local cluster.
    n_workers : int, optional
        Local workers (default: the usable cores; 0: in this process).
    runner : str
        ``"fe"`` or ``"analytic"`` (pipeline self-check).
    cache_dir, report_dir : path, optional
        Run cache and report folder (default ``<out stem>_report`` and its
        ``cache`` subfolder).
    progress : bool
        Progress bar and stage messages on stderr.
    base_soil : Soil, optional
        Where the fields these tests do not determine (k_r, c1, c2) come
        from (default ``Soil.test_field_seed()``); named in the file's ``notes``.
    timeout : float
        Seconds to wait for an external scheduler [s].

    Returns
    -------
    dict
        The report (also in ``report.json``).
    """
    t0 = time.perf_counter()
    plan = PLANS[plan] if isinstance(plan, str) and plan in PLANS else plan
    if not isinstance(plan, Plan):
        raise KimaValueError("plan", f"must be one of {sorted(PLANS)} or a Plan, got {plan!r}")
    out = Path(out)
    if out.exists() and out.is_dir():
        raise KimaValueError("out", f"{out} is a folder")
    report_dir = Path(report_dir) if report_dir else out.with_name(out.stem + "_report")
    if soil_file is None:
        if runner == "analytic":
            soil_file = report_dir / "test_field.toml"
            report_dir.mkdir(parents=True, exist_ok=True)
            Soil.test_field_seed().to_toml(soil_file)
        else:
            soil_file = DEFAULT_SOIL_FE
            if not soil_file.is_file():
                raise KimaModeError(f"the shipped FE soil file {soil_file.name} is not there (FE material module "
                                    "missing); give --soil-fe FILE")
    name, text, digest = load_soil_input(soil_file, runner)
    cache_dir = Path(cache_dir) if cache_dir else report_dir / "cache"
    say = (lambda m: print(f"kima fe calibrate: {m}", file=sys.stderr)) if progress else (lambda m: None)

    if runner == "fe":
        for part in ("explicit", "mesh", "contact"):
            VT.engine(part)  # a missing engine is one clear error, not 31 failed runs
    cases = sorted(plan_cases(plan, text, runner, deep), key=lambda c: _order(c, plan))
    version = code_version()  # the code the runs are keyed (and reported) with
    client = cluster = None
    if n_workers != 0:
        say(f"connecting to {'scheduler ' + scheduler if scheduler else 'a local cluster'}")
        client, cluster = connect(scheduler, n_workers, timeout=timeout)
    try:
        say(f"{len(cases)} virtual tests ({runner} runner, plan {plan.name}), cache {cache_dir}")
        sw = run_sweep(VT.virtual_test, cases, cache_dir, client=client, n_workers=n_workers, progress=progress,
                       desc="virtual soil tests", version=version)
    finally:
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()
    report_dir.mkdir(parents=True, exist_ok=True)
    sw.write_table(report_dir / "runs.csv")
    recs = [(r["inputs"], r["result"]) for r in sw.records]
    failed = [{"inputs": {k: v for k, v in r["inputs"].items() if k not in ("soil",)}, "error": r["error"]}
              for r in sw.failed]
    say(f"runs: {sw.counts}; fitting")

    L = plan.plate_length
    rep = {"code_version": version, "runner": runner, "plan": dataclasses.asdict(plan),
           "soil_input": {"file": str(Path(soil_file).name), "sha256": digest}, "sweep": {"counts": sw.counts,
           "wall_s": sw.wall_s, "cpu_s": sum(r.get("cpu_s", 0.0) for r in sw.records if r["status"] == "ok"),
           "load_average": list(os.getloadavg()), "failed": failed}, "fits": {}, "figures": []}

    def need(cond, what):
        if not cond:
            raise KimaError(f"calibration impossible: {what} (failed runs: "
                            f"{'; '.join(f['error'] for f in failed[:3]) or 'none'}; see {report_dir / 'runs.csv'})")

    b, z, v, p = _plate_points(recs, "bevameter")
    need(np.unique(b).size >= 2, "fewer than two plate widths finished")
    f71 = _fit_plate(b, z, v, p, L)
    rep["fits"]["pressure_sinkage"] = f71.as_dict()
    _plot(f71, report_dir / "fit_pressure_sinkage.png", "z", ("b", "v"), _model_plate(f71, L), rep,
          f"Virtual pressure-sinkage test (eq. 7.1), {plan.sinkage * 1e3:.0f} mm", "sinkage z [mm]")
    fdeep = None
    if deep:
        bd, zd, vd, pd = _plate_points(recs, "deep")
        need(np.unique(bd).size >= 2, "fewer than two deep plate widths finished")
        fdeep = _fit_plate(bd, zd, vd, pd, L, cs=f71["cs"] if "cs" in f71.names else 0.0)  # one speed: c_s of the 20 mm fit
        rep["fits"]["pressure_sinkage_deep"] = fdeep.as_dict()
        _plot(fdeep, report_dir / "fit_pressure_sinkage_deep.png", "z", ("b", "v"), _model_plate(fdeep, L), rep,
              f"Deep pressure-sinkage test (eq. 2.11), to {plan.deep_sinkage * 1e3:.0f} mm", "sinkage z [mm]")
    if plan.check_h_fine and runner == "fe":
        rep["mesh_check"] = mesh_check(recs, plan, f71, L, "bevameter")
        if deep:
            rep["mesh_check_deep"] = mesh_check(recs, plan, fdeep, L, "deep")
    sig, j, tau = [], [], []
    for case, res in recs:
        if case["test"] == "shear" and res is not None:
            jj = np.asarray(res["j"], float)
            on = jj <= case["travel"] - 2.0 * VT.RAMP  # not the walls' stopping ramp (inertial unloading)
            sig += [case["sigma"]] * int(on.sum())
            j += list(jj[on])
            tau += list(np.asarray(res["tau"], float)[on])
    sig, j, tau = np.array(sig), np.array(j), np.array(tau)
    need(np.unique(sig).size >= 2, "fewer than two shear-box runs finished")
    f72 = F.fit_shear(sig, j, tau)
    rep["fits"]["shear"] = f72.as_dict()
    _plot(f72, report_dir / "fit_shear.png", "j", ("sigma",),
          lambda d: F.janosi_shear(d["sigma"], d["j"], f72["c"], f72["phi"], f72["K"]), rep,
          "Virtual shear box (eq. 7.2)", "shear displacement j [mm]", ylabel="shear stress tau [kPa]")
    cyc = [(c, r) for c, r in recs if c["group"] == "cycles" and r is not None]
    need(len(cyc) >= 1, "no repetitive-loading run finished")
    kb = cyc[0][0]["b"]
    kcyc = F.bekker_pressure(kb, 1.0, 0.0, L, f71["kc"], f71["kphi"], f71["n"], 0.0)  # k = kc/b + kphi
    fc = fit_cycles(cyc, kcyc, f71["n"])
    frr, rho = fit_cycles_reload_ratio(fc, kcyc, f71["n"], base_soil or Soil.test_field())  # two-slope loop
    fku, fwong, fch, feta = fc["ku"], fc["ku_wong"], fc["ch"], fc["eta"]
    rep["fits"]["unload_reload"] = fku.as_dict()
    if fwong is not None:
        rep["fits"]["unload_reload_wong"] = fwong.as_dict()
    if fch is not None:
        rep["fits"]["reload_damping"] = fch.as_dict()
        rep["fits"]["reload_loss_rate_independent"] = feta.as_dict()
    if fc["rate"] is not None:
        rep["fits"]["loop_loss_rate_exponent"] = fc["rate"].as_dict()
    if frr is not None:
        rep["fits"]["reload_ratio"] = frr.as_dict()
        F.plot_loop_energies(report_dir / "fit_reload_ratio.png",
                             [f"{r['v']:g} m/s, {r['zA'] * 1e3:.0f} mm" for r in fc["loops"]],
                             frr.data["W"], {"KIMA line with the fitted c_h": [r["kima_loop_J_m2"] for r in fc["loops"]],
                                             f"two-slope loop, rho = {frr['rho']:.3g}": frr.data["W_model"]},
                             title="Repetitive loading: loop energies, c_h and the two-slope reload loop")
        rep["figures"].append("fit_reload_ratio.png")
    zA, pA, zc, pc, vnc = fc["points"]
    _plot(fku, report_dir / "fit_unload_reload.png", "z", ("zA",),
          lambda d: F.unload_pressure(d["zA"], np.interp(d["zA"], zA, pA), d["z"], fku["ku"]), rep,
          "Repetitive loading: unloading/reloading lines (eq. 2.14)", "sinkage z [mm]")

    fs = fdeep if deep else f71
    ext = {}   # the mesh check's eq. 2.11 fit at h -> 0 replaces the fine mesh's k_c, k_phi, n in the file
    for key, f in (("mesh_check", f71), ("mesh_check_deep", fdeep)):
        mc = rep.get(key)
        if mc and "fit_extrapolated" in mc:
            ext[key] = {k: mc["fit_extrapolated"]["params"][k]["value"] for k in ("kc", "kphi", "n")}
    law = ext.get("mesh_check_deep" if deep else "mesh_check") or {k: fs[k] for k in ("kc", "kphi", "n")}
    law20 = ext.get("mesh_check") or {k: f71[k] for k in ("kc", "kphi", "n")}
    base = base_soil or Soil.test_field_seed()
    cs = fs["cs"] if "cs" in fs.names else f71["cs"] if "cs" in f71.names else base.cs
    ch = max(fch["ch"], 0.0) if fch is not None else base.reload_damping
    soil = base.replace(kc=law["kc"], kphi=law["kphi"], n=law["n"], cs=max(cs, 0.0), c=max(f72["c"], 0.0),
                        phi=f72["phi"], Kx=f72["K"], Ky=f72["K"], ku=fku["ku"], reload_damping=ch,
                        reload_ratio=rho, name=f"fe_calibrated_{name}")
    rep["soil"] = dataclasses.asdict(soil)
    _plot_cycles(cyc, fc, kcyc, f71["n"], soil, report_dir / "cycles.png", rep)
    rep["round_trip"] = round_trip(soil, recs, L)
    if ext:
        rep["round_trip_extrapolated"] = []
        for key in ext:
            s_ = soil if key == ("mesh_check_deep" if deep else "mesh_check") else base.replace(
                kc=law20["kc"], kphi=law20["kphi"], n=law20["n"], cs=max(cs, 0.0))
            rep["round_trip_extrapolated"] += round_trip_curves(s_, rep[key]["rows"], key)
    soil20 = base.replace(kc=law20["kc"], kphi=law20["kphi"], n=law20["n"], cs=max(cs, 0.0), c=soil.c, phi=soil.phi,
                          Kx=soil.Kx, Ky=soil.Ky, ku=soil.ku, name=f"fe_calibrated_{name}_20mm")
    if deep:
        rep["deep_extrapolation_20mm_soil"] = [r for r in round_trip(soil20, recs, L) if r["group"] == "deep"]
        if "mesh_check_deep" in rep:   # both sides at h -> 0: the 20 mm law against the extrapolated deep curves
            rep["deep_extrapolation_20mm_soil"] += round_trip_curves(soil20, rep["mesh_check_deep"]["rows"],
                                                                     "mesh_check_deep")
    rep["cycles"] = fc["loops"]
    rep["reload_damping"] = _reload_damping_summary(fc, base)
    rep["seed_tables"] = {"kc": 51.6e3, "kphi": 1358.7e3, "n": 0.882, "cs": 412.6, "c": 5.8e3,
                          "phi": math.radians(21.6), "K": 0.0437, "source": "seed Tables 7.1, 7.2"}
    notes = [f"kr, c1, c2 not determined by these tests: from {base.name}",
             *([f"kc, kphi, n: eq. 2.11 fitted to the plate curves extrapolated to zero element size (Richardson from "
                f"the {plan.check_h_fine * 1e3:g} / {plan.h_fine * 1e3:g} mm pair at order {plan.check_order:g}); the "
                "fine-mesh fit is in the report"] if ext else []),
             "Ky = Kx = K of the shear box (one shear direction)"]
    if runner == "fe":
        notes.append("K is the FE box's elastic mobilisation length (K ~ 1/E, independent of the mesh: the MDPC shear "
                     "surface has no shear hardening), not the soil's; use a measured K (for the test field seed "
                     "Table 7.2: 43.7 mm), docs/fe_calibration.md 'Mesh study of the shear box'")
    if cs < 0.0:
        notes.append(f"cs fitted {cs:.4g} N s/m (< 0, not physical): written as 0")
    if f72["c"] < 0.0:
        notes.append(f"c fitted {f72['c']:.4g} Pa (< 0): written as 0")
    notes.append(rep["reload_damping"]["note"])
    notes.append(_reload_ratio_note(frr, rho))
    warn = [f"{k}: {w}" for k, d in rep["fits"].items() for w in d["warnings"]]
    if warn:
        notes.append("fit warnings: " + " | ".join(warn))
    src = (f"kima fe calibrate ({runner} runner{' = pipeline self-check, not an FE calibration' if runner == 'analytic' else ''}): "
           f"{'deep' if deep else str(round(plan.sinkage * 1e3)) + ' mm'} pressure-sinkage, shear box, repetitive loading; "
           f"soil input {Path(soil_file).name} sha256 {digest[:12]}, plan {plan.name}, code {version}")
    rep["source"] = src
    rep["notes"] = notes
    rep["wall_s"] = time.perf_counter() - t0
    _write_soil(out, soil, src, "; ".join(notes))
    atomic_write(report_dir / "report.json", json.dumps(_clean(rep), indent=1))
    atomic_write(report_dir / "report.md", _report_md(rep, f71, fdeep, f72, fku, fwong))
    say(f"wrote {out} and {report_dir / 'report.md'} ({rep['wall_s']:.1f} s)")
    return rep


def mesh_study(soil_file=None, out_dir="mesh_study", h_fine=(0.02, 0.014, 0.01), widths=(0.06, 0.2), speed=0.2,
               sinkage=0.02, h_coarse=0.08, block=(1.0, 1.0, 0.5), flow="file", samples=40, scheduler=None,
               n_workers=None, cache_dir=None, progress=True):
    """Mesh convergence of the virtual pressure-sinkage test and of its eq. 2.11 fit.

    The plate runs of the calibration (:func:`solver.fe.virtual_tests.virtual_test`) at three
    element sizes under the plate for each width, one speed; per mesh the fit of eq. 2.11
    (k_c, k_phi, n; the single speed's rate share stays inside the moduli); then the
    Richardson extrapolation (:func:`solver.fe.fit.richardson`) of the fitted parameters and
    of the plate pressure at 2, 5, 10 and 18 mm to zero element size, with the observed order
    and the grid-convergence index.

    Parameters
    ----------
    soil_file : path, optional
        FE soil file (default the shipped test-field soil).
    out_dir : path
        Folder for ``mesh_study.json``, ``mesh_study.md``, ``mesh_study.png`` and the run cache.
    h_fine : sequence of 3 float
        Element sizes under the plate [m], decreasing.
    widths : sequence of float
        Plate widths [m] (>= 2 to separate k_c and k_phi).
    speed, sinkage : float
        Sinking speed [m/s] and final sinkage [m].
    h_coarse, block, flow, samples
        As in :class:`Plan`.
    scheduler, n_workers, cache_dir, progress
        As in :func:`calibrate`.

    Returns
    -------
    dict
        The study (also in ``mesh_study.json``).
    """
    t0 = time.perf_counter()
    h_fine = tuple(float(h) for h in h_fine)
    if len(h_fine) != 3 or not all(a > b > 0 for a, b in zip(h_fine, h_fine[1:])):
        raise KimaValueError("h_fine", f"needs three decreasing element sizes > 0, got {h_fine}")
    if len(set(widths)) < 2:
        raise KimaValueError("widths", "needs >= 2 plate widths (k_c and k_phi)")
    out_dir = Path(out_dir)
    name, text, digest = load_soil_input(soil_file or DEFAULT_SOIL_FE)
    cases = []
    for h in h_fine:
        mesh = {"h_fine": h, "h_coarse": h_coarse, "block": list(block), "flow": flow}
        for b in widths:
            cases.append(dict(runner="fe", soil=text, mesh=mesh, samples=samples, test="plate", group="bevameter",
                              b=float(b), L=PLATE_LENGTH, v=float(speed), program=[float(sinkage)]))
    sw = run_sweep(VT.virtual_test, cases, Path(cache_dir) if cache_dir else out_dir / "cache", scheduler=scheduler,
                   n_workers=n_workers, progress=progress, desc="mesh study")
    out_dir.mkdir(parents=True, exist_ok=True)
    sw.write_table(out_dir / "runs.csv")
    rep = mesh_report(sw.records, out_dir, soil={"file": Path(soil_file or DEFAULT_SOIL_FE).name, "sha256": digest},
                      sweep={"counts": sw.counts, "wall_s": sw.wall_s, "load_average": list(os.getloadavg())})
    rep["wall_s"] = time.perf_counter() - t0
    atomic_write(out_dir / "mesh_study.json", json.dumps(_clean(rep), indent=1))
    return rep


def mesh_report(records, out_dir, soil=None, sweep=None, min_sinkages=(0.0, 0.002)):
    """Fits, extrapolation, PNG and tables of a mesh study from its sweep records (see :func:`mesh_study`).

    The eq. 2.11 fit is made per mesh for each lower sinkage bound of ``min_sinkages`` [m] (the first
    is the calibration's, 0: every sample; a larger one leaves the first millimetres, where the
    elastic rise under the plate edge is resolved by the element size, out).

    ``records``: the sweep's records (``inputs`` with ``mesh.h_fine``, ``b``, ``v``, ``program``;
    ``status``, ``result``, optionally ``elapsed_s``/``cpu_s``) of plate runs at three element sizes.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    h_fine = tuple(sorted({float(r["inputs"]["mesh"]["h_fine"]) for r in records}, reverse=True))
    widths = sorted({float(r["inputs"]["b"]) for r in records})
    i0 = records[0]["inputs"]
    speed, sinkage, flow = float(i0["v"]), float(i0["program"][-1]), i0["mesh"].get("flow", "file")
    sweep = dict(sweep or {})
    sweep["cpu_s"] = sum(r.get("cpu_s", 0.0) for r in records if r["status"] == "ok")
    sweep["runs"] = [{"h_fine": r["inputs"]["mesh"]["h_fine"], "b": r["inputs"]["b"], "status": r["status"],
                      "error": r.get("error", ""), "elapsed_s": r.get("elapsed_s"), "cpu_s": r.get("cpu_s"),
                      "elements": (r["result"] or {}).get("meta", {}).get("elements"),
                      "engine_wall_s": (r["result"] or {}).get("meta", {}).get("wall_s")} for r in records]
    rep = {"soil_input": soil or {}, "h_fine": list(h_fine), "widths": widths, "speed": speed, "sinkage": sinkage,
           "flow": flow, "sweep": sweep, "fits": [], "pressure": [], "extrapolated": {}}
    curves = {}
    for h in h_fine:
        recs = [(r["inputs"], r["result"]) for r in records if r["inputs"]["mesh"]["h_fine"] == h]
        b, z, v, p = _plate_points(recs, "bevameter")
        for case, res in recs:
            if res is not None:
                curves[(h, case["b"])] = (np.asarray(res["z"], float), np.asarray(res["p"], float))
        if np.unique(b).size < 2:
            rep["fits"].append({"h_fine": h, "error": "fewer than two widths finished"})
            continue
        for zmin in min_sinkages:
            f = F.fit_pressure_sinkage(b, z, p, v=v, L=PLATE_LENGTH, fit_cs=False, cs=0.0, min_sinkage=zmin)
            rep["fits"].append({"h_fine": h, "min_sinkage": zmin, **{k: f[k] for k in ("kc", "kphi", "n")},
                                "ci95": {k: list(f.interval(k)) for k in ("kc", "kphi", "n")}, "rmse": f.rmse,
                                "r2": f.r2, "warnings": f.warnings})
    for (h, b), (zz, pp) in sorted(curves.items()):
        row = {"h_fine": h, "b": b}
        for zq in (0.002, 0.005, 0.01, 0.018):
            row[f"p_{zq * 1e3:.0f}mm"] = float(np.interp(zq, zz, pp)) if zz.max() >= zq - 1e-9 else None
        rep["pressure"].append(row)
    for zmin in min_sinkages:
        good = [fr for fr in rep["fits"] if "kc" in fr and fr["min_sinkage"] == zmin]
        if len(good) == 3:
            for k in ("kc", "kphi", "n"):
                key = k if zmin == min_sinkages[0] else f"{k} (z >= {zmin * 1e3:g} mm)"
                rep["extrapolated"][key] = F.richardson(h_fine, [fr[k] for fr in good])
    for b in widths:
        rows = sorted((r for r in rep["pressure"] if r["b"] == b), key=lambda r: -r["h_fine"])  # as h_fine
        for zq in ("p_2mm", "p_5mm", "p_10mm", "p_18mm"):
            vals = [r[zq] for r in rows]
            if len(vals) == 3 and None not in vals:
                rep["extrapolated"][f"{zq}_b{b * 1e3:.0f}mm"] = F.richardson(h_fine, vals)
    rep["seed_tables"] = {"kc": 51.6e3, "kphi": 1358.7e3, "n": 0.882, "source": "seed Table 7.1"}
    return _write_study(rep, curves, out_dir, "mesh_study", _plot_mesh_study, _mesh_md)


def _write_study(rep, curves, out_dir, stem, plot, md):
    """A mesh study's ``<stem>.png`` (``plot(rep, curves, path)``), ``.json`` and ``.md`` (``md(rep)``); returns rep."""
    plot(rep, curves, out_dir / f"{stem}.png")
    atomic_write(out_dir / f"{stem}.json", json.dumps(_clean(rep), indent=1))
    atomic_write(out_dir / f"{stem}.md", md(rep))
    return rep


def _pyplot():
    """matplotlib's pyplot on the Agg backend (PNG files only)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _extrapolated_rows(rep):
    """Markdown rows of a mesh study's Richardson table (``rep["extrapolated"]``)."""
    L = []
    for k, ex in rep["extrapolated"].items():
        q0 = "-" if ex["q0"] is None else f"{ex['q0']:.5g}"
        o = "-" if ex["order"] is None else f"{ex['order']:.2f}"
        g = "-" if ex["gci"] is None else f"{100 * ex['gci']:.1f} %"
        L.append(f"| {k} | {q0} | {o} | {g} | {ex['monotone']} | {ex['reliable']} |")
    return L


def _plot_mesh_study(rep, curves, path):
    plt = _pyplot()
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(12, 4.6))
    hs = rep["h_fine"]
    styles = {h: st for h, st in zip(hs, ("-", "--", ":"))}
    for (h, b), (z, p) in sorted(curves.items()):
        col = "C0" if b == min(rep["widths"]) else "C3" if b == max(rep["widths"]) else "C2"
        a1.plot(z * 1e3, p * 1e-3, styles.get(h, "-"), color=col, lw=1.3, label=f"b = {b * 1e3:.0f} mm, h = {h * 1e3:.0f} mm")
    a1.set_xlabel("sinkage z [mm]")
    a1.set_ylabel("plate pressure p [kPa]")
    a1.set_title(f"Virtual pressure-sinkage test at three meshes, {rep['speed']:g} m/s", fontsize=10)
    a1.grid(alpha=0.3)
    a1.legend(fontsize=7)
    good = [fr for fr in rep["fits"] if "kc" in fr and fr["min_sinkage"] == rep["fits"][0].get("min_sinkage")]
    hh = np.array([fr["h_fine"] for fr in good]) * 1e3
    for k, sc, col, lab in (("kphi", 1e-6, "C0", "k_phi [MPa/m^n]"), ("kc", 1e-5, "C1", "k_c [100 kPa/m^(n-1)]"),
                            ("n", 1.0, "C2", "n [-]")):
        a2.plot(hh, [fr[k] * sc for fr in good], "o-", color=col, label=lab)
        ex = rep["extrapolated"].get(k)
        if ex and ex["q0"] is not None:
            a2.plot([0.0], [ex["q0"] * sc], "*", ms=11, color=col,
                    label=f"{k} extrapolated (order {ex['order']:.2f}{'' if ex['reliable'] else ', not reliable'})")
    a2.set_xlim(left=-0.5)
    a2.set_xlabel("element size under the plate h [mm]")
    a2.set_ylabel("fitted value (scaled)")
    a2.set_title("Eq. 2.11 fitted per mesh; Richardson extrapolation to h = 0", fontsize=10)
    a2.grid(alpha=0.3)
    a2.legend(fontsize=7)
    F.save_png(fig, path)


def _mesh_md(rep):
    L = ["# Mesh study of the virtual pressure-sinkage test\n",
         f"- soil {rep['soil_input'].get('file', '?')} (flow {rep['flow']}), widths {rep['widths']} m, {rep['speed']} m/s, "
         f"sinkage {rep['sinkage']} m; sweep wall {rep['sweep'].get('wall_s', float('nan')):.0f} s, CPU "
         f"{rep['sweep']['cpu_s']:.0f} s, load average at the end {rep['sweep'].get('load_average', [float('nan')])[0]:.1f}\n",
         "| h [mm] | b [mm] | elements | p(2 mm) | p(5 mm) | p(10 mm) | p(18 mm) [kPa] |", "|---|---|---|---|---|---|---|"]
    el = {(r["h_fine"], r["b"]): r["elements"] for r in rep["sweep"]["runs"]}
    for r in rep["pressure"]:
        L.append(f"| {r['h_fine'] * 1e3:.0f} | {r['b'] * 1e3:.0f} | {el.get((r['h_fine'], r['b']))} | "
                 + " | ".join("-" if r[k] is None else f"{r[k] / 1e3:.1f}" for k in ("p_2mm", "p_5mm", "p_10mm", "p_18mm"))
                 + " |")
    L += ["", "| h [mm] | fitted from z >= [mm] | k_c [kPa/m^(n-1)] | k_phi [kPa/m^n] | n | RMSE [kPa] |",
          "|---|---|---|---|---|---|"]
    for fr in rep["fits"]:
        if "kc" in fr:
            L.append(f"| {fr['h_fine'] * 1e3:.0f} | {fr['min_sinkage'] * 1e3:g} | {fr['kc'] / 1e3:.4g} | "
                     f"{fr['kphi'] / 1e3:.4g} | {fr['n']:.4g} | {fr['rmse'] / 1e3:.3g} |")
    st = rep["seed_tables"]
    L.append(f"| seed Table 7.1 | | {st['kc'] / 1e3:.4g} | {st['kphi'] / 1e3:.4g} | {st['n']:.4g} | |")
    L += ["", "| quantity | extrapolated to h = 0 | observed order | GCI (finest) | monotone | reliable |",
          "|---|---|---|---|---|---|"]
    L += _extrapolated_rows(rep)
    return "\n".join(L) + "\n"


def shear_mesh_study(soil_file=None, out_dir="shear_mesh_study", h_fine=(0.028, 0.02, 0.014, 0.01, 0.007),
                     pressures=(100e3, 150e3, 200e3), travel=0.02, speed=0.2, coarse_ratio=4.0,
                     block=(1.0, 1.0, 0.5), flow="file", samples=60, scheduler=None, n_workers=None,
                     cache_dir=None, progress=True):
    """Mesh convergence of the virtual shear box and of its eq. 7.2 fit (c, phi, K).

    The shear-box runs of the calibration (:func:`solver.fe.virtual_tests.virtual_test`,
    ``test="shear"``) at several element sizes of a constant-ratio family (``h_coarse =
    coarse_ratio * h_fine``), each at every normal pressure; per mesh eq. 7.2 fitted to all
    pressures, and model-free measures of each curve: the peak tau_max and the wall travels
    j_50, j_90 at which tau first reaches 50 % and 90 % of it. The three finest meshes give
    the Richardson extrapolation (:func:`solver.fe.fit.richardson`: observed order, GCI).

    Parameters
    ----------
    soil_file : path, optional
        FE soil file (default the shipped test-field soil).
    out_dir : path
        Folder for ``shear_mesh_study.json/.md/.png``, ``runs.csv`` and the run cache.
    h_fine : sequence of float
        Element sizes at the shear plane [m], >= 3, decreasing.
    pressures : sequence of float
        Normal pressures [Pa], >= 2 (c and phi).
    travel, speed : float
        Wall travel [m] and speed [m/s].
    coarse_ratio : float
        ``h_coarse / h_fine`` of every mesh (> 1).
    block, flow, samples
        As in :class:`Plan` (``samples``: the equal steps of :func:`solver.fe.virtual_tests.shear_samples`).
    scheduler, n_workers, cache_dir, progress
        As in :func:`calibrate`.

    Returns
    -------
    dict
        The study (also in ``shear_mesh_study.json``).
    """
    t0 = time.perf_counter()
    h_fine = tuple(float(h) for h in h_fine)
    if len(h_fine) < 3 or not all(a > b > 0 for a, b in zip(h_fine, h_fine[1:])):
        raise KimaValueError("h_fine", f"needs three or more decreasing element sizes > 0, got {h_fine}")
    if len(set(pressures)) < 2 or min(pressures) <= 0:
        raise KimaValueError("pressures", f"needs >= 2 distinct normal pressures > 0 (c and phi), got {pressures}")
    for key, val in (("travel", travel), ("speed", speed)):
        if not (math.isfinite(val) and val > 0):
            raise KimaValueError(key, f"must be > 0, got {val}")
    if not (math.isfinite(coarse_ratio) and coarse_ratio >= 1.0):
        raise KimaValueError("coarse_ratio", f"must be >= 1, got {coarse_ratio}")
    out_dir = Path(out_dir)
    name, text, digest = load_soil_input(soil_file or DEFAULT_SOIL_FE)
    cases = []
    for h in h_fine:
        mesh = {"h_fine": h, "h_coarse": coarse_ratio * h, "block": list(block), "flow": flow}
        for sg in pressures:
            cases.append(dict(runner="fe", soil=text, mesh=mesh, samples=int(samples), test="shear", group="shear",
                              sigma=float(sg), travel=float(travel), v=float(speed)))
    sw = run_sweep(VT.virtual_test, cases, Path(cache_dir) if cache_dir else out_dir / "cache", scheduler=scheduler,
                   n_workers=n_workers, progress=progress, desc="shear mesh study")
    out_dir.mkdir(parents=True, exist_ok=True)
    sw.write_table(out_dir / "runs.csv")
    rep = shear_mesh_report(sw.records, out_dir, soil={"file": Path(soil_file or DEFAULT_SOIL_FE).name,
                                                       "sha256": digest},
                            sweep={"counts": sw.counts, "wall_s": sw.wall_s, "load_average": list(os.getloadavg())})
    rep["wall_s"] = time.perf_counter() - t0
    atomic_write(out_dir / "shear_mesh_study.json", json.dumps(_clean(rep), indent=1))
    return rep


def _mobilised(j, tau, frac):
    """First wall travel [m] at which tau reaches ``frac`` of its maximum (linear between samples)."""
    j, tau = np.asarray(j, float), np.asarray(tau, float)
    lim = frac * tau.max()
    k = int(np.argmax(tau >= lim))
    if k == 0:
        return float(j[0])
    return float(j[k - 1] + (lim - tau[k - 1]) * (j[k] - j[k - 1]) / (tau[k] - tau[k - 1]))


def shear_mesh_report(records, out_dir, soil=None, sweep=None):
    """Fits, extrapolation, PNG and tables of a shear-box mesh study from its sweep records
    (see :func:`shear_mesh_study`)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    h_fine = tuple(sorted({float(r["inputs"]["mesh"]["h_fine"]) for r in records}, reverse=True))
    pressures = sorted({float(r["inputs"]["sigma"]) for r in records})
    i0 = records[0]["inputs"]
    sweep = dict(sweep or {})
    sweep["cpu_s"] = sum(r.get("cpu_s", 0.0) for r in records if r["status"] == "ok")
    sweep["runs"] = [{"h_fine": r["inputs"]["mesh"]["h_fine"], "sigma": r["inputs"]["sigma"], "status": r["status"],
                      "error": r.get("error", ""), "cpu_s": r.get("cpu_s"),
                      "elements": (r["result"] or {}).get("meta", {}).get("elements"),
                      "balance_error": (r["result"] or {}).get("meta", {}).get("balance_error")} for r in records]
    rep = {"soil_input": soil or {}, "h_fine": list(h_fine), "pressures": pressures, "travel": i0["travel"],
           "speed": i0["v"], "coarse_ratio": i0["mesh"]["h_coarse"] / i0["mesh"]["h_fine"],
           "flow": i0["mesh"].get("flow", "file"), "sweep": sweep, "fits": [], "curves": [], "extrapolated": {}}
    curves = {}
    for r in records:
        if r["status"] == "ok":
            j, tau = np.asarray(r["result"]["j"], float), np.asarray(r["result"]["tau"], float)
            h, sg = float(r["inputs"]["mesh"]["h_fine"]), float(r["inputs"]["sigma"])
            curves[(h, sg)] = (j, tau)
            rep["curves"].append({"h_fine": h, "sigma": sg, "tau_max": float(tau.max()),
                                  "j50": _mobilised(j, tau, 0.5), "j90": _mobilised(j, tau, 0.9)})
    for h in h_fine:
        sel = [(sg, *curves[(h, sg)]) for sg in pressures if (h, sg) in curves]
        if len(sel) < 2:
            rep["fits"].append({"h_fine": h, "error": "fewer than two normal pressures finished"})
            continue
        sig = np.concatenate([np.full(j.size, sg) for sg, j, _ in sel])
        jj = np.concatenate([j for _, j, _ in sel])
        tt = np.concatenate([t for _, _, t in sel])
        f = F.fit_shear(sig, jj, tt)
        rep["fits"].append({"h_fine": h, **{k: f[k] for k in ("c", "phi", "K")},
                            "ci95": {k: list(f.interval(k)) for k in ("c", "phi", "K")}, "rmse": f.rmse, "r2": f.r2,
                            "warnings": f.warnings})
    good = [fr for fr in rep["fits"] if "K" in fr]
    if len(good) >= 3:
        hs = [fr["h_fine"] for fr in good[-3:]]
        for k in ("c", "phi", "K"):
            rep["extrapolated"][k] = F.richardson(hs, [fr[k] for fr in good[-3:]])
    for sg in pressures:
        rows = sorted((c for c in rep["curves"] if c["sigma"] == sg), key=lambda c: -c["h_fine"])
        if len(rows) >= 3:
            for k in ("tau_max", "j50", "j90"):
                rep["extrapolated"][f"{k}_{sg / 1e3:.0f}kPa"] = F.richardson([c["h_fine"] for c in rows[-3:]],
                                                                           [c[k] for c in rows[-3:]])
    rep["seed_tables"] = {"c": 5.8e3, "phi_deg": 21.6, "K": 43.7e-3, "source": "seed Table 7.2"}
    return _write_study(rep, curves, out_dir, "shear_mesh_study", _plot_shear_mesh_study, _shear_mesh_md)


def _plot_shear_mesh_study(rep, curves, path):
    plt = _pyplot()
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(12, 4.6))
    hs = rep["h_fine"]
    cols = plt.get_cmap("viridis")(np.linspace(0.0, 0.85, len(hs)))
    styles = ("-", "--", ":", "-.")
    for (h, sg), (j, tau) in sorted(curves.items()):
        k = hs.index(h)
        on = j > 0
        a1.semilogx(j[on] * 1e3, tau[on] / 1e3, styles[rep["pressures"].index(sg) % 4], color=cols[k],
                    label=f"h {h * 1e3:g} mm" if sg == rep["pressures"][0] else None)
    for fr in rep["fits"]:
        if "K" in fr:
            a1.axvline(fr["K"] * 1e3, color=cols[hs.index(fr["h_fine"])], lw=0.6, alpha=0.6)
    a1.set_xlabel("wall travel j [mm] (log); vertical lines: fitted K")
    a1.set_ylabel("shear stress tau [kPa]")
    a1.set_title("tau(j) per mesh; line style: normal pressure " +
                 ", ".join(f"{sg / 1e3:.0f}" for sg in rep["pressures"]) + " kPa", fontsize=9)
    a1.legend(fontsize=8)
    good = [fr for fr in rep["fits"] if "K" in fr]
    h = np.array([fr["h_fine"] for fr in good]) * 1e3
    a2.plot(h, [fr["K"] * 1e3 for fr in good], "o-", label="K of eq. 7.2 [mm]")
    for sg in rep["pressures"]:
        rows = sorted((c for c in rep["curves"] if c["sigma"] == sg), key=lambda c: -c["h_fine"])
        a2.plot([c["h_fine"] * 1e3 for c in rows], [c["j90"] * 1e3 for c in rows], "s--", ms=4,
                label=f"j at 90 % of tau_max [mm], {sg / 1e3:.0f} kPa")
    a2.set_xlabel("element size at the shear plane h [mm]")
    a2.set_ylabel("[mm]")
    a2.set_ylim(bottom=0.0)
    a2.set_xlim(left=0.0)
    ax3 = a2.twinx()
    ax3.plot(h, [fr["c"] / 1e3 for fr in good], "^:", color="tab:red", label="c [kPa]")
    ax3.plot(h, [math.degrees(fr["phi"]) for fr in good], "v:", color="tab:purple", label="phi [deg]")
    ax3.set_ylabel("c [kPa], phi [deg]")
    ax3.set_ylim(bottom=0.0)
    l1, n1 = a2.get_legend_handles_labels()
    l2, n2 = ax3.get_legend_handles_labels()
    a2.legend(l1 + l2, n1 + n2, fontsize=7, loc="center right")
    a2.set_title("eq. 7.2 fit per mesh", fontsize=9)
    fig.suptitle(f"Virtual shear box mesh study ({rep['soil_input'].get('file', '')}, h_coarse = "
                 f"{rep['coarse_ratio']:g} h, {rep['travel'] * 1e3:g} mm at {rep['speed']} m/s)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _shear_mesh_md(rep):
    L = ["# Mesh study of the virtual shear box\n",
         f"- soil {rep['soil_input'].get('file', '?')} (flow {rep['flow']}), normal pressures "
         f"{[p / 1e3 for p in rep['pressures']]} kPa, travel {rep['travel'] * 1e3:g} mm at {rep['speed']} m/s, "
         f"h_coarse = {rep['coarse_ratio']:g} h; sweep CPU {rep['sweep']['cpu_s']:.0f} s\n",
         "| h [mm] | sigma [kPa] | elements | energy balance | tau_max [kPa] | j_50 [mm] | j_90 [mm] |",
         "|---|---|---|---|---|---|---|"]
    run = {(r["h_fine"], r["sigma"]): r for r in rep["sweep"]["runs"]}
    for c in sorted(rep["curves"], key=lambda c: (-c["h_fine"], c["sigma"])):
        r = run.get((c["h_fine"], c["sigma"]), {})
        be = r.get("balance_error")
        L.append(f"| {c['h_fine'] * 1e3:g} | {c['sigma'] / 1e3:.0f} | {r.get('elements')} | "
                 f"{'-' if be is None else f'{be:.1e}'} | {c['tau_max'] / 1e3:.2f} | {c['j50'] * 1e3:.4f} | "
                 f"{c['j90'] * 1e3:.4f} |")
    L += ["", "| h [mm] | c [kPa] | phi [deg] | K [mm] (95 %) | RMSE [kPa] |", "|---|---|---|---|---|"]
    for fr in rep["fits"]:
        if "K" in fr:
            lo, hi = fr["ci95"]["K"]
            L.append(f"| {fr['h_fine'] * 1e3:g} | {fr['c'] / 1e3:.3f} | {math.degrees(fr['phi']):.3f} | "
                     f"{fr['K'] * 1e3:.4f} [{lo * 1e3:.4f}, {hi * 1e3:.4f}] | {fr['rmse'] / 1e3:.3g} |")
    st = rep["seed_tables"]
    L.append(f"| seed Table 7.2 | {st['c'] / 1e3:.3g} | {st['phi_deg']:.3g} | {st['K'] * 1e3:.3g} | |")
    L += ["", "| quantity (three finest meshes) | extrapolated to h = 0 | observed order | GCI (finest) | monotone | "
              "reliable |", "|---|---|---|---|---|---|"]
    L += _extrapolated_rows(rep)
    return "\n".join(L) + "\n"


def _clean(o):
    if isinstance(o, dict):
        return {k: _clean(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_clean(v) for v in o]
    if isinstance(o, (np.floating, float)):
        return float(o) if math.isfinite(o) else None
    if isinstance(o, np.integer):
        return int(o)
    return o


def _write_soil(path, soil, source, notes):
    """Write the ``Soil`` file atomically after checking that it reads back as ``soil``."""
    import tomli_w

    d = dataclasses.asdict(soil)
    d["source"], d["notes"] = source, notes
    text = tomli_w.dumps({"soil": d})
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".toml", dir=path.parent)
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
        back = Soil.from_toml(tmp)
        if back != soil:
            raise KimaError(f"{path}: the written soil does not read back unchanged")
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def _plot(fr, path, xvar, group_by, model, rep, title, xlabel, ylabel=None):
    fr.plot(path, xvar, group_by=group_by, model=model, title=title, xlabel=xlabel, ylabel=ylabel,
            group_units={"b": (1e3, "mm"), "v": (1e3, "mm/s"), "sigma": (1e-3, "kPa"), "zA": (1e3, "mm")})
    rep["figures"].append(Path(path).name)


def fit_cycles_reload_ratio(fc, k, n, base):
    """The two-slope reload loop's ratio rho from the loops of :func:`fit_cycles` (docs/model.md).

    Returns ``(FitResult or None, rho to write)``: the fit of :func:`solver.fe.fit.fit_reload_ratio`
    on the loops with the KIMA p_A = k z_A^n and the fitted k_u; the value written is the fit
    when it identifies rho and describes the loop energies (R² >= ``fit.R2_LIMIT``), else
    ``base.reload_ratio`` (fewer than 2 loops, loops that never reach eq. 2.14's zero-stress depth
    where the law has its loss, or a law that does not describe the loops: c_h, fitted to the same
    loops, then stays the file's loop loss alone).
    """
    loops = [{"zA": lp["zA"], "pA": k * lp["zA"] ** n, "z": lp["z"], "W": lp["W"], "v": lp["v"]}
             for lp in fc["paths"]]
    if len(loops) < 2:
        return None, base.reload_ratio
    fr = F.fit_reload_ratio(loops, fc["ku"]["ku"])
    usable = not any(w.startswith(("rho: no loop", "the law does not describe")) for w in fr.warnings)
    return fr, (fr["rho"] if usable else base.reload_ratio)


def _reload_ratio_note(fr, rho):
    """The calibrated file's note on reload_ratio."""
    if fr is None:
        return f"reload_ratio not fitted (fewer than 2 loops): {rho:g}"
    lo, hi = fr.interval("rho")
    txt = (f"reload_ratio (two-slope reload loop) fitted {fr['rho']:.4g} [{lo:.3g}, {hi:.3g}] to "
           f"{fr.data['W'].size} loop energies (relative RMSE {100 * fr.rmse:.3g} %, R² {fr.r2:.3g}), written {rho:.4g}")
    if rho != fr["rho"]:
        txt += " (not identified or not describing the loops: see the fit warnings)"
    if rho < 1.0:
        txt += ("; it and reload_damping were each fitted alone to the same loops: for lift-off cycles they add "
                "up (use reload_damping = 0 with it for the rate-independent law)")
    return txt


def _reload_damping_summary(fc, base):
    """What the loops say about the reload damping: value, form, rate dependence (JSON-able + a note)."""
    fch, feta, rate = fc["ch"], fc["eta"], fc["rate"]
    out = {"ch": None, "ch_ci95": None, "eta": None, "eta_ci95": None, "alpha": None, "alpha_ci95": None,
           "rel_rmse_rate": None, "rel_rmse_rate_independent": None, "verdict": ""}
    if fch is None:
        out["verdict"] = "fewer than 2 loops"
        out["note"] = f"reload_damping not fitted (fewer than 2 loops): {base.reload_damping} s/m from {base.name}"
        return out
    out.update(ch=fch["ch"], ch_ci95=list(fch.interval("ch")), eta=feta["eta"], eta_ci95=list(feta.interval("eta")),
               rel_rmse_rate=fch.rmse, rel_rmse_rate_independent=feta.rmse)
    speeds = sorted({r["v"] for r in fc["loops"]})
    vtxt = "/".join(f"{v:g}" for v in speeds)
    head = (f"reload_damping c_h = {fch['ch']:.4g} s/m [{fch.interval('ch')[0]:.3g}, {fch.interval('ch')[1]:.3g}] "
            f"fitted to {len(fc['loops'])} virtual-test loop energies at {vtxt} m/s")
    if rate is None:
        out["verdict"] = "one plate speed: rate dependence not tested"
        out["note"] = (head + "; one plate speed, so whether the loop loss grows with the rate (as c_h assumes) "
                       f"is not tested; rate-independent form eta = {feta['eta']:.3g} (c_h = eta / v at a vertical "
                       "rate v)")
        return out
    al = rate["alpha"]
    lo, hi = rate.interval("alpha")
    out.update(alpha=al, alpha_ci95=[lo, hi])
    if lo <= 0.0 <= hi and not lo <= 1.0 <= hi:
        out["verdict"] = "rate-independent"
        tail = (f"the loop loss does not grow with the plate speed (W ~ v^{al:.2f}, 95 % [{lo:.2f}, {hi:.2f}]; "
                "Hunt-Crossley's c_h needs ~v^1): c_h is the wrong form for this plastic loop and holds only near "
                f"the test speeds; the rate-independent form eta = {feta['eta']:.3g} [-] (relative loop-energy RMSE "
                f"{100 * feta.rmse:.3g} % against {100 * fch.rmse:.3g} % for c_h) corresponds to c_h = eta / v at a vertical rate v")
    elif lo <= 1.0 <= hi and not lo <= 0.0 <= hi:
        out["verdict"] = "rate-dependent, consistent with c_h"
        tail = f"the loop loss grows with the plate speed as c_h assumes (W ~ v^{al:.2f}, 95 % [{lo:.2f}, {hi:.2f}])"
    else:
        out["verdict"] = "rate dependence not resolved"
        tail = (f"loss-rate exponent {al:.2f} (95 % [{lo:.2f}, {hi:.2f}]) does not decide between a rate-independent "
                f"loop (0) and c_h (1); rate-independent eta = {feta['eta']:.3g}")
    out["note"] = head + "; " + tail
    return out


def _plot_cycles(cyc, fc, k, n, soil, path, rep):
    """Load-unload-reload histories with the calibrated virgin law, eq. 2.14 line and damped loops."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(cyc), figsize=(6.2 * len(cyc), 4.6), squeeze=False)
    ku, ch = fc["ku"]["ku"], soil.reload_damping
    for ax, (case, res) in zip(axes[0], cyc):
        z, p = (np.asarray(res[kk], float) for kk in ("z", "p"))
        ax.plot(z * 1e3, p * 1e-3, "-", color="0.3", lw=1.4, label="virtual test (load-unload-reload)")
        zz = np.linspace(1e-4, z.max(), 200)
        ax.plot(zz * 1e3, (k * zz ** n) * 1e-3, "--", color="C0", label="KIMA virgin law, eq. 2.11 (calibrated)")
        first = True
        for lp in fc["paths"]:
            if lp["v"] != case["v"]:
                continue
            pk = F.reload_line_pressure(lp["zA"], k * lp["zA"] ** n, lp["z"], ku, lp["vn"], ch, k, n)
            ax.plot(lp["z"] * 1e3, pk * 1e-3, "-", color="C3", lw=1.2,
                    label=f"KIMA eq. 2.14 x (1 + c_h v_n), c_h = {ch:.3g} s/m" if first else None)
            first = False
        ax.set_xlabel("plate sinkage z [mm]")
        ax.set_ylabel("plate pressure p [kPa]")
        ax.set_title(f"Repetitive loading, b = {case['b'] * 1e3:.0f} mm, v = {case['v']:g} m/s, "
                     f"k_u = {ku / 1e6:.3g} MPa/m", fontsize=9)
        ax.grid(alpha=0.3)
        ax.set_ylim(bottom=0.0)
        ax.legend(fontsize=7, loc="upper left")
    F.save_png(fig, path)
    rep["figures"].append(Path(path).name)


def _ci_txt(fd, name, scale, digits=4):
    q = fd["params"][name]
    lo, hi = q["ci95"]
    return f"{q['value'] * scale:.{digits}g} [{lo * scale:.{digits}g}, {hi * scale:.{digits}g}]"


def _report_md(rep, f71, fdeep, f72, fku, fwong):
    L = []
    a = L.append
    a("# FE soil calibration report\n")
    a(f"- source: {rep['source']}")
    a(f"- runs: {rep['sweep']['counts']}, sweep wall time {rep['sweep']['wall_s']:.1f} s (CPU time of the runs computed "
      f"now {rep['sweep']['cpu_s']:.1f} s; load average at the end {rep['sweep']['load_average'][0]:.1f}), total "
      f"{rep['wall_s']:.1f} s")
    if rep["sweep"]["failed"]:
        a(f"- **failed runs** ({len(rep['sweep']['failed'])}):")
        for f in rep["sweep"]["failed"]:
            a(f"  - {f['inputs'].get('group')} {({k: v for k, v in f['inputs'].items() if k in ('b', 'v', 'sigma')})}: {f['error']}")
    a("\n## Parameters, 95 % intervals, next to seed Tables 7.1/7.2\n")
    a("| parameter | seed | this calibration (20 mm) | deep | unit |")
    a("|---|---|---|---|---|")
    d71 = rep["fits"]["pressure_sinkage"]
    dd = rep["fits"].get("pressure_sinkage_deep")
    st = rep["seed_tables"]
    for n, sc, unit in (("kc", 1e-3, "kPa/m^(n-1)"), ("kphi", 1e-3, "kPa/m^n"), ("n", 1.0, "-"), ("cs", 1.0, "N s/m")):
        v20 = _ci_txt(d71, n, sc) if n in d71["params"] else "not fitted"
        vd = _ci_txt(dd, n, sc) if dd and n in dd["params"] else "-"
        a(f"| {n} | {st[n] * sc:.4g} | {v20} | {vd} | {unit} |")
    d72 = rep["fits"]["shear"]
    for n, sc, unit, key in (("c", 1e-3, "kPa", "c"), ("phi", 180 / math.pi, "deg", "phi"), ("K", 1e3, "mm", "K")):
        a(f"| {n} | {st[key] * sc:.4g} | {_ci_txt(d72, n, sc)} | | {unit} |")
    a(f"| ku | (not in the seed) | {_ci_txt(rep['fits']['unload_reload'], 'ku', 1e-6)} | | MPa/m |")
    if "reload_damping" in rep["fits"]:
        a(f"| reload_damping c_h | (not in the seed) | {_ci_txt(rep['fits']['reload_damping'], 'ch', 1.0)} | | s/m |")
        a(f"| eta (rate-independent loop) | (not in the seed) | "
          f"{_ci_txt(rep['fits']['reload_loss_rate_independent'], 'eta', 1.0)} | | - |")
    if fwong is not None:
        dw = rep["fits"]["unload_reload_wong"]
        a(f"| ku0 + Au zA | | ku0 {_ci_txt(dw, 'ku0', 1e-6)} MPa/m, Au {_ci_txt(dw, 'Au', 1e-9)} GPa/m² | | |")
    for key, title in (("mesh_check", "20 mm"), ("mesh_check_deep", "deep")):
        mc = rep.get(key)
        if not mc:
            continue
        a(f"\n## Mesh check ({title}): Richardson from the coarser pair, order {mc['order']:g}\n")
        a("| b [mm] | node spacing coarse / fine [mm] | z [mm] | p coarse [kPa] | p fine [kPa] | p extrapolated [kPa] | fine-mesh error [%] |")
        a("|---|---|---|---|---|---|---|")
        for r in mc["rows"]:
            for zq, q in r["points"].items():
                a(f"| {r['b'] * 1e3:.0f} | {r['h_coarse_mesh'] * 1e3:.2f} / {r['h_fine_mesh'] * 1e3:.2f} | {zq} | "
                  f"{q['coarse_Pa'] / 1e3:.1f} | {q['fine_Pa'] / 1e3:.1f} | {q['extrapolated_Pa'] / 1e3:.1f} | "
                  f"{100 * q['fine_error']:+.1f} |")
        if "fit_extrapolated" in mc:
            ff, fe_ = mc["fit_fine_speed"], mc["fit_extrapolated"]
            a(f"\neq. 2.11 at {mc['speed']:g} m/s (c_s fixed): fine mesh k_c {_ci_txt(ff, 'kc', 1e-3)} kPa/m^(n-1), "
              f"k_phi {_ci_txt(ff, 'kphi', 1e-3)} kPa/m^n, n {_ci_txt(ff, 'n', 1.0)}; extrapolated to h = 0: "
              f"k_c {_ci_txt(fe_, 'kc', 1e-3)}, k_phi {_ci_txt(fe_, 'kphi', 1e-3)}, n {_ci_txt(fe_, 'n', 1.0)}.")
    a("\n## Fit quality and identifiability\n")
    a("| fit | points | RMSE | R² | cond | warnings |")
    a("|---|---|---|---|---|---|")
    for k, d in rep["fits"].items():
        rm = (f"{100 * d['rmse']:.3g} % (relative)" if d["law"].startswith("loop energy") else
              f"{d['rmse']:.3g} (ln W)" if d["law"].startswith("ln W") else f"{d['rmse'] / 1e3:.3g} kPa")
        a(f"| {k} ({d['law']}) | {d['n_points']} | {rm} | {d['r2']:.5f} | {d['cond']:.3g} | "
          f"{'; '.join(d['warnings']) or 'none'} |")
    a("\n## Round trip: KIMA laws with the calibrated soil against the virtual-test curves\n")
    a("| group | case | RMS error [kPa] | RMS / max [%] | error at the end [%] |")
    a("|---|---|---|---|---|")
    for r in rep["round_trip"]:
        a(f"| {r['group']} | {r['case']} | {r['rms_Pa'] / 1e3:.3g} | {r['rms_pct_of_max']:.2f} | {r['end_err_pct']:+.2f} |")
    if rep.get("round_trip_extrapolated"):
        a("\n## Round trip against the curves extrapolated to zero element size (the file's k_c, k_φ, n)\n")
        a("| group | case | RMS error [kPa] | RMS / max [%] | error at the end [%] |")
        a("|---|---|---|---|---|")
        for r in rep["round_trip_extrapolated"]:
            a(f"| {r['group']} | {r['case']} | {r['rms_Pa'] / 1e3:.3g} | {r['rms_pct_of_max']:.2f} | {r['end_err_pct']:+.2f} |")
    if rep.get("deep_extrapolation_20mm_soil"):
        a("\n## How far the 20 mm calibration extrapolates (deep plate runs)\n")
        a("| case | error at 20 mm [%] | at 50 mm [%] | at 100 mm [%] |")
        a("|---|---|---|---|")
        for r in rep["deep_extrapolation_20mm_soil"]:
            a(f"| {r['case']} | {r.get('err_pct_at_20mm', float('nan')):+.1f} | {r.get('err_pct_at_50mm', float('nan')):+.1f} | "
              f"{r.get('err_pct_at_100mm', float('nan')):+.1f} |")
    a("\n## Repetitive loading: rut memory and energy per cycle\n")
    a("| v [m/s] | z_A [mm] | p_A [kPa] | rebound depth virtual test [mm] | KIMA eq. 2.14 [mm] | loop energy virtual test [J/m²] | KIMA with the fitted c_h [J/m²] | c_h of this loop alone [s/m] |")
    a("|---|---|---|---|---|---|---|---|")
    for c in rep["cycles"]:
        rb = (f"{c['rebound_depth'] * 1e3:.2f}" if math.isfinite(c["rebound_depth"]) else
              "not reached (p > 0 all the way up)")
        a(f"| {c['v']:g} | {c['zA'] * 1e3:.1f} | {c['pA'] / 1e3:.1f} | {rb} | {c['kima_rebound_depth'] * 1e3:.2f} | "
          f"{c['loop_J_m2']:.2f} ({c['loop_pct_of_reload_work']:.1f} % of the reloading work) | {c['kima_loop_J_m2']:.2f} | "
          f"{c['ch_this_loop']:.3g} |")
    rd = rep["reload_damping"]
    a(f"\nReload damping: {rd['note']}.")
    if "reload_ratio" in rep["fits"]:
        a(f"\nTwo-slope reload loop: reload_ratio = {_ci_txt(rep['fits']['reload_ratio'], 'rho', 1.0)} [-] "
          f"(R² {rep['fits']['reload_ratio']['r2']:.3g}); written: {rep['soil']['reload_ratio']:.4g}.")
    a("\n## Notes\n")
    for n in rep["notes"]:
        a(f"- {n}")
    a("\n## Figures\n")
    for fgr in rep["figures"]:
        a(f"![{fgr}]({fgr})")
    return "\n".join(L) + "\n"
