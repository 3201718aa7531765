"""Mechanical models coupled to the tire instances (docs/cosim.md §2).

Every model is a :class:`solver.cosim.base.Mechanics`: constant mass
matrix, positions ``q``, generalised velocities ``u``, the linear map
``v_i = G_i u + c_i`` onto each wheel's (vx, vy, vz, omega) and the external
generalised forces.  Wheel frame and signs are docs/design.md §2 (x forward, y
left, z up, omega > 0 rolling forward, My about +y).

=========================  ==================================================
:class:`SingleWheelTester`  seed ch. 6.1/6.4.2: carrier pushed at constant
                            speed, constant vertical load, free spin
:class:`DropDriveTest`      seed ch. 4.3.1 (Adams): drop under a constant
                            load, then drive torque and lateral force
:class:`SweepRig`           seed ch. 4.3.3-4.3.5, 5.5.5-5.5.6: N wheels with
                            imposed vx, vy, omega, each under a constant load
:class:`Excavator`          Volvo EW180B-class wheeled excavator, 4 tires,
                            rigid body with heave, pitch, roll, planar motion
=========================  ==================================================
"""

import math
from dataclasses import dataclass

import numpy as np

from ..errors import KimaValueError
from ..model import check_finite
from .base import G_ACC, Mechanics, smooth_ramp

__all__ = ["SingleWheelTester", "DropDriveTest", "SweepRig", "Excavator", "ExcavatorParams",
           "smooth_ramp", "G_ACC"]


def _pos(name, v):
    v = check_finite(name, v)
    if v <= 0.0:
        raise KimaValueError(name, f"must be > 0, got {v}")
    return v


def _nonneg(name, v):
    v = check_finite(name, v)
    if v < 0.0:
        raise KimaValueError(name, f"must be >= 0, got {v}")
    return v


class SingleWheelTester(Mechanics):
    """Seed's single-wheel tester (ch. 6.1, 6.4.2): a wheel on a carrier.

    The carrier moves the wheel centre forward at a prescribed speed (0 while
    the wheel settles, then a smooth ramp to ``speed``) under a constant
    downward force ``load`` (the weight the excavator arm puts on it, gravity
    included).  The wheel is free to move vertically (mass ``mass``) and to
    spin (``Iy``); no drive or brake torque (a towed wheel).  An optional
    vertical damper ``c_carrier`` [N s/m] between carrier and ground stands
    for the arm's hydraulics; it carries no force in steady rolling.

    DOFs u = (vz [m/s], omega [rad/s]); q = (z [m]).

    Parameters
    ----------
    load : float
        Vertical load [N] (> 0).
    speed : float
        Push speed [m/s].
    r : float
        Unloaded tire radius [m]: the wheel starts touching the soil (z = r).
    mass : float
        Vertically moving mass [kg]; default ``load / g`` (a dead weight).
    Iy : float
        Spin inertia [kg m^2] (seed Table 4.1: 12.434).
    t_settle : float
        Standstill time before pushing [s].
    t_ramp : float
        Duration of the speed ramp [s].
    c_carrier : float
        Vertical carrier damping [N s/m].
    drive_torque : float
        Constant torque on the wheel after ``t_settle`` [N m] (0: towed).
    z0 : float, optional
        Start height of the wheel centre [m] (default ``r``: touching).
    """

    wheel_names = ("wheel",)
    dof_names = ("vz", "omega")
    channel_names = ("load", "push_speed")

    def __init__(self, load, speed=0.25, r=0.531, mass=None, Iy=12.434, t_settle=1.0, t_ramp=0.2,
                 c_carrier=0.0, drive_torque=0.0, z0=None):
        self.load = _pos("load", load)
        self.z0 = _pos("z0", z0) if z0 is not None else float(r)
        self.speed = check_finite("speed", speed)
        self.r = _pos("r", r)
        self.mass = _pos("mass", mass if mass is not None else self.load / G_ACC)
        self.Iy = _pos("Iy", Iy)
        self.t_settle = _nonneg("t_settle", t_settle)
        self.t_ramp = _nonneg("t_ramp", t_ramp)
        self.c_carrier = _nonneg("c_carrier", c_carrier)
        self.drive_torque = check_finite("drive_torque", drive_torque)
        self.M = np.diag([self.mass, self.Iy])
        self._G = np.zeros((1, 4, 2))
        self._G[0, 2, 0] = 1.0
        self._G[0, 3, 1] = 1.0
        self._c = np.zeros((1, 4))
        self._z = np.zeros(1)

    def push_speed(self, t):
        """Carrier speed at ``t`` [m/s]."""
        return self.speed * smooth_ramp(t, self.t_settle, self.t_ramp)

    def initial(self):
        return np.array([self.z0]), np.zeros(2), np.zeros(1)

    def wheel_kinematics(self, t, q):
        self._c[0, 0] = self.push_speed(t)
        self._z[0] = q[0]
        return self._G, self._c, self._z

    def qdot(self, t, q, u):
        return np.array([u[0]])

    def forces(self, t, q, u, y):
        torque = self.drive_torque if t >= self.t_settle else 0.0
        return np.array([-self.load - self.c_carrier * u[0], torque])

    def channels(self, t, q, u, y):
        return (self.load, self.push_speed(t))


class DropDriveTest(Mechanics):
    """Seed's Adams test of ch. 4.3.1: drop, then drive torque and lateral force.

    Phase 1 (0 <= t < ``t_drive``): the wheel starts with zero clearance
    (z = r), only the vertical DOF is free and a constant downward force
    ``load`` (gravity included) acts on the centre.  Phase 2: the wheel is
    free in x, y, z and spin; a drive torque ``torque`` and a lateral force
    ``lateral_force`` (towards +y) act as steps.  The seed applies the load
    to the tire part of the Adams model, so the inertia is the tire's own
    (Table 4.1: 95 kg, I_y = 12.434 kg m^2) unless ``mass`` says otherwise.

    With ``carrier_speed`` the wheel is held in x by a speed-controlled
    carrier in phase 2, as on the seed's single-wheel tester (ch. 6.1, pushed
    at constant speed by the excavator): the forward speed is prescribed (a
    smooth ramp from 0 to ``carrier_speed`` over ``t_carrier_ramp``), the
    carrier takes the longitudinal force, and y, z and the spin stay free.
    Then a constant torque sets the slip through the wheel's moment balance
    and the lateral force the slip angle, so phase 2 can reach a steady
    state (docs/cosim.md, drive-off).

    DOFs u = (vx, vy, vz, omega); q = (X, Y, z).  With a carrier the vx DOF
    stays locked at 0 and the prescribed speed enters as the constant part
    c of the wheel velocity.

    Parameters
    ----------
    load : float
        Vertical force [N] (seed: 30 kN).
    torque : float
        Drive torque in phase 2 [N m] (seed: 4 kN m).
    lateral_force : float
        Lateral force in phase 2 [N] (seed: 12 kN).
    t_drive : float
        End of phase 1 [s] (seed: 1 s).
    r : float
        Unloaded radius [m].
    mass : float
        Translational mass [kg].
    Iy : float
        Spin inertia [kg m^2].
    carrier_speed : float, optional
        Prescribed forward speed of phase 2 [m/s] (None: the wheel is free in x, the seed's set-up).
    t_carrier_ramp : float
        Duration of the carrier's speed ramp from ``t_drive`` [s] (> 0).
    """

    wheel_names = ("wheel",)
    dof_names = ("vx", "vy", "vz", "omega")
    channel_names = ("X", "Y", "drive_torque", "lateral_force")
    #: recorded channels holding the positions q (the modal view, solver.cosim.modal)
    position_channels = ("X", "Y", "wheel.z")

    def __init__(self, load=30e3, torque=4e3, lateral_force=12e3, t_drive=1.0, r=0.531, mass=95.0,
                 Iy=12.434, carrier_speed=None, t_carrier_ramp=0.5):
        self.load = _pos("load", load)
        self.torque = check_finite("torque", torque)
        self.lateral_force = check_finite("lateral_force", lateral_force)
        self.t_drive = _nonneg("t_drive", t_drive)
        self.r = _pos("r", r)
        self.mass = _pos("mass", mass)
        self.Iy = _pos("Iy", Iy)
        self.M = np.diag([self.mass, self.mass, self.mass, self.Iy])
        self._G = np.eye(4).reshape(1, 4, 4).copy()
        self._c = np.zeros((1, 4))
        self._z = np.zeros(1)
        self._lock1 = np.array([True, True, False, True])
        self.carrier_speed = None if carrier_speed is None else check_finite("carrier_speed", carrier_speed)
        self.t_carrier_ramp = _pos("t_carrier_ramp", t_carrier_ramp)
        self._lock2 = None if self.carrier_speed is None else np.array([True, False, False, False])

    def initial(self):
        return np.array([0.0, 0.0, self.r]), np.zeros(4), np.zeros(1)

    def carrier_velocity(self, t):
        """Prescribed forward speed of the carrier at ``t`` [m/s] (0 without a carrier)."""
        if self.carrier_speed is None:
            return 0.0
        return self.carrier_speed * smooth_ramp(t, self.t_drive, self.t_carrier_ramp)

    def wheel_kinematics(self, t, q):
        self._z[0] = q[2]
        self._c[0, 0] = self.carrier_velocity(t)
        return self._G, self._c, self._z

    def locked(self, t):
        return self._lock1 if t < self.t_drive else self._lock2

    def qdot(self, t, q, u):
        return np.array([u[0] + self.carrier_velocity(t), u[1], u[2]])

    def _phase2(self, t):
        return t >= self.t_drive

    def forces(self, t, q, u, y):
        p2 = self._phase2(t)
        return np.array([0.0, self.lateral_force if p2 else 0.0, -self.load, self.torque if p2 else 0.0])

    def channels(self, t, q, u, y):
        p2 = self._phase2(t)
        return (q[0], q[1], self.torque if p2 else 0.0, self.lateral_force if p2 else 0.0)


class SweepRig(Mechanics):
    """N independent wheels with imposed vx, vy and omega, each under a constant load.

    Every wheel settles at standstill for ``t_settle``, then its imposed
    velocities ramp smoothly to their targets over ``t_ramp`` and stay.
    Only the vertical motion is free (mass ``mass``, rig damper ``c_carrier``
    with zero force in steady state).  This is how seed ch. 4.3.3-4.3.5 and
    5.5.5-5.5.6 generate slip: spin 2 rad/s with varying vx (pure slip),
    vx = 1.05 m/s with varying vy (slip angle), both for combined slip.

    DOFs u = (vz_0 .. vz_{N-1}); q = (z_0 .. z_{N-1}).

    Parameters
    ----------
    load : float or array
        Vertical load per wheel [N].
    vx, vy, omega : array
        Imposed targets per wheel [m/s, m/s, rad/s] (broadcast to one length).
    r : float
        Unloaded radius [m] (start height).
    mass : float
        Vertical mass per wheel [kg]; default load / g.
    c_carrier : float
        Vertical rig damping per wheel [N s/m].
    t_settle, t_ramp : float
        Standstill and ramp durations [s].
    """

    def __init__(self, load, vx, vy, omega, r=0.531, mass=None, c_carrier=0.0, t_settle=0.5, t_ramp=0.3):
        vx, vy, om, ld = np.broadcast_arrays(np.asarray(vx, float), np.asarray(vy, float),
                                             np.asarray(omega, float), np.asarray(load, float))
        self.vx, self.vy, self.omega, self.load = (np.atleast_1d(a).astype(float).copy()
                                                   for a in (vx, vy, om, ld))
        for nm, arr in (("vx", self.vx), ("vy", self.vy), ("omega", self.omega), ("load", self.load)):
            if not np.all(np.isfinite(arr)):
                raise KimaValueError(nm, "must be finite")
        if np.any(self.load <= 0):
            raise KimaValueError("load", "must be > 0")
        nw = self.vx.size
        self.r = _pos("r", r)
        m = self.load / G_ACC if mass is None else np.full(nw, _pos("mass", mass))
        self.mass = m
        self.c_carrier = _nonneg("c_carrier", c_carrier)
        self.t_settle = _nonneg("t_settle", t_settle)
        self.t_ramp = _nonneg("t_ramp", t_ramp)
        self.wheel_names = tuple(f"p{i:02d}" for i in range(nw))
        self.dof_names = tuple(f"vz_{i:02d}" for i in range(nw))
        self.channel_names = ()
        self.M = np.diag(m)
        self._G = np.zeros((nw, 4, nw))
        for i in range(nw):
            self._G[i, 2, i] = 1.0
        self._c = np.zeros((nw, 4))
        self._s = None

    def initial(self):
        n = self.vx.size
        return np.full(n, self.r), np.zeros(n), np.zeros(n)

    def wheel_kinematics(self, t, q):
        s = smooth_ramp(t, self.t_settle, self.t_ramp)
        if s != self._s:
            self._c[:, 0] = s * self.vx
            self._c[:, 1] = s * self.vy
            self._c[:, 3] = s * self.omega
            self._s = s
        return self._G, self._c, np.asarray(q)

    def qdot(self, t, q, u):
        return u.copy()

    def forces(self, t, q, u, y):
        return -self.load - self.c_carrier * u


@dataclass(frozen=True)
class ExcavatorParams:
    """Volvo EW180B-class wheeled excavator (assumptions, see docs/cosim.md §2.4).

    Parameters
    ----------
    mass : float
        Operating mass [kg], wheels included.
    Ixx, Iyy, Izz : float
        Roll, pitch and yaw inertia about the centre of gravity [kg m^2].
    wheelbase : float
        Axle distance [m].
    track : float
        Tire-centre distance across an axle [m].
    cg_to_front : float
        Horizontal distance CG -> front axle [m].
    cg_height : float
        CG height above the ground with unloaded tires [m].
    wheel_Iy : float
        Spin inertia per wheel [kg m^2] (seed Table 4.1).
    r : float
        Unloaded tire radius [m].
    """

    mass: float = 17500.0
    Ixx: float = 14950.0
    Iyy: float = 49950.0
    Izz: float = 53230.0
    wheelbase: float = 2.60
    track: float = 1.94
    cg_to_front: float = 1.30
    cg_height: float = 1.25
    wheel_Iy: float = 12.434
    r: float = 0.531

    def __post_init__(self):
        for name in ("mass", "Ixx", "Iyy", "Izz", "wheelbase", "track", "cg_height", "wheel_Iy", "r"):
            _pos(name, getattr(self, name))
        c = check_finite("cg_to_front", self.cg_to_front)
        if not 0.0 < c < self.wheelbase:
            raise KimaValueError("cg_to_front", f"must be in (0, wheelbase={self.wheelbase}), got {c}")
        if self.cg_height <= self.r:
            raise KimaValueError("cg_height", f"must exceed the tire radius {self.r}, got {self.cg_height}")


class Excavator(Mechanics):
    """Four-wheeled excavator: rigid body on four tires, all-wheel drive, front steering.

    Body DOFs in the body frame: surge u_x, sway u_y, yaw rate r, heave w,
    pitch rate q (positive nose down, about +y), roll rate p (about +x, left
    side up); then the four wheel spin rates.  Pitch and roll are small
    angles; the axles are rigid (the EW180B's oscillating front axle is
    locked, the tires give all the compliance); no gyroscopic terms.  Wheel i
    sits at (a_i, b_i, -d) from the CG, d = cg_height - r.  Its hub velocity
    (u_x - b_i r - d q, u_y + a_i r + d p, w - a_i q + b_i p) is turned by
    the steer angle into the wheel frame; the transpose of that map gives the
    body forces and moments, so the load transfer by the CG height comes out
    of the kinematics.  The drive torque T_i acts on wheel i and -T_i on
    the body about the axle.  Each tire has its own rut memory (the rear
    tires do not see the front ruts: documented limitation).

    Drive: all wheels get T(t) = drive_torque * ramp(t; t_drive, t_drive_ramp)
    * clip((v_set - u_x) / v_band, 0, 1) (a torque ramp limited by a
    proportional speed governor).  Steering: Ackermann front angles for a mean
    angle ``steer`` ramped in over ``t_steer_ramp`` from ``t_steer``.

    Parameters
    ----------
    params : ExcavatorParams
    drive_torque : float
        Torque per wheel at the end of the ramp [N m].
    t_drive, t_drive_ramp : float
        Start and duration of the torque ramp [s] (before: settling at rest).
    v_set, v_band : float
        Governor set speed and band [m/s].
    steer : float
        Mean front steer angle [rad] (> 0 turns left).
    t_steer, t_steer_ramp : float
        Start and duration of the steering ramp [s].
    shared_ruts : bool
        The rear tires run in the front tires' ruts: the tire ``x`` inputs start at the wheels'
        positions along the body axis (a_i), so front and rear wheels of one side measure
        ``x`` in one frame, and the tire backends of a side share one rut memory
        (:attr:`rut_tracks`; FMU parameter ``rut_group``).  Exact for straight driving; in a
        turn the rear track runs inside the front one (off-tracking L^2 / 2R, 0.35 m at 15
        deg), which one shared memory per side does not represent.
    """

    wheel_names = ("FL", "FR", "RL", "RR")
    dof_names = ("ux", "uy", "yaw_rate", "w", "pitch_rate", "roll_rate",
                 "omega_FL", "omega_FR", "omega_RL", "omega_RR")
    channel_names = ("X", "Y", "psi", "Z", "pitch", "roll", "drive_torque", "steer_FL", "steer_FR",
                     "Fz_front", "Fz_rear", "Fz_left", "Fz_right")
    #: recorded channels holding the positions q (the modal view, solver.cosim.modal)
    position_channels = ("X", "Y", "psi", "Z", "pitch", "roll")

    #: the soil track each wheel runs on (with ``shared_ruts``)
    rut_tracks = ("left", "right", "left", "right")

    def __init__(self, params=None, drive_torque=6000.0, t_drive=1.0, t_drive_ramp=2.0, v_set=1.5,
                 v_band=0.3, steer=math.radians(15.0), t_steer=5.0, t_steer_ramp=1.0, shared_ruts=False):
        p = params or ExcavatorParams()
        self.p = p
        self.shared_ruts = bool(shared_ruts)
        self.drive_torque = check_finite("drive_torque", drive_torque)
        self.t_drive = _nonneg("t_drive", t_drive)
        self.t_drive_ramp = _nonneg("t_drive_ramp", t_drive_ramp)
        self.v_set = check_finite("v_set", v_set)
        self.v_band = _pos("v_band", v_band)
        self.steer = check_finite("steer", steer)
        if abs(self.steer) >= math.radians(45.0):
            raise KimaValueError("steer", f"must be below 45 deg in magnitude, got {math.degrees(self.steer)}")
        self.t_steer = _nonneg("t_steer", t_steer)
        self.t_steer_ramp = _nonneg("t_steer_ramp", t_steer_ramp)
        lf, lr = p.cg_to_front, p.wheelbase - p.cg_to_front
        hw = 0.5 * p.track
        self.a = np.array([lf, lf, -lr, -lr])
        self.b = np.array([hw, -hw, hw, -hw])
        self.d = p.cg_height - p.r
        self.M = np.diag([p.mass, p.mass, p.Izz, p.mass, p.Iyy, p.Ixx] + [p.wheel_Iy] * 4)
        self.mz_map = np.zeros((4, 10))
        self.mz_map[:, 2] = 1.0
        self._c = np.zeros((4, 4))
        self._z = np.zeros(4)
        self._delta = None
        self._G = None
        self._HX = None
        self._trig = (None, 0.0, 0.0)

    # -- inputs
    def steer_angles(self, t):
        """Front-left and front-right steer angles [rad] (Ackermann) at ``t``."""
        dm = self.steer * smooth_ramp(t, self.t_steer, self.t_steer_ramp)
        if dm == 0.0:
            return 0.0, 0.0
        L, tw = self.p.wheelbase, self.p.track
        R = L / math.tan(dm)                         # turn radius of the rear-axle centre
        return math.atan(L / (R - 0.5 * tw)), math.atan(L / (R + 0.5 * tw))

    def torque(self, t, ux):
        """Drive torque per wheel [N m] at ``t`` and surge speed ``ux`` [m/s]."""
        gov = min(1.0, max(0.0, (self.v_set - ux) / self.v_band))
        return self.drive_torque * smooth_ramp(t, self.t_drive, self.t_drive_ramp) * gov

    # -- model
    def initial(self):
        q0 = np.zeros(6)
        q0[3] = self.p.cg_height
        return q0, np.zeros(10), (self.a.copy() if self.shared_ruts else np.zeros(4))

    def _build_G(self, delta):
        if self._HX is None:
            d = self.d
            HX = np.zeros((4, 10))
            HY = np.zeros((4, 10))
            HX[:, 0], HX[:, 2], HX[:, 4] = 1.0, -self.b, -d      # hub velocity, body x
            HY[:, 1], HY[:, 2], HY[:, 5] = 1.0, self.a, d        # hub velocity, body y
            G0 = np.zeros((4, 4, 10))
            G0[:, 2, 3], G0[:, 2, 4], G0[:, 2, 5] = 1.0, -self.a, self.b
            G0[np.arange(4), 3, 6 + np.arange(4)] = 1.0
            self._HX, self._HY, self._G0 = HX, HY, G0
        cd, sd = np.cos(delta)[:, None], np.sin(delta)[:, None]
        G = self._G0.copy()
        G[:, 0] = cd * self._HX + sd * self._HY                  # wheel frame = hub frame turned by delta
        G[:, 1] = -sd * self._HX + cd * self._HY
        return G

    def wheel_kinematics(self, t, q):
        dl, dr = self.steer_angles(t)
        delta = (dl, dr, 0.0, 0.0)
        if delta != self._delta:
            self._G = self._build_G(np.array(delta))
            self._delta = delta
        self._z[:] = q[3] - self.d - self.a * q[4] + self.b * q[5]
        return self._G, self._c, self._z

    def qdot(self, t, q, u):
        c, s = math.cos(q[2]), math.sin(q[2])
        return np.array([u[0] * c - u[1] * s, u[0] * s + u[1] * c, u[2], u[3], u[4], u[5]])

    def forces(self, t, q, u, y):
        p = self.p
        T = self.torque(t, u[0])
        Q = np.zeros(10)
        Q[0] = p.mass * u[2] * u[1]          # body-frame Coriolis terms of the planar motion
        Q[1] = -p.mass * u[2] * u[0]
        Q[3] = -p.mass * G_ACC
        delta = self._delta if self._delta is not None else (0.0, 0.0, 0.0, 0.0)
        if delta != self._trig[0]:
            self._trig = (delta, sum(math.cos(x) for x in delta), sum(math.sin(x) for x in delta))
        # reaction -T about each wheel axle (-sin d, cos d, 0) in the body frame
        Q[4] = -T * self._trig[1]
        Q[5] = T * self._trig[2]
        Q[6:] = T
        return Q

    def gravity_force(self, q):
        """Generalised gravity force: -m g on the heave DOF [N]."""
        Q = np.zeros(10)
        Q[3] = -self.p.mass * G_ACC
        return Q

    def state_error(self, q, u):
        """Pitch or roll beyond 0.5 rad: the small-angle body model no longer holds."""
        if abs(q[4]) > 0.5 or abs(q[5]) > 0.5:
            return "left the model's small-angle range"
        return None

    def fast_model(self):
        """Compiled kernels of this model for the master (:func:`solver.cosim.fast.excavator_fast_model`)."""
        from .fast import excavator_fast_model

        return excavator_fast_model(self)

    def channels(self, t, q, u, y):
        dl, dr = self.steer_angles(t)
        fz = y[:, 2]
        return (q[0], q[1], q[2], q[3], q[4], q[5], self.torque(t, u[0]), dl, dr,
                fz[0] + fz[1], fz[2] + fz[3], fz[0] + fz[2], fz[1] + fz[3])
