"""A minimal private linear-elastic material kernel pair with the FE material contract's
signature, for the engine tests (props: [kind 0, rho, E, nu, ...], state untouched).

Loaded by the engine's test files through ``importlib`` (not a test module itself).
"""

import numpy as np

from solver._jit import njit
from solver.fe.element import SIG_UPDATE, SIG_WAVE

NPROPS = 8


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
    """P-wave modulus M = K + 4G/3 [Pa]."""
    E, nu = props[2], props[3]
    return E * (1.0 - nu) / ((1.0 + nu) * (1.0 - 2.0 * nu))


class Elastic:
    """Material object with ``.props``, ``.name``, ``.kind`` (contract shape)."""

    def __init__(self, E, nu, rho):
        self.props = np.zeros(NPROPS)
        self.props[:4] = (0.0, rho, E, nu)
        self.name, self.kind = "test-elastic", 0


KERNELS = (update_stress, wave_modulus)
