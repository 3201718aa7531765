"""Plate-sinkage runs on the explicit FE engine (the virtual bevameter's loading test).

A rigid rectangular plate (seed ch. 7: 280 mm long, 60-200 mm wide) is pushed into a soil
block (seed ch. 7: 1 m x 1 m x 0.5 m) along a sinkage path: constant speed to a target
sinkage, or a load-unload-reload sequence of targets. The plate is a
:class:`~solver.fe.contact.RigidBody` with an imposed displacement law, in penalty contact
with Coulomb friction (mu = 0.6, seed section 5.3) with the soil surface nodes
(:mod:`solver.fe.contact`). Geometries (``kind``):

- ``"3d"``: the rectangular plate on a 3-D block, as a quarter model (symmetry planes
  x = 0 and y = 0) or the full block; fixed bottom, rollers on the outer sides.
- ``"slab"``: a strip plate of the given width, infinitely long, on the engine's
  plane-strain slab (one hex layer, out-of-plane motion held), half model.
- ``"strip"``: the same strip plate on a 3-D block of ``strip_layers`` element layers in
  y between two roller planes: the 3-D check of the slab.

Meshes are tensor-product hex meshes, uniform ``h_fine`` under the plate (its edges on
element edges) and ``fine_pad`` beyond it, to a depth ``fine_depth``, then graded to
``h_coarse``. The path starts and ends each leg with a half-cosine velocity ramp
(``ramp_time``), so the soil is not hit by a velocity jump (a jump ``v`` sends a stress
wave ``rho c v`` into the soil, 17 kPa at 0.05 m/s on the chapter-5 soil).

Outputs: :class:`PlateResult` (pressure-sinkage history, energies and the energy balance);
with ``out`` the engine's history CSV, VTU fields and the deformed-mesh PNG, plus
``<name>_pressure_sinkage.csv`` and ``<name>_pressure_sinkage.png``. Units SI.

>>> p = sinkage_path([0.02, 0.01, 0.03], speed=0.05, ramp_time=0.01)
>>> round(p.t_end, 4), round(float(p.sinkage(p.t_end)), 6)
(1.03, 0.03)
"""

import bisect
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import KimaValueError
from ..model import check_finite
from .contact import MU_TREAD_SOIL, PENALTY_FACTOR, Motion, Plate, RigidBody, RigidContact
from .explicit import ExplicitSettings, FEModel, run
from .mesh import box_mesh, graded_axis, plane_strain_slab

__all__ = ["SinkagePath", "sinkage_path", "plate_mesh", "refine_axis", "plate_sinkage", "PlateResult",
           "energy_balance", "richardson", "KINDS", "EDGES", "DEFAULT_EDGE", "mesh_spacing"]

#: Geometries of :func:`plate_sinkage`.
KINDS = ("3d", "slab", "strip")

#: Where the plate edges lie in the mesh (:func:`plate_mesh`): midway between two node rows
#: (the surface nodes' tributary strips tile the plate) or on a node row.
EDGES = ("between", "node")
#: The default of :func:`plate_mesh` / :func:`plate_sinkage` (docs/fe.md "Plate edge": the
#: 3-D plate converges faster with it).
DEFAULT_EDGE = "between"

#: Seed ch. 7 soil block: 1 m long, 1 m wide, 0.5 m deep.
SEED_BLOCK = (1.0, 1.0, 0.5)
#: Seed ch. 7 plate length [m] (widths 60-200 mm).
SEED_PLATE_LENGTH = 0.28


def _edge(edge):
    e = DEFAULT_EDGE if edge is None else edge
    if e not in EDGES:
        raise KimaValueError("edge", f"must be one of {EDGES}, got {edge!r}")
    return e


def _pos(name, value):
    v = check_finite(name, value)
    if v <= 0.0:
        raise KimaValueError(name, f"must be > 0, got {v}")
    return v


# ---- the sinkage path -----------------------------------------------------------------


class SinkagePath:
    """Piecewise path of the plate sinkage with half-cosine velocity ramps.

    Each leg goes from one target sinkage to the next at ``speed``; its velocity rises
    from 0 as ``(1 - cos(pi tau / t_r)) / 2`` over ``t_r`` (``ramp_time``), stays at
    ``speed`` and falls back to 0 over the last ``t_r``. A leg of length ``L`` lasts
    ``L / speed + t_r``.

    Parameters
    ----------
    targets : sequence of float
        Sinkages [m] visited in turn from 0 (e.g. ``[0.02]``, or ``[0.02, 0.01, 0.03]``
        for load-unload-reload); consecutive targets must differ.
    speed : float
        Plate speed on the legs [m/s].
    ramp_time : float
        Ramp duration [s]; at most half the shortest leg's ``L / speed``.
    """

    def __init__(self, targets, speed, ramp_time):
        tg = [0.0] + [check_finite("profile", s) for s in np.atleast_1d(targets)]
        if len(tg) < 2:
            raise KimaValueError("profile", "needs at least one target sinkage")
        if min(tg) < 0.0:
            raise KimaValueError("profile", f"sinkages must be >= 0 m, got {tg[1:]}")
        self.speed = _pos("speed", speed)
        self.ramp_time = check_finite("ramp_time", ramp_time)
        if self.ramp_time < 0.0:
            raise KimaValueError("ramp_time", f"must be >= 0 s, got {self.ramp_time}")
        legs = np.diff(tg)
        if np.any(legs == 0.0):
            raise KimaValueError("profile", f"consecutive targets must differ, got {tg[1:]}")
        if self.ramp_time > 0.5 * float(np.min(np.abs(legs))) / self.speed:
            raise KimaValueError("ramp_time", f"{self.ramp_time} s is longer than half the "
                                 "shortest leg's travel time; lower it or the speed")
        self.targets = np.array(tg)
        self.durations = np.abs(legs) / self.speed + self.ramp_time
        self.starts = np.concatenate([[0.0], np.cumsum(self.durations)])
        self.t_end = float(self.starts[-1])
        self._starts = self.starts.tolist()
        self._durations = self.durations.tolist()
        self._targets = self.targets.tolist()

    def _leg(self, t):
        # pure Python (bisect on lists): called every engine step, numpy scalars cost ~0.4 ms
        k = min(max(bisect.bisect_right(self._starts, t) - 1, 0), len(self._durations) - 1)
        tau = min(max(t - self._starts[k], 0.0), self._durations[k])
        return k, tau

    def _unit(self, tau, T):
        """Distance [m per unit speed] travelled after ``tau`` on a leg of duration ``T``."""
        tr = self.ramp_time
        if tr == 0.0:
            return tau
        def ramp(s):       # integral of (1 - cos(pi s / tr)) / 2
            return 0.5 * s - tr / (2 * math.pi) * math.sin(math.pi * s / tr)
        if tau <= tr:
            return ramp(tau)
        if tau <= T - tr:
            return ramp(tr) + (tau - tr)
        return (T - tr) - ramp(T - tau)        # symmetric: total T - tr

    def sinkage(self, t):
        """Sinkage [m] at time ``t`` [s] (held at the last target after ``t_end``)."""
        k, tau = self._leg(float(t))
        tg = self._targets
        sgn = math.copysign(1.0, tg[k + 1] - tg[k])
        return tg[k] + sgn * self.speed * self._unit(tau, self._durations[k])

    def velocity(self, t):
        """Sinkage rate [m/s] at time ``t`` [s]."""
        k, tau = self._leg(float(t))
        T, tr = self._durations[k], self.ramp_time
        sgn = math.copysign(1.0, self._targets[k + 1] - self._targets[k])
        if t >= self.t_end or t < 0.0:
            return 0.0
        if tr == 0.0:
            r = 1.0
        elif tau < tr:
            r = 0.5 * (1.0 - math.cos(math.pi * tau / tr))
        elif tau > T - tr:
            r = 0.5 * (1.0 - math.cos(math.pi * (T - tau) / tr))
        else:
            r = 1.0
        return sgn * self.speed * r


def sinkage_path(profile, speed, ramp_time=None):
    """A :class:`SinkagePath`; ``profile`` a target sinkage [m] or a list of them.

    ``ramp_time`` defaults to the time of 10 % of the first leg (at most 0.02 s).
    """
    tg = np.atleast_1d(np.asarray(profile, dtype=float))
    if ramp_time is None and tg.size:
        v = _pos("speed", speed)
        legs = np.abs(np.diff(np.concatenate([[0.0], tg])))
        ramp_time = min(0.1 * abs(float(tg[0])) / v, 0.5 * float(legs.min()) / v, 0.02)
    return SinkagePath(tg, speed, 0.0 if ramp_time is None else ramp_time)


# ---- mesh -----------------------------------------------------------------------------


def _axis(edge, end, h, h_coarse, pad, growth, mirror, between=False):
    """Nodes on [0, end] (or [-end, end]): uniform spacing of at most ``h`` under the plate
    and ``pad`` beyond it, graded to ``h_coarse`` further out.

    ``between=False``: the plate edge on a node (``n`` elements of ``edge / n``).
    ``between=True``: the edge midway between two node rows: ``n - 1/2`` elements of
    ``edge / (n - 1/2)`` under the half plate, so the nodes' tributary strips (half an
    element at the symmetry plane, one element elsewhere) tile ``[0, edge]`` exactly.

    >>> _axis(0.05, 0.2, 0.02, 0.05, 0.0, 1.25, False, between=True)[:4].round(6).tolist()
    [0.0, 0.02, 0.04, 0.06]
    """
    if between:
        n_in = max(1, int(math.ceil(edge / h + 0.5 - 1e-9)))
        hh = edge / (n_in - 0.5)
        inner = hh * np.arange(n_in + 1)          # last node half an element beyond the edge
        e0 = float(inner[-1])
    else:
        n_in = max(1, int(math.ceil(edge / h - 1e-9)))
        hh = edge / n_in
        inner = np.linspace(0.0, edge, n_in + 1)
        e0 = edge
    f1 = min(end, max(edge + pad, e0))
    if e0 >= end - 1e-12:
        raise KimaValueError("block", f"the plate edge ({edge} m) and its first node row beyond it must lie "
                             f"inside the block (half size {end} m)")
    if f1 > e0 + 1e-12 or between:
        f1 = max(f1, min(end, e0 + hh))
        outer = graded_axis(e0, end, hh, max(h_coarse, hh), fine=(e0, f1), growth=growth) if end > f1 + 1e-12 \
            else np.linspace(e0, end, max(1, int(round((end - e0) / hh))) + 1)
        xs = np.concatenate([inner, outer[1:]])
    else:
        xs = inner
    if mirror:
        xs = np.concatenate([-xs[:0:-1], xs])
    return xs


def mesh_spacing(mesh, ax, by=None):
    """Node spacing at the plate edges [m]: ``(hx,)`` or ``(hx, hy)``.

    The length of the last element interval that starts inside the plate (``x < ax``;
    ``y < by``) on the surface node coordinates: the element size the plate edge sees.
    """
    out = []
    for i, e in ((0, ax), (1, by)):
        if e is None:
            continue
        c = np.unique(np.round(mesh.X[:, i], 12))
        k = int(np.searchsorted(c, e - 1e-12)) - 1     # the last coordinate below the edge
        out.append(float(c[k + 1] - c[k]) if 0 <= k < c.size - 1 else float("nan"))
    return tuple(out)


def refine_axis(xs, k):
    """Split every interval of the node coordinates ``xs`` into ``k`` equal parts.

    >>> refine_axis(np.array([0.0, 1.0, 3.0]), 2).tolist()
    [0.0, 0.5, 1.0, 2.0, 3.0]
    """
    xs = np.asarray(xs, dtype=float)
    if k == 1:
        return xs
    t = np.arange(k) / k
    inner = (xs[:-1, None] + t[None, :] * np.diff(xs)[:, None]).ravel()
    return np.concatenate([inner, xs[-1:]])


def plate_mesh(kind="3d", width=0.1, length=SEED_PLATE_LENGTH, block=SEED_BLOCK, h_fine=0.01, h_coarse=0.05,
               quarter=True, fine_pad=0.05, fine_depth=None, strip_layers=4, growth=1.25, subdivide=1,
               edge=None):
    """The soil mesh of a plate run (see the module docstring).

    Parameters
    ----------
    kind : {"3d", "slab", "strip"}
        Geometry.
    width, length : float
        Plate width (x for slab/strip, y for 3d) and length (x for 3d) [m].
    block : (float, float, float)
        Full soil block length (x), width (y) and depth [m].
    h_fine, h_coarse : float
        Element size under the plate and far away [m].
    quarter : bool
        3d only: quarter model (x >= 0, y >= 0) or the full block.
    fine_pad : float
        How far the fine zone extends beyond the plate edge [m].
    fine_depth : float or None
        Depth of the fine zone [m]; default ``max(0.1, 1.5 * width)`` (capped at the depth).
    strip_layers : int
        strip only: number of element layers (of ``h_fine``) in y.
    growth : float
        Largest ratio of neighbouring element sizes in the graded zone.
    subdivide : int
        Split every element edge of the mesh built from the sizes above into this many
        equal parts (3d and strip: each hex into ``subdivide^3``): a refinement with one
        constant ratio everywhere, graded zones included, for convergence studies
        (:func:`refine_axis`). With ``edge="between"`` only odd values keep the edge
        midway between node rows (an even split puts a node on it): even ones are refused.
    edge : {"between", "node"} or None
        Where the plate edges lie in the mesh (:data:`EDGES`; None: :data:`DEFAULT_EDGE`).
        ``"between"``: midway between two surface node rows, the element size under the
        plate ``edge / (n - 1/2) <= h_fine``, so the surface nodes' tributary strips tile
        the plate exactly; ``"node"``: on a node row, ``edge / n <= h_fine`` (each edge
        node's strip then reaches h/2 beyond the edge: the loaded footprint is too large by
        O(h), docs/fe.md "Plate edge").

    Returns
    -------
    mesh : Mesh
    half : (float, float)
        Half sizes of the plate along x and y [m] (y: the slab/strip thickness extent).
    """
    if kind not in KINDS:
        raise KimaValueError("kind", f"must be one of {KINDS}, got {kind!r}")
    edge = _edge(edge)
    width, length = _pos("width", width), _pos("length", length)
    h_fine = _pos("h_fine", h_fine)
    h_coarse = _pos("h_coarse", h_coarse)
    if h_coarse < h_fine:
        raise KimaValueError("h_coarse", f"must be >= h_fine = {h_fine} m, got {h_coarse}")
    bl = np.asarray(block, dtype=float).reshape(-1)
    if bl.shape != (3,) or not np.all(np.isfinite(bl)) or np.any(bl <= 0):
        raise KimaValueError("block", f"needs 3 positive sizes (length, width, depth) [m], got {block!r}")
    Lx, Ly, D = bl
    fine_pad = check_finite("fine_pad", fine_pad)
    if fine_pad < 0:
        raise KimaValueError("fine_pad", f"must be >= 0 m, got {fine_pad}")
    fd = min(D, max(0.1, 1.5 * width)) if fine_depth is None else _pos("fine_depth", fine_depth)
    if fd > D:
        raise KimaValueError("fine_depth", f"must be <= the block depth {D} m, got {fd}")
    ax = 0.5 * (length if kind == "3d" else width)
    if ax >= 0.5 * Lx:
        raise KimaValueError("block", f"the plate ({2 * ax} m) must be shorter than the block ({Lx} m) in x")
    k = int(subdivide)
    if k != subdivide or k < 1:
        raise KimaValueError("subdivide", f"must be a whole number >= 1, got {subdivide!r}")
    between = edge == "between"
    if between and k % 2 == 0:
        raise KimaValueError("subdivide", f"{k} would put a node row on the plate edge (edge='between'); "
                             "use an odd value or edge='node'")
    zs = refine_axis(graded_axis(-D, 0.0, h_fine, h_coarse, fine=(-fd, 0.0), growth=growth), k)
    full = kind == "3d" and not quarter
    xs = refine_axis(_axis(ax, 0.5 * Lx, h_fine, h_coarse, fine_pad, growth, full, between), k)
    if kind == "slab":
        mesh = plane_strain_slab(xs, zs, thickness=h_fine / k)
        return mesh, (ax, 0.5 * h_fine / k)
    if kind == "strip":
        n = int(strip_layers)
        if n != strip_layers or n < 1:
            raise KimaValueError("strip_layers", f"must be a whole number >= 1, got {strip_layers!r}")
        return box_mesh(xs, np.linspace(0.0, n * h_fine, n * k + 1), zs), (ax, 0.5 * n * h_fine)
    by = 0.5 * width
    if by >= 0.5 * Ly:
        raise KimaValueError("block", f"the plate ({width} m) must be narrower than the block ({Ly} m) in y")
    ys = refine_axis(_axis(by, 0.5 * Ly, h_fine, h_coarse, fine_pad, growth, full, between), k)
    return box_mesh(xs, ys, zs), (ax, by)


# ---- the run ---------------------------------------------------------------------------


@dataclass
class PlateResult:
    """Result of :func:`plate_sinkage` (SI).

    Attributes
    ----------
    time_s, sinkage_m, travel_m, pressure_Pa, force_N : ndarray
        History: time; sinkage of the soil under the plate (the plate's travel minus the
        mean penalty intrusion of the contact nodes); the plate's travel (the imposed
        path); mean contact pressure on the plate (force / plate area); the force on the
        whole plate (symmetry accounted for; for slab/strip on ``plate_area`` of the
        modelled strip).
    energies : dict
        Final energies [J] of the modelled part (engine's and contact provider's).
    balance : dict
        :func:`energy_balance` of the run.
    plate_area : float
        Contact area the pressure refers to [m^2] (the whole plate for 3d; the modelled
        strip's for slab/strip).
    n_elements : int
        Elements of the mesh.
    fe : FEResult
        The engine's result (fields, history, mass-scaling flags).
    files : dict
        Written files.
    params : dict
        The run's parameters.
    """

    time_s: np.ndarray
    sinkage_m: np.ndarray
    travel_m: np.ndarray
    pressure_Pa: np.ndarray
    force_N: np.ndarray
    energies: dict
    balance: dict
    plate_area: float
    n_elements: int
    fe: object
    files: dict = field(default_factory=dict)
    params: dict = field(default_factory=dict)

    @property
    def mass_scaled(self):
        """True when the engine scaled masses (rate effects such as c_s are then not physical)."""
        return bool(self.fe.mass_scaled)

    def pressure_at(self, sinkage):
        """Pressure [Pa] where the soil sinkage first reaches ``sinkage`` [m] on the first
        loading leg (linear interpolation between the two history rows around it).

        The first leg ends where the plate's travel (the imposed path) first decreases.
        The soil sinkage (travel minus the penalty intrusion) need not be monotone on
        coarse meshes, so the crossing is searched in time, not by sorting; a sinkage
        beyond the leg's largest is refused (``KimaValueError``). An array of
        sinkages gives an array of pressures.
        """
        if np.ndim(sinkage) > 0:
            return np.array([self.pressure_at(x) for x in np.asarray(sinkage, float).ravel()]).reshape(
                np.shape(sinkage))
        target = check_finite("sinkage", sinkage)
        dec = np.flatnonzero(np.diff(self.travel_m) < 0.0)
        k = int(dec[0]) + 1 if dec.size else self.travel_m.size
        s, p = self.sinkage_m[:k], self.pressure_Pa[:k]
        hit = np.flatnonzero(s >= target)
        if not hit.size:
            raise KimaValueError("sinkage", f"{target} m is not reached on the first loading leg "
                                 f"(largest {float(s.max())} m)")
        j = int(hit[0])
        if j == 0:
            return float(p[0])
        w = (target - s[j - 1]) / (s[j] - s[j - 1])
        return float(p[j - 1] + w * (p[j] - p[j - 1]))


def richardson(values, ratio):
    """Observed order and Richardson limit of a quantity on three meshes of one refinement ratio.

    Parameters
    ----------
    values : (3,) floats
        The quantity on the coarse, medium and fine mesh (any unit).
    ratio : float
        Constant refinement ratio h_coarse / h_medium = h_medium / h_fine (> 1).

    Returns
    -------
    dict
        ``order`` p = ln((f1 - f2) / (f2 - f3)) / ln r (NaN unless the differences
        have one sign: oscillatory or stalled convergence), ``limit`` the extrapolated
        value f3 - (f2 - f3) / (r^p - 1), ``errors`` the three values' relative
        differences from the limit, ``monotone``.

    >>> r = richardson([1.0 + 0.4, 1.0 + 0.1, 1.0 + 0.025], 2.0)   # error ~ h^2
    >>> round(r["order"], 12), round(r["limit"], 12)
    (2.0, 1.0)
    """
    f1, f2, f3 = (check_finite("values", v) for v in np.asarray(values, float).reshape(3))
    r = check_finite("ratio", ratio)
    if r <= 1.0:
        raise KimaValueError("ratio", f"must be > 1, got {r}")
    d1, d2 = f1 - f2, f2 - f3
    monotone = d1 * d2 > 0.0
    order = math.log(d1 / d2) / math.log(r) if monotone else math.nan
    limit = f3 - d2 / (r ** order - 1.0) if monotone and order > 0 else math.nan
    errors = [(f - limit) / limit if math.isfinite(limit) and limit != 0 else math.nan for f in (f1, f2, f3)]
    return dict(order=order, limit=limit, errors=errors, monotone=bool(monotone), values=[f1, f2, f3], ratio=r)


def energy_balance(energies, gravity_work=0.0):
    """External work against the energies it went into (the issue's 2 % check).

    ``W = contact_work + gravity_work`` (the plate's work on the soil and the work of
    gravity) against ``internal (elastic + plastic + hourglass) + kinetic + viscous
    + contact_friction + contact_damping + contact_elastic`` (the penalty springs' stored
    energy). Returns a dict with both sides, the parts and ``error`` = |W - sum| / max.
    """
    e = energies
    w = float(e["contact_work"]) + float(gravity_work)
    parts = {k: float(e.get(k, 0.0)) for k in ("internal", "plastic", "hourglass", "kinetic", "viscous",
                                               "contact_friction", "contact_damping", "contact_elastic")}
    total = (parts["internal"] + parts["kinetic"] + parts["viscous"] + parts["contact_friction"]
             + parts["contact_damping"] + parts["contact_elastic"])
    scale = max(abs(w), abs(total), 1e-300)
    return dict(external_work=w, gravity_work=float(gravity_work), sum=total, parts=parts,
                error=abs(w - total) / scale)


def _material(soil):
    from .material import Material
    from .soilfile import FESoil, load_fe_soil
    if soil is None:
        return FESoil.chapter5().material()
    if isinstance(soil, Material):
        return soil
    if isinstance(soil, FESoil):
        return soil.material()
    if isinstance(soil, (str, Path)):
        return load_fe_soil(soil).material()
    raise KimaValueError("soil", f"must be a Material, an FESoil, a soil file path or None, got "
                         f"{type(soil).__name__}")


def _box_lengths(X, conn):
    """Edge lengths ``(ne, 3)`` of tensor-product hex elements [m]."""
    P = X[conn]
    return np.abs(np.stack([P[:, 1, 0] - P[:, 0, 0], P[:, 3, 1] - P[:, 0, 1], P[:, 4, 2] - P[:, 0, 2]], axis=1))


def plate_sinkage(soil=None, width=0.1, length=SEED_PLATE_LENGTH, sinkage=0.02, speed=0.1, profile=None,
                  ramp_time=None, kind="3d", quarter=True, h_fine=0.01, h_coarse=0.05, block=SEED_BLOCK,
                  fine_pad=0.05, fine_depth=None, strip_layers=4, subdivide=1, edge=None, edge_rim=None,
                  plate_thickness=None, mu=MU_TREAD_SOIL,
                  penalty_factor=PENALTY_FACTOR, gravity=False, safety=0.9, mass_scaling_dt=None,
                  out=None, name="plate_sinkage", progress=True, field_interval=None, history_points=400,
                  **engine):
    """Push a rigid plate into a soil block and record the pressure-sinkage history.

    Parameters
    ----------
    soil : Material, FESoil, path or None
        Soil material; default the chapter-5 MDPC soil (seed Tables 5.7, 5.8).
    width, length : float
        Plate width and length [m] (seed ch. 7: length 0.28 m, widths 0.06-0.2 m);
        ``length`` is unused for the slab/strip (an infinitely long strip of ``width``).
    sinkage : float
        Target sinkage [m] (seed ch. 7: 0.02 m), used when ``profile`` is None.
    speed : float
        Plate speed [m/s]; default 0.1 (was 0.05): the chapter-5 soil's pressure changes by
        less than 0.2 % between 0.025 and 0.1 m/s on 50 and 25 mm meshes (kinetic energy
        ~1e-8 of the internal; docs/fe.md "Default plate run"), and the run takes half the
        steps. Rate effects the calibration fits (c_s) need runs at several speeds anyway.
    profile : sequence of float, optional
        Target sinkages visited in turn [m], e.g. ``[0.02, 0.01, 0.03]`` (load, unload,
        reload).
    ramp_time : float, optional
        Velocity ramp at the start and end of every leg [s] (:func:`sinkage_path`).
    kind : {"3d", "slab", "strip"}
        Geometry (module docstring).
    quarter : bool
        3d: quarter model with two symmetry planes (True) or the full block.
    h_fine, h_coarse, block, fine_pad, fine_depth, strip_layers, subdivide, edge
        Mesh (:func:`plate_mesh`) [m]; ``subdivide`` splits every element edge into that
        many parts (a constant-ratio refinement for convergence studies); ``edge``
        ``"between"`` (default) puts the plate edges midway between node rows, ``"node"``
        on them.
    edge_rim : float, optional
        Edge fade width of the plate [m] (:class:`~solver.fe.contact.Plate` ``rim``), 0 for
        a sharp edge. Default: ``edge="between"``: a quarter of the node spacing at the edge
        (the last row inside, half an element from the edge, slides h/2 before it reaches the
        edge and then sheds its load over h/4; the first row outside, half an element beyond
        the edge, is caught only after sliding h/4 under the plate. A rim of h/2 would reach
        that row at rest: a row beside the plate, above the plate's face by nearly the sinkage,
        was then pushed down through the face with a growing weight as it crept inwards, and
        the energy balance of a slab run missed 5 %); ``edge="node"``: ``h_fine / subdivide /
        2``, the reach of an edge node's tributary strip.
    plate_thickness : float, optional
        Height of the rigid plate body above its face [m] (:class:`~solver.fe.contact.Plate`
        ``thickness``): soil beside the sunk plate is held by its side faces up to this
        height. Default ``max(0.05, 1.5 * deepest target)``, so the soil heaving beside a
        deep plate stays below its top.
    mu : float
        Plate-soil friction coefficient (seed section 5.3: 0.6).
    penalty_factor : float
        Contact penalty factor (:mod:`solver.fe.contact`).
    gravity : bool
        Gravity with a geostatic initial stress (K0 = nu / (1 - nu)); default off.
    safety : float
        Time-step safety factor of the engine.
    mass_scaling_dt : float, optional
        Mass scaling target step [s]; the result is then flagged ``mass_scaled`` and rate
        effects (inertia, the damping coefficient c_s) are not physical.
    out : str or Path, optional
        Output folder (history CSV, VTU fields, PNGs, pressure-sinkage CSV).
    name : str
        Base name of the output files.
    progress : bool
        Progress bar on stderr.
    field_interval : float, optional
        Time between VTU frames [s] (default: first and last).
    history_points : int
        Number of history rows over the run.
    **engine
        Further :class:`~solver.fe.explicit.ExplicitSettings` fields (bulk viscosity,
        hourglass coefficients, Rayleigh damping, ...).

    Returns
    -------
    PlateResult
    """
    from .material import wave_modulus

    mat = _material(soil)
    if kind not in KINDS:
        raise KimaValueError("kind", f"must be one of {KINDS}, got {kind!r}")
    speed = _pos("speed", speed)
    if profile is None:
        profile = [_pos("sinkage", sinkage)]
    path = sinkage_path(profile, speed, ramp_time)
    depth = float(np.asarray(block, float).reshape(-1)[-1]) if np.size(block) == 3 else None
    if depth is not None and path.targets.max() >= 0.5 * depth:
        raise KimaValueError("sinkage", f"{path.targets.max()} m is not small against the block depth {depth} m")
    mu = check_finite("mu", mu)
    if mu < 0:
        raise KimaValueError("mu", f"must be >= 0, got {mu}")
    if int(history_points) < 2:
        raise KimaValueError("history_points", f"must be >= 2, got {history_points}")
    mesh, (ax, by) = plate_mesh(kind, width, length, block, h_fine, h_coarse, quarter, fine_pad, fine_depth,
                                strip_layers, subdivide=subdivide, edge=edge)
    edge = _edge(edge)
    spacing = mesh_spacing(mesh, ax, by if kind == "3d" else None)
    props = mat.props
    rho = float(props[1])
    M = float(wave_modulus(props))
    model = FEModel(mesh, [mat], gravity=(0.0, 0.0, -9.81) if gravity else (0.0, 0.0, 0.0))
    model.fix("zmin", "xyz", name="bottom")
    if kind == "3d" and quarter:
        model.symmetry("xmin")
        model.symmetry("ymin")
        model.roller("xmax", "x")
        model.roller("ymax", "y")
    elif kind == "3d":
        for s, d in (("xmin", "x"), ("xmax", "x"), ("ymin", "y"), ("ymax", "y")):
            model.roller(s, d)
    else:
        model.symmetry("xmin")
        model.roller("xmax", "x")
        if kind == "strip":
            model.roller("ymin", "y")
            model.roller("ymax", "y")
    if gravity:
        zc = mesh.centroids()[:, 2]
        nu = float(props[3])
        szz = rho * 9.81 * zc                 # zc <= 0: compression (tension positive)
        sig0 = np.zeros((mesh.n_elements, 6))
        sig0[:, 2] = szz
        sig0[:, 0] = sig0[:, 1] = nu / (1.0 - nu) * szz
        model.initial_stress(sig0)
    # the plate: face at z = 0, centred on the symmetry axes; imposed sinkage law
    if edge_rim is not None:
        rim = check_finite("edge_rim", edge_rim)
    elif edge == "between":        # a quarter of the node spacing at the edge (see the docstring)
        rim = 0.25 * min(spacing)
    else:                          # the reach of an edge node's tributary strip
        rim = 0.5 * h_fine / int(subdivide)
    if rim < 0.0:
        raise KimaValueError("edge_rim", f"must be >= 0 m, got {rim}")
    thick = (max(0.05, 1.5 * float(path.targets.max())) if plate_thickness is None
             else _pos("plate_thickness", plate_thickness))
    if kind == "3d":
        shape = Plate(2 * ax, 2 * by, thickness=thick, rim=rim)
    else:
        shape = Plate(2 * ax, 10.0 * (2 * by + 1.0), thickness=thick, rim=rim)   # a strip across the whole slab
    motion = Motion(displacement=lambda t: (0.0, 0.0, -path.sinkage(t), 0.0, 0.0, 0.0))
    plate = RigidBody("plate", shape, (0.0, 0.0, 0.0), motion=motion)
    surface = mesh.node_sets["zmax"]
    vol = mesh.volumes()
    m_nodes = np.zeros(mesh.n_nodes)
    np.add.at(m_nodes, mesh.conn, np.repeat(rho * vol[:, None] / 8.0, 8, axis=1))
    contact = RigidContact.from_mesh([plate], mesh.X, mesh.conn, surface, M, mass=m_nodes,
                                     penalty_factor=penalty_factor, mu=mu)
    # stability of the penalty springs with the engine's step (box elements: l_e = (sum 1/h_i^2)^-1/2)
    le = 1.0 / np.sqrt(np.sum(1.0 / _box_lengths(mesh.X, mesh.conn) ** 2, axis=1))
    dtc = float(le.min() / math.sqrt(M / rho))
    contact.check_stability(safety * dtc, dtc)
    model.add_provider(contact)
    settings = ExplicitSettings(t_end=path.t_end, safety=safety, mass_scaling_dt=mass_scaling_dt,
                                history_interval=path.t_end / int(history_points), output_dir=out, name=name,
                                progress=progress, field_interval=field_interval, **engine)
    res = run(model, settings)
    h = res.history
    t = np.asarray(h["time_s"])
    travel = -np.asarray(h["plate_z_m"])
    s = travel - np.asarray(h["plate_penetration_m"])   # the soil surface's sinkage under the plate
    Fz = np.asarray(h["plate_F_z_N"])
    if kind == "3d":
        sym = 4.0 if quarter else 1.0
        area = 4.0 * ax * by
    else:
        sym = 1.0
        area = ax * 2.0 * by                 # the modelled half strip: half width x thickness
    force = sym * Fz
    pressure = force / area if kind == "3d" else Fz / area
    w_grav = 0.0
    if gravity:
        w_grav = float(np.sum(m_nodes * -9.81 * res.u[:, 2]))
    bal = energy_balance(res.energies, w_grav)
    params = dict(kind=kind, quarter=bool(quarter), width=float(width), length=float(length),
                  profile=path.targets[1:].tolist(), speed=speed, ramp_time=path.ramp_time, h_fine=float(h_fine), subdivide=int(subdivide), edge_rim=float(rim),
                  plate_thickness=float(thick),
                  edge=edge, spacing=[float(a) for a in spacing],
                  h_coarse=float(h_coarse), block=[float(b) for b in np.asarray(block, float)], mu=mu,
                  penalty_factor=float(penalty_factor), gravity=bool(gravity), safety=float(safety),
                  mass_scaling_dt=mass_scaling_dt, soil=getattr(mat, "name", "soil"))
    result = PlateResult(time_s=t, sinkage_m=s, travel_m=travel, pressure_Pa=pressure, force_N=force, energies=dict(res.energies),
                         balance=bal, plate_area=area, n_elements=mesh.n_elements, fe=res,
                         files=dict(res.files), params=params)
    if out is not None:
        result.files.update(_write(result, Path(out), name))
    return result


def _write(r, out, name):
    """Pressure-sinkage CSV and PNG (pressure vs sinkage, energies vs time)."""
    import matplotlib
    if matplotlib.get_backend().lower() not in ("agg", "module://matplotlib_inline.backend_inline"):
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    csv = out / f"{name}_pressure_sinkage.csv"
    data = np.column_stack([r.time_s, r.sinkage_m, r.travel_m, r.pressure_Pa, r.force_N])
    np.savetxt(csv, data, delimiter=",", header="time_s,sinkage_m,plate_travel_m,pressure_Pa,force_N",
               comments="", fmt="%.9g")
    h = r.fe.history
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4.2))
    a1.plot(1e3 * r.sinkage_m, 1e-3 * r.pressure_Pa, "-", color="C0", label="soil sinkage under the plate")
    a1.plot(1e3 * r.travel_m, 1e-3 * r.pressure_Pa, "--", color="C1", lw=0.8, label="plate travel")
    a1.legend(fontsize=8)
    a1.set_xlabel("sinkage [mm]")
    a1.set_ylabel("mean plate pressure [kPa]")
    p = r.params
    a1.set_title(f"{p['kind']} plate {1e3 * p['width']:.0f} mm"
                 + (f" x {1e3 * p['length']:.0f} mm" if p["kind"] == "3d" else " strip")
                 + f", h = {1e3 * p['h_fine'] / p['subdivide']:.2f} mm, {p['speed']:g} m/s", fontsize=9)
    a1.grid(alpha=0.3)
    tt = np.asarray(h["time_s"])
    curves = [("contact_work_J", "plate work"), ("internal_J", "internal"), ("plastic_J", "plastic"),
              ("contact_friction_J", "contact friction"), ("kinetic_J", "kinetic"), ("viscous_J", "viscous")]
    for key, lab in curves:
        if key in h:
            a2.plot(tt, np.asarray(h[key]), label=lab)
    a2.set_xlabel("time [s]")
    a2.set_ylabel("energy of the model [J]")
    a2.set_title(f"energy balance error {100 * r.balance['error']:.2f} %", fontsize=9)
    a2.legend(fontsize=8)
    a2.grid(alpha=0.3)
    fig.tight_layout()
    png = out / f"{name}_pressure_sinkage.png"
    fig.savefig(png, dpi=120)
    plt.close(fig)
    return {"pressure_sinkage_csv": csv, "pressure_sinkage_png": png}
