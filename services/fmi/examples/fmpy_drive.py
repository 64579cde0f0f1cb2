#!/usr/bin/env python3
"""Drive the ddev controller FMU with FMPy, one control tick per step, on recorded inputs.

    python3 fmpy_drive.py ddev_controller.fmu inputs.csv outputs.csv

inputs.csv: a column `t_s` (each step's communication point) and one column per FMU input,
named as in modelDescription.xml (booleans as 0/1). outputs.csv: `t_s` and every output after
the step. The FMU is validated first (fmpy.validation.validate_fmu); problems end the run.
"""

import csv
import shutil
import sys

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from fmpy.validation import validate_fmu


def main(fmu, inputs, outputs):
    problems = validate_fmu(fmu)
    if problems:
        print("FMU validation failed:", *problems, sep="\n  ")
        return 2
    md = read_model_description(fmu)
    by_name = {v.name: v for v in md.modelVariables}
    outs = [v for v in md.modelVariables if v.causality == "output"]
    step = float(md.defaultExperiment.stepSize)
    with open(inputs, newline="") as f:
        rows = list(csv.DictReader(f))
    names = [n for n in rows[0] if n != "t_s"]
    groups = {}
    for n in names:
        v = by_name[n]  # a KeyError names an input the FMU lacks
        groups.setdefault(v.type, []).append((n, v.valueReference))
    unzipped = extract(fmu)
    slave = FMU2Slave(guid=md.guid, unzipDirectory=unzipped,
                      modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName="fmpy_drive")
    slave.instantiate()
    slave.setupExperiment(startTime=float(rows[0]["t_s"]))
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    setters = {"Real": (slave.setReal, float),
               "Integer": (slave.setInteger, int),
               "Boolean": (slave.setBoolean, lambda s: s == "1")}
    getters = {"Real": slave.getReal, "Integer": slave.getInteger,
               "Boolean": slave.getBoolean}
    with open(outputs, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["t_s"] + [v.name for v in outs])
        for row in rows:
            for kind, pairs in groups.items():
                put, parse = setters[kind]
                put([vr for _, vr in pairs], [parse(row[n]) for n, _ in pairs])
            t = float(row["t_s"])
            slave.doStep(currentCommunicationPoint=t, communicationStepSize=step)
            values = []
            for v in outs:
                x = getters[v.type]([v.valueReference])[0]
                values.append(repr(float(x)) if v.type == "Real" else str(int(x)))
            w.writerow([repr(t)] + values)
    slave.terminate()
    slave.freeInstance()
    shutil.rmtree(unzipped, ignore_errors=True)
    print(f"fmpy_drive: {len(rows)} steps of {step} s, {len(outs)} outputs -> {outputs}")
    return 0


if __name__ == "__main__":
    if len(sys.argv) != 4:
        print(__doc__)
        sys.exit(2)
    sys.exit(main(*sys.argv[1:4]))
