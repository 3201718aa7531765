"""A fresh fmpy process: instantiate the FMU extracted in argv[1], one step, print Fz, exit.

Used by tests/test_fmu_hosts.py and bench/bench_fmu.py: the process must exit 0.
"""
import sys


def main(d):
    """Run the FMU extracted in folder ``d``."""
    from fmpy import read_model_description
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(d + "/modelDescription.xml")
    vr = {v.name: v.valueReference for v in md.modelVariables}
    f = FMU2Slave(guid=md.guid, unzipDirectory=d, instanceName="fresh",
                  modelIdentifier=md.coSimulation.modelIdentifier)
    f.instantiate()
    f.setupExperiment(startTime=0.0)
    f.enterInitializationMode()
    f.exitInitializationMode()
    f.setReal([vr[n] for n in ("x", "z", "vx", "vy", "vz", "omega")], [0.0, 0.49, 1.0, 0.0, 0.0, 2.4])
    f.doStep(0.0, 1e-3)
    print(f.getReal([vr["Fz"]])[0], flush=True)
    f.terminate()
    f.freeInstance()


if __name__ == "__main__":
    main(sys.argv[1])
