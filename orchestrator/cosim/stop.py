"""Stop requests: SIGINT (Ctrl-C) and SIGTERM, from the process start to the end of the run.

The stepping loop checks a flag between steps (`StopRequest`), so a run ends after a whole step
with everything recorded so far kept. Why a flag and not the KeyboardInterrupt Python raises: the
pythonfmu FMUs run their Python code in this interpreter, and an exception raised while one of
them runs would surface as an FMU error instead (or corrupt pythonfmu's instance).

Before the loop (while the FMUs load, initialise and compile their kernels) the command line's
process handler (`install`, the first thing `catenary-hil` does) holds the signal: it is
remembered, never lost, and the loop of every later run stops before its first step, so run.json
says the run was stopped before stepping. Outside an FMU call, and unless the command asked to
hold signals until its loop (`install(hold=True)`, `catenary-hil run`), the handler raises
`Interrupted` (a KeyboardInterrupt) as Python would; a second signal while one is held does too.
Handlers are installed in the main thread only (elsewhere signals are left alone).
"""

from __future__ import annotations

import signal

NAMES = {signal.SIGINT: "SIGINT (Ctrl-C)", signal.SIGTERM: "SIGTERM"}

# the process handler's state (install / uninstall): the first signal received, held for the loops
_pending: int | None = None
_hold = False
_previous: dict = {}


class Interrupted(KeyboardInterrupt):
    """A stop signal raised outside the stepping loop; `signum` says which."""

    def __init__(self, signum: int):
        super().__init__(NAMES.get(signum, f"signal {signum}"))
        self.signum = signum

    @property
    def exit_code(self) -> int:
        return 128 + self.signum


# frames on the stack that mean an FMU call is under way: fmpy's funnel of every FMI call, and the
# code a pythonfmu FMU runs (its package cathil_<model>_<hash> of fmus/common/fmu_build.py, the
# slave base class when a slave runs in-process, pythonfmu's own base class)
_FMU_CALL_FRAMES = {("fmpy.fmi1", "_call")}
_FMU_CODE_MODULES = ("fmus.common.fmi", "pythonfmu.fmi2slave")
_FMU_PACKAGE_PREFIX = "cathil_"


def _in_fmu_call(frame) -> bool:
    while frame is not None:
        name = frame.f_globals.get("__name__", "")
        in_function = frame.f_code.co_name != "<module>"  # importing one of these modules is no FMU call
        if in_function and (name in _FMU_CODE_MODULES or name.startswith(_FMU_PACKAGE_PREFIX)
                            or (name, frame.f_code.co_name) in _FMU_CALL_FRAMES):
            return True
        frame = frame.f_back
    return False


def _process_handler(signum, frame):
    global _pending
    first = _pending is None
    if first:
        _pending = signum
    if _in_fmu_call(frame) or (_hold and first):
        return  # held: the loop stops before its first step
    raise Interrupted(signum)


def install(hold: bool = False) -> None:
    """Install the process handler of SIGINT and SIGTERM (main thread only). `hold`: keep even a
    signal outside an FMU call for the run's loop (until a second one), so run.json says so. A
    signal already held stays held."""
    global _hold
    _hold = hold
    for sig in NAMES:
        try:
            _previous.setdefault(sig, signal.signal(sig, _process_handler))
        except ValueError:  # not the main thread
            pass


def uninstall() -> None:
    """Put back the handlers `install` replaced and forget a held signal."""
    global _hold, _pending
    for sig, old in _previous.items():
        signal.signal(sig, old)
    _previous.clear()
    _hold, _pending = False, None


def pending() -> int | None:
    """The signal the process handler holds, or None."""
    return _pending


class StopRequest:
    def __init__(self, stop_at_step: int | None = None):
        self.signal: int | None = None
        self.stop_at_step = stop_at_step  # tests: stop as Ctrl-C would before this step
        self.before_loop = False  # the signal came while the run started (held by the process handler)
        self._old: dict = {}

    def _handler(self, signum, frame):
        self.signal = signum

    def __enter__(self) -> "StopRequest":
        global _hold
        # this handler first, then the held signal: a signal arriving in between reaches one of the two
        # (read the other way round, one arriving between the read and the install would be held unseen)
        for sig in NAMES:
            try:
                self._old[sig] = signal.signal(sig, self._handler)
            except ValueError:  # not the main thread
                pass
        _hold = False  # after the loop a signal outside an FMU call interrupts at once
        if self.signal is None and _pending is not None:
            self.signal, self.before_loop = _pending, True  # received while the run started: stop before stepping
        return self

    def __exit__(self, *exc) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old)
        self._old.clear()

    def requested(self, step: int) -> str | None:
        """Why the loop must stop before `step`, or None."""
        if self.signal is not None:
            return NAMES[self.signal] + (", received while the FMUs started," if self.before_loop else "")
        if self.stop_at_step is not None and step >= self.stop_at_step:
            return NAMES[signal.SIGINT]
        return None

    @property
    def exit_code(self) -> int:
        """The shell's convention: 128 + the signal number."""
        return 128 + (self.signal or signal.SIGINT)
