"""The one linearly implicit coupling update of a mechanical model with its tires.

Given the tire outputs ``Y`` (rows in :data:`solver.contract.CHANNELS` order, the
wrench first) the update is (docs/cosim.md §1)

    Q = Q_ext(t_f, q_f, u) + sum_i G_i^T (Fx, Fy, Fz, My)_i + Mz_map^T Mz
    (M - h sum_i G_i^T J_i G_i) (u_{n+1} - u_n) = h Q           (free DOFs only)
    q_{n+1} = q_n + h qdot(t, q_n, u_n),   x_{n+1} = x_n + h vx

with ``(t_f, q_f) = (t_{n+1}, q_{n+1})`` for Gauss-Seidel (tire first) and
``(t_n, q_n)`` for Jacobi.

The update is written once, as the numba kernels of this module:

:func:`add_tire_forces`   Q += sum_i G_i^T w_i + Mz_map^T Mz
:func:`implicit_matrix`   A -= h sum_i G_i^T J_i G_i        (A holds M on entry)
:func:`lu_factor`         A = P L U in place (partial pivoting)
:func:`velocity_increment`  b <- h A^-1 b from the factors (b holds Q on entry)
:func:`record_row`        the recorded row: per wheel its inputs at the step end and outputs, then u

Three callers share them: :class:`Coupler` (Python; the generic master
:func:`solver.cosim.master.run`, the SSP body :class:`solver.cosim.ssp.BodyCore` and
the modal view) caches the factors on ``(G, lock, Jacobian version)``; a model's compiled
``advance`` kernel (:mod:`solver.cosim.fast`, the excavator) calls them from numba
once per macro step, with its own Q_ext and G.  The arithmetic is the same in both, so the
compiled and the generic master differ only by how the model's own terms (Q_ext, qdot, G)
are evaluated.

Kernel arguments (float64 unless said): ``Q`` (n,) generalised forces; ``G`` (nw, 4, n) the
wheels' velocity maps; ``Y`` (nw, >= 5) tire outputs in CHANNELS order; ``mz_map`` (nw, n);
``J`` (nw, 4, 4) tire Jacobians d(Fx, Fy, Fz, My)/d(vx, vy, vz, omega); ``A`` (m, m) the
implicit matrix, overwritten by its factors; ``piv`` (m,) int64 pivot rows.
"""

import numpy as np

from .._jit import njit
from ..contract import CHANNELS
from ..errors import KimaValueError

__all__ = ["Coupler", "add_tire_forces", "implicit_matrix", "lu_factor", "velocity_increment", "solve_small",
           "record_row"]

_MZ = CHANNELS.index("Mz")
_NW = CHANNELS.index("My") + 1          # Fx, Fy, Fz, My: the wrench mapped by G
_NIN = 6                                # tire inputs x, z, vx, vy, vz, omega (the recorded block's head)


@njit
def add_tire_forces(Q, G, Y, mz_map):
    """Add the tires' generalised forces to ``Q`` in place [N, N m].

    Q += sum_i G_i^T (Fx, Fy, Fz, My)_i + mz_map_i Mz_i (power-consistent: w . v = Q . u).

    Parameters
    ----------
    Q : ndarray
        (n,) generalised forces [N, N m], updated.
    G : ndarray
        (nw, 4, n) velocity map of the wheels (v_i = G_i u + c_i).
    Y : ndarray
        (nw, >= 5) tire outputs in CHANNELS order [N, N m].
    mz_map : ndarray
        (nw, n) map of each tire's Mz into generalised forces (zeros: Mz reacted by the rig).
    """
    nw, n = G.shape[0], G.shape[2]
    for i in range(nw):
        for r in range(_NW):
            w = Y[i, r]
            for j in range(n):
                Q[j] += G[i, r, j] * w
        mz = Y[i, _MZ]
        for j in range(n):
            g = mz_map[i, j]
            if g != 0.0:
                Q[j] += g * mz


@njit
def implicit_matrix(A, G, J, h):
    """Subtract h sum_i G_i^T J_i G_i from ``A`` in place (A holds the mass matrix M on entry).

    Parameters
    ----------
    A : ndarray
        (n, n) matrix [kg, kg m^2], updated.
    G : ndarray
        (nw, 4, n) velocity map of the wheels.
    J : ndarray
        (nw, 4, 4) tire Jacobians d(Fx, Fy, Fz, My)/d(vx, vy, vz, omega) [N s/m, N m s].
    h : float
        Macro step [s].
    """
    nw, n = G.shape[0], G.shape[2]
    JG = np.empty((4, n))
    for i in range(nw):
        for r in range(4):
            for j in range(n):
                acc = 0.0
                for l in range(4):
                    acc += J[i, r, l] * G[i, l, j]
                JG[r, j] = acc
        for a in range(n):
            for r in range(4):
                g = G[i, r, a]
                if g != 0.0:
                    for j in range(n):
                        A[a, j] -= h * g * JG[r, j]


@njit
def lu_factor(A, piv):
    """LU factors of ``A`` in place by Gaussian elimination with partial pivoting.

    For the small (n <= ~20) dense systems of the coupling. On return the upper triangle of
    ``A`` holds U, the strict lower triangle the multipliers of each elimination step (rows
    exchanged from that step's column on, as :func:`velocity_increment` applies them) and
    ``piv[k]`` the row exchanged with row k.

    Parameters
    ----------
    A : ndarray
        (n, n) float64 matrix, overwritten.
    piv : ndarray
        (n,) int64, overwritten.

    Returns
    -------
    bool
        False when A is singular (a zero pivot).
    """
    n = A.shape[0]
    for col in range(n):
        p = col
        best = abs(A[col, col])
        for r in range(col + 1, n):
            if abs(A[r, col]) > best:
                best = abs(A[r, col])
                p = r
        piv[col] = p
        if best == 0.0:
            return False
        if p != col:
            for j in range(col, n):
                tmp = A[col, j]
                A[col, j] = A[p, j]
                A[p, j] = tmp
        inv = 1.0 / A[col, col]
        for r in range(col + 1, n):
            f = A[r, col] * inv
            A[r, col] = f
            if f != 0.0:
                for j in range(col + 1, n):
                    A[r, j] -= f * A[col, j]
    return True


@njit
def velocity_increment(A, piv, b, h):
    """Velocity increment ``b <- h A^-1 b`` in place from the factors of :func:`lu_factor`.

    Parameters
    ----------
    A, piv : ndarray
        Factors and pivots of (M - h G^T J G) on the free DOFs.
    b : ndarray
        (n,) generalised forces Q [N, N m] on entry, u_{n+1} - u_n [m/s, rad/s] on return.
    h : float
        Macro step [s] (1.0: plain solve of A x = b).
    """
    n = b.size
    for j in range(n):
        b[j] *= h
    for col in range(n):
        p = piv[col]
        if p != col:
            tmp = b[col]
            b[col] = b[p]
            b[p] = tmp
        for r in range(col + 1, n):
            f = A[r, col]
            if f != 0.0:
                b[r] -= f * b[col]
    for r in range(n - 1, -1, -1):
        acc = b[r]
        for j in range(r + 1, n):
            acc -= A[r, j] * b[j]
        b[r] = acc / A[r, r]


@njit
def solve_small(A, b):
    """Solve ``A x = b`` in place (:func:`lu_factor`, then :func:`velocity_increment` with h = 1).

    ``A`` and ``b`` are overwritten, ``b`` holds the solution.  Returns False when A is
    singular (a zero pivot).

    Parameters
    ----------
    A : ndarray
        (n, n) float64 matrix.
    b : ndarray
        (n,) float64 right-hand side.

    Returns
    -------
    bool
    """
    piv = np.empty(b.size, np.int64)
    if not lu_factor(A, piv):
        return False
    velocity_increment(A, piv, b, 1.0)
    return True


@njit
def record_row(row, U, Y, u, h):
    """Write the recorded head of a row; return the column after it.

    Per wheel its inputs at the step end (x + h vx, z + h vz, then vx, vy, vz, omega of the step
    start) and its outputs, then the velocities ``u``.  The model's channels follow.

    Parameters
    ----------
    row : ndarray
        (ncol,) record row, written.
    U : ndarray
        (nw, 6) tire inputs of the step [m, m, m/s, m/s, m/s, rad/s].
    Y : ndarray
        (nw, nout) tire outputs of the step.
    u : ndarray
        (n,) new velocities.
    h : float
        Macro step [s].

    Returns
    -------
    int
    """
    nw, nout = Y.shape
    nb = _NIN + nout
    for i in range(nw):
        o = i * nb
        for j in range(_NIN):
            row[o + j] = U[i, j]
        row[o] += h * U[i, 2]
        row[o + 1] += h * U[i, 4]
        for j in range(nout):
            row[o + _NIN + j] = Y[i, j]
    o = nw * nb
    for j in range(u.size):
        row[o + j] = u[j]
    return o + u.size


class Coupler:
    """Assemble, factor and advance the velocity update of a :class:`~solver.cosim.base.Mechanics`.

    The Python face of this module's kernels (same arithmetic as a compiled ``advance``).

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
        self.M = np.ascontiguousarray(mech.M, dtype=float)
        self.n = self.M.shape[0]
        nw = Jd.shape[0]
        mz = np.zeros((nw, self.n)) if mech.mz_map is None else mech.mz_map
        self.mz_map = np.ascontiguousarray(mz, dtype=float)
        self._version = 0
        self._key = (None, None, -1)
        self._LU, self._piv, self._free, self._all_free = None, None, None, True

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
        Q = np.array(Q, dtype=float)           # a copy: the model may return a cached array
        add_tire_forces(Q, np.ascontiguousarray(G2).reshape(-1, 4, self.n), np.ascontiguousarray(Y, float),
                        self.mz_map)
        return Q, q_new

    def factor(self, G, lock=None):
        """Factorise (M - h G^T J G) on the free DOFs, cached on (G, lock, Jacobian version).

        ``G`` and ``lock`` are compared by identity (:meth:`Mechanics.wheel_kinematics` returns the
        same arrays while they do not change).
        """
        if G is self._key[0] and lock is self._key[1] and self._version == self._key[2]:
            return
        A = self.M.copy()
        if self.use_jacobian:
            implicit_matrix(A, np.ascontiguousarray(G, float), self.Jd, self.h)
        self._all_free = lock is None
        self._free = np.arange(self.n) if self._all_free else np.flatnonzero(~np.asarray(lock))
        if not self._all_free:
            A = np.ascontiguousarray(A[np.ix_(self._free, self._free)])
        self._piv = np.empty(A.shape[0], np.int64)
        if not lu_factor(A, self._piv):
            raise KimaValueError("mass_matrix", "the implicit coupling matrix M - h G^T J G is singular")
        self._LU = A
        self._key = (G, lock, self._version)

    def advance(self, u, Q):
        """New velocities u_{n+1} (a new array; locked DOFs keep their value)."""
        if self._all_free:
            du = np.array(Q, dtype=float)
            velocity_increment(self._LU, self._piv, du, self.h)
            return u + du
        du = np.ascontiguousarray(Q[self._free], dtype=float)
        velocity_increment(self._LU, self._piv, du, self.h)
        u = u.copy()
        u[self._free] += du
        return u

    def step(self, t, q, u, x, Y, G, lock=None, V=None, gauss=True):
        """One whole update: returns ``(q_new, u_new, x_new)``; ``V`` the (nw, 4) wheel velocities."""
        G2 = G.reshape(G.shape[0] * 4, self.n)
        Q, q_new = self.assemble(t, q, u, Y, G2, gauss)
        self.factor(G, lock)
        return q_new, self.advance(u, Q), x + self.h * V[:, 0]
