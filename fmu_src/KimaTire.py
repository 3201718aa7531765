"""KimaTire: FMI 2.0 co-simulation slave (pythonfmu) of the KIMA tire-soil contact.

A thin wrapper: it declares the FMU variables (the table of ``solver.contract``,
docs/design.md), loads the
``solver`` package bundled in the FMU's resources and steps
``solver.kima.TireModel`` (modes 0 rigid, 1 deformable) or
``solver.mf.MFRunner`` (mode 2, MF table) through ``solver.fmu.runtime``.  No physics here.

Status codes: a rejected ``doStep`` (non-finite input, step size <= 0, failed
initialisation) returns ``fmi2Discard`` with an ``fmi2Error`` log line naming the
variable, and leaves the state unchanged; an impossible parameter or a missing
table makes ``exitInitializationMode`` fail after an ``fmi2Error`` log line naming
the parameter: ``fmi2Error`` with the project's native binary
(``fmu_src/native/kimafmi.c``, Linux), ``fmi2Fatal`` with pythonfmu 0.7's binary,
which reports that for any Python exception.  The host process lives on.
"""

import base64
import importlib
import json
import math
import os
import shutil
import sys
import tempfile
from pathlib import Path


def _prefer_host_pythonfmu():
    """Import the host's pythonfmu if it has one, not the copy pythonfmu bundles in resources/.

    pythonfmu puts resources/ first on sys.path to import this module; its bundled pythonfmu
    copy has no binaries, and once imported it would break every later FMU build in the host.
    """
    here = os.path.dirname(os.path.abspath(__file__))
    saved = list(sys.path)
    sys.path[:] = [d for d in saved if os.path.abspath(d or ".") != here]
    try:
        import pythonfmu  # noqa: F401
    except ImportError:  # a target without pythonfmu: the bundled copy it is
        pass
    finally:
        sys.path[:] = saved


if "pythonfmu" not in sys.modules:
    _prefer_host_pythonfmu()

from pythonfmu import Boolean, DefaultExperiment, Fmi2Causality, Fmi2Initial, Fmi2Slave
from pythonfmu import Fmi2Variability, Integer, Real, String
from pythonfmu.enums import Fmi2Status

# The variable table (inputs, outputs, flags, parameters with their descriptions) is not laid
# out here: the builder writes solver.contract.fmu_variables() into the bundle manifest, and
# the slave declares its variables from it in value-reference order (docs/design.md "FMU").
_TYPES = {"Real": (Real, float), "Integer": (Integer, int), "Boolean": (Boolean, bool),
          "String": (String, str)}
_BUNDLE_FILE = "kimatire_bundle.json"
_ERRORS_TO_STDERR = os.environ.get("KIMATIRE_ERRORS_TO_STDERR", "1") != "0"
_RUT_GROUPS = {}                 # (bundle hash, rut_group) -> the TireModel whose rut memory the group uses
_LOADED = {}                     # bundle hash -> solver.fmu.runtime module


def _cache_root(param):
    """Per-user cache folder: parameter cache_dir, else $KIMATIRE_CACHE_DIR, else the OS default."""
    if param:
        return Path(param)
    if os.environ.get("KIMATIRE_CACHE_DIR"):
        return Path(os.environ["KIMATIRE_CACHE_DIR"])
    if sys.platform.startswith("win"):
        return Path(os.environ.get("LOCALAPPDATA", Path.home() / "AppData" / "Local")) / "kimatire" / "cache"
    return Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "kimatire"


def _stable_copy(resources, root, digest, mtime):
    """Copy the bundled package to root/code/<hash> (survives the importer's temporary extraction)."""
    dest = root / "code" / digest[:16]
    if (dest / ".complete").is_file():
        return dest
    (root / "code").mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=".tmp-", dir=root / "code"))
    try:
        shutil.copytree(resources / "solver", tmp / "solver")
        for f in (tmp / "solver").rglob("*"):
            if f.is_file():  # fixed stamps: numba's cache index checks source mtime and size
                os.utime(f, (mtime, mtime))
        (tmp / ".complete").write_text(digest)
        os.rename(tmp, dest)
    except OSError:
        shutil.rmtree(tmp, ignore_errors=True)
        if not (dest / ".complete").is_file():  # not a lost race: really failed
            raise
    return dest


def _load_support(resources, manifest, cache_param, log):
    """Import the bundled ``solver`` package (once per bundle) and return its fmu.runtime module."""
    digest = manifest["hash"]
    if digest in _LOADED:
        return _LOADED[digest]
    host = sys.modules.get("solver")
    if host is not None:
        if not hasattr(host, "TireModel"):
            raise ImportError(f"another package named 'solver' is already imported ({host!r})")
        log(f"using the host's solver package {getattr(host, '__file__', '?')} "
            f"(version {getattr(host, '__version__', '?')}; bundle {manifest.get('version')})")
    else:
        root = _cache_root(cache_param)
        try:
            code = _stable_copy(Path(resources), root, digest, manifest.get("mtime", 1700000000))
        except OSError as exc:
            code = Path(resources)
            log(f"cache folder {root} not usable ({exc}); running from {code}, numba cache not kept",
                Fmi2Status.warning)
        try:  # load scipy's LAPACK (libgfortran) before numba: with numba loading it lazily
            import scipy.linalg  # noqa: F401  inside a pythonfmu call, processes crashed at exit
        except ImportError:
            pass
        sys.path.insert(0, str(code))
        try:
            importlib.import_module("solver")
        finally:
            sys.path.remove(str(code))
    support = importlib.import_module("solver.fmu.runtime")
    table = json.loads(json.dumps(importlib.import_module("solver.contract").fmu_variables()))
    if table != manifest["variables"]:
        raise ImportError("the solver package's contract (solver.contract) differs from the variables "
                          "this FMU declares; rebuild the FMU")
    _LOADED[digest] = support
    return support


def _hand_over_references(slave):
    """Work around pythonfmu 0.7: an exception reaching its C++ layer releases the
    references it holds to the instance, its class and its log queue, and releasing
    the instance later releases them again.  Add one reference to each first, so the
    count stays balanced and the host process does not crash later."""
    import ctypes

    for obj in (slave, type(slave), slave.log_queue):
        ctypes.pythonapi.Py_IncRef(ctypes.py_object(obj))


class KimaTire(Fmi2Slave):
    """KIMA tire-soil contact as an FMI 2.0 co-simulation slave (see docs/fmu.md)."""

    author = "KIMA tire-soil project"
    description = "KIMA analytical tire-soil contact (rigid / deformable) and MF-table mode"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=1.0, step_size=1e-3)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        res = self.resources
        while res is not None and sys.path.count(res) > 1:  # pythonfmu adds it per instance
            sys.path.remove(res)
        with open(Path(res) / _BUNDLE_FILE, encoding="utf-8") as fh:
            self._manifest = json.load(fh)
        defaults = self._manifest["defaults"]
        table = self._manifest["variables"]
        self._v = []                 # every variable's value, indexed by value reference
        self._params = {}            # parameter name -> value reference
        self._runner = None
        self._step = None
        self._initialized = False
        self._last_get = None
        for name, start, desc in table["inputs"]:
            self._add(Real, name, start, desc, Fmi2Causality.input, None, None)
        for name, desc in table["outputs"]:
            self._add(Real, name, 0.0, desc, Fmi2Causality.output, Fmi2Variability.continuous,
                      Fmi2Initial.exact)
        self._add(Integer, "flags", 0, table["flags"], Fmi2Causality.output,
                  Fmi2Variability.discrete, Fmi2Initial.exact)
        for name, typ, desc in table["parameters"]:
            cls, conv = _TYPES[typ]
            self._add(cls, name, conv(defaults.get(name, "")), desc, Fmi2Causality.parameter,
                      Fmi2Variability.fixed, None)
        self._n_in = n_in = len(table["inputs"])
        self._o0 = n_in                               # value reference of the first Real output
        self._flags_vr = n_in + len(table["outputs"])  # value reference of the Integer output 'flags'
        self._input_vrs = list(range(n_in))           # value references of the inputs, in order
        self._input_names = [i[0] for i in table["inputs"]]
        self._output_names = [o[0] for o in table["outputs"]] + ["flags"]
        self._reals = frozenset(i for i, var in self.vars.items() if isinstance(var, Real))
        self._settable = set(range(n_in)) | set(self._params.values())
        self._inputs_only = frozenset(range(n_in))

    def _add(self, cls, name, start, desc, causality, variability, initial):
        vr = len(self._v)
        self._v.append(start)
        if causality == Fmi2Causality.parameter:
            self._params[name] = vr
        var = cls(name, causality=causality, description=desc, variability=variability,
                  initial=initial, getter=lambda vr=vr: self._v[vr],
                  setter=lambda value, vr=vr: self._set(vr, value))
        self.register_variable(var)

    def _set(self, vr, value):
        if vr not in self._settable:
            self._refuse(vr)
        self._v[vr] = value

    def _refuse(self, vr):
        var = self.vars[vr]
        why = "an output" if var.causality == Fmi2Causality.output else "fixed after initialisation"
        self._fail(ValueError(f"variable '{var.name}' cannot be set: {why}"))

    def log(self, msg, status=Fmi2Status.ok, category=None, debug=None):
        """pythonfmu's logger; errors also go to stderr (docs/fmu.md "Error messages").

        pythonfmu 0.7's binary passes log lines to the host only with debug logging on
        (``loggingOn``), so a host that leaves it off would show a bare fmi2Fatal status;
        ``KIMATIRE_ERRORS_TO_STDERR=0`` switches the copy on stderr off.
        """
        super().log(msg, status, category)
        if status in (Fmi2Status.error, Fmi2Status.fatal) and _ERRORS_TO_STDERR:
            print(f"[{status.name.upper()}] {msg}", file=sys.stderr, flush=True)

    def _fail(self, exc, prefix=""):
        """Log ``exc`` as an fmi2Error line and raise it to the host.

        The native binary returns fmi2Error for it, pythonfmu's binary fmi2Fatal (docs/fmu.md)."""
        self.log(f"KimaTire {self.instance_name}: {prefix}{exc}", Fmi2Status.error)
        # only under pythonfmu's own 0.7 binary; the project's binary sets _fmi_wrapper
        if getattr(self, "_fmi_wrapper", None) is None and \
                str(self._manifest.get("pythonfmu", "")).startswith("0.7"):
            _hand_over_references(self)
        raise exc

    # ---- fast paths of the FMI get/set calls (one list look-up per variable)
    def get_real(self, vrs):
        if vrs == self._last_get:          # the master asks for the same outputs every step
            v = self._v
            return [v[i] for i in vrs]
        if self._reals.issuperset(vrs):
            self._last_get = list(vrs)
            v = self._v
            return [v[i] for i in vrs]
        self._fail(TypeError(f"getReal: not all of {list(vrs)} are Real variables"))

    def set_real(self, vrs, values):
        if vrs == self._input_vrs:         # all six inputs in order: always settable
            self._v[:self._n_in] = values
            return
        v, ok = self._v, self._settable
        for vr, value in zip(vrs, values):
            if vr not in ok or vr not in self._reals:
                if vr in self._reals:
                    self._refuse(vr)
                self._fail(TypeError(f"setReal: variable with valueReference={vr} is not Real"))
            v[vr] = value

    # ---- life cycle
    def exit_initialization_mode(self):
        params = {name: self._v[vr] for name, vr in self._params.items()}
        try:
            support = _load_support(self.resources, self._manifest, params["cache_dir"], self.log)
            self._runner = support.make_runner(params, self.resources)
            self._join_rut_group(params["rut_group"])
        except Exception as exc:
            kind = "parameter" if getattr(exc, "field", None) else "initialisation"
            self._fail(exc, f"{kind} error: ")
        self._initialized = True
        self._settable = self._inputs_only
        # pythonfmu put the resources folder on sys.path to import this module; it holds a copy
        # of the 'solver' package, which must not shadow the host's (e.g. in spawned processes)
        while self.resources in sys.path:
            sys.path.remove(self.resources)
        self._step = self._runner.step_raw
        # the model's output vector has the Integer flags between the Real outputs (solver.contract:
        # the energy accumulators follow it); the FMU declares the Reals first, then the flags
        contract = importlib.import_module("solver.contract")
        self._nf = contract.O_FLAG
        self._kernel_names = list(contract.OUTPUT_NAMES)

    def _join_rut_group(self, group):
        """Share the rut memory of the instances with the same ``rut_group`` (and clear it)."""
        if not group or int(self._v[self._params["mode"]]) == 2:
            return
        key = (self._manifest["hash"], group)
        leader = _RUT_GROUPS.setdefault(key, self._runner)
        if leader is not self._runner:
            self._runner.share_rut_memory(leader)
        self._runner.reset()      # a (re)initialised member starts the group's soil virgin

    def do_step(self, current_time, step_size):
        step = self._step
        if step is None:
            self.log("doStep refused: the instance is not initialised (see the initialisation error)",
                     Fmi2Status.error)
            return False
        v = self._v
        x, z, vx, vy, vz, om = v[:self._n_in]
        if not math.isfinite(x + z + vx + vy + vz + om + step_size) and not self._inputs_finite(step_size):
            return False
        if step_size <= 0.0:
            self.log(f"doStep refused: step size must be > 0, got {step_size}", Fmi2Status.error)
            return False
        try:
            out = step(x, z, vx, vy, vz, om, step_size).tolist()
        except Exception as exc:  # never let an exception through: pythonfmu makes it fmi2Fatal
            self.log(f"doStep failed at t = {current_time}: {exc!r}", Fmi2Status.error)
            return False
        if not math.isfinite(sum(out)):
            bad = [n for n, val in zip(self._kernel_names, out) if not math.isfinite(val)]
            self.log(f"doStep at t = {current_time}: non-finite output(s) {bad}", Fmi2Status.error)
            return False
        o0, nf, fl = self._o0, self._nf, self._flags_vr
        v[o0:o0 + nf] = out[:nf]            # Fx ... rut_depth
        v[o0 + nf:fl] = out[nf + 1:]        # the energy accumulators
        v[fl] = int(out[nf])
        return True

    def _inputs_finite(self, step_size):
        if not math.isfinite(step_size):
            self.log(f"doStep refused: step size must be finite, got {step_size}", Fmi2Status.error)
            return False
        for vr, name in enumerate(self._input_names):
            if not math.isfinite(self._v[vr]):
                self.log(f"doStep refused: input '{name}' is not finite ({self._v[vr]}); "
                         "state and outputs unchanged", Fmi2Status.error)
                return False
        return True

    # ---- FMU state: registered values plus the model's whole internal state
    def _get_fmu_state(self):
        model = None if self._runner is None else self._runner.get_state()
        return {"v": list(self._v), "model": model, "initialized": self._initialized}

    def _set_fmu_state(self, state):
        try:
            if self._runner is not None:
                if state["model"] is None:
                    self._runner.reset()
                else:
                    self._runner.set_state(state["model"])
            if len(state["v"]) != len(self._v):
                raise ValueError("the FMU state does not belong to this FMU")
        except Exception as exc:
            self._fail(ValueError(f"setFMUstate failed: {exc}"))
        self._v[:] = state["v"]

    @staticmethod
    def _fmu_state_to_bytes(state):
        import numpy as np

        model = state["model"]
        if model is not None:
            model = base64.b64encode(np.ascontiguousarray(model, dtype="<f8").tobytes()).decode("ascii")
        return json.dumps({"v": state["v"], "model": model,
                           "initialized": state["initialized"]}).encode("utf-8")

    @staticmethod
    def _fmu_state_from_bytes(data):
        import numpy as np

        state = json.loads(bytes(data).decode("utf-8"))
        if state["model"] is not None:
            state["model"] = np.frombuffer(base64.b64decode(state["model"]), dtype="<f8").copy()
        return state
