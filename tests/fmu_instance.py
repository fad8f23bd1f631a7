"""One FMU instance driven call by call through fmpy's low-level API, collecting its log: shared by
the catenary FMU tests, which check FMI behaviour (call order, refusals, log messages) that
`fmpy.simulate_fmu` hides."""

import ctypes

from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions,
                       fmi2CallbackLoggerTYPE)
from fmpy.logging import addLoggerProxy


class Instance:
    """One FMU instance driven call by call, collecting its log."""

    def __init__(self, unzipdir, name="instance"):
        self.md = read_model_description(unzipdir)
        self.vr = {v.name: v for v in self.md.modelVariables}
        self.log = []

        def log(env, inst, status, category, message):
            self.log.append((status, message.decode(errors="replace")))

        self._cb = fmi2CallbackFunctions()  # keep references: the FMU calls these later
        self._logger = fmi2CallbackLoggerTYPE(log)
        self._cb.logger = self._logger
        libc = ctypes.CDLL(None)
        libc.calloc.restype = ctypes.c_void_p
        self._cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(lambda n, size: libc.calloc(n, size))
        self._cb.freeMemory = fmi2CallbackFreeMemoryTYPE(lambda ptr: None)
        addLoggerProxy(ctypes.byref(self._cb))  # formats the FMU's printf-style messages
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=unzipdir,
                             modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=name)
        self.fmu.instantiate(callbacks=self._cb, loggingOn=True)
        self.t = 0.0

    def setv(self, name, value):
        v = self.vr[name]
        {"Real": self.fmu.setReal, "Integer": self.fmu.setInteger, "String": self.fmu.setString,
         "Boolean": self.fmu.setBoolean}[v.type]([v.valueReference], [value])

    def get(self, name):
        v = self.vr[name]
        get = {"Integer": self.fmu.getInteger, "Boolean": self.fmu.getBoolean}.get(v.type, self.fmu.getReal)
        return get([v.valueReference])[0]

    def status(self, call, *args, **kwargs) -> int:
        """FMI status of `call(*args, **kwargs)` (0 OK, 3 error, ...) instead of an exception."""
        try:
            call(*args, **kwargs)
            return 0
        except FMICallException as e:
            return e.status

    def init(self, **params):
        self.fmu.setupExperiment(startTime=0.0)
        for k, val in params.items():
            self.setv(k, val)
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()

    def step(self, dt):
        self.fmu.doStep(currentCommunicationPoint=self.t, communicationStepSize=dt)
        self.t += dt

    def again_from_state(self, name: str, steps: int = 1, dt: float = 0.005) -> tuple[float, float]:
        """`name` after `steps` steps of `dt`, then again after the same steps from the FMU state saved
        before them: (first, again), equal when the state restores the run."""
        state, t0 = self.fmu.getFMUstate(), self.t
        for _ in range(steps):
            self.step(dt)
        first = self.get(name)
        self.fmu.setFMUstate(state)
        self.t = t0
        for _ in range(steps):
            self.step(dt)
        again = self.get(name)
        self.fmu.freeFMUstate(state)
        return first, again

    def errors(self):
        return " | ".join(m for s, m in self.log if s >= 3)

    def close(self):
        try:
            self.fmu.terminate()
        except FMICallException:
            pass
        self.fmu.freeInstance()


def fmu_fixtures(name: str):
    """Module-scoped pytest fixtures for one registered FMU: `fmu` (built, or found built, in the
    one FMU folder the runs use too, orchestrator.run.fmu_dir: the content-addressed build cache of
    fmus.build makes every module and every session after the first reuse it) and `unzipped` (its
    extracted folder). In a test module: `fmu, unzipped = fmu_fixtures("catenary_fe")`."""
    import pytest
    from fmpy import extract

    from fmus.build import ensure
    from orchestrator.run import fmu_dir

    @pytest.fixture(scope="module")
    def fmu():
        return ensure([name], fmu_dir())[name]

    @pytest.fixture(scope="module")
    def unzipped(fmu, tmp_path_factory):
        return extract(str(fmu), str(tmp_path_factory.mktemp("unzip")))

    return fmu, unzipped


def step_times_in_a_fresh_process(fmu_path, init: dict, steps: int = 100, h: float = 0.5e-3) -> list[float]:
    """Wall times (s) of the first doStep and `steps` more of FMU `fmu_path`, initialised with `init`,
    in a new Python process (so nothing is loaded or compiled before the FMU does it)."""
    import json
    import subprocess
    import sys
    import textwrap
    from pathlib import Path

    script = textwrap.dedent(f"""
        import json, sys, time
        sys.path.insert(0, {str(Path(__file__).parent)!r})
        from fmpy import extract
        from fmu_instance import Instance
        inst = Instance(extract({str(fmu_path)!r}))
        inst.init(**json.loads({json.dumps(json.dumps(init))}))
        times = []
        for _ in range({steps + 1}):
            t = time.perf_counter()
            inst.step({h!r})
            times.append(time.perf_counter() - t)
        inst.close()
        print(json.dumps(times))
        """)
    res = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr[-2000:]
    return json.loads(res.stdout.strip().splitlines()[-1])
