"""Cost of one rig doStep, native (C) against pythonfmu, as a fraction of the 0.5 ms budget (not a test).

Both rigs are driven alone through fmpy (ctypes calls from Python, what the master pays) by the
same inputs: a moving wire and a pulsing contact force, one 0.5 ms sample per doStep, the
uncompensated rig and the compensated one (predictor, rolled-off inverse, inertia compensation).
Only the fmi2DoStep calls are timed (perf_counter around each); setting the inputs and reading
the outputs are not. Repeats interleave the two rigs; medians of the per-step times per repeat,
then the median over repeats.

Usage: python benchmarks/bench_rig.py [--steps 4000] [--repeats 3]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from fmus import build
from fmus.hil_rig.native import build as rb

BUDGET = 0.5e-3
H = 0.5e-3
CASES = {"uncompensated": {"ramp_time": 0.0},
         "compensated": {"ramp_time": 0.0, "predictor": True, "inverse": True, "inertia_compensation": True}}


def drive(folder: str, params: dict, n_steps: int) -> np.ndarray:
    """Seconds of each of n_steps doStep calls of the rig unzipped in `folder`."""
    md = read_model_description(folder)
    vr = {v.name: v for v in md.modelVariables}
    s = FMU2Slave(guid=md.guid, unzipDirectory=folder, modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName="rig")
    s.instantiate()
    s.setupExperiment(startTime=0.0)
    for k, v in params.items():
        var = vr[k]
        if var.causality == "parameter":  # a native build holds the others as its constants
            (s.setBoolean if var.type == "Boolean" else s.setReal)([var.valueReference], [v])
    s.setReal([vr["contact[1].force"].valueReference], [120.0])
    s.enterInitializationMode()
    s.exitInitializationMode()
    ins = [vr[n].valueReference for n in ("x_train", "strip[1].z_wire", "strip[1].vz_wire", "contact[1].force")]
    t = np.arange(n_steps) * H
    w = 2 * np.pi * 2.6
    u = np.stack([100.0 + 83.0 * t, 0.02 * np.sin(w * t), 0.02 * w * np.cos(w * t),
                  120.0 + 50.0 * np.sin(2 * np.pi * 9.0 * t)], axis=1)
    dt = np.empty(n_steps)
    for k in range(n_steps):
        s.setReal(ins, list(u[k]))
        t0 = time.perf_counter()
        s.doStep(currentCommunicationPoint=k * H, communicationStepSize=H)
        dt[k] = time.perf_counter() - t0
    s.terminate()
    s.freeInstance()
    return dt


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=4000)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="bench-rig-") as tmp:
        tmp = Path(tmp)
        py = extract(str(build.ensure(["hil_rig"], tmp / "fmus")["hil_rig"]), str(tmp / "py"))
        print(f"{'case':15s} {'rig':10s} {'us/step':>9s} {'p99 us':>8s} {'of 0.5 ms':>10s}")
        for case, params in CASES.items():
            nat = extract(str(rb.build(tmp / case, overrides=params, platforms=("linux64",))), str(tmp / f"c-{case}"))
            med = {"pythonfmu": [], "native": []}
            p99 = {"pythonfmu": [], "native": []}
            for _ in range(args.repeats):
                for rig, folder in (("pythonfmu", py), ("native", nat)):
                    dt = drive(folder, params, args.steps)[100:]  # the first samples: caches and the import
                    med[rig].append(np.median(dt))
                    p99[rig].append(np.percentile(dt, 99))
            for rig in med:
                m = float(np.median(med[rig]))
                print(f"{case:15s} {rig:10s} {m * 1e6:9.2f} {float(np.median(p99[rig])) * 1e6:8.2f} {m / BUDGET:10.4f}")
            ratio = float(np.median(med["pythonfmu"])) / float(np.median(med["native"]))
            print(f"{case:15s} {'ratio':10s} pythonfmu / native = {ratio:.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
