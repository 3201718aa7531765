"""A deliberately wrong material kernel pair for the engine's instability test.

``update_stress`` is Hooke's law of props [kind, rho, E, nu]; ``wave_modulus``
under-reports the P-wave modulus by a factor of 100, so the engine's time step is
10 times the stable one and the run must go unstable.  Loaded by
``tests/test_fe_explicit.py`` (not a test module itself).
"""

from solver._jit import njit
from solver.fe.element import SIG_UPDATE, SIG_WAVE


@njit(SIG_UPDATE)
def update_stress(props, sig, state, deps, F, dt):
    """Hypoelastic Hooke update: d sig = lambda tr(deps) I + 2 G deps (tensor shear)."""
    E, nu = props[2], props[3]
    lam = E * nu / ((1.0 + nu) * (1.0 - 2.0 * nu))
    G = E / (2.0 * (1.0 + nu))
    tr = deps[0] + deps[1] + deps[2]
    for k in range(3):
        sig[k] += lam * tr + 2.0 * G * deps[k]
        sig[k + 3] += 2.0 * G * deps[k + 3]


@njit(SIG_WAVE)
def wave_modulus(props):
    """One hundredth of the P-wave modulus [Pa] (wrong on purpose)."""
    E, nu = props[2], props[3]
    return 0.01 * E * (1.0 - nu) / ((1.0 + nu) * (1.0 - 2.0 * nu))


KERNELS = (update_stress, wave_modulus)
