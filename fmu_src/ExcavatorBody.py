"""ExcavatorBody: the excavator's rigid-body model as a pythonfmu FMI 2.0 co-simulation slave.

Test harness for the SSP run (solver/cosim/ssp.py), built by solver.fmu.build.build_body: it lets a second importer
(libcosim) couple the four KimaTire FMUs to the same mechanical model the
fmpy master uses.  It imports ``solver.cosim`` from ``python_path`` (the
source checkout), so it is not a stand-alone FMU.  Its ``doStep`` is the
master's Jacobi velocity update with a fixed tire Jacobian (docs/cosim.md).
"""

import json
import sys

# (KimaTire.py makes sure the host's installed pythonfmu is imported before the binary-less copy in
# resources/; this harness is built by the host itself, which has imported pythonfmu by then, and
# solver.fmu.build.pythonfmu_builder refuses to build with such a copy.)
from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Real, String

WHEELS = ("FL", "FR", "RL", "RR")
IN = ("Fx", "Fy", "Fz", "My", "Mz")
OUT = ("x", "z", "vx", "vy", "vz", "omega")
BODY = ("X", "Y", "psi", "Z", "pitch", "roll", "ux", "uy", "yaw_rate")


class ExcavatorBody(Fmi2Slave):
    """Rigid-body excavator (solver.cosim.mechanics.Excavator) with four tire connectors."""

    author = "KIMA tire-soil project"
    description = "EW180B-class excavator body for the SSP co-simulation test"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.python_path = ""
        self.config_json = "{}"
        self._vals = {}
        self._core = None
        for w in WHEELS:
            for n in IN:
                self._reg_in(f"{w}_{n}")
        for w in WHEELS:
            for n in OUT:
                self._reg_out(f"{w}_{n}")
        for n in BODY:
            self._reg_out(n)
        self.register_variable(String("python_path", causality=Fmi2Causality.parameter,
                                      variability=Fmi2Variability.fixed))
        self.register_variable(String("config_json", causality=Fmi2Causality.parameter,
                                      variability=Fmi2Variability.fixed))

    def _reg_in(self, name):
        self._vals[name] = 0.0
        self.register_variable(Real(name, causality=Fmi2Causality.input,
                                    getter=lambda n=name: self._vals[n],
                                    setter=lambda v, n=name: self._vals.__setitem__(n, v)))

    def _reg_out(self, name):
        self._vals[name] = 0.0
        self.register_variable(Real(name, causality=Fmi2Causality.output, variability=Fmi2Variability.continuous,
                                    initial=Fmi2Initial.exact, getter=lambda n=name: self._get_out(n)))

    def _get_out(self, name):
        if self._core is None:
            self._start()
        return self._vals[name]

    def _start(self):
        if self.python_path and self.python_path not in sys.path:
            sys.path.insert(0, self.python_path)
        from solver.cosim.ssp import BodyCore

        self._core = BodyCore(json.loads(self.config_json or "{}"))
        self._publish()

    def _publish(self):
        self._vals.update(self._core.outputs())

    def exit_initialization_mode(self):
        if self._core is None:
            self._start()

    def do_step(self, current_time, step_size):
        if self._core is None:
            self._start()
        y = [[self._vals[f"{w}_{n}"] for n in IN] for w in WHEELS]
        self._core.step(current_time, step_size, y)
        self._publish()
        return True
