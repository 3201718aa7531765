"""The one linearly implicit coupling update of a mechanical model with its tires.

Given the tire outputs ``Y`` (rows in :data:`solver.contract.CHANNELS` order, the
wrench first) the update is (docs/cosim.md §1)

    Q = Q_ext(t_f, q_f, u) + sum_i G_i^T (Fx, Fy, Fz, My)_i + Mz_map^T Mz
    (M - h sum_i G_i^T J_i G_i) (u_{n+1} - u_n) = h Q           (free DOFs only)
    q_{n+1} = q_n + h qdot(t, q_n, u_n),   x_{n+1} = x_n + h vx

with ``(t_f, q_f) = (t_{n+1}, q_{n+1})`` for Gauss-Seidel (tire first) and
``(t_n, q_n)`` for Jacobi.  :class:`Coupler` holds the assembly, the cached
factorisation and the advance; the generic master (:func:`solver.cosim.master.run`)
and the SSP body (:class:`solver.cosim.ssp.BodyCore`) both step through it.  The
compiled excavator kernel (:mod:`solver.cosim.fast`) is the same update written in
numba; the tests compare it with this one.
"""

import numpy as np

from ..contract import CHANNELS

__all__ = ["Coupler"]

_MZ = CHANNELS.index("Mz")
_NW = CHANNELS.index("My") + 1          # Fx, Fy, Fz, My: the wrench mapped by G


class Coupler:
    """Assemble, factor and advance the velocity update of a :class:`~solver.cosim.base.Mechanics`.

    Parameters
    ----------
    mech : Mechanics
        The mechanical model (``M``, ``forces``, ``qdot``, ``mz_map``).
    h : float
        Macro step [s].
    Jd : ndarray
        (nw, 4, 4) tire Jacobians d(Fx, Fy, Fz, My)/d(vx, vy, vz, omega); the caller updates
        them in place and calls :meth:`jacobians_changed`.
    use_jacobian : bool
        False: explicit update (A = M).
    """

    def __init__(self, mech, h, Jd, use_jacobian=True):
        self.mech = mech
        self.h = float(h)
        self.Jd = Jd
        self.use_jacobian = use_jacobian
        self.M = np.asarray(mech.M, dtype=float)
        self.n = self.M.shape[0]
        self._version = 0
        self._key = (None, None, -1)
        self._A_inv, self._free, self._all_free = None, None, True

    def jacobians_changed(self):
        """Invalidate the factorisation (call after changing ``Jd``)."""
        self._version += 1

    def assemble(self, t, q, u, Y, G2, gauss=True):
        """Generalised force Q (n,) and the new positions q_{n+1}.

        Parameters
        ----------
        t : float
            Time of the step start [s].
        q, u : ndarray
            Positions and velocities at the step start.
        Y : ndarray
            (nw, len(CHANNELS)) tire outputs used for the update.
        G2 : ndarray
            (nw * 4, n) velocity map of the wheels.
        gauss : bool
            True: external forces at (t + h, q_{n+1}) (Gauss-Seidel), False: at (t, q) (Jacobi).

        Returns
        -------
        Q, q_new : ndarray
        """
        mech, h = self.mech, self.h
        if gauss:
            q_new = q + h * mech.qdot(t, q, u)
            Q = mech.forces(t + h, q_new, u, Y)
        else:
            Q = mech.forces(t, q, u, Y)
            q_new = q + h * mech.qdot(t, q, u)
        Q = Q + G2.T @ Y[:, :_NW].ravel()
        if mech.mz_map is not None:
            Q += Y[:, _MZ] @ mech.mz_map
        return Q, q_new

    def factor(self, G, lock=None):
        """Factorise h (M - h G^T J G)^-1 on the free DOFs, cached on (G, lock, Jacobian version).

        ``G`` and ``lock`` are compared by identity (:meth:`Mechanics.wheel_kinematics` returns the
        same arrays while they do not change).
        """
        if G is self._key[0] and lock is self._key[1] and self._version == self._key[2]:
            return
        h = self.h
        A = self.M.copy()
        if self.use_jacobian:
            A -= h * np.einsum("wia,wij,wjb->ab", G, self.Jd, G)
        self._all_free = lock is None
        self._free = np.arange(self.n) if self._all_free else np.flatnonzero(~np.asarray(lock))
        self._A_inv = np.linalg.inv(A[np.ix_(self._free, self._free)]) * h
        self._key = (G, lock, self._version)

    def advance(self, u, Q):
        """New velocities u_{n+1} (a new array; locked DOFs keep their value)."""
        if self._all_free:
            return u + self._A_inv @ Q
        u = u.copy()
        u[self._free] += self._A_inv @ Q[self._free]
        return u

    def step(self, t, q, u, x, Y, G, lock=None, V=None, gauss=True):
        """One whole update: returns ``(q_new, u_new, x_new)``; ``V`` the (nw, 4) wheel velocities."""
        G2 = G.reshape(G.shape[0] * 4, self.n)
        Q, q_new = self.assemble(t, q, u, Y, G2, gauss)
        self.factor(G, lock)
        return q_new, self.advance(u, Q), x + self.h * V[:, 0]
