"""The one place that sets the numba jit options of the package.

All kernels are compiled with ``cache=True`` (so a warm start is fast),
``nogil=True`` and ``error_model='numpy'`` (a division by zero gives inf/nan,
never a Python exception inside a kernel).  Kernels take explicit float64
signatures where they are scalar; array kernels are compiled lazily once.
"""

import numba

__all__ = ["JIT_OPTIONS", "NORT_OPTIONS", "FASTMATH_ITER", "njit", "pjit", "kjit"]

JIT_OPTIONS = dict(cache=True, nogil=True, error_model="numpy", fastmath=False)

#: Added for the allocation-free scalar kernels that an engine calls once per element (the
#: material laws): numba's runtime (NRT) off.  Their array arguments are then not
#: reference-counted; each count is an atomic operation on the parent array's header (measured
#: ~50 ns per material call, and a cache line that the threads of a parallel loop over views of
#: one array contend for).  An allocation in such a kernel is a compile error.  (``_nrt`` is a
#: numba target option that is not part of its documented API; tested with numba 0.68.)
NORT_OPTIONS = dict(_nrt=False)

#: Added: the fastmath subset for iteration kernels (root solvers of the material return mapping),
#: passed as ``fastmath=FASTMATH_ITER``: reassociation, contraction (FMA), reciprocal and
#: approximate functions, no signed zeros; never 'nnan'/'ninf', so NaN detection keeps working.
FASTMATH_ITER = {"nsz", "arcp", "contract", "afn", "reassoc"}


def njit(*args, **kw):
    """``numba.njit`` with the package options (extra keywords override)."""
    opts = dict(JIT_OPTIONS)
    opts.update(kw)
    return numba.njit(*args, **opts)


def kjit(*args, **kw):
    """``numba.njit`` with the package options and :data:`NORT_OPTIONS` (scalar kernels that
    never allocate and take arrays only as arguments)."""
    opts = dict(JIT_OPTIONS)
    opts.update(NORT_OPTIONS)
    opts.update(kw)
    return numba.njit(*args, **opts)


def pjit(*args, **kw):
    """Parallel ``numba.njit`` (for ``prange`` array kernels)."""
    opts = dict(JIT_OPTIONS)
    opts.update(kw)
    opts["parallel"] = True
    return numba.njit(*args, **opts)
