"""Fused kernels of the subcycled tire's substep providers (docs/fe_rolling.md "Run times").

A subcycled tire takes ``N`` substeps per soil step, and at each substep three providers act:
the inflation pressure, the tread-soil :class:`~solver.fe.contact.SurfaceContact` and the rim tie
(:class:`~solver.fe.tire.RimTie`). Their numerical work is small (a few thousand nodes); what cost
was the NumPy glue around their kernels (fancy indexing, ``np.add.at``, ``np.cross``, temporary
arrays: about 0.5 ms a substep). The kernels here do the same arithmetic in the same order in one
compiled call per provider, so the results are bit-identical to the NumPy path they replace
(tested: ``tests/test_fe_tiresoil.py``, fused against unfused on the tiny rolling model).

Layering (the package's rule): scalar kernels (:func:`pairwise_sum`, the per-node loops) ->
array kernels (:func:`surface_step`, :func:`tie_forces`, :func:`moved_beyond`, :func:`lowest`)
-> the providers' ``apply`` methods, which call them when their class attribute ``FUSED`` is
True (the default; False runs the NumPy reference path).

The sums that the NumPy path takes with ``np.sum`` over a whole array use NumPy's pairwise
summation (blocks of 8 partial sums up to 128 items, halves above); :func:`pairwise_sum`
reproduces it, so the contact's work and the tie's stored energy are bit-identical too.
"""

import numpy as np

from .._jit import njit
from .contact import _surface_scatter, surface_contact_array_serial

__all__ = ["pairwise_sum", "moved_beyond", "surface_step", "tie_forces", "lowest"]

#: NumPy's block size of the pairwise summation (``PW_BLOCKSIZE`` in its loops).
_PW_BLOCK = 128


@njit
def _block_sum(a, lo, n):
    """NumPy's pairwise sum of ``a[lo:lo + n]`` for ``n <= 128`` (eight partial sums)."""
    if n < 8:
        s = 0.0
        for i in range(lo, lo + n):
            s += a[i]
        return s
    r0, r1, r2, r3 = a[lo], a[lo + 1], a[lo + 2], a[lo + 3]
    r4, r5, r6, r7 = a[lo + 4], a[lo + 5], a[lo + 6], a[lo + 7]
    i = 8
    m = n - n % 8
    while i < m:
        r0 += a[lo + i]
        r1 += a[lo + i + 1]
        r2 += a[lo + i + 2]
        r3 += a[lo + i + 3]
        r4 += a[lo + i + 4]
        r5 += a[lo + i + 5]
        r6 += a[lo + i + 6]
        r7 += a[lo + i + 7]
        i += 8
    s = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        s += a[lo + i]
        i += 1
    return s


@njit
def pairwise_sum(a, lo, n):
    """Sum of ``a[lo:lo + n]`` (1-D float64) in NumPy's pairwise order: blocks of at most 128
    items summed by :func:`_block_sum`, larger ranges split at ``n2 = n // 2 - (n // 2) % 8`` and
    the halves added (an explicit stack: numba's cache does not take recursive kernels).

    >>> import numpy as np
    >>> a = np.random.default_rng(1).normal(size=1001)
    >>> bool(pairwise_sum(a, 0, a.size) == np.sum(a))
    True
    """
    if n <= _PW_BLOCK:
        return _block_sum(a, lo, n)
    st_lo = np.empty(64, np.int64)
    st_n = np.empty(64, np.int64)
    st_stage = np.zeros(64, np.int64)
    st_val = np.zeros(64)
    st_lo[0], st_n[0], st_stage[0] = lo, n, 0
    sp = 1
    ret = 0.0
    while sp > 0:
        top = sp - 1
        m = st_n[top]
        if st_stage[top] == 0:
            if m <= _PW_BLOCK:
                ret = _block_sum(a, st_lo[top], m)
                sp -= 1
                continue
            n2 = m // 2
            n2 -= n2 % 8
            st_stage[top] = 1
            st_lo[sp], st_n[sp], st_stage[sp] = st_lo[top], n2, 0
            sp += 1
        elif st_stage[top] == 1:
            st_val[top] = ret
            n2 = m // 2
            n2 -= n2 % 8
            st_stage[top] = 2
            st_lo[sp], st_n[sp], st_stage[sp] = st_lo[top] + n2, m - n2, 0
            sp += 1
        else:
            ret = st_val[top] + ret
            sp -= 1
    return ret


@njit
def moved_beyond(x, nodes, x_ref, lim2):
    """True if a node of ``nodes`` moved by more than ``sqrt(lim2)`` [m] from ``x_ref (n, 3)``."""
    worst = 0.0
    for j in range(nodes.shape[0]):
        i = nodes[j]
        d0 = x[i, 0] - x_ref[j, 0]
        d1 = x[i, 1] - x_ref[j, 1]
        d2 = x[i, 2] - x_ref[j, 2]
        worst = max(worst, d0 * d0 + d1 * d1 + d2 * d2)
    return worst > lim2


@njit
def surface_step(x, v, passes, par, nodes, F, f, prev, work_buf, res, acc):
    """One :meth:`~solver.fe.contact.SurfaceContact.apply` after its search: both passes, the
    scatter, the forces added to ``f`` and the bookkeeping, in the NumPy path's order.

    Parameters
    ----------
    x, v : ndarray (nn, 3)
        Node positions [m] and velocities [m/s].
    passes : tuple of tuples
        Per pass ``(slaves, faces, ptr, cand, kslave, kface, ft, out)`` (the arrays of
        :func:`~solver.fe.contact.surface_contact_array`; ``ft`` and ``out`` updated).
    par : ndarray (4,)
        ``penalty_factor, tangent_ratio, mu, h``.
    nodes : ndarray (nc,) int64
        Every node the contact can push (sorted).
    F : ndarray (nn, 3)
        Scratch force field (its rows ``nodes`` are overwritten).
    f : ndarray (nn, 3)
        The engine's force array [N] (the contact forces are added).
    prev : tuple (f_prev, x_prev, have_prev)
        ``(nc, 3)`` forces and positions of the nodes at the last call (overwritten) and a
        ``(1,)`` flag array (> 0: they hold the last call's values).
    work_buf : ndarray (3 nc,)
        Scratch for the work increment's terms.
    res : ndarray (8,)
        Scratch of :func:`~solver.fe.contact._surface_scatter`.
    acc : ndarray (9,)
        Output: force of surface b on surface a (3) [N], the accumulated friction dissipation
        [J] (input: its value before the call; each pass's increment added in turn),
        stored spring energy [J], normal force [N], largest penetration [m], slaves in
        contact, work increment of the contact forces [J].
    """
    f_prev, x_prev, have = prev
    nc = nodes.shape[0]
    for j in range(nc):
        i = nodes[j]
        F[i, 0] = 0.0
        F[i, 1] = 0.0
        F[i, 2] = 0.0
    fa0 = fa1 = fa2 = 0.0
    fric = acc[3]
    elastic = 0.0
    fn = 0.0
    pen = 0.0
    ncon = 0
    for k in range(len(passes)):
        slaves, faces, ptr, cand, kslave, kface, ft, out = passes[k]
        surface_contact_array_serial(x, v, slaves, faces, ptr, cand, kslave, kface, par, ft, out)
        _surface_scatter(slaves, faces, out, F, res)
        if k == 0:
            fa0 += res[0]
            fa1 += res[1]
            fa2 += res[2]
        else:                              # pass 2's slaves are surface b
            fa0 += -res[0]
            fa1 += -res[1]
            fa2 += -res[2]
        fric += res[3]
        elastic += res[4]
        fn += res[5]
        pen = max(pen, res[6])
        ncon += int(res[7])
    first = have[0] <= 0.0
    for j in range(nc):
        i = nodes[j]
        for d in range(3):
            fnow = F[i, d]
            f[i, d] += fnow
            if not first:
                work_buf[3 * j + d] = (f_prev[j, d] + fnow) * (x[i, d] - x_prev[j, d])
            x_prev[j, d] = x[i, d]
            f_prev[j, d] = fnow
    dw = 0.0 if first else 0.5 * pairwise_sum(work_buf, 0, 3 * nc)
    have[0] = 1.0
    acc[0], acc[1], acc[2] = fa0, fa1, fa2
    acc[3], acc[4], acc[5], acc[6], acc[7], acc[8] = fric, elastic, fn, pen, float(ncon), dw


@njit
def tie_forces(x, nodes, target, c, k, f, fn, buf, F):
    """The rim tie's springs ``k_i (target_i - x_i)`` added to ``f`` and their wrench on the rim.

    Parameters
    ----------
    x : ndarray (nn, 3)
        Node positions [m].
    nodes : ndarray (ns,) int64
        Tied nodes.
    target : ndarray (ns, 3)
        Their anchors in world coordinates [m].
    c : ndarray (3,)
        The rim's reference point [m] (moments about it).
    k : ndarray (ns,)
        Spring stiffnesses [N/m].
    f : ndarray (nn, 3)
        The engine's force array [N] (the spring forces added).
    fn : ndarray (ns, 3)
        Output: the spring force on each node [N].
    buf : ndarray (ns,)
        Scratch.
    F : ndarray (6,)
        Output: the tire's force and moment on the rim [N, N m] (``-sum fn``, ``-sum arm x fn``).

    Returns
    -------
    float
        The energy stored in the springs [J].
    """
    ns = nodes.shape[0]
    for j in range(ns):
        i = nodes[j]
        d0 = target[j, 0] - x[i, 0]
        d1 = target[j, 1] - x[i, 1]
        d2 = target[j, 2] - x[i, 2]
        fn[j, 0] = k[j] * d0
        fn[j, 1] = k[j] * d1
        fn[j, 2] = k[j] * d2
        buf[j] = k[j] * (d0 * d0 + d1 * d1 + d2 * d2)
    s0 = s1 = s2 = 0.0
    m0 = m1 = m2 = 0.0
    for j in range(ns):
        i = nodes[j]
        f[i, 0] += fn[j, 0]
        f[i, 1] += fn[j, 1]
        f[i, 2] += fn[j, 2]
        a0 = target[j, 0] - c[0]
        a1 = target[j, 1] - c[1]
        a2 = target[j, 2] - c[2]
        s0 += fn[j, 0]
        s1 += fn[j, 1]
        s2 += fn[j, 2]
        m0 += a1 * fn[j, 2] - a2 * fn[j, 1]
        m1 += a2 * fn[j, 0] - a0 * fn[j, 2]
        m2 += a0 * fn[j, 1] - a1 * fn[j, 0]
    F[0], F[1], F[2] = -s0, -s1, -s2
    F[3], F[4], F[5] = -m0, -m1, -m2
    return 0.5 * pairwise_sum(buf, 0, ns)


@njit
def lowest(x, nodes, axis):
    """The smallest coordinate ``axis`` of the nodes [m]."""
    z = np.inf
    for j in range(nodes.shape[0]):
        z = min(z, x[nodes[j], axis])
    return z
