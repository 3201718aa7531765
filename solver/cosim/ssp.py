"""The excavator system as an SSP (``SystemStructure.ssd``), run with libcosim.

The SSP holds four ``KimaTire.fmu`` components (FL, FR, RL, RR) with their
physical parameters as inline parameter bindings, and one ``ExcavatorBody``
FMU (a pythonfmu wrapper of :class:`solver.cosim.mechanics.Excavator`, built
by :func:`solver.fmu.build.build_body` from ``fmu_src/ExcavatorBody.py``).  libcosim's fixed-step algorithm
steps all units in parallel from the values at t_n, i.e. the fmpy master's
``coupling="jacobi"`` with ``jacobian="fixed"`` - the two runs then do the same
arithmetic and agree to round-off, which :func:`compare_with_master` checks.

The body FMU imports ``solver.cosim`` from the source checkout given in its
``python_path`` parameter: it is a test harness, not a portable FMU.
"""

import json
import shutil
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from ..errors import KimaFileError, KimaValueError
from .backends import OUTPUTS, fmu_parameters
from .coupling import Coupler
from .master import MasterConfig, run
from .mechanics import Excavator, ExcavatorParams

__all__ = ["BodyCore", "build_body_fmu", "write_excavator_ssp", "run_ssp", "compare_with_master",
           "excavator_from_config", "body_config", "DEFAULT_FIXED_JACOBIAN"]

#: Conservative fixed tire Jacobian (dFx/dvx, dFy/dvy, dFz/dvz, dMy/domega) for the Jacobi/SSP runs:
#: large enough that the one-step-lagged coupling stays stable near standstill (docs/cosim.md §5).
DEFAULT_FIXED_JACOBIAN = (-3e6, -3e6, -2e5, -1e7)

_REPO = Path(__file__).resolve().parents[2]
_WHEELS = ("FL", "FR", "RL", "RR")
NS = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
      "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
      "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues"}


def excavator_from_config(cfg):
    """Excavator model from a config dict ``{"params": {...}, "drive": {...}}``."""
    return Excavator(ExcavatorParams(**cfg.get("params", {})), **cfg.get("drive", {}))


def body_config(mech, fixed_jacobian=DEFAULT_FIXED_JACOBIAN):
    """Config dict of an :class:`Excavator` for :class:`BodyCore` / the body FMU."""
    import dataclasses

    drive = {k: getattr(mech, k) for k in ("drive_torque", "t_drive", "t_drive_ramp", "v_set", "v_band", "steer",
                                           "t_steer", "t_steer_ramp")}
    return {"params": dataclasses.asdict(mech.p), "drive": drive, "fixed_jacobian": list(fixed_jacobian)}


class BodyCore:
    """The body side of the Jacobi coupling (same arithmetic as :func:`solver.cosim.master.run`).

    Parameters
    ----------
    cfg : dict
        ``params`` (ExcavatorParams fields), ``drive`` (Excavator keywords),
        ``fixed_jacobian`` (4 diagonal values, see MasterConfig).
    """

    def __init__(self, cfg):
        self.mech = excavator_from_config(cfg)
        self.q, self.u, self.x = (np.array(a, float) for a in self.mech.initial())
        fj = np.minimum(np.asarray(cfg.get("fixed_jacobian", [0.0] * 4), float), 0.0)
        self.Jd = np.repeat(np.diag(fj)[None], 4, axis=0)
        self.t = 0.0
        self._couplers = {}             # macro step [s] -> Coupler

    def outputs(self):
        """Tire inputs (``<wheel>_<x|z|vx|vy|vz|omega>``) and body channels at the current time."""
        mech = self.mech
        G, c, z = mech.wheel_kinematics(self.t, self.q)
        V = (G.reshape(16, -1) @ self.u).reshape(4, 4) + c
        out = {}
        for i, w in enumerate(_WHEELS):
            out[f"{w}_x"], out[f"{w}_z"] = float(self.x[i]), float(z[i])
            for j, n in enumerate(("vx", "vy", "vz", "omega")):
                out[f"{w}_{n}"] = float(V[i, j])
        q, u = self.q, self.u
        out.update(X=q[0], Y=q[1], psi=q[2], Z=q[3], pitch=q[4], roll=q[5], ux=u[0], uy=u[1], yaw_rate=u[2])
        return {k: float(v) for k, v in out.items()}

    def step(self, t, h, wrenches):
        """Advance by ``h`` [s] from ``t`` with the tire outputs (Fx, Fy, Fz, My, Mz) at ``t``."""
        mech = self.mech
        Y = np.zeros((4, len(OUTPUTS)))
        Y[:, :5] = np.asarray(wrenches, float)
        q, u = self.q, self.u
        G, c, z = mech.wheel_kinematics(t, q)
        V = (G.reshape(16, -1) @ u).reshape(4, 4) + c
        coupler = self._couplers.get(h)
        if coupler is None:
            coupler = self._couplers[h] = Coupler(mech, h, self.Jd)
        # the master's update (solver.cosim.coupling), Jacobi: forces at (t, q) with the outputs at t
        self.q, self.u, self.x = coupler.step(t, q, u, self.x, Y, G, V=V, gauss=False)
        self.t = t + h


def build_body_fmu(out_dir):
    """Build ``ExcavatorBody.fmu`` into ``out_dir`` (:func:`solver.fmu.build.build_body`); return its path."""
    from ..fmu.build import build_body

    return build_body(out_dir)


def _param(parent, name, kind, value):
    p = ET.SubElement(parent, f"{{{NS['ssv']}}}Parameter", name=name)
    if kind == "Boolean":
        value = "true" if value else "false"
    ET.SubElement(p, f"{{{NS['ssv']}}}{kind}", value=str(value))


def _bindings(comp, name, params):
    pb = ET.SubElement(ET.SubElement(comp, f"{{{NS['ssd']}}}ParameterBindings"), f"{{{NS['ssd']}}}ParameterBinding")
    ps = ET.SubElement(ET.SubElement(pb, f"{{{NS['ssd']}}}ParameterValues"), f"{{{NS['ssv']}}}ParameterSet",
                       version="1.0", name=f"{name}_parameters")
    plist = ET.SubElement(ps, f"{{{NS['ssv']}}}Parameters")
    for key, (kind, val) in params.items():
        _param(plist, key, kind, repr(float(val)) if kind == "Real" else val)


def _connectors(comp, spec):
    cons = ET.SubElement(comp, f"{{{NS['ssd']}}}Connectors")
    for name, kind in spec:
        c = ET.SubElement(cons, f"{{{NS['ssd']}}}Connector", name=name, kind=kind)
        ET.SubElement(c, f"{{{NS['ssc']}}}Real")


def write_excavator_ssp(out_dir, tire_fmu, tire, soil, mode="deformable", soil_damping=True, body_cfg=None,
                        t_end=10.0, body_fmu=None, archive=True, extra_params=None):
    """Write an SSP folder (``SystemStructure.ssd`` + ``resources/``) for the excavator.

    Parameters
    ----------
    out_dir : str or Path
        Folder to create (its ``resources/`` gets the FMUs).
    tire_fmu : str or Path
        ``KimaTire.fmu``.
    tire, soil : Tire, Soil
        Tire parameters bound to all four components.
    mode : str
        KIMA mode of the tires.
    soil_damping : bool
    body_cfg : dict
        Body configuration (:class:`BodyCore`); ``python_path`` is added.
    t_end : float
        Stop time of the default experiment [s].
    body_fmu : str or Path, optional
        A built ``ExcavatorBody.fmu`` (default: built here).
    archive : bool
        Also zip the folder into ``<out_dir>.ssp`` (SSP archive: the .ssd at the root).
    extra_params : dict, optional
        More Real tire-FMU parameters bound to all four components (e.g. ``relaxation_length`` [m]).

    Returns
    -------
    Path
        The SSP folder.
    """
    out = Path(out_dir)
    res = out / "resources"
    res.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(tire_fmu, res / "KimaTire.fmu")
    if body_fmu is None:
        body_fmu = build_body_fmu(res)
    elif Path(body_fmu).resolve() != (res / "ExcavatorBody.fmu").resolve():
        shutil.copyfile(body_fmu, res / "ExcavatorBody.fmu")
    for k, v in NS.items():
        ET.register_namespace(k, v)
    root = ET.Element(f"{{{NS['ssd']}}}SystemStructureDescription", name="kima_excavator", version="1.0")
    system = ET.SubElement(root, f"{{{NS['ssd']}}}System", name="excavator")
    elems = ET.SubElement(system, f"{{{NS['ssd']}}}Elements")
    params = dict(fmu_parameters(tire, soil, mode, soil_damping), **(extra_params or {}))
    typed = {}
    for k, v in params.items():
        typed[k] = ("Integer" if k == "mode" else "Boolean" if k == "soil_damping"
                    else "String" if k == "mf_table" else "Real", v)
    tire_io = [(n, "input") for n in ("x", "z", "vx", "vy", "vz", "omega")] + \
              [(n, "output") for n in ("Fx", "Fy", "Fz", "My", "Mz")]
    for w in _WHEELS:
        comp = ET.SubElement(elems, f"{{{NS['ssd']}}}Component", name=w, source="resources/KimaTire.fmu",
                             type="application/x-fmu-sharedlibrary")
        _connectors(comp, tire_io)
        _bindings(comp, w, typed)
    body = ET.SubElement(elems, f"{{{NS['ssd']}}}Component", name="body", source="resources/ExcavatorBody.fmu",
                         type="application/x-fmu-sharedlibrary")
    body_io = [(f"{w}_{n}", "input") for w in _WHEELS for n in ("Fx", "Fy", "Fz", "My", "Mz")] + \
              [(f"{w}_{n}", "output") for w in _WHEELS for n in ("x", "z", "vx", "vy", "vz", "omega")]
    _connectors(body, body_io)
    cfg = dict(body_cfg or {})
    _bindings(body, "body", {"python_path": ("String", str(_REPO)),
                             "config_json": ("String", json.dumps(cfg))})
    conns = ET.SubElement(system, f"{{{NS['ssd']}}}Connections")
    for w in _WHEELS:
        for n in ("x", "z", "vx", "vy", "vz", "omega"):
            ET.SubElement(conns, f"{{{NS['ssd']}}}Connection", startElement="body", startConnector=f"{w}_{n}",
                          endElement=w, endConnector=n)
        for n in ("Fx", "Fy", "Fz", "My", "Mz"):
            ET.SubElement(conns, f"{{{NS['ssd']}}}Connection", startElement=w, startConnector=n,
                          endElement="body", endConnector=f"{w}_{n}")
    ET.SubElement(root, f"{{{NS['ssd']}}}DefaultExperiment", startTime="0", stopTime=repr(float(t_end)))
    tree = ET.ElementTree(root)
    ET.indent(tree)
    tree.write(out / "SystemStructure.ssd", xml_declaration=True, encoding="UTF-8")
    if archive:
        import zipfile

        with zipfile.ZipFile(out.with_suffix(".ssp"), "w", zipfile.ZIP_DEFLATED) as zf:
            for f in sorted(out.rglob("*")):
                if f.is_file():
                    zf.write(f, f.relative_to(out).as_posix())
    return out


def run_ssp(ssp_dir, t_end, step, record_every=10):
    """Run an SSP folder with libcosimpy; return ``(t, channels)``.

    Records the body's outputs and every tire's Fx, Fy, Fz every
    ``record_every`` steps.
    """
    try:
        from libcosimpy.CosimExecution import CosimExecution
        from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
        from libcosimpy.CosimObserver import CosimObserver
    except ImportError as exc:  # pragma: no cover
        raise KimaFileError(f"libcosimpy is needed for the SSP run ({exc})") from None
    log_output_level(CosimLogLevel.WARNING)
    ssp_dir = Path(ssp_dir)
    if not (ssp_dir / "SystemStructure.ssd").is_file():
        raise KimaFileError(f"{ssp_dir}: no SystemStructure.ssd")
    try:
        ex = CosimExecution.from_ssp_file(str(ssp_dir), step_size=int(round(step * 1e9)))   # ns
    except AssertionError:
        from libcosimpy._internal import get_last_error_message

        raise KimaFileError(f"{ssp_dir}: libcosim could not load the SSP ({get_last_error_message()})") from None
    obs = CosimObserver.create_last_value()
    ex.add_observer(obs)
    want = {"body": ["X", "Y", "psi", "Z", "pitch", "roll", "ux", "uy", "yaw_rate"]}
    for w in _WHEELS:
        want[w] = ["Fx", "Fy", "Fz", "My", "Mz"]
    refs = {}
    for slave, names in want.items():
        idx = ex.slave_index_from_instance_name(slave)
        vars_ = {v.name.decode() if isinstance(v.name, bytes) else v.name: v.reference
                 for v in ex.slave_variables(idx)}
        refs[slave] = (idx, [vars_[n] for n in names], names)
    nsteps = int(round(t_end / step))
    ts, rows = [], []
    for k in range(1, nsteps + 1):
        ex.step()
        if k % record_every == 0:
            row = []
            for slave, (idx, vr, names) in refs.items():
                row += list(obs.last_real_values(idx, vr))
            ts.append(k * step)
            rows.append(row)
    names = [f"{s}.{n}" if s != "body" else n for s, (_, _, ns) in refs.items() for n in ns]
    arr = np.array(rows)
    return np.array(ts), {n: arr[:, j] for j, n in enumerate(names)}


def compare_with_master(out_dir, tire_fmu, tire, soil, body_cfg, t_end=2.0, step=1e-3, mode="deformable",
                        record_every=10, soil_damping=True, extra_params=None):
    """Run the excavator both ways (libcosim on the SSP, fmpy master in Jacobi mode) and compare.

    ``extra_params`` (e.g. the relaxation lengths [m]) go to the tire FMUs of both runs.

    Returns
    -------
    dict
        ``max_abs_diff`` per compared channel, ``max_rel_diff`` (relative to the
        channel's range) and the final values of both runs.
    """
    from .backends import FMUTire

    fj = body_cfg.get("fixed_jacobian", [0.0] * 4)
    ssp = write_excavator_ssp(Path(out_dir) / "excavator_ssp", tire_fmu, tire, soil, mode, soil_damping, body_cfg,
                              t_end, extra_params=extra_params)
    t_c, ch_c = run_ssp(ssp, t_end, step, record_every)
    mech = excavator_from_config(body_cfg)
    params = dict(fmu_parameters(tire, soil, mode, soil_damping), **(extra_params or {}))
    tires = [FMUTire(tire_fmu, params, name=w) for w in _WHEELS]
    try:
        cfg = MasterConfig(macro_step=step, coupling="jacobi", jacobian="fixed", fixed_jacobian=tuple(fj),
                           record_every=record_every)
        res = run(mech, tires, t_end, cfg)
    finally:
        for t in tires:
            t.close()
    mapping = {"X": "X", "Y": "Y", "psi": "psi", "Z": "Z", "pitch": "pitch", "roll": "roll", "ux": "dof.ux",
               "uy": "dof.uy", "yaw_rate": "dof.yaw_rate"}
    for w in _WHEELS:
        for n in ("Fx", "Fy", "Fz", "My", "Mz"):
            mapping[f"{w}.{n}"] = f"{w}.{n}"
    # the master records state after each step, the SSP observer the tire outputs of the same step
    n = min(len(t_c), len(res.t))
    if n == 0 or not np.allclose(t_c[:n], res.t[:n], atol=1e-9):
        raise KimaValueError("record_every", "SSP and master time grids differ")
    out = {"max_abs_diff": {}, "max_rel_diff": {}, "final_ssp": {}, "final_master": {}, "t_end": t_end,
           "macro_step": step, "ssp_dir": str(ssp)}
    for a, b in mapping.items():
        ya, yb = ch_c[a][:n], res[b][:n]
        d = float(np.max(np.abs(ya - yb)))
        rng = float(np.ptp(yb)) or 1.0
        out["max_abs_diff"][a] = d
        out["max_rel_diff"][a] = d / rng
        out["final_ssp"][a] = float(ya[-1])
        out["final_master"][a] = float(yb[-1])
    return out
