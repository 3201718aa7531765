"""KimaFloor: a do-nothing pythonfmu slave with KimaTire's inputs and outputs.

Benchmark baseline only (bench/bench_fmu.py): the per-step cost of the
importer plus pythonfmu for the same variable signature (6 Real inputs,
15 Real outputs, 1 Integer output), with pythonfmu's default get/set.  The
variable names come from the table the builder writes into the resources
(``solver.contract.fmu_variables()``, the one that KimaTire declares).
"""

import json
from pathlib import Path

from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Integer, Real

_VARIABLES_FILE = "kima_variables.json"


class KimaFloor(Fmi2Slave):
    """Trivial slave: doStep does nothing."""

    description = "benchmark floor: KimaTire's variables, no model"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        with open(Path(self.resources) / _VARIABLES_FILE, encoding="utf-8") as fh:
            table = json.load(fh)
        for name, _start, _desc in table["inputs"]:
            setattr(self, name, 0.0)
            self.register_variable(Real(name, causality=Fmi2Causality.input))
        for name, _desc in table["outputs"]:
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
