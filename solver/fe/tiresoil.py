"""The reduced deformable tire on FE soil in one model (seed ch. 5.5.4, 6.4.1; docs/fe_contact.md).

The tire of :mod:`solver.fe.tire` (read through its public API: :func:`~solver.fe.tire.tire_mesh`,
:class:`~solver.fe.tire.RimTie`, :class:`~solver.fe.tire.InflationPressure`) is appended to a
soil mesh (nodes and elements concatenated, the tire's materials after the soil's), its rim
nodes are tied to a :class:`~solver.fe.contact.RigidBody` (the rim, the wheel axle), and the
tread-soil contact is the deformable-deformable :class:`~solver.fe.contact.SurfaceContact`
between the tire's outer surface (:func:`outer_surface`) and the soil's top (Coulomb mu = 0.6,
seed section 5.3).

:func:`static_sinking_3d` is the 3-D static sinking test: the inflated tire (quarter model,
symmetry planes x = 0 and y = 0 through the tire and the soil) pressed into the soil by a
force-controlled rim load, optionally in load-unload cycles so that the soil's remaining
(plastic) surface depression can be compared with the measured maximum plastic deformation of
ch. 6.4.1 (``solver/data/measured_static_tests.csv``); the loading legs give soil sinkage and
tire deflection against the load (Table 5.10's laws, eqs. 5.16-5.19).

All quantities SI (m, s, N, Pa, J).
"""

import math
from dataclasses import dataclass, field

import numpy as np

from .._io import read_commented_csv
from ..errors import KimaImpossibleError, KimaValueError
from ..model import check_finite
from .contact import Motion, Plate, RigidBody, SurfaceContact, _pos, check_penalty_floor
from .explicit import ExplicitSettings, FEModel, add_hourglass_tangent_option, run
from .mesh import Mesh, box_mesh, graded_axis
from .rolling import MESH_PRESETS
from .substep import lowest
from .tire import MASS_SCALING_3D

__all__ = ["outer_surface", "TireOnSoil", "append_tire", "tire_soil_contact", "SinkingResult3D", "run_masses",
           "apply_penalty_floor",
           "static_sinking_3d", "plot_sinking_3d", "sinking_campaign", "rim_tie", "measured_static_tests",
           "TOWED_DEFAULTS", "towed_test", "towed_tests_table",
           "DeformableWheel", "rolling_tire", "tire_inertia", "tread_deflection", "ROLL_INFLATE", "inflation_growth", "CLEARANCE", "TIRE_SOIL_PENALTY",
           "STABLE_FLOOR_TARGET"]

#: ``tread_penalty_floor="stable"``: the floor may bring the worst penalty spring to this fraction
#: of the central-difference limit (or leave it at the worst it already is, if higher;
#: :meth:`~solver.fe.contact.SurfaceContact.stable_penalty_floor`).
STABLE_FLOOR_TARGET = 0.5

#: Penalty factor of each of the two passes of the tread-soil contact: the two passes together are
#: as stiff as the softer element layer (``M A / h``), as one :class:`RigidContact` spring is.
TIRE_SOIL_PENALTY = 0.5


def measured_static_tests():
    """The seed's maximum plastic soil deformation after static sinking (ch. 6.4.1), from
    ``solver/data/measured_static_tests.csv``: ``{(load [N], inflation [Pa]): (seed FE [m], measured [m])}``
    (read here: the FE stage does not import ``solver.seed_data``).

    >>> round(measured_static_tests()[(20e3, 500e3)][1], 4)
    0.0168
    """
    out = {}
    for i, row in enumerate(read_commented_csv("measured_static_tests.csv"), start=1):
        if row.get("test") != "soil_max_plastic_deformation":
            continue
        try:
            if row["unit"] != "mm":
                raise ValueError(f"unit must be mm, got {row['unit']!r}")
            key = (float(row["load_kN"]) * 1e3, float(row["inflation_kPa"]) * 1e3)
            out[key] = (float(row["fe"]) * 1e-3, float(row["measured"]) * 1e-3)
        except (KeyError, TypeError, ValueError) as exc:
            raise KimaValueError("measured_static_tests.csv", f"data row {i}: {exc}") from None
    return out


def inflation_growth(inflation, spec=None, mass_scaling_dt=None):
    """Radial growth [m] of the lowest tread node of the 3-D tire inflated on the held rim
    (:func:`solver.fe.tire.inflate`, quarter model, with the run's mass scaling): the gap a run
    starts with is this plus :data:`CLEARANCE`, so the inflated tire starts just above the soil."""
    from .tire import inflate
    r, tm, _, _ = inflate(_pos("inflation", inflation), kind="3d", spec=spec, mass_scaling_dt=mass_scaling_dt)
    tread = tm.mesh.node_sets["tread"]
    return float(-(tm.mesh.X[tread, 2] + r.u[tread, 2]).min() - tm.geometry.outer_radius)


#: Clearance between the inflated tread and the soil at the start of a run [m].
CLEARANCE = 0.003


def outer_surface(tm):
    """Nodes of the tire's outer surface: the boundary faces of the tire mesh that are neither
    pressurised (``inner_faces``), nor on a symmetry plane, nor touching the rim.

    Parameters
    ----------
    tm : TireMesh

    Returns
    -------
    ndarray (n,) int64
        Node numbers (tire numbering); the tread (``node_sets["tread"]``) is a subset.
    """
    mesh = tm.mesh
    hexf = np.array([[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4], [1, 2, 6, 5], [2, 3, 7, 6], [3, 0, 4, 7]])
    f = mesh.conn[:, hexf].reshape(-1, 4)
    key = np.sort(f, axis=1)
    _, inv, cnt = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    bnd = f[cnt[inv.ravel()] == 1]
    drop = np.zeros(mesh.n_nodes, bool)
    inner = np.zeros(mesh.n_nodes, bool)
    inner[np.unique(tm.inner_faces)] = True
    drop[mesh.node_sets["rim"]] = True
    keep = ~inner[bnd].all(axis=1) & ~drop[bnd].any(axis=1)
    for s in ("sym_x", "sym_y"):
        if s in mesh.node_sets:
            on = np.zeros(mesh.n_nodes, bool)
            on[mesh.node_sets[s]] = True
            keep &= ~on[bnd].all(axis=1)
    nodes = np.unique(bnd[keep])
    if not np.all(np.isin(mesh.node_sets["tread"], nodes)):
        raise KimaValueError("tire", "the tread is not on the outer surface found")   # pragma: no cover
    return nodes.astype(np.int64)


@dataclass
class TireOnSoil:
    """A soil mesh with the tire appended (:func:`append_tire`).

    Attributes
    ----------
    mesh : Mesh
        Soil nodes and elements first (numbering unchanged), then the tire's; node sets: the
        soil's own names, the tire's as ``tire_<name>`` and ``tire_outer`` (:func:`outer_surface`).
    materials : list
        The soil's materials, then the tire's (``elem_mat`` shifted accordingly).
    offset : int
        Number of the tire's first node.
    tm : TireMesh
    axle : ndarray (3,)
        Axle centre [m] (the tire mesh's origin moved there).
    """

    mesh: Mesh
    materials: list
    offset: int
    tm: object
    axle: np.ndarray
    inner_faces: np.ndarray = field(default=None)


def append_tire(soil_mesh, soil_materials, tm, axle):
    """Append the tire mesh ``tm`` (axle at its origin) to ``soil_mesh`` with its axle at ``axle``.

    Parameters
    ----------
    soil_mesh : Mesh
    soil_materials : list of Material
        Indexed by ``soil_mesh.elem_mat``.
    tm : TireMesh
    axle : array_like (3,)
        World position of the axle centre [m].

    Returns
    -------
    TireOnSoil
    """
    axle = np.array([check_finite("axle", a) for a in np.asarray(axle, float).reshape(3)])
    n0 = soil_mesh.n_nodes
    nm = len(soil_materials)
    X = np.vstack([soil_mesh.X, tm.mesh.X + axle])
    conn = np.vstack([soil_mesh.conn, tm.mesh.conn + n0])
    em = np.concatenate([soil_mesh.elem_mat, tm.mesh.elem_mat + nm])
    mesh = Mesh(X, conn, em, plane_strain=soil_mesh.plane_strain)
    for k, v in soil_mesh.node_sets.items():
        if k != "all":
            mesh.add_node_set(k, v)
    for k, v in tm.mesh.node_sets.items():
        if k != "all":
            mesh.add_node_set("tire_" + k, v + n0)
    mesh.add_node_set("tire_outer", outer_surface(tm) + n0)
    return TireOnSoil(mesh=mesh, materials=list(soil_materials) + list(tm.materials), offset=n0, tm=tm,
                      axle=axle, inner_faces=np.ascontiguousarray(tm.inner_faces + n0))


def tire_soil_contact(model, tire_nodes="tire_outer", soil_nodes="zmax", mu=0.6, penalty_factor=TIRE_SOIL_PENALTY,
                      **kw):
    """The tread-soil :class:`SurfaceContact` of a model built on :func:`append_tire` (two passes,
    each at ``penalty_factor``, history/energy prefix ``tire_soil``)."""
    kw.setdefault("name", "tire_soil")
    return SurfaceContact.from_model(model, tire_nodes, soil_nodes, mu=mu, penalty_factor=penalty_factor, **kw)


def rim_tie(ts, body, dt=None):
    """A :class:`~solver.fe.tire.RimTie` of the appended tire's rim nodes to ``body``.

    The springs are ``k_i = TIE_RATIO m_i / dt^2`` (as :meth:`RimTie.from_mesh`), with ``dt``
    the step the run will take: the tire's own stable step (:func:`~solver.fe.tire.stable_step`)
    or, under mass scaling, the (larger) target step ``dt``. The lumped masses are the physical
    ones, so under mass scaling ``k dt^2 / m`` stays below ``TIE_RATIO`` (stable); the tie is then
    softer, but still about 10^4 times stiffer than the load needs (its stretch is reported by
    the tie's ``rim_tie_elastic`` energy).
    """
    from .tire import TIE_RATIO, RimTie, lumped_mass, stable_step
    nodes = ts.tm.mesh.node_sets["rim"]
    m = lumped_mass(ts.tm.mesh, ts.tm.materials)[nodes]
    step = max(stable_step(ts.tm), 0.0 if dt is None else _pos("dt", dt))
    return RimTie(body, nodes + ts.offset, ts.mesh.X, TIE_RATIO * m / step ** 2, mass=m)


@dataclass
class SinkingResult3D:
    """3-D static sinking of the tire into FE soil (:func:`static_sinking_3d`), whole tire.

    Attributes
    ----------
    time_s, load_N, sinkage_m, deflection_m, depression_m : ndarray
        History: the load the soil carries (the tread-soil contact's vertical force; equal to the
        rim load when static, ``params["rim_load_N"]``), soil sinkage under the tire centre (the soil surface node at x = y = 0,
        downwards positive), tire deflection (lowest tread node relative to the rim, from the
        inflated shape) and the deepest point of the soil surface (downwards positive).
    cycles : list of dict
        Per load cycle, means over the hold at the peak: ``load_N``, ``sinkage_m``,
        ``deflection_m``, ``depression_m``; with unloading ``plastic_m``, the mean over the unloaded
        hold of the deepest soil surface point (the footprint depth), and ``residual_load_N``.
    inflation : float
    soil : str
    energies : dict
    params : dict
    """

    time_s: np.ndarray
    load_N: np.ndarray
    sinkage_m: np.ndarray
    deflection_m: np.ndarray
    depression_m: np.ndarray
    cycles: list
    inflation: float
    soil: str
    energies: dict
    params: dict

    def at(self, load):
        """(sinkage [m], deflection [m]) at ``load`` [N] on the first loading leg."""
        F = self.load_N
        k = int(np.argmax(F >= max(F.max(), 0) * 0.999))
        Fm = np.maximum.accumulate(F[:k + 1])
        if not (0.0 < load <= Fm[-1]):
            raise KimaValueError("load", f"{load:.4g} N outside the loads reached (max {Fm[-1]:.4g} N)")
        i = np.searchsorted(Fm, load)
        return float(np.interp(load, Fm[:i + 1], self.sinkage_m[:i + 1])), \
            float(np.interp(load, Fm[:i + 1], self.deflection_m[:i + 1]))


def _cycles(res, seg, loads, t_hold, unload):
    """Per load cycle of :func:`static_sinking_3d`: hold means of the peak and the unloaded states."""
    tt = res.time_s

    def mean(arr, a, b):
        w = (tt >= a) & (tt <= b)
        return float(arr[w].mean()) if w.any() else float(arr[-1])

    out = []
    k = 0
    for F in loads:
        b = seg[k][1]
        cyc = dict(load_N=mean(res.load_N, b, b + t_hold), target_N=F, sinkage_m=mean(res.sinkage_m, b, b + t_hold),
                   deflection_m=mean(res.deflection_m, b, b + t_hold),
                   depression_m=mean(res.depression_m, b, b + t_hold))
        k += 1
        if unload:
            # the footprint: the last state of the unloaded hold (the rebound is still going on
            # during the hold, so its end, not its mean, is nearest the plastic depth)
            i = min(int(np.searchsorted(tt, seg[k][1] + t_hold, side="right")) - 1, tt.size - 1)
            cyc["plastic_m"] = float(res.depression_m[i])
            cyc["residual_load_N"] = float(res.load_N[i])
            k += 1
        out.append(cyc)
    return out


def _load_law(t0, loads, t_load, t_hold, t_unload, unload):
    """Piecewise load [N] of the rim: half-cosine ramps to each peak, hold, (unload, hold)."""
    seg = []
    t = t0
    prev = 0.0
    for F in loads:
        seg.append((t, t + t_load, prev, F))
        t += t_load + t_hold
        prev = F
        if unload:
            seg.append((t, t + t_unload, F, 0.0))
            t += t_unload + t_hold
            prev = 0.0

    def law(tt):
        if tt <= t0:
            return 0.0
        val = 0.0
        for a, b, f0, f1 in seg:
            if tt < a:
                break
            s = min((tt - a) / (b - a), 1.0)
            val = f0 + (f1 - f0) * 0.5 * (1.0 - math.cos(math.pi * s))
        return val

    return law, t, seg


def static_sinking_3d(inflation=500e3, loads=(40e3,), soil="chapter5", unload=False, spec=None, flow="file",
                      soil_length=0.5, soil_width=0.4, soil_depth=0.3, h_soil=0.025, h_coarse=0.075, gap=None,
                      t_inflate=0.04, t_settle=0.03, t_load=0.25, t_hold=0.05, t_unload=0.15, rim_mass=40.0,
                      rayleigh_alpha=30.0, mass_scaling_dt=1e-5, mu=0.6, out=None, name="tire_sinking_3d",
                      progress=False, tread_penalty_floor=None, **engine):
    """The 3-D tire pressed into FE soil by a force-controlled rim load (seed ch. 5.5.4, 6.4.1).

    Quarter model: tire (:func:`~solver.fe.tire.tire_mesh` ``"3d"``, 320 elements) and a soil block
    ``soil_length x soil_width x soil_depth`` (the seed's block is 1 m x 0.8 m x 0.3 m, so the
    quarter is 0.5 x 0.4 x 0.3 m), ``h_soil`` under the tire graded to ``h_coarse``; symmetry planes
    x = 0 and y = 0, soil bottom fixed, rollers on the far sides, no gravity. The soil top is at
    z = 0, the axle at ``R + gap`` (the gap takes the inflation growth). The tire is inflated on the
    held rim (``t_inflate`` + ``t_settle``), then the rim (free in z, ``rim_mass``) takes each load
    of ``loads`` in turn (half-cosine ramp ``t_load``, hold ``t_hold``), unloading to zero between
    them when ``unload`` (ramp ``t_unload``, hold ``t_hold``). Contact: :func:`tire_soil_contact`.

    Parameters
    ----------
    inflation : float
        Gauge pressure [Pa].
    loads : sequence of float
        Whole-tire peak loads [N], increasing.
    soil : str, path, FESoil or Material
        ``"chapter5"`` (Tables 5.7/5.8, default: Table 5.10's soil) or ``"test_field"`` (Table 6.6:
        ch. 6.4.1's soil), as :func:`solver.fe.rolling.roll` takes it.
    unload : bool
        Unload after each peak (for the plastic footprint depth).
    mass_scaling_dt : float or None
        Engine mass scaling target [s] (quasi-static; the default 1e-5 s scales the calibrated
        tire's cord layers by about 10; the run's kinetic energy is reported in ``params``).
    out : str or Path, optional
        Folder for ``<name>.png`` (the histories) and the engine's deformed-mesh PNG.
    tread_penalty_floor : float or "stable", optional
        Floor of the tread-soil penalty's layer stiffness [Pa/m]; ``"stable"``: the largest the
        run's one step allows (:func:`apply_penalty_floor`; docs/fe_rolling.md "The tread-soil
        penalty"). None (the default): the softer layer's own, the tire's tread foundation.
        ``params`` then hold ``tread_penalty_floor_Pa_m`` and ``tread_contact_energy_error``.
    **engine
        Further :class:`~solver.fe.explicit.ExplicitSettings` fields (e.g. ``hourglass_tangent``,
        ``threads``).

    Returns
    -------
    SinkingResult3D
    """
    from .material import wave_modulus
    from .rolling import _soil
    from .tire import InflationPressure, run_sinking, sinking_probes, tire_mesh

    p = _pos("inflation", inflation)
    loads = [_pos("loads", F) for F in np.atleast_1d(np.asarray(loads, float))]
    if any(b <= a for a, b in zip(loads, loads[1:])):
        raise KimaValueError("loads", "must increase")
    for k in ("soil_length", "soil_width", "soil_depth", "h_soil", "h_coarse", "t_inflate", "t_load",
              "t_unload", "rim_mass"):
        _pos(k, locals()[k])
    tread_penalty_floor = check_penalty_floor(tread_penalty_floor)
    soil_mat = _soil(soil, flow)
    if gap is None:
        gap = inflation_growth(p, spec, mass_scaling_dt) + CLEARANCE
    tm = tire_mesh("3d", spec=spec, inflation=p)
    R = tm.geometry.outer_radius
    xs = graded_axis(0.0, soil_length, h_soil, h_coarse, fine=(0.0, min(0.3, soil_length)), growth=1.3)
    ys = graded_axis(0.0, soil_width, h_soil, h_coarse, fine=(0.0, min(0.2, soil_width)), growth=1.3)
    zs = graded_axis(-soil_depth, 0.0, h_soil, h_coarse, fine=(-min(0.1, soil_depth), 0.0), growth=1.3)
    sm = box_mesh(xs, ys, zs)
    ts = append_tire(sm, [soil_mat], tm, (0.0, 0.0, R + _pos("gap", gap)))
    mesh = ts.mesh
    model = FEModel(mesh, ts.materials)
    model.fix("zmin", "xyz")
    model.symmetry("xmin")
    model.symmetry("ymin")
    model.roller("xmax", "x")
    model.roller("ymax", "y")
    model.roller("tire_sym_x", "x")
    model.roller("tire_sym_y", "y")
    f = tm.factor
    t0 = t_inflate + t_settle
    law, t_end, seg = _load_law(t0, [F / f for F in loads], t_load, t_hold, t_unload, unload)
    press = InflationPressure(ts.inner_faces, lambda t: p * 0.5 * (1.0 - math.cos(math.pi * min(t / t_inflate, 1.0))),
                              factor=f)
    rim = RigidBody("rim", Plate(0.1, 0.1), position=ts.axle,
                    motion=Motion(velocity=(0, 0, 0, 0, 0, 0), free=("z",), mass=rim_mass / f,
                                  load=lambda t: (0.0, 0.0, -law(t) if t > t0 else 0.0, 0.0, 0.0, 0.0)))
    hold = _RimHold(rim, t0)
    tie = rim_tie(ts, rim, mass_scaling_dt)
    contact = tire_soil_contact(model, mu=mu)
    for prov in (press, hold, tie, contact):
        model.add_provider(prov)
    top = sm.node_sets["zmax"]
    sinking_probes(model, mesh.X, mesh.node_sets["tire_tread"], "tire_rim", sm.X, top)
    model.add_provider(_SurfaceDepth(top))
    st = ExplicitSettings(t_end=t_end, rayleigh_alpha=rayleigh_alpha, history_interval=t_end / 600.0,
                          mass_scaling_dt=mass_scaling_dt, output_dir=out, name=name, progress=progress,
                          png=out is not None, **engine)
    st.validate()
    if tread_penalty_floor is not None:         # one step for soil and tire
        m, dt = run_masses(model, ((slice(None), mass_scaling_dt),), st.safety)
        apply_penalty_floor(contact, tread_penalty_floor, m, np.full(mesh.n_nodes, dt), st.safety)
    r, cpu, h, sel, deflection = run_sinking(model, st, t0)
    load = h["tire_soil_F_z_N"] * f          # what the soil carries (= the rim load when static)
    res = SinkingResult3D(time_s=h["time_s"][sel], load_N=load[sel], sinkage_m=-h["soil_centre_u_z_m"][sel],
                          deflection_m=deflection, depression_m=h["soil_depression_m"][sel], cycles=[],
                          inflation=p, soil=getattr(soil_mat, "name", str(soil)), energies=r.energies, params={})
    # per cycle: the means over the hold at the peak (the mass-scaled tire rocks on the soil with a
    # period of about 0.1 s: the mean over the hold is the static state), and the footprint depth
    # at the end of the unloaded hold
    res.cycles = _cycles(res, seg, loads, t_hold, unload)
    res.params["rim_load_N"] = h["rim_F_z_N"][sel] * f
    ke = np.asarray(h["kinetic_J"])[sel]
    ie = np.asarray(h["internal_J"])[sel]
    res.params.update(gap_m=float(gap), n_elements=mesh.n_elements, n_steps=int(r.n_steps), cpu_s=cpu, wall_s=r.wall_s,
                      mass_scaled=bool(r.mass_scaled), mass_scale_factor=float(r.mass_scale_factor),
                      added_mass_fraction=float(r.added_mass_fraction),
                      kinetic_to_internal=float(ke.max() / max(ie[-1], 1e-30)),
                      balance_error=float(r.energies["balance_error"]),
                      max_penetration_m=float(np.max(h["tire_soil_penetration_m"])),
                      penetration_end_m=float(h["tire_soil_penetration_m"][-1]),
                      contact_searches=contact.searches)
    if tread_penalty_floor is not None:
        from .rolling import _tread_contact_record
        rec = _tread_contact_record(h, contact, sel)
        res.params.update(tread_penalty_floor_Pa_m=rec["tread_penalty_floor_Pa_m"],
                          tread_contact_energy_error=rec["tread_contact_energy_error"])
    if out is not None:
        from pathlib import Path
        Path(out).mkdir(parents=True, exist_ok=True)
        plot_sinking_3d([res], Path(out) / f"{name}.png")
    return res


class _RimHold:
    """Holds the rim still until ``t0`` (the inflation), then leaves it to its Motion: a provider
    that only zeroes the body's velocity before the tie's own ``apply`` moves it."""

    def __init__(self, body, t0):
        self.body, self.t0 = body, float(t0)

    def apply(self, t, dt, x, v, f):
        if t <= self.t0:
            self.body.pose[12:] = 0.0

    def energy(self):
        return {}

    def history(self):
        return {}


class _SurfaceDepth:
    """History column ``soil_depression_m``: the deepest point of the soil surface below z = 0."""

    def __init__(self, nodes):
        self.nodes = np.asarray(nodes, np.int64)
        self.depth = 0.0

    def apply(self, t, dt, x, v, f):
        self.depth = float(-x[self.nodes, 2].min())

    def energy(self):
        return {}

    def history(self):
        return {"soil_depression_m": self.depth}


def plot_sinking_3d(results, path, measured=None):
    """PNG: soil sinkage and tire deflection against the load (with Table 5.10's laws) and, for
    load-unload runs, the footprint depth against the measured maximum plastic deformation
    (ch. 6.4.1)."""
    import matplotlib
    if matplotlib.get_backend().lower() != "agg":
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .tire import seed_deflection, seed_soil_sinkage
    meas = measured_static_tests()
    fig, ax = plt.subplots(1, 3, figsize=(15, 4.6))
    for k, res in enumerate(results):
        col, p = f"C{k}", res.inflation
        lab = f"FE 3-D, {res.soil}, {p / 1e3:.0f} kPa"
        ax[0].plot(res.load_N / 1e3, res.sinkage_m * 1e3, col, lw=1, label=lab)
        ax[1].plot(res.load_N / 1e3, res.deflection_m * 1e3, col, lw=1, label=lab)
        F = np.linspace(1e3, max(res.load_N.max(), 2e3), 60)
        if res.soil.startswith("chapter5"):        # Table 5.10 is the seed's FE on the chapter-5 soil
            ax[0].plot(F / 1e3, [seed_soil_sinkage(x, p) * 1e3 for x in F], col + "--",
                       label=f"seed Table 5.10 (eq. {'5.18' if p < 6e5 else '5.19'}), {p / 1e3:.0f} kPa")
        ax[1].plot(F / 1e3, [seed_deflection(x, p) * 1e3 for x in F], col + "--",
                   label=f"seed Table 5.10 (eq. {'5.16' if p < 6e5 else '5.17'}), {p / 1e3:.0f} kPa")
        pl = [c for c in res.cycles if "plastic_m" in c]
        if pl:
            ax[2].plot([c["target_N"] / 1e3 for c in pl], [c["plastic_m"] * 1e3 for c in pl], col + "o-",
                       label=f"FE 3-D footprint depth, {p / 1e3:.0f} kPa")
            rows = sorted((k[0], v) for k, v in meas.items() if k[1] == p)
            ax[2].plot([F / 1e3 for F, _ in rows], [v[1] * 1e3 for _, v in rows], col + "s--", mfc="none",
                       label=f"measured (ch. 6.4.1), {p / 1e3:.0f} kPa")
            ax[2].plot([F / 1e3 for F, _ in rows], [v[0] * 1e3 for _, v in rows], col + "^:", mfc="none",
                       label=f"seed FE (ch. 6.4.1), {p / 1e3:.0f} kPa")
    titles = ("soil sinkage under the tire centre [mm]", "tire deflection [mm]",
              "max. plastic soil deformation after unloading [mm]")
    if not ax[2].lines:                 # no load-unload run: no footprint panel
        fig.delaxes(ax[2])
    for a, yl in zip(ax, titles):
        if a not in fig.axes:
            continue
        a.set_xlabel("wheel load [kN]")
        a.set_ylabel(yl)
        a.grid(alpha=0.3)
        if a.lines:
            a.legend(fontsize=7)
        a.set_ylim(0, None)
    fig.suptitle("Static sinking of the reduced 3-D tire into FE soil (quarter model, tread-soil SurfaceContact)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def sinking_campaign(out, inflations=(500e3, 700e3), table_loads=(45e3,), field_loads=(20e3, 30e3, 40e3),
                     field_soil="test_field", with_table=True, **kw):
    """The static sinking tests in 3-D: Table 5.10 (chapter-5 soil, one loading leg per pressure)
    and ch. 6.4.1 (test-field soil ``field_soil``, load-unload cycles at ``field_loads``; default
    ``"test_field"``; ``"test_field_mc"``: Table 6.6 read as Mohr-Coulomb; ``"test_field_fitted"``:
    its cap fitted to these tests at 500 kPa; or a file). ``with_table=False``
    skips the Table 5.10 runs.

    Writes ``sinking_table510.csv`` (load, sinkage, deflection and the seed's laws),
    ``sinking_field.csv`` (per load: the footprint depth against the measured and the seed's FE
    maximum plastic deformation) and the PNGs ``sinking_table510.png``, ``sinking_field.png``.

    Returns
    -------
    dict
        ``table`` and ``field``: lists of :class:`SinkingResult3D`; ``rows_table``, ``rows_field``.
    """
    from pathlib import Path

    from .tire import seed_deflection, seed_soil_sinkage
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    table, field_runs = [], []
    rows_t, rows_f = [], []
    for p in (inflations if with_table else ()):
        r = static_sinking_3d(p, loads=table_loads, soil="chapter5", unload=False, out=out,
                              name=f"sinking_chapter5_{p / 1e3:.0f}kPa", **kw)
        table.append(r)
        for F in (10e3, 20e3, 30e3, 40e3):
            if F <= r.load_N.max():
                s, d = r.at(F)
                rows_t.append(dict(inflation_kPa=p / 1e3, load_kN=F / 1e3, sinkage_mm=1e3 * s,
                                   seed_sinkage_mm=1e3 * seed_soil_sinkage(F, p), deflection_mm=1e3 * d,
                                   seed_deflection_mm=1e3 * seed_deflection(F, p)))
    if with_table:
        plot_sinking_3d(table, out / "sinking_table510.png")
    meas = measured_static_tests()
    from .soilfile import FE_SOIL_FILES
    label = (field_soil if field_soil in FE_SOIL_FILES else Path(field_soil).stem) \
        if isinstance(field_soil, (str, Path)) else "field"
    for p in inflations:
        r = static_sinking_3d(p, loads=field_loads, soil=field_soil, unload=True, out=out,
                              name=f"sinking_{label}_{p / 1e3:.0f}kPa", **kw)
        field_runs.append(r)
        for c in r.cycles:
            m = meas.get((c["target_N"], p))
            rows_f.append(dict(inflation_kPa=p / 1e3, load_kN=c["target_N"] / 1e3, plastic_mm=1e3 * c["plastic_m"],
                               measured_mm=1e3 * m[1] if m else math.nan, seed_fe_mm=1e3 * m[0] if m else math.nan,
                               sinkage_mm=1e3 * c["sinkage_m"], deflection_mm=1e3 * c["deflection_m"],
                               residual_load_kN=c["residual_load_N"] / 1e3))
    plot_sinking_3d(field_runs, out / "sinking_field.png")
    for name, rows in (("sinking_table510.csv", rows_t), ("sinking_field.csv", rows_f)):
        if rows:
            cols = list(rows[0])
            with open(out / name, "w") as fh:
                fh.write(",".join(cols) + "\n")
                for row in rows:
                    fh.write(",".join(f"{row[c]:.6g}" for c in cols) + "\n")
    return dict(table=table, field=field_runs, rows_table=rows_t, rows_field=rows_f)


# ---- the deformable tire as the wheel of a rolling run (solver.fe.rolling.roll) ----------------

#: Inflation ramp and settling time before a rolling run's load ramp [s].
ROLL_INFLATE = (0.04, 0.03)


class DeformableWheel:
    """The rim tie of a rolling tire with the wheel columns of :func:`solver.fe.rolling.roll`.

    A force provider wrapping :class:`~solver.fe.tire.RimTie`: it holds the rim until the
    inflation is done (``t_hold``), applies the tie, and reports the rim body's columns in
    :class:`~solver.fe.contact.RigidContact`'s layout (``wheel_F_{x,y,z}_N``,
    ``wheel_M_{x,y,z}_Nm``, ``wheel_x_m``, ``wheel_z_m``, ``wheel_w_y_rad_s``,
    ``wheel_penetration_m`` = 0) plus ``wheel_sinkage_m``: the depth of the lowest tread node below
    the undisturbed surface z = 0 (the tire's sinkage; docs/fe_rolling.md). The force is the
    tire's on the rim, i.e. in a steady state the soil's on the tire. A sinkage to the rim ends
    the run with :class:`~solver.errors.KimaImpossibleError` (``load_N``), as for the rigid wheel.
    """

    def __init__(self, tie, tread, t_hold, limit, load, damping=0.0):
        self.tie, self.body = tie, tie.body
        self.tread = np.asarray(tread, np.int64)
        self.t_hold, self.limit, self.load = float(t_hold), float(limit), float(load)
        self.damping = _pos("damping", damping, zero_ok=True)
        self.sinkage = 0.0
        self.penetration = 0.0
        self.damper_work = 0.0
        self.t = 0.0

    def apply(self, t, dt, x, v, f):
        b = self.body
        if t <= self.t_hold:
            b.pose[12:] = 0.0
        h = t - self.t
        vz = float(b.pose[14])
        self.tie.apply(t, dt, x, v, f)
        if self.damping > 0.0 and b.motion.free[2]:
            # the tester's vertical damper on the rim, c v_z, taken implicitly in the velocity
            # update of the coming interval (stable for any c); its dissipation c v_z^2 h
            m = 1.0 / b.motion.inv_mass[2]
            b.pose[14] /= 1.0 + 0.5 * (h + dt) * self.damping / m
            self.damper_work += self.damping * vz * vz * h
        self.t = t
        self.sinkage = float(-lowest(x, self.tread, 2))
        if t > self.t_hold and self.sinkage >= self.limit:
            raise KimaImpossibleError(
                "load_N", f"{self.load:.6g} N is more than the soil carries: the tire sank to the rim "
                f"(sinkage {self.sinkage * 1e3:.1f} mm >= {self.limit * 1e3:.1f} mm at t = {t:.3f} s)")

    def energy(self):
        e = self.tie.energy()
        e["rim_damper"] = self.damper_work
        return e

    def history(self):
        b = self.body
        F = b.force
        n = b.name
        return {f"{n}_F_x_N": float(F[0]), f"{n}_F_y_N": float(F[1]), f"{n}_F_z_N": float(F[2]),
                f"{n}_M_x_Nm": float(F[3]), f"{n}_M_y_Nm": float(F[4]), f"{n}_M_z_Nm": float(F[5]),
                f"{n}_x_m": float(b.c[0]), f"{n}_z_m": float(b.c[2]), f"{n}_w_y_rad_s": float(b.w[1]),
                f"{n}_rot_y_rad": float(b.rotation_angle[1]), f"{n}_penetration_m": 0.0,
                f"{n}_sinkage_m": self.sinkage}


def travel_rotation(travel, speed, ramp_time, radius):
    """The fine sector's extension [rad] of the travel ring: the rotation of a run rolling
    ``travel + speed ramp_time`` [m] (the travel after the speed ramp and the ramp's share, an upper
    bound) over a rolling radius 5 % under ``radius`` [m] (more than a towed tire turns)."""
    return (_pos("travel", travel) + _pos("speed", speed) * _pos("ramp_time", ramp_time, zero_ok=True)) \
        / (0.95 * _pos("radius", radius))


def rolling_tire(soil_mesh, soil_material, inflation, spec=None, gap=None, mass_scaling_dt=None, d_theta=None,
                 fine_ahead=None, full=False):
    """The rolling run's model parts: the full-ring tire appended to the soil strip.

    Parameters
    ----------
    soil_mesh : Mesh
        The 3-D half strip ``y >= 0`` of :func:`solver.fe.rolling.rolling_mesh` (top at z = 0),
        or with ``full`` its full strip (``y`` on both sides of the wheel's track).
    soil_material : Material
    inflation : float
        Gauge pressure [Pa].
    spec : TireSpec, optional
    gap : float, optional
        Initial tread-soil gap [m] (default: :func:`inflation_growth` + :data:`CLEARANCE`).
    d_theta : float, optional
        One circumferential element angle [rad] all around the ring (exactly uniform when 2 pi /
        d_theta is a whole number, e.g. 4 deg, the default mesh's fine angle); None: the mesh's
        default (fine near the bottom of the unrolled tire, coarse elsewhere:
        :func:`~solver.fe.tire.tire_mesh`).
    fine_ahead : float, optional
        The default ring's fine 4 deg sector extended by this angle [rad] on the side that rolls
        into contact (:func:`~solver.fe.tire.tire_mesh`; e.g. :func:`travel_rotation` of the
        run, so the contact stays on fine elements all the way); not with ``d_theta``.
    full : bool
        The whole width of the tire (both halves of the section, no symmetry plane: node set
        ``tire_sym_y`` absent) on the full strip, as a slip-angle run needs; False (the default):
        the half width ``y >= 0`` with its symmetry plane ``tire_sym_y`` on the half strip.

    Returns
    -------
    TireOnSoil
        With the axle at ``(0, 0, R + gap)``.
    """
    from .tire import tire_mesh
    p = _pos("inflation", inflation)
    if soil_mesh.plane_strain:
        raise KimaValueError("plane_strain", "the deformable tire rolls on the 3-D strip only")
    y_min = float(soil_mesh.X[:, 1].min())
    if bool(full) != (y_min < 0.0):
        raise KimaValueError("full", f"the soil strip {'is the half strip y >= 0' if y_min >= 0.0 else 'is full'}"
                             f" but full={bool(full)}: the tire's width must match the strip's")
    theta = {}
    if fine_ahead is not None:
        if d_theta is not None:
            raise KimaValueError("fine_ahead", "a uniform ring (d_theta) has no fine sector to extend")
        theta = dict(fine_ahead=_pos("fine_ahead", fine_ahead))
    if d_theta is not None:                 # the fine sector a whole number of d_theta: one angle all around
        dt = _pos("d_theta", d_theta)
        theta = dict(d_theta_fine=dt, d_theta_coarse=dt, fine_angle=dt * max(1, round(math.radians(32.0) / dt)))
    tm = tire_mesh("3d", spec=spec, half_ring=False, half_width=not full, inflation=p, **theta)
    if gap is None:
        gap = inflation_growth(p, spec, mass_scaling_dt) + CLEARANCE
    return append_tire(soil_mesh, [soil_material], tm, (0.0, 0.0, tm.geometry.outer_radius + _pos("gap", gap)))


def subcycle_tire(model, ts, surf, dt_soil, factor, tire_dt, safety, soil_mesh, soil_mass_scaling_dt,
                  penalty_floor=None):
    """Subcycle the appended tire of a rolling model (docs/fe_rolling.md "Subcycling the tire").

    The tire's nodes and elements (the tail of the model, :func:`append_tire`) and every provider
    added so far (inflation, tread-soil contact, rim tie) advance ``factor`` substeps per soil step;
    the tire is mass scaled to ``tire_dt`` (None: physical). Checks the tread-soil penalty springs
    at both steps: the soil's nodes at ``dt_soil`` with their mass-scaled masses, the tire's at the
    substep (:meth:`~solver.fe.contact.SurfaceContact.check_stability` with ``node_dt``; the
    engine's element steps of the initial state give the masses the run will have).

    Parameters
    ----------
    model : FEModel
    ts : TireOnSoil
    surf : SurfaceContact
    dt_soil : float
        The soil's step [s] (its mass-scaling target, or its stable step).
    factor : int or "auto"
        Substeps per soil step; ``"auto"``: ``ceil(dt_soil / tire step)``.
    tire_dt : float or None
        The tire's mass-scaling target [s]; None: its own stable step (no scaling).
    safety : float
        The run's time-step safety factor.
    soil_mesh : Mesh
        The soil part (its elements come first).
    soil_mass_scaling_dt : float or None
        The soil's mass-scaling target [s].
    penalty_floor : float or "stable", optional
        Floor of the tread-soil penalty's layer stiffness [Pa/m]
        (:meth:`~solver.fe.contact.SurfaceContact.set_penalty_floor`); ``"stable"``: the largest
        the two steps allow (:meth:`~solver.fe.contact.SurfaceContact.stable_penalty_floor`,
        :data:`STABLE_FLOOR_TARGET`); None: none (the layers' own stiffness).

    Returns
    -------
    (int, float, float)
        The substep factor and the largest ``k dt^2 / m`` of the penalty springs on the tire's
        nodes at the substep and on the soil's at the soil's step (upper bounds: each node's
        spring estimated with the stiffest surface element of the other side), the floor
        included (``surf.penalty_floor``). With the
        physical tire (``tire_dt=None``) a ratio above the central-difference limit is refused
        (:class:`KimaValueError`, ``penalty_factor``); with a mass-scaled tire they are reported
        (as the one-step path reports nothing under mass scaling).
    """
    from .tire import stable_step
    h_tire = tire_dt if tire_dt is not None else stable_step(ts.tm, safety)
    if factor == "auto":
        factor = max(1, int(math.ceil(dt_soil / h_tire - 1e-9)))
    factor = int(factor)
    model.subcycle(ts.offset, soil_mesh.n_elements, factor, list(model.providers), mass_scaling_dt=tire_dt)
    e0 = soil_mesh.n_elements
    m, _ = run_masses(model, ((slice(None, e0), soil_mass_scaling_dt), (slice(e0, None), tire_dt)), safety)
    node_dt = np.full(model.mesh.n_nodes, float(dt_soil))
    node_dt[ts.offset:] = dt_soil / factor
    soil = node_dt.copy()
    soil[ts.offset:] = 0.0
    tire = node_dt.copy()
    tire[:ts.offset] = 0.0
    apply_penalty_floor(surf, penalty_floor, m, node_dt, safety)
    lim = 1e300
    ratios = [surf.check_stability(safety, 1.0, mass=m, node_dt=nd, limit=lim)[0] for nd in (tire, soil)]
    if tire_dt is None:
        # the physical tire (as the one-step path without mass scaling): refuse a penalty too
        # stiff for either step (the ratios are upper bounds: the stiffest surface element's)
        surf.check_stability(safety, 1.0, mass=m, node_dt=node_dt)
    return factor, ratios[0], ratios[1]


def run_masses(model, targets, safety):
    """The lumped node masses [kg] and the step [s] a run of ``model`` will start with.

    The engine's element steps of the initial state, each element range scaled to its own
    mass-scaling target (:func:`~solver.fe.explicit.part_mass_scale`).

    Parameters
    ----------
    model : FEModel
    targets : sequence of (slice, float or None)
        Element ranges and their mass-scaling target step [s]; None: that range unscaled.
    safety : float
        The run's time-step safety factor [-].

    Returns
    -------
    (ndarray, float)
        Node masses (nn,) [kg] and the smallest scaled element step times ``safety`` [s] (the
        one-step run's step).
    """
    from .explicit import _Engine, part_mass_scale
    eng = _Engine(model, ExplicitSettings(t_end=1.0, safety=safety))
    eng.element_pass(0.0, update=False, gather=False)
    scale = part_mass_scale(eng.edt, targets, safety)
    m = eng._lump(model.props_table[model.mesh.elem_mat, 1] * scale * eng.v0)
    return m, float(safety * np.min(eng.edt * np.sqrt(scale)))


def apply_penalty_floor(surf, floor, mass, node_dt, safety):
    """Set the tread-soil penalty floor of ``surf`` from a run argument ``tread_penalty_floor``.

    Parameters
    ----------
    surf : SurfaceContact
    floor : float, "stable" or None
        A floor [Pa/m] (:meth:`~solver.fe.contact.SurfaceContact.set_penalty_floor`);
        ``"stable"``: the largest the steps allow
        (:meth:`~solver.fe.contact.SurfaceContact.stable_penalty_floor`,
        :data:`STABLE_FLOOR_TARGET`); None: none (the layers' own stiffness, left as it is).
    mass, node_dt : ndarray (nn,)
        The run's node masses [kg] and each node's step [s].
    safety : float
        The run's time-step safety factor [-].

    Returns
    -------
    float or None
        The floor set [Pa/m] (None: none).
    """
    floor = check_penalty_floor(floor)
    if floor == "stable":
        floor = surf.stable_penalty_floor(mass, node_dt, safety, STABLE_FLOOR_TARGET)
    if floor is not None:
        surf.set_penalty_floor(floor)
    return floor


def tire_inertia(tm):
    """Mass [kg] and moment of inertia about the axle [kg m^2] of the whole tire mesh (physical)."""
    from .tire import lumped_mass
    m = lumped_mass(tm.mesh, tm.materials)
    X = tm.mesh.X
    return float(m.sum() * tm.factor), float(np.sum(m * (X[:, 0] ** 2 + X[:, 2] ** 2)) * tm.factor)


def tread_deflection(res, ts):
    """Radial deflection [m] of the tire at the end of a run: the undeformed outer radius minus the
    distance from the axle (the mean of the rim nodes, which move with it) down to the lowest tread
    node (a lower bound: the inflation growth is not added). ``res`` an :class:`FEResult`."""
    x = ts.mesh.X + res.u
    rim = ts.mesh.node_sets["tire_rim"]
    axle_z = float(ts.axle[2] + res.u[rim, 2].mean())
    low = float(x[ts.mesh.node_sets["tire_tread"], 2].min())
    return max(ts.tm.geometry.outer_radius - (axle_z - low), 0.0)


#: Settings of the deformable tire's towed tests (docs/fe_rolling.md "The towed tests"): the calibrated
#: tire subcycled (22 substeps of its calibrated mass-scaled step 1e-5 s per soil step of 2.2e-4 s,
#: the soil's factor-40 rule), the tiny mesh (40 mm under the track) and 0.2 m of travel after the
#: ramps: the cheap default; the documented tests pass `mesh="coarse", travel=1.0`.
TOWED_DEFAULTS = dict(mesh="tiny", travel=0.2, mass_scaling_dt=2.2e-4, subcycle="auto", tire_dt=MASS_SCALING_3D,
                      load_time=0.15, ramp_time=0.1)


def towed_test(load, inflation, out, **kw):
    """One towed test of seed ch. 6.4.2 with the deformable tire on the test-field soil (3-D half
    strip, :data:`TOWED_DEFAULTS` unless overridden); returns the row of :func:`towed_tests_table`.

    Parameters
    ----------
    load : float
        Wheel load [N].
    inflation : float
        Gauge pressure [Pa].
    out : str or Path
        Folder for the run's history CSV and PNG (``towed_<load>kN_<p>kPa_deformable``).
    **kw
        Overrides of :data:`TOWED_DEFAULTS` and further :func:`~solver.fe.rolling.roll` arguments;
        ``soil`` (default ``"test_field"``; ``"test_field_mc"``: Table 6.6 read as Mohr-Coulomb;
        ``"test_field_fitted"``: with the cap fitted to the static sinking tests;
        ``"test_field_triaxial"``: the triaxial match fitted for ``hourglass_tangent=0.1``;
        ``"test_field_lode"``: that cone with the Mohr-Coulomb Lode-angle section, its cap refitted);
        ``mass_rescale_interval`` / ``mass_scale_max`` (variable mass scaling of the soil, off by
        default; docs/fe.md "Variable mass scaling"): the row then also has the soil's largest
        factor and added mass fraction at the start and the end, the rescaling's counts, the
        removed kinetic energy and the mean and smallest step.
    """
    from .campaigns import _seed_rolling_tests
    from .rolling import roll
    args = dict(TOWED_DEFAULTS, soil="test_field")
    args.update(kw)
    ref = {(t.load_N, t.inflation_Pa): t for t in _seed_rolling_tests()}.get((float(load), float(inflation)))
    name = f"towed_{load / 1e3:.0f}kN_{inflation / 1e3:.0f}kPa_deformable"
    r = roll(load=load, slip=None, plane_strain=False, deformable=True, inflation=inflation,
             out=out, name=name, **args)
    fx = -r.steady["Fx_N"]
    row = dict(load_N=float(load), inflation_kPa=inflation / 1e3, mesh=args["mesh"], travel_m=args["travel"], Fx_fe_N=fx, rut_fe_m=r.rut_depth_m,
               sinkage_fe_m=r.steady["sinkage_m"], Fz_fe_N=r.steady["Fz_N"], slip=r.slip, status=r.status,
               cpu_s=r.params["cpu_s"], n_steps=r.params["n_steps"], n_elements=r.n_elements,
               energy_balance_error=r.params["energy_balance_error"],
               kinetic_to_internal=r.params["kinetic_to_internal"], subcycle=r.params["subcycle"],
               substeps=r.params["substeps"], tire_dt=r.params["tire_dt"],
               **{k: r.params[k] for k in ("tread_penalty_floor_Pa_m", "tread_penetration_max_m",
                                           "tread_contact_energy_error")})
    soil = args["soil"]
    row["soil"] = soil if isinstance(soil, str) else getattr(soil, "name", type(soil).__name__)
    if "mass_rescale_interval" in r.params:       # variable mass scaling on (off: the row as before)
        row.update({k: r.params[k] for k in (
            "mass_rescale_interval", "mass_scale_max", "soil_mass_scale_factor_start", "soil_mass_scale_factor",
            "soil_added_mass_fraction_start", "soil_added_mass_fraction", "mass_rescale_events",
            "mass_rescaled_elements", "mass_rescale_capped", "mass_scaling_energy_J", "dt_s", "dt_min_s")})
    if ref is not None:
        row.update(Fx_measured_N=ref.Fx_measured_N, Fx_seed_fe_N=ref.Fx_fe_N,
                   rut_measured_m=ref.rut_depth_measured_m, rut_seed_fe_m=ref.rut_depth_fe_m,
                   Fx_err_measured=fx / ref.Fx_measured_N - 1.0, rut_err_measured=r.rut_depth_m / ref.rut_depth_measured_m - 1.0)
    return row


def towed_tests_table(rows, out):
    """``towed_tests_deformable.csv`` and ``.png`` of :func:`towed_test` rows (measured, the seed's
    FE and this FE with the deformable tire)."""
    from pathlib import Path

    from .rolling import _pyplot
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    cols = list(rows[0])
    for r in rows[1:]:
        cols += [c for c in r if c not in cols]
    with open(out / "towed_tests_deformable.csv", "w") as fh:
        fh.write(",".join(cols) + "\n")
        for r in rows:
            fh.write(",".join(str(r.get(c, "")) for c in cols) + "\n")
    plt = _pyplot()
    lab = [f"{r['load_N'] / 1e3:.0f} kN\n{r['inflation_kPa']:.0f} kPa" for r in rows]
    x = np.arange(len(rows))
    fig, ax = plt.subplots(1, 2, figsize=(11, 4.5))
    for a, key, scale, unit in ((ax[0], "Fx", 1e-3, "towed (resisting) force [kN]"), (ax[1], "rut", 1e3, "rut depth [mm]")):
        sfx = "_N" if key == "Fx" else "_m"
        series = (("measured", f"{key}_measured{sfx}"), ("seed FE (deformable tire)", f"{key}_seed_fe{sfx}"),
                  ("this FE (reduced deformable tire)", f"{key}_fe{sfx}"))
        for k, (name, col) in enumerate(series):
            vals = [scale * float(r.get(col, math.nan)) for r in rows]
            a.bar(x + (k - 1) * 0.27, vals, 0.27, label=name)
            for i, v in enumerate(vals):
                if not math.isfinite(v):        # e.g. a rut behind a patch that has not passed yet
                    a.text(x[i] + (k - 1) * 0.27, 0.5, "not evaluated", rotation=90, ha="center", va="bottom",
                           fontsize=7)
        a.set_xticks(x, lab)
        a.set_ylabel(unit)
        a.grid(alpha=0.3, axis="y")
        a.legend(fontsize=8)
    sub = rows[0].get("subcycle")
    tire = (f"calibrated 3-D tire subcycled {float(sub):.0f}x" if sub not in (None, "", 0, 0.0)
            else "reduced deformable 3-D tire")
    fig.suptitle(f"seed ch. 6.4.2 towed tests, test-field soil, 0.25 m/s: {tire}, "
                 f"{rows[0].get('mesh', '')} mesh, {float(rows[0].get('travel_m', math.nan)):g} m travel", fontsize=9)
    fig.tight_layout()
    fig.savefig(out / "towed_tests_deformable.png", dpi=110)
    plt.close(fig)
    return {"csv": out / "towed_tests_deformable.csv", "png": out / "towed_tests_deformable.png"}


# ---- command line: kima fe tiresoil ---------------------------------------------------------------

def register_tiresoil(sub):
    """``kima fe tiresoil``: the 3-D tire on FE soil (static sinking campaign, towed tests)."""
    p = sub.add_parser("tiresoil", help="the reduced 3-D tire on FE soil: static sinking and towed tests",
                       description="The reduced 3-D tire pressed into FE soil (Table 5.10 on the chapter-5 soil, "
                                   "ch. 6.4.1 on the test-field soil) and towed over the test-field soil (ch. 6.4.2), "
                                   "with the deformable-deformable tread-soil contact. Writes CSV and PNG files.")
    p.add_argument("--sinking", action="store_true", help="the static sinking campaign (4 CPU min with the earlier tire, several times that with the calibrated one)")
    p.add_argument("--towed", action="store_true", help="the four towed tests (about 6 CPU min on the tiny mesh)")
    p.add_argument("--inflation", type=float, nargs="+", default=[500e3, 700e3], help="gauge pressures [Pa]")
    p.add_argument("--mesh", choices=tuple(MESH_PRESETS), default=TOWED_DEFAULTS["mesh"],
                   help="soil mesh of the towed tests")
    p.add_argument("--travel", type=float, default=TOWED_DEFAULTS["travel"], help="towed travel [m]")
    p.add_argument("--subcycle", default="auto", help="tire substeps per soil step of the towed tests: an integer, "
                   "'auto' (the soil's step over --tire-dt) or 'none' (one global step at the soil's 2.2e-4 s)")
    p.add_argument("--tire-dt", type=float, default=TOWED_DEFAULTS["tire_dt"],
                   help="the subcycled tire's mass-scaling step [s] (default: its calibrated 1e-5 s)")
    p.add_argument("--mass-rescale-interval", type=int, default=None, metavar="N",
                   help="towed tests: variable mass scaling of the soil every N steps (docs/fe.md; default off)")
    p.add_argument("--mass-scale-max", type=float, default=None, metavar="F",
                   help="towed tests: the largest per-element mass factor of the rescaling (default 40; inf: no cap)")
    p.add_argument("--tire-d-theta", type=float, default=None, metavar="DEG",
                   help="towed tests: one circumferential element angle [deg] all around the rolling tire (e.g. 4; "
                        "default: 4 deg near the initial bottom, 15 deg elsewhere; docs/fe_rolling.md)")
    p.add_argument("--tire-fine-ahead", default=None, metavar="DEG|travel",
                   help="towed tests: extend the tire ring's fine 4 deg sector by DEG on the side rolling into "
                        "contact, or by the run's rotation ('travel'): the contact stays on fine elements at "
                        "fewer elements than --tire-d-theta 4 (docs/fe_rolling.md \"The travel ring\")")
    p.add_argument("--overlap", action="store_true",
                   help="towed tests: the soil's element pass on a second thread while the tire substeps (the "
                        "same results; faster with two free cores; docs/fe_rolling.md)")
    p.add_argument("--tread-penalty-floor", default=None, metavar="stable|PA_PER_M",
                   help="towed tests and static sinking: the smallest layer stiffness M/h of the tread-soil penalty "
                        "[Pa/m], or 'stable' (the largest the steps allow); default none: the soft tread foundation's "
                        "own, with which tread and soil overlap by 10-30 mm (docs/fe_rolling.md \"The tread-soil "
                        "penalty\")")
    add_hourglass_tangent_option(p)
    p.add_argument("--sinking-h-soil", type=float, default=0.025, metavar="M",
                   help="static sinking: soil element size under the tire [m] (default 0.025; docs/fe_contact.md "
                        "\"3-D static sinking\")")
    p.add_argument("--soil-fe", default="test_field", metavar="SOIL",
                   help="test-field FE soil of the towed tests and of the ch. 6.4.1 sinking: test_field (Table 6.6 "
                        "as d, beta; default), test_field_mc (Table 6.6 as Mohr-Coulomb, plane-strain match), "
                        "test_field_fitted (test_field_mc with the cap fitted to ch. 6.4.1), test_field_triaxial (the "
                        "triaxial match with its cap fitted for --hourglass-tangent 0.1), test_field_lode (that cone with the "
                        "Mohr-Coulomb Lode-angle section, its cap refitted) or a file")
    p.add_argument("--out", metavar="DIR", required=True, help="output folder")
    p.set_defaults(func=_cli_tiresoil)


def _cli_tiresoil(args):
    import sys
    for p in args.inflation:
        _pos("inflation", p)
    _pos("travel", args.travel)
    if not (args.sinking or args.towed):
        raise KimaValueError("--sinking/--towed", "choose at least one of them")
    if args.mass_rescale_interval is not None and args.mass_rescale_interval < 0:
        raise KimaValueError("--mass-rescale-interval", f"must be >= 0 (0: off), got {args.mass_rescale_interval}")
    if args.mass_scale_max is not None and not args.mass_scale_max >= 1.0:
        raise KimaValueError("--mass-scale-max", f"must be >= 1 (inf: no cap), got {args.mass_scale_max}")
    if args.tire_d_theta is not None and not 0.0 < args.tire_d_theta <= 30.0:
        raise KimaValueError("--tire-d-theta", f"must be in (0, 30] deg, got {args.tire_d_theta}")
    ahead = args.tire_fine_ahead
    if ahead is not None:
        from ..model import Tire
        from .tire import fine_ahead_limit
        if args.tire_d_theta is not None:
            raise KimaValueError("--tire-fine-ahead", "a uniform ring (--tire-d-theta) has no fine sector to extend")
        if ahead == "travel":             # the runs' own rule (roll's tire_fine_ahead="travel"), checked here
            deg = math.degrees(travel_rotation(args.travel, 0.25, TOWED_DEFAULTS["ramp_time"],
                                               Tire.bridgestone_10_00_20().r))
        else:
            try:
                deg = float(ahead)
            except ValueError:
                raise KimaValueError("--tire-fine-ahead", f"must be an angle [deg] or 'travel', got {ahead!r}") from None
            ahead = math.radians(deg)
        lim = math.degrees(fine_ahead_limit())
        if not 0.0 < deg < lim:
            raise KimaValueError("--tire-fine-ahead", f"must be in (0, {lim:.0f}) deg, got {deg:.1f} deg"
                                 + (f" (the rotation of --travel {args.travel} m)" if ahead == "travel" else ""))
    from .explicit import hourglass_tangent_arg
    engine = {} if args.hourglass_tangent is None else dict(
        hourglass_tangent=hourglass_tangent_arg(args.hourglass_tangent, "--hourglass-tangent"))
    h_soil = _pos("--sinking-h-soil", args.sinking_h_soil)
    if h_soil > 0.075:                  # the block's graded size away from the tire
        raise KimaValueError("--sinking-h-soil", f"must be at most 0.075 m, got {h_soil}")
    floor = args.tread_penalty_floor
    if floor is not None:
        if args.towed and str(args.subcycle).lower() == "none":
            raise KimaValueError("--tread-penalty-floor", "needs the subcycled tire (not --subcycle none)")
        if floor != "stable":
            try:
                floor = float(floor)
            except ValueError:
                raise KimaValueError("--tread-penalty-floor", f"must be a stiffness [Pa/m] or 'stable', got {floor!r}") from None
            if not (math.isfinite(floor) and floor > 0.0):
                raise KimaValueError("--tread-penalty-floor", f"must be finite and > 0 Pa/m, got {floor}")
    from .rolling import _soil
    _soil(args.soil_fe, "file")         # a bad soil name or file fails here, before any run
    if args.sinking:
        print("3-D static sinking campaign ...", file=sys.stderr)
        r = sinking_campaign(args.out, inflations=tuple(args.inflation), field_soil=args.soil_fe, h_soil=h_soil,
                             tread_penalty_floor=floor, **engine)
        for row in r["rows_table"] + r["rows_field"]:
            print(", ".join(f"{k} {v:.4g}" for k, v in row.items()))
    if args.towed:
        from .campaigns import _seed_rolling_tests
        sc = str(args.subcycle).lower()
        if sc == "none":
            sub = dict(subcycle=None, tire_dt=None)
        elif sc == "auto":
            sub = dict(subcycle="auto", tire_dt=_pos("tire_dt", args.tire_dt))
        else:
            try:
                n = int(sc)
            except ValueError:
                raise KimaValueError("--subcycle", f"must be an integer, 'auto' or 'none', got {args.subcycle!r}") from None
            sub = dict(subcycle=int(_pos("subcycle", n)), tire_dt=_pos("tire_dt", args.tire_dt))
        rows = []
        for t in _seed_rolling_tests():
            if t.inflation_Pa not in args.inflation:
                continue
            print(f"towed test {t.load_N / 1e3:.0f} kN, {t.inflation_Pa / 1e3:.0f} kPa ...", file=sys.stderr)
            rescale = {k: v for k, v in (("mass_rescale_interval", args.mass_rescale_interval),
                                         ("mass_scale_max", args.mass_scale_max),
                                         ("tire_d_theta", None if args.tire_d_theta is None
                                          else math.radians(args.tire_d_theta)),
                                         ("tire_fine_ahead", ahead),
                                         ("overlap", True if args.overlap else None),
                                         ("tread_penalty_floor", floor)) if v is not None}
            rows.append(towed_test(t.load_N, t.inflation_Pa, args.out, mesh=args.mesh, travel=args.travel,
                                   soil=args.soil_fe, **sub, **rescale, **engine))
        if rows:
            towed_tests_table(rows, args.out)
    return 0
