"""The MF table as a dynamic contact: mode 2 of the KimaTire FMU.

:class:`MFRunner` steps like :class:`solver.kima.TireModel` (same inputs,
same output vector of :mod:`solver.contract`), with the forces of an MF table
(:class:`solver.mf.MFContact`) and the KIMA kinematics (eqs. 4.22, 4.25).
"""

import numpy as np

from ..contract import NO, O_ALPHA, O_FLAG, O_FX, O_FY, O_FZ, O_MY, O_MZ, O_RSUB, O_SINK, O_SLIP, Flag
from ..errors import KimaValueError
from .evaluate import MFContact
from .table import load_table

__all__ = ["MFRunner"]


class MFRunner:
    """Mode 2 of the FMU: the MF-table contact with the KIMA kinematics.

    Same stepping interface as :class:`solver.kima.TireModel` (``step_raw``,
    ``outputs``, ``get_state``, ``set_state``, ``reset``).  The slip and slip
    angle come from :meth:`TireModel.kinematics` (eqs. 4.22, 4.25), the total
    penetration is d = r - z at the end of the step, and the forces from
    ``solver.mf.MFContact.contact(d, slip, slip_angle)``.  The table has no
    spin moment: My = -(z + sinkage) Fx (the traction acting at the lowest
    point of the wheel, z + sinkage below the centre).  Rc, deflection,
    contact angles and rut depth are not part of the table and are 0;
    the substitute radius output is r.

    Two additions make the table usable in a dynamic host, as in the KIMA
    modes: (1) the vertical law is elastic, so the carcass damping D_t of the
    tire (seed Table 4.1, eq. 4.17) acts on the penetration rate,
    Fz = max(0, F(d) + D_t d'), and Fx, Fy, Mz scale with that Fz; (2) below
    ``v_eps`` the tangential forces blend to zero with the KIMA rolling factor
    (a standing wheel has no slip, so the table's rolling resistance S_v must
    not push it).

    Parameters
    ----------
    tire, soil : Tire, Soil
        Parameters (SI); the soil only sets the kinematics' small-speed blend.
    config : ModelConfig
        Options (``v_eps``).
    table : str or Path
        MF table file (:func:`solver.mf.load_table`).
    inflation_pressure : float
        Inflation pressure [Pa] to look up in the table.
    """

    def __init__(self, tire, soil, config, table, inflation_pressure):
        from ..kima import TireModel

        self._kin = TireModel(tire, soil, config.replace(mode="rigid"))
        self._mf = MFContact(load_table(table), inflation_pressure)
        self._r = tire.r
        self._dt = tire.Dt
        self.outputs = np.zeros(NO)
        self.reset()

    def step_raw(self, x, z, vx, vy, vz, omega, h):
        """Outputs at the end of a step of ``h`` [s] (inputs as :meth:`TireModel.step`)."""
        ze = z + vz * h
        d = self._r - ze
        slip, alpha, sv = self._kin.kinematics(vx, vy, omega)
        out = self.outputs
        fx, fy, fz, mz, sink, flags = self._mf.contact(d, slip, alpha) if d > 0.0 else (0.0,) * 6
        fzd = fz - self._dt * vz  # eq. (4.17): carcass damping on the penetration rate -vz
        if d <= 0.0 or fzd <= 0.0:  # lifted wheel, or leaving the soil faster than it springs back
            out[:] = 0.0
            out[O_RSUB] = self._r
            out[O_FLAG] = float(Flag.NO_CONTACT)
        else:
            scale = sv * fzd / fz if fz > 0.0 else 0.0
            fx, fy, mz, fz = fx * scale, fy * scale, mz * scale, fzd
            out[:] = 0.0
            out[O_FX], out[O_FY], out[O_FZ], out[O_MZ] = fx, fy, fz, mz
            out[O_MY] = -(ze + sink) * fx
            out[O_SINK] = sink
            out[O_RSUB] = self._r
            out[O_FLAG] = float(flags)
        out[O_SLIP], out[O_ALPHA] = slip, alpha
        return out

    def get_state(self):
        """Copy of the state (the MF contact has none but its last outputs)."""
        return self.outputs.copy()

    def set_state(self, s):
        """Restore :meth:`get_state`."""
        s = np.asarray(s, dtype=np.float64)
        if s.shape != self.outputs.shape:
            raise KimaValueError("state", f"size {s.size} does not match the MF runner ({self.outputs.size})")
        self.outputs[:] = s

    def reset(self):
        """Zero outputs."""
        self.outputs[:] = 0.0
        self.outputs[O_RSUB] = self._r
