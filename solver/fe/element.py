"""Eight-node reduced-integration hexahedron (docs/fe.md "Element").

One-point hexahedron of Flanagan & Belytschko (1981, Int. J. Numer. Meth. Engng
17, 679-706):

* the uniform-strain gradient ``b_I = (1/V) dV/dx_I`` (the volume average of
  the shape-function gradients), exact for any trilinear hexahedron, so a
  linear velocity field gives the same constant strain rate in every element
  of a distorted mesh (patch test);
* hourglass control with the FB stabilisation vectors
  ``gamma_aI = h_aI / 8 - (sum_J h_aJ x_J) . b_I / 8`` (orthogonal to every
  linear field), in a stiffness form (generalised hourglass forces stored per
  element) and a viscous form;
* large deformation: the strain increment and spin from the velocity gradient
  at the mid-step configuration ``x_{n+1/2}``, the stress rotated with the
  Hughes-Winget (1980) incrementally objective rotation
  ``R = (I - W/2)^-1 (I + W/2)`` before the material update; exact for a
  rigid rotation of any size within one step (docs/fe.md says why this and
  not the Jaumann rate);
* the deformation gradient at the element centre ``F = J(x) J(X)^-1`` for the
  hyperelastic material (kind 1).

Kernel layering: scalar kernels (:func:`hex_gradient`, :func:`hughes_winget`,
:func:`element_force`, inlined into the loop) -> the array kernel :func:`internal_forces`
(one parallel region: one worker per thread taking chunks of :data:`CHUNK` elements from a
shared counter, each element writing its own eight nodal forces into a per-element
buffer ``fe (8 ne, 3)``, so there is no race and no colouring) -> the gather
:func:`gather_forces` (or its copy fused into the engine's nodal pass) that sums
the buffer at every node through the node -> element map of
:func:`node_element_map` in a fixed order, so the forces are bit-identical
whatever the thread count -> :mod:`solver.fe.explicit`.  The material kernels are passed in
(``update_stress(props, sig, state, deps, F, dt)`` and ``wave_modulus(props)``
of :mod:`solver.fe.material`), so the engine compiles against whatever kernel
pair it is given.

Engine parameter vector ``cp`` (float64, length :data:`NCP`), indices ``C_*``:
``C_DT`` time step [s] of the increment being applied, ``C_BV1``/``C_BV2``
linear/quadratic bulk viscosity coefficients, ``C_HGS``/``C_HGV`` hourglass
stiffness/viscosity coefficients, ``C_UPD`` 1 to call the material (0: forces of the
current stress only, used for the initial state), ``C_NW`` the number of parallel workers
of :func:`internal_forces` (the engine sets numba's current thread count; any value >= 1
gives the same element results), ``C_HGT`` the floor of the tangent-scaled hourglass
stiffness of the MDPC soil elements (0: off, the stiffness scaled with the elastic modulus;
docs/fe.md "Tangent-scaled hourglass stiffness").

Stress ``sig (ne, 6)`` Cauchy [Pa], tension positive, Voigt
``[xx, yy, zz, xy, yz, zx]``; strain increments ``deps`` tensor components.
"""

import math

import numpy as np
from numba import prange, types
from numba.extending import intrinsic

from .._jit import njit, pjit
from .material import KIND_MDPC, PROP_BULK, PROP_KIND, PROP_SHEAR

__all__ = ["SIG_UPDATE", "SIG_WAVE", "material_kernels", "NCP", "C_DT", "C_BV1", "C_BV2", "C_HGS", "C_HGV", "C_UPD", "C_NW", "C_HGT", "NHG", "HG_WORK", "CHUNK",
           "hex_gradient", "hughes_winget", "element_force", "internal_forces",
           "gather_forces", "node_element_map", "reference_jacobian_inverse"]

C_DT, C_BV1, C_BV2, C_HGS, C_HGV, C_UPD, C_NW, C_HGT = range(8)
NCP = 8
#: per-element force history: generalised stiffness hourglass forces (4 modes x 3
#: directions), the viscous hourglass forces of the last increment (12) and the last
#: bulk-viscosity pressure (1), for trapezoidal work increments; slot 25: the element's
#: accumulated hourglass work [J] (where the hourglass energy sits, docs/fe.md "Element")
NHG = 26
#: slot of the accumulated hourglass work in the ``hgs`` rows
HG_WORK = 25
#: elements per parallel work item (scratch arrays are allocated once per item)
CHUNK = 64
_PAD = 8        # row stride of the per-worker scratch rows (no two workers on one cache line)

_f1 = types.float64[::1]
_f2 = types.float64[:, ::1]
_f3 = types.float64[:, :, ::1]
_i1 = types.int64[::1]
_i2 = types.int64[:, ::1]
#: numba signature the material kernel ``update_stress(props, sig, state, deps, F, dt)``
#: is compiled for (C-contiguous float64 arrays; F (3, 3)).
SIG_UPDATE = types.void(_f1, _f1, _f1, _f1, _f2, types.float64)
#: numba signature of ``wave_modulus(props) -> M``.
SIG_WAVE = types.float64(_f1)
_FT_UPDATE = types.FunctionType(SIG_UPDATE)
_SIG_FORCES = types.Tuple((types.float64, types.float64, types.float64, types.int64))(
    types.UniTuple(_f2, 3), types.Tuple((_i2, _i1, _f1, _f3, _f1)),
    types.Tuple((_f2, _f1)), types.Tuple((_f2, _f2, _f2, _f1, _f1)), _f1, _FT_UPDATE)


def material_kernels(update_stress, wave_modulus):
    """Compile a material kernel pair for the engine's signatures and return it.

    The engine's array kernel takes the material kernels as first-class functions
    of the fixed signatures :data:`SIG_UPDATE` and :data:`SIG_WAVE` (so the
    engine compiles once and stays in numba's cache whatever material module is
    used).

    Parameters
    ----------
    update_stress, wave_modulus : numba dispatchers
        ``update_stress(props, sig, state, deps, F, dt)`` and ``wave_modulus(props)``.

    Returns
    -------
    tuple
        The two dispatchers, compiled for the signatures.
    """
    for fn, sig in ((update_stress, SIG_UPDATE), (wave_modulus, SIG_WAVE)):
        if tuple(sig.args) not in [tuple(s) for s in fn.signatures]:
            fn.compile(sig)
    return update_stress, wave_modulus

@intrinsic
def _fetch_add(typingctx, counter, inc):
    """Atomic ``old = counter[0]; counter[0] += inc; return old`` (int64 array, int64)."""
    if not (isinstance(counter, types.Array) and counter.dtype == types.int64
            and isinstance(inc, types.Integer)):
        return None

    def codegen(context, builder, signature, args):
        arr = context.make_array(counter)(context, builder, value=args[0])
        val = context.cast(builder, args[1], inc, types.int64)
        return builder.atomic_rmw("add", arr.data, val, "seq_cst")
    return types.int64(counter, inc), codegen


# Mode vectors: row k is the nodal pattern of a_k (k = 0 .. 7): 1, xi, eta, zeta,
# eta zeta, zeta xi, xi eta, xi eta zeta at the 8 corners (VTK order).
_XI = np.array([-1.0, 1.0, 1.0, -1.0, -1.0, 1.0, 1.0, -1.0])
_ETA = np.array([-1.0, -1.0, 1.0, 1.0, -1.0, -1.0, 1.0, 1.0])
_ZETA = np.array([-1.0, -1.0, -1.0, -1.0, 1.0, 1.0, 1.0, 1.0])
GAMMA = np.ascontiguousarray(np.stack([np.ones(8), _XI, _ETA, _ZETA, _ETA * _ZETA,
                                       _ZETA * _XI, _XI * _ETA, _XI * _ETA * _ZETA]))


@njit
def _cross_add(out, k, p, q, s):
    """out[k] += s * (p x q) (3-vectors)."""
    out[k, 0] += s * (p[1] * q[2] - p[2] * q[1])
    out[k, 1] += s * (p[2] * q[0] - p[0] * q[2])
    out[k, 2] += s * (p[0] * q[1] - p[1] * q[0])


@njit
def hex_gradient(xe, a, g, b):
    """Uniform-strain gradient and volume of a trilinear hexahedron.

    Parameters
    ----------
    xe : (8, 3) array
        Node coordinates [m] (VTK order).
    a : (8, 3) array
        Output: the mode vectors ``a_k = (1/8) sum_I GAMMA[k, I] x_I`` [m]
        (``x(xi) = sum_k a_k phi_k(xi)``).
    g : (7, 3) array
        Scratch: ``g_k = (1/8) dV/da_k`` [m^2].
    b : (8, 3) array
        Output: ``b_I = (1/V) dV/dx_I`` [1/m] (Flanagan-Belytschko B matrix).

    Returns
    -------
    float
        Volume V [m^3], the exact integral of det J:
        ``V = 8 [a1,a2,a3] + 8/3 ([a2,a4,a6] - [a1,a5,a6] - [a3,a4,a5])``
        (a7 does not enter; V is homogeneous of degree 3, so ``V = (8/3) sum_k a_k.g_k``).
    """
    for k in range(8):
        for i in range(3):
            s = 0.0
            for n in range(8):
                s += GAMMA[k, n] * xe[n, i]
            a[k, i] = 0.125 * s
    for k in range(7):
        for i in range(3):
            g[k, i] = 0.0
    t = 1.0 / 3.0
    _cross_add(g, 1, a[2], a[3], 1.0)
    _cross_add(g, 1, a[5], a[6], -t)
    _cross_add(g, 2, a[3], a[1], 1.0)
    _cross_add(g, 2, a[4], a[6], t)
    _cross_add(g, 3, a[1], a[2], 1.0)
    _cross_add(g, 3, a[4], a[5], -t)
    _cross_add(g, 4, a[6], a[2], t)
    _cross_add(g, 4, a[5], a[3], -t)
    _cross_add(g, 5, a[6], a[1], -t)
    _cross_add(g, 5, a[3], a[4], -t)
    _cross_add(g, 6, a[2], a[4], t)
    _cross_add(g, 6, a[1], a[5], -t)
    vol = 0.0
    for k in range(1, 7):
        vol += a[k, 0] * g[k, 0] + a[k, 1] * g[k, 1] + a[k, 2] * g[k, 2]
    vol *= 8.0 / 3.0
    inv = 0.0
    if vol != 0.0:
        inv = 1.0 / vol
    # dV/dx_I = sum_k dV/da_k GAMMA[k, I] / 8 = sum_k g_k GAMMA[k, I]
    for n in range(8):
        for i in range(3):
            s = 0.0
            for k in range(1, 7):
                s += GAMMA[k, n] * g[k, i]
            b[n, i] = s * inv
    return vol


@njit
def hughes_winget(sig, G):
    """Rotate a stress with the Hughes-Winget increment ``R = (I - W/2)^-1 (I + W/2)``.

    Parameters
    ----------
    sig : (6,) array
        Cauchy stress [Pa] (Voigt, tension positive), rotated in place: ``R sig R^T``.
    G : (3, 3) array
        Displacement-increment gradient ``d(dt v)/dx`` at the mid-step
        configuration [-]; its skew part W is the incremental spin.
    """
    _hw_rotate(sig, 0.25 * (G[2, 1] - G[1, 2]), 0.25 * (G[0, 2] - G[2, 0]),
               0.25 * (G[1, 0] - G[0, 1]))


@njit(inline="always")
def _hw_rotate(sig, h0, h1, h2):
    """``sig <- R sig R^T``, R the Cayley rotation of the half spin vector (h0, h1, h2)."""
    # Cayley: R = I + 2/(1+|h|^2) (H + H^2), H = [h]_x
    c = 2.0 / (1.0 + h0 * h0 + h1 * h1 + h2 * h2)
    R00 = 1.0 + c * (-(h1 * h1 + h2 * h2))
    R11 = 1.0 + c * (-(h0 * h0 + h2 * h2))
    R22 = 1.0 + c * (-(h0 * h0 + h1 * h1))
    R01 = c * (-h2 + h0 * h1)
    R10 = c * (h2 + h0 * h1)
    R02 = c * (h1 + h0 * h2)
    R20 = c * (-h1 + h0 * h2)
    R12 = c * (-h0 + h1 * h2)
    R21 = c * (h0 + h1 * h2)
    s00, s11, s22, s01, s12, s20 = sig[0], sig[1], sig[2], sig[3], sig[4], sig[5]
    # T = R S
    T00 = R00 * s00 + R01 * s01 + R02 * s20
    T01 = R00 * s01 + R01 * s11 + R02 * s12
    T02 = R00 * s20 + R01 * s12 + R02 * s22
    T10 = R10 * s00 + R11 * s01 + R12 * s20
    T11 = R10 * s01 + R11 * s11 + R12 * s12
    T12 = R10 * s20 + R11 * s12 + R12 * s22
    T20 = R20 * s00 + R21 * s01 + R22 * s20
    T21 = R20 * s01 + R21 * s11 + R22 * s12
    T22 = R20 * s20 + R21 * s12 + R22 * s22
    # S' = T R^T
    sig[0] = T00 * R00 + T01 * R01 + T02 * R02
    sig[1] = T10 * R10 + T11 * R11 + T12 * R12
    sig[2] = T20 * R20 + T21 * R21 + T22 * R22
    sig[3] = T00 * R10 + T01 * R11 + T02 * R12
    sig[4] = T10 * R20 + T11 * R21 + T12 * R22
    sig[5] = T20 * R00 + T21 * R01 + T22 * R02


@njit(inline="always")
def _lex_nodes(conn, e):
    """Nodes of element e in lexicographic corner order (i fastest): VTK 0 1 3 2 4 5 7 6."""
    return (conn[e, 0], conn[e, 1], conn[e, 3], conn[e, 2], conn[e, 4], conn[e, 5], conn[e, 7],
            conn[e, 6])


@njit(inline="always")
def _gather_modes(arr, conn, e, W, o):
    """Mode vectors ``W[o, k] = (1/8) sum_I GAMMA[k, I] arr[conn[e, I]]`` by a butterfly.

    The eight corner values are transformed by three sum/difference stages (the
    Walsh-Hadamard transform of the tensor-product basis 1, xi, eta, zeta, ...):
    72 additions instead of 192 multiply-adds.
    """
    n0, n1, n2, n3, n4, n5, n6, n7 = _lex_nodes(conn, e)
    for i in range(3):
        x0 = arr[n0, i]
        x1 = arr[n1, i]
        x2 = arr[n2, i]
        x3 = arr[n3, i]
        x4 = arr[n4, i]
        x5 = arr[n5, i]
        x6 = arr[n6, i]
        x7 = arr[n7, i]
        a0 = x0 + x1
        a1 = x1 - x0
        a2 = x2 + x3
        a3 = x3 - x2
        a4 = x4 + x5
        a5 = x5 - x4
        a6 = x6 + x7
        a7 = x7 - x6
        b0 = a0 + a2
        b1 = a1 + a3
        b2 = a2 - a0
        b3 = a3 - a1
        b4 = a4 + a6
        b5 = a5 + a7
        b6 = a6 - a4
        b7 = a7 - a5
        W[o, 0, i] = 0.125 * (b0 + b4)     # 1
        W[o, 1, i] = 0.125 * (b1 + b5)     # xi
        W[o, 2, i] = 0.125 * (b2 + b6)     # eta
        W[o, 6, i] = 0.125 * (b3 + b7)     # xi eta
        W[o, 3, i] = 0.125 * (b4 - b0)     # zeta
        W[o, 5, i] = 0.125 * (b5 - b1)     # zeta xi
        W[o, 4, i] = 0.125 * (b6 - b2)     # eta zeta
        W[o, 7, i] = 0.125 * (b7 - b3)     # xi eta zeta


@njit(inline="always")
def _corner_forces(fe, e, W, o):
    """Nodal values ``fe[8 e + I] = sum_k GAMMA[k, I] W[o, k]`` (inverse butterfly, VTK order I)."""
    b = 8 * e
    for i in range(3):
        # modes in lexicographic order p + 2 q + 4 r of xi^p eta^q zeta^r
        C0 = W[o, 0, i]
        C1 = W[o, 1, i]
        C2 = W[o, 2, i]
        C3 = W[o, 6, i]
        C4 = W[o, 3, i]
        C5 = W[o, 5, i]
        C6 = W[o, 4, i]
        C7 = W[o, 7, i]
        # zeta stage
        d0 = C0 - C4
        d1 = C1 - C5
        d2 = C2 - C6
        d3 = C3 - C7
        d4 = C0 + C4
        d5 = C1 + C5
        d6 = C2 + C6
        d7 = C3 + C7
        # eta stage
        e0 = d0 - d2
        e1 = d1 - d3
        e2 = d0 + d2
        e3 = d1 + d3
        e4 = d4 - d6
        e5 = d5 - d7
        e6 = d4 + d6
        e7 = d5 + d7
        # xi stage -> corners (lexicographic) -> VTK corners 0 1 3 2 4 5 7 6
        fe[b, i] = e0 - e1
        fe[b + 1, i] = e0 + e1
        fe[b + 3, i] = e2 - e3
        fe[b + 2, i] = e2 + e3
        fe[b + 4, i] = e4 - e5
        fe[b + 5, i] = e4 + e5
        fe[b + 7, i] = e6 - e7
        fe[b + 6, i] = e6 + e7


@njit
def _tangent_ratio(props, s0, sig, deps, floor):
    """The step's stress work over its elastic trial's, ``dsig:deps / (deps:C:deps)`` [-], in
    ``[floor, 1]`` (1 when the strain increment is zero): the tangent-scaled hourglass stiffness
    factor (docs/fe.md "Tangent-scaled hourglass stiffness"). ``C`` the isotropic elastic tensor of the bulk and shear moduli
    in ``props`` (:data:`~solver.fe.material.PROP_BULK`, :data:`~solver.fe.material.PROP_SHEAR`);
    ``s0`` the rotated start and ``sig`` the end stress [Pa], ``deps`` tensor components [-]."""
    tr = deps[0] + deps[1] + deps[2]
    dd = 0.0
    dw = 0.0
    for k in range(3):
        d = deps[k] - tr / 3.0
        dd += d * d + 2.0 * deps[k + 3] * deps[k + 3]
        dw += (sig[k] - s0[k]) * deps[k] + 2.0 * (sig[k + 3] - s0[k + 3]) * deps[k + 3]
    wel = props[PROP_BULK] * tr * tr + 2.0 * props[PROP_SHEAR] * dd
    if not wel > 0.0:
        return 1.0
    return min(1.0, max(floor, dw / wel))


@njit(inline="always")
def _zero_corners(fe, e):
    """No forces from element e (a bad element)."""
    for a in range(8 * e, 8 * e + 8):
        for i in range(3):
            fe[a, i] = 0.0


@njit(inline="always")
def _xadd(W, o, k, ia, p, q, s):
    """W[o, k] += s * (W[ia, p] x W[ia, q])."""
    W[o, k, 0] += s * (W[ia, p, 1] * W[ia, q, 2] - W[ia, p, 2] * W[ia, q, 1])
    W[o, k, 1] += s * (W[ia, p, 2] * W[ia, q, 0] - W[ia, p, 0] * W[ia, q, 2])
    W[o, k, 2] += s * (W[ia, p, 0] * W[ia, q, 1] - W[ia, p, 1] * W[ia, q, 0])


@njit(inline="always")
def _volume_gradient(W, ia, o):
    """``W[o, k] = (1/8) dV/da_k`` (k = 1..6) of the mode vectors ``a = W[ia]``; returns V."""
    for k in range(8):
        for i in range(3):
            W[o, k, i] = 0.0
    t = 1.0 / 3.0
    _xadd(W, o, 1, ia, 2, 3, 1.0)
    _xadd(W, o, 1, ia, 5, 6, -t)
    _xadd(W, o, 2, ia, 3, 1, 1.0)
    _xadd(W, o, 2, ia, 4, 6, t)
    _xadd(W, o, 3, ia, 1, 2, 1.0)
    _xadd(W, o, 3, ia, 4, 5, -t)
    _xadd(W, o, 4, ia, 6, 2, t)
    _xadd(W, o, 4, ia, 5, 3, -t)
    _xadd(W, o, 5, ia, 6, 1, -t)
    _xadd(W, o, 5, ia, 3, 4, -t)
    _xadd(W, o, 6, ia, 2, 4, t)
    _xadd(W, o, 6, ia, 1, 5, -t)
    vol = 0.0
    for k in range(1, 7):
        vol += W[ia, k, 0] * W[o, k, 0] + W[ia, k, 1] * W[o, k, 1] + W[ia, k, 2] * W[o, k, 2]
    return vol * (8.0 / 3.0)


# slots of the per-work-item scratch W (NSLOT, 8, 3)
S_AX, S_AV, S_CF, S_GM, S_GE, S_G, S_L = range(7)
NSLOT = 7


@njit(inline="always")
def element_force(e, nodes, mat, sig, state, hgs, j0i, v0, mscale, cp, upd, scr):
    """Advance element ``e`` by one increment and write its nodal forces.

    Parameters
    ----------
    e : int
        Element index.
    nodes : tuple (x, v, fe, conn)
        Node coordinates at the end of the increment x_{n+1} [m] and velocities
        v_{n+1/2} [m/s] (nn, 3); the per-element force buffer ``fe (8 ne, 3)`` [N]
        whose rows ``8 e .. 8 e + 7`` receive the element's internal forces on its
        nodes (VTK corner order; zero for a bad element); the connectivity (ne, 8).
    mat : tuple (props, M)
        Material parameters (NPROPS,) (``props[0]`` kind, ``props[1]`` density
        [kg/m^3]) and the P-wave modulus [Pa] (``wave_modulus(props)``).
    sig : (6,) array
        Cauchy stress [Pa], updated in place (rotated, then the material update).
    state : (NSTATE,) array
        Material state, updated in place by the material.
    hgs : (ne, NHG) array
        Stiffness hourglass forces [N], last viscous hourglass forces [N], last
        bulk-viscosity pressure [Pa] and accumulated hourglass work [J] (:data:`NHG`),
        row e updated in place.
    j0i : (ne, 3, 3) array
        Inverse of the reference Jacobian dX/dxi at the centre [1/m].
    v0 : float
        Reference volume [m^3].
    mscale : float
        Mass-scaling factor of the element's density (1 = none).
    cp : (NCP,) array
        Engine parameters (``C_*``).
    upd : numba function
        Material kernel ``update_stress``.
    scr : tuple (W, deps, F, out)
        Scratch: ``W (NSLOT, 8, 3)``, ``deps (6,)``, ``F (3, 3)``; ``out (5,)`` returns
        the [stress work, hourglass work, viscous work] increments [J], the critical
        time step of the element [s] (<= 0 flags a bad element, whose forces are
        zero) and its current volume [m^3].

    Notes
    -----
    Everything is done on the mode vectors ``a_k`` of the coordinates and
    ``a^v_k`` of the velocities: with ``g_k = (1/8) dV/da_k``,
    ``b_I = (1/V) sum_k GAMMA[k, I] g_k``, so the velocity gradient is
    ``L = (8/V) sum_k a^v_k (x) g_k``, ``sum_I b_I.b_I = (8/V^2) sum_k |g_k|^2``,
    the FB hourglass rates ``q_a = a^v_k - L a_k`` (k = 4..7) and the nodal
    forces ``f_I = sum_k GAMMA[k, I] c_k`` with ``c_k = -(sig - p_bv I) g_k +
    (P g_k) / V`` (``P_ij = sum_a Q_ai a_k,j``) and ``c_k -= Q_a / 8`` on the
    hourglass modes.
    """
    x, v, fe, conn = nodes
    props, M = mat
    W, deps, F, out = scr
    dt = cp[C_DT]
    _gather_modes(x, conn, e, W, S_AX)
    _gather_modes(v, conn, e, W, S_AV)
    # mid-step configuration: a^mid = a - dt/2 a^v (the map is linear in the nodes)
    for k in range(8):
        for i in range(3):
            W[S_CF, k, i] = W[S_AX, k, i] - 0.5 * dt * W[S_AV, k, i]
    vm = _volume_gradient(W, S_CF, S_GM)
    ve_ = _volume_gradient(W, S_AX, S_GE)
    out[4] = ve_
    if not (vm > 0.0 and ve_ > 0.0):
        out[3] = -1.0
        _zero_corners(fe, e)
        return
    # displacement-increment gradient G at the mid-step configuration, L at the end
    sm = 8.0 * dt / vm
    se = 8.0 / ve_
    for i in range(3):
        for j in range(3):
            s1 = 0.0
            s2 = 0.0
            for k in range(1, 7):
                s1 += W[S_AV, k, i] * W[S_GM, k, j]
                s2 += W[S_AV, k, i] * W[S_GE, k, j]
            W[S_G, i, j] = sm * s1
            W[S_L, i, j] = se * s2
    deps[0] = W[S_G, 0, 0]
    deps[1] = W[S_G, 1, 1]
    deps[2] = W[S_G, 2, 2]
    deps[3] = 0.5 * (W[S_G, 0, 1] + W[S_G, 1, 0])
    deps[4] = 0.5 * (W[S_G, 1, 2] + W[S_G, 2, 1])
    deps[5] = 0.5 * (W[S_G, 2, 0] + W[S_G, 0, 2])
    _hw_rotate(sig, 0.25 * (W[S_G, 2, 1] - W[S_G, 1, 2]), 0.25 * (W[S_G, 0, 2] - W[S_G, 2, 0]),
               0.25 * (W[S_G, 1, 0] - W[S_G, 0, 1]))
    s0 = (sig[0], sig[1], sig[2], sig[3], sig[4], sig[5])
    # deformation gradient at the centre: F = J(x) J(X)^-1, J[:, k] = a_{k+1}; the
    # neo-Hookean takes its stress from F, the cap its det F (dissipation per reference
    # volume); the linear elastic law ignores F
    if props[0] != 0.0:
        for i in range(3):
            for j in range(3):
                F[i, j] = (W[S_AX, 1, i] * j0i[e, 0, j] + W[S_AX, 2, i] * j0i[e, 1, j]
                           + W[S_AX, 3, i] * j0i[e, 2, j])
    else:
        for i in range(3):
            for j in range(3):
                F[i, j] = 1.0 if i == j else 0.0
    if cp[C_UPD] > 0.0:
        upd(props, sig, state, deps, F, dt)
    # stress work (trapezoid of the rotated start and the end stress) [J]
    ws = 0.0
    for k in range(3):
        ws += (s0[k] + sig[k]) * deps[k] + 2.0 * (s0[k + 3] + sig[k + 3]) * deps[k + 3]
    out[0] = 0.5 * ws * vm
    # wave speed at the (mass-scaled) current density; FB critical length
    rho = props[1] * mscale * v0 / ve_
    c = math.sqrt(M / rho)
    gg = 0.0
    for k in range(1, 7):
        gg += W[S_GE, k, 0] ** 2 + W[S_GE, k, 1] ** 2 + W[S_GE, k, 2] ** 2
    bb = 8.0 * gg / (ve_ * ve_)           # sum_I b_I . b_I [1/m^2]
    lfb = 1.0 / math.sqrt(2.0 * bb)       # 2 / omega_max = lfb / c
    lbv = math.sqrt(3.0) * lfb            # = h for a cube (bulk-viscosity length)
    # bulk viscosity pressure (compression positive) [Pa]
    pbv = 0.0
    xi = cp[C_BV1]
    trd = deps[0] + deps[1] + deps[2]
    if dt > 0.0:
        evd = trd / dt
        pbv = -cp[C_BV1] * rho * c * lbv * evd
        if evd < 0.0:
            pbv += rho * (cp[C_BV2] * lbv * evd) ** 2
            xi += cp[C_BV2] ** 2 * lbv * (-evd) / c
    out[2] = -0.5 * (hgs[e, 24] + pbv) * trd * vm    # trapezoid with the last pressure
    hgs[e, 24] = pbv
    out[3] = lfb / c * (math.sqrt(1.0 + xi * xi) - xi)
    if not (math.isfinite(sig[0] + sig[1] + sig[2] + sig[3] + sig[4] + sig[5])
            and math.isfinite(out[3])):
        out[3] = -1.0
        _zero_corners(fe, e)
        return
    # Flanagan-Belytschko hourglass control on the end-of-step configuration
    ks = cp[C_HGS] * M * ve_ * bb                      # stiffness [N/m]
    if cp[C_HGT] > 0.0 and props[PROP_KIND] == KIND_MDPC:     # the soil's plastic flow only
        ks *= _tangent_ratio(props, s0, sig, deps, cp[C_HGT])
    cv = cp[C_HGV] * rho * c * ve_ / lbv               # viscosity [N s/m] (V/l = h^2, cube)
    # P_ij = sum_a Q_ai a_k,j (in slot S_G, G is no longer needed)
    for i in range(3):
        for j in range(3):
            W[S_G, i, j] = 0.0
    for k in range(8):
        for i in range(3):
            W[S_CF, k, i] = 0.0
    whg = 0.0
    if ks > 0.0 or cv > 0.0:
        for al in range(4):
            k = 4 + al
            for i in range(3):
                q = W[S_AV, k, i] - (W[S_L, i, 0] * W[S_AX, k, 0] + W[S_L, i, 1] * W[S_AX, k, 1]
                                     + W[S_L, i, 2] * W[S_AX, k, 2])
                dq = ks * q * dt
                qs = hgs[e, 3 * al + i]
                qv = cv * q
                # trapezoid of the last and the new generalised force
                whg += (qs + 0.5 * dq + 0.5 * (hgs[e, 12 + 3 * al + i] + qv)) * q * dt
                hgs[e, 3 * al + i] = qs + dq
                hgs[e, 12 + 3 * al + i] = qv
                Q = qs + dq + qv
                W[S_CF, k, i] -= 0.125 * Q
                for j in range(3):
                    W[S_G, i, j] += Q * W[S_AX, k, j]
    out[1] = whg
    hgs[e, HG_WORK] += whg
    s00 = sig[0] - pbv
    s11 = sig[1] - pbv
    s22 = sig[2] - pbv
    inv = 1.0 / ve_
    for k in range(1, 7):
        g0 = W[S_GE, k, 0]
        g1 = W[S_GE, k, 1]
        g2 = W[S_GE, k, 2]
        W[S_CF, k, 0] += -(s00 * g0 + sig[3] * g1 + sig[5] * g2) \
            + inv * (W[S_G, 0, 0] * g0 + W[S_G, 0, 1] * g1 + W[S_G, 0, 2] * g2)
        W[S_CF, k, 1] += -(sig[3] * g0 + s11 * g1 + sig[4] * g2) \
            + inv * (W[S_G, 1, 0] * g0 + W[S_G, 1, 1] * g1 + W[S_G, 1, 2] * g2)
        W[S_CF, k, 2] += -(sig[5] * g0 + sig[4] * g1 + s22 * g2) \
            + inv * (W[S_G, 2, 0] * g0 + W[S_G, 2, 1] * g1 + W[S_G, 2, 2] * g2)
    _corner_forces(fe, e, W, S_CF)


@pjit(_SIG_FORCES)
def internal_forces(nodes, elems, mats, st, cp, upd):
    """Advance all elements by one increment and write their nodal forces (one parallel pass).

    Parameters
    ----------
    nodes : tuple (x, v, fe)
        Current coordinates x_{n+1} [m], velocities v_{n+1/2} [m/s] (nn, 3), and the
        per-element force buffer ``fe (8 ne, 3)`` [N] (rows ``8 e + I``: the force of
        element e on its corner I), overwritten. :func:`gather_forces` sums it per node.
    elems : tuple (conn, elem_mat, v0, j0inv, mscale)
        Connectivity (ne, 8), material index (ne,), reference volumes [m^3],
        reference inverse Jacobians (ne, 3, 3) [1/m], density scaling factors (ne,).
    mats : tuple (props_table, mwave)
        Material parameter table (nmat, NPROPS) and the materials' P-wave moduli
        (nmat,) [Pa].
    st : tuple (sig, state, hg, edt, vol)
        Stress (ne, 6) [Pa], material state (ne, NSTATE), hourglass forces (ne, NHG)
        [N], outputs: element critical time step (ne,) [s] (<= 0: bad element),
        current volume (ne,) [m^3].
    cp : (NCP,) array
        Engine parameters.
    upd : numba function
        Material kernel ``update_stress``.

    Returns
    -------
    (float, float, float, int)
        Increments of stress work, hourglass work and viscous (bulk) work [J] and the
        number of bad elements (inverted or non-finite).

    Notes
    -----
    Each element only writes its own rows of ``fe`` and of the element arrays, so
    the result does not depend on the number of threads or on the schedule (the
    work sums are reductions over the workers' partial sums, whose chunks depend on the
    schedule, and may differ in the last bits).
    """
    x, v, fe = nodes
    conn, elem_mat, v0, j0inv, mscale = elems
    sig, state, hg, edt, vol = st
    ptab, mwave = mats
    nd = (x, v, fe, conn)
    ws = 0.0
    wh = 0.0
    wv = 0.0
    nbad = 0
    ne = conn.shape[0]
    nchunk = (ne + CHUNK - 1) // CHUNK
    # Dynamic schedule: one worker per thread takes the next chunk of CHUNK elements from a
    # shared counter until none is left, so a thread that loses its core to another job
    # leaves its chunks to the others (numba's own split of a prange is static: one fixed
    # half per thread). Scratch rows per worker are allocated here, outside the parallel
    # region: inside it they are views without reference counting (docs/fe.md "Element").
    # The small per-worker rows (dk 48 B, fk 72 B, ok 40 B) are written for every element: packed
    # side by side, two workers' rows would share a 64-byte cache line, which then ping-pongs
    # between the cores (false sharing). Worker w takes row w * _PAD, so rows of different
    # workers are at least _PAD rows (>= 320 B) apart.
    nw = max(1, min(int(cp[C_NW]), nchunk))
    nxt = np.zeros(_PAD, dtype=np.int64)
    wk = np.zeros((nw, NSLOT, 8, 3))
    dk = np.zeros((nw * _PAD, 6))
    fk = np.zeros((nw * _PAD, 3, 3))
    ok = np.zeros((nw * _PAD, 5))
    part = np.zeros((nw * _PAD, 4))
    for w in prange(nw):
        r = w * _PAD
        out = ok[r]
        scr = (wk[w], dk[r], fk[r], out)
        lws = 0.0
        lwh = 0.0
        lwv = 0.0
        lbad = 0
        ch = _fetch_add(nxt, 1)
        while ch < nchunk:
            e0 = ch * CHUNK
            e1 = min(e0 + CHUNK, ne)
            for e in range(e0, e1):
                km = elem_mat[e]
                element_force(e, nd, (ptab[km], mwave[km]), sig[e], state[e], hg, j0inv,
                              v0[e], mscale[e], cp, upd, scr)
                edt[e] = out[3]
                vol[e] = out[4]
                if out[3] <= 0.0:
                    lbad += 1
                else:
                    lws += out[0]
                    lwh += out[1]
                    lwv += out[2]
            ch = _fetch_add(nxt, 1)
        part[r, 0] = lws
        part[r, 1] = lwh
        part[r, 2] = lwv
        part[r, 3] = lbad
    for w in range(nw):
        ws += part[w * _PAD, 0]
        wh += part[w * _PAD, 1]
        wv += part[w * _PAD, 2]
        nbad += int(part[w * _PAD, 3])
    return ws, wh, wv, nbad


@njit
def node_force(fe, nptr, nent, n, i):
    """Internal force [N] on dof i of node n: the element contributions in map order."""
    s = 0.0
    for k in range(nptr[n], nptr[n + 1]):
        s += fe[nent[k], i]
    return s


@pjit
def gather_forces(fe, nmap, f):
    """Sum the per-element forces at the nodes: ``f[n] = sum fe[rows of n]`` (overwrites f).

    Parameters
    ----------
    fe : (8 ne, 3) array
        Per-element nodal forces [N] (:func:`internal_forces`).
    nmap : tuple (nptr, nent)
        Node -> element-corner map (:func:`node_element_map`).
    f : (nn, 3) array
        Output nodal forces [N].

    Each node sums its contributions in the fixed order of the map, so ``f`` is
    bit-identical whatever the thread count.
    """
    nptr, nent = nmap
    for n in prange(f.shape[0]):
        for i in range(3):
            f[n, i] = node_force(fe, nptr, nent, n, i)


def node_element_map(conn, nn):
    """Node -> element-corner map (CSR) of a connectivity.

    Parameters
    ----------
    conn : (ne, 8) int array
        Connectivity.
    nn : int
        Number of nodes.

    Returns
    -------
    nptr : (nn + 1,) int64 array
        Node n's entries are ``nent[nptr[n]:nptr[n + 1]]``.
    nent : (8 ne,) int64 array
        Rows ``8 e + I`` of the per-element force buffer (element e, corner I), in
        increasing element order for each node.

    >>> nptr, nent = node_element_map(np.array([[0, 1, 2, 3, 4, 5, 6, 7],
    ...                                         [1, 8, 9, 2, 5, 10, 11, 6]]), 12)
    >>> nent[nptr[1]:nptr[2]].tolist()     # node 1: corner 1 of element 0, corner 0 of 1
    [1, 8]
    """
    flat = np.asarray(conn, dtype=np.int64).ravel()
    nent = np.argsort(flat, kind="stable").astype(np.int64)
    nptr = np.zeros(int(nn) + 1, dtype=np.int64)
    np.cumsum(np.bincount(flat, minlength=int(nn)), out=nptr[1:])
    return nptr, nent


def reference_jacobian_inverse(X, conn):
    """Inverse of the reference Jacobian dX/dxi at each element centre, ``(ne, 3, 3)`` [1/m].

    Row k of the result multiplies the current ``a_{k+1}`` in ``F = J(x) J(X)^-1``.
    """
    xe = X[conn]
    a = np.einsum("kI,eIi->eki", GAMMA[1:4], xe) / 8.0     # (ne, 3, 3): a_k[i]
    J = np.transpose(a, (0, 2, 1))                          # J[:, i, k] = a_k[i]
    return np.ascontiguousarray(np.linalg.inv(J))
