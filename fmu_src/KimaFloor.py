"""KimaFloor: a do-nothing pythonfmu slave with KimaTire's inputs and outputs.

Benchmark baseline only (bench/bench_fmu.py): the per-step cost of the
importer plus pythonfmu for the same variable signature (6 Real inputs,
15 Real outputs, 1 Integer output), with pythonfmu's default get/set.
"""

from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Integer, Real

_INPUTS = ("x", "z", "vx", "vy", "vz", "omega")
_OUTPUTS = ("Fx", "Fy", "Fz", "My", "Mz", "Rc", "sinkage", "deflection", "slip", "slip_angle",
            "contact_length", "theta1", "theta2", "substitute_radius", "rut_depth")


class KimaFloor(Fmi2Slave):
    """Trivial slave: doStep does nothing."""

    description = "benchmark floor: KimaTire's variables, no model"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        for name in _INPUTS:
            setattr(self, name, 0.0)
            self.register_variable(Real(name, causality=Fmi2Causality.input))
        for name in _OUTPUTS:
            setattr(self, name, 0.0)
            self.register_variable(Real(name, causality=Fmi2Causality.output,
                                        variability=Fmi2Variability.continuous,
                                        initial=Fmi2Initial.exact))
        self.flags = 0
        self.register_variable(Integer("flags", causality=Fmi2Causality.output,
                                       variability=Fmi2Variability.discrete,
                                       initial=Fmi2Initial.exact))

    def do_step(self, current_time, step_size):
        return True
