"""Public evaluation of MF tables: :func:`evaluate` (arrays) and :class:`MFContact` (FMU mode 2).

Look-up scheme (docs/mf.md, "Interpolation"):

* At every node (inflation p_j, load L_k) the normalised curves are
  ``fx = MF_x(slip) G_x(alpha; slip)``, ``fy = MF_y(alpha) G_y(slip; alpha)``,
  ``mz = MF_m(alpha) G_m(slip; alpha)`` (eq. 4.23/5.20 times the MF 5.2-style
  weighting).
* Between nodes the *curves* (not the coefficients, which are not unique) are
  interpolated linearly in load within each pressure level, then linearly in
  pressure.  The result at any slip lies between the neighbouring nodes' values,
  so it is monotone in load and pressure wherever the node data are.
* Outside the table's load or pressure range the nearest node is used
  (clamped, never extrapolated) and the result is flagged.
* The vertical law of a level is ln F as a monotone cubic Hermite function of
  ln d through the nodes (d_k, L_k) with the nodes' local exponents n_k as
  slopes: it reproduces a single power law F = a d^n exactly, passes through
  every node, and continues as the end nodes' power laws outside.
"""

from dataclasses import dataclass

import numpy as np

from ..errors import KimaValueError
from . import kernels as K
from .table import MFTable

__all__ = ["MFResult", "evaluate", "MFContact", "FLAG_CLAMPED", "FLAG_NO_CONTACT"]

FLAG_CLAMPED = K.FLAG_CLAMPED
FLAG_NO_CONTACT = K.FLAG_NO_CONTACT


@dataclass
class MFResult:
    """Result of :func:`evaluate` (arrays broadcast from the inputs, or floats).

    Attributes
    ----------
    Fx, Fy : ndarray
        Longitudinal and lateral force [N].
    Mz : ndarray
        Moment about z [N m].
    sinkage : ndarray
        Soil sinkage [m] at the load (the table's soil law; no slip sinkage).
    clamped : ndarray of bool
        Load or inflation outside the table (nearest node used).
    """

    Fx: np.ndarray
    Fy: np.ndarray
    Mz: np.ndarray
    sinkage: np.ndarray
    clamped: np.ndarray


def _inflation(table, inflation):
    if inflation is None:
        ps = table.inflations
        if len(ps) != 1:
            raise KimaValueError("inflation", f"table has several pressures {ps} Pa; give one")
        return ps[0]
    return inflation


def _as_array(name, v):
    try:
        a = np.asarray(v, dtype=float)
    except (TypeError, ValueError):
        raise KimaValueError(name, f"must be a number or array of numbers, got {v!r}") from None
    if not np.all(np.isfinite(a)):
        raise KimaValueError(name, "must be finite (NaN or inf given)")
    return a


def evaluate(table, load, slip=0.0, slip_angle=0.0, inflation=None):
    """Forces and moment of an MF table at operating points.

    Parameters
    ----------
    table : MFTable
        From :func:`solver.mf.load_table` (its active source is used).
    load : float or array_like
        Wheel load Fz [N], >= 0.
    slip : float or array_like
        Longitudinal slip [-] (seed eq. 4.22), in [-1, 1].
    slip_angle : float or array_like
        Slip angle [rad] (seed eq. 4.25); alpha > 0 gives Fy < 0.
    inflation : float or array_like, optional
        Inflation pressure [Pa]; may be omitted if the table has one pressure.

    Returns
    -------
    MFResult
        Floats for scalar inputs, else arrays of the broadcast shape.
    """
    if not isinstance(table, MFTable):
        raise KimaValueError("table", f"must be an MFTable (solver.mf.load_table), got {type(table).__name__}")
    table.require_complete()
    L = _as_array("load", load)
    s = _as_array("slip", slip)
    a = _as_array("slip_angle", slip_angle)
    p = _as_array("inflation", _inflation(table, inflation))
    if np.any(L < 0):
        raise KimaValueError("load", "must be >= 0")
    if np.any(p <= 0):
        raise KimaValueError("inflation", "must be > 0")
    if np.any(np.abs(s) > 1.0 + 1e-12):
        raise KimaValueError("slip", "must be in [-1, 1]")
    if np.any(np.abs(a) >= 0.5 * np.pi):
        raise KimaValueError("slip_angle", "must be in (-pi/2, pi/2) rad")
    Lb, sb, ab, pb = np.broadcast_arrays(L, s, a, p)
    shape = Lb.shape
    flat = [np.ascontiguousarray(x.ravel(), dtype=float) for x in (Lb, sb, ab, pb)]
    out = np.empty((flat[0].size, 5))
    K.eval_array(table.rows, *flat, out)
    if shape == ():
        return MFResult(float(out[0, 0]), float(out[0, 1]), float(out[0, 2]), float(out[0, 3]),
                        bool(out[0, 4]))
    return MFResult(*(out[:, j].reshape(shape) for j in range(4)), out[:, 4].reshape(shape) > 0.5)


class MFContact:
    """Compiled per-step MF contact for the FMU's mode 2.

    Parameters
    ----------
    table : MFTable
        The table (active source).
    inflation : float
        Inflation pressure [Pa] (fixed for the instance; outside the table's
        pressures it is clamped and every call is flagged).

    Notes
    -----
    :meth:`contact` takes the total penetration d [m] (tire deflection + soil
    sinkage), finds Fz from the table's vertical law (module docstring),
    evaluates the normalised curves at the load Fz and returns
    ``(Fx, Fy, Fz, Mz, sinkage, flags)``.  It does not validate its inputs (the
    FMU checks them): NaN d gives no contact, NaN slip gives NaN forces.
    """

    __slots__ = ("table", "inflation", "_rows", "_args", "_fn")

    def __init__(self, table, inflation):
        if not isinstance(table, MFTable):
            raise KimaValueError("table", f"must be an MFTable, got {type(table).__name__}")
        table.require_complete()
        p = float(_as_array("inflation", inflation))
        if not p > 0:
            raise KimaValueError("inflation", f"must be > 0 Pa, got {p}")
        self.table = table
        self.inflation = p
        self._rows = np.ascontiguousarray(table.rows)
        i0a, i1a, i0b, i1b, wp, pc = K.level_bounds(self._rows, p)
        ra, rb = self._rows[i0a:i1a], self._rows[i0b:i1b]
        if wp > 0.0 and ra.shape == rb.shape and np.array_equal(ra[:, 1:], rb[:, 1:]):
            wp = 0.0  # identical levels (e.g. KIMA rows repeated per pressure): evaluate one
        self._args = (int(i0a), int(i1a), int(i0b), int(i1b), float(wp), int(bool(pc)))
        try:  # the compiled entry point of the one explicit signature skips numba's type dispatch
            self._fn = K.contact_point.overloads[K.contact_point.signatures[0]].entry_point
        except (AttributeError, IndexError, KeyError):  # pragma: no cover - numba internals changed
            self._fn = K.contact_point

    @property
    def inflation_clamped(self):
        """True if the instance's inflation is outside the table."""
        return bool(self._args[5])

    def contact(self, d, slip, slip_angle):
        """Contact forces at total penetration ``d``.

        Parameters
        ----------
        d : float
            Total penetration [m] (tire deflection + soil sinkage); <= 0: no contact.
        slip : float
            Longitudinal slip [-].
        slip_angle : float
            Slip angle [rad].

        Returns
        -------
        tuple
            (Fx [N], Fy [N], Fz [N], Mz [N m], sinkage [m], flags [int]);
            ``flags & FLAG_CLAMPED`` (1): load or pressure outside the table;
            ``flags & FLAG_NO_CONTACT`` (4): d <= 0.
        """
        a = self._args
        fx, fy, fz, mz, z, fl = self._fn(self._rows, a[0], a[1], a[2], a[3], a[4], a[5],
                                         d, slip, slip_angle)
        return fx, fy, fz, mz, z, int(fl)

    def force(self, d):
        """Fz [N] at total penetration ``d`` [m] (the vertical law only)."""
        return self.contact(d, 0.0, 0.0)[2]
