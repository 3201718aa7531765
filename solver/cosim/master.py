"""Fixed-step co-simulation master over one or many tire instances.

Coupling scheme (documented in ``docs/cosim.md``)
-------------------------------------------------
The mechanical model has positions ``q`` and generalised velocities ``u``
(mass matrix ``M``).  Wheel ``i`` sees the FMU inputs

    x_i, z_i(q),  v_i = G_i u + c_i(t)      with v = (vx, vy, vz, omega)

and returns the wrench w_i = (Fx, Fy, Fz, My) (plus Mz), whose generalised
force is ``G_i^T w_i`` (power-consistent: w . v = Q . u).  A tire FMU samples
its inputs at the step start and advances its positions with the velocities
over the step, so its outputs belong to ``t_{n+1}`` and to the positions
``q_n + h qdot(q_n, u_n)``.

``coupling="gauss-seidel"`` (default, tire first): step the tires with
(q_n, u_n) -> w_{n+1}; then

    q_{n+1} = q_n + h qdot(q_n, u_n)                 (exactly what the FMU assumed)
    (M - h K) (u_{n+1} - u_n) = h [Q_ext(t_{n+1}, q_{n+1}, u_n) + sum G_i^T w_{n+1}]

— symplectic Euler in the positions (forces at the new positions, no numerical
damping of the vertical oscillation) and a linearly implicit (Rosenbrock-W)
velocity update.  ``K = sum G_i^T J_i G_i`` uses the tire Jacobian
J_i = d w_i / d v_i by finite differences on the rolled-back FMU
(``fmi2GetFMUstate``/``fmi2SetFMUstate``) every ``jacobian_interval`` steps.
It is needed because the slip response of the spin axis is stiff (time
constant I_y / (dMy/domega) ~ 40 us for the seed's tire, far below 1 ms); the
steady state does not depend on K (K multiplies u_{n+1} - u_n), only the
transient of the stiff modes does.

``coupling="jacobi"``: every unit steps in parallel from the values at t_n
(what libcosim's fixed-step algorithm does): the velocity update uses
w_n and Q_ext(t_n, q_n, u_n).  Used to compare with the SSP run.

``substeps=k`` steps each tire k times per macro step (h/k each, positions
advanced, velocities held) and uses the mean of the k wrenches: the impulse
over the macro step by a k-point rule instead of the end value.

The update is written once (:mod:`solver.cosim.coupling`): the generic loop steps
through its :class:`~solver.cosim.coupling.Coupler`.  A model with ``fast_model()``
(the excavator) runs Gauss-Seidel without sub-steps through its compiled kernel
(:mod:`solver.cosim.fast`), which calls the same coupling kernels from numba: one
numba call per macro step, and with ``timing=False`` and tires that are instances
of one FMU the FMU's C functions called from numba.
"""

import math
import time
from dataclasses import dataclass

import numpy as np

from ..errors import KimaValueError
from ..model import check_finite
from .backends import OUTPUTS
from .base import Mechanics
from .coupling import Coupler, record_row
from .energy import EnergyAudit, energy_summary

__all__ = ["MasterConfig", "Mechanics", "Result", "run", "step_size_study"]

_W = [OUTPUTS.index(n) for n in ("Fx", "Fy", "Fz", "My")]
#: Finite-difference Jacobian probes: relative step of the perturbed velocity input, and its
#: floor for small velocities (0.1 m/s for vx, vy, vz; 0.2 rad/s for omega): large enough to
#: stay above the tires' round-off, small against the slip scales (docs/cosim.md)
FD_REL_STEP = 1e-4
FD_FLOOR_VELOCITY = 0.1
FD_FLOOR_SPIN = 0.2
_VIN = ("vx", "vy", "vz", "omega")


@dataclass(frozen=True)
class MasterConfig:
    """Options of the co-simulation master.

    Parameters
    ----------
    macro_step : float
        Communication step h [s].
    coupling : str
        ``"gauss-seidel"`` (tire first, default) or ``"jacobi"``.
    substeps : int
        Tire steps per macro step (>= 1).
    jacobian : str
        ``"diagonal"`` (dFx/dvx, dFy/dvy, dFz/dvz, dMy/domega), ``"full"`` (4x4
        per tire), ``"fixed"`` (``fixed_jacobian``) or ``"none"`` (explicit).
    jacobian_interval : int
        Macro steps between two finite-difference Jacobians.
    jacobian_decay : float
        Envelope factor in (0, 1]: a new diagonal entry is max(|J_new|, decay |J_old|),
        so one odd estimate at a kink never removes the stabilisation.
    fixed_jacobian : tuple, optional
        Per-tire diagonal (dFx/dvx, dFy/dvy, dFz/dvz, dMy/domega) [N s/m, N m s]
        for ``jacobian="fixed"``; one 4-tuple used for every tire, or one per tire.
    record_every : int
        Record one row every this many macro steps.
    progress : bool
        Show a tqdm progress bar.
    timing : bool
        Measure the wall time per tire instance.
    compiled : bool
        Use the mechanical model's compiled kernel (:mod:`solver.cosim.fast`) when it has one
        and the run allows it (Gauss-Seidel, one sub-step); same results to round-off.
    """

    macro_step: float = 1e-3
    coupling: str = "gauss-seidel"
    substeps: int = 1
    jacobian: str = "diagonal"
    jacobian_interval: int = 20
    jacobian_decay: float = 0.9
    fixed_jacobian: tuple = None
    record_every: int = 1
    progress: bool = False
    timing: bool = True
    compiled: bool = True

    def __post_init__(self):
        h = check_finite("macro_step", self.macro_step)
        if not 0.0 < h <= 0.1:
            raise KimaValueError("macro_step", f"must be in (0, 0.1] s, got {h}")
        if self.coupling not in ("gauss-seidel", "jacobi"):
            raise KimaValueError("coupling", f"must be 'gauss-seidel' or 'jacobi', got {self.coupling!r}")
        if self.jacobian not in ("diagonal", "full", "fixed", "none"):
            raise KimaValueError("jacobian", f"must be diagonal|full|fixed|none, got {self.jacobian!r}")
        if self.jacobian == "fixed" and self.fixed_jacobian is None:
            raise KimaValueError("fixed_jacobian", "needed for jacobian='fixed'")
        for name in ("substeps", "jacobian_interval", "record_every"):
            v = getattr(self, name)
            if isinstance(v, bool) or int(v) != v or int(v) < 1:
                raise KimaValueError(name, f"must be an integer >= 1, got {v!r}")
        d = check_finite("jacobian_decay", self.jacobian_decay)
        if not 0.0 < d <= 1.0:
            raise KimaValueError("jacobian_decay", f"must be in (0, 1], got {d}")

    def replace(self, **kw):
        """Copy with changes."""
        import dataclasses

        return dataclasses.replace(self, **kw)


class Result:
    """Recorded time histories of one run.

    Attributes
    ----------
    t : ndarray
        Time [s] of each row (the end of the recorded macro step).
    data : dict
        Channel name -> ndarray: ``<wheel>.<input|output>`` for every tire and
        the mechanical model's channels.
    wall : float
        Wall time of the loop [s].
    tire_time : dict
        Wheel name -> wall time inside its backend calls [s] (with ``timing=False`` only the
        finite-difference probes are timed).
    meta : dict
        Config and model description.
    """

    def __init__(self, t, data, wall, tire_time, meta):
        self.t, self.data, self.wall, self.tire_time, self.meta = t, data, wall, tire_time, meta

    def __getitem__(self, name):
        return self.data[name]

    @property
    def t_end(self):
        """Simulated time [s]."""
        return float(self.t[-1]) if len(self.t) else 0.0

    @property
    def real_time_factor(self):
        """Simulated time / wall time (> 1: faster than real time)."""
        return self.t_end / self.wall if self.wall > 0 else math.inf

    def window(self, t0, t1=None):
        """Boolean mask of the rows with t0 <= t <= t1."""
        t1 = self.t_end if t1 is None else t1
        return (self.t >= t0 - 1e-12) & (self.t <= t1 + 1e-12)

    def mean(self, name, t0, t1=None):
        """Mean of a channel over [t0, t1]."""
        return float(np.mean(self.data[name][self.window(t0, t1)]))

    def columns(self):
        """Channel names in recording order."""
        return list(self.data)

    def to_csv(self, path, extra=None):
        """Write ``time`` and every channel as CSV (``extra``: constant columns first)."""
        cols = ["time"] + self.columns()
        arr = np.column_stack([self.t] + [self.data[c] for c in self.columns()])
        with open(path, "w") as fh:
            pre = list(extra) if extra else []
            fh.write(",".join([k for k, _ in pre] + cols) + "\n")
            prefix = "".join(f"{v}," for _, v in pre)
            for row in arr:
                fh.write(prefix + ",".join(f"{v:.10g}" for v in row) + "\n")


def _fd_probe(step_one, tire, t, ui, cols):
    """Perturbed steps of one tire from its current state (rolled back after each).

    Returns ``[(j, eps, wrench)]`` for each perturbed velocity input j of
    (vx, vy, vz, omega); the caller differences them against the real step.
    """
    probes = []
    state = tire.get_state()
    try:
        for j in cols:
            ref = FD_FLOOR_SPIN if j == 3 else FD_FLOOR_VELOCITY      # rad/s, m/s
            eps = FD_REL_STEP * max(abs(ui[2 + j]), ref)
            up = ui.copy()
            up[2 + j] += eps
            probes.append((j, eps, step_one(tire, t, up)[_W].copy()))
            tire.set_state(state)
    finally:
        tire.free_state(state)
    return probes


def _update_jacobians(Jd, probes, Y, jac_mode, decay):
    """New tire Jacobians from finite-difference probes (in place in ``Jd`` (nw, 4, 4)).

    Column j of J_i is (w_probe - w) / eps ("full") or only its diagonal entry
    ("diagonal"); a diagonal entry is kept <= 0 and at least ``decay`` times the
    old one in magnitude (envelope, see :class:`MasterConfig`).
    """
    for i, pr in enumerate(probes):
        if not pr:
            continue
        Jn = np.zeros((4, 4))
        base = Y[i, _W]
        for j, eps, wp in pr:
            if jac_mode == "full":
                Jn[:, j] = (wp - base) / eps
            else:
                Jn[j, j] = (wp[j] - base[j]) / eps
        dn = np.minimum(np.diag(Jn), 0.0)
        Jn[np.diag_indices(4)] = np.minimum(dn, decay * np.diag(Jd[i]))
        Jd[i] = Jn


def _record_names(mech):
    """Recorded channel names: per wheel its inputs and outputs, then the DOFs and channels."""
    names = []
    for w in mech.wheel_names:
        names += [f"{w}.{v}" for v in ("x", "z", "vx", "vy", "vz", "omega")]
        names += [f"{w}.{o}" for o in OUTPUTS]
    return names + [f"dof.{d}" for d in mech.dof_names] + list(mech.channel_names)


def _run_compiled(mech, fm, tires, nsteps, h, cfg, Jd, progress_desc):
    """The loop of :func:`run` with the model's compiled kernel (see :mod:`solver.cosim.fast`).

    Only for models without locked DOFs; returns ``(t, data, wall, tire_time, energy)``.
    """
    nw = len(mech.wheel_names)
    q, u, x = mech.initial()
    S = np.concatenate([np.asarray(q, float), np.asarray(u, float), np.asarray(x, float), np.zeros(4)])
    nqux = S.size - 4                     # the last 4: energy-audit accumulators (solver.cosim.energy)
    u0 = np.asarray(u, float).copy()
    U = np.zeros((nw, 6))
    Y = np.zeros((nw, len(OUTPUTS)))
    names = _record_names(mech)
    nrec = nsteps // cfg.record_every
    rec = np.zeros((nrec, len(names)))
    ctl = np.array([0, cfg.record_every, 0, -1], dtype=np.int64)
    fm.inputs(0.0, S, fm.P, U)
    steppers = [tire.stepper(U[i], Y[i], h) for i, tire in enumerate(tires)]
    jac_mode = cfg.jacobian
    probing = jac_mode in ("diagonal", "full")
    cols = None
    if probing:
        G = mech.wheel_kinematics(0.0, np.asarray(q, float))[0]
        cols = [[j for j in range(4) if np.any(G[i, j] != 0.0)] for i in range(nw)]

    def step_one(tire, t, ui):
        return tire.step(t, ui, h)

    tire_time = np.zeros(nw)
    timing = cfg.timing
    perf = time.perf_counter
    advance, P = fm.advance, fm.P
    interval = cfg.jacobian_interval
    bar = None
    if cfg.progress:
        from tqdm import tqdm

        bar = tqdm(total=nsteps, desc=progress_desc, unit="step", mininterval=0.5, leave=False)
    pairs = list(enumerate(steppers))
    rec_every = cfg.record_every
    loop, fmi = None, None
    handles = [getattr(tire, "fmi_handles", lambda: None)() for tire in tires]
    if not timing and all(hd is not None for hd in handles) \
            and len({(hd["library"], hd["vin"].tobytes(), hd["vout"].tobytes()) for hd in handles}) == 1:
        from .fast import fmi_loop, fmi_record   # every tire an instance of one FMU: its C functions from numba

        loop = fmi_loop(handles[0]["library"], advance)
        fmi = fmi_record(handles, OUTPUTS.index("Mz") + 1)   # the wrench between recorded steps
    wall0 = perf()
    k = 0
    while k < nsteps:
        t = k * h
        probes = None
        if probing and k % interval == 0:
            probes = []
            for i, tire in enumerate(tires):
                t0 = perf()
                probes.append(_fd_probe(step_one, tire, t, U[i].copy(), cols[i]) if cols[i] else [])
                tire_time[i] += perf() - t0
        if loop is not None and probes is None:
            k_next = nsteps
            if probing:
                k_next = min(k_next, (k // interval + 1) * interval)
            if bar is not None:
                k_next = min(k_next, (k // 1000 + 1) * 1000)
            k_done = loop(k, k_next, h, S, P, U, Y, Jd, rec, ctl, fmi)
            if ctl[2] == 3:
                i = int(ctl[3])
                raise KimaValueError(f"{tires[i].name}.doStep", f"FMU step failed at t={k_done * h:.6f} s "
                                                                f"with inputs {U[i].tolist()}")
            k = k_done
        else:
            full = probes is not None or (k + 1) % rec_every == 0
            if timing:
                for i, f in pairs:
                    t0 = perf()
                    f(t, full)
                    tire_time[i] += perf() - t0
            else:
                for f in steppers:
                    f(t, full)
            if probes is not None:
                _update_jacobians(Jd, probes, Y, jac_mode, cfg.jacobian_decay)
            advance(k, h, S, P, U, Y, Jd, rec, ctl)
            k += 1
        if ctl[2]:
            why = "left the model's small-angle range" if ctl[2] == 2 else "diverged"
            raise KimaValueError("state", f"the co-simulation {why} at t={k * h:.4f} s "
                                          f"(try a smaller macro_step or a Jacobian refreshed more often)")
        if bar is not None and k - bar.n >= 1000:
            bar.update(k - bar.n)
    wall = perf() - wall0
    if bar is not None:
        bar.update(nsteps - bar.n)
        bar.close()
    irec = int(ctl[0])
    trec = (np.arange(1, irec + 1) * cfg.record_every - 1) * h + h   # t_k + h, as the generic loop
    data = {nm: rec[:irec, j].copy() for j, nm in enumerate(names)}
    M = np.asarray(mech.M, float)
    nq = fm.nq
    u1 = S[nq:nq + u0.size]
    energy = energy_summary(S[nqux:], 0.5 * float(u1 @ M @ u1) - 0.5 * float(u0 @ M @ u0), Y, mech.wheel_names)
    return trec, data, wall, tire_time, energy


def run(mech, tires, t_end, config=None, progress_desc="cosim", reset=True):
    """Run the mechanical model ``mech`` coupled to ``tires`` until ``t_end``.

    Parameters
    ----------
    mech : Mechanics
        Mechanical model (rig, test, vehicle).
    tires : sequence
        One tire backend per entry of ``mech.wheel_names`` (reset before the run).
    t_end : float
        End time [s].
    config : MasterConfig, optional
    progress_desc : str
        Label of the progress bar.
    reset : bool
        Reset every tire to its initial state first (deterministic runs).

    Returns
    -------
    Result
    """
    cfg = config or MasterConfig()
    t_end = check_finite("t_end", t_end)
    nw = len(mech.wheel_names)
    if len(tires) != nw:
        raise KimaValueError("tires", f"{len(tires)} tire backends for {nw} wheels")
    h = float(cfg.macro_step)
    nsteps = int(round(t_end / h))
    if nsteps < 1:
        raise KimaValueError("t_end", f"shorter than one macro step ({t_end} s < {h} s)")
    if reset:
        for tire in tires:
            tire.reset()
    nsub = int(cfg.substeps)
    Jd = _initial_jacobians(cfg, nw)
    fm = mech.fast_model() if (cfg.compiled and hasattr(mech, "fast_model") and nsub == 1
                               and cfg.coupling == "gauss-seidel") else None
    if fm is not None:
        trec, data, wall, tire_time, energy = _run_compiled(mech, fm, tires, nsteps, h, cfg, Jd, progress_desc)
    else:
        trec, data, wall, tire_time, energy = _run_generic(mech, tires, nsteps, h, cfg, Jd, progress_desc)
    meta = {"macro_step": h, "coupling": cfg.coupling, "substeps": nsub, "jacobian": cfg.jacobian,
            "jacobian_interval": cfg.jacobian_interval, "steps": nsteps, "compiled": fm is not None,
            "timing": bool(cfg.timing), "energy": energy,
            "final_jacobian": {w: np.diag(Jd[i]).tolist() for i, w in enumerate(mech.wheel_names)}}
    return Result(trec, data, wall, dict(zip(mech.wheel_names, tire_time.tolist())), meta)


def _initial_jacobians(cfg, nw):
    """(nw, 4, 4) tire Jacobians at the start: zero, or the diagonal of ``cfg.fixed_jacobian``."""
    Jd = np.zeros((nw, 4, 4))
    if cfg.jacobian == "fixed":
        fj = np.atleast_2d(np.asarray(cfg.fixed_jacobian, dtype=float))
        if fj.shape == (1, 4):
            fj = np.repeat(fj, nw, axis=0)
        if fj.shape != (nw, 4):
            raise KimaValueError("fixed_jacobian", f"needs 4 values or {nw} rows of 4, got shape {fj.shape}")
        for i in range(nw):
            Jd[i] = np.diag(np.minimum(fj[i], 0.0))
    return Jd


def _record_row(row, U, Y, u, channels, h):
    """One recorded row: the coupling's head (:func:`solver.cosim.coupling.record_row`), then the channels."""
    j = record_row(row, U, Y, u, h)
    if len(channels):
        row[j:j + len(channels)] = channels


def _run_generic(mech, tires, nsteps, h, cfg, Jd, progress_desc):
    """The Python loop of :func:`run` (any model, coupling, sub-steps); returns ``(t, data, wall, tire_time, energy)``.

    Per macro step: wheel inputs from (q, u), finite-difference probes when due, the tire
    steps, then the coupling update of :class:`solver.cosim.coupling.Coupler`.
    """
    nw, n = len(mech.wheel_names), len(mech.dof_names)
    q, u, x = mech.initial()
    q, u, x = np.array(q, float), np.array(u, float), np.array(x, float)
    nsub = int(cfg.substeps)
    hs = h / nsub
    jac_mode = cfg.jacobian
    tire_time = np.zeros(nw)
    timing = cfg.timing
    perf = time.perf_counter

    def step_one(tire, t, ui):
        if nsub == 1:
            return tire.step(t, ui, h)
        acc = np.zeros(5)
        ui = ui.copy()
        for k in range(nsub):
            yk = tire.step(t + k * hs, ui, hs)
            acc += yk[:5]
            ui[0] += hs * ui[2]
            ui[1] += hs * ui[4]
        yk = yk.copy()
        yk[:5] = acc / nsub
        return yk

    def tires_step(t, U):
        Y = np.empty((nw, len(OUTPUTS)))
        for i, tire in enumerate(tires):
            t0 = perf() if timing else 0.0
            Y[i] = step_one(tire, t, U[i])
            if timing:
                tire_time[i] += perf() - t0
        return Y

    # recording buffers
    nrec = nsteps // cfg.record_every
    names = _record_names(mech)
    rec = np.zeros((nrec, len(names)))
    trec = np.zeros(nrec)
    U = np.zeros((nw, 6))
    Y_prev = np.zeros((nw, len(OUTPUTS)))
    coupler = Coupler(mech, h, Jd, use_jacobian=jac_mode != "none")
    bar = None
    if cfg.progress:
        from tqdm import tqdm

        bar = tqdm(total=nsteps, desc=progress_desc, unit="step", mininterval=0.5, leave=False)
    irec = 0
    wall0 = perf()
    G_cols = None
    G2, G2_of = None, None
    rec_every = cfg.record_every
    nch = len(mech.channel_names)
    gauss = cfg.coupling == "gauss-seidel"
    audit = EnergyAudit(mech, h, u)
    for k in range(nsteps):
        t = k * h
        G, c, z = mech.wheel_kinematics(t, q)
        lock = mech.locked(t)
        if G is not G2_of:
            G2, G2_of = G.reshape(nw * 4, n), G
        V = (G2 @ u).reshape(nw, 4) + c
        U[:, 0] = x
        U[:, 1] = z
        U[:, 2:] = V
        probes = None
        if jac_mode in ("diagonal", "full") and k % cfg.jacobian_interval == 0:
            if G_cols is None or G_cols[0] is not G or G_cols[1] is not lock:
                free = np.ones(n, bool) if lock is None else ~np.asarray(lock)
                G_cols = (G, lock, [[j for j in range(4) if np.any(G[i, j, free] != 0.0)] for i in range(nw)])
            probes = []
            for i, tire in enumerate(tires):
                t0 = perf() if timing else 0.0
                probes.append(_fd_probe(step_one, tire, t, U[i], G_cols[2][i]) if G_cols[2][i] else [])
                if timing:
                    tire_time[i] += perf() - t0
        Y = tires_step(t, U)
        if probes is not None:
            _update_jacobians(Jd, probes, Y, jac_mode, cfg.jacobian_decay)
            coupler.jacobians_changed()
        # the coupling update (solver.cosim.coupling): Gauss-Seidel uses this step's outputs,
        # Jacobi the previous step's
        Q, q_new = coupler.assemble(t, q, u, Y if gauss else Y_prev, G2, gauss)
        coupler.factor(G, lock)
        u_new = coupler.advance(u, Q)
        audit.step(t, q, u, u_new, Q, Y if gauss else Y_prev, G2, V, c, lock, Y_tire=Y)
        u = u_new
        q = q_new
        x = x + h * V[:, 0]
        Y_prev = Y
        if k % 64 == 0:
            why = "diverged" if not math.isfinite(float(u @ u)) else mech.state_error(q, u)
            if why:
                raise KimaValueError("state", f"the co-simulation {why} at t={t + h:.4f} s "
                                              f"(try a smaller macro_step or a Jacobian refreshed more often)")
        if (k + 1) % rec_every == 0 and irec < nrec:
            _record_row(rec[irec], U, Y, u, mech.channels(t + h, q, u, Y) if nch else (), h)
            trec[irec] = t + h
            irec += 1
        if bar is not None and (k + 1) % 1000 == 0:
            bar.update(1000)
    wall = perf() - wall0
    if bar is not None:
        bar.update(nsteps - bar.n)
        bar.close()
    data = {nm: rec[:irec, j] for j, nm in enumerate(names)}
    return trec[:irec], data, wall, tire_time, audit.summary(u)


def step_size_study(run_fn, steps=(1e-3, 5e-4, 2.5e-4), quantities=()):
    """Run ``run_fn(h)`` at several macro steps and tabulate steady quantities.

    Parameters
    ----------
    run_fn : callable
        ``run_fn(h) -> dict`` of steady values for macro step ``h`` [s].
    steps : sequence of float
        Macro steps [s], coarsest first.
    quantities : sequence of str
        Keys of the dict to compare (default: all).

    Returns
    -------
    list of dict
        One row per step: ``h`` and each quantity, plus ``rel_change_<q>``
        relative to the previous (coarser) step.
    """
    rows, prev = [], None
    for hh in steps:
        vals = run_fn(hh)
        keys = quantities or sorted(vals)
        row = {"h": hh}
        for q in keys:
            row[q] = vals[q]
            if prev is not None:
                ref = abs(prev[q]) if abs(prev[q]) > 1e-12 else 1.0
                row[f"rel_change_{q}"] = abs(vals[q] - prev[q]) / ref
        rows.append(row)
        prev = row
    return rows
