"""The one place that sets the numba jit options of the package.

All kernels are compiled with ``cache=True`` (so a warm start is fast),
``nogil=True`` and ``error_model='numpy'`` (a division by zero gives inf/nan,
never a Python exception inside a kernel).  Kernels take explicit float64
signatures where they are scalar; array kernels are compiled lazily once.
"""

import numba

__all__ = ["JIT_OPTIONS", "njit", "pjit"]

JIT_OPTIONS = dict(cache=True, nogil=True, error_model="numpy", fastmath=False)


def njit(*args, **kw):
    """``numba.njit`` with the package options (extra keywords override)."""
    opts = dict(JIT_OPTIONS)
    opts.update(kw)
    return numba.njit(*args, **opts)


def pjit(*args, **kw):
    """Parallel ``numba.njit`` (for ``prange`` array kernels)."""
    opts = dict(JIT_OPTIONS)
    opts.update(kw)
    opts["parallel"] = True
    return numba.njit(*args, **opts)
