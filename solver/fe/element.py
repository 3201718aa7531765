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
:func:`element_force`) -> the array kernel :func:`internal_forces` (``prange``
over the elements of one colour, so the scatter of element forces to nodes has
no race) -> :mod:`solver.fe.explicit`.  The material kernels are passed in
(``update_stress(props, sig, state, deps, F, dt)`` and ``wave_modulus(props)``
of :mod:`solver.fe.material`), so the engine compiles against whatever kernel
pair it is given.

Engine parameter vector ``cp`` (float64, length :data:`NCP`), indices ``C_*``:
``C_DT`` time step [s] of the increment being applied, ``C_BV1``/``C_BV2``
linear/quadratic bulk viscosity coefficients, ``C_HGS``/``C_HGV`` hourglass
stiffness/viscosity coefficients, ``C_UPD`` 1 to call the material (0: forces of the
current stress only, used for the initial state).

Stress ``sig (ne, 6)`` Cauchy [Pa], tension positive, Voigt
``[xx, yy, zz, xy, yz, zx]``; strain increments ``deps`` tensor components.
"""

import math

import numpy as np
from numba import prange, types

from .._jit import njit, pjit

__all__ = ["SIG_UPDATE", "SIG_WAVE", "material_kernels", "NCP", "C_DT", "C_BV1", "C_BV2", "C_HGS", "C_HGV", "C_UPD", "NHG", "CHUNK",
           "hex_gradient", "hughes_winget", "element_force", "internal_forces",
           "reference_jacobian_inverse", "colour_order"]

C_DT, C_BV1, C_BV2, C_HGS, C_HGV, C_UPD = range(6)
NCP = 8
#: generalised hourglass forces per element (4 modes x 3 directions)
NHG = 12
#: elements per parallel work item (scratch arrays are allocated once per item)
CHUNK = 64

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
_FT_WAVE = types.FunctionType(SIG_WAVE)
_SIG_FORCES = types.Tuple((types.float64, types.float64, types.float64, types.int64))(
    types.UniTuple(_f2, 3), types.Tuple((_i2, _i1, _i1, _i1, _f1, _f3, _f1)), _f2,
    types.Tuple((_f2, _f2, _f2, _f1, _f1)), _f1, _FT_UPDATE, _FT_WAVE)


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
    # half spin vector w/2 of W = skew(G): W_ij = (G_ij - G_ji)/2, W = [w]_x
    h0 = 0.25 * (G[2, 1] - G[1, 2])
    h1 = 0.25 * (G[0, 2] - G[2, 0])
    h2 = 0.25 * (G[1, 0] - G[0, 1])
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


@njit
def _scratch():
    """Scratch arrays of :func:`element_force` (allocated once per work item)."""
    return (np.zeros((8, 3)), np.zeros((8, 3)), np.zeros((8, 3)), np.zeros((8, 3)),
            np.zeros((3, 3)), np.zeros((7, 3)), np.zeros(6), np.zeros(8), np.zeros(6),
            np.zeros((3, 3)), np.zeros((8, 3)), np.zeros(5))


@njit
def element_force(e, xe, ve, props, sig, state, hgs, j0i, v0, mscale, cp, upd, wmod, scr):
    """Advance one element by one increment and compute its nodal forces.

    Parameters
    ----------
    xe : (8, 3) array
        Node coordinates at the end of the increment x_{n+1} [m].
    ve : (8, 3) array
        Node velocities v_{n+1/2} [m/s].
    props : (NPROPS,) array
        Material parameters (``props[0]`` kind, ``props[1]`` density [kg/m^3]).
    sig : (6,) array
        Cauchy stress [Pa], updated in place (rotated, then the material update).
    state : (NSTATE,) array
        Material state, updated in place by the material.
    e : int
        Element index (row of ``hgs`` and ``j0i``).
    hgs : (ne, 12) array
        Generalised stiffness hourglass forces [N], row e updated in place.
    j0i : (ne, 3, 3) array
        Inverse of the reference Jacobian dX/dxi at the centre [1/m].
    v0 : float
        Reference volume [m^3].
    mscale : float
        Mass-scaling factor of the element's density (1 = none).
    cp : (NCP,) array
        Engine parameters (``C_*``).
    upd, wmod : numba functions
        Material kernels ``update_stress`` and ``wave_modulus``.
    scr : tuple of arrays
        Scratch ``(a, bm, be, xm, G, gs, sp, gam, deps, F, fe, out)`` (see
        :func:`_scratch`); ``fe (8, 3)`` returns the element nodal forces [N]
        (internal force with its sign: f = -int B^T sig dV) and ``out (5,)``
        the [stress work, hourglass work, viscous work] increments [J], the critical
        time step of the element [s] (<= 0 flags a bad element) and its current
        volume [m^3].
    """
    dt = cp[C_DT]
    a, bm, be, xm, G, gs, sp, gam, deps, F, fe, out = scr
    for n in range(8):
        for i in range(3):
            xm[n, i] = xe[n, i] - 0.5 * dt * ve[n, i]
    vm = hex_gradient(xm, a, gs, bm)
    ve_ = hex_gradient(xe, a, gs, be)   # a now holds the end-of-step mode vectors
    out[4] = ve_
    if not (vm > 0.0 and ve_ > 0.0):
        out[3] = -1.0
        return
    # displacement-increment gradient at the mid-step configuration
    for i in range(3):
        for j in range(3):
            s = 0.0
            for n in range(8):
                s += ve[n, i] * bm[n, j]
            G[i, j] = dt * s
    deps[0] = G[0, 0]
    deps[1] = G[1, 1]
    deps[2] = G[2, 2]
    deps[3] = 0.5 * (G[0, 1] + G[1, 0])
    deps[4] = 0.5 * (G[1, 2] + G[2, 1])
    deps[5] = 0.5 * (G[2, 0] + G[0, 2])
    hughes_winget(sig, G)
    for k in range(6):
        sp[k] = sig[k]
    # deformation gradient at the centre: F = J(x) J(X)^-1, J[:, k] = a_{k+1}
    if props[0] == 1.0:
        for i in range(3):
            for j in range(3):
                F[i, j] = (a[1, i] * j0i[e, 0, j] + a[2, i] * j0i[e, 1, j]
                           + a[3, i] * j0i[e, 2, j])
    else:
        for i in range(3):
            for j in range(3):
                F[i, j] = 1.0 if i == j else 0.0
    if cp[C_UPD] > 0.0:
        upd(props, sig, state, deps, F, dt)
    # stress work (trapezoid of the rotated start and the end stress) [J]
    ws = 0.0
    for k in range(3):
        ws += (sp[k] + sig[k]) * deps[k] + 2.0 * (sp[k + 3] + sig[k + 3]) * deps[k + 3]
    out[0] = 0.5 * ws * vm
    # wave speed of the (mass-scaled) current density, critical length (FB 1981 bound)
    M = wmod(props)
    rho = props[1] * mscale * v0 / ve_
    c = math.sqrt(M / rho)
    bb = 0.0
    for n in range(8):
        bb += be[n, 0] * be[n, 0] + be[n, 1] * be[n, 1] + be[n, 2] * be[n, 2]
    lfb = 1.0 / math.sqrt(2.0 * bb)       # 2 / omega_max = lfb / c
    lbv = math.sqrt(3.0) * lfb            # = h for a cube (bulk-viscosity length)
    # bulk viscosity pressure (compression positive) [Pa]
    evd = 0.0
    pbv = 0.0
    xi = cp[C_BV1]
    if dt > 0.0:
        evd = (deps[0] + deps[1] + deps[2]) / dt
        pbv = -cp[C_BV1] * rho * c * lbv * evd
        if evd < 0.0:
            pbv += rho * (cp[C_BV2] * lbv * evd) ** 2
            xi += cp[C_BV2] ** 2 * lbv * (-evd) / c
    out[1] = 0.0
    out[2] = pbv * (-(deps[0] + deps[1] + deps[2])) * vm
    out[3] = lfb / c * (math.sqrt(1.0 + xi * xi) - xi)
    s00 = sig[0] - pbv
    s11 = sig[1] - pbv
    s22 = sig[2] - pbv
    for n in range(8):
        b0, b1, b2 = be[n, 0], be[n, 1], be[n, 2]
        fe[n, 0] = -ve_ * (s00 * b0 + sig[3] * b1 + sig[5] * b2)
        fe[n, 1] = -ve_ * (sig[3] * b0 + s11 * b1 + sig[4] * b2)
        fe[n, 2] = -ve_ * (sig[5] * b0 + sig[4] * b1 + s22 * b2)
    # Flanagan-Belytschko hourglass control on the end-of-step configuration
    ks = cp[C_HGS] * M * ve_ * bb                      # stiffness [N/m]
    cv = cp[C_HGV] * rho * c * ve_ ** (2.0 / 3.0)      # viscosity [N s/m]
    whg = 0.0
    if ks > 0.0 or cv > 0.0:
        for al in range(4):
            k = 4 + al
            for n in range(8):
                gam[n] = 0.125 * GAMMA[k, n] - (a[k, 0] * be[n, 0] + a[k, 1] * be[n, 1]
                                                + a[k, 2] * be[n, 2])
            for i in range(3):
                q = 0.0
                for n in range(8):
                    q += ve[n, i] * gam[n]
                dq = ks * q * dt
                qs = hgs[e, 3 * al + i]
                whg += (qs + 0.5 * dq + cv * q) * q * dt   # mid-increment stiffness + viscous
                qf = qs + dq + cv * q
                hgs[e, 3 * al + i] = qs + dq
                for n in range(8):
                    fe[n, i] -= qf * gam[n]
    out[1] = whg
    if not (math.isfinite(sig[0] + sig[1] + sig[2] + sig[3] + sig[4] + sig[5])
            and math.isfinite(out[3])):
        out[3] = -1.0


@pjit(_SIG_FORCES)
def internal_forces(nodes, elems, mats, st, cp, upd, wmod):
    """Advance all elements by one increment and assemble the internal forces.

    Parameters
    ----------
    nodes : tuple (x, v, f)
        Current coordinates x_{n+1} [m], velocities v_{n+1/2} [m/s] (nn, 3), and the
        internal-force array f (nn, 3) [N] the element forces are added to.
    elems : tuple (conn, elem_mat, order, cptr, v0, j0inv, mscale)
        Connectivity (ne, 8), material index (ne,), elements sorted by colour (ne,)
        with colour pointers (ncol+1,), reference volumes [m^3], reference inverse
        Jacobians (ne, 3, 3) [1/m], density scaling factors (ne,).
    mats : (nmat, NPROPS) array
        Material parameter table.
    st : tuple (sig, state, hg, edt, vol)
        Stress (ne, 6) [Pa], material state (ne, NSTATE), hourglass forces (ne, 12)
        [N], outputs: element critical time step (ne,) [s] (<= 0: bad element),
        current volume (ne,) [m^3].
    cp : (NCP,) array
        Engine parameters.
    upd, wmod : numba functions
        Material kernels.

    Returns
    -------
    (float, float, float, int)
        Increments of stress work, hourglass work and viscous (bulk) work [J] and the
        number of bad elements (inverted or non-finite).
    """
    x, v, f = nodes
    conn, elem_mat, order, cptr, v0, j0inv, mscale = elems
    sig, state, hg, edt, vol = st
    ws = 0.0
    wh = 0.0
    wv = 0.0
    nbad = 0
    ncol = cptr.shape[0] - 1
    for col in range(ncol):
        lo = cptr[col]
        n_el = cptr[col + 1] - lo
        nchunk = (n_el + CHUNK - 1) // CHUNK
        for ch in prange(nchunk):
            xe = np.empty((8, 3))
            ve = np.empty((8, 3))
            scr = _scratch()
            fe = scr[10]
            out = scr[11]
            e0 = lo + ch * CHUNK
            e1 = min(e0 + CHUNK, lo + n_el)
            for ie in range(e0, e1):
                e = order[ie]
                for n in range(8):
                    nd = conn[e, n]
                    for i in range(3):
                        xe[n, i] = x[nd, i]
                        ve[n, i] = v[nd, i]
                element_force(e, xe, ve, mats[elem_mat[e]], sig[e], state[e], hg, j0inv,
                              v0[e], mscale[e], cp, upd, wmod, scr)
                edt[e] = out[3]
                vol[e] = out[4]
                if out[3] <= 0.0:
                    nbad += 1
                    continue
                ws += out[0]
                wh += out[1]
                wv += out[2]
                for n in range(8):
                    nd = conn[e, n]
                    for i in range(3):
                        f[nd, i] += fe[n, i]
    return ws, wh, wv, nbad


def reference_jacobian_inverse(X, conn):
    """Inverse of the reference Jacobian dX/dxi at each element centre, ``(ne, 3, 3)`` [1/m].

    Row k of the result multiplies the current ``a_{k+1}`` in ``F = J(x) J(X)^-1``.
    """
    xe = X[conn]
    a = np.einsum("kI,eIi->eki", GAMMA[1:4], xe) / 8.0     # (ne, 3, 3): a_k[i]
    J = np.transpose(a, (0, 2, 1))                          # J[:, i, k] = a_k[i]
    return np.ascontiguousarray(np.linalg.inv(J))


def colour_order(colours):
    """Elements sorted by colour and the colour pointers ``(order, cptr)``."""
    colours = np.asarray(colours, dtype=np.int64)
    order = np.argsort(colours, kind="stable").astype(np.int64)
    counts = np.bincount(colours)
    cptr = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    return order, cptr
