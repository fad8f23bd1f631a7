"""The time of one FMU's doStep through fmpy, alone: what `paper --sweep` and the benchmarks
measure of an FMU outside the coupled loop (the loop's own per-FMU doStep times are in run.json).

`open_fmu(path, start)` unpacks an FMI 2.0 co-simulation FMU, instantiates it, sets its start
values (by variable name, before initialisation) and initialises it; the `Timed` instance then
steps it at its own communication time: `block(n)` times n steps together (wall and CPU time per
step, without a clock call inside the loop), `times(n)` each step (median, percentiles, the
largest), `from_state(repeats)` the next step alone, best of `repeats` from the FMU state saved
before it. Each step may set inputs and get outputs around doStep as a master does.
"""

from __future__ import annotations

import shutil
import time
from pathlib import Path

import numpy as np

STEP_S = 0.5e-3  # the communication step of the HIL rig (2 kHz)


class TimingError(RuntimeError):
    """An FMU that cannot be timed here; the message names the FMU and the reason."""


class Timed:
    """One started FMU instance and its communication time (see the module docstring)."""

    def __init__(self, path: str | Path, start: dict | None = None, name: str = "timing", step: float = STEP_S,
                 unzip: str | Path | None = None):
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave

        self.path, self.step_s, self.t, self._start = Path(path), float(step), 0.0, dict(start or {})
        md = read_model_description(str(self.path))
        if md.fmiVersion != "2.0" or md.coSimulation is None:
            raise TimingError(f"{self.path.name}: FMI {md.fmiVersion} "
                              f"{'co-simulation' if md.coSimulation else 'model exchange'}: "
                              f"the timing takes FMI 2.0 co-simulation FMUs")
        self.variables = {v.name: v for v in md.modelVariables}
        # an FMU's resource URI must be absolute; a folder of our own is removed on close
        self._own = unzip is None
        self.folder = extract(str(self.path), unzipdir=None if unzip is None else str(Path(unzip).resolve()))
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=self.folder, modelIdentifier=md.coSimulation.modelIdentifier,
                             instanceName=name)
        self.fmu.instantiate()
        try:
            self._initialise()
        except Exception:
            self.close()
            raise

    def _initialise(self) -> None:
        self.fmu.setupExperiment(startTime=0.0)
        self.set(self._start)
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()
        self.t = 0.0

    def vr(self, names) -> list[int]:
        try:
            return [self.variables[n].valueReference for n in names]
        except KeyError as e:
            raise TimingError(f"{self.path.name} has no variable {e.args[0]!r}") from None

    def set(self, values: dict) -> None:
        """Set variables by name, each by its type (Real, Integer, Boolean, String)."""
        setters = {"Real": self.fmu.setReal, "Integer": self.fmu.setInteger, "Enumeration": self.fmu.setInteger,
                   "Boolean": self.fmu.setBoolean, "String": self.fmu.setString}
        for name, value in values.items():
            (vr,) = self.vr([name])
            setters[self.variables[name].type]([vr], [value])

    def get(self, names) -> list[float]:
        return self.fmu.getReal(self.vr(names))

    def _io(self, inputs: dict | None, outputs) -> tuple:
        ins = (self.vr(list(inputs)), list(inputs.values())) if inputs else None
        return ins, (self.vr(list(outputs)) if outputs else None)

    def advance(self, n: int = 1) -> None:
        """n steps, untimed (a warm-up, or the way to a place of the run)."""
        for _ in range(n):
            self.fmu.doStep(self.t, self.step_s)
            self.t += self.step_s

    def block(self, n: int, inputs: dict | None = None, outputs=None) -> tuple[float, float]:
        """(wall, CPU) seconds per step over n steps timed together; `inputs` {name: value} set
        before each doStep, `outputs` (names) read after it."""
        ins, outs = self._io(inputs, outputs)
        fmu, h = self.fmu, self.step_s
        t = self.t
        w, c = time.perf_counter(), time.process_time()
        for _ in range(n):
            if ins is not None:
                fmu.setReal(*ins)
            fmu.doStep(t, h)
            if outs is not None:
                fmu.getReal(outs)
            t += h
        w, c = time.perf_counter() - w, time.process_time() - c
        self.t = t
        return w / n, c / n

    def times(self, n: int, inputs: dict | None = None, outputs=None, watch=None) -> np.ndarray:
        """Wall seconds of each of n steps (set inputs, doStep, get outputs). `watch`: names read
        (untimed) after every step; then returns (times, values of shape (n, len(watch)))."""
        ins, outs = self._io(inputs, outputs)
        seen = self.vr(watch) if watch else None
        fmu, h, pc = self.fmu, self.step_s, time.perf_counter
        dt = np.empty(n)
        values = np.empty((n, len(seen))) if seen else None
        for i in range(n):
            t0 = pc()
            if ins is not None:
                fmu.setReal(*ins)
            fmu.doStep(self.t, h)
            if outs is not None:
                fmu.getReal(outs)
            dt[i] = pc() - t0
            self.t += h
            if seen:
                values[i] = fmu.getReal(seen)
        return (dt, values) if seen else dt

    def from_state(self, repeats: int = 5) -> float:
        """Wall seconds of the next step alone: best of `repeats`, each from the FMU state saved
        before it (fmi2GetFMUstate); the FMU is left after that step."""
        state = self.fmu.getFMUstate()
        best = np.inf
        try:
            for _ in range(repeats):
                self.fmu.setFMUstate(state)
                t0 = time.perf_counter()
                self.fmu.doStep(self.t, self.step_s)
                best = min(best, time.perf_counter() - t0)
        finally:
            self.fmu.freeFMUstate(state)
        self.t += self.step_s
        return float(best)

    def reset(self) -> None:
        """Back to time 0: fmi2Reset, the same start values, initialised again."""
        self.fmu.reset()
        self._initialise()

    def close(self) -> None:
        if self.fmu is None:
            return
        try:
            self.fmu.terminate()
        except Exception:  # an instance that failed to initialise has nothing to terminate
            pass
        self.fmu.freeInstance()
        self.fmu = None
        if self._own:
            shutil.rmtree(self.folder, ignore_errors=True)

    def __enter__(self) -> "Timed":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def open_fmu(path: str | Path, start: dict | None = None, **kw) -> Timed:
    """A started instance of the FMU at `path` to time (Timed's arguments)."""
    return Timed(path, start, **kw)


def summary(dt: np.ndarray) -> dict:
    """Per-step wall times (s) as us: median, p99, max."""
    us = 1e6 * np.asarray(dt, dtype=float)
    return {"median_us": float(np.median(us)), "p99_us": float(np.percentile(us, 99)), "max_us": float(us.max())}
