"""A rigid wheel rolling on an FE soil bed: towed rolling and imposed slip (seed ch. 5.5.5, 6.4.2).

The wheel is a :class:`~solver.fe.contact.Wheel` of the Table 4.1 outer size (radius
``r = 0.531 m``, width ``b = 0.28 m``, :meth:`solver.model.Tire.bridgestone_10_00_20`),
smooth or with straight tread lugs (:data:`LUG_DEFAULTS`; the lugs stand on a cylinder of
``r - lug_height`` so the outer size stays ``r``). It rolls in +x over a soil bed meshed
fine under the track and graded outside it (:func:`rolling_mesh`):

- ``plane_strain=True``: a plane-strain slab (one hex layer, the wheel an infinitely wide
  cylinder across it; forces are per slab thickness and scaled by ``b / thickness``);
- ``plane_strain=False``: a 3-D strip, the half model ``y >= 0`` with the wheel's mid
  plane ``y = 0`` a symmetry plane (forces doubled).

Degrees of freedom of the wheel (a :class:`~solver.fe.contact.RigidBody`): the vertical
one is force controlled (mass ``load / g``, the wheel load ramped in with a half cosine
over ``load_time``), the rest imposed: the centre speed ``v`` (ramped in over
``ramp_time`` after the load), and either the spin ``omega = v / (r (1 - i))`` of the
imposed slip ``i`` (seed ch. 5.5.5, eq. 4.22: ``i = 1 - v / (r omega)``; ``i = 1`` is
the spin on the spot, centre held, ``r omega = speed``), or, towed (seed ch. 6.4.2, the
single-wheel tester pushed at 0.25 m/s), a free spin with the tire's moment of inertia
``Iy`` and no drive torque.

Sign conventions (world axes, z up, travel +x): ``Fx_N`` the soil's longitudinal force
on the wheel (positive = traction, a towed wheel's resistance is negative), ``Fz_N``
the vertical reaction (positive up), ``My_Nm`` the soil's moment about the axle (the
drive torque at steady state is ``-My``), ``sinkage_m`` the depth of the wheel's lowest
point below the undisturbed surface (the penalty intrusion subtracted), ``rut_depth_m``
the mean depth of the soil surface in the track after the wheel has passed.

Steady state (:func:`steady_state`): over the last ``window`` metres of travel, the mean
of each channel and its linear trend (least-squares slope times the window length); the
run is steady when the drift of ``Fx`` and ``Fz`` is at most ``tol_force`` (default 5 %)
of the load and the drift of the sinkage at most ``tol_sinkage`` (default 2 mm). The
steady values are the window means.

An impossible operating point is refused with :class:`~solver.errors.KimaImpossibleError`
naming the field: a slip outside ``[-1, 1]`` before the run, and a load the soil does not
carry when the wheel sinks to the rim (sinkage ``>= r - rim_radius``) during the run.

All quantities SI (m, s, N, N m, rad).
"""

import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import FEInstabilityError, KimaImpossibleError, KimaValueError
from ..model import Tire, check_finite
from .contact import MU_TREAD_SOIL, Motion, RigidBody, RigidContact, Wheel, check_penalty_floor
from .explicit import ExplicitSettings, FEModel, run
from .mesh import box_mesh, graded_axis, plane_strain_slab

__all__ = ["LUG_DEFAULTS", "MESH_PRESETS", "MAX_SLIP_ANGLE", "RollResult", "rolling_mesh", "roll", "steady_state",
           "roll_task", "spin_rate", "check_slip_angle", "G"]

G = 9.81
#: Tread-lug defaults. The seed models the Bridgestone 10.00-20's tread with solid elements
#: (Fig. 5.2) but gives no dimensions; these are this project's reading of a lug-type
#: (traction) pattern of the size: 20 bars per side, 20 mm high, 30 mm thick, across the
#: tread (angle 0; the angle only matters in 3-D).
LUG_DEFAULTS = dict(lugs=20, lug_height=0.020, lug_width=0.030, lug_angle=0.0)
#: Mesh presets: element size under the track [m], far away [m], soil depth [m], fine depth [m].
MESH_PRESETS = {
    "tiny": dict(h_fine=0.04, h_coarse=0.1, depth=0.3, fine_depth=0.08),
    "coarse": dict(h_fine=0.025, h_coarse=0.1, depth=0.4, fine_depth=0.12),
    "default": dict(h_fine=0.0125, h_coarse=0.1, depth=0.4, fine_depth=0.15),
    # a third mesh for convergence checks (docs/fe_rolling.md "The tread-soil penalty")
    "fine": dict(h_fine=0.0125 / 1.5, h_coarse=0.1, depth=0.4, fine_depth=0.15),
}


#: Flow rules a run may choose: the soil file's, or one of the MDPC's (docs/fe_materials.md).
FLOWS = ("file", "associated", "abaqus", "dilatancy")
#: Largest slip angle of a run [rad] (45 deg: the lateral drift then equals the travel; the
#: seed's runs go to 25 deg, its MF fits to 20 deg).
MAX_SLIP_ANGLE = math.radians(45.0)


def check_slip_angle(alpha):
    """The slip angle [rad] if it is in range, else :class:`KimaImpossibleError` (``slip_angle``).

    >>> round(check_slip_angle(0.1), 3)
    0.1
    """
    a = check_finite("slip_angle", alpha)
    if abs(a) > MAX_SLIP_ANGLE:
        raise KimaImpossibleError("slip_angle", f"must be within +-{math.degrees(MAX_SLIP_ANGLE):g} deg, got "
                                  f"{math.degrees(a):g} deg")
    return a


def _pos(name, value):
    v = check_finite(name, value)
    if v <= 0.0:
        raise KimaValueError(name, f"must be > 0, got {v}")
    return v


def spin_rate(speed, slip, radius):
    """Wheel centre speed and spin of an imposed slip (seed ch. 5.5.5, eq. 4.22).

    Parameters
    ----------
    speed : float
        Centre speed v [m/s] (for ``slip = 1``: the circumferential speed ``r omega``).
    slip : float
        Longitudinal slip ``i = 1 - v / (r omega)`` [-], in [-1, 1].
    radius : float
        Rolling radius r [m].

    Returns
    -------
    (v, omega) : (float, float)
        Centre speed [m/s] and spin [rad/s] (positive: rolling forward in +x).

    >>> v, w = spin_rate(0.25, 0.2, 0.5)
    >>> round(v, 3), round(w, 4)
    (0.25, 0.625)
    """
    slip = check_finite("slip", slip)
    if not -1.0 <= slip <= 1.0:
        raise KimaImpossibleError("slip", f"must be in [-1, 1], got {slip}")
    if slip == 1.0:
        return 0.0, speed / radius
    return speed, speed / (radius * (1.0 - slip))       # seed eq. 4.22 solved for omega


def rolling_mesh(travel, plane_strain=True, preset="coarse", width=0.28, radius=0.531, lead=0.35, pad=0.4,
                 growth=1.3, full=False, slip_angle=0.0):
    """Soil bed of a rolling run: fine under the track, graded outside.

    Parameters
    ----------
    travel : float
        Wheel travel [m] (the wheel starts at x = 0).
    plane_strain : bool
        Slab (True) or 3-D half strip ``y >= 0`` (False).
    preset : str
        Key of :data:`MESH_PRESETS`.
    width, radius : float
        Wheel width and radius [m] (the fine zone covers the contact).
    lead : float
        Fine zone before the start and after the end of the travel [m].
    pad : float
        Coarse soil beyond the fine zone in x (and beside the track in y) [m].
    growth : float
        Largest neighbour size ratio in the graded zones.
    full : bool
        3-D only: the full strip (both sides of the wheel's mid plane ``y = 0``) instead of
        the half strip ``y >= 0``.
    slip_angle : float
        Slip angle [rad] of a full-strip run: the wheel drifts by ``x tan(slip_angle)`` in
        y (seed eq. 4.25), and the fine zone follows it to the end of the fine zone in x.
        A negative angle gives the exact mirror image (y -> -y) of the positive one.

    Returns
    -------
    Mesh

    >>> m = rolling_mesh(0.1, plane_strain=False, preset="tiny", full=True, slip_angle=0.1)
    >>> n = rolling_mesh(0.1, plane_strain=False, preset="tiny", full=True, slip_angle=-0.1)
    >>> bool(np.allclose(np.sort(m.X[:, 1]), np.sort(-n.X[:, 1])))
    True
    """
    if preset not in MESH_PRESETS:
        raise KimaValueError("mesh", f"must be one of {sorted(MESH_PRESETS)}, got {preset!r}")
    p = MESH_PRESETS[preset]
    hf, hc = p["h_fine"], p["h_coarse"]
    travel = _pos("travel", travel)
    x0, x1 = -lead, travel + lead
    xs = graded_axis(x0 - pad, x1 + pad, hf, hc, fine=(x0, x1), growth=growth)
    zs = graded_axis(-p["depth"], 0.0, hf, hc, fine=(-p["fine_depth"], 0.0), growth=growth)
    if plane_strain:
        return plane_strain_slab(xs, zs, thickness=hf)
    yf = 0.5 * width + 2.0 * hf
    if not full:
        ys = graded_axis(0.0, yf + pad, hf, hc, fine=(0.0, yf), growth=growth)
        return box_mesh(xs, ys, zs)
    drift = x1 * abs(math.tan(check_finite("slip_angle", slip_angle)))   # seed eq. 4.25: y = x tan(alpha)
    ys = graded_axis(-yf - pad, yf + drift + pad, hf, hc, fine=(-yf, yf + drift), growth=growth)
    if slip_angle < 0.0:
        ys = -ys[::-1]                        # the mirror image of the positive angle's mesh
    return box_mesh(xs, ys, zs)


def _touch_height(shape, pts, yc, r):
    """Axle height [m] at which the wheel ``shape`` (axle at x = 0, y = ``yc``) just touches
    the highest of the points ``pts (n, 3)`` under it (bisection on the contact kernel's
    penetration test; ``r`` the outer radius)."""
    from .contact import penetration

    geo = shape.record()
    near = pts[np.abs(pts[:, 0]) < r]

    def inside(zc):
        return any(penetration(geo, p[0], p[1] - yc, p[2] - zc)[0] > 0.0 for p in near)

    hi, lo = r + 1e-6, r - 0.5 * r
    for _ in range(50):
        mid = 0.5 * (hi + lo)
        if inside(mid):
            lo = mid
        else:
            hi = mid
    return hi


def _ramp(s):
    """Half-cosine ramp 0 -> 1 over s in [0, 1]."""
    s = min(max(s, 0.0), 1.0)
    return 0.5 * (1.0 - math.cos(math.pi * s))


class _RimGuard:
    """Provider wrapper that ends the run when the wheel sinks to the rim."""

    def __init__(self, contact, body, radius, limit, load):
        self.contact, self.body, self.radius, self.limit, self.load = contact, body, radius, limit, load

    def apply(self, t, dt, x, v, f):
        self.contact.apply(t, dt, x, v, f)
        s = self.radius - self.body.c[2] - self.body.penetration
        if s >= self.limit:
            raise KimaImpossibleError(
                "load_N", f"{self.load:.6g} N is more than the soil carries: the wheel sank to the rim "
                f"(sinkage {s * 1e3:.1f} mm >= {self.limit * 1e3:.1f} mm at t = {t:.3f} s)")

    def energy(self):
        return self.contact.energy()

    def history(self):
        return self.contact.history()

    def check_stability(self, dt, dt_crit):
        return self.contact.check_stability(dt, dt_crit)


@dataclass
class RollResult:
    """Result of :func:`roll` (SI; forces of the whole wheel).

    Attributes
    ----------
    history : dict of 1-D arrays
        ``time_s, x_m, Fx_N, Fy_N, Fz_N, My_Nm, Mz_Nm, sinkage_m, omega_rad_s``.
    steady : dict
        :func:`steady_state` of the history (means, drifts, ``steady`` flag).
    rut_x_m, rut_depth_profile_m : ndarray
        Rut depth along the track after the run (mean over the track's width).
    rut_depth_m : float
        Mean rut depth over the passed track, away from the start and the wheel [m].
    status : str
        ``"ok"`` or ``"not_steady"``.
    params : dict
        The run's inputs.
    wall_s : float
        Wall time of the engine's step loop [s].
    n_elements : int
    mass_scaled : bool
    files : dict
    """

    history: dict
    steady: dict
    rut_x_m: np.ndarray
    rut_depth_profile_m: np.ndarray
    rut_depth_m: float
    status: str
    params: dict
    wall_s: float
    n_elements: int
    mass_scaled: bool
    files: dict = field(default_factory=dict)
    #: multi-pass runs (``roll(passes=N)``): the results of the earlier passes, first first
    earlier: list = field(default_factory=list)
    #: the soil at the end of the run: ``state`` (ne, NSTATE) material state, ``u`` (nn, 3)
    #: displacements [m], ``centroids`` (ne, 3) reference element centres [m]
    soil: dict = None

    @property
    def slip(self):
        """The run's longitudinal slip [-]: the imposed one, or for a towed run the slip of its
        steady spin, ``1 - v / (r omega)`` (seed eq. 4.22; a towed wheel skids, i < 0)."""
        p = self.params
        if p["slip"] is not None:
            return float(p["slip"])
        w = self.steady.get("omega_rad_s", math.nan)
        return 1.0 - p["v_mps"] / (p["radius_m"] * w) if w > 0.0 else math.nan

    def row(self):
        """The steady result in the gap/MF CSV columns (``docs/gap.md``, ``docs/mf.md``)."""
        p, s = self.params, self.steady
        return dict(load_N=p["load_N"], slip=self.slip, slip_angle_deg=math.degrees(p.get("slip_angle_rad", 0.0)),
                    inflation_kPa=p["inflation_kPa"], speed_mps=p["speed_mps"], towed=int(p["slip"] is None),
                    Fx_N=s["Fx_N"], Fy_N=s["Fy_N"], Mz_Nm=s["Mz_Nm"], My_Nm=s["My_Nm"], Fz_N=s["Fz_N"],
                    sinkage_m=s["sinkage_m"], rut_depth_m=self.rut_depth_m, status=self.status)


def steady_state(x, channels, window, load, tol_force=0.05, tol_sinkage=0.002):
    """Window mean / trend steady-state criterion (module docstring).

    Parameters
    ----------
    x : ndarray
        Travel [m] of the history rows.
    channels : dict of ndarray
        Histories (``Fx_N``, ``Fz_N``, ``sinkage_m`` at least) on ``x``.
    window : float
        Window length at the end of the travel [m].
    load : float
        Wheel load [N] (scale of the force tolerance).
    tol_force, tol_sinkage : float
        Largest drift over the window: fraction of the load [-], sinkage [m].

    Returns
    -------
    dict
        Per channel the window mean (same key) and ``<key>_drift``; ``steady`` (bool),
        ``window_m``, ``n_rows``.

    >>> x = np.linspace(0, 1, 101)
    >>> ch = {"Fx_N": -1e3 + 0 * x, "Fz_N": 1e4 + 0 * x, "sinkage_m": 0.02 + 0.01 * x}
    >>> s = steady_state(x, ch, 0.4, 1e4)
    >>> s["steady"], round(s["sinkage_m_drift"], 4)
    (False, 0.004)
    """
    window = _pos("window", window)
    sel = x >= x[-1] - window
    if sel.sum() < 5:
        raise KimaValueError("window", f"{window} m holds {int(sel.sum())} history rows (< 5): travel "
                             "further or record more often")
    xs = x[sel]
    out = dict(window_m=float(window), n_rows=int(sel.sum()))
    for k, y in channels.items():
        ys = np.asarray(y)[sel]
        slope = np.polyfit(xs - xs.mean(), ys, 1)[0] if np.ptp(xs) > 0 else 0.0
        out[k] = float(ys.mean())
        out[f"{k}_drift"] = float(abs(slope) * (xs[-1] - xs[0]))
    ok = (out["Fx_N_drift"] <= tol_force * load and out["Fz_N_drift"] <= tol_force * load
          and out["sinkage_m_drift"] <= tol_sinkage)
    out["steady"] = bool(ok)
    return out


def _soil(soil, flow="associated"):
    """The soil material; FE soil files get the flow rule ``flow`` (``"file"``: the file's)."""
    from .material import Material
    from .soilfile import FE_SOIL_FILES, FESoil, load_fe_soil
    if isinstance(soil, Material):
        return soil
    if soil is None:
        soil = "test_field"
    if isinstance(soil, str) and soil in FE_SOIL_FILES:
        fes = load_fe_soil(FE_SOIL_FILES[soil])
    elif isinstance(soil, (str, Path)):
        fes = load_fe_soil(soil)
    elif isinstance(soil, FESoil):
        fes = soil
    else:
        raise KimaValueError("soil", f"must be test_field, chapter5, a soil file, an FESoil or a Material, got "
                             f"{type(soil).__name__}")
    if flow not in FLOWS:
        raise KimaValueError("flow", f"must be one of {', '.join(FLOWS)}, got {flow!r}")
    return (fes if flow == "file" else fes.replace(flow=flow)).material()


def roll(soil=None, load=34e3, slip=None, speed=0.25, travel=1.0, plane_strain=True, mesh="coarse", lugs=False,
         tire=None, slip_angle=0.0, full=None, mu=MU_TREAD_SOIL, flow="file", gravity=True, load_time=0.25, ramp_time=0.2, window=None, mass_scaling_dt=None,
         inflation=None, out=None, name="roll", progress=True, history_points=400, tol_force=0.05,
         tol_sinkage=0.002, passes=1, lift_time=0.3, settle_time=0.1, run_out=0.5, deformable=None, subcycle=None,
         tire_dt=None, mass_rescale_interval=None, mass_scale_max=None, tire_d_theta=None, tire_fine_ahead=None,
         tread_penalty_floor=None, **engine):
    """Roll the rigid wheel (or the deformable tire) over the FE soil bed; histories and steady state.

    Parameters
    ----------
    soil : str, path, FESoil or Material, optional
        FE soil: a name of :data:`~solver.fe.soilfile.FE_SOIL_FILES` (``"test_field"``, the default:
        seed Table 6.6; ``"test_field_mc"``, ``"test_field_fitted"``: Table 6.6 as Mohr-Coulomb,
        without / with the cap fitted to ch. 6.4.1, docs/fe_materials.md; ``"test_field_triaxial"``:
        the triaxial-compression match with its cap fitted for ``hourglass_tangent=0.1``;
        ``"test_field_lode"``: that cone with Willam-Warnke's Mohr-Coulomb section, its cap refitted;
        ``"chapter5"``: Tables 5.7/5.8), a property file or an object.
    load : float
        Vertical wheel load [N] (force controlled).
    slip : float or None
        Imposed longitudinal slip [-] in [-1, 1]; ``None``: towed (free spin, no torque).
    slip_angle : float
        Slip angle alpha [rad], ``|alpha| <= MAX_SLIP_ANGLE``: the wheel keeps its heading
        along x and gets the lateral centre speed ``v_y = v tan(alpha)`` (seed eq. 4.25
        and ch. 5.5.6, which imposes lateral velocities the same way). Needs the 3-D full
        strip (``plane_strain=False``); ``Fy``, ``Mz`` are then the soil's lateral force and
        moment about the vertical through the wheel centre (``docs/design.md`` §2 signs).
    full : bool, optional
        3-D: model the full strip (default: only when ``slip_angle != 0``; the half strip
        with the symmetry plane otherwise).
    speed : float
        Centre speed [m/s] (seed ch. 6.4.2: 0.25 m/s).
    travel : float
        Travel of the wheel centre at ``speed`` after the ramps [m].
    plane_strain : bool
        Plane-strain slab (True) or 3-D half strip (False).
    mesh : str
        Mesh preset (:data:`MESH_PRESETS`).
    lugs : bool or dict
        False: smooth; True: :data:`LUG_DEFAULTS`; a dict overrides them.
    tire : Tire, optional
        Outer size, rim and inertia (default :meth:`Tire.bridgestone_10_00_20`).
    mu : float
        Tread-soil friction (seed section 5.3: 0.6).
    flow : str
        Flow rule of the MDPC soil (:data:`FLOWS`): ``"file"`` (default: the soil file's; the
        chapter-5 file has the seed's Abaqus potential, the test-field file the capped
        dilatancy), ``"associated"``, ``"abaqus"`` or ``"dilatancy"`` (``docs/fe_materials.md``;
        ``docs/fe_rolling.md``: the test-field soil blows up with the Abaqus potential and
        dilates without bound when associated).
    gravity : bool
        Gravity on the soil with a geostatic initial stress (K0 = nu / (1 - nu)).
    load_time, ramp_time : float
        Half-cosine ramps of the load and then of the speed [s].
    window : float, optional
        Steady-state window [m] (default ``min(0.4, travel / 2)``).
    mass_scaling_dt : float, optional
        Engine mass scaling target step [s] (the run is then flagged ``mass_scaled``).
    inflation : float, optional
        Inflation pressure [Pa] written in the result row (a rigid wheel has none; default
        the tire's).
    out : str or Path, optional
        Folder for ``<name>_history.csv``, ``<name>_rut.csv`` and ``<name>_history.png``.
    passes : int
        Passes of the wheel over the same track (default 1). With ``passes > 1`` the run goes
        on after each pass (:class:`_PassSchedule`): the wheel stops and is unloaded over
        ``lift_time`` [s] (speed and load half-cosine ramps down), the soil settles for
        ``settle_time`` [s], then the wheel is put back at x = 0 just touching the rut and the
        next pass ramps in as the first. The soil is never reset: the next pass meets the rut,
        the stresses and the material state (the cap hardening) the earlier one left.
        The first pass travels ``run_out`` [m] further (its stop imprint out of the later
        passes' reach); every pass is evaluated over the same stretch, its steady window at
        the end of ``travel`` and its rut over ``0 ... travel - contact half length``.
        Sinkage and rut depth are measured below the original surface (docs/gap.md).
    deformable : bool or TireSpec, optional
        Roll the reduced deformable tire of :mod:`solver.fe.tire` instead of the rigid wheel
        (True: its default :class:`~solver.fe.tire.TireSpec`; docs/fe_rolling.md "The deformable
        tire"): the full ring on the 3-D strip (its half width on the half strip; the whole
        width on the full strip, as a slip-angle run has it), inflated to ``inflation``
        (default the tire's) on the held rim first (:data:`~solver.fe.tiresoil.ROLL_INFLATE`),
        the rim the force-controlled body ``"wheel"`` tied to the bead, the tread-soil contact a
        :class:`~solver.fe.contact.SurfaceContact` (mu); the sinkage is that of the lowest tread
        node. Needs ``plane_strain=False``, no lugs, one pass.
    subcycle : int or "auto", optional
        Deformable tire only: advance the tire (its elements, the inflation, the rim tie and
        the tread-soil contact) with this many substeps per soil step
        (:meth:`~solver.fe.explicit.FEModel.subcycle`; docs/fe_rolling.md "Subcycling the
        tire"); ``"auto"``: the soil's step (``mass_scaling_dt``) over the tire's
        (``tire_dt``, or its stable step), rounded up. None: one global step (the tire mass
        scaled with the soil to ``mass_scaling_dt``).
    tire_dt : float, optional
        With ``subcycle``: the tire's mass-scaling target [s] (the calibrated tire of
        docs/fe_tire.md is calibrated at :data:`~solver.fe.tire.MASS_SCALING_3D`); None: the
        physical tire at its own stable step.
    mass_rescale_interval : int, optional
        Variable mass scaling of the soil (docs/fe.md "Variable mass scaling"): every this many
        soil steps, the soil elements whose step fell below ``mass_scaling_dt`` get their factor
        raised to meet it again (momentum kept; a subcycled tire keeps its factors). None (the
        default) or 0: off, the factors of the start only. The result's ``params`` then also
        hold the rescaling's counts (``mass_rescale_*``), the soil's largest factor and added
        mass fraction at the start and the end (``soil_mass_scale_factor[_start]``,
        ``soil_added_mass_fraction[_start]``) and the kinetic energy removed
        (``mass_scaling_energy_J``).
    tread_penalty_floor : float or "stable", optional
        Deformable tire with ``subcycle`` only: the smallest layer stiffness ``M / h`` of the
        tread-soil penalty [Pa/m] (:meth:`~solver.fe.contact.SurfaceContact.set_penalty_floor`);
        ``"stable"``: the largest the soil's step and the tire's substep allow
        (:meth:`~solver.fe.contact.SurfaceContact.stable_penalty_floor`). None (the default):
        the softer layer's own, which for the calibrated tire is its smeared tread foundation
        (``M / h`` about 1.1e8 Pa/m): the tread and the soil then overlap by 10-30 mm under the
        towed tire and the contact does spurious work (docs/fe_rolling.md "The tread-soil
        penalty"). The result's ``params`` hold the floor, the largest penetration and the
        contact's energy identity error in every deformable run.
    mass_scale_max : float, optional
        The largest element factor the rescaling may set [-] (default
        :data:`~solver.fe.explicit.MASS_SCALE_MAX`).
    tire_d_theta : float, optional
        Deformable tire only: one circumferential element angle [rad] all around the ring
        (:func:`~solver.fe.tiresoil.rolling_tire`); None (default): the tire mesh's 4 deg within
        32 deg of the bottom and 15 deg elsewhere, so that after about 0.45 m of rolling the
        contact lies on the 15 deg elements (docs/fe_rolling.md "The towed tests").
    tire_fine_ahead : float or "travel", optional
        Deformable tire only: the default ring's fine sector extended by this angle [rad] on the
        side that rolls into contact (:func:`~solver.fe.tiresoil.rolling_tire`); ``"travel"``: by
        the run's rotation (:func:`~solver.fe.tiresoil.travel_rotation`: the distance rolled after
        the load over a rolling radius 5 % under the outer one, more than a towed tire turns), so
        the contact stays on 4 deg elements all the way at fewer elements than the uniform ring
        (docs/fe_rolling.md "The travel ring"); not with ``tire_d_theta``.
    **engine
        Further :class:`~solver.fe.explicit.ExplicitSettings` fields.

    Returns
    -------
    RollResult
        Of the (last) pass; with ``passes > 1`` the earlier passes' results in ``earlier``.

    Raises
    ------
    KimaImpossibleError
        Slip outside [-1, 1] (field ``slip``), or the wheel sinks to the rim (``load_N``).
    """
    from .material import wave_modulus

    tire = tire or Tire.bridgestone_10_00_20()
    load = _pos("load_N", load)
    speed = _pos("speed_mps", speed)
    travel = _pos("travel", travel)
    passes = _check_passes(passes)
    alpha = check_slip_angle(slip_angle)
    if alpha != 0.0 and plane_strain:
        raise KimaValueError("plane_strain", "a slip-angle run needs the 3-D full strip (plane_strain=False)")
    full = (alpha != 0.0) if full is None else bool(full)
    if alpha != 0.0 and not full:
        raise KimaValueError("full", "a slip-angle run has no symmetry plane: it needs full=True")
    r, b = float(tire.r), float(tire.b)
    towed = slip is None
    v, omega = (speed, speed / r) if towed else spin_rate(speed, slip, r)
    vy = v * math.tan(alpha)                  # seed eq. 4.25: tan(alpha) = v_y / |v_x|
    lug = {}
    if lugs:
        lug = dict(LUG_DEFAULTS)
        if isinstance(lugs, dict):
            lug.update(lugs)
    shape_r = r - lug.get("lug_height", 0.0)
    deform = deformable is not None and deformable is not False
    if subcycle is not None and not deform:
        raise KimaValueError("subcycle", "subcycling is for the deformable tire (deformable=True)")
    for nm, val in (("tire_d_theta", tire_d_theta), ("tire_fine_ahead", tire_fine_ahead)):
        if val is not None and not deform:
            raise KimaValueError(nm, "the tire ring's mesh is for the deformable tire (deformable=True)")
    if tread_penalty_floor is not None:
        if not deform or subcycle is None:
            raise KimaValueError("tread_penalty_floor", "the tread-soil penalty floor is for the subcycled "
                                 "deformable tire (deformable=True, subcycle)")
        tread_penalty_floor = check_penalty_floor(tread_penalty_floor)
    if subcycle is not None and subcycle != "auto":
        if isinstance(subcycle, bool) or int(_pos("subcycle", subcycle)) != subcycle:
            raise KimaValueError("subcycle", f"must be a positive integer or 'auto', got {subcycle!r}")
    if tire_dt is not None:
        tire_dt = _pos("tire_dt", tire_dt)
        if subcycle is None:
            raise KimaValueError("tire_dt", "a separate tire step needs subcycle")
    tire_ms = mass_scaling_dt if subcycle is None else tire_dt     # the tire's mass-scaling target
    if deform and (plane_strain or lug or passes > 1):
        raise KimaValueError("deformable", "the deformable tire rolls on the 3-D strip only "
                             "(plane_strain=False, no lugs, one pass)")
    mat = _soil(soil, flow)
    msh = rolling_mesh(travel + (run_out if passes > 1 else 0.0), plane_strain, mesh, width=b, radius=r, full=full,
                       slip_angle=alpha)
    props = mat.props
    rho, M = float(props[1]), float(wave_modulus(props))
    thick = float(msh.X[:, 1].max())
    # the modelled part of the wheel: share of the load, mass and inertia
    share = thick / b if plane_strain else (1.0 if full else 0.5)
    scale = 1.0 / share
    p_infl = tire.inflation_pressure if inflation is None else inflation
    ts = None
    if deform:
        from .tiresoil import ROLL_INFLATE, rolling_tire, travel_rotation
        ahead = tire_fine_ahead
        if isinstance(ahead, str):
            if ahead != "travel":
                raise KimaValueError("tire_fine_ahead", f"must be an angle [rad] or 'travel', got {ahead!r}")
            ahead = travel_rotation(travel, speed, ramp_time, r)
        ts = rolling_tire(msh, mat, _pos("inflation", p_infl), spec=None if deformable is True else deformable,
                          mass_scaling_dt=tire_ms, d_theta=tire_d_theta, fine_ahead=ahead, full=full)
    t_pre = sum(ROLL_INFLATE) if deform else 0.0
    model = FEModel(ts.mesh if deform else msh, ts.materials if deform else [mat],
                    gravity=(0.0, 0.0, -G) if gravity else (0.0, 0.0, 0.0))
    if gravity:                               # geostatic initial stress, K0 = nu / (1 - nu)
        zc = msh.centroids()[:, 2]
        nu = float(props[3])
        sig0 = np.zeros((model.mesh.n_elements, 6))       # the tire (appended) starts unstressed
        zc = np.concatenate([zc, np.zeros(model.mesh.n_elements - msh.n_elements)])
        sig0[:, 2] = rho * G * np.minimum(zc, 0.0)
        sig0[:, 0] = sig0[:, 1] = nu / (1.0 - nu) * sig0[:, 2]
        model.initial_stress(sig0)
    model.fix("zmin", "xyz")
    model.roller("xmin", "x")
    model.roller("xmax", "x")
    if not plane_strain:
        if full:
            model.roller("ymin", "y")
        else:
            model.symmetry("ymin")
        model.roller("ymax", "y")
    if deform and not full:
        model.roller("tire_sym_y", "y")
    wheel_w = 10.0 if plane_strain else b
    shape = Wheel(shape_r, wheel_w, **lug)
    t_run = t_pre + load_time + ramp_time + travel / speed
    t_load, t_ramp = float(load_time), float(ramp_time)
    w_tire, i_tire = 0.0, 0.0
    if deform:
        from .tiresoil import tire_inertia
        m_t, i_tire = tire_inertia(ts.tm)
        w_tire = m_t * G if gravity else 0.0      # the tire's own weight is part of the load
    sched = None
    if passes > 1:
        sched = _PassSchedule(passes, t_load, t_ramp, travel / speed, _pos("lift_time", lift_time),
                              _pos("settle_time", settle_time), _pos("run_out", run_out) / speed)
        t_run = sched.t_end

    def vel(t):
        t = t - t_pre                         # the deformable tire is inflated first
        if sched is not None:
            k = sched.speed(t)
        else:
            k = _ramp((t - t_load) / t_ramp) if t_ramp > 0 else float(t >= t_load)
        return (v * k, vy * k, 0.0, 0.0, omega * k, 0.0)

    def fload(t):
        t = t - t_pre
        k = sched.load(t) if sched is not None else _ramp(t / t_load)
        return (0.0, 0.0, -share * (load - w_tire) * k, 0.0, 0.0, 0.0)

    mass = share * load / G
    # the deformable tire's ring carries its own inertia: the rim body gets the rest of the
    # wheel's (at least a tenth of it)
    iy = tire.Iy if not deform else max(tire.Iy - i_tire, 0.1 * tire.Iy)
    inertia = (share * tire.Ix, share * iy, share * tire.Iz)
    free = ("z", "ry") if towed else ("z",)
    motion = Motion(velocity=vel, free=free, mass=mass, inertia=inertia, load=fload)
    yc = 0.5 * thick if plane_strain else 0.0
    surface = msh.node_sets["zmax"]
    # start resting on the surface nodes: a wheel started above them (between two nodes, or
    # between two lugs) falls freely onto the soil and the impact trips the engine's energy
    # blow-up guard
    z0 = _touch_height(shape, msh.X[surface], yc, r) if not deform else float(ts.axle[2])
    body = RigidBody("wheel", shape, (0.0, yc, z0), motion=motion)
    vol = msh.volumes()
    m_nodes = np.zeros(msh.n_nodes)
    np.add.at(m_nodes, msh.conn, np.repeat(rho * vol[:, None] / 8.0, 8, axis=1))
    P = msh.X[msh.conn]
    edges = np.abs(np.stack([P[:, 1, 0] - P[:, 0, 0], P[:, 3, 1] - P[:, 0, 1], P[:, 4, 2] - P[:, 0, 2]], axis=1))
    dtc = float((1.0 / np.sqrt(np.sum(1.0 / edges ** 2, axis=1))).min() / math.sqrt(M / rho))
    safety = float(engine.get("safety", 0.9))
    if deform:
        guard, surf = _deformable_providers(model, ts, body, p_infl, mu, t_pre, float(tire.r - tire.rim_radius),
                                            load, tire_ms, safety, check=subcycle is None)
    else:
        contact = RigidContact.from_mesh([body], msh.X, msh.conn, surface, M, mass=m_nodes, mu=mu,
                                         record_every=1)
        contact.check_stability(safety * dtc, dtc)
        guard = _RimGuard(contact, body, r, float(tire.r - tire.rim_radius), load)
    if sched is not None:
        guard = _Repass(contact, body, r, guard.limit, load, sched, surface, shape, yc)
    model.add_provider(guard)
    n_sub, tire_ratio, soil_ratio = 0, math.nan, math.nan
    if subcycle is not None:
        from .tiresoil import subcycle_tire
        n_sub, tire_ratio, soil_ratio = subcycle_tire(model, ts, surf, mass_scaling_dt if mass_scaling_dt is not None else safety * dtc,
                              subcycle, tire_dt, safety, msh, mass_scaling_dt, tread_penalty_floor)
    rescale = {k: v for k, v in (("mass_rescale_interval", mass_rescale_interval),
                                 ("mass_scale_max", mass_scale_max)) if v is not None}
    settings = ExplicitSettings(t_end=t_run, mass_scaling_dt=mass_scaling_dt,
                                history_interval=(t_run if sched is None else sched.durations[0]) / int(history_points),
                                output_dir=None, name=name,
                                progress=progress, **engine, **rescale)
    cpu0 = time.process_time()
    try:
        res = run(model, settings)
    except FEInstabilityError as exc:
        # the soil under the wheel collapsed (an inverted element) deep on the way to the rim:
        # the same cause as sinking to the rim, so the same status
        sk = guard.sinkage if deform else r - body.c[2] - body.penetration
        if sk >= 0.5 * guard.limit:
            raise KimaImpossibleError(
                "load_N", f"{load:.6g} N is more than the soil carries: the soil under the wheel collapsed at "
                f"sinkage {sk * 1e3:.1f} mm on the way to the rim ({guard.limit * 1e3:.0f} mm): {exc}") from exc
        raise
    cpu = time.process_time() - cpu0
    h = res.history
    t = np.asarray(h["time_s"])
    hist = dict(time_s=t, x_m=np.asarray(h["wheel_x_m"]),
                Fx_N=scale * np.asarray(h["wheel_F_x_N"]), Fy_N=scale * np.asarray(h["wheel_F_y_N"]),
                Fz_N=scale * np.asarray(h["wheel_F_z_N"]), My_Nm=scale * np.asarray(h["wheel_M_y_Nm"]),
                Mz_Nm=scale * np.asarray(h["wheel_M_z_Nm"]),
                sinkage_m=(np.asarray(h["wheel_sinkage_m"]) if deform else
                           r - np.asarray(h["wheel_z_m"]) - np.asarray(h["wheel_penetration_m"])),
                omega_rad_s=np.asarray(h["wheel_w_y_rad_s"]))
    if not plane_strain and not full:
        hist["Fy_N"] = np.zeros_like(t)       # the symmetry plane carries the lateral force
        hist["Mz_Nm"] = np.zeros_like(t)
    win = min(0.4, 0.5 * travel) if window is None else window
    rolling = t >= t_pre + t_load + t_ramp
    if sched is not None:
        rolling = sched.rolling(t, passes - 1)
    ch = {k: hist[k][rolling] for k in ("Fx_N", "Fy_N", "Fz_N", "My_Nm", "Mz_Nm", "sinkage_m", "omega_rad_s")}
    st = steady_state(hist["x_m"][rolling], ch, win, load, tol_force, tol_sinkage)
    # the rut: the surface in the track after the run
    X = msh.X
    top = surface
    # the track: the strip the wheel's tread swept (y = x tan(alpha) +- b/2)
    track = (np.abs(X[top, 1] - X[top, 0] * math.tan(alpha)) <= 0.5 * b) if not plane_strain \
        else np.ones(top.size, bool)
    xt = X[top[track], 0]
    # the deflected tread's patch is longer: the circle through sinkage + deflection
    reach = st["sinkage_m"]
    if deform:
        from .tiresoil import tread_deflection
        reach += tread_deflection(res, ts)
    xu, prof, rut = _rut(xt, res.u[top[track], 2], float(hist["x_m"][-1]), reach, r)
    params = dict(load_N=load, slip=None if towed else float(slip), slip_angle_rad=alpha, speed_mps=speed,
                  travel_m=travel, plane_strain=bool(plane_strain), full_strip=bool(full), mesh=mesh, lugs=lug, mu=float(mu), radius_m=r, width_m=b,
                  inflation_kPa=p_infl / 1e3, tire_model="deformable" if deform else "rigid",
                  soil=getattr(mat, "name", "soil"), mass_scaling_dt=mass_scaling_dt, v_mps=v, vy_mps=vy,
                  omega_rad_s=omega, subcycle=n_sub, tire_dt=tire_dt,
                  tire_penalty_ratio=tire_ratio, soil_penalty_ratio=soil_ratio)
    if deform:
        params.update(_tread_contact_record(h, surf, rolling))
    # cost and the quasi-static check (the soil's kinetic energy against its internal energy)
    ke = np.asarray(h.get("kinetic_J", [0.0]))
    ie = np.asarray(h.get("internal_J", [0.0]))
    params.update(n_steps=int(res.n_steps), substeps=int(res.substeps), dt_s=float(res.t / max(res.n_steps, 1)), dt_min_s=float(res.dt_min),
                  cpu_s=float(cpu), element_steps_per_s=float(res.element_steps_per_s),
                  mass_scale_factor=float(res.mass_scale_factor),
                  added_mass_fraction=float(res.added_mass_fraction),
                  kinetic_to_internal=float(ke[rolling].max() / max(ie[-1], 1e-30)) if ke.size == t.size else math.nan,
                  energy_balance_error=float(res.energies.get("balance_error", math.nan)))
    if settings.mass_rescale_interval:          # variable mass scaling on: its record (off: none)
        params.update(mass_rescale_interval=int(settings.mass_rescale_interval),
                      mass_scale_max=float(settings.mass_scale_max),
                      mass_rescale_events=int(res.mass_rescale_events),
                      mass_rescaled_elements=int(res.mass_rescaled_elements),
                      mass_rescale_capped=int(res.mass_rescale_capped),
                      soil_mass_scale_factor_start=res.mass_rescale_factor[0],
                      soil_mass_scale_factor=res.mass_rescale_factor[1],
                      soil_added_mass_fraction_start=res.mass_rescale_added_fraction[0],
                      soil_added_mass_fraction=res.mass_rescale_added_fraction[1],
                      mass_scaling_energy_J=float(res.energies["mass_scaling"]))
    earlier = []
    if sched is not None:
        params.update(passes=passes, lift_time_s=float(lift_time), settle_time_s=float(settle_time))
        # each earlier pass: its rows, and the surface the provider kept when the wheel left it
        for k, snap in enumerate(guard.snapshots):
            sel = sched.in_pass(t, k)
            hk = {c: hist[c][sel] for c in hist}
            rk = sched.rolling(t, k)
            stk = steady_state(hist["x_m"][rk], {c: hist[c][rk] for c in ch}, win, load, tol_force, tol_sinkage)
            x_end = float(hist["x_m"][rk][-1])           # the end of the common stretch
            xk, pk, rutk = _rut(xt, snap[track, 2] - X[top[track], 2], x_end, stk["sinkage_m"], r)
            pk_params = dict(params, **{"pass": k + 1})
            pk_params["kinetic_to_internal"] = (float(ke[rk].max() / max(ie[-1], 1e-30)) if ke.size == t.size
                                                else math.nan)
            earlier.append(RollResult(history=hk, steady=stk, rut_x_m=xk, rut_depth_profile_m=pk, rut_depth_m=rutk,
                                      status="ok" if stk["steady"] else "not_steady", params=pk_params,
                                      wall_s=res.wall_s, n_elements=msh.n_elements, mass_scaled=bool(res.mass_scaled)))
        params["pass"] = passes
        last = sched.in_pass(t, passes - 1)
        hist = {c: hist[c][last] for c in hist}
    out_res = RollResult(history=hist, steady=st, rut_x_m=xu, rut_depth_profile_m=prof, rut_depth_m=rut,
                         status="ok" if st["steady"] else "not_steady", params=params, wall_s=res.wall_s,
                         n_elements=msh.n_elements, mass_scaled=bool(res.mass_scaled), earlier=earlier,
                         soil=dict(state=res.state, u=res.u, centroids=msh.centroids()))
    if out is not None:
        for k, e in enumerate(earlier):
            e.files = write_roll(e, Path(out), f"{name}_pass{k + 1}")
        out_res.files = write_roll(out_res, Path(out), f"{name}_pass{passes}" if earlier else name)
    return out_res


def _tread_contact_record(h, surf, rolling):
    """The tread-soil contact's record of a deformable-tire run: its penalty floor [Pa/m], the
    largest penetration while rolling [m] and the error of its energy identity at the end,
    ``|work + friction + elastic| / external work`` [-] (:meth:`SurfaceContact.energy`: the
    contact forces' work on the nodes is minus what the contact dissipates and stores; a
    positive excess is work the penalty did that no physics asked for, docs/fe_rolling.md
    "The tread-soil penalty")."""
    n = surf.name
    pen = np.asarray(h[f"{n}_penetration_m"])
    e = surf.energy()
    ext = float(np.asarray(h["external_work_J"])[-1])
    excess = e[f"{n}_work"] + e[f"{n}_friction"] + e[f"{n}_elastic"]
    return dict(tread_penalty_floor_Pa_m=float(surf.penalty_floor),
                tread_penetration_max_m=float(pen[rolling].max()) if pen.size == rolling.size else float(pen.max()),
                tread_contact_energy_error=float(abs(excess) / max(abs(ext), 1e-30)))


def _rut(xt, uz, x_end, sinkage, r):
    """Rut profile along the track and its mean over the passed part.

    ``xt`` reference x [m] and ``uz`` vertical displacement [m] of the track's surface nodes,
    ``x_end`` the wheel centre at the end [m], ``sinkage`` its steady sinkage [m], ``r`` the
    radius [m]. Returns ``(x, depth profile, mean rut depth)`` [m] (depths below the original
    surface, positive down; NaN mean when the run is shorter than the contact length)."""
    xu = np.unique(np.round(xt, 9))
    prof = np.array([-uz[np.isclose(xt, xx)].mean() for xx in xu])
    a = math.sqrt(2.0 * r * max(sinkage, 1e-3))        # contact half length (circle)
    pas = (xu >= 0.0) & (xu <= x_end - a)           # passed by the wheel's rear contact point
    rut = float(prof[pas].mean()) if pas.any() else math.nan
    return xu, prof, rut


def _check_passes(passes):
    """The number of passes as an int >= 1, else :class:`KimaValueError` (``passes``).

    >>> _check_passes(2)
    2
    """
    if isinstance(passes, bool) or not isinstance(passes, (int, np.integer, float)) or passes != int(passes) \
            or passes < 1:
        raise KimaValueError("passes", f"must be a whole number >= 1, got {passes!r}")
    return int(passes)


class _PassSchedule:
    """Time line of a multi-pass run (``roll(passes=N)``), all times [s].

    Every pass ramps the load in over ``t_load`` and then the speed over ``t_ramp`` and
    travels for ``t_travel``; the first one travels ``t_run_out`` further, so that the place
    where it stops (the static imprint of the unloading) lies beyond the reach of the later
    passes' contact. After each pass but the last, speed and load ramp down to zero over
    ``t_lift`` (half cosines) and the soil settles for ``t_settle`` with the wheel unloaded.
    Each pass is evaluated over the same stretch of soil: its rows at full speed up to
    ``t_travel`` after its ramps.

    >>> s = _PassSchedule(2, 0.1, 0.1, 1.0, 0.2, 0.1, t_run_out=0.5)
    >>> round(s.t_end, 6), s.start(1), round(s.load(0.05), 6), s.load(1.7), round(s.load(1.8), 6), s.speed(2.05)
    (3.2, 2.0, 0.5, 1.0, 0.5, 0.0)
    """

    def __init__(self, passes, t_load, t_ramp, t_travel, t_lift, t_settle, t_run_out=0.0):
        self.n = int(passes)
        self.t_load, self.t_ramp, self.t_lift = float(t_load), float(t_ramp), float(t_lift)
        self.t_travel = float(t_travel)
        self.t_pass = self.t_load + self.t_ramp + self.t_travel
        self.durations = [self.t_pass + float(t_run_out)] + [self.t_pass] * (self.n - 1)
        gap = self.t_lift + float(t_settle)
        self.starts = [0.0]
        for d in self.durations[:-1]:
            self.starts.append(self.starts[-1] + d + gap)
        self.t_end = self.starts[-1] + self.durations[-1]

    def start(self, k):
        """Start time of pass ``k`` (0-based) [s]."""
        return self.starts[k]

    def _local(self, t):
        k = 0
        while k + 1 < self.n and t >= self.starts[k + 1]:
            k += 1
        return k, t - self.starts[k]

    def load(self, t):
        """Load factor [-] at ``t``."""
        k, tau = self._local(t)
        if tau <= self.durations[k]:
            return _ramp(tau / self.t_load)
        return 1.0 - _ramp((tau - self.durations[k]) / self.t_lift)

    def speed(self, t):
        """Speed (and spin) factor [-] at ``t``."""
        k, tau = self._local(t)
        if tau <= self.durations[k]:
            return _ramp((tau - self.t_load) / self.t_ramp) if self.t_ramp > 0 else float(tau >= self.t_load)
        return 1.0 - _ramp((tau - self.durations[k]) / self.t_lift)

    def in_pass(self, t, k):
        """Mask of the times ``t`` (array) of pass ``k``: from its start to the end of its travel."""
        t0 = self.starts[k]
        return (t >= t0 - 1e-12) & (t <= t0 + self.durations[k] + 1e-9)

    def rolling(self, t, k):
        """Mask of the times of pass ``k`` at full speed over the common stretch (after its
        ramps, up to ``t_travel``; the first pass's run-out excluded)."""
        t0 = self.starts[k]
        return (t >= t0 + self.t_load + self.t_ramp) & (t <= t0 + self.t_pass + 1e-9)


class _Repass(_RimGuard):
    """Provider of a multi-pass run (the rim guard too): at the start of each later pass it
    keeps the soil surface (the rut the earlier pass left, wheel unloaded) and puts the wheel
    back at x = 0, at rest, just touching the deformed surface, with its lug phase and friction
    springs reset. The soil is not touched: its nodes, stresses and material state go on."""

    def __init__(self, contact, body, radius, limit, load, sched, surface, shape, yc):
        super().__init__(contact, body, radius, limit, load)
        self.sched, self.surface, self.shape, self.yc = sched, surface, shape, yc
        self.snapshots = []              # surface node positions (ns, 3) after each earlier pass

    def apply(self, t, dt, x, v, f):
        k = len(self.snapshots) + 1
        if k < self.sched.n and t >= self.sched.start(k) - 1e-12:
            pts = x[self.surface]
            self.snapshots.append(pts.copy())
            b = self.body
            z0 = _touch_height(self.shape, pts, self.yc, self.radius)
            b.c[:] = (0.0, self.yc, z0)
            b.R[:] = np.eye(3)
            b.pose[12:] = 0.0
            b.rotation_angle[:] = 0.0
            b.force[:] = 0.0
            self.contact.ft[:] = 0.0
        super().apply(t, dt, x, v, f)


def _deformable_providers(model, ts, body, inflation, mu, t_pre, limit, load, mass_scaling_dt, safety, check=True):
    """Inflation, rim tie (with the wheel columns) and tread-soil contact of a deformable-tire run
    (docs/fe_rolling.md "The deformable tire"); returns the wheel provider and the contact."""
    from .tire import InflationPressure
    from .tiresoil import ROLL_INFLATE, DeformableWheel, rim_tie, tire_soil_contact
    t_inf = ROLL_INFLATE[0]
    press = InflationPressure(ts.inner_faces, lambda t: inflation * _ramp(t / t_inf), factor=ts.tm.factor)
    model.add_provider(press)
    tie = rim_tie(ts, body, mass_scaling_dt)
    # the tester's vertical damper: 0.7 of critical for the rim mass on the soil and tire springs
    # in series, their stiffness estimated as the load over 50 mm of sinkage + deflection
    m_rim = 1.0 / body.motion.inv_mass[2]
    k_est = m_rim * G / 0.05                 # the modelled share of the load (m_rim g) over 50 mm
    wheel = DeformableWheel(tie, ts.mesh.node_sets["tire_tread"], t_pre, limit, load,
                            damping=2.0 * 0.7 * math.sqrt(k_est * m_rim))
    surf = tire_soil_contact(model, mu=mu)
    model.add_provider(surf)
    if check and mass_scaling_dt is None:     # the physical masses are the run's: check the contact springs
        from .tire import stable_step
        dt = safety * min(stable_step(ts.tm, safety=1.0), 1e9)
        surf.check_stability(dt, dt / safety)
    return wheel, surf


def _pyplot():
    """matplotlib.pyplot on a file backend (Agg unless an inline one is active)."""
    import matplotlib
    if matplotlib.get_backend().lower() not in ("agg", "module://matplotlib_inline.backend_inline"):
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def write_roll(r, out, name):
    """Histories and rut profile as CSV, and one PNG of them (forces, moment, sinkage, rut)."""
    plt = _pyplot()

    out.mkdir(parents=True, exist_ok=True)
    cols = list(r.history)
    csv = out / f"{name}_history.csv"
    np.savetxt(csv, np.column_stack([r.history[c] for c in cols]), delimiter=",", header=",".join(cols),
               comments="", fmt="%.9g")
    rcsv = out / f"{name}_rut.csv"
    np.savetxt(rcsv, np.column_stack([r.rut_x_m, r.rut_depth_profile_m]), delimiter=",",
               header="x_m,rut_depth_m", comments="", fmt="%.9g")
    h, s, p = r.history, r.steady, r.params
    x = h["x_m"]
    fig, ax = plt.subplots(2, 2, figsize=(11, 7))
    a = ax[0, 0]
    a.plot(x, 1e-3 * h["Fx_N"], label="Fx (traction +)")
    a.plot(x, 1e-3 * h["Fz_N"], label="Fz (vertical reaction)")
    if p.get("full_strip"):
        a.plot(x, 1e-3 * h["Fy_N"], label="Fy (lateral)")
    a.axhline(1e-3 * p["load_N"], color="k", lw=0.7, ls=":", label="load")
    a.axvspan(x[-1] - s["window_m"], x[-1], color="0.9", label="steady window")
    a.set_xlabel("wheel centre x [m]")
    a.set_ylabel("force on the wheel [kN]")
    a.legend(fontsize=8)
    a = ax[0, 1]
    a.plot(x, 1e-3 * h["My_Nm"], color="C2", label="My (about the axle)")
    if p.get("full_strip"):
        a.plot(x, 1e-3 * h["Mz_Nm"], color="C5", label="Mz (about the vertical)")
    a.set_xlabel("wheel centre x [m]")
    a.set_ylabel("soil moment on the wheel [kN m]")
    a.legend(fontsize=8)
    a = ax[1, 0]
    a.plot(x, 1e3 * h["sinkage_m"], color="C3")
    a.set_xlabel("wheel centre x [m]")
    a.set_ylabel("sinkage [mm]")
    a = ax[1, 1]
    a.plot(r.rut_x_m, 1e3 * r.rut_depth_profile_m, color="C4", label="surface depth at the end")
    a.axhline(1e3 * r.rut_depth_m, color="k", lw=0.7, ls="--", label=f"mean rut {1e3 * r.rut_depth_m:.1f} mm")
    a.axvline(x[-1], color="C3", lw=0.8, ls=":", label="wheel centre at the end")
    a.set_xlabel("x along the track [m]")
    a.set_ylabel("rut depth [mm]")
    a.legend(fontsize=8)
    for a in ax.flat:
        a.grid(alpha=0.3)
    mode = "towed" if p["slip"] is None else f"slip {p['slip']:+.2f}"
    if p.get("slip_angle_rad"):
        mode += f", slip angle {math.degrees(p['slip_angle_rad']):+.1f} deg"
    fig.suptitle(f"{'deformable tire' if p.get('tire_model') == 'deformable' else 'rigid wheel'} {'with lugs' if p['lugs'] else 'smooth'}, {p['load_N'] / 1e3:.1f} kN, {mode}, "
                 f"{p['speed_mps']:g} m/s, {'plane strain' if p['plane_strain'] else ('3-D full strip' if p.get('full_strip') else '3-D half strip')} ({p['mesh']}), "
                 f"{p['soil']}; steady: {s['steady']}", fontsize=9)
    fig.tight_layout()
    png = out / f"{name}_history.png"
    fig.savefig(png, dpi=110)
    plt.close(fig)
    return {"history_csv": csv, "rut_csv": rcsv, "history_png": png}


def roll_task(**case):
    """Sweep task (:func:`solver.fe.sweep.run_sweep`): one :func:`roll`, its steady row as a dict.

    An impossible operating point comes back as a row with ``status = "impossible:<field>"``
    and the message in ``error`` (so the sweep's other runs are unaffected)."""
    case = dict(case)
    case.setdefault("progress", False)
    try:
        res = roll(**case)
    except KimaImpossibleError as exc:
        return dict(load_N=case.get("load", math.nan), slip=case.get("slip") if case.get("slip") is not None
                    else math.nan, slip_angle_deg=math.degrees(case.get("slip_angle", 0.0)),
                    towed=int(case.get("slip") is None), status=f"impossible:{exc.field}", error=str(exc))
    row = res.row()
    row.update(wall_s=res.wall_s, n_elements=res.n_elements, error="")
    return row
