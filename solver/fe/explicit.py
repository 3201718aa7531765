"""Explicit central-difference dynamics of a hex mesh (docs/fe.md "Time integration").

Belytschko, Liu & Moran (2000), *Nonlinear Finite Elements for Continua and
Structures*, Box 6.1, with a lumped mass matrix:

1. ``a_n = M^-1 (f_ext,n + f_int,n - alpha M v_{n-1/2})`` (mass-proportional
   Rayleigh damping ``alpha`` [1/s], lagged half a step);
2. ``v_{n+1/2} = v_{n-1/2} + (dt_{n-1/2} + dt_{n+1/2})/2 a_n``, then the
   velocity boundary conditions (fixed, rollers/symmetry planes, prescribed
   velocity, the held out-of-plane motion of a plane-strain slab);
3. ``u_{n+1} = u_n + dt_{n+1/2} v_{n+1/2}``;
4. the element kernel (:mod:`solver.fe.element`, one parallel pass): stress
   update with the Hughes-Winget rotation, bulk viscosity, hourglass forces,
   the per-element nodal forces, the element critical time steps; the nodes
   gather ``f_int,n+1`` from them at the start of the next nodal pass (in a
   fixed order: results independent of the thread count);
5. external forces at ``t_{n+1}``: gravity and the force providers (contact).

The time step is ``dt = safety * min_e dt_e`` with the Flanagan-Belytschko
element bound ``dt_e = (l_e / c) (sqrt(1 + xi^2) - xi)``, ``l_e = (2 sum_I
b_I.b_I)^-1/2``, ``c = sqrt(M / rho)`` from the material's ``wave_modulus``
and ``xi`` the bulk-viscosity damping ratio of the highest mode.

Energies [J] (all cumulative, at the history times): ``external_work``
(gravity, providers and the reactions of prescribed velocities, trapezoidal
in the nodal displacement increments), ``internal`` (stress work + hourglass),
``plastic`` (sum of ``state[:, 0] * V0``), ``elastic`` (stress work - plastic),
``hourglass``, ``kinetic``, ``viscous`` (bulk viscosity + Rayleigh), the
providers' own energies, and the balance error
``|W_ext + T_0 - (internal + kinetic + viscous)| / max(W_ext + T_0, internal
+ kinetic + viscous)``; with variable mass scaling (``mass_rescale_interval``) the
kinetic energy its momentum-conserving mass increases remove, ``mass_scaling``, is
added to the right-hand side (:class:`_MassRescaler`).

A run that goes unstable (an inverted element, a non-finite stress or
velocity, kinetic energy above ``blowup_factor`` times the energy put in)
stops with :class:`~solver.errors.FEInstabilityError` naming the step, time
and element; the history CSV and field frames written so far stay on disk.
"""

import contextlib
import math
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numba
import numpy as np
from numba import prange

from .._jit import pjit
from ..errors import FEInstabilityError, KimaModeError, KimaValueError
from . import element as _el
from .mesh import Mesh

__all__ = ["ExplicitSettings", "FEModel", "FEResult", "run", "require_unscaled",
           "nodal_update", "default_threads", "DOFS", "Subcycle", "rescale_factors",
           "MASS_SCALE_MAX", "RESCALE_RTOL", "hourglass_tangent_arg", "add_hourglass_tangent_option"]

#: degree-of-freedom names and indices
DOFS = {"x": 0, "y": 1, "z": 2}
_PLANES = {"xmin": 0, "xmax": 0, "ymin": 1, "ymax": 1, "zmin": 2, "zmax": 2}

#: Meshes with fewer elements run the kernels on one thread by default.
PARALLEL_MIN_ELEMENTS = 20_000

#: Default cap on an element's mass-scaling factor under variable mass scaling
#: (``ExplicitSettings.mass_scale_max``): the factor-40 rule of docs/fe_rolling.md ("Run times",
#: the mass-scaling study), applied per element.
MASS_SCALE_MAX = 40.0

#: Variable mass scaling raises an element only when its step is more than this fraction below
#: the target (so that round-off and the bulk-viscosity term's flicker do not count as events).
RESCALE_RTOL = 1e-3

# nodal control vector indices
N_DTPREV, N_DT, N_ALPHA, N_ADVANCE = range(4)


@pjit
def nodal_update(nodal, forces, bc, cn):
    """Central-difference nodal pass: force gather, accelerations, velocities, BCs, energies,
    displacements (one parallel pass over the nodes).

    Parameters
    ----------
    nodal : tuple (m, X, u, x, v, fint, fext, fgrav, fx_prev, react)
        Lumped masses (nn,) [kg]; reference coordinates, displacements, current
        coordinates [m], velocities v_{n-1/2} [m/s], the internal forces at t_n [N]
        (output: gathered here from ``forces``), the external forces at t_n [N], the
        gravity forces [N], the total external force (incl. reactions) of the previous
        pass [N] and the reactions of this pass [N] (all (nn, 3)). ``fext`` is reset
        to ``fgrav`` for the next step.
    forces : tuple (fe, nptr, nent)
        Per-element nodal forces at t_n ``(8 ne, 3)`` [N] and the node -> element map
        (:func:`solver.fe.element.node_element_map`); each node sums its entries in
        the map's fixed order, so the result does not depend on the thread count.
    bc : tuple (mask, val)
        (nn, 3) uint8 mask of constrained dofs and their velocities at t_{n+1/2} [m/s].
    cn : (4,) array
        ``[dt_{n-1/2}, dt_{n+1/2}, alpha, advance]`` ([s], [s], [1/s], 0/1).

    Returns
    -------
    (float, float, float)
        Kinetic energy at t_n, the increment of external work over [t_{n-1}, t_n] and
        the Rayleigh dissipation over it [J].
    """
    m, X, u, x, v, fint, fext, fgrav, fx_prev, react = nodal
    fe, nptr, nent = forces
    mask, val = bc
    dtp = cn[N_DTPREV]
    dt = cn[N_DT]
    alpha = cn[N_ALPHA]
    adv = cn[N_ADVANCE] > 0.0
    dta = 0.5 * (dtp + dt)
    wgt = dtp / (dtp + dt)
    ke = 0.0
    dw = 0.0
    dd = 0.0
    for n in prange(m.shape[0]):
        mn = m[n]
        for i in range(3):
            fi = _el.node_force(fe, nptr, nent, n, i)
            fint[n, i] = fi
            vold = v[n, i]
            fnet = fext[n, i] + fi - alpha * mn * vold
            if mask[n, i]:
                vnew = val[n, i]
                r = mn * (vnew - vold) / dta - fnet
            else:
                vnew = vold + dta * fnet / mn
                r = 0.0
            fx = fext[n, i] + r
            dw += 0.5 * (fx_prev[n, i] + fx) * dtp * vold
            dd += alpha * mn * vold * vold * dtp
            vn = vold + wgt * (vnew - vold)
            ke += 0.5 * mn * vn * vn
            fx_prev[n, i] = fx
            react[n, i] = r
            if adv:
                v[n, i] = vnew
                u[n, i] += dt * vnew
                x[n, i] = X[n, i] + u[n, i]
            fext[n, i] = fgrav[n, i]
    return ke, dw, dd


def hourglass_tangent_arg(value, name="hourglass_tangent"):
    """A ``hourglass_tangent`` floor checked as :meth:`ExplicitSettings.validate` does, the field
    named ``name`` (a command line's option) in the error.

    >>> hourglass_tangent_arg(0.1)
    0.1
    """
    return _num(name, value, lo=0.0, hi=1.0, lo_open=True)


def add_hourglass_tangent_option(parser):
    """Add the ``--hourglass-tangent FLOOR`` option of the FE commands to an argparse ``parser``
    (its value checked by :func:`hourglass_tangent_arg` when the command runs)."""
    parser.add_argument("--hourglass-tangent", type=float, default=None, metavar="FLOOR",
                        help="tangent-scaled hourglass stiffness of the soil with this floor in (0, 1], e.g. 0.1 "
                             "(docs/fe.md \"Tangent-scaled hourglass stiffness\"; default off: scaled with the "
                             "elastic modulus)")


def _num(name, value, lo=None, hi=None, lo_open=False, allow_inf=False):
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise KimaValueError(name, f"must be a number, got {value!r}") from None
    if math.isnan(v) or (math.isinf(v) and not allow_inf):
        raise KimaValueError(name, f"must be finite, got {v}")
    if lo is not None and (v < lo or (lo_open and v == lo)):
        raise KimaValueError(name, f"must be {'>' if lo_open else '>='} {lo}, got {v}")
    if hi is not None and v > hi:
        raise KimaValueError(name, f"must be <= {hi}, got {v}")
    return v


@dataclass
class ExplicitSettings:
    """Settings of an explicit run (SI).

    Attributes
    ----------
    t_end : float
        Simulated time [s].
    safety : float
        Time-step safety factor on the element bound, in (0, 1].
    dt_max : float
        Largest time step [s] (default unlimited).
    bulk_linear, bulk_quadratic : float
        Bulk-viscosity coefficients b1, b2 (Abaqus/Explicit defaults 0.06 and 1.2).
    hourglass_stiffness : float
        Stiffness hourglass coefficient c_s: mode stiffness ``c_s M V sum_I b_I.b_I``.
    hourglass_viscous : float
        Viscous hourglass coefficient c_v: mode damping ``c_v rho c V^(2/3)``.
    hourglass_tangent : float or None
        Tangent-scaled hourglass stiffness of the MDPC soil elements (docs/fe.md "Tangent-scaled
        hourglass stiffness"): each step's stiffness increment scaled by the element's stress
        work over its elastic trial's, at least this floor, in (0, 1] (0.1: the floor of that
        section's mesh study); elastic and hyperelastic elements keep the elastic scaling.
        None (the default): the stiffness scaled with the elastic modulus.
    rayleigh_alpha : float
        Mass-proportional damping [1/s].
    mass_scaling_dt : float or None
        Target time step [s]: elements whose stable step is smaller get their
        density scaled up to reach it (recorded in the result, ``mass_scaled``).
    history_interval : float or None
        Time between history rows [s] (default ``t_end / 200``).
    field_interval : float or None
        Time between field frames [s] (default: first and last state only).
    field_format : str
        ``"vtu"`` (VTU files + a ParaView ``.pvd`` collection) or ``"xdmf"``.
    output_dir : str or Path or None
        Where the history CSV, fields and PNG go; ``None`` writes nothing.
    name : str
        Base name of the output files.
    png : bool
        Write the PNG of the deformed mesh coloured by plastic volumetric strain.
    progress : bool
        tqdm progress bar on stderr.
    blowup_factor : float
        Kinetic energy above this multiple of the energy put in stops the run.
    max_steps : int
        Step limit (a run needing more is refused before it starts).
    mass_rescale_interval : int or None
        Variable mass scaling (docs/fe.md "Variable mass scaling"): every this many steps,
        each element of the main part (the whole model, or the part before a subcycled
        tail) whose current stable step, at its current scaled mass, is below
        ``mass_scaling_dt`` by more than :data:`RESCALE_RTOL` gets its factor raised so that
        it meets the target again (never lowered, at most ``mass_scale_max``); the nodal
        masses of its nodes are lumped again and their momentum kept (``v' = v m / m'``).
        Needs ``mass_scaling_dt``. None or 0: off (the factors of the start only; the run
        is then exactly the run without this setting).
    mass_scale_max : float
        Largest element factor variable mass scaling may set [-] (default
        :data:`MASS_SCALE_MAX`, the factor-40 rule per element; ``inf``: no cap). An element
        needing more keeps its factor and its falling step sets the run's step, as without
        rescaling. The factors of the start (``mass_scaling_dt``) are not capped.
    threads : int or None
        numba threads of the element and nodal kernels; default
        :func:`default_threads` (1 below :data:`PARALLEL_MIN_ELEMENTS` elements or on
        a busy machine, else all of numba's threads). The results do not depend on
        it (bit-identical displacements, stresses and states; energy sums to
        round-off).
    overlap : bool
        With a subcycled tail (:meth:`FEModel.subcycle`): run the main part's element pass on
        a second Python thread (with ``threads`` numba threads) while the tail takes its
        substeps on the calling thread (docs/fe_rolling.md "Subcycling the tire", "Overlapping
        the soil and the tire"). Both only read the positions and velocities of the step's start and write
        disjoint arrays, so the results are bit-identical to ``False`` (the energy sums to
        the round-off of the element pass's schedule, as with ``threads``). Refused without a
        subcycled tail.
    """

    t_end: float
    safety: float = 0.9
    dt_max: float = math.inf
    bulk_linear: float = 0.06
    bulk_quadratic: float = 1.2
    hourglass_stiffness: float = 0.05
    hourglass_viscous: float = 0.05
    hourglass_tangent: float = None
    rayleigh_alpha: float = 0.0
    mass_scaling_dt: float = None
    history_interval: float = None
    field_interval: float = None
    field_format: str = "vtu"
    output_dir: object = None
    name: str = "fe_run"
    png: bool = True
    progress: bool = True
    blowup_factor: float = 10.0
    max_steps: int = 20_000_000
    threads: int = None
    mass_rescale_interval: int = None
    mass_scale_max: float = MASS_SCALE_MAX
    overlap: bool = False

    def validate(self):
        """Check every field; raise :class:`KimaValueError` naming the first bad one."""
        _num("t_end", self.t_end, lo=0.0, lo_open=True)
        _num("safety", self.safety, lo=0.0, hi=1.0, lo_open=True)
        _num("dt_max", self.dt_max, lo=0.0, lo_open=True, allow_inf=True)
        _num("bulk_linear", self.bulk_linear, lo=0.0)
        _num("bulk_quadratic", self.bulk_quadratic, lo=0.0)
        _num("hourglass_stiffness", self.hourglass_stiffness, lo=0.0, hi=1.0)
        _num("hourglass_viscous", self.hourglass_viscous, lo=0.0, hi=1.0)
        if self.hourglass_tangent is not None:
            hourglass_tangent_arg(self.hourglass_tangent)
        _num("rayleigh_alpha", self.rayleigh_alpha, lo=0.0)
        if self.mass_scaling_dt is not None:
            _num("mass_scaling_dt", self.mass_scaling_dt, lo=0.0, lo_open=True)
        for n in ("history_interval", "field_interval"):
            if getattr(self, n) is not None:
                _num(n, getattr(self, n), lo=0.0, lo_open=True)
        if self.field_format not in ("vtu", "xdmf"):
            raise KimaValueError("field_format", f"must be 'vtu' or 'xdmf', got "
                                 f"{self.field_format!r}")
        _num("blowup_factor", self.blowup_factor, lo=1.0, lo_open=True)
        _num("max_steps", self.max_steps, lo=1)
        if self.threads is not None:
            _num("threads", self.threads, lo=1, hi=numba.config.NUMBA_NUM_THREADS)
        k = self.mass_rescale_interval
        if k is not None:
            if isinstance(k, (bool, str)) or _num("mass_rescale_interval", k, lo=0) != int(k):
                raise KimaValueError("mass_rescale_interval", f"must be an integer number of steps "
                                     f">= 0 (0 or None: off), got {k!r}")
            if k and self.mass_scaling_dt is None:
                raise KimaValueError("mass_rescale_interval", "variable mass scaling needs a target "
                                     "step: set mass_scaling_dt")
        _num("mass_scale_max", self.mass_scale_max, lo=1.0, allow_inf=True)
        if not isinstance(self.overlap, (bool, np.bool_)):
            raise KimaValueError("overlap", f"must be True or False, got {self.overlap!r}")
        return self


class FEModel:
    """A mesh with materials, boundary conditions, initial conditions and force providers.

    Parameters
    ----------
    mesh : Mesh
        The mesh (``mesh.elem_mat`` indexes ``materials``).
    materials : sequence
        Material objects with a 1-D ``.props`` parameter row (:mod:`solver.fe.material`);
        ``props[1]`` is the density [kg/m^3].
    gravity : (3,) floats
        Gravitational acceleration [m/s^2] (z up: ``(0, 0, -9.81)``).
    kernels : (update_stress, wave_modulus) or None
        Material kernels; default those of :mod:`solver.fe.material`.
    """

    def __init__(self, mesh, materials, gravity=(0.0, 0.0, 0.0), kernels=None):
        if not isinstance(mesh, Mesh):
            raise KimaValueError("mesh", f"must be a Mesh, got {type(mesh).__name__}")
        self.mesh = mesh
        mats = list(materials) if isinstance(materials, (list, tuple)) else [materials]
        if not mats:
            raise KimaValueError("materials", "at least one material is needed")
        rows = []
        for k, mt in enumerate(mats):
            p = np.asarray(getattr(mt, "props", mt), dtype=np.float64).ravel()
            if p.size < 4 or not np.all(np.isfinite(p)):
                raise KimaValueError(f"materials[{k}].props", "needs >= 4 finite values")
            if p[1] <= 0.0:
                raise KimaValueError(f"materials[{k}].props[1] (density)",
                                     f"must be > 0 kg/m^3, got {p[1]}")
            rows.append(p)
        if len({r.size for r in rows}) != 1:
            raise KimaValueError("materials", "props rows differ in length")
        self.materials = mats
        self.props_table = np.ascontiguousarray(np.vstack(rows))
        if mesh.elem_mat.max() >= len(mats) or mesh.elem_mat.min() < 0:
            raise KimaValueError("mesh.elem_mat", f"indexes {len(mats)} materials: "
                                 f"found {mesh.elem_mat.min()}..{mesh.elem_mat.max()}")
        g = np.asarray(gravity, dtype=np.float64)
        if g.shape != (3,) or not np.all(np.isfinite(g)):
            raise KimaValueError("gravity", f"must be 3 finite numbers, got {gravity!r}")
        self.gravity = g
        self.kernels = kernels
        self.bcs = []            # (name, nodes, dofs, value, field)
        self.providers = []
        self.probes = []         # (name, nodes)
        self.sub = None          # a subcycled tail partition (:meth:`subcycle`), or None
        self.v0 = np.zeros((mesh.n_nodes, 3))
        self.sig0 = np.zeros((mesh.n_elements, 6))

    # ---- boundary conditions ---------------------------------------------------
    def _nodes(self, nodes):
        if isinstance(nodes, str):
            if nodes not in self.mesh.node_sets:
                raise KimaValueError("nodes", f"unknown node set {nodes!r}; have "
                                     f"{sorted(self.mesh.node_sets)}")
            return self.mesh.node_sets[nodes]
        arr = np.unique(np.asarray(nodes, dtype=np.int64).ravel())
        if arr.size == 0:
            raise KimaValueError("nodes", "empty node selection")
        if arr.min() < 0 or arr.max() >= self.mesh.n_nodes:
            raise KimaValueError("nodes", "node index out of range")
        return arr

    @staticmethod
    def _dofs(dofs):
        try:
            out = np.array(sorted({DOFS[c] for c in dofs}), dtype=np.int64)
        except KeyError:
            raise KimaValueError("dofs", f"must be letters of 'xyz', got {dofs!r}") from None
        if out.size == 0:
            raise KimaValueError("dofs", "no degree of freedom given")
        return out

    def fix(self, nodes, dofs="xyz", name=None):
        """Hold the given dofs (``"xyz"``, ``"z"`` ...) of the nodes (set name or indices)."""
        return self.prescribe_velocity(nodes, dofs, 0.0, name=name)

    def roller(self, nodes, normal, name=None):
        """Roller support: hold the ``normal`` dof (``"x"``, ``"y"`` or ``"z"``) of the nodes."""
        if normal not in DOFS:
            raise KimaValueError("normal", f"must be 'x', 'y' or 'z', got {normal!r}")
        return self.fix(nodes, normal, name=name)

    def symmetry(self, plane, name=None):
        """Symmetry plane on a face node set (``"xmin"`` ... ``"zmax"``): its normal dof held."""
        if plane not in _PLANES:
            raise KimaValueError("plane", f"must be one of {sorted(_PLANES)}, got {plane!r}")
        return self.fix(plane, "xyz"[_PLANES[plane]], name=name or f"sym_{plane}")

    def prescribe_velocity(self, nodes, dofs, value, name=None, field=False):
        """Prescribe the velocity [m/s] of the given dofs.

        Parameters
        ----------
        nodes : str or int array
            Node set name or node indices.
        dofs : str
            Letters of ``"xyz"``.
        value : float or callable
            Constant [m/s]; ``value(t)`` [m/s] (same for all nodes and dofs); or, with
            ``field=True``, ``value(t, dt, x)`` returning ``(len(nodes), len(dofs))``
            velocities for the nodes' current coordinates ``x`` (t = mid-step time).
        name : str or None
            A name puts the summed reaction forces ``<name>_RF_<dof>_N`` in the history.
        field : bool
            See ``value``.
        """
        nd = self._nodes(nodes)
        df = self._dofs(dofs)
        if not callable(value):
            value = _num("value", value)
        elif field is False:
            pass
        self.bcs.append((name, nd, df, value, bool(field)))
        return self

    def probe(self, name, nodes):
        """History columns ``<name>_u_<dof>_m``: mean displacement of the nodes."""
        self.probes.append((str(name), self._nodes(nodes)))
        return self

    def add_provider(self, provider):
        """Add an external-force provider (``apply(t, dt, x, v, f)``, ``energy()``, ``history()``)."""
        for attr in ("apply", "energy", "history"):
            if not callable(getattr(provider, attr, None)):
                raise KimaValueError("provider", f"has no method {attr}()")
        self.providers.append(provider)
        return self

    def subcycle(self, node0, elem0, factor, providers, mass_scaling_dt=None):
        """Advance the tail partition (nodes ``node0:``, elements ``elem0:``) with ``factor``
        substeps per step (multi-time-step explicit integration; docs/fe_rolling.md
        "Subcycling the tire").

        Parameters
        ----------
        node0, elem0 : int
            First node and element of the partition; no element of either part may use a
            node of the other (the parts interact through the providers only).
        factor : int
            Substeps per main step (>= 1). The main step is the smaller of the main part's
            bound and ``factor`` times the partition's bound; the substep is the main step
            divided by ``factor``.
        providers : sequence
            Providers (already added with :meth:`add_provider`) applied at every substep,
            in the model's order, with the substep time and ``dt``; the others are applied
            at the main steps. The forces the substep providers put on main-part nodes are
            averaged over the substeps (the main part receives the substeps' impulse).
        mass_scaling_dt : float or None
            Mass-scaling target of the partition's elements [s] (the main part's is
            ``ExplicitSettings.mass_scaling_dt``); None: the partition is not scaled.
        """
        ne, nn = self.mesh.n_elements, self.mesh.n_nodes
        node0 = int(_num("node0", node0, lo=1, hi=nn - 1))
        elem0 = int(_num("elem0", elem0, lo=1, hi=ne - 1))
        k = _num("factor", factor, lo=1)
        if k != int(k):
            raise KimaValueError("factor", f"must be an integer, got {factor!r}")
        if mass_scaling_dt is not None:
            _num("mass_scaling_dt", mass_scaling_dt, lo=0.0, lo_open=True)
        conn = self.mesh.conn
        if conn[:elem0].max() >= node0 or conn[elem0:].min() < node0:
            raise KimaValueError("node0/elem0", "the two parts share nodes: the partition must be "
                                 "the tail of both the nodes and the elements")
        ids = {id(p) for p in self.providers}
        provs = list(providers)
        if not all(id(p) in ids for p in provs):
            raise KimaValueError("providers", "add the substep providers with add_provider() first")
        self.sub = Subcycle(node0, elem0, int(k), tuple(provs), mass_scaling_dt)
        return self

    def initial_velocity(self, v):
        """Initial nodal velocities [m/s]: a (3,) vector or an (nn, 3) array."""
        v = np.broadcast_to(np.asarray(v, dtype=np.float64), (self.mesh.n_nodes, 3))
        if not np.all(np.isfinite(v)):
            raise KimaValueError("initial_velocity", "must be finite")
        self.v0 = np.array(v)
        return self

    def initial_stress(self, sig):
        """Initial Cauchy stress [Pa]: a (6,) Voigt vector or an (ne, 6) array."""
        s = np.broadcast_to(np.asarray(sig, dtype=np.float64), (self.mesh.n_elements, 6))
        if not np.all(np.isfinite(s)):
            raise KimaValueError("initial_stress", "must be finite")
        self.sig0 = np.array(s)
        return self


@dataclass(frozen=True)
class Subcycle:
    """A subcycled tail partition of an :class:`FEModel` (:meth:`FEModel.subcycle`)."""

    node0: int
    elem0: int
    factor: int
    providers: tuple
    mass_scaling_dt: float = None


class _Substepper:
    """The step of a model with a subcycled tail partition (docs/fe_rolling.md "Subcycling
    the tire"). Views of the engine's arrays: the main part ``[:node0]``, ``[:elem0]``, the
    tail ``[node0:]``, ``[elem0:]``; the element and nodal kernels run on them unchanged.

    With :attr:`FUSED` (the default) the tail's passes run on one thread (a parallel region per
    substep costs more than the few hundred elements it would split, and on a busy machine a
    descheduled second thread stalls every substep at the barrier) and the tail's element pass
    takes the material kernel by its compiled address (:func:`_material_address`: numba's
    dispatch otherwise looks the first-class function up again at every call, ~40 us). The
    displacements, velocities, stresses and states are bit-identical either way (the engine's
    kernels do not depend on the thread count); the energy sums of the element pass are
    reductions over the workers' partial sums and may differ in the last bits."""

    #: The fast tail path (above); False: the tail's passes as the main part's.
    FUSED = True

    def __init__(self, eng, model, s):
        sub = model.sub
        self.eng, self.s, self.sub = eng, s, sub
        n0, e0 = sub.node0, sub.elem0
        # time-dependent velocities: those on the tail are set at every substep
        tail = [bool(np.all(b[0] >= n0)) for b in eng._bc_live]
        if any(np.any(b[0] >= n0) and np.any(b[0] < n0) for b in eng._bc_live):
            raise KimaValueError("prescribed velocity", "a time-dependent velocity must act on nodes of "
                                 "one part only (the main part or the subcycled partition)")
        self.live = ([b for t, b in zip(tail, eng._bc_live) if not t],
                     [b for t, b in zip(tail, eng._bc_live) if t])
        eng._bc_live_all, eng._bc_live = eng._bc_live, self.live[0]
        arr = (eng.m, eng.X, eng.u, eng.x, eng.v, eng.fint, eng.fext, eng.fgrav, eng.fx_prev, eng.react)
        self.nodal = (tuple(a[:n0] for a in arr), tuple(a[n0:] for a in arr))
        self.forces = ((eng.fe, eng.nptr[:n0 + 1], eng.nent), (eng.fe, eng.nptr[n0:], eng.nent))
        self.bc = ((eng.mask[:n0], eng.val[:n0]), (eng.mask[n0:], eng.val[n0:]))
        self.elems = tuple(tuple(a[:e0] for a in eng.elems) if k == 0 else tuple(a[e0:] for a in eng.elems)
                           for k in range(2))
        self.st = tuple(tuple(a[sl] for a in (eng.sig, eng.state, eng.hg, eng.edt, eng.vol))
                        for sl in (slice(None, e0), slice(e0, None)))
        self.fe = (eng.fe[:8 * e0], eng.fe[8 * e0:])
        ids = {id(p) for p in sub.providers}
        self.fast = [p for p in model.providers if id(p) in ids]
        self.slow = [p for p in model.providers if id(p) not in ids]
        self.cn_t = np.zeros(4)
        self.cn_t[N_ALPHA] = s.rayleigh_alpha
        self.dtp_t = 0.0
        self.substeps = 0
        self.fused = bool(self.FUSED)
        self.upd_tail = _material_address(eng.upd) if self.fused else eng.upd
        self._threads = None
        # one engine-parameter row per part: with ``overlap`` their element passes run at once
        self.cps = (eng.cp.copy(), eng.cp.copy())
        # the worker's numba threads: the run's (its dynamic chunk schedule absorbs the core the
        # tail's thread takes; one thread fewer was slower, docs/fe_rolling.md "Run times")
        self._nthr = numba.get_num_threads()
        self._pool = None
        self._fut = None
        if s.overlap:
            from concurrent.futures import ThreadPoolExecutor
            self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="kima-fe-main-pass")

    @contextlib.contextmanager
    def _tail_threads(self):
        """Run the tail on one thread inside the block (fused path only); reentrant: a nested
        block leaves the setting to the outer one."""
        if not self.fused or self._threads is not None:
            yield
            return
        self._threads = numba.get_num_threads()
        if self._threads != 1:
            numba.set_num_threads(1)
        try:
            yield
        finally:
            if self._threads != 1:
                numba.set_num_threads(self._threads)
            self._threads = None

    def dt(self):
        """The main step: the smaller of the main part's bound and factor x the tail's."""
        e0, s = self.sub.elem0, self.s
        edt = self.eng.edt
        return min(s.safety * float(edt[:e0].min()), self.sub.factor * (s.safety * float(edt[e0:].min())),
                   s.dt_max)

    def element_pass(self, k, dt):
        eng = self.eng
        cp = self.cps[k]
        cp[_el.C_DT] = dt
        cp[_el.C_UPD] = 1.0
        cp[_el.C_NW] = numba.get_num_threads()
        return _el.internal_forces((eng.x, eng.v, self.fe[k]), self.elems[k], eng.mats, self.st[k],
                                   cp, self.upd_tail if k == 1 else eng.upd)

    def start_main_pass(self, dt):
        """With ``overlap``: start the main part's element pass of the step ``dt`` on the worker
        thread (it reads the positions and velocities the nodal pass just wrote, as the tail's
        substeps do, and writes only the main part's element arrays); else nothing."""
        if self._pool is not None:
            self._fut = self._pool.submit(self._worker_pass, dt)

    def _worker_pass(self, dt):
        if numba.get_num_threads() != self._nthr:     # numba's thread count is per thread
            numba.set_num_threads(self._nthr)
        return self.element_pass(0, dt)

    def main_pass(self, dt):
        """The main part's element pass of the step ``dt``: the started one's result (waited
        for), or run here. Returns :func:`~solver.fe.element.internal_forces`'s tuple."""
        fut, self._fut = self._fut, None
        return self.element_pass(0, dt) if fut is None else fut.result()

    def close(self):
        """Wait for a started pass and stop the worker thread (the run's end or its error)."""
        if self._fut is not None:
            fut, self._fut = self._fut, None
            fut.exception()
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None

    def main_nodal(self, cn):
        return nodal_update(self.nodal[0], self.forces[0], self.bc[0], cn)

    def tail_nodal(self, j, t, h, finish, E):
        """The tail's nodal pass of substep ``j`` of the step from ``t`` (substep ``h``); returns
        the tail's kinetic energy at the substep's start."""
        if self.live[1] and not finish:
            self.eng.set_bc_values(t + (j + 0.5) * h, h, self.live[1])
        cn = self.cn_t
        cn[N_DTPREV] = self.dtp_t
        cn[N_DT] = h
        cn[N_ADVANCE] = 0.0 if finish else 1.0
        with self._tail_threads():
            ke, dw, dd = nodal_update(self.nodal[1], self.forces[1], self.bc[1], cn)
        E["external_work"] += dw
        E["rayleigh"] += dd
        if not finish:
            self.dtp_t = h
        return ke

    def advance_tail(self, t, dt, E):
        """The rest of the tail's substeps over ``(t, t + dt]`` after its first nodal pass
        (:meth:`tail_nodal` with ``j = 0``, done with the main part's nodal pass): element pass
        and substep providers at each substep, the nodal passes of substeps 1 ... N-1, and the
        main part's share of the substep providers' forces averaged. Returns the first bad
        element or -1."""
        with self._tail_threads():
            return self._advance_tail(t, dt, E)

    def _advance_tail(self, t, dt, E):
        N = self.sub.factor
        h = dt / N
        for j in range(N):
            if j > 0:
                self.tail_nodal(j, t, h, False, E)
            tj = t + dt if j == N - 1 else t + (j + 1) * h
            ws, wh, wv, nb = self.element_pass(1, h)
            if nb:
                return self.sub.elem0 + int(np.flatnonzero(self.st[1][3] <= 0.0)[0])
            E["stress_work"] += ws
            E["hourglass"] += wh
            E["bulk_viscous"] += wv
            for p in self.fast:
                p.apply(tj, h, self.eng.x, self.eng.v, self.eng.fext)
            self.substeps += 1
        if N > 1:
            # the main part receives the substeps' mean force: the impulse the tail felt
            n0 = self.sub.node0
            fx, fg = self.eng.fext[:n0], self.eng.fgrav[:n0]
            fx -= fg
            fx *= 1.0 / N
            fx += fg
        return -1


@dataclass
class FEResult:
    """What a run returns (SI).

    Attributes
    ----------
    history : dict of str -> 1-D array
        The history columns (``time_s`` first), as in the CSV.
    energies : dict of str -> float
        Final energies [J] (see the module docstring) and ``balance_error``.
    u, v : (nn, 3) arrays
        Final displacements [m] and velocities v_{n-1/2} [m/s].
    sig, state : arrays
        Final element stress [Pa] (ne, 6) and material state (ne, NSTATE).
    n_steps : int
        Steps taken.
    t : float
        Final time [s].
    dt_min, dt_last : float
        Smallest and last time step [s].
    mass_scaled : bool
        True when mass scaling changed any element's density: such a run's dynamics
        (inertia forces, wave speeds, rate effects against inertia) are not physical;
        calibrations refuse it (:func:`require_unscaled`).
    mass_scale_factor : float
        Largest element density factor (1.0 = none).
    added_mass_fraction : float
        Added mass / physical mass of the mesh.
    files : dict
        Paths of the written history CSV, field collection and PNG.
    wall_s : float
        Wall time of the step loop [s].
    element_steps_per_s : float
        Element updates per wall second of the step loop.
    hourglass_work : (ne,) array
        Hourglass work of each element over the run [J] (stiffness and viscous forms; the
        sum is the ``hourglass`` energy up to the work of bad elements), to see where the
        hourglass energy sits.
    substeps : int
        Substeps taken by a subcycled partition (:meth:`FEModel.subcycle`; 0 without one).
    mass_rescale_events : int
        Variable mass scaling (``mass_rescale_interval``): events that raised at least one
        element (0 when off). ``mass_scale_factor`` and ``added_mass_fraction`` are then
        those at the end of the run, and ``energies["mass_scaling"]`` the kinetic energy the
        momentum-conserving mass increases removed [J].
    mass_rescale_updates : int
        Element factor raises over all events.
    mass_rescaled_elements : int
        Distinct elements raised at least once.
    mass_rescale_capped : int
        Distinct elements that needed more than ``mass_scale_max`` at some event (their step
        was let fall).
    mass_rescale_factor, mass_rescale_added_fraction : (float, float) or None
        The rescaled part's (the main part: without a subcycled tail) largest factor [-] and
        added mass / physical mass [-] at the start and at the end (None when off).
    """

    history: dict
    energies: dict
    u: np.ndarray
    v: np.ndarray
    sig: np.ndarray
    state: np.ndarray
    n_steps: int
    t: float
    dt_min: float
    dt_last: float
    mass_scaled: bool
    mass_scale_factor: float
    added_mass_fraction: float
    files: dict = field(default_factory=dict)
    wall_s: float = 0.0
    element_steps_per_s: float = 0.0
    hourglass_work: np.ndarray = None
    substeps: int = 0
    mass_rescale_events: int = 0
    mass_rescale_updates: int = 0
    mass_rescaled_elements: int = 0
    mass_rescale_capped: int = 0
    mass_rescale_factor: tuple = None
    mass_rescale_added_fraction: tuple = None


def require_unscaled(result, purpose="this use"):
    """Refuse a mass-scaled run: raise :class:`KimaModeError` if ``result.mass_scaled``.

    Calibrations of rate-dependent soil parameters (e.g. the damping coefficient
    c_s) must call this on every FE run they use.
    """
    if getattr(result, "mass_scaled", True):
        raise KimaModeError(f"{purpose}: the FE run is mass-scaled (largest density factor "
                            f"{getattr(result, 'mass_scale_factor', float('nan')):.3g}); "
                            "its inertia and rate effects are not physical")
    return result


def _material_kernels(model):
    if model.kernels is not None:
        return _el.material_kernels(*model.kernels)
    from . import material as _mat      # fe-material's kernels
    return _el.material_kernels(_mat.update_stress, _mat.wave_modulus)


def _nstate():
    try:
        from .material import NSTATE
        return int(NSTATE)
    except ImportError:
        return 8


def _material_address(upd):
    """The material kernel ``upd`` (a numba dispatcher compiled for
    :data:`~solver.fe.element.SIG_UPDATE`) as a first-class function by its compiled address:
    the same machine code, without numba's per-call lookup of the dispatcher's compile result."""
    from numba.core.types.function_type import CompileResultWAP
    cres = upd.overloads.get(tuple(_el.SIG_UPDATE.args)) if hasattr(upd, "overloads") else None
    return upd if cres is None else CompileResultWAP(cres)


class _Engine:
    """The assembled arrays of a model for one run."""

    def __init__(self, model, settings):
        mesh = model.mesh
        self.model, self.s = model, settings
        self.upd, self.wmod = _material_kernels(model)
        ne, nn = mesh.n_elements, mesh.n_nodes
        self.ne, self.nn = ne, nn
        self.v0 = mesh.volumes()
        self.j0inv = _el.reference_jacobian_inverse(mesh.X, mesh.conn)
        self.nptr, self.nent = _el.node_element_map(mesh.conn, nn)
        self.fe = np.zeros((8 * ne, 3))
        self.mscale = np.ones(ne)
        self.sig = np.ascontiguousarray(model.sig0.copy())
        self.state = np.zeros((ne, _nstate()))
        self.hg = np.zeros((ne, _el.NHG))
        self.edt = np.zeros(ne)
        self.vol = np.zeros(ne)
        self.cp = np.zeros(_el.NCP)
        self.cp[_el.C_BV1] = settings.bulk_linear
        self.cp[_el.C_BV2] = settings.bulk_quadratic
        self.cp[_el.C_HGS] = settings.hourglass_stiffness
        self.cp[_el.C_HGV] = settings.hourglass_viscous
        if settings.hourglass_tangent is not None:
            self.cp[_el.C_HGT] = settings.hourglass_tangent
        self.X = mesh.X
        self.u = np.zeros((nn, 3))
        self.x = mesh.X.copy()
        self.v = model.v0.copy()
        self.fint = np.zeros((nn, 3))
        self.fext = np.zeros((nn, 3))
        self.fx_prev = np.zeros((nn, 3))
        self.react = np.zeros((nn, 3))
        rho = model.props_table[mesh.elem_mat, 1]
        self.m_phys = self._lump(rho * self.v0)
        self.fgrav = self.m_phys[:, None] * model.gravity[None, :]
        self.m = self.m_phys.copy()
        # boundary conditions
        self.mask = np.zeros((nn, 3), dtype=np.uint8)
        self.val = np.zeros((nn, 3))
        for _name, nd, df, value, fld in model.bcs:
            self.mask[np.ix_(nd, df)] = 1
        if mesh.plane_strain:
            self.mask[:, 1] = 1
        self._bc_tables()
        self.mwave = np.array([float(self.wmod(row)) for row in model.props_table])
        bad = np.flatnonzero(~(np.isfinite(self.mwave) & (self.mwave > 0.0)))
        if bad.size:
            raise KimaValueError(f"materials[{bad[0]}]", f"wave modulus {self.mwave[bad[0]]} "
                                 "Pa is not a positive number")
        self.mats = (model.props_table, self.mwave)
        self.elems = (mesh.conn, mesh.elem_mat, self.v0, self.j0inv, self.mscale)

    def _lump(self, emass):
        m = np.zeros(self.nn)
        np.add.at(m, self.model.mesh.conn, np.repeat(emass[:, None] / 8.0, 8, axis=1))
        return m

    def element_pass(self, dt, update=True, gather=True):
        """One element pass into the per-element force buffer ``fe``.

        ``update=False``: forces of the current stress only. ``gather=True`` also sums
        them into ``fint`` (the step loop leaves that to :func:`nodal_update`).
        """
        self.cp[_el.C_DT] = dt
        self.cp[_el.C_UPD] = 1.0 if update else 0.0
        self.cp[_el.C_NW] = numba.get_num_threads()
        vel = self.v if update else np.zeros_like(self.v)
        out = _el.internal_forces((self.x, vel, self.fe), self.elems, self.mats,
                                  (self.sig, self.state, self.hg, self.edt, self.vol),
                                  self.cp, self.upd)
        if gather:
            _el.gather_forces(self.fe, (self.nptr, self.nent), self.fint)
        return out

    def _bc_tables(self):
        """Per BC the flat (node, dof) indices it sets (a later BC overrides an earlier one
        on a shared dof); constant values are set here once, callables every step."""
        owner = -np.ones(3 * self.nn, dtype=np.int64)
        flats = []
        for k, (_name, nd, df, value, fld) in enumerate(self.model.bcs):
            flat = (3 * nd[:, None] + df[None, :]).ravel()
            owner[flat] = k
            flats.append(flat)
        self._bc_live = []
        val = self.val.reshape(-1)
        for k, (_name, nd, df, value, fld) in enumerate(self.model.bcs):
            won = owner[flats[k]] == k
            idx = flats[k][won]
            if not callable(value):
                val[idx] = value
            elif idx.size:
                self._bc_live.append((nd, df, value, fld, idx, won))

    def set_bc_values(self, t_mid, dt, live=None):
        """Velocities of the time-dependent BCs at the mid-step time ``t_mid`` [s] (``live``: a
        subset of them, default all)."""
        val = self.val.reshape(-1)
        for nd, df, value, fld, idx, won in (self._bc_live if live is None else live):
            if fld:
                vv = np.asarray(value(t_mid, dt, self.x[nd]), dtype=np.float64)
                if vv.shape != (nd.size, df.size) or not np.all(np.isfinite(vv)):
                    raise KimaValueError("prescribed velocity", f"field function returned "
                                         f"shape {vv.shape} (need {(nd.size, df.size)}) or "
                                         "non-finite values")
                val[idx] = vv.reshape(-1)[won]
            else:
                vv = float(value(t_mid))
                if not math.isfinite(vv):
                    raise KimaValueError("prescribed velocity", f"value({t_mid}) = {vv}")
                val[idx] = vv


def part_mass_scale(edt, targets, safety):
    """Mass-scaling factors [-] per element for step targets by part.

    Parameters
    ----------
    edt : ndarray (ne,)
        The elements' stable steps [s] (unscaled).
    targets : sequence of (slice, float or None)
        Element ranges and their mass-scaling target step [s]; None: that part unscaled.
    safety : float
        Time-step safety factor [-]: an element of step ``edt`` is scaled by
        ``max(1, (target / (safety edt))^2)``, so its scaled step meets the target.

    >>> part_mass_scale(np.array([1e-6, 4e-6]), [(slice(None), 2e-6)], 1.0).tolist()
    [4.0, 1.0]
    """
    scale = np.ones(np.shape(edt)[0])
    for sl, target in targets:
        if target is not None:
            scale[sl] = np.maximum(1.0, (target / (safety * edt[sl])) ** 2)
    return scale


def rescale_factors(scale, edt, target, safety, cap=MASS_SCALE_MAX, rtol=RESCALE_RTOL):
    """Raise mass-scaling factors [-] in place so that each element's step meets a target again
    (one event of variable mass scaling, docs/fe.md "Variable mass scaling").

    Parameters
    ----------
    scale : ndarray (ne,)
        The elements' current density factors [-], raised in place (never lowered).
    edt : ndarray (ne,)
        The elements' current stable steps [s] at their current factors (> 0).
    target : float
        Target step [s] (``mass_scaling_dt``).
    safety : float
        Time-step safety factor [-]: the run's step is ``safety * edt``.
    cap : float
        Largest factor set here [-]; an element needing more gets the cap (if it is above its
        factor) and is reported in ``capped``.
    rtol : float
        An element is raised only if ``safety * edt < target (1 - rtol)``.

    Returns
    -------
    (raised, capped) : int arrays
        The elements whose factor was raised and those that needed more than ``cap``.

    Notes
    -----
    The new factor is ``scale (target / (safety edt))^2``: the element step goes with
    ``1 / c = sqrt(rho s / M)``, so it meets the target exactly when the bulk-viscosity damping
    ratio xi does not change; in compression xi grows with ``1 / c`` and the step comes out a
    little short, which the next event corrects. A larger mass never shortens the stable step
    (``r g(b1 + r k)`` grows with r for ``g(xi) = sqrt(1 + xi^2) - xi``), so the step already
    chosen stays stable.

    >>> s = np.array([1.0, 1.0, 4.0])
    >>> raised, capped = rescale_factors(s, np.array([1e-6, 2e-6, 0.5e-6]), 2e-6, 1.0, cap=10.0)
    >>> s.tolist(), raised.tolist(), capped.tolist()
    ([4.0, 1.0, 10.0], [0, 2], [2])
    """
    low = np.flatnonzero(safety * edt < target * (1.0 - rtol))
    if low.size == 0:
        return low, low
    want = scale[low] * (target / (safety * edt[low])) ** 2
    new = np.minimum(want, cap)
    up = new > scale[low]
    raised = low[up]
    scale[raised] = new[up]
    return raised, low[want > cap]


class _MassRescaler:
    """Variable mass scaling of a run's main part (``ExplicitSettings.mass_rescale_interval``).

    :meth:`event` (after a step's element pass and time step): :func:`rescale_factors` on the main
    part's elements, the masses of their nodes lumped again (each node the sum of its elements'
    ``rho s V0 / 8`` in element order, as at the start), and the momentum of each of those nodes
    kept on its free dofs: ``v' = v m / m'`` (a prescribed dof keeps its velocity). The velocities
    are the half-step ones, v_{n+1/2}; because the forces of the coming nodal pass do not change
    with the mass (gravity uses the physical mass, Rayleigh damping ``alpha m v`` is a momentum),
    the node's full-step momentum at t_{n+1} is kept too: ``m' v'_{n+1} = m v_{n+1}``.
    :meth:`book` (after that nodal pass) returns the kinetic energy this removed from the one
    the engine reports at t_{n+1}, exactly: per free dof ``(1/2) m v_{n+1}^2 (1 - m/m')
    = (1/2) m' (m'/m - 1) v'^2_{n+1}`` (>= 0), per prescribed dof ``-(1/2) (m' - m) v^2_{n+1}``
    (the added mass moving at the imposed velocity: energy put in). The engine books the sum as
    the ``mass_scaling`` energy on the balance's right-hand side. (The alternative, keeping v,
    would add momentum and the energy ``(1/2) (m' - m) v^2`` out of nothing.)
    """

    def __init__(self, eng, s, e1, n1):
        self.eng = eng
        self.n1 = int(n1)
        self.k = int(s.mass_rescale_interval)
        self.target, self.safety, self.cap = float(s.mass_scaling_dt), float(s.safety), float(s.mass_scale_max)
        self.e1 = int(e1)
        self.conn = eng.model.mesh.conn
        self.rho = eng.model.props_table[eng.model.mesh.elem_mat, 1]
        self.events = 0
        self.updates = 0
        self.raised = np.zeros(eng.ne, dtype=bool)
        self.capped = np.zeros(eng.ne, dtype=bool)
        self.pending = None
        self.m_phys = float(eng.m_phys.sum())
        self.max_factor = float(eng.mscale.max())
        self.added = float(eng.m.sum() / self.m_phys - 1.0)
        self.start = self._part()

    def _part(self):
        """(largest factor, added mass fraction) of the rescaled part."""
        eng, n1 = self.eng, self.n1
        return float(eng.mscale[:self.e1].max()), float(eng.m[:n1].sum() / eng.m_phys[:n1].sum() - 1.0)

    def _lump(self, nodes):
        """Lumped masses [kg] of ``nodes`` from the current factors (as :meth:`_Engine._lump`)."""
        eng = self.eng
        a, b = eng.nptr[nodes], eng.nptr[nodes + 1]
        cnt = b - a
        first = np.cumsum(cnt) - cnt
        rows = eng.nent[np.repeat(a - first, cnt) + np.arange(int(cnt.sum()))] // 8
        return np.add.reduceat(self.rho[rows] * eng.mscale[rows] * eng.v0[rows] / 8.0, first)

    def event(self):
        eng = self.eng
        raised, capped = rescale_factors(eng.mscale[:self.e1], eng.edt[:self.e1], self.target,
                                         self.safety, self.cap)
        self.capped[capped] = True
        if raised.size == 0:
            return
        self.events += 1
        self.updates += raised.size
        self.raised[raised] = True
        nodes = np.unique(self.conn[raised])
        m_old = eng.m[nodes]
        m_new = self._lump(nodes)
        eng.m[nodes] = m_new
        v = eng.v[nodes]
        free = eng.mask[nodes] == 0
        v[free] = (v * (m_old / m_new)[:, None])[free]
        eng.v[nodes] = v
        self.pending = (nodes, m_old, m_new, v, free)
        self.max_factor = float(eng.mscale.max())
        self.added = float(eng.m.sum() / self.m_phys - 1.0)

    def book(self, cn):
        """The kinetic energy [J] the last event removed at the nodal pass just made (``cn``)."""
        nodes, mo, mn, vo, free = self.pending
        self.pending = None
        dtp, dt = cn[N_DTPREV], cn[N_DT]
        vn = vo + dtp / (dtp + dt) * (self.eng.v[nodes] - vo)     # v'_{n+1}, as nodal_update's
        dm = (mn - mo)[:, None]
        w = np.where(free, (mn / mo)[:, None] * dm, -dm)
        return float(0.5 * np.sum(w * vn * vn))

    def stats(self):
        end = self._part()
        return dict(mass_rescale_events=self.events, mass_rescale_updates=self.updates,
                    mass_rescaled_elements=int(self.raised.sum()),
                    mass_rescale_capped=int(self.capped.sum()),
                    mass_rescale_factor=(self.start[0], end[0]),
                    mass_rescale_added_fraction=(self.start[1], end[1]))


def thread_cap():
    """The ``KIMA_FE_THREADS`` cap on the engine's default thread count (a large number if unset).

    Raises
    ------
    KimaValueError
        ``KIMA_FE_THREADS`` set but not an integer >= 1.
    """
    raw = os.environ.get("KIMA_FE_THREADS")
    if raw is None or raw.strip() == "":
        return 1 << 30
    try:
        cap = int(raw)
    except ValueError:
        cap = 0
    if cap < 1:
        raise KimaValueError("KIMA_FE_THREADS", f"must be an integer >= 1, got {raw!r}")
    return cap


def default_threads(n_elements):
    """Threads of a run whose ``threads`` setting is None.

    One thread below :data:`PARALLEL_MIN_ELEMENTS` elements, or when the machine is
    busy (1-minute load average above the number of cores: a parallel region then
    waits at its barrier for a descheduled thread; measured on the shared 2-core
    machine at load 10-12, two threads took 2.4x the wall time of one), else all
    of numba's threads, capped by the environment variable ``KIMA_FE_THREADS`` when it is set
    (an integer >= 1: the local Dask workers of :func:`solver.fe.sweep.connect` set it to 1; it is
    read at call time, unlike ``NUMBA_NUM_THREADS``, which numba refuses to see change once its
    threads run). The results do not depend on the choice (bit-identical displacements, stresses
    and states).
    """
    nthr = min(numba.config.NUMBA_NUM_THREADS, thread_cap())
    if n_elements < PARALLEL_MIN_ELEMENTS or nthr < 2:
        return 1
    try:
        busy = os.getloadavg()[0] > (os.cpu_count() or nthr)
    except OSError:         # pragma: no cover (no load average on this platform)
        busy = False
    return 1 if busy else nthr


def run(model, settings):
    """Run the explicit dynamics of ``model`` with ``settings`` (see :func:`_run`)."""
    settings.validate()
    nthr = settings.threads
    if nthr is None:
        nthr = default_threads(model.mesh.n_elements)
    old = numba.get_num_threads()
    numba.set_num_threads(int(nthr))
    try:
        return _run(model, settings)
    finally:
        numba.set_num_threads(old)


def _run(model, settings):
    """Run the explicit dynamics of ``model`` with ``settings``.

    Parameters
    ----------
    model : FEModel
        Mesh, materials, BCs, initial conditions and providers.
    settings : ExplicitSettings
        Time, stability, damping, mass scaling and output settings.

    Returns
    -------
    FEResult

    Raises
    ------
    KimaValueError
        Bad settings, a bad model or a run needing more than ``max_steps`` steps
        (refused before the first step).
    FEInstabilityError
        The run went unstable; the message names the step, time and element.
    """
    from . import output as _out
    settings.validate()
    eng = _Engine(model, settings)
    s = settings
    # initial forces and the element time steps of the initial state
    eng.element_pass(0.0, update=False, gather=False)
    bad = np.flatnonzero(eng.edt <= 0.0)
    if bad.size:
        raise KimaValueError("mesh", f"element {bad[0]} is inverted or has a non-finite "
                             "initial stress / wave modulus")
    dt_el = eng.edt.copy()
    mass_scaled = False
    sub = model.sub
    # mass-scaling targets by part: the whole model, or the main part and the subcycled tail
    targets = (((slice(None), s.mass_scaling_dt),) if sub is None else
               ((slice(None, sub.elem0), s.mass_scaling_dt), (slice(sub.elem0, None), sub.mass_scaling_dt)))
    if any(target is not None for _, target in targets):
        eng.mscale[:] = part_mass_scale(dt_el, targets, s.safety)
        mass_scaled = bool(np.any(eng.mscale > 1.0))
        rho = model.props_table[model.mesh.elem_mat, 1]
        eng.m[:] = eng.m_phys if not mass_scaled else eng._lump(rho * eng.mscale * eng.v0)
        eng.element_pass(0.0, update=False, gather=False)
    msf = float(eng.mscale.max())
    added = float(eng.m.sum() / eng.m_phys.sum() - 1.0)
    if s.overlap and sub is None:
        raise KimaValueError("overlap", "overlapping the element passes needs a subcycled tail "
                             "(FEModel.subcycle)")
    stepper = _Substepper(eng, model, s) if sub is not None else None
    resc = None
    if s.mass_rescale_interval:
        # the main part only: a subcycled tail (the calibrated tire) keeps its factors
        resc = (_MassRescaler(eng, s, eng.ne, eng.nn) if sub is None else
                _MassRescaler(eng, s, sub.elem0, sub.node0))
    eng.rescaler = resc
    dt = min(s.safety * float(eng.edt.min()), s.dt_max) if stepper is None else stepper.dt()
    n_est = s.t_end / dt
    if n_est > s.max_steps:
        raise KimaValueError("max_steps", f"the run needs about {n_est:.3g} steps of "
                             f"{dt:.3e} s (> max_steps = {s.max_steps}); coarsen the mesh, "
                             "shorten t_end or use mass scaling")
    eng.fext[:] = eng.fgrav
    t = 0.0
    for p in model.providers:
        p.apply(t, dt, eng.x, eng.v, eng.fext)
    hist_dt = s.history_interval or s.t_end / 200.0
    writers = _out.RunOutput(s, model.mesh) if s.output_dir is not None else None
    ke0 = float(0.5 * np.sum(eng.m[:, None] * eng.v ** 2))
    eng._ke0 = ke0
    e_floor = 1e-12 * float(np.sum(eng.v0 * eng.mwave[model.mesh.elem_mat]))
    E = dict(external_work=0.0, stress_work=0.0, hourglass=0.0, bulk_viscous=0.0,
             rayleigh=0.0, kinetic=ke0)
    if resc is not None:
        E["mass_scaling"] = 0.0
    cn = np.zeros(4)
    cn[N_ALPHA] = s.rayleigh_alpha
    hist = {}
    dtp = 0.0
    n = 0
    t_next_hist = 0.0
    t_next_field = 0.0
    dt_min = dt
    nodal = (eng.m, eng.X, eng.u, eng.x, eng.v, eng.fint, eng.fext, eng.fgrav, eng.fx_prev,
             eng.react)
    bcarr = (eng.mask, eng.val)
    forces = (eng.fe, eng.nptr, eng.nent)
    try:
        from tqdm import tqdm
        bar = tqdm(total=s.t_end, unit="s", desc=f"FE {s.name}", file=sys.stderr,
                   disable=not s.progress, bar_format="{l_bar}{bar}| {n:.3g}/{total:.3g} s "
                   "[{elapsed}<{remaining}]")
    except ImportError:     # pragma: no cover
        bar = None
    t_wall = time.perf_counter()
    last_bar = 0.0
    done = False
    try:
        while True:
            finish = t >= s.t_end - 1e-9 * dt or n >= s.max_steps
            if not finish:                  # the closing pass keeps the last values
                eng.set_bc_values(t + 0.5 * dt, dt)
            cn[N_DTPREV] = dtp
            cn[N_DT] = dt
            cn[N_ADVANCE] = 0.0 if finish else 1.0
            if stepper is None:
                ke, dw, dd = nodal_update(nodal, forces, bcarr, cn)
            else:
                ke, dw, dd = stepper.main_nodal(cn)
                ke += stepper.tail_nodal(0, t, dt / sub.factor, finish, E)
            E["kinetic"] = ke
            E["external_work"] += dw
            E["rayleigh"] += dd
            if resc is not None and resc.pending is not None:
                E["mass_scaling"] += resc.book(cn)
            if not math.isfinite(ke):
                nbad = np.flatnonzero(~np.all(np.isfinite(eng.v), axis=1))
                _stop(writers, hist, eng, n, t, _elem_of_node(model.mesh, nbad[0]
                                                               if nbad.size else 0),
                      "non-finite velocity")
            if ke > s.blowup_factor * (abs(E["external_work"]) + ke0 + e_floor) and n > 10:
                nd = int(np.argmax(eng.m * np.sum(eng.v ** 2, axis=1)))
                _stop(writers, hist, eng, n, t, _elem_of_node(model.mesh, nd),
                      f"energy blow-up: kinetic energy {ke:.3e} J > {s.blowup_factor:g} x the "
                      f"energy put in ({abs(E['external_work']) + ke0:.3e} J)")
            if t >= t_next_hist - 1e-15 * s.t_end or finish:
                row = _history_row(eng, E, t, n, dt)
                for k, val in row.items():
                    hist.setdefault(k, []).append(val)
                if writers is not None:
                    writers.history(row)
                t_next_hist += hist_dt
            if writers is not None and (finish or t >= t_next_field - 1e-12 * s.t_end):
                writers.field(t, eng)
                t_next_field = (t_next_field + s.field_interval if s.field_interval
                                else math.inf)
            if finish:
                done = True
                break
            # advance: u_{n+1} = u_n + dt v_{n+1/2} happened in nodal_update
            if stepper is not None:
                stepper.start_main_pass(dt)
                bad_t = stepper.advance_tail(t, dt, E)
                if bad_t >= 0:
                    stepper.close()
                    _stop(writers, hist, eng, n, t, bad_t, "inverted element or non-finite stress "
                          "in the subcycled partition")
            t += dt
            n += 1
            if stepper is None:
                ws, wh, wv, nb = eng.element_pass(dt, gather=False)
            else:
                ws, wh, wv, nb = stepper.main_pass(dt)
            if nb:
                e = int(np.flatnonzero(eng.edt <= 0.0)[0])
                why = ("inverted element (volume %.3e m^3)" % eng.vol[e] if eng.vol[e] <= 0.0
                       else "non-finite stress or wave speed")
                _stop(writers, hist, eng, n, t, e, why)
            E["stress_work"] += ws
            E["hourglass"] += wh
            E["bulk_viscous"] += wv
            for p in (model.providers if stepper is None else stepper.slow):
                p.apply(t, dt, eng.x, eng.v, eng.fext)
            dtp = dt
            dt = min(s.safety * float(eng.edt.min()), s.dt_max) if stepper is None else stepper.dt()
            dt_min = min(dt_min, dt)
            rest = s.t_end - t
            if rest < 1.5 * dt:             # land on t_end without a sliver step
                dt = rest if rest <= dt else 0.5 * rest
            elif resc is not None and n % resc.k == 0 and n < s.max_steps:
                # after the step is chosen: a larger mass only lengthens the stable step; the
                # next nodal pass (never the closing one) books the kinetic energy removed
                resc.event()
            if bar is not None and t - last_bar > 0.01 * s.t_end:
                bar.update(t - last_bar)
                last_bar = t
    finally:
        if stepper is not None:
            stepper.close()
        if bar is not None:
            bar.update(max(0.0, min(t, s.t_end) - last_bar))
            bar.close()
        if writers is not None and not done:
            writers.close()
    wall = time.perf_counter() - t_wall
    files = writers.finish(eng) if writers is not None else {}
    hist_arr = {k: np.asarray(v) for k, v in hist.items()}
    energies = _energies(eng, E)
    rstats = {}
    if resc is not None:
        mass_scaled = bool(np.any(eng.mscale > 1.0))
        msf = resc.max_factor
        added = resc.added
        rstats = resc.stats()
    return FEResult(history=hist_arr, energies=energies, u=eng.u.copy(), v=eng.v.copy(),
                    sig=eng.sig.copy(), state=eng.state.copy(), n_steps=n, t=t, dt_min=dt_min,
                    dt_last=dtp, mass_scaled=mass_scaled, mass_scale_factor=msf,
                    added_mass_fraction=added, files=files, wall_s=wall,
                    element_steps_per_s=n * eng.ne / wall if wall > 0 else 0.0,
                    hourglass_work=eng.hg[:, _el.HG_WORK].copy(),
                    substeps=stepper.substeps if stepper is not None else 0, **rstats)


def _elem_of_node(mesh, node):
    hit = np.flatnonzero(np.any(mesh.conn == int(node), axis=1))
    return int(hit[0]) if hit.size else -1


def _stop(writers, hist, eng, n, t, elem, why):
    if writers is not None:
        try:
            writers.field(t, eng)
        finally:
            writers.close()
    raise FEInstabilityError(step=n, time=t, element=elem, reason=why,
                             history={k: np.asarray(v) for k, v in hist.items()})


def _energies(eng, E):
    # not np.dot: above ~10^4 entries OpenBLAS wakes its threads, which costs ~10 ms per
    # call on a loaded 2-core machine (measured), i.e. seconds per run
    plastic = float(np.sum(eng.state[:, 0] * eng.v0))
    internal = E["stress_work"] + E["hourglass"]
    viscous = E["bulk_viscous"] + E["rayleigh"]
    out = dict(external_work=E["external_work"], internal=internal, plastic=plastic,
               elastic=E["stress_work"] - plastic, hourglass=E["hourglass"],
               kinetic=E["kinetic"], viscous=viscous, bulk_viscous=E["bulk_viscous"],
               rayleigh=E["rayleigh"])
    ke0 = eng._ke0 if hasattr(eng, "_ke0") else 0.0
    for p in eng.model.providers:
        for k, v in p.energy().items():
            out[k] = float(v)
    lhs = E["external_work"] + ke0
    rhs = internal + E["kinetic"] + viscous
    if "mass_scaling" in E:             # variable mass scaling on (_MassRescaler)
        out["mass_scaling"] = E["mass_scaling"]
        rhs += E["mass_scaling"]
    scale = max(abs(lhs), abs(rhs), 1e-300)
    out["balance_error"] = abs(lhs - rhs) / scale
    return out


def _history_row(eng, E, t, n, dt):
    en = _energies(eng, E)
    row = {"time_s": t, "step": float(n), "dt_s": dt}
    for k in ("external_work", "internal", "plastic", "elastic", "hourglass", "kinetic",
              "viscous"):
        row[f"{k}_J"] = en[k]
    row["balance_error"] = en["balance_error"]
    if "mass_scaling" in en:
        resc = eng.rescaler
        row["mass_scaling_J"] = en["mass_scaling"]
        row["mass_scale_max"] = resc.max_factor
        row["added_mass_fraction"] = resc.added
        sub = eng.model.sub
        if sub is not None:         # which part sets the step: the main part's bound, factor x the tail's
            row["dt_main_bound_s"] = eng.s.safety * float(eng.edt[:sub.elem0].min())
            row["dt_tail_bound_s"] = sub.factor * eng.s.safety * float(eng.edt[sub.elem0:].min())
    for name, nd, df, value, fld in eng.model.bcs:
        if name:
            r = eng.react[nd].sum(axis=0)
            for i in df:
                row[f"{name}_RF_{'xyz'[i]}_N"] = float(r[i])
    for name, nd in eng.model.probes:
        um = eng.u[nd].mean(axis=0)
        for i in range(3):
            row[f"{name}_u_{'xyz'[i]}_m"] = float(um[i])
    for p in eng.model.providers:
        for k, v in p.history().items():
            a = np.atleast_1d(np.asarray(v, dtype=np.float64))
            row[k] = float(a[-1]) if a.size else math.nan
        for k, v in p.energy().items():
            row[k if k.endswith("_J") else f"{k}_J"] = float(v)
    return row
