"""Public Python API of the KIMA model: steady state, sweeps and the dynamic model.

>>> from solver import Tire, Soil, steady_state
>>> r = steady_state(Tire.bridgestone_10_00_20(), Soil.upland_sandy_loam(), load=30e3, slip=0.2)
>>> bool(abs(r.Fz - 30e3) < 1e-3 * 30e3), bool(r.Fx > 0.0), bool(r.My < 0.0)
(True, True, True)
"""

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from ..contract import CLAMPED, FLAG_DESCRIPTIONS, Flag, Mode
from ..errors import KimaClampedError, KimaValueError
from ..model import ModelConfig, Soil, Tire, check_finite
from . import kernels as K

__all__ = ["steady_state", "sweep", "contact_at", "TireModel", "SteadyResult", "SweepResult", "pack_params",
           "quadrature", "FLAG_BITS"]

#: Meaning of the bits of the ``flags`` output (bit value -> text; :class:`solver.contract.Flag`).
FLAG_BITS = {int(f): d for f, d in FLAG_DESCRIPTIONS.items()}

#: the modes of the KIMA kernels (``"mf"`` is a mode of the FMU only) and their codes
#: (plain numbers: enum look-ups would cost microseconds on the steady-state path)
_KIMA_MODES = ("rigid", "deformable", "auto")
_MODE_CODE = {name: float(Mode.from_name(name)) for name in _KIMA_MODES}
_MODE_LABEL = {code: name for name, code in _MODE_CODE.items()}
_AUTO = _MODE_CODE["auto"]
_CLAMPED = int(CLAMPED)


@lru_cache(maxsize=16)
def quadrature(n):
    """Gauss-Legendre nodes and weights on [-1, 1] with ``n`` points (shared: do not modify)."""
    return np.polynomial.legendre.leggauss(int(n))


def pack_params(tire, soil, config=None, mode=None, soil_damping=None):
    """Pack tire, soil and options into the kernels' float64 parameter vector.

    Parameters
    ----------
    tire : Tire
        Tire parameters (SI).
    soil : Soil
        Soil parameters (SI).
    config : ModelConfig, optional
        Numerical options; default ``ModelConfig()``.
    mode : str, optional
        Overrides ``config.mode`` (``"rigid"``, ``"deformable"``, ``"auto"``).
    soil_damping : bool, optional
        Overrides ``config.soil_damping``.

    Returns
    -------
    ndarray
        Parameter vector of length ``kernels.NP``.
    """
    if not isinstance(tire, Tire):
        raise KimaValueError("tire", f"must be a solver.Tire, got {type(tire).__name__}")
    if not isinstance(soil, Soil):
        raise KimaValueError("soil", f"must be a solver.Soil, got {type(soil).__name__}")
    config = config or ModelConfig()
    mode = config.mode if mode is None else mode
    if mode not in _KIMA_MODES:
        raise KimaValueError("mode", f"must be 'rigid', 'deformable' or 'auto', got {mode!r}")
    damping = config.soil_damping if soil_damping is None else bool(soil_damping)
    p = np.zeros(K.NP)
    p[K.P_R], p[K.P_B], p[K.P_KT], p[K.P_DT] = tire.r, tire.b, tire.Kt, tire.Dt
    p[K.P_KC], p[K.P_KPHI], p[K.P_N] = soil.kc, soil.kphi, soil.n
    p[K.P_C], p[K.P_PHI], p[K.P_KX], p[K.P_KY] = soil.c, soil.phi, soil.Kx, soil.Ky
    p[K.P_CS], p[K.P_KR], p[K.P_C1], p[K.P_C2], p[K.P_KU] = soil.cs, soil.kr, soil.c1, soil.c2, soil.ku
    p[K.P_DAMP] = 1.0 if damping else 0.0
    p[K.P_MODE] = _MODE_CODE[mode]
    p[K.P_BRAKE] = 1.0 if config.braking == "exact" else 0.0
    p[K.P_VEPS] = config.v_eps
    p[K.P_DMAX] = tire.max_deflection
    p[K.P_HMAX] = config.h_max
    p[K.P_MEMDX] = config.memory_dx
    p[K.P_PI] = tire.inflation_pressure + tire.carcass_pressure
    p[K.P_MYSEED] = 1.0 if config.spin_moment == "seed" else 0.0
    p[K.P_SIGX] = config.relaxation_length  # transient slip (dynamic step only)
    p[K.P_SIGY] = config.relaxation_length_lateral
    p[K.P_CH] = soil.reload_damping  # damping on the eq. (2.14) line (dynamic contact, rut memory)
    p[K.P_RHO] = soil.reload_ratio  # two-slope reload loop (dynamic contact, rut memory); 1 = the line
    if soil.kc / tire.b + soil.kphi <= 0:  # eq. (4.1) modulus k = kc / b + kphi (Tire checks b > 0)
        raise KimaValueError("kphi", f"kc/b + kphi must be > 0 Pa/m^n, got {soil.kc / tire.b + soil.kphi} "
                                     f"for b = {tire.b} m")
    return p


@dataclass(frozen=True)
class SteadyResult:
    """Steady-state contact forces and state (SI; see docs/design.md §2 for signs).

    Attributes
    ----------
    Fx, Fy, Fz : float
        Soil forces on the wheel [N].
    My, Mz : float
        Soil moments on the wheel about the spin and vertical axes [N m].
    Rc : float
        Compaction resistance b R int(sigma sin theta) [N] (eq. 4.16 with R).
    sinkage : float
        Soil sinkage of the contact's lowest point [m].
    deflection : float
        Carcass deflection [m].
    slip, slip_angle : float
        Operating point [-], [rad].
    contact_length : float
        R (sin theta1 - sin theta2) [m].
    theta1, theta2 : float
        Entry and exit angles [rad].
    R : float
        Substitute-circle radius [m] (eq. 4.18).
    rut_depth : float
        Plastic rut depth after unloading [m] (eq. 2.14 with p = 0).
    clamped : bool
        The wheel hit its depth or rim limit (values clamped).
    flags : int
        Bit set, see :data:`FLAG_BITS`.
    mode : str
        Tire mode used (``"rigid"`` or ``"deformable"``).
    """

    Fx: float
    Fy: float
    Fz: float
    My: float
    Mz: float
    Rc: float
    sinkage: float
    deflection: float
    slip: float
    slip_angle: float
    contact_length: float
    theta1: float
    theta2: float
    R: float
    rut_depth: float
    clamped: bool
    flags: int
    mode: str

    @property
    def total_sinkage(self):
        """Tire sinkage: deflection + soil sinkage [m] (seed Table 4.3 'tire sinkage')."""
        return self.deflection + self.sinkage


@dataclass(frozen=True)
class SweepResult:
    """Array results of :func:`sweep`; same fields as :class:`SteadyResult` (arrays)."""

    Fx: np.ndarray
    Fy: np.ndarray
    Fz: np.ndarray
    My: np.ndarray
    Mz: np.ndarray
    Rc: np.ndarray
    sinkage: np.ndarray
    deflection: np.ndarray
    slip: np.ndarray
    slip_angle: np.ndarray
    contact_length: np.ndarray
    theta1: np.ndarray
    theta2: np.ndarray
    R: np.ndarray
    rut_depth: np.ndarray
    clamped: np.ndarray
    flags: np.ndarray


def _check_operating_point(load, slip, slip_angle, speed):
    load = check_finite("load", load)
    slip = check_finite("slip", slip)
    slip_angle = check_finite("slip_angle", slip_angle)
    speed = check_finite("speed", speed)
    if load < 0.0:
        raise KimaValueError("load", f"must be >= 0 N, got {load}")
    if not -1.0 <= slip <= 1.0:
        raise KimaValueError("slip", f"must be in [-1, 1], got {slip}")
    if abs(slip_angle) >= 0.5 * math.pi:
        raise KimaValueError("slip_angle", f"|slip_angle| must be < pi/2 rad, got {slip_angle}")
    if speed < 0.0:
        raise KimaValueError("speed", f"must be >= 0 m/s, got {speed}")
    return load, slip, slip_angle, speed


def _result(out, mode):
    """:class:`SteadyResult` from a kernel output vector (flag bits of ``CLAMPED`` mean clamped)."""
    flags = int(out[K.O_FLAG])
    return SteadyResult(*(float(out[j]) for j in range(K.O_FLAG)), clamped=bool(flags & _CLAMPED),
                        flags=flags, mode=mode)


def _mode_used(p, load):
    if p[K.P_MODE] != _AUTO:
        return _MODE_LABEL[p[K.P_MODE]]
    return "rigid" if p[K.P_PI] >= K.critical_pressure(p, load) else "deformable"


#: why a steady point is not reachable, per clamp bit (KIMA wording; the MF table reuses bit 1)
_CLAMP_REASONS = {Flag.SOIL_CLAMP: "soil sinkage clamped (theta1 = 90 deg)",
                  Flag.DEFL_CLAMP: "deflection clamped at the rim"}


def _clamp_reason(flags):
    return "; ".join(d for b, d in _CLAMP_REASONS.items() if int(flags) & int(b))


def steady_state(tire, soil, load, slip=0.0, slip_angle=0.0, speed=1.0, mode=None, config=None,
                 soil_damping=None, allow_clamped=False):
    """Steady rolling of a tire on soil at a given wheel load (vertical equilibrium Fz = load).

    Parameters
    ----------
    tire : Tire
        Tire (SI).
    soil : Soil
        Soil (SI).
    load : float
        Wheel load [N], >= 0.
    slip : float
        Longitudinal slip [-] in [-1, 1], eq. (4.22), > 0 driving.
    slip_angle : float
        Slip angle [rad], |alpha| < pi/2, eq. (4.25).
    speed : float
        Travel speed [m/s], >= 0 (soil damping rate, eq. 4.3).
    mode : str, optional
        ``"rigid"``, ``"deformable"`` or ``"auto"``; default ``config.mode``.
    config : ModelConfig, optional
        Numerical options.
    soil_damping : bool, optional
        Override ``config.soil_damping``.
    allow_clamped : bool
        Return a clamped result (the wheel sank to its radius or the carcass deflected to the
        rim: not an equilibrium at ``load``; ``clamped`` and ``flags`` say so) instead of raising.

    Returns
    -------
    SteadyResult

    Raises
    ------
    KimaClampedError
        The operating point is not reachable (clamped) and ``allow_clamped`` is false; the
        clamped result is the exception's ``result``.
    """
    config = config or ModelConfig()
    load, slip, slip_angle, speed = _check_operating_point(load, slip, slip_angle, speed)
    p = pack_params(tire, soil, config, mode, soil_damping)
    gx, gw = quadrature(config.n_quad)
    out = np.zeros(K.NO)
    K.steady(p, gx, gw, load, slip, math.tan(slip_angle), speed, out)
    r = _result(out, _mode_used(p, load))
    if r.clamped and not allow_clamped:
        raise KimaClampedError(
            "load", f"{load:g} N (slip {slip:g}, slip angle {math.degrees(slip_angle):g} deg) is not a "
            f"reachable steady state: {_clamp_reason(r.flags)}; the clamped contact carries Fz = "
            f"{r.Fz:g} N at sinkage {r.sinkage:g} m. Lower the load or use a stiffer soil/tire "
            f"(allow_clamped=True returns the clamped, flagged result)", result=r)
    return r


def contact_at(tire, soil, sinkage, deflection=0.0, slip=0.0, slip_angle=0.0, speed=1.0, vdown=0.0,
               config=None, soil_damping=None):
    """Contact forces at a given soil sinkage and deflection (no equilibrium solve, virgin soil).

    Parameters
    ----------
    tire, soil : Tire, Soil
        Model parameters (SI).
    sinkage : float
        Soil sinkage of the contact's lowest point [m].
    deflection : float
        Carcass deflection [m] (0: rigid tire, R = r).
    slip : float
        Longitudinal slip [-].
    slip_angle : float
        Slip angle [rad].
    speed : float
        Travel speed [m/s]; below ``config.v_eps`` the contact is the static one.
    vdown : float
        Downward velocity of the contact circle's centre [m/s] (soil damping, eq. 4.3).
    config : ModelConfig, optional
        Numerical options.
    soil_damping : bool, optional
        Override ``config.soil_damping``.

    Returns
    -------
    SteadyResult
        With ``Fz`` the soil's vertical force at that sinkage.
    """
    config = config or ModelConfig()
    _, slip, slip_angle, speed = _check_operating_point(0.0, slip, slip_angle, speed)
    z = check_finite("sinkage", sinkage)
    delta = check_finite("deflection", deflection)
    vdown = check_finite("vdown", vdown)
    if delta < 0.0:
        raise KimaValueError("deflection", f"must be >= 0 m, got {delta}")
    p = pack_params(tire, soil, config, "deformable" if delta > 0 else "rigid", soil_damping)
    gx, gw = quadrature(config.n_quad)
    out = np.zeros(K.NO)
    sv = min(1.0, speed / config.v_eps)
    c = np.array([z, delta, vdown, slip, math.tan(slip_angle), speed, sv, 0.0, 1.0, 0.0])
    K.contact_packed(p, gx, gw, c, np.zeros(0, dtype=np.int64), np.zeros(0), out)
    return _result(out, "deformable" if delta > 0 else "rigid")


def sweep(tire, soil, loads, slips=0.0, slip_angles=0.0, speed=1.0, mode=None, config=None,
          soil_damping=None, allow_clamped=False):
    """Steady states over broadcast arrays of operating points (numba, parallel).

    Parameters
    ----------
    tire, soil : Tire, Soil
        Model parameters (SI).
    loads : array_like
        Wheel loads [N].
    slips : array_like
        Longitudinal slips [-].
    slip_angles : array_like
        Slip angles [rad].
    speed : array_like
        Travel speeds [m/s].
    mode, config, soil_damping
        As in :func:`steady_state` (``"auto"`` selects per point).
    allow_clamped : bool
        Return clamped points (flagged in ``clamped`` and ``flags``) instead of raising.

    Returns
    -------
    SweepResult
        Arrays of the broadcast shape.

    Raises
    ------
    KimaClampedError
        Some point is not reachable (clamped) and ``allow_clamped`` is false; the message names
        the first such point, the exception's ``result`` is the whole sweep.
    """
    config = config or ModelConfig()
    arrs = np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in (loads, slips, slip_angles, speed)))
    shape = arrs[0].shape
    names = ("load", "slip", "slip_angle", "speed")
    flat = [np.ascontiguousarray(a.ravel()) for a in arrs]
    for name, a in zip(names, flat):
        bad = ~np.isfinite(a)
        if bad.any():
            raise KimaValueError(name, f"non-finite value at index {int(np.argmax(bad))}")
    if (flat[0] < 0).any():
        raise KimaValueError("load", f"must be >= 0 N (index {int(np.argmax(flat[0] < 0))})")
    if (np.abs(flat[1]) > 1).any():
        raise KimaValueError("slip", f"must be in [-1, 1] (index {int(np.argmax(np.abs(flat[1]) > 1))})")
    if (np.abs(flat[2]) >= 0.5 * math.pi).any():
        raise KimaValueError("slip_angle", "|slip_angle| must be < pi/2 rad")
    if (flat[3] < 0).any():
        raise KimaValueError("speed", "must be >= 0 m/s")
    p = pack_params(tire, soil, config, mode, soil_damping)
    gx, gw = quadrature(config.n_quad)
    out = np.zeros((flat[0].size, K.NO))
    K.steady_array(p, gx, gw, flat[0], flat[1], np.tan(flat[2]), flat[3], out)
    fields = {name: out[:, j].reshape(shape) for j, name in enumerate(K.OUTPUT_NAMES[:K.O_FLAG])}
    fl = out[:, K.O_FLAG].astype(np.int64).reshape(shape)
    res = SweepResult(**fields, clamped=(fl & _CLAMPED) > 0, flags=fl)
    if not allow_clamped and res.clamped.any():
        bad = np.flatnonzero(res.clamped.ravel())
        j = int(bad[0])
        raise KimaClampedError(
            "load", f"{bad.size} of {res.clamped.size} points are not reachable steady states; the first, "
            f"index {j} (load {flat[0][j]:g} N, slip {flat[1][j]:g}, slip angle "
            f"{math.degrees(flat[2][j]):g} deg): {_clamp_reason(int(fl.ravel()[j]))}, the clamped contact "
            f"carries Fz = {res.Fz.ravel()[j]:g} N (allow_clamped=True returns the flagged results)",
            result=res)
    return res


class TireModel:
    """Dynamic KIMA contact: what the FMU steps (carcass state and rut memory).

    The outputs end with the energy accumulators ``E_*`` [J] (:data:`solver.contract.ENERGIES`):
    the work the wheel motion did on the contact since the last :meth:`reset`, by mechanism; all
    but ``E_traction`` sum to the wrench work -int (Fx vx + Fy vy + Fz vz + My omega) dt
    (docs/model.md "Energy by mechanism").

    Parameters
    ----------
    tire : Tire
        Tire (SI).
    soil : Soil
        Soil (SI).
    config : ModelConfig, optional
        Options; ``config.mode`` must be ``"rigid"`` or ``"deformable"``.

    Examples
    --------
    >>> from solver import Tire, Soil, ModelConfig
    >>> m = TireModel(Tire.bridgestone_10_00_20(), Soil.upland_sandy_loam())
    >>> o = m.step(0.0, 0.6, 0.0, 0.0, 0.0, 0.0, 1e-3)   # wheel centre 0.6 m up: lifted
    >>> float(o["Fz"])
    0.0
    >>> o = m.step(0.0, 0.5, 0.0, 0.0, -0.1, 0.0, 1e-3)  # pressed in: the soil takes the work
    >>> bool(o["E_compaction"] > 0.0 and o["E_soil_elastic"] > 0.0 and o["E_shear_slip"] == 0.0)
    True
    """

    #: names of :attr:`outputs`, in order
    OUTPUT_NAMES = K.OUTPUT_NAMES

    def __init__(self, tire, soil, config=None):
        config = config or ModelConfig()
        if config.mode not in ("rigid", "deformable"):
            raise KimaValueError("mode", f"dynamic model needs 'rigid' or 'deformable', got {config.mode!r}")
        self.tire, self.soil, self.config = tire, soil, config
        self.p = pack_params(tire, soil, config)
        self.gx, self.gw = quadrature(config.n_quad)
        self.state = np.zeros(K.NS)
        self.mem_tag = np.full(int(config.memory_cells), np.iinfo(np.int64).min, dtype=np.int64)
        # the two-slope reload loop keeps each node's reload datum in a second block (kernels.RutMemory)
        self.mem_z = np.zeros(int(config.memory_cells) * (2 if soil.reload_ratio < 1.0 else 1))
        self.outputs = np.zeros(K.NO)
        self._idx = {name: j for j, name in enumerate(K.OUTPUT_NAMES)}
        # one kernel: with both relaxation lengths 0 it is the seed's instantaneous step
        self._kstep = K.step

    def step(self, x, z, vx, vy, vz, omega, h):
        """Advance by ``h`` [s] with inputs at the step start; return the outputs.

        Parameters
        ----------
        x : float
            Travelled distance of the wheel centre [m].
        z : float
            Wheel-centre height above the undisturbed soil surface [m].
        vx, vy, vz : float
            Wheel-centre velocity in the wheel frame [m/s] (vz up).
        omega : float
            Spin rate [rad/s], > 0 rolling forward.
        h : float
            Step [s], > 0.

        Returns
        -------
        _Outputs
            Read-only mapping name -> value over :attr:`outputs` (end of step).
        """
        if not (math.isfinite(x + z + vx + vy + vz + omega + h) and h > 0.0):  # one test, fast path
            for name, v in zip(("x", "z", "vx", "vy", "vz", "omega", "h"), (x, z, vx, vy, vz, omega, h)):
                if not math.isfinite(v):
                    raise KimaValueError(name, f"must be finite, got {v}")
            if h <= 0.0:
                raise KimaValueError("h", f"must be > 0 s, got {h}")
        self._kstep(self.p, self.gx, self.gw, self.state, self.mem_tag, self.mem_z,
                    float(x), float(z), float(vx), float(vy), float(vz), float(omega), float(h), self.outputs)
        return _Outputs(self.outputs, self._idx)

    def step_raw(self, x, z, vx, vy, vz, omega, h):
        """:meth:`step` without input checks (the caller checked them); returns :attr:`outputs`."""
        self._kstep(self.p, self.gx, self.gw, self.state, self.mem_tag, self.mem_z,
                    x, z, vx, vy, vz, omega, h, self.outputs)
        return self.outputs

    def kinematics(self, vx, vy, omega):
        """Slip [-], slip angle [rad] and rolling factor for a wheel-centre motion (eq. 4.22, 4.25)."""
        s, ta, sv, sdir = K.kinematics(self.p, float(vx), float(vy), float(omega), self.tire.r)
        return s, math.atan(ta), sv

    def get_state(self):
        """Copy of the whole internal state (deflection, time, transient slip, energy accumulators, rut memory)
        as one float64 array."""
        return np.concatenate([self.state, self.mem_tag.view(np.float64), self.mem_z, self.outputs])

    def set_state(self, s):
        """Restore a state returned by :meth:`get_state` (same configuration)."""
        s = np.asarray(s, dtype=np.float64)
        n, nz = self.mem_tag.size, self.mem_z.size
        if s.size != K.NS + n + nz + K.NO:
            raise KimaValueError("state", f"size {s.size} does not match this model ({K.NS + n + nz + K.NO})")
        self.state[:] = s[:K.NS]
        self.mem_tag[:] = s[K.NS:K.NS + n].copy().view(np.int64)
        self.mem_z[:] = s[K.NS + n:K.NS + n + nz]
        self.outputs[:] = s[K.NS + n + nz:]

    def reset(self):
        """Back to the initial state: undeflected carcass, virgin soil (also for the models it shares ruts with)."""
        self.state[:] = 0.0
        self.mem_tag[:] = np.iinfo(np.int64).min
        self.mem_z[:] = 0.0
        self.outputs[:] = 0.0

    def share_rut_memory(self, other):
        """Use the rut memory of ``other``: both models then write and read one soil track.

        For wheels running in one another's ruts (the rear tires of a vehicle in the front
        tires' tracks): the soil along the travelled distance ``x`` is one memory, so a wheel
        meets the plastic sinkage the other left (Wong's reloading line, eq. 2.14).  The ``x``
        inputs of the models must then be in one frame along the track (e.g. ground
        coordinates).  The memory is shared, not copied: :meth:`reset`, :meth:`set_state` and
        every step of either model act on both.

        Parameters
        ----------
        other : TireModel
            A model with the same ``memory_cells`` and ``memory_dx`` [m].

        Raises
        ------
        KimaValueError
            Different memory layouts, or a model without rut memory.
        """
        a, b = self.config, other.config
        if a.memory_cells != b.memory_cells or a.memory_dx != b.memory_dx:
            raise KimaValueError("memory_cells", "models sharing a rut memory need the same memory_cells and "
                                                 f"memory_dx, got {a.memory_cells}/{a.memory_dx} and "
                                                 f"{b.memory_cells}/{b.memory_dx}")
        if a.memory_cells == 0:
            raise KimaValueError("memory_cells", "the model has no rut memory to share (memory_cells = 0)")
        if self.mem_z.size != other.mem_z.size:
            raise KimaValueError("reload_ratio", "models sharing a rut memory must both use the two-slope reload "
                                                 "loop (reload_ratio < 1) or both not, got "
                                                 f"{self.soil.reload_ratio} and {other.soil.reload_ratio}")
        self.mem_tag, self.mem_z = other.mem_tag, other.mem_z

    def rut_profile(self, x0, x1):
        """Largest past sinkage z_A [m] at the memory nodes between ``x0`` and ``x1`` [m].

        Returns
        -------
        xs, za : ndarray
            Node positions [m] and recorded sinkage [m] (0 where the soil is virgin).
        """
        dx = self.config.memory_dx
        xs = np.arange(math.ceil(x0 / dx), math.floor(x1 / dx) + 1) * dx
        za = np.array([K.mem_lookup(self.mem_tag, self.mem_z, float(x), dx) for x in xs])
        return xs, za


class _Outputs:
    """Read-only name -> value view over a model's output array."""

    __slots__ = ("_a", "_i")

    def __init__(self, arr, idx):
        self._a, self._i = arr, idx

    def __getitem__(self, name):
        return float(self._a[self._i[name]])

    def keys(self):
        return self._i.keys()

    def as_dict(self):
        """Copy as a plain dict."""
        return {k: float(self._a[j]) for k, j in self._i.items()}
