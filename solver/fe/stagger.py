"""Linear stability of the subcycled soil-tire interface (docs/fe_rolling.md "The tread-soil penalty").

A two-mass model of the scheme of :class:`~solver.fe.explicit.FEModel.subcycle`: a soil node
(mass ``m_s``, its own spring ``k_s`` standing for its element) and a tire node (``m_t``, ``k_t``)
joined by a penalty spring ``k``. One soil step ``Δ``:

1. the soil node's central-difference update with its spring force and the mean contact force
   of the last step's substeps;
2. ``N`` substeps ``h = Δ / N`` of the tire node against the soil node held at its new position,
   the contact force evaluated after each substep's update (and used by the next);
3. the mean of the ``N`` contact forces becomes the soil's contact force of the next step.

The step is linear in the state ``(x_s, v_s, x_t, v_t, f_mean, f_last)``; its spectral radius says
whether a disturbance grows (> 1) or not (1: central difference is non-dissipative). SI units.
"""

import numpy as np

from ..errors import KimaValueError

__all__ = ["stagger_step_matrix", "stagger_spectral_radius"]


def stagger_step_matrix(soil_ratio, soil_own, tire_own, substeps, mass_ratio):
    """The 6 × 6 map of one soil step of the two-mass model (module docstring).

    Parameters
    ----------
    soil_ratio : float
        The penalty spring on the soil node, ``k Δ² / m_s`` [-].
    soil_own, tire_own : float
        Each node's own spring, ``k_s Δ² / m_s`` and ``k_t h² / m_t`` [-] (central difference is
        stable alone below 4).
    substeps : int
        ``N`` tire substeps per soil step.
    mass_ratio : float
        ``m_t / m_s`` [-].

    Returns
    -------
    ndarray (6, 6)

    >>> import numpy as np
    >>> A = stagger_step_matrix(0.0, 2.0, 2.0, 1, 1.0)     # uncoupled: each node's own step
    >>> round(float(max(abs(np.linalg.eigvals(A)))), 9)
    1.0
    """
    n = int(substeps)
    if n < 1 or n != substeps:
        raise KimaValueError("substeps", f"must be a positive integer, got {substeps!r}")
    for name, v in (("soil_ratio", soil_ratio), ("soil_own", soil_own), ("tire_own", tire_own)):
        if not (np.isfinite(v) and v >= 0.0):
            raise KimaValueError(name, f"must be finite and >= 0, got {v}")
    if not (np.isfinite(mass_ratio) and mass_ratio > 0.0):
        raise KimaValueError("mass_ratio", f"must be finite and > 0, got {mass_ratio}")
    # units: Δ = 1, m_s = 1
    k, mt, h = float(soil_ratio), float(mass_ratio), 1.0 / n
    ks, kt = float(soil_own), float(tire_own) * mt / h ** 2

    def advance(s):
        xs, vs, xt, vt, fm, fc = s
        vs = vs + (-ks * xs + fm)
        xs = xs + vs
        acc = 0.0
        for _ in range(n):
            vt = vt + h * (-kt * xt - fc) / mt
            xt = xt + h * vt
            fc = k * (xt - xs)             # on the tire -fc, on the soil +fc
            acc += fc
        return np.array([xs, vs, xt, vt, acc / n, fc])

    return np.column_stack([advance(e) for e in np.eye(6)])


def stagger_spectral_radius(soil_ratio, soil_own, tire_own, substeps, mass_ratio):
    """Spectral radius of :func:`stagger_step_matrix` [-]: the growth of a disturbance per soil step.

    >>> round(stagger_spectral_radius(0.0, 4.5, 1.0, 1, 1.0), 3) > 1.0    # beyond central difference's limit 4
    True
    """
    return float(np.max(np.abs(np.linalg.eigvals(
        stagger_step_matrix(soil_ratio, soil_own, tire_own, substeps, mass_ratio)))))
