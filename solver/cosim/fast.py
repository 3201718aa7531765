"""Compiled hot path of the Gauss-Seidel master (numba), for mechanics that provide one.

The generic master (:func:`solver.cosim.master.run`) calls a dozen small
numpy operations and Python methods of the mechanical model per macro step
(about 30 us for the excavator), which is as much as the four tire FMUs
themselves.  A mechanical model may instead provide a :class:`FastModel`:
one compiled ``advance`` kernel that does, in a single call per macro step,
exactly what the generic master does after the tire step (the same equations,
see the master's module docstring):

    q_{n+1} = q_n + h qdot(q_n, u_n)
    (M - h G^T J G) (u_{n+1} - u_n) = h [Q_ext(t_{n+1}, q_{n+1}, u_n) + G^T w_{n+1} + Mz map]
    x_{n+1} = x_n + h vx_n,   record row,   tire inputs U of step n+1

The model's own terms (G, qdot, Q_ext, its channels) are written here in numba; the
coupling update itself is not: ``advance`` calls the kernels of
:mod:`solver.cosim.coupling` (``add_tire_forces``, ``implicit_matrix``, ``lu_factor``,
``velocity_increment``, ``record_row``), the same ones the generic master's ``Coupler``
calls from Python.  So the loop in Python is only: the tire calls on fixed buffers
(``backend.stepper``), one kernel call, and the finite-difference Jacobian
probes every ``jacobian_interval`` steps (or, with :func:`fmi_loop`, the tire calls from
numba too).  The results equal the generic master's to round-off (tested), so every check
of the master carries over.

Kernel layout (all float64 unless said):

``S``   state ``[q (nq), u (n), x (nw)]``, optionally followed by the energy-audit accumulators
        (applied, gravity, tire work, input lag [J], :mod:`solver.cosim.energy`)
``P``   model parameters (the model's own layout)
``U``   (nw, 6) tire inputs, written by the kernel for the next step
``Y``   (nw, len(OUTPUTS)) tire outputs of this step, OUTPUTS order
``J``   (nw, 4, 4) tire Jacobians d(Fx, Fy, Fz, My)/d(vx, vy, vz, omega)
``rec`` (nrec, ncol) record, same columns as the generic master
``ctl`` int64 ``[irec, record_every, status, failed tire]``

Only the excavator has a fast model so far (:func:`excavator_fast_model`).
"""

import math
from dataclasses import dataclass

import numpy as np

from .._jit import njit
from ..contract import CHANNELS
from .base import G_ACC, smooth_ramp
from .coupling import add_tire_forces, implicit_matrix, lu_factor, record_row, velocity_increment
from .energy import _audit_step

__all__ = ["FastModel", "excavator_fast_model", "fmi_loop", "fmi_record"]

# columns of the tire output rows Y (solver.contract.CHANNELS; numba reads them as constants)
_Y_FZ = CHANNELS.index("Fz")
_Y_MZ = CHANNELS.index("Mz")
_Y_MY = CHANNELS.index("My")


@dataclass
class FastModel:
    """A mechanical model's compiled stepping kernels.

    Attributes
    ----------
    advance : numba dispatcher
        ``advance(k, h, S, P, U, Y, J, rec, ctl)``: update after the tire step of macro step
        ``k`` (time k h [s], step h [s]) and write the inputs of step k + 1 into ``U``.
    inputs : numba dispatcher
        ``inputs(t, S, P, U)``: tire inputs at time ``t`` [s] for the state ``S``.
    P : ndarray
        Parameter vector of the kernels.
    nq : int
        Number of positions at the head of ``S``.
    """

    advance: object
    inputs: object
    P: np.ndarray
    nq: int


# ---------------------------------------------------------------- excavator
# P layout of the excavator kernels
_E_MASS, _E_IXX, _E_IYY, _E_IZZ, _E_IW = 0, 1, 2, 3, 4
_E_A, _E_B = 5, 9                 # a_i (4), b_i (4): wheel positions from the CG [m]
_E_D, _E_L, _E_TW = 13, 14, 15    # CG height above the hubs, wheelbase, track [m]
_E_T, _E_TD, _E_TDR = 16, 17, 18  # drive torque [N m], ramp start, ramp duration [s]
_E_VSET, _E_VBAND = 19, 20        # governor set speed and band [m/s]
_E_STEER, _E_TS, _E_TSR = 21, 22, 23
_E_NP = 24
#: The excavator's Mz map (= Excavator.mz_map): every tire's Mz on the yaw DOF (a numba constant)
_EXC_MZ_MAP = np.zeros((4, 10))
_EXC_MZ_MAP[:, 2] = 1.0
#: First of the four energy-audit accumulators appended to the excavator state S (q 6, u 10, x 4)
_S_AUDIT = 20
#: the excavator has no rig-prescribed wheel velocities and no locked DOFs (energy audit)
_NO_RIG = np.zeros((4, 4))
_ALL_FREE = np.ones(10)


@njit
def _exc_steer(t, P):
    """Ackermann front steer angles (left, right) [rad] at time t [s] (= Excavator.steer_angles)."""
    dm = P[_E_STEER] * smooth_ramp(t, P[_E_TS], P[_E_TSR])
    if dm == 0.0:
        return 0.0, 0.0
    L, tw = P[_E_L], P[_E_TW]
    R = L / math.tan(dm)
    return math.atan(L / (R - 0.5 * tw)), math.atan(L / (R + 0.5 * tw))


@njit
def _exc_torque(t, ux, P):
    """Drive torque per wheel [N m] (= Excavator.torque)."""
    gov = min(1.0, max(0.0, (P[_E_VSET] - ux) / P[_E_VBAND]))
    return P[_E_T] * smooth_ramp(t, P[_E_TD], P[_E_TDR]) * gov


@njit
def _exc_G(t, P, G):
    """Fill the (4, 4, 10) wheel velocity map G at time t (= Excavator._build_G); return the angles."""
    dl, dr = _exc_steer(t, P)
    d = P[_E_D]
    G[:] = 0.0
    for i in range(4):
        delta = dl if i == 0 else (dr if i == 1 else 0.0)
        cd, sd = math.cos(delta), math.sin(delta)
        a, b = P[_E_A + i], P[_E_B + i]
        # hub velocity in the body frame: HX = (1, 0, -b, 0, -d, 0), HY = (0, 1, a, 0, 0, d)
        G[i, 0, 0] = cd
        G[i, 0, 1] = sd
        G[i, 0, 2] = -cd * b + sd * a
        G[i, 0, 4] = -cd * d
        G[i, 0, 5] = sd * d
        G[i, 1, 0] = -sd
        G[i, 1, 1] = cd
        G[i, 1, 2] = sd * b + cd * a
        G[i, 1, 4] = sd * d
        G[i, 1, 5] = cd * d
        G[i, 2, 3] = 1.0
        G[i, 2, 4] = -a
        G[i, 2, 5] = b
        G[i, 3, 6 + i] = 1.0
    return dl, dr


@njit
def _exc_fill_inputs(t, S, P, G, U):
    """Tire inputs U (4, 6) at time t for the state S; G is filled for t."""
    _exc_G(t, P, G)
    q3, q4, q5 = S[3], S[4], S[5]
    for i in range(4):
        U[i, 0] = S[16 + i]
        U[i, 1] = q3 - P[_E_D] - P[_E_A + i] * q4 + P[_E_B + i] * q5
        for r in range(4):
            acc = 0.0
            for j in range(10):
                acc += G[i, r, j] * S[6 + j]
            U[i, 2 + r] = acc


@njit
def excavator_inputs(t, S, P, U):
    """Tire inputs U (4, 6) [x, z, vx, vy, vz, omega] at time t [s] for the excavator state S."""
    G = np.empty((4, 4, 10))
    _exc_fill_inputs(t, S, P, G, U)


@njit
def excavator_advance(k, h, S, P, U, Y, J, rec, ctl):
    """One Gauss-Seidel velocity/position update of the excavator after the tire step k.

    Same equations as :func:`solver.cosim.master.run` with :class:`Excavator`
    (body-frame Coriolis terms, gravity, drive torque and its reaction on the
    body, tire wrenches through G^T, tire Mz on the yaw DOF, linearly
    implicit velocity update with the tire Jacobians J).  Writes the record
    row when due and the tire inputs of step k + 1 into U.  ``ctl[2]`` is set
    to 1 when the state is no longer finite, to 2 when pitch or roll exceed
    0.5 rad (the body model assumes small angles).

    Parameters
    ----------
    k : int
        Macro-step index (time k h).
    h : float
        Macro step [s].
    S, P, U, Y, J, rec, ctl : ndarray
        See the module docstring.
    """
    t = k * h
    G = np.empty((4, 4, 10))
    dl, dr = _exc_G(t, P, G)
    m = P[_E_MASS]
    u = S[6:16].copy()
    # q_{n+1} = q_n + h qdot(q_n, u_n)
    psi = S[2]
    c, s = math.cos(psi), math.sin(psi)
    qn = np.empty(6)
    qn[0] = S[0] + h * (u[0] * c - u[1] * s)
    qn[1] = S[1] + h * (u[0] * s + u[1] * c)
    for j in range(2, 6):
        qn[j] = S[j] + h * u[j]
    # Q_ext(t_{n+1}, q_{n+1}, u_n)
    T = _exc_torque(t + h, u[0], P)
    Q = np.zeros(10)
    Q[0] = m * u[2] * u[1]
    Q[1] = -m * u[2] * u[0]
    Q[3] = -m * G_ACC
    Q[4] = -T * (math.cos(dl) + math.cos(dr) + 2.0)
    Q[5] = T * (math.sin(dl) + math.sin(dr))
    for i in range(4):
        Q[6 + i] = T
    # the coupling update (solver.cosim.coupling): + G^T w + Mz on the yaw DOF,
    # (M - h G^T J G) du = h Q
    add_tire_forces(Q, G, Y, _EXC_MZ_MAP)
    Qt = Q.copy()                       # the update's total force (energy audit)
    A = np.zeros((10, 10))
    A[0, 0] = m
    A[1, 1] = m
    A[2, 2] = P[_E_IZZ]
    A[3, 3] = m
    A[4, 4] = P[_E_IYY]
    A[5, 5] = P[_E_IXX]
    for i in range(4):
        A[6 + i, 6 + i] = P[_E_IW]
    implicit_matrix(A, G, J, h)
    piv = np.empty(10, np.int64)
    if not lu_factor(A, piv):
        ctl[2] = 1
        return
    velocity_increment(A, piv, Q, h)     # Q now holds u_{n+1} - u_n
    for j in range(10):
        S[6 + j] = u[j] + Q[j]
    if S.shape[0] >= _S_AUDIT + 4:   # energy audit: the generic master's step (solver.cosim.energy)
        Qg = np.zeros(10)
        Qg[3] = -m * G_ACC
        _audit_step(h, u, S[6:16], Qt, Y, Y, G.reshape((16, 10)), U[:, 2:2 + _Y_MY + 1], _NO_RIG,
                    _ALL_FREE, Qg, _EXC_MZ_MAP, S[_S_AUDIT:_S_AUDIT + 4])
    for j in range(6):
        S[j] = qn[j]
    for i in range(4):
        S[16 + i] += h * U[i, 2]
    if not math.isfinite(S[6] + S[9] + S[10] + S[4]):
        ctl[2] = 1
    elif abs(S[4]) > 0.5 or abs(S[5]) > 0.5:   # pitch or roll beyond ~29 deg: small angles no more
        ctl[2] = 2
    # record row (generic master layout): per wheel [x, z advanced by h, v..., outputs], dofs, channels
    if (k + 1) % ctl[1] == 0 and ctl[0] < rec.shape[0]:
        row = rec[ctl[0]]
        o = record_row(row, U, Y, S[6:16], h)
        for j in range(6):
            row[o + j] = S[j]
        sl, sr = _exc_steer(t + h, P)
        row[o + 6] = _exc_torque(t + h, S[6], P)
        row[o + 7] = sl
        row[o + 8] = sr
        row[o + 9] = Y[0, _Y_FZ] + Y[1, _Y_FZ]
        row[o + 10] = Y[2, _Y_FZ] + Y[3, _Y_FZ]
        row[o + 11] = Y[0, _Y_FZ] + Y[2, _Y_FZ]
        row[o + 12] = Y[1, _Y_FZ] + Y[3, _Y_FZ]
        ctl[0] += 1
    # the inputs of step k + 1
    _exc_fill_inputs(t + h, S, P, G, U)


def excavator_fast_model(exc):
    """The :class:`FastModel` of an :class:`solver.cosim.mechanics.Excavator`.

    Parameters
    ----------
    exc : Excavator

    Returns
    -------
    FastModel
    """
    p = exc.p
    P = np.zeros(_E_NP)
    P[_E_MASS], P[_E_IXX], P[_E_IYY], P[_E_IZZ], P[_E_IW] = p.mass, p.Ixx, p.Iyy, p.Izz, p.wheel_Iy
    P[_E_A:_E_A + 4] = exc.a
    P[_E_B:_E_B + 4] = exc.b
    P[_E_D], P[_E_L], P[_E_TW] = exc.d, p.wheelbase, p.track
    P[_E_T], P[_E_TD], P[_E_TDR] = exc.drive_torque, exc.t_drive, exc.t_drive_ramp
    P[_E_VSET], P[_E_VBAND] = exc.v_set, exc.v_band
    P[_E_STEER], P[_E_TS], P[_E_TSR] = exc.steer, exc.t_steer, exc.t_steer_ramp
    return FastModel(advance=excavator_advance, inputs=excavator_inputs, P=P, nq=6)


# ---------------------------------------------------------------- FMU calls from compiled code
_FMI_LOOPS = {}     # (library path, advance kernel) -> compiled loop


def fmi_record(handles, nwrench):
    """Pack the FMU handles of the tires for :func:`fmi_loop`.

    Parameters
    ----------
    handles : sequence of dict
        ``backend.fmi_handles()`` of each tire (instances of one FMU binary).
    nwrench : int
        Outputs read on steps that are not recorded (the wrench: Fx, Fy, Fz, My, Mz).

    Returns
    -------
    tuple
        ``(comps, vin, vout, nwrench)``: uint64 component pointers, uint32 value references of
        the inputs and of the outputs, int.
    """
    comps = np.array([hd["component"] for hd in handles], dtype=np.uint64)
    return comps, np.ascontiguousarray(handles[0]["vin"]), np.ascontiguousarray(handles[0]["vout"]), int(nwrench)


def fmi_loop(library, advance):
    """A compiled macro-step loop that calls the FMUs' C functions directly.

    For tire backends that are instances of one FMU binary (``library``): per
    macro step and tire ``fmi2SetReal`` (6 inputs from ``U[i]``),
    ``fmi2DoStep``, ``fmi2GetReal`` (the wrench, or every output on a
    recorded step, into ``Y[i]``), then ``advance``.  No Python between the
    calls saves about 3 us per tire step against the ctypes path.

    The loop holds the GIL (``nogil=False``): a pythonfmu FMU runs Python
    inside its calls and re-enters the interpreter from this thread.  It is
    compiled per library (function addresses are constants of the machine
    code), so it is not cached on disk.

    Parameters
    ----------
    library : str
        Path of the FMU's shared library (already loaded by fmpy).
    advance : numba dispatcher
        The model's ``advance`` kernel (:class:`FastModel`).

    Returns
    -------
    numba dispatcher
        ``loop(k0, k1, h, S, P, U, Y, J, rec, ctl, fmi) -> k``: macro steps k0 .. k1 - 1 (step
        h [s]; ``S`` .. ``ctl`` as for ``advance``); returns the first step not done.  ``fmi`` is the
        tuple :func:`fmi_record` packs: ``comps`` (uint64) the fmi2Component pointers,
        ``vin``/``vout`` (uint32) the value references of the 6 inputs and of the outputs in
        OUTPUTS order, ``nwrench`` how many outputs to read on steps that are not recorded.  On a
        refused FMU call ``ctl[2] = 3`` and ``ctl[3]`` is the tire's index.
    """
    import ctypes

    key = (str(library), advance)
    if key in _FMI_LOOPS:
        return _FMI_LOOPS[key]
    lib = ctypes.PyDLL(str(library))
    ptr = ctypes.c_size_t          # pointers passed as integers (same width on 64-bit platforms)

    def cfun(name, *argtypes):
        return ctypes.CFUNCTYPE(ctypes.c_int, *argtypes)(ctypes.cast(getattr(lib, name), ctypes.c_void_p).value)

    fmi_set = cfun("fmi2SetReal", ptr, ptr, ptr, ptr)
    fmi_get = cfun("fmi2GetReal", ptr, ptr, ptr, ptr)
    fmi_do = cfun("fmi2DoStep", ptr, ctypes.c_double, ctypes.c_double, ctypes.c_int)

    @njit(nogil=False, cache=False)
    def loop(k0, k1, h, S, P, U, Y, J, rec, ctl, fmi):
        comps, vin, vout, nwrench = fmi
        pin = vin.ctypes.data
        pout = vout.ctypes.data
        nall = vout.shape[0]
        every = ctl[1]
        for k in range(k0, k1):
            t = k * h
            nread = nall if (k + 1) % every == 0 else nwrench
            for i in range(comps.shape[0]):
                c = comps[i]
                if fmi_set(c, pin, 6, U[i].ctypes.data) > 1 or fmi_do(c, t, h, 1) > 1:
                    ctl[2] = 3
                    ctl[3] = i
                    return k
                fmi_get(c, pout, nread, Y[i].ctypes.data)
            advance(k, h, S, P, U, Y, J, rec, ctl)
            if ctl[2] != 0:
                return k + 1
        return k1

    _FMI_LOOPS[key] = loop
    return loop
