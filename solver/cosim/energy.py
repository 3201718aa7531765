"""Energy audit of a co-simulation run (docs/cosim.md "Energy audit").

Per macro step n -> n+1 the master has the velocities u_n, u_{n+1}, the generalised
external forces Q_ext (rig loads, drive torques, gravity), the tire wrenches w_i (at the
tire inputs V_i = G_i u_n + c_i) and the generalised tire forces Q_tire = sum G_i^T w_i
(+ Mz on the yaw DOF).  With the mid-step velocity u_m = (u_n + u_{n+1}) / 2 the audit sums

    W_applied   = sum h u_m . (Q_ext - Q_grav)        on the free DOFs   (loads, torques)
                + sum -h u_n . Q_tire                 on the locked DOFs (rig loads + constraints)
                + sum -h w_i . c_i                    (the rig's prescribed wheel velocities)
    dPE         = -sum h u_m . Q_grav                 (gravity; -dPE is its work)
    dKE         = 1/2 u_N^T M u_N - 1/2 u_0^T M u_0
    E_tires     = -sum h (w_i . V_i + Mz_i . mz_map_i u_n)   (taken by the tires at their inputs)

E_tires is what the tire-soil contacts dissipate (soil plastic flow, shear slip, soil
damping c_s, reload damping c_h, carcass damping D_t) plus what they store at the end
(carcass and soil elastic energy).  The **residual**

    residual = W_applied - dKE - dPE - E_tires

is what the coupling and the integrator gain or lose: the work of the linearly implicit
Jacobian correction h u_m . K (u_{n+1} - u_n).

**Split by mechanism.**  Every KIMA tire accumulates the work of its wheel motion by mechanism
(the ``E_*`` outputs of :data:`solver.contract.ENERGIES`, docs/model.md "Energy by
mechanism"); they sum to the tire's wrench work at its inputs, -sum h w_i . V_i, which differs
from E_tires by the **input lag** L = sum h w_i . (G u_m + c - V_i): the tire integrated its
mechanisms along the velocities of the step start, the body moved with u_m (the power-bond
error of the explicit coupling, first order in h).  So

    W_applied = dKE + dPE + sum_mechanisms + E_unsplit - L + residual

with E_unsplit = E_tires + L - sum_mechanisms: the aligning moment's work on the yaw rate (the
tire has no yaw input), the sub-step sampling of the wrench when h > h_max, and the whole energy
of a tire without accumulators (MF mode, the analytic LinearTire).
"""

import numpy as np

from .._jit import njit
from ..contract import CHANNELS, ENERGY_NAMES, MECHANISMS

__all__ = ["EnergyAudit", "energy_summary"]

_MZ = CHANNELS.index("Mz")
_NW = CHANNELS.index("My") + 1
#: Order of the accumulators in the arrays the compiled kernels fill.
FIELDS = ("applied", "gravity", "tires", "lag")
#: columns of the tire energy accumulators in an output row Y (CHANNELS order)
_E_COLS = [CHANNELS.index(n) for n in ENERGY_NAMES]
#: summary key of each accumulator ("E_shear_slip" -> "shear_slip_J")
_E_KEYS = tuple(n[2:] + "_J" for n in ENERGY_NAMES)


@njit
def _audit_step(h, u0, u1, Q, Y, Yt, G2, V, c, free, Qg, mz, acc):
    """Add one step's applied, gravity, tire and lag work [J] to ``acc`` (see the module docstring)."""
    nw, n = V.shape[0], u0.shape[0]
    applied = 0.0
    gravity = 0.0
    tires = 0.0
    lag = 0.0
    for j in range(n):
        qt = 0.0
        for i in range(nw):  # the Mz map's share (a plain loop: no BLAS on strided columns)
            qt += mz[i, j] * Y[i, _MZ]
        for r in range(nw * 4):
            qt += G2[r, j] * Y[r // 4, r % 4]
        um = 0.5 * (u0[j] + u1[j])
        if free[j] > 0.5:
            applied += um * (Q[j] - qt - Qg[j])
            gravity += um * Qg[j]
        else:
            applied -= u0[j] * qt         # rig loads + constraint on the locked DOFs
    for i in range(nw):
        for r in range(4):
            vm = c[i, r]
            for j in range(n):
                vm += G2[4 * i + r, j] * 0.5 * (u0[j] + u1[j])
            applied -= Yt[i, r] * c[i, r]  # the rig's prescribed wheel velocities
            tires -= Yt[i, r] * vm        # tire forces (at q_{n+1}) over the mid-step motion
            lag += Yt[i, r] * (vm - V[i, r])
        for j in range(n):
            if mz[i, j] != 0.0:
                tires -= Yt[i, _MZ] * mz[i, j] * 0.5 * (u0[j] + u1[j])
                lag += Yt[i, _MZ] * mz[i, j] * 0.5 * (u1[j] - u0[j])
    acc[0] += h * applied
    acc[1] += h * gravity
    acc[2] += h * tires
    acc[3] += h * lag


class EnergyAudit:
    """Accumulate the energy terms of a run step by step (the generic master's loop).

    Parameters
    ----------
    mech : Mechanics
        The mechanical model (``M``, ``mz_map``, :meth:`~solver.cosim.base.Mechanics.gravity_force`).
    h : float
        Macro step [s].
    u0 : ndarray
        Initial generalised velocities.
    """

    def __init__(self, mech, h, u0):
        self.mech = mech
        self.h = float(h)
        self.M = np.asarray(mech.M, dtype=float)
        self.ke0 = 0.5 * float(u0 @ self.M @ u0)
        self.acc = np.zeros(len(FIELDS))
        n = self.M.shape[0]
        nw = len(mech.wheel_names)
        self._zero = np.zeros(n)
        self._mz = np.zeros((nw, n)) if mech.mz_map is None else np.asarray(mech.mz_map, float)
        self._lock_of, self._free = None, np.ones(n)
        self._y_last = None

    def step(self, t, q, u_old, u_new, Q, Y, G2, V, c, lock=None, Y_tire=None):
        """Add one macro step.

        Parameters
        ----------
        t : float
            Step start [s].
        q : ndarray
            Positions at the step start (gravity is evaluated there).
        u_old, u_new : ndarray
            Velocities at the step start and end.
        Q : ndarray
            Total generalised force of the update (external + tires).
        Y : ndarray
            (nw, len(CHANNELS)) tire outputs the update used.
        G2 : ndarray
            (nw * 4, n) velocity map.
        V, c : ndarray
            (nw, 4) tire input velocities and the prescribed part of them.
        lock : ndarray of bool, optional
            Locked DOFs.
        Y_tire : ndarray, optional
            The outputs of this step's tire step at the inputs ``V`` when the update used others
            (Jacobi: the previous step's); default ``Y``.
        """
        if lock is not self._lock_of:
            self._lock_of = lock
            self._free = np.ones(self.M.shape[0]) if lock is None else (~np.asarray(lock)).astype(float)
        qg = self.mech.gravity_force(q)
        yt = Y if Y_tire is None else Y_tire
        _audit_step(self.h, u_old, u_new, Q, Y, yt, G2, V, c, self._free,
                    self._zero if qg is None else qg, self._mz, self.acc)
        self._y_last = yt

    def summary(self, u_end):
        """The audit as a dict (see :func:`energy_summary`)."""
        ke1 = 0.5 * float(u_end @ self.M @ u_end)
        return energy_summary(self.acc, ke1 - self.ke0, self._y_last, self.mech.wheel_names)


def energy_summary(acc, dke, Y=None, wheel_names=None):
    """Energy balance [J] from the accumulators ``acc`` (:data:`FIELDS` order) and dKE [J].

    Parameters
    ----------
    acc : sequence of float
        applied, gravity, tire and input-lag work [J] (:data:`FIELDS`).
    dke : float
        Change of kinetic energy [J].
    Y : ndarray, optional
        (nw, len(CHANNELS)) tire outputs of the last step; their energy accumulators
        (:data:`solver.contract.ENERGIES`, reset at the run start) give the split by mechanism.
    wheel_names : sequence of str, optional
        Names of the rows of ``Y`` (the per-wheel split).

    Returns
    -------
    dict
        ``applied_work_J``, ``kinetic_J`` (change), ``potential_J`` (change),
        ``tires_J`` (dissipated + stored in the tire-soil contacts), ``residual_J``
        (coupling and numerics) and ``residual_rel`` = residual / scale with the scale
        max(|applied|, |dKE| + |dPE| + |E_tires|) (0 if nothing moved), ``input_lag_J``;
        with ``Y``: ``mechanisms_J`` (mechanism -> work summed over the wheels: ``compaction_J``,
        ``soil_elastic_J``, ``soil_damping_J``, ``reload_damping_J``, ``shear_slip_J``,
        ``carcass_damping_J``, ``carcass_spring_J``, ``carcass_rolling_J``, ``reload_loop_J``: the
        two-slope reload loop's dissipation, docs/model.md "Soil hysteresis"), ``traction_J`` (the shear's thrust work on
        the wheels, not in the sum), ``tires_mechanisms_J`` (their sum), ``tires_unsplit_J`` =
        E_tires + input lag - the sum (yaw work of Mz, sub-step sampling, tires without
        accumulators), ``closure_J`` / ``closure_rel`` = applied - dKE - dPE - mechanisms -
        unsplit (= residual - input lag: what the balance by mechanism leaves open) and, with
        ``wheel_names``, ``mechanisms_by_wheel``.

    Examples
    --------
    >>> s = energy_summary([100.0, 0.0, 50.0, 0.0], 49.0)
    >>> round(s["residual_J"], 9), round(s["residual_rel"], 9)
    (1.0, 0.01)
    """
    applied, gravity, tires, lag = (float(v) for v in acc)
    dpe = -gravity
    residual = applied - dke - dpe - tires
    scale = max(abs(applied), abs(dke) + abs(dpe) + abs(tires))
    out = {"applied_work_J": applied, "kinetic_J": float(dke), "potential_J": dpe, "tires_J": tires,
           "residual_J": residual, "residual_rel": residual / scale if scale > 0.0 else 0.0,
           "input_lag_J": lag}
    if Y is None:
        out["mechanisms_J"] = None
        return out
    E = np.asarray(Y, dtype=float)[:, _E_COLS]
    tot = E.sum(axis=0)
    nmech = len(MECHANISMS)
    mech = float(tot[:nmech].sum())
    unsplit = tires + lag - mech
    closure = applied - dke - dpe - mech - unsplit
    out.update({
        "mechanisms_J": {k: float(v) for k, v in zip(_E_KEYS[:nmech], tot[:nmech])},
        "traction_J": float(tot[nmech]), "tires_mechanisms_J": mech, "tires_unsplit_J": unsplit,
        "closure_J": closure, "closure_rel": closure / scale if scale > 0.0 else 0.0})
    if wheel_names is not None:
        out["mechanisms_by_wheel"] = {w: {k: float(v) for k, v in zip(_E_KEYS, row)}
                                      for w, row in zip(wheel_names, E)}
    return out
