"""What every mechanical model of the co-simulation shares: the base class, gravity, the ramp.

:class:`Mechanics` is the interface the masters (:mod:`solver.cosim.master`, the compiled
path of :mod:`solver.cosim.fast`, the SSP body of :mod:`solver.cosim.ssp`) couple to tires;
:data:`G_ACC` and :func:`smooth_ramp` are used by the models and by their compiled kernels.
"""

from .._jit import njit

__all__ = ["Mechanics", "G_ACC", "smooth_ramp"]

#: Gravitational acceleration [m/s^2].
G_ACC = 9.81


@njit("float64(float64, float64, float64)")
def smooth_ramp(t, t0, duration):
    """C1 ramp from 0 (t <= t0) to 1 (t >= t0 + duration) [-] (cubic smoothstep).

    Parameters
    ----------
    t, t0, duration : float
        Time, ramp start and ramp duration [s].
    """
    if t <= t0:
        return 0.0
    if duration <= 0.0 or t >= t0 + duration:
        return 1.0
    s = (t - t0) / duration
    return s * s * (3.0 - 2.0 * s)


class Mechanics:
    """Base class of the mechanical models the master couples to tires.

    Subclasses set ``wheel_names``, ``dof_names``, ``M`` (constant mass
    matrix), ``channel_names`` and implement :meth:`initial`,
    :meth:`wheel_kinematics`, :meth:`qdot`, :meth:`forces` (and optionally
    :meth:`locked`, :meth:`channels`, :meth:`state_error`, ``mz_map``, and
    ``fast_model()`` returning a :class:`solver.cosim.fast.FastModel`).
    """

    wheel_names = ()
    dof_names = ()
    channel_names = ()
    M = None
    #: (n_wheels, n_dof) map of the tires' Mz into generalised forces (None: reacted by the rig)
    mz_map = None

    def initial(self):
        """Return ``(q0, u0, x0)``: positions, velocities, tire ``x`` inputs [m]."""
        raise NotImplementedError

    def wheel_kinematics(self, t, q):
        """Return ``(G, c, z)``: (nw, 4, n) velocity map, (nw, 4) offsets, (nw,) hub heights [m].

        Return the same array objects while they do not change (the master
        caches its factorisations on object identity).
        """
        raise NotImplementedError

    def qdot(self, t, q, u):
        """Position rates dq/dt."""
        raise NotImplementedError

    def forces(self, t, q, u, y):
        """External generalised forces Q_ext (n,) at time ``t``; ``y`` the tire outputs (nw, n_out)."""
        raise NotImplementedError

    def gravity_force(self, q):
        """Generalised gravity force (n,) at ``q`` [N, N m], part of :meth:`forces` (None: no gravity DOF).

        The energy audit (:mod:`solver.cosim.energy`) books its work as potential energy.
        """
        return None

    def locked(self, t):
        """Boolean mask of the DOFs held at their velocity at ``t`` (or None)."""
        return None

    def state_error(self, q, u):
        """Why the state ``(q, u)`` is outside the model's validity (a short text), or None."""
        return None

    def channels(self, t, q, u, y):
        """Extra recorded values (tuple in ``channel_names`` order)."""
        return ()
