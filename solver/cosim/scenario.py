"""Scenario files (``scenarios/*.toml``): load, run, write results.

A scenario names a rig (``single_wheel_tester``, ``drop_drive``, ``sweep``,
``excavator``), the tire, soil and model options, the master options and,
optionally, a list of variants (each a partial override of those tables).
``run_scenario`` runs every variant and writes ``result.csv``,
``summary.json`` and PNG plots.  The schema is in ``docs/cosim.md`` §3.

>>> kt_at_pressure(1050e3, 700e3, 34e3)
1050000.0
>>> round(kt_at_pressure(1050e3, 500e3, 34e3) / 1e3)    # FE power laws, seed Table 5.10
773
"""

import copy
import json
import math
from dataclasses import fields
from pathlib import Path

import numpy as np

from .._io import read_toml
from ..errors import KimaFileError, KimaValueError
from ..model import _SOIL_UNIT_KEYS, _TIRE_UNIT_KEYS, ModelConfig, Soil, Tire, check_finite
from ..seed_data import rolling_tests
from .backends import DirectTire, FMUTire, fmu_parameters
from .master import MasterConfig, run, step_size_study
from .mechanics import DropDriveTest, Excavator, ExcavatorParams, SingleWheelTester, SweepRig

__all__ = ["load_scenario", "run_scenario", "Scenario", "kt_at_pressure", "measured_rolling_test",
           "build_variant", "steady_values", "RIGS"]

RIGS = ("single_wheel_tester", "drop_drive", "sweep", "excavator")
_SECTIONS = {"scenario", "master", "tire", "soil", "model", "rig", "reference", "variants", "study"}
_MASTER_KEYS = {"macro_step", "coupling", "substeps", "jacobian", "jacobian_interval", "jacobian_decay",
                "record_every", "timing", "compiled", "backend", "fmu"}
_MODEL_KEYS = {"mode", "soil_damping", "n_quad", "braking", "v_eps", "h_max", "memory_dx",
               "memory_cells", "mf_table", "relaxation_length", "relaxation_length_lateral"}
#: ModelConfig fields passed to the FMU as parameters of the same name (when they differ
#: from the ModelConfig default, so that an FMU without them still runs the default model)
_FMU_CONFIG_PARAMETERS = ("relaxation_length", "relaxation_length_lateral")


# ----------------------------------------------------------------------------- tire pressure
def kt_at_pressure(kt_700, pressure, load):
    """Carcass stiffness at another inflation pressure (the tire preset's law, docs/cosim.md §4).

    ``Tire.at_pressure`` (seed Table 5.10 secant stiffness ratio) applied to a
    stiffness given at 700 kPa: K_t(p) = K_t(700) (F/delta)_p / (F/delta)_700.

    Parameters
    ----------
    kt_700 : float
        Stiffness at 700 kPa [N/m].
    pressure : float
        Inflation pressure [Pa]: 500e3 or 700e3 (the FE table's pressures).
    load : float
        Wheel load [N] at which the secant stiffness is taken.

    Returns
    -------
    float
        Stiffness [N/m].
    """
    return float(Tire.bridgestone_10_00_20().replace(Kt=kt_700).at_pressure(pressure, load).Kt)


def measured_rolling_test(load, inflation_pressure):
    """Row of seed ch. 6.4.2 (``measured_rolling_tests.csv``) for a load [N] and pressure [Pa].

    Returns
    -------
    dict or None
        ``Fx_measured`` (resisting force magnitude) [N], ``rut_depth_measured`` [m],
        and the seed's FE values ``Fx_fe``, ``rut_depth_fe``; None if no row matches.
    """
    for t in rolling_tests():
        if abs(t.load_N - load) < 1.0 and abs(t.inflation_Pa - inflation_pressure) < 1.0:
            return {"Fx_measured": t.Fx_measured_N, "rut_depth_measured": t.rut_depth_measured_m,
                    "Fx_fe": t.Fx_fe_N, "rut_depth_fe": t.rut_depth_fe_m,
                    "source": "seed ch. 6.4.2 (measured_rolling_tests.csv)"}
    return None


# ----------------------------------------------------------------------------- loading
class Scenario:
    """A parsed scenario file.

    Attributes
    ----------
    path : Path
    name, rig, description : str
    t_end : float
    base : dict
        The tables ``master``, ``tire``, ``soil``, ``model``, ``rig``, ``reference``.
    variants : list of (name, dict)
        Variant name and its merged tables.
    """

    def __init__(self, path, data):
        self.path = Path(path)
        sc = data.get("scenario", {})
        self.name = str(sc.get("name", self.path.stem))
        self.rig = sc.get("rig")
        if self.rig not in RIGS:
            raise KimaFileError(f"{path}: [scenario] rig must be one of {RIGS}, got {self.rig!r}")
        self.description = str(sc.get("description", ""))
        self.t_end = check_finite("scenario.t_end", sc.get("t_end", 0.0))
        if self.t_end <= 0:
            raise KimaFileError(f"{path}: [scenario] t_end must be > 0 s")
        self.steady_window = sc.get("steady_window")
        self.assumptions = sc.get("assumptions", [])
        self.base = {k: dict(data.get(k, {})) for k in ("master", "tire", "soil", "model", "rig", "reference",
                                                      "study")}
        self.variants = []
        raw = data.get("variants", [])
        if not isinstance(raw, list):
            raise KimaFileError(f"{path}: [[variants]] must be an array of tables")
        if not raw:
            self.variants.append(("base", copy.deepcopy(self.base)))
        for i, var in enumerate(raw):
            if "name" not in var:
                raise KimaFileError(f"{path}: variants[{i}] needs a name")
            merged = copy.deepcopy(self.base)
            for key, val in var.items():
                if key == "name":
                    continue
                if key not in merged or not isinstance(val, dict):
                    raise KimaFileError(f"{path}: variants[{i}].{key}: unknown table")
                merged[key].update(val)
            self.variants.append((str(var["name"]), merged))
        names = [n for n, _ in self.variants]
        if len(set(names)) != len(names):
            raise KimaFileError(f"{path}: variant names must be unique, got {names}")
        for name, tables in self.variants:
            build_variant(self, tables, check_only=True, label=f"{path}: variant {name!r}")


def load_scenario(path):
    """Read and validate a scenario TOML file.

    Raises
    ------
    KimaFileError
        Missing file, invalid TOML, unknown table or key (the message names it).
    KimaValueError
        An out-of-range value (the field is named).
    """
    path = Path(path)
    data = read_toml(path, "scenario file")
    unknown = set(data) - _SECTIONS
    if unknown:
        raise KimaFileError(f"{path}: unknown table(s) {sorted(unknown)}")
    return Scenario(path, data)


def _tire_from(tab, label, load_hint):
    tab = dict(tab)
    preset = tab.pop("preset", "bridgestone_10_00_20")
    scaling = tab.pop("kt_pressure_scaling", None)
    if preset != "bridgestone_10_00_20":
        raise KimaFileError(f"{label}: [tire] preset must be 'bridgestone_10_00_20', got {preset!r}")
    base = Tire.bridgestone_10_00_20()
    kw = _convert(tab, _TIRE_UNIT_KEYS, {f.name for f in fields(Tire)}, f"{label}: [tire]")
    tire = base.replace(**kw)
    if scaling is not None:
        if scaling != "fe_table_5.10":
            raise KimaFileError(f"{label}: [tire] kt_pressure_scaling must be 'fe_table_5.10', got {scaling!r}")
        if "Kt" in kw:
            raise KimaFileError(f"{label}: [tire] give either Kt or kt_pressure_scaling, not both")
        preset = base.at_pressure(tire.inflation_pressure, load_hint)
        tire = tire.replace(Kt=preset.Kt, **({} if "Dt" in kw else {"Dt": preset.Dt}))
    return tire


_SOIL_PRESETS = Soil.presets()


def _soil_from(tab, label, base_dir):
    """The scenario's soil: ``preset = NAME`` or ``file = PATH`` (a ``Soil`` property file such as
    ``kima fe calibrate`` writes; relative to the scenario file's folder), plus overrides."""
    tab = dict(tab)
    preset = tab.pop("preset", None)
    file = tab.pop("file", None)
    if preset is not None and file is not None:
        raise KimaFileError(f"{label}: [soil] give either preset or file, not both")
    if preset is None and file is None:  # the soil is never a silent default
        raise KimaFileError(f"{label}: [soil] preset or file missing: name the soil the values change, a "
                            f"preset {sorted(_SOIL_PRESETS)} or file = a Soil property file")
    kw = _convert(tab, _SOIL_UNIT_KEYS, {f.name for f in fields(Soil)}, f"{label}: [soil]")
    if file is not None:
        if not isinstance(file, str) or not file:
            raise KimaFileError(f"{label}: [soil] file must be a path (string), got {file!r}")
        path = Path(file) if Path(file).is_absolute() else Path(base_dir) / file
        if not path.is_file():
            raise KimaFileError(f"{label}: [soil] file {str(path)!r} does not exist")
        return Soil.from_toml(path).replace(**kw)
    if preset not in _SOIL_PRESETS:
        raise KimaFileError(f"{label}: [soil] preset must be one of {sorted(_SOIL_PRESETS)}, got {preset!r}")
    return _SOIL_PRESETS[preset](**kw)


def _convert(tab, unit_keys, allowed, label):
    out = {}
    for key, val in tab.items():
        if key in unit_keys:
            si, factor = unit_keys[key]
            if si in tab:
                raise KimaFileError(f"{label}: both {key!r} and {si!r} given")
            out[si] = check_finite(key, val) * factor
        elif key in allowed and key != "name":
            out[key] = val
        else:
            raise KimaFileError(f"{label}: unknown key {key!r}")
    return out


def _check_keys(tab, allowed, label):
    bad = set(tab) - set(allowed)
    if bad:
        raise KimaFileError(f"{label}: unknown key(s) {sorted(bad)}")


_RIG_KEYS = {
    "single_wheel_tester": {"load", "speed", "mass", "t_settle", "t_ramp", "c_carrier", "drive_torque"},
    "drop_drive": {"load", "torque", "lateral_force", "t_drive", "mass", "carrier_speed", "t_carrier_ramp"},
    "sweep": {"load", "omega", "vx", "slips", "vy", "slip_angles_deg", "mass", "c_carrier", "t_settle",
              "t_ramp"},
    "excavator": {"drive_torque", "t_drive", "t_drive_ramp", "v_set", "v_band", "steer_deg", "t_steer",
                  "t_steer_ramp", "shared_ruts"} | {f.name for f in fields(ExcavatorParams)} - {"r", "wheel_Iy"},
}


def sweep_points(rig, r):
    """Imposed (load, vx, vy, omega, slip_nominal, slip_angle_nominal) arrays of a sweep rig table.

    Longitudinal points come from ``vx`` [m/s] or ``slips`` (converted with
    the unloaded radius r: driving vx = r omega (1 - i), braking
    vx = r omega / (1 + i), seed eq. 4.22); lateral points from ``vy`` or
    ``slip_angles_deg`` (vy = vx tan alpha, eq. 4.25).  The grid is the product
    loads x longitudinal x lateral.
    """
    omega = check_finite("rig.omega", rig.get("omega", 2.0))
    loads = np.atleast_1d(np.asarray(rig.get("load", 30e3), float))
    if "vx" in rig and "slips" in rig:
        raise KimaValueError("rig.slips", "give vx or slips, not both")
    if "slips" in rig:
        slips = np.atleast_1d(np.asarray(rig["slips"], float))
        if np.any(slips <= -1.0) or np.any(slips >= 1.0):
            raise KimaValueError("rig.slips", "must be in (-1, 1)")
        vxs = np.where(slips >= 0, r * omega * (1 - slips), r * omega / (1 + slips))
    else:
        vxs = np.atleast_1d(np.asarray(rig.get("vx", [1.05]), float))
        slips = np.where(r * omega >= vxs, 1 - vxs / (r * omega), r * omega / np.maximum(vxs, 1e-9) - 1)
    if "vy" in rig and "slip_angles_deg" in rig:
        raise KimaValueError("rig.slip_angles_deg", "give vy or slip_angles_deg, not both")
    lat_vy = "vy" in rig
    lat = np.atleast_1d(np.asarray(rig.get("vy", rig.get("slip_angles_deg", [0.0])), float))
    if not lat_vy and np.any(np.abs(lat) >= 89.0):
        raise KimaValueError("rig.slip_angles_deg", "must be below 89 deg in magnitude")
    L, X, A = np.meshgrid(loads, np.arange(vxs.size), np.arange(lat.size), indexing="ij")
    L, X, A = L.ravel(), X.ravel(), A.ravel()
    vx = vxs[X]
    vy = lat[A] if lat_vy else vx * np.tan(np.radians(lat[A]))
    alpha = np.arctan2(vy, np.abs(vx))
    return L, vx, vy, np.full(L.size, omega), slips[X], alpha


def build_variant(scn, tables, check_only=False, label=None, backend=None, fmu=None, macro_step=None):
    """Turn merged tables into (mechanics, tire list factory, master config, extras).

    Returns
    -------
    dict
        ``mech``, ``tire``, ``soil``, ``model`` (ModelConfig or 'mf'), ``master``
        (MasterConfig), ``backend``, ``make_tires`` (callable -> list of backends).
    """
    label = label or str(scn.path)
    m = dict(tables["master"])
    _check_keys(m, _MASTER_KEYS, f"{label}: [master]")
    backend = backend or m.pop("backend", "fmu")
    m.pop("backend", None)
    fmu_path = fmu or m.pop("fmu", None)
    m.pop("fmu", None)
    if backend not in ("fmu", "direct"):
        raise KimaValueError("master.backend", f"must be 'fmu' or 'direct', got {backend!r}")
    if macro_step is not None:
        m["macro_step"] = macro_step
    master = MasterConfig(**m)
    rig = dict(tables["rig"])
    _check_keys(rig, _RIG_KEYS[scn.rig], f"{label}: [rig]")
    for key, val in rig.items():  # numbers (or lists of numbers) only: "34e3" is not converted
        if key != "shared_ruts" and any(isinstance(v, (str, bool)) for v in np.atleast_1d(np.asarray(val, object))):
            raise KimaFileError(f"{label}: [rig] {key} must be a number (or a list of numbers), got {val!r}")
    load_hint = float(np.max(np.atleast_1d(rig.get("load", 30e3)))) if scn.rig != "excavator" else 43e3
    tire = _tire_from(tables["tire"], label, load_hint)
    soil = _soil_from(tables["soil"], label, scn.path.parent)
    mod = dict(tables["model"])
    _check_keys(mod, _MODEL_KEYS, f"{label}: [model]")
    mode = mod.pop("mode", "deformable")
    mf_table = mod.pop("mf_table", None)
    if mode not in ("rigid", "deformable", "mf"):
        raise KimaValueError("model.mode", f"must be rigid, deformable or mf, got {mode!r}")
    config = ModelConfig(mode="rigid" if mode == "mf" else mode, **mod)
    if mode == "mf" and backend == "direct":
        raise KimaValueError("master.backend", "MF mode runs only through the FMU (backend = 'fmu')")
    r = tire.r
    if scn.rig == "single_wheel_tester":
        mech = SingleWheelTester(r=r, Iy=tire.Iy, **rig)
    elif scn.rig == "drop_drive":
        mech = DropDriveTest(r=r, Iy=tire.Iy, **rig)
    elif scn.rig == "sweep":
        L, vx, vy, om, _, _ = sweep_points(rig, r)
        mech = SweepRig(L, vx, vy, om, r=r, **{k: rig[k] for k in ("mass", "c_carrier", "t_settle", "t_ramp")
                                             if k in rig})
    else:
        pk = {k: rig.pop(k) for k in list(rig) if k in {f.name for f in fields(ExcavatorParams)}}
        steer = math.radians(rig.pop("steer_deg", 15.0))
        mech = Excavator(ExcavatorParams(r=r, wheel_Iy=tire.Iy, **pk), steer=steer, **rig)
    out = {"mech": mech, "tire": tire, "soil": soil, "mode": mode, "config": config, "master": master,
           "backend": backend, "mf_table": mf_table, "fmu": fmu_path}
    if check_only:
        return out
    if backend == "fmu":
        missing = _fmu_lacks(fmu_path, config)
        if missing:  # an FMU built before these parameters existed: run the model it wraps
            backend = out["backend"] = "direct"
            out["backend_note"] = (f"KimaTire.fmu has no parameter(s) {missing}: the variant ran on the direct "
                                   "TireModel (the model the FMU wraps)")

    tracks = mech.rut_tracks if getattr(mech, "shared_ruts", False) else None

    def make_tires(pool=None):
        names = mech.wheel_names
        if backend == "direct":
            tires = [DirectTire(tire, soil, config, name=n) for n in names]
            if tracks:  # the first tire on a track owns its rut memory, the others run in it
                first = {}
                for t, track in zip(tires, tracks):
                    if track in first:
                        t.share_rut_memory(first[track])
                    first.setdefault(track, t)
            return tires
        from .backends import find_fmu

        path = find_fmu(fmu_path)
        params = fmu_parameters(tire, soil, mode, config.soil_damping, mf_table)
        default = ModelConfig()
        for key in _FMU_CONFIG_PARAMETERS:
            if key not in params and getattr(config, key) != getattr(default, key):
                params[key] = float(getattr(config, key))
        if tracks:   # instances with one rut_group share a rut memory (unique per run in this process)
            tag = f"{scn.name}:{label}:{id(mech):x}"
            return [FMUTire(path, dict(params, rut_group=f"{tag}:{track}"), name=n)
                    for n, track in zip(names, tracks)]
        return [FMUTire(path, params, name=n) for n in names]

    out["make_tires"] = make_tires
    return out


def _fmu_lacks(fmu_path, config):
    """Names of the non-default ModelConfig parameters (``_FMU_CONFIG_PARAMETERS``) the FMU does not declare."""
    default = ModelConfig()
    wanted = [k for k in _FMU_CONFIG_PARAMETERS if getattr(config, k) != getattr(default, k)]
    if not wanted:
        return []
    from .backends import find_fmu, open_fmu

    md, _ = open_fmu(find_fmu(fmu_path))
    names = {v.name for v in md.modelVariables}
    return [k for k in wanted if k not in names]


# ----------------------------------------------------------------------------- running
_STEADY = ("Fx", "Fy", "Fz", "My", "Mz", "Rc", "sinkage", "rut_depth", "slip", "slip_angle", "deflection",
           "contact_length")


def steady_values(res, wheel, t0, t1=None):
    """Means of the main outputs of one wheel over [t0, t1] (SI)."""
    return {k: res.mean(f"{wheel}.{k}", t0, t1) for k in _STEADY}


#: the steady-state criterion of a drive-off (issue text, docs/cosim.md "drive-off"): these channels
#: stay within STEADY_TOL of their mean over the last STEADY_LAST seconds
STEADY_CHANNELS = ("Fx", "Fy", "sinkage")
STEADY_TOL = 0.05
STEADY_LAST = 0.3


def steady_band(res, wheel, t0, t1, channels=STEADY_CHANNELS):
    """Largest relative deviation from the mean of each channel of ``wheel`` over [t0, t1] [-].

    Returns
    -------
    dict
        channel -> max |y - mean| / |mean| (inf when the mean is 0 and y varies).
    """
    w = res.window(t0, t1)
    out = {}
    for ch in channels:
        y = res[f"{wheel}.{ch}"][w]
        m = float(np.mean(y))
        dev = float(np.max(np.abs(y - m)))
        out[ch] = dev / abs(m) if m != 0.0 else (0.0 if dev == 0.0 else math.inf)
    return out


def _steady_state_check(v, st, speed):
    """KIMA's steady_state at the run's mean load, slip and slip angle, against the run's means."""
    from ..kima import steady_state

    if v["mode"] == "mf":
        return None
    ss = steady_state(v["tire"], v["soil"], st["Fz"], slip=st["slip"], slip_angle=st["slip_angle"], speed=speed,
                      config=v["config"], allow_clamped=True)
    return {"speed": speed, "slip": st["slip"], "slip_angle": st["slip_angle"], "clamped": bool(ss.clamped),
            **{f"{k}_steady_state": float(getattr(ss, k)) for k in ("Fx", "Fy", "My", "sinkage")}}


def _default_window(scn, t_end):
    if scn.steady_window:
        a, b = scn.steady_window
        return float(a), float(b)
    return 0.75 * t_end, t_end


def _summarise(scn, v, res, t_end):
    mech = v["mech"]
    w0, w1 = _default_window(scn, t_end)
    out = {"steady_window_s": [w0, w1], "wall_s": res.wall, "real_time_factor": res.real_time_factor,
           "tire_time_s": res.tire_time if res.meta.get("timing", True) else None,
           "macro_step_s": res.meta["macro_step"], "coupling": res.meta["coupling"],
           "energy": res.meta["energy"]}
    if scn.rig == "single_wheel_tester":
        st = steady_values(res, "wheel", w0, w1)
        out["steady"] = st
        tire = v["tire"]
        meas = measured_rolling_test(mech.load, tire.inflation_pressure)
        if meas:
            fx_model = -st["Fx"]
            out["measured"] = meas
            out["comparison"] = {
                "resisting_force_model_N": fx_model,
                "resisting_force_measured_N": meas["Fx_measured"],
                "resisting_force_rel_error": (fx_model - meas["Fx_measured"]) / meas["Fx_measured"],
                "rut_depth_model_m": st["rut_depth"],
                "rut_depth_measured_m": meas["rut_depth_measured"],
                "rut_depth_rel_error": (st["rut_depth"] - meas["rut_depth_measured"]) / meas["rut_depth_measured"],
                "note": "model Fx < 0 resists the push; compared as -Fx with the measured resisting force",
            }
    elif scn.rig == "drop_drive":
        t1 = mech.t_drive
        out["phase1"] = steady_values(res, "wheel", 0.8 * t1, t1)
        out["phase2"] = steady_values(res, "wheel", t1 + 0.7 * (t_end - t1), t_end)
        out["phase2"]["vx_end"] = float(res["dof.vx"][-1])
        out["phase2"]["vy_end"] = float(res["dof.vy"][-1])
        out["oscillation"] = oscillation_metrics(res, "wheel.sinkage", 0.0, t1)
        band = steady_band(res, "wheel", t_end - STEADY_LAST, t_end)
        out["phase2"]["steady_band_last_0.3s"] = band
        out["phase2"]["steady_reached"] = bool(max(band.values()) <= STEADY_TOL)
        if mech.carrier_speed is not None:   # the steady state at the run's slip and slip angle
            st = steady_values(res, "wheel", t_end - STEADY_LAST, t_end)
            out["phase2"]["steady_state_check"] = _steady_state_check(v, st, mech.carrier_speed)
        out["steady"] = out["phase2"]
    elif scn.rig == "sweep":
        rows = []
        for i, w in enumerate(mech.wheel_names):
            st = steady_values(res, w, w0, w1)
            st.update(point=w, load=float(mech.load[i]), vx=float(mech.vx[i]), vy=float(mech.vy[i]),
                      omega=float(mech.omega[i]))
            rows.append(st)
        out["points"] = rows
    else:
        st = {w: steady_values(res, w, w0, w1) for w in mech.wheel_names}
        out["wheels"] = st
        ch = {c: res.mean(c, w0, w1) for c in ("Fz_front", "Fz_rear", "Fz_left", "Fz_right", "pitch", "roll")}
        ch["speed_end"] = float(res["dof.ux"][-1])
        ch["yaw_rate_end"] = float(res["dof.yaw_rate"][-1])
        out["body"] = ch
        out["steady"] = {k: float(np.mean([st[w][k] for w in mech.wheel_names])) for k in _STEADY}
        t_static = mech.t_drive
        out["static"] = {c: res.mean(c, 0.7 * t_static, t_static) for c in ("Fz_front", "Fz_rear")}
        if res.meta.get("timing", True):
            out["per_fmu_time_share"] = {w: s / res.wall for w, s in res.tire_time.items()}
    return out


def oscillation_metrics(res, channel, t0, t1, band=0.02):
    """Overshoot, amplitude and settling time of a channel's response on [t0, t1].

    Returns
    -------
    dict
        ``final`` (mean of the last 20 %), ``peak``, ``overshoot`` (peak - final),
        ``amplitude`` (half the peak-to-peak after the first peak), and
        ``settling_time`` (last time the channel is outside final +- band |final|) [s].
    """
    w = res.window(t0, t1)
    t, y = res.t[w], res[channel][w]
    n = len(y)
    final = float(np.mean(y[int(0.8 * n):]))
    ipk = int(np.argmax(y))
    after = y[ipk:]
    outside = np.abs(y - final) > band * abs(final)
    ts = float(t[outside][-1] - t0) if np.any(outside) else 0.0
    return {"final": final, "peak": float(y[ipk]), "overshoot": float(y[ipk] - final),
            "amplitude": float(0.5 * (after.max() - after.min())), "settling_time": ts}


def with_soil(scn, soil):
    """A copy of scenario ``scn`` whose variants all run on ``soil``.

    ``soil`` (str or Path) is a preset name or a ``Soil`` property file; it replaces each variant's
    ``[soil] preset``/``file``, the variants' soil overrides stay.  Every variant is validated again.
    """
    key = "preset" if str(soil) in _SOIL_PRESETS else "file"
    value = str(soil) if key == "preset" else str(Path(soil).resolve())
    new = copy.copy(scn)
    new.variants = []
    for name, tables in scn.variants:
        t = copy.deepcopy(tables)
        t["soil"] = {k: v for k, v in t["soil"].items() if k not in ("preset", "file")}
        t["soil"][key] = value
        build_variant(new, t, check_only=True, label=f"--soil {soil}: variant {name!r}")
        new.variants.append((name, t))
    return new


def run_scenario(path, out_dir=None, backend=None, fmu=None, macro_step=None, progress=True, plots=True,
                 step_study=False, ssp=False, soil=None):
    """Run every variant of a scenario; write ``result.csv``, ``summary.json`` and plots.

    Parameters
    ----------
    path : str or Path
        Scenario TOML.
    out_dir : str or Path, optional
        Output folder (created); nothing is written when None.
    backend : str, optional
        ``"fmu"`` or ``"direct"`` (overrides ``[master] backend``).
    fmu : str or Path, optional
        FMU file (default: built ``dist/KimaTire.fmu``).
    macro_step : float, optional
        Overrides ``[master] macro_step`` [s].
    progress : bool
        tqdm progress bars.
    plots : bool
        Write PNG plots.
    step_study : bool
        Also rerun the first variant at h, h/2, h/4 and report the steady changes.
    ssp : bool
        Excavator only: also write the system as an SSP (``DIR/excavator_ssp``, ``.ssp``), run it
        with libcosim and compare with the fmpy master in Jacobi mode (``ssp_comparison`` in the summary).
    soil : str or Path, optional
        A soil preset name or ``Soil`` property file (e.g. written by ``kima fe calibrate``) for every
        variant, replacing the scenario's ``[soil] preset``/``file`` (see :func:`with_soil`).

    Returns
    -------
    dict
        The summary (also written as ``summary.json``), with ``results``
        (variant -> :class:`Result`) added (not serialised).
    """
    scn = load_scenario(path) if not isinstance(path, Scenario) else path
    if soil is not None:
        scn = with_soil(scn, soil)
    summary = {"scenario": scn.name, "rig": scn.rig, "description": scn.description,
               "file": str(scn.path), "t_end_s": scn.t_end, "assumptions": scn.assumptions, "variants": {}}
    results = {}
    pool = {}
    for name, tables in scn.variants:
        v = build_variant(scn, tables, backend=backend, fmu=fmu, macro_step=macro_step)
        cfg = v["master"].replace(progress=progress)
        key = _pool_key(v)
        tires = pool.get(key)
        if tires is None:
            tires = v["make_tires"]()
            pool[key] = tires
        res = run(v["mech"], tires, scn.t_end, cfg, progress_desc=f"{scn.name}:{name}")
        res.meta.update(variant=name, backend=v["backend"], mode=v["mode"])
        results[name] = (v, res)
        s = _summarise(scn, v, res, scn.t_end)
        s.update(backend=v["backend"], mode=v["mode"], soil_damping=v["config"].soil_damping,
                 relaxation_length=v["config"].relaxation_length,
                 relaxation_length_lateral=v["config"].relaxation_length_lateral,
                 tire={"Kt": v["tire"].Kt, "Dt": v["tire"].Dt, "inflation_pressure": v["tire"].inflation_pressure},
                 soil=v["soil"].name)
        if "backend_note" in v:
            s["backend_note"] = v["backend_note"]
        summary["variants"][name] = s
    if len(results) == 1:
        only = next(iter(summary["variants"].values()))
        for k in ("steady", "measured", "comparison"):
            if k in only:
                summary[k] = only[k]
    if scn.rig == "drop_drive":
        summary["damping_effect"] = _damping_effect(summary["variants"])
    if step_study:
        summary["step_size_study"] = _step_study(scn, backend, fmu, pool)
    if ssp:
        if scn.rig != "excavator" or out_dir is None:
            raise KimaValueError("ssp", "the SSP export needs an excavator scenario and an output folder")
        from .backends import find_fmu
        from .ssp import body_config, compare_with_master

        v, _ = next(iter(results.values()))
        relax = {k: getattr(v["config"], k) for k in ("relaxation_length", "relaxation_length_lateral")
                 if getattr(v["config"], k) > 0.0}
        cmp_ = compare_with_master(out_dir, find_fmu(fmu), v["tire"], v["soil"], body_config(v["mech"]),
                                   t_end=scn.t_end, step=v["master"].macro_step, mode=v["mode"],
                                   record_every=v["master"].record_every, soil_damping=v["config"].soil_damping,
                                   extra_params=relax)
        summary["ssp_comparison"] = cmp_
    for tires in pool.values():
        for t in tires:
            t.close()
    if out_dir is not None:
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        _write_csv(out / "result.csv", results)
        with open(out / "summary.json", "w") as fh:
            json.dump(_jsonable(summary), fh, indent=1)
        if plots:
            from .plotting import plot_scenario

            summary["plots"] = [str(p) for p in plot_scenario(scn, results, summary, out)]
            with open(out / "summary.json", "w") as fh:
                json.dump(_jsonable(summary), fh, indent=1)
    summary["results"] = {k: r for k, (_, r) in results.items()}
    return summary


def _damping_effect(variants):
    out = {}
    for mode in ("rigid", "deformable"):
        d = [s for s in variants.values() if s["mode"] == mode and s["soil_damping"]]
        u = [s for s in variants.values() if s["mode"] == mode and not s["soil_damping"]]
        if d and u:
            od, ou = d[0]["oscillation"], u[0]["oscillation"]
            out[mode] = {"overshoot_damped_m": od["overshoot"], "overshoot_undamped_m": ou["overshoot"],
                         "settling_damped_s": od["settling_time"], "settling_undamped_s": ou["settling_time"],
                         "amplitude_damped_m": od["amplitude"], "amplitude_undamped_m": ou["amplitude"],
                         "damping_reduces_overshoot": od["overshoot"] < ou["overshoot"],
                         "damping_shortens_settling": od["settling_time"] <= ou["settling_time"]}
    return out


def _pool_key(v):
    """Variants with equal keys can reuse one set of tire instances (reset between runs)."""
    return (v["backend"], v["mode"], v["tire"], v["soil"], v["config"], v["mf_table"], v["mech"].wheel_names,
            getattr(v["mech"], "shared_ruts", False))


def _step_study(scn, backend, fmu, pool):
    name, tables = scn.variants[0]
    h0 = MasterConfig(**{k: v for k, v in tables["master"].items() if k not in ("backend", "fmu")}).macro_step

    def one(h):
        v = build_variant(scn, tables, backend=backend, fmu=fmu, macro_step=h)
        key = _pool_key(v)
        tires = pool.get(key) or v["make_tires"]()
        pool[key] = tires
        res = run(v["mech"], tires, scn.t_end, v["master"].replace(progress=False))
        w0, w1 = _default_window(scn, scn.t_end)
        wheel = v["mech"].wheel_names[0]
        return {k: res.mean(f"{wheel}.{k}", w0, w1) for k in ("Fx", "Fz", "sinkage")}

    return step_size_study(one, (h0, h0 / 2, h0 / 4), ("Fx", "Fz", "sinkage"))


def _write_csv(path, results):
    multi = len(results) > 1
    first = True
    with open(path, "w") as fh:
        for name, (_, res) in results.items():
            cols = ["time"] + res.columns()
            if first:
                fh.write(",".join((["variant"] if multi else []) + cols) + "\n")
                first = False
            arr = np.column_stack([res.t] + [res.data[c] for c in res.columns()])
            pre = f"{name}," if multi else ""
            for row in arr:
                fh.write(pre + ",".join(f"{x:.9g}" for x in row) + "\n")


def _jsonable(obj):
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items() if k != "results"}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, (np.floating, float)):
        v = float(obj)
        return v if math.isfinite(v) else None
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    return obj
