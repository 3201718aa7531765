"""The virtual soil tests, one run each: the task functions of the calibration sweeps.

:func:`virtual_test` runs one virtual plate test (pressure-sinkage along a depth program:
first loading, unloading, reloading) or one virtual shear box, either in the explicit FE
engine (``runner="fe"``) or with the KIMA soil laws of a ``Soil`` (``runner="analytic"``,
the pipeline self-check). This module determines the runs' results, so its source is part
of the sweep cache key; :mod:`solver.fe.calibrate` (plans, fits, report) is not.

All quantities SI (m, s, Pa, N).
"""

import math
import tempfile
from pathlib import Path

import numpy as np

from ..errors import FEInstabilityError, KimaModeError, KimaValueError
from ..model import Soil
from . import fit as F

__all__ = ["virtual_test", "fe_soil_from_text", "engine", "plate_speed_at"]


def _soilfile():
    try:
        from . import soilfile
    except ImportError as exc:
        raise KimaModeError(f"the FE soil module is not available ({exc}); use --runner analytic for a "
                            "pipeline self-check") from None
    return soilfile


def fe_soil_from_text(text, name="soil.toml", flow="file"):
    """The FE soil (:class:`solver.fe.soilfile.FESoil`) of a file's content, optionally another flow rule."""
    soilfile = _soilfile()
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / name
        p.write_text(text)
        fes = soilfile.load_fe_soil(p)
    return fes if flow in (None, "file") else fes.replace(flow=flow)


# ---------------------------------------------------------------------------------------------
# the task function (one run)


def virtual_test(test, runner, soil, group="", samples=60, mesh=None, **kw):
    """One virtual soil test; the task function of the calibration sweeps.

    Parameters
    ----------
    test : str
        ``"plate"`` (pressure-sinkage along a depth ``program``) or ``"shear"``.
    runner : str
        ``"fe"`` (the FE engine) or ``"analytic"`` (the KIMA laws of a ``Soil``).
    soil : str
        Soil file content (FE soil TOML or ``Soil`` TOML).
    group : str
        Label (``bevameter``, ``deep``, ``cycles``, ``shear``).
    samples : int
        Points of the returned curve per loading phase.
    mesh : dict
        ``h_fine``, ``h_coarse`` [m], ``block`` [m, m, m] (FE runner).
    **kw
        plate: ``b``, ``L`` [m], ``v`` [m/s], ``program`` (target depths [m]);
        shear: ``sigma`` [Pa], ``travel`` [m], ``v`` [m/s].

    Returns
    -------
    dict
        plate: ``z`` [m], ``p`` [Pa], ``phase`` (0 first loading, 2k+1 k-th
        unloading, 2k+2 k-th reloading), ``vn`` (the plate's sinking speed at each
        sample [m/s], > 0 down; FE: also ``travel``, the imposed plate travel [m]); shear: ``j`` [m], ``tau`` [Pa];
        and ``meta`` (run facts: elements, steps, energy balance, ...).
    """
    if runner == "analytic":
        s = _soil_from_text(soil)
        if test == "plate":
            return _analytic_plate(s, kw["b"], kw["L"], kw["v"], kw["program"], samples)
        if test == "shear":
            return _analytic_shear(s, kw["sigma"], kw["travel"], samples)
    elif runner == "fe":
        if test == "plate":
            return _fe_plate(soil, mesh or {}, samples, **kw)
        if test == "shear":
            return _fe_shear(soil, mesh or {}, samples, **kw)
    raise KimaValueError("test", f"unknown virtual test {test!r} / runner {runner!r}")


def _soil_from_text(text):
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "soil.toml"
        p.write_text(text)
        return Soil.from_toml(p)


def _program_path(program, samples):
    """Depth path z(s) through the program's targets with ``samples`` points per leg, and the phase."""
    z, ph, prev = [], [], 0.0
    for k, target in enumerate(program):
        zs = np.linspace(prev, target, samples + 1)[1:]
        z += list(zs)
        ph += [k] * samples
        prev = target
    return np.array(z), np.array(ph)


def _analytic_plate(soil, b, L, v, program, samples):
    """Plate pressure along the program from the KIMA laws.

    Virgin loading: eq. 7.1 at speed ``v``; below the deepest sinkage z_A so far: eq. 2.14 with the
    KIMA reload damping ``(1 + c_h v_n)`` of :func:`solver.fe.fit.reload_line_pressure` (reloading
    at most the virgin k z^n), the plate moving at constant speed ``v`` on every leg and standing
    (v_n = 0, no rate term) at the turning points between legs.
    """
    z, ph = _program_path(program, samples)
    k = soil.k_eq(b)
    zA = 0.0
    p = np.empty_like(z)
    vn = np.empty_like(z)
    prev = 0.0
    turn = np.r_[ph[1:] != ph[:-1], False]  # the last sample of a leg that another leg follows
    for i, zi in enumerate(z):
        down = zi >= prev
        vn[i] = 0.0 if turn[i] else (v if down else -v)
        if zi >= zA and down:
            zA = zi
            p[i] = k * zi ** soil.n + soil.cs * vn[i] / (b * L)  # seed eq. 7.1 (virgin loading at speed v)
        else:  # seed eq. 2.14 with the KIMA reload damping
            p[i] = F.reload_line_pressure(zA, k * zA ** soil.n, zi, soil.ku, vn[i], soil.reload_damping, k, soil.n)
        prev = zi
    return {"z": z, "p": p, "phase": ph, "vn": vn, "meta": {"runner": "analytic"}}


def _analytic_shear(soil, sigma, travel, samples):
    j = np.linspace(0.0, travel, samples + 1)
    tau = F.janosi_shear(sigma, j, soil.c, soil.phi, soil.Kx)  # seed eq. 7.2
    return {"j": j, "tau": tau, "meta": {"runner": "analytic"}}


def engine(name):
    """Import ``solver.fe.<name>``; a missing part is a :class:`KimaModeError` naming it."""
    import importlib

    try:
        return importlib.import_module(f"solver.fe.{name}")
    except ImportError as exc:
        raise KimaModeError(f"FE engine part solver.fe.{name} is not available ({exc})") from None


#: Sinkage over which the plate speed ramps up or down at the ends of each leg [m].
RAMP = 0.001
#: History rows per leg of a plate run.
ROWS_PER_LEG = 400
#: Largest relative energy-balance error of a run whose curve enters a fit (a larger one means the
#: run went unstable without the engine stopping it: the run fails, naming the error).
BALANCE_LIMIT = 0.01


def _require_balanced(error, what, t_end, history=None):
    """Refuse a run whose energy balance does not close (:data:`BALANCE_LIMIT`)."""
    if not float(error) <= BALANCE_LIMIT:
        jump = ""
        if history is not None and "time_s" in history and "internal_J" in history:
            t, e = np.asarray(history["time_s"]), np.asarray(history["internal_J"])
            if t.size > 2:
                k = int(np.argmax(np.diff(e))) + 1
                jump = f"; the largest jump of the internal energy, {np.diff(e)[k - 1]:.4g} J, is at t = {t[k]:.4g} s"
        raise FEInstabilityError(-1, float(t_end), -1, f"{what}: energy balance error {100 * float(error):.3g} % > "
                                 f"{100 * BALANCE_LIMIT:g} % (the run is not valid{jump})")


def _schedule(program, speed, ramp=RAMP):
    """Leg times of a depth program at ``speed`` with half-cosine speed ramps (``ramp`` of travel each end).

    Returns a list of ``(t0, tr, tc, sign)``: start [s], ramp time [s], time at full speed [s] and
    direction (+1 down, -1 up) per leg, and the end time [s].
    """
    legs, t, prev = [], 0.0, 0.0
    for target in program:
        dist = abs(target - prev)
        r = min(ramp, 0.5 * dist)
        tr = 2.0 * r / speed  # a half-cosine ramp of duration tr covers speed tr / 2
        tc = dist / speed - tr
        legs.append((t, tr, tc, 1.0 if target > prev else -1.0))
        t += 2.0 * tr + tc
        prev = target
    return legs, t


def _leg_speed(legs, speed, t):
    """Plate sinking speed [m/s] (> 0 down) at time ``t`` of the schedule."""
    for t0, tr, tc, sgn in legs:
        tau = t - t0
        if 0.0 <= tau < 2.0 * tr + tc:
            if tau < tr:
                f = 0.5 * (1.0 - math.cos(math.pi * tau / tr))
            elif tau < tr + tc:
                f = 1.0
            else:
                f = 0.5 * (1.0 + math.cos(math.pi * (tau - tr - tc) / tr))
            return sgn * speed * f
    return 0.0


def _png_payload(files):
    import base64

    out = {}
    for k, path in (files or {}).items():
        if str(path).endswith(".png") and Path(path).is_file():
            out[Path(path).name] = base64.b64encode(Path(path).read_bytes()).decode()
    return out


def _fe_plate(soil, mesh, samples, b, L, v, program):
    """Virtual plate test in the FE engine along a depth program (:func:`solver.fe.plate.plate_sinkage`).

    Quarter model of the ``block`` (length x width x depth [m]) with symmetry planes, graded hex
    mesh (``h_fine`` under the plate, ``h_coarse`` far away), gravity with the geostatic initial
    stress, a rigid plate ``L`` x ``b`` [m] in penalty contact (Coulomb mu = 0.6, seed section
    5.3) moved at ``v`` [m/s] through the target depths of ``program`` with the speed ramps of
    :func:`solver.fe.plate.sinkage_path`. No mass scaling (refused if the engine reports any).
    The curve is the soil sinkage under the plate (travel minus the penalty intrusion) against
    the plate pressure (force on the whole plate / its area) [Pa].
    """
    P = engine("plate")
    X = engine("explicit")
    fes = fe_soil_from_text(soil, flow=mesh.get("flow", "file"))
    with tempfile.TemporaryDirectory() as d:
        r = P.plate_sinkage(fes, width=b, length=L, speed=v, profile=list(program), kind="3d", quarter=True,
                            h_fine=float(mesh["h_fine"]), h_coarse=float(mesh["h_coarse"]),
                            block=tuple(float(a) for a in mesh.get("block", (1.0, 1.0, 0.5))), gravity=True,
                            progress=False, out=d, name="plate", history_points=ROWS_PER_LEG * len(program))
        X.require_unscaled(r.fe, "FE soil calibration")
        _require_balanced(r.balance["error"], f"plate run b = {b} m, v = {v} m/s, h_fine = {mesh['h_fine']} m",
                          float(r.time_s[-1]), r.fe.history)
        pngs = _png_payload(r.files)
    travel = np.asarray(r.travel_m, float)
    leg = np.zeros(travel.size, dtype=np.int64)
    start, prev = 0, 0.0
    for k, target in enumerate(program):  # leg k ends where the imposed travel reaches its target
        leg[start:] = k
        rest = travel[start:]
        tol = 1e-9 + 1e-6 * abs(target)
        hit = np.flatnonzero(rest >= target - tol) if target > prev else np.flatnonzero(rest <= target + tol)
        start = start + (int(hit[0]) + 1 if hit.size else rest.size)
        prev = target
    fe = r.fe
    meta = {"elements": int(r.n_elements), "steps": int(fe.n_steps), "dt_min_s": float(fe.dt_min),
            "wall_s": float(fe.wall_s), "element_steps_per_s": float(fe.element_steps_per_s),
            "balance_error": float(r.balance["error"]), "energies_J": {k: float(val) for k, val in r.energies.items()
                                                                      if np.isscalar(val)},
            "mass_scale_factor": float(fe.mass_scale_factor), "symmetry": "quarter", "files": pngs,
            "edge": r.params["edge"], "spacing": list(r.params["spacing"]), "edge_rim": float(r.params["edge_rim"])}
    # program legs on the imposed travel; the curve on the soil sinkage
    out = _resample_plate({"z": travel, "p": np.asarray(r.pressure_Pa, float), "leg": leg, "meta": meta},
                          program, samples)
    sink = _resample_plate({"z": travel, "p": np.asarray(r.sinkage_m, float), "leg": leg}, program, samples)
    out["travel"], out["z"] = out["z"], sink["p"]
    out["vn"] = plate_speed_at(P.sinkage_path(list(program), v), out["travel"], out["phase"])
    return out


def plate_speed_at(path, travel, phase):
    """Sinking speed [m/s] (> 0 down) of a plate-run sample from its leg and imposed travel.

    ``path`` is the run's :class:`solver.fe.plate.SinkagePath` (constant speed with half-cosine
    ramps at the ends of every leg); ``travel`` [m] and ``phase`` (leg index) are the samples'.
    """
    t = np.linspace(0.0, path.t_end, 40001)
    s = np.array([path.sinkage(ti) for ti in t])
    vel = np.array([path.velocity(ti) for ti in t])
    leg = np.clip(np.searchsorted(path.starts, t, side="right") - 1, 0, len(path.durations) - 1)
    travel, phase = np.asarray(travel, float), np.asarray(phase)
    out = np.zeros(travel.size)
    for k in np.unique(phase):
        on, sel = leg == k, phase == k
        o = np.argsort(s[on], kind="stable")
        out[sel] = np.interp(travel[sel], s[on][o], vel[on][o])
    return out


class _SurfacePressure:
    """Force provider: a uniform normal pressure on the top face of a mesh, ramped in time.

    ``apply`` adds ``-sigma(t) A_i`` in z to each top node (``A_i`` its share of the top faces [m^2]).
    """

    def __init__(self, msh, nodes, sigma, t_ramp):
        top = np.zeros(msh.X.shape[0], bool)
        top[nodes] = True
        faces = msh.conn[:, 4:8]  # VTK order: nodes 4-7 are the element's top face
        on = np.all(top[faces], axis=1)
        P = msh.X[faces[on]]
        area = 0.5 * np.linalg.norm(np.cross(P[:, 2] - P[:, 0], P[:, 3] - P[:, 1]), axis=1)
        self.area = np.zeros(msh.X.shape[0])
        np.add.at(self.area, faces[on].ravel(), np.repeat(area / 4.0, 4))
        self.idx = np.flatnonzero(self.area > 0)
        self.a = self.area[self.idx]
        self.sigma, self.t_ramp = float(sigma), float(t_ramp)
        self.now = 0.0

    def level(self, t):
        return self.sigma * (0.5 * (1.0 - math.cos(math.pi * min(t / self.t_ramp, 1.0))))

    def apply(self, t, dt, x, v, f):
        self.now = self.level(t)
        f[self.idx, 2] -= self.now * self.a

    def energy(self):
        return {}

    def history(self):
        return {"normal_pressure_Pa": np.array([self.now])}


def _fe_shear(soil, mesh, samples, sigma, travel, v):
    """Virtual shear box in the FE engine: a plane-strain slab of the block's length x depth.

    The block (length x depth of ``block`` [m]) splits at mid-depth into the lower box (side walls
    held in x, bottom fixed) and the upper box, whose side walls move in x at ``v`` [m/s] (tied
    walls, free in z). A uniform normal pressure ``sigma`` [Pa] is ramped onto the top over
    0.05 s and held 0.02 s before the shear starts (1 mm speed ramp). The shear stress on the
    mid-plane is the x reaction of the upper walls over the plane's area; the displacement
    j [m] is the upper walls' travel. The soil is uniform across the box, so plane strain is the
    3-D box with frictionless front and back walls at a hundredth of the cost. No gravity
    (rho g h = 4 kPa at the shear plane against 100-200 kPa).
    """
    X = engine("explicit")
    M = engine("mesh")
    fes = fe_soil_from_text(soil, flow=mesh.get("flow", "file"))
    mat = fes.material()
    Lb, _, D = (float(a) for a in mesh.get("block", (1.0, 1.0, 0.5)))
    hf, hc = float(mesh["h_fine"]), float(mesh["h_coarse"])
    hx = min(hc, 4.0 * hf)
    xs = np.linspace(0.0, Lb, max(4, int(round(Lb / hx))) + 1)
    w = min(4.0 * hf, 0.45 * D)  # fine band around the shear plane, inside the block
    zs = M.graded_axis(-D, 0.0, hf, hc, (-0.5 * D - w, -0.5 * D + w))
    zs = np.unique(np.concatenate([zs, [-0.5 * D]]))
    msh = M.plane_strain_slab(xs, zs)
    thick = float(msh.X[:, 1].max() - msh.X[:, 1].min())
    model = X.FEModel(msh, [mat])
    Xn = msh.X
    side = (np.isclose(Xn[:, 0], 0.0)) | (np.isclose(Xn[:, 0], Lb))
    lower = np.flatnonzero(side & (Xn[:, 2] <= -0.5 * D + 1e-9))
    upper = np.flatnonzero(side & (Xn[:, 2] > -0.5 * D + 1e-9))
    t_n, t_hold = 0.05, 0.02
    t0 = t_n + t_hold
    legs, t_shear = _schedule([travel], v)
    model.fix("zmin").fix(lower, "x")
    model.prescribe_velocity(upper, "x", lambda t: _leg_speed(legs, v, t - t0), name="upper")
    model.probe("upper", upper)
    model.add_provider(_SurfacePressure(msh, msh.node_sets["zmax"], sigma, t_n))
    t_end = t0 + t_shear
    with tempfile.TemporaryDirectory() as d:
        # history rows every ~j_end / (100 samples) of wall travel: the FE box mobilises tau within
        # a fraction of a millimetre, so the start of the curve needs far finer rows than its end
        st = X.ExplicitSettings(t_end=t_end, history_interval=t_end / max(800.0, 100.0 * samples), output_dir=d,
                                name="shear_box", progress=False)
        res = X.run(model, st)
        X.require_unscaled(res, "FE soil calibration")
        _require_balanced(res.energies["balance_error"], f"shear box sigma = {sigma} Pa, h_fine = {hf} m", t_end,
                          res.history)
        pngs = _png_payload(res.files)
    h = res.history
    t = np.asarray(h["time_s"])
    j = np.asarray(h["upper_u_x_m"])
    tau = np.asarray(h["upper_RF_x_N"]) / (Lb * thick)
    on = t >= t0
    j, tau = j[on], tau[on]
    js = shear_samples(travel, samples)
    o = np.argsort(j, kind="stable")
    meta = {"elements": int(msh.conn.shape[0]), "steps": int(res.n_steps), "wall_s": float(res.wall_s),
            "dt_min_s": float(res.dt_min), "balance_error": float(res.energies["balance_error"]),
            "mass_scale_factor": float(res.mass_scale_factor), "model": "plane-strain slab", "files": pngs,
            "normal_pressure_check_Pa": float(np.asarray(h["normal_pressure_Pa"])[-1])}
    return {"j": js, "tau": np.interp(js, j[o], tau[o]), "meta": meta}


def shear_samples(travel, samples):
    """Wall travels j [m] at which a shear-box curve is sampled: ``samples`` equal steps to
    ``travel`` [m] plus ``samples // 2`` geometric steps from ``1e-4 travel`` to the first equal
    step, so that a mobilisation length K far below the equal spacing is resolved (eq. 7.2).

    >>> j = shear_samples(0.08, 60)
    >>> j.size, float(j[0]), round(float(j[1]), 12), float(j[-1])
    (91, 0.0, 8e-06, 0.08)
    """
    even = np.linspace(0.0, travel, samples + 1)
    geo = np.geomspace(1e-4 * travel, travel / samples, samples // 2 + 1)[:-1]
    return np.unique(np.concatenate([even, geo]))


def _resample_plate(out, program, samples):
    """Split an FE history (plate depth z(t), pressure p(t), leg index) into the program's legs.

    Each leg is interpolated onto ``samples`` equally spaced depths from its start to its
    target (the depth is monotone within a leg: imposed plate speed of one sign).
    """
    z = np.asarray(out["z"], float)
    p = np.asarray(out["p"], float)
    leg = np.asarray(out["leg"]) if "leg" in out else None
    zs, ps, phs = [], [], []
    start, prev = 0, 0.0
    for k, target in enumerate(program):
        if leg is not None:
            sel = np.flatnonzero(leg == k)
            if k > 0 and sel.size:  # include the turning point
                sel = np.concatenate([[sel[0] - 1], sel])
        else:
            down = target > prev
            rest = z[start:]
            tol = 1e-9 + 1e-6 * abs(target)
            hit = np.flatnonzero(rest >= target - tol) if down else np.flatnonzero(rest <= target + tol)
            end = start + (hit[0] if hit.size else rest.size - 1)
            sel = np.arange(start, end + 1)
            start = end
        seg_z, seg_p = z[sel], p[sel]
        grid = np.linspace(prev, target, samples + 1)[1:]
        if seg_z.size >= 2:
            o = np.argsort(seg_z, kind="stable")
            zs += list(grid)
            ps += list(np.interp(grid, seg_z[o], seg_p[o]))
            phs += [k] * samples
        prev = target
    return {"z": np.array(zs), "p": np.array(ps), "phase": np.array(phs, dtype=np.int64), "meta": out.get("meta", {})}


