"""Modal view of a co-simulation: the linearised vehicle-tire-soil system at an operating point.

docs/cosim.md "Modal view".  The run is taken to the operating time ``t_op``.  There the
co-simulation's one-macro-step map (tire steps from their saved states, then the master's
Gauss-Seidel update with the tire Jacobians it would use there) is linearised by central
differences in its state s = [q, u, (delta, slip_x, beta) per tire]: s_{n+1} ~ Phi s_n.  The
eigenvalues mu of Phi give lambda = ln(mu) / h: frequency |Im lambda| / 2 pi [Hz], damping
ratio -Re lambda / |lambda| (< 0: a growing mode), and the mode shape as the velocity part of
the eigenvector (by DOF name; its share of the mode's kinetic energy).  The view includes the
coupling scheme and the tires' carcass and transient-slip dynamics; it averages the soil's
loading and unloading branches (central differences through the kink of the rut memory) and
keeps the rut memory at its operating state.  Needs the direct tire backend (the FMU's
state is opaque bytes).
"""

import math

import numpy as np

from ..contract import CHANNELS
from ..errors import KimaValueError
from .master import MasterConfig, run

__all__ = ["Mode", "linearise", "continuous_eigen", "modes", "modal_analysis", "format_modes"]

#: Relative step of the central differences on the state (floor 1e-2 of the value's unit)
DS_REL = 1e-6


class Mode:
    """One eigenvalue of the linearised system with its mode shape.

    Attributes
    ----------
    eigenvalue : complex
        [1/s].
    frequency : float
        Damped frequency |Im lambda| / (2 pi) [Hz].
    damping_ratio : float
        -Re lambda / |lambda| [-] (1: real, decaying; < 0: unstable).
    shape : dict
        DOF name -> complex velocity amplitude (largest |.| = 1).
    energy : dict or None
        DOF name -> share of the mode's kinetic energy [-] (when the mass matrix was given).
    """

    def __init__(self, eigenvalue, shape):
        self.eigenvalue = complex(eigenvalue)
        mag = abs(self.eigenvalue)
        self.frequency = abs(self.eigenvalue.imag) / (2.0 * math.pi)
        self.damping_ratio = -self.eigenvalue.real / mag if mag > 0.0 else 0.0
        self.shape = shape
        self.energy = None

    def dominant(self, k=3):
        """The ``k`` DOF names with the largest kinetic-energy share (else mode-shape magnitude)."""
        key = (lambda n: -self.energy[n]) if self.energy else (lambda n: -abs(self.shape[n]))
        return sorted(self.shape, key=key)[:k]


#: Dynamic entries of a direct tire's state (solver.kima.kernels): carcass deflection, transient
#: longitudinal slip, transient lateral slip state
TIRE_STATES = ("delta", "slip_x", "beta")


def _tire_slots():
    from ..kima import kernels as K

    return (K.S_DELTA, K.S_SLIPX, K.S_BETA)


def linearise(mech, tires, t, q, u, x, config, Jd):
    """Jacobian of the co-simulation's one-macro-step map at (t, q, u, tire states).

    The map is the master's Gauss-Seidel step (:class:`solver.cosim.coupling.Coupler`): tire
    step with the inputs of (q, u), then the linearly implicit update with the tire Jacobians
    ``Jd``; its state is [q, u, (delta, slip_x, beta) per tire].  The tires are rolled back to
    their operating state after every evaluation.

    Parameters
    ----------
    mech : Mechanics
    tires : sequence
        :class:`~solver.cosim.backends.DirectTire` backends at the operating point.
    t : float
        Operating time [s].
    q, u : ndarray
        Positions and velocities.
    x : ndarray
        (nw,) tire travel inputs [m].
    config : MasterConfig
        Macro step and coupling (Gauss-Seidel only).
    Jd : ndarray
        (nw, 4, 4) tire Jacobians of the update.

    Returns
    -------
    Phi : ndarray
        (ns, ns) Jacobian of the step map, ns = nq + n + 3 nw.
    """
    from .coupling import Coupler

    if config.coupling != "gauss-seidel" or config.substeps != 1:
        raise KimaValueError("coupling", "the modal view linearises the Gauss-Seidel step without sub-steps")
    for tire in tires:
        if not hasattr(tire, "model"):
            raise KimaValueError("backend", f"{tire.name}: the modal view needs the direct backend "
                                            "(the FMU state is opaque)")
    q = np.asarray(q, float)
    u = np.asarray(u, float)
    h = float(config.macro_step)
    nw, nq, n = len(mech.wheel_names), q.size, u.size
    slots = _tire_slots()
    base = [tire.get_state() for tire in tires]
    coupler = Coupler(mech, h, Jd, use_jacobian=config.jacobian != "none")

    def phi(s):
        qq, uu = s[:nq], s[nq:nq + n]
        G, c, z = mech.wheel_kinematics(t, qq)
        G2 = G.reshape(nw * 4, n)
        V = (G2 @ uu).reshape(nw, 4) + c
        Y = np.empty((nw, len(CHANNELS)))
        out = np.empty_like(s)
        for i, tire in enumerate(tires):
            st = base[i].copy()
            for k, j in enumerate(slots):
                st[j] = s[nq + n + 3 * i + k]
            tire.set_state(st)
            Y[i] = tire.step(t, np.array([x[i], z[i], *V[i]]), h)[:len(CHANNELS)]
            after = tire.get_state()
            for k, j in enumerate(slots):
                out[nq + n + 3 * i + k] = after[j]
            tire.set_state(base[i])
        Q, q_new = coupler.assemble(t, qq, uu, Y, G2, True)
        coupler.factor(G, mech.locked(t))
        out[:nq] = q_new
        out[nq:nq + n] = coupler.advance(uu, Q)
        return out

    s0 = np.concatenate([q, u] + [b[list(slots)] for b in base])
    Phi = np.zeros((s0.size, s0.size))
    for j in range(s0.size):
        eps = DS_REL * max(abs(s0[j]), 1e-2)
        sp, sm = s0.copy(), s0.copy()
        sp[j] += eps
        sm[j] -= eps
        Phi[:, j] = (phi(sp) - phi(sm)) / (2.0 * eps)
    mech.wheel_kinematics(t, q)        # leave the model's cached kinematics at the operating point
    return Phi


def continuous_eigen(Phi, h):
    """Eigenvalues lambda = ln(mu) / h [1/s] and eigenvectors of the step map ``Phi``."""
    mu, vec = np.linalg.eig(Phi)
    with np.errstate(divide="ignore", invalid="ignore"):
        lam = np.log(mu.astype(complex)) / h
    return lam, vec


def modes(A, nq, dof_names, M=None, tol=1e-6, eigen=None):
    """Eigen-analysis of A: one :class:`Mode` per real eigenvalue and per complex pair, slowest first.

    ``eigen`` = (lambda, vectors) given instead of A (e.g. from :func:`continuous_eigen`).

    Eigenvalues with |lambda| < ``tol`` [1/s] (rigid-body positions such as the travel X) are left out.
    With the mass matrix ``M`` each mode also carries ``energy``: DOF name -> its share of the mode's
    kinetic energy M_jj |v_j|^2 / sum (comparable across translations, rotations and wheel spins).

    Examples
    --------
    >>> A = np.array([[0.0, 1.0], [-(2 * np.pi) ** 2, -0.4 * np.pi]])   # 1 Hz, zeta 0.1
    >>> m = modes(A, 1, ["v"])[0]
    >>> round(float(m.frequency / np.sqrt(1 - 0.1 ** 2)), 6), round(float(m.damping_ratio), 6)
    (1.0, 0.1)
    """
    lam, vec = np.linalg.eig(A) if eigen is None else eigen
    out = []
    for k, lm in enumerate(lam):
        if not np.isfinite(lm) or abs(lm) < tol or lm.imag < -1e-12 * abs(lm):
            continue
        v = vec[nq:nq + len(dof_names), k]
        big = v[np.argmax(np.abs(v))]
        v = v / big if abs(big) > 0.0 else v
        mode = Mode(lm, dict(zip(dof_names, v)))
        if M is not None:
            ke = np.diag(np.asarray(M, float)) * np.abs(v) ** 2
            mode.energy = dict(zip(dof_names, ke / ke.sum()))
        out.append(mode)
    out.sort(key=lambda m: abs(m.eigenvalue))
    return out


def modal_analysis(mech, tires, t_op, config=None, progress=False):
    """Run ``mech`` with ``tires`` to ``t_op`` and return its modes there.

    Parameters
    ----------
    mech : Mechanics
    tires : sequence
    t_op : float
        Operating time [s] (the run must be steady there for the modes to mean anything).
    config : MasterConfig, optional
    progress : bool

    Returns
    -------
    list of Mode
    """
    cfg = (config or MasterConfig()).replace(record_every=1, progress=progress)
    res = run(mech, tires, t_op, cfg, progress_desc="modal: run to the operating point")
    qn = getattr(mech, "position_channels", None)
    if qn is None:
        raise KimaValueError("mech", f"{type(mech).__name__} has no position_channels: no modal view")
    q = np.array([res[n][-1] for n in qn])
    u = np.array([res[f"dof.{n}"][-1] for n in mech.dof_names])
    x = np.array([res[f"{w}.x"][-1] for w in mech.wheel_names])
    t = float(res.t[-1])
    Jd = _jacobians_at(mech, tires, t, q, u, x, cfg)
    Phi = linearise(mech, tires, t, q, u, x, cfg, Jd)
    return modes(None, q.size, mech.dof_names, mech.M, eigen=continuous_eigen(Phi, cfg.macro_step))


def _jacobians_at(mech, tires, t, q, u, x, cfg):
    """The tire Jacobians the master would use at the operating point (fresh probes, no envelope)."""
    from .master import _fd_probe, _initial_jacobians, _update_jacobians

    Jd = _initial_jacobians(cfg, len(tires))
    if cfg.jacobian not in ("diagonal", "full"):
        return Jd
    G, c, z = mech.wheel_kinematics(t, q)
    V = np.einsum("wij,j->wi", G, u) + c
    U = np.column_stack([x, z, V])
    h = cfg.macro_step
    probes, Y = [], np.empty((len(tires), len(CHANNELS)))
    for i, tire in enumerate(tires):
        cols = [j for j in range(4) if np.any(G[i, j] != 0.0)]
        probes.append(_fd_probe(lambda tr, tt, ui: tr.step(tt, ui, h), tire, t, U[i].copy(), cols))
        st = tire.get_state()
        Y[i] = tire.step(t, U[i], h)[:len(CHANNELS)]
        tire.set_state(st)
        tire.free_state(st)
    _update_jacobians(Jd, probes, Y, cfg.jacobian, 0.0)
    return Jd


def format_modes(mode_list, fmax=None):
    """Text table of the modes (frequency, damping ratio, dominant DOFs)."""
    lines = [f"{'#':>3} {'f [Hz]':>8} {'zeta':>8} {'Re [1/s]':>10}  dominant DOFs (share of the mode's kinetic energy)"]
    for k, m in enumerate(mode_list, 1):
        if fmax is not None and m.frequency > fmax:
            continue
        share = m.energy if m.energy else {n: abs(v) for n, v in m.shape.items()}
        dom = ", ".join(f"{n} {share[n]:.2f}" for n in m.dominant(4))
        lines.append(f"{k:>3} {m.frequency:8.3f} {m.damping_ratio:8.3f} {m.eigenvalue.real:10.3f}  {dom}")
    return "\n".join(lines)
