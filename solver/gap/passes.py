"""Steady rolling over an earlier rut: the KIMA rut memory in steady state (multi-pass).

A wheel on pass k of a track meets soil already compressed to the depth z_A
of the earlier passes (measured below the *original* surface).  Where the
wheel surface lies above z_A the soil reloads along Wong's unloading/reloading
line, eq. (2.14) p = k z_A^n - k_u (z_A - z); below it the virgin law eq. (4.1)
holds.  This is the rut memory of the dynamic KIMA model
(``solver.kima.kernels.contact`` with a memory), here filled with a uniform
depth z_A along the track and solved for vertical equilibrium like
``kernels.steady``.

Kernels: :func:`steady_on_rut` (scalar) -> :func:`steady_on_rut_array`
(``prange``) -> :func:`sweep_on_rut` (public wrapper).
"""

import math

import numpy as np
from numba import prange

from .._jit import njit, pjit
from ..kima import kernels as K

__all__ = ["steady_on_rut", "steady_on_rut_array", "sweep_on_rut", "MEM_NODES"]

#: Rut-memory nodes around the contact (spacing ``config.memory_dx``); with the
#: default 5 mm they cover +-2.56 m, more than any contact length.
MEM_NODES = 1024


@njit
def steady_on_rut(p, gx, gw, load, slip, tan_a, speed, za, out):
    """Steady rolling at wheel load ``load`` [N] over a uniform earlier rut of depth ``za`` [m].

    As ``kernels.steady`` (deformable/rigid/auto mode, static carcass
    delta = load / K_t, eq. 4.17) with the rut memory holding ``za`` at every
    node; ``za = 0`` is virgin soil (the result equals ``kernels.steady``).
    Writes the outputs to ``out`` (``solver.contract.OUTPUT_NAMES``), SI units.
    """
    if load <= 0.0:
        for j in range(K.NO):
            out[j] = 0.0
        out[K.O_FLAG] = K.F_NO_CONTACT
        return
    mode = p[K.P_MODE]
    if mode == K.MODE_AUTO:  # auto: Wong's critical pressure, eq. (2.38)
        mode = 0.0 if p[K.P_PI] >= K.critical_pressure(p, load) else K.MODE_DEFORMABLE
    delta = 0.0
    dflag = 0
    if mode == K.MODE_DEFORMABLE:
        delta = load / p[K.P_KT]  # eq. (4.17), static
        if delta > p[K.P_DMAX]:
            delta = p[K.P_DMAX]
            dflag = K.F_DEFL_CLAMP
    n = p[K.P_N]
    k = p[K.P_KC] / p[K.P_B] + p[K.P_KPHI]
    # Bekker's rigid wheel, eq. (2.22), inverted for the first bracket
    z0 = (3.0 * load / ((3.0 - n) * p[K.P_B] * k * math.sqrt(2.0 * p[K.P_R]))) ** (2.0 / (2.0 * n + 1.0))
    z0 = max(z0, za)
    half = MEM_NODES // 2
    mem_tag = np.empty(MEM_NODES, dtype=np.int64)
    mem_z = np.full(MEM_NODES, max(za, 0.0))
    for j in range(MEM_NODES):  # absolute node j - half at slot (j - half) mod MEM_NODES
        t = j - half
        mem_tag[t % MEM_NODES] = t
    rut = K.RutMemory(mem_tag, mem_z, p[K.P_MEMDX])
    sv = min(1.0, abs(speed) / p[K.P_VEPS])
    kin = K.Kinematics(slip, tan_a, abs(speed), sv, 0.0, 1.0, 0.0)
    z, zflag = K._solve_sinkage(p, gx, gw, load, delta, kin, min(z0, 0.5 * p[K.P_R]), rut, out)
    K.contact(p, gx, gw, z, delta, 0.0, kin, rut, out)
    K.add_flags(out, zflag | dflag)


@pjit
def steady_on_rut_array(p, gx, gw, loads, slips, tans, speeds, zas, out):
    """:func:`steady_on_rut` over arrays (parallel); ``out`` is (N, NO)."""
    for j in prange(loads.shape[0]):
        steady_on_rut(p, gx, gw, loads[j], slips[j], tans[j], speeds[j], zas[j], out[j])


def sweep_on_rut(tire, soil, loads, slips, slip_angles, speeds, rut_depths, config=None, mode=None,
                 soil_damping=None):
    """Steady states over 1-D arrays of operating points, each over its earlier rut.

    Parameters
    ----------
    tire, soil : Tire, Soil
        Model parameters (SI).
    loads, slips, slip_angles, speeds : array_like
        Wheel load [N], slip [-], slip angle [rad], speed [m/s] (same length).
    rut_depths : array_like
        Depth z_A [m] below the original surface to which earlier passes
        compressed the soil (0: virgin soil).
    config, mode, soil_damping
        As in :func:`solver.kima.sweep`.

    Returns
    -------
    dict
        ``solver.contract.OUTPUT_NAMES`` -> ndarray.

    >>> from solver import Tire, Soil
    >>> from solver.kima import sweep
    >>> t, s = Tire.bridgestone_10_00_20(), Soil.test_field()
    >>> a = sweep_on_rut(t, s, [20e3], [0.1], [0.0], [1.0], [0.0])
    >>> bool(abs(a["sinkage"][0] - sweep(t, s, 20e3, 0.1).sinkage) < 1e-12)
    True
    """
    from ..kima.api import pack_params, quadrature
    from ..model import ModelConfig

    config = config or ModelConfig()
    arrs = [np.ascontiguousarray(np.asarray(a, dtype=float).ravel())
            for a in (loads, slips, slip_angles, speeds, rut_depths)]
    p = pack_params(tire, soil, config, mode, soil_damping)
    gx, gw = quadrature(config.n_quad)
    out = np.zeros((arrs[0].size, K.NO))
    steady_on_rut_array(p, gx, gw, arrs[0], arrs[1], np.tan(arrs[2]), arrs[3], arrs[4], out)
    return {name: out[:, j] for j, name in enumerate(K.OUTPUT_NAMES)}
