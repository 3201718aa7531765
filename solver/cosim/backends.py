"""Tire backends: one small interface over FMU instances and the direct physics.

A *tire backend* is one tire instance the co-simulation master steps.  All
backends take the FMU inputs of docs/design.md §4 at the step start and return the
outputs at the step end (the positions are advanced with the velocities inside
the step, ``z + vz h``):

=====================  ===================================================
:class:`FMUTire`       one fmpy ``FMU2Slave`` of ``KimaTire.fmu`` (default)
:class:`DirectTire`    :class:`solver.kima.TireModel` in-process (same model)
:class:`LinearTire`    an analytic linear tire (spring-damper, linear slip)
                       for closed-form checks of the mechanical models
=====================  ===================================================

Interface (duck-typed)::

    b.step(t, u, h) -> ndarray       # u = [x, z, vx, vy, vz, omega]; outputs in OUTPUTS order
    b.stepper(u_row, y_row, h) -> f   # f(t): the same step on fixed buffers (compiled master)
    b.get_state() / b.set_state(s) / b.free_state(s)
    b.reset()                         # back to the initial state, same parameters
    b.close()

The FMU is extracted once per file (:func:`open_fmu`) and instances are
reused: :meth:`FMUTire.reset` calls ``fmi2Reset`` and re-applies the
parameters instead of instantiating again.
"""

import atexit
import math
import shutil
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..contract import CHANNELS, INPUT_NAMES, SOIL_PARAMETERS, TIRE_PARAMETERS, WRENCH, output_index
from ..errors import KimaFileError, KimaModeError, KimaValueError
from ..model import MODES

__all__ = ["OUTPUTS", "INPUTS", "FMUTire", "DirectTire", "LinearTire", "open_fmu", "find_fmu",
           "fmu_parameters", "LinearTireParams"]

#: Tire inputs, in the order of the ``u`` vector (:data:`solver.contract.INPUTS`).
INPUTS = INPUT_NAMES
#: Outputs every backend returns, in this order (:data:`solver.contract.CHANNELS`, kernel order;
#: an output a backend lacks is 0).
OUTPUTS = CHANNELS
_NOUT = len(OUTPUTS)
_NWRENCH = len(WRENCH)
_FX, _FY, _FZ, _MY, _DEFL = (OUTPUTS.index(n) for n in ("Fx", "Fy", "Fz", "My", "deflection"))

_REPO = Path(__file__).resolve().parents[2]
_EXTRACTED = {}     # (resolved path, mtime_ns, size) -> (model description, unzip dir)


def _cleanup():
    for _md, d in _EXTRACTED.values():
        shutil.rmtree(d, ignore_errors=True)
    _EXTRACTED.clear()


atexit.register(_cleanup)


def find_fmu(path=None, build=True):
    """Path of ``KimaTire.fmu``; build it when missing (:func:`solver.fmu.build.ensure_fmu`).

    Parameters
    ----------
    path : str or Path, optional
        FMU file; default ``dist/KimaTire.fmu`` of the source checkout.
    build : bool
        Build (or rebuild a stale one) through :func:`solver.fmu.build.ensure_fmu`.

    Returns
    -------
    Path

    Raises
    ------
    KimaFileError
        ``path`` is given but no such file exists: a mistyped path is an error, never the
        place a new FMU is built.
    """
    if path is not None and not Path(path).is_file():
        raise KimaFileError(f"{path}: FMU not found (a given FMU path must exist; without it the "
                            f"default dist/KimaTire.fmu is built when missing)")
    if build:
        from ..fmu.build import ensure_fmu

        return Path(ensure_fmu(path))
    p = Path(path) if path else _REPO / "dist" / "KimaTire.fmu"
    if not p.is_file():
        raise KimaFileError(f"{p}: FMU not found (run `python build_fmu.py` or `kima demo`)")
    return p


def open_fmu(path):
    """Read and extract an FMU once per process; return ``(model_description, unzip_dir)``."""
    from fmpy import extract, read_model_description

    p = Path(path).resolve()
    if not p.is_file():
        raise KimaFileError(f"{p}: FMU not found")
    st = p.stat()
    key = (str(p), st.st_mtime_ns, st.st_size)
    if key not in _EXTRACTED:
        try:
            md = read_model_description(str(p))
        except Exception as exc:  # fmpy raises plain exceptions on bad archives
            raise KimaFileError(f"{p}: not a readable FMU ({exc})") from None
        if md.coSimulation is None:
            raise KimaFileError(f"{p}: not a co-simulation FMU")
        ident = md.coSimulation.modelIdentifier
        for _attempt in range(3):   # a concurrent rebuild can leave a half-read archive: retry
            d = extract(str(p))
            if any((Path(d) / "binaries").rglob(f"{ident}.*")):
                break
            shutil.rmtree(d, ignore_errors=True)
            time.sleep(0.5)
        else:
            raise KimaFileError(f"{p}: extracted FMU has no binary for {ident!r}")
        _EXTRACTED[key] = (md, d)
    return _EXTRACTED[key]


def fmu_parameters(tire, soil, mode="deformable", soil_damping=True, mf_table=None):
    """FMU parameter values (docs/design.md §5 names, SI) for a tire, soil and mode.

    Parameters
    ----------
    tire : Tire
    soil : Soil
    mode : str
        ``"rigid"``, ``"deformable"`` or ``"mf"``.
    soil_damping : bool
        The ``soil_damping`` parameter (sigma_d of eq. 4.3 on/off).
    mf_table : str, optional
        MF table file for mode ``"mf"``.

    Returns
    -------
    dict
        name -> value (float, int for ``mode``, bool, str for ``mf_table``).
    """
    if mode not in MODES:
        raise KimaValueError("mode", f"must be one of {sorted(MODES)}, got {mode!r}")
    p = {"mode": MODES[mode], "soil_damping": bool(soil_damping)}
    for name in TIRE_PARAMETERS:
        p[name] = float(getattr(tire, name))
    for name in SOIL_PARAMETERS:
        p[name] = float(getattr(soil, name))
    if mf_table:
        p["mf_table"] = str(mf_table)
    return p


class FMUTire:
    """One instance of the tire FMU, stepped through fmpy's ``FMU2Slave``.

    The hot path calls the raw FMI functions with preallocated ctypes buffers
    (one ``fmi2SetReal``, ``fmi2DoStep`` and ``fmi2GetReal`` per step).

    Parameters
    ----------
    fmu : str or Path
        The FMU file (extracted once per process).
    params : dict
        Parameter values (:func:`fmu_parameters`); names the FMU lacks raise.
    name : str
        Instance name.
    """

    def __init__(self, fmu, params, name="tire"):
        from fmpy.fmi2 import FMU2Slave, fmi2Real, fmi2ValueReference

        self.md, self.unzip_dir = open_fmu(fmu)
        self.name = name
        self.params = dict(params)
        self._vars = {v.name: v for v in self.md.modelVariables}
        missing = [n for n in INPUTS if n not in self._vars]
        if missing:
            raise KimaFileError(f"{fmu}: FMU lacks inputs {missing}")
        for key in self.params:
            if key not in self._vars:
                raise KimaValueError(key, f"not a parameter of {Path(fmu).name}")
        self.output_names = tuple(n for n in OUTPUTS if n in self._vars)
        self._pos = np.array([OUTPUTS.index(n) for n in self.output_names])
        self._slave = FMU2Slave(guid=self.md.guid, unzipDirectory=self.unzip_dir,
                                modelIdentifier=self.md.coSimulation.modelIdentifier,
                                instanceName=name)
        self._slave.instantiate()
        self._vin = (fmi2ValueReference * 6)(*[self._vars[n].valueReference for n in INPUTS])
        nout = len(self.output_names)
        self._vout = (fmi2ValueReference * nout)(*[self._vars[n].valueReference for n in self.output_names])
        self._ain = (fmi2Real * 6)()
        self._aout = (fmi2Real * nout)()
        self._bin = np.frombuffer(self._ain, dtype=np.float64)
        self._bout = np.frombuffer(self._aout, dtype=np.float64)
        self._out = np.zeros(_NOUT)
        self._c = self._slave.component
        # the raw ctypes functions (fmpy sets their argtypes; its Python wrappers add ~5 us per call)
        dll = getattr(self._slave, "dll", None)
        raw = [getattr(dll, n, None) if dll is not None else None
               for n in ("fmi2SetReal", "fmi2DoStep", "fmi2GetReal")]
        if all(f is not None and getattr(f, "argtypes", None) for f in raw):
            self._set, self._do, self._get = raw
        else:  # pragma: no cover - other fmpy versions
            self._set = self._slave.fmi2SetReal
            self._do = self._slave.fmi2DoStep
            self._get = self._slave.fmi2GetReal
        self._initialise()

    def _initialise(self):
        s = self._slave
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        reals, ints, bools, strs = [], [], [], []
        for key, val in self.params.items():
            v = self._vars[key]
            {"Real": reals, "Integer": ints, "Boolean": bools, "String": strs}[v.type].append(
                (v.valueReference, val))
        try:
            if reals:
                s.setReal([r for r, _ in reals], [float(x) for _, x in reals])
            if ints:
                s.setInteger([r for r, _ in ints], [int(x) for _, x in ints])
            if bools:
                s.setBoolean([r for r, _ in bools], [bool(x) for _, x in bools])
            if strs:
                s.setString([r for r, _ in strs], [str(x) for _, x in strs])
            s.exitInitializationMode()
        except Exception as exc:  # fmpy raises FMICallException on fmi2Error
            raise KimaValueError(f"{self.name}.parameters",
                                 f"the FMU refused its parameters at initialisation ({exc})") from None

    def step(self, t, u, h):
        """Set the inputs ``u`` [x, z, vx, vy, vz, omega] (SI), step ``h`` [s], return outputs."""
        self._bin[:] = u
        c = self._c
        if self._set(c, self._vin, 6, self._ain) > 1 or self._do(c, t, h, 1) > 1:
            raise KimaValueError(f"{self.name}.doStep",
                                 f"FMU step failed at t={t:.6f} s with inputs {list(map(float, u))}")
        self._get(c, self._vout, len(self._bout), self._aout)
        self._out[self._pos] = self._bout
        return self._out

    def stepper(self, u_row, y_row, h):
        """A fast ``step`` bound to fixed buffers (the compiled master's hot path).

        Parameters
        ----------
        u_row : ndarray
            float64 C-contiguous (6,) input buffer [x, z, vx, vy, vz, omega] (SI), read at each call.
        y_row : ndarray
            float64 C-contiguous (len(OUTPUTS),) buffer the outputs are written to (OUTPUTS order).
        h : float
            Step size [s].

        Returns
        -------
        callable
            ``f(t, full)``: one ``fmi2SetReal``/``fmi2DoStep``/``fmi2GetReal`` at time ``t`` [s] on
            the buffers; with ``full`` False only the wrench (Fx, Fy, Fz, My, Mz, the first five
            OUTPUTS) is read, the rest of ``y_row`` keeps older values (the master reads all
            outputs on the steps it records).  Raises :class:`KimaValueError` when the FMU
            refuses the step.  For a pythonfmu
            FMU the calls go through a ``ctypes.PyDLL`` handle of the same library, which keeps the
            GIL (the FMU runs Python in this thread anyway; saves a GIL release and re-acquire per call).
        """
        import ctypes

        for name, a, size in (("u_row", u_row, 6), ("y_row", y_row, _NOUT)):
            if a.dtype != np.float64 or a.shape != (size,) or not a.flags.c_contiguous:
                raise KimaValueError(name, f"must be a C-contiguous float64 array of shape ({size},)")
        set_, do, get = self._set, self._do, self._get
        if (Path(self.unzip_dir) / "resources" / "slavemodule.txt").is_file():
            try:
                lib = ctypes.PyDLL(self._slave.dll._name)
                fns = []
                for f0, nm in ((set_, "fmi2SetReal"), (do, "fmi2DoStep"), (get, "fmi2GetReal")):
                    f = getattr(lib, nm)
                    f.argtypes, f.restype = f0.argtypes, f0.restype
                    fns.append(f)
                set_, do, get = fns
            except (AttributeError, OSError):  # pragma: no cover - keep the CDLL functions
                pass
        c = self._c
        ptr = ctypes.POINTER(ctypes.c_double)
        pin = u_row.ctypes.data_as(ptr)
        direct = self.output_names == OUTPUTS      # the FMU has every output: write into y_row
        pout = y_row.ctypes.data_as(ptr) if direct else self._aout
        vin, vout, name = self._vin, self._vout, self.name
        pos, bout = self._pos, self._bout
        nall = len(self.output_names)
        nwr = _NWRENCH if direct else nall         # the wrench leads OUTPUTS

        def f(t, full=True):
            if set_(c, vin, 6, pin) > 1 or do(c, t, h, 1) > 1:
                raise KimaValueError(f"{name}.doStep",
                                     f"FMU step failed at t={t:.6f} s with inputs {u_row.tolist()}")
            get(c, vout, nall if full else nwr, pout)
            if not direct:
                y_row[:] = 0.0
                y_row[pos] = bout

        f.keep = (u_row, y_row, pin, pout)   # the buffers must outlive the closure
        return f

    def fmi_handles(self):
        """What a compiled loop needs to call this instance's C functions directly.

        Returns
        -------
        dict or None
            ``library`` (path of the loaded shared library), ``component`` (fmi2Component as an
            int), ``vin`` and ``vout`` (uint32 value references of the inputs and of OUTPUTS), or
            None when the FMU lacks one of OUTPUTS.
        """
        if self.output_names != OUTPUTS:
            return None
        return {"library": self._slave.dll._name, "component": int(self._slave.component),
                "vin": np.array(self._vin, dtype=np.uint32), "vout": np.array(self._vout, dtype=np.uint32)}

    def get_state(self):
        """Opaque FMU state (``fmi2GetFMUstate``)."""
        return self._slave.getFMUState()

    def set_state(self, state):
        """Restore a state of :meth:`get_state`."""
        self._slave.setFMUState(state)

    def free_state(self, state):
        """Release a state of :meth:`get_state`."""
        self._slave.freeFMUState(state)

    def reset(self):
        """``fmi2Reset`` and re-initialise with the same parameters (no new instance)."""
        self._slave.reset()
        self._initialise()

    def close(self):
        """Terminate and free the instance."""
        if self._slave is not None:
            try:
                self._slave.terminate()
            finally:
                self._slave.freeInstance()
                self._slave = None


class DirectTire:
    """:class:`solver.kima.TireModel` behind the backend interface (no FMU).

    Parameters
    ----------
    tire, soil : Tire, Soil
    config : ModelConfig
        ``config.mode`` ``"rigid"`` or ``"deformable"`` (MF mode exists only in the FMU).
    name : str
    """

    output_names = OUTPUTS

    def __init__(self, tire, soil, config, name="tire"):
        from ..kima import TireModel

        if config.mode not in ("rigid", "deformable"):
            raise KimaModeError(f"mode: the direct backend runs 'rigid' or 'deformable', not {config.mode!r}")
        self.name = name
        self.model = TireModel(tire, soil, config)
        self._idx = np.array(output_index(OUTPUTS))
        self._out = np.zeros(_NOUT)

    def step(self, t, u, h):
        """Step ``h`` [s] with inputs ``u`` = [x, z, vx, vy, vz, omega]; return outputs."""
        for v, n in zip(u, INPUTS):
            if not math.isfinite(v):
                raise KimaValueError(f"{self.name}.{n}", f"must be finite, got {v}")
        o = self.model.step_raw(float(u[0]), float(u[1]), float(u[2]), float(u[3]), float(u[4]),
                                float(u[5]), float(h))
        self._out[:] = o[self._idx]
        return self._out

    def share_rut_memory(self, other):
        """Run in the rut of ``other`` (a DirectTire): :meth:`solver.kima.TireModel.share_rut_memory`."""
        self.model.share_rut_memory(other.model)

    def stepper(self, u_row, y_row, h):
        """Fast ``step`` bound to the buffers ``u_row`` (6,) and ``y_row`` (OUTPUTS,); see FMUTire."""
        model, idx = self.model, self._idx

        def f(t, full=True):
            x, z, vx, vy, vz, om = u_row
            if not math.isfinite(x + z + vx + vy + vz + om):
                self.step(t, u_row, h)     # names the offending input
            y_row[:] = model.step_raw(x, z, vx, vy, vz, om, h)[idx]

        return f

    def get_state(self):
        """Copy of the model state."""
        return self.model.get_state()

    def set_state(self, state):
        """Restore a state of :meth:`get_state`."""
        self.model.set_state(state)

    def free_state(self, state):
        """Nothing to free."""

    def reset(self):
        """Virgin soil, undeflected tire."""
        self.model.reset()

    def close(self):
        """Nothing to release."""


@dataclass(frozen=True)
class LinearTireParams:
    """Parameters of :class:`LinearTire` (SI).

    Parameters
    ----------
    r : float
        Radius [m]; contact when ``z < r``.
    k : float
        Vertical stiffness [N/m].
    c : float
        Vertical damping [N s/m] (force only while in compression, Fz >= 0).
    c_long : float
        Longitudinal slip-velocity coefficient [N s/m]: Fx = c_long (r omega - vx).
    c_lat : float
        Lateral coefficient [N s/m]: Fy = -c_lat vy.
    """

    r: float = 0.531
    k: float = 1.0e6
    c: float = 0.0
    c_long: float = 2.0e5
    c_lat: float = 2.0e5


class LinearTire:
    """Analytic linear tire for closed-form checks of the masters and mechanics.

    Same timing contract as the FMU: inputs at the step start, positions
    advanced over the step (``z_end = z + vz h``), outputs at the end.
    Fz = max(0, k (r - z_end) - c vz); while Fz > 0: Fx = c_long (r omega - vx),
    Fy = -c_lat vy, My = -r Fx (the traction acts at the contact point, taken
    at ``r`` below the centre), Mz = 0; all zero when lifted.

    Parameters
    ----------
    params : LinearTireParams
    name : str
    """

    output_names = OUTPUTS

    def __init__(self, params=None, name="tire"):
        self.p = params or LinearTireParams()
        self.name = name
        self._out = np.zeros(_NOUT)

    def step(self, t, u, h):
        """Outputs at the end of the step (see class docstring)."""
        p = self.p
        z_end = u[1] + u[4] * h
        pen = p.r - z_end
        out = self._out
        out[:] = 0.0
        if pen > 0.0:
            fz = max(0.0, p.k * pen - p.c * u[4])
            if fz > 0.0:
                out[_FX] = p.c_long * (p.r * u[5] - u[2])
                out[_FY] = -p.c_lat * u[3]
                out[_FZ] = fz
                out[_MY] = -p.r * out[_FX]
                out[_DEFL] = pen      # the spring's compression is the tire's deflection
        return out

    def stepper(self, u_row, y_row, h):
        """Fast ``step`` bound to the buffers ``u_row`` (6,) and ``y_row`` (OUTPUTS,); see FMUTire."""

        def f(t, full=True):
            y_row[:] = self.step(t, u_row, h)

        return f

    def get_state(self):
        """Stateless: returns None."""
        return None

    def set_state(self, state):
        """Stateless."""

    def free_state(self, state):
        """Stateless."""

    def reset(self):
        """Stateless."""

    def close(self):
        """Nothing to release."""
