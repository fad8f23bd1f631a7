"""SIGINT at any moment of a run's start-up (imports, results folder claimed, FMUs loading and
initialising their numba kernels, the first exchange) is never lost: the run stops before its first
step, exit code 130, run.json says it was interrupted and when, stderr has no traceback. Sent from
Python (`Popen.send_signal`: a background job of a non-interactive shell would ignore SIGINT)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from fmus import build
from orchestrator.analysis import results


X_END = 114.0 + 200 * 57.0  # m: 200 spans of c270 at 300 km/h, 273,600 steps
N_STEPS = round((X_END - 114.0) / (300.0 / 3.6) / 0.5e-3)


@pytest.fixture(scope="module")
def scenario(tmp_path_factory, fmu_cache):
    d = tmp_path_factory.mktemp("stop")
    fmus = build.ensure(["catenary_modal", "pantograph_lumped"], fmu_cache)
    toml = d / "s.toml"
    toml.write_text(f"""
name = "stop"
[catenary]
model = "modal"
line = "c270"
preset = "3s-75-115"
fmu = "{fmus['catenary_modal']}"
[[pantograph]]
preset = "3mass-hs"
fmu = "{fmus['pantograph_lumped']}"
[run]
speed_kmh = 300.0
x_start_m = 114.0
x_end_m = {X_END}
""")  # the modal window runs past the section: long enough that a lost signal lets it run on for seconds
    return toml


def _start(scenario, out):
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return subprocess.Popen([sys.executable, "-m", "orchestrator.cli", "run", str(scenario), "--out", str(out),
                             "--no-plots"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env, text=True)


def _wait(pred, timeout=120.0):
    deadline = time.time() + timeout
    while not pred():
        if time.time() > deadline:
            raise TimeoutError("the start-up moment never came")
        time.sleep(0.01)


# moments of the start-up: a delay after the launch, or an event in the results folder plus a delay
MOMENTS = {
    "imports": lambda out: time.sleep(0.6),
    "folder claimed": lambda out: _wait(lambda: (out / results.LOCK).exists()),
    "FMUs loading": lambda out: (_wait(lambda: (out / results.LOCK).exists()), time.sleep(1.0)),
    "FMUs initialising": lambda out: (_wait(lambda: (out / results.LOCK).exists()), time.sleep(3.0)),
    "first exchange": lambda out: _wait(lambda: (out / results.META).exists()),
}


@pytest.mark.parametrize("moment", MOMENTS)
def test_sigint_during_start_up_stops_the_run_before_it_steps(scenario, tmp_path, moment):
    out = tmp_path / "out"
    proc = _start(scenario, out)
    try:
        MOMENTS[moment](out)
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=180)
    finally:
        proc.kill()
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err
    meta = results.read_meta(out)
    assert meta["status"] == "interrupted" and "SIGINT (Ctrl-C)" in meta["reason"], meta  # never "running"
    steps = meta["stopped_at"]["step"]
    assert steps < N_STEPS and len(results.read(out)) == meta["rows"] == steps + 1
    if steps == 0:  # received before stepping: the run says so, in run.json and in one line on stderr
        assert "received while the FMUs started, before step 0" in meta["reason"]
        assert sum("run interrupted: interrupted by SIGINT (Ctrl-C), received while the FMUs started" in line
                   for line in err.splitlines()) == 1, err


def test_the_process_handler_holds_a_signal_in_an_fmu_call_and_aborts_on_a_second_outside():
    """The handler's rules, called as the interpreter would: held in an FMU call (an exception there
    would corrupt a pythonfmu instance), held once outside one when the command holds signals for
    its loop, raised at the second; a later loop stops before its first step."""
    from orchestrator.cosim import stop

    in_fmu = {"__name__": "fmpy.fmi1"}  # a frame of fmpy's funnel of every FMI call
    exec("import sys\ndef _call(h, s): return h(s, sys._getframe())", in_fmu)
    in_fmu["call"] = in_fmu["_call"]
    before = signal.getsignal(signal.SIGINT)
    stop.install(hold=True)
    try:
        assert in_fmu["call"](stop._process_handler, signal.SIGINT) is None  # in an FMU call: held
        assert in_fmu["call"](stop._process_handler, signal.SIGINT) is None  # still in one: held again
        assert stop.pending() == signal.SIGINT
        with pytest.raises(stop.Interrupted) as e:  # outside an FMU call, a signal already held: now
            stop._process_handler(signal.SIGTERM, sys._getframe())
        assert e.value.signum == signal.SIGTERM and e.value.exit_code == 128 + signal.SIGTERM
        with stop.StopRequest() as req:
            assert req.requested(0) == "SIGINT (Ctrl-C), received while the FMUs started,"
            assert req.exit_code == 130
    finally:
        stop.uninstall()
    assert stop.pending() is None and signal.getsignal(signal.SIGINT) is before  # put back
    stop.install(hold=False)
    try:
        with pytest.raises(stop.Interrupted):  # a command that holds nothing: the first signal interrupts
            stop._process_handler(signal.SIGINT, sys._getframe())
    finally:
        stop.uninstall()


def test_a_command_without_a_run_is_interrupted_at_once():
    """`catenary-hil line`: nothing held, the signal ends it now in one line (exit 130)."""
    proc = subprocess.Popen([sys.executable, "-m", "orchestrator.cli", "line", "c270", "--points", "2000", "--out",
                             str(Path(os.environ.get("TMPDIR", "/tmp")) / f"cathil-line-{os.getpid()}"), "--no-plots"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(1.5)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130 and "Traceback" not in err and err.strip().startswith("interrupted"), err


def test_a_signal_inside_an_fmu_call_is_held_wherever_it_lands(tmp_path, fmu_cache):
    """A timer interrupts a pythonfmu FMU's steps every 0.2 ms (4000 steps): wherever it lands in the FMU's own
    code (its slave or its model, called from C through fmpy), the process handler's rule says "in an FMU call",
    so it would only be held there (an exception there would corrupt pythonfmu's instance); it also lands
    between the calls, where the rule lets it interrupt."""
    fmu = build.ensure(["pantograph_lumped"], fmu_cache)["pantograph_lumped"]
    script = f"""
import json, signal, sys
sys.path.insert(0, {str(Path(__file__).parent)!r})
from fmpy import extract
from fmu_instance import Instance
from orchestrator.cosim import stop
inst = Instance(extract({str(fmu)!r}))
inst.init()
seen = {{"fmu code, held": 0, "fmu code, not held": 0, "elsewhere, held": 0, "elsewhere, not held": 0}}
def on_alarm(signum, frame):
    held = stop._in_fmu_call(frame)
    f, in_fmu = frame, False
    while f is not None:  # the FMU's own code, its package cathil_<model>_<hash> (fmus/common/fmu_build.py)
        in_fmu = in_fmu or f.f_globals.get("__name__", "").startswith("cathil_")
        f = f.f_back
    seen[("fmu code" if in_fmu else "elsewhere") + (", held" if held else ", not held")] += 1
signal.signal(signal.SIGALRM, on_alarm)
signal.setitimer(signal.ITIMER_REAL, 0.0002, 0.0002)
for _ in range(4000):
    inst.step(0.5e-3)
signal.setitimer(signal.ITIMER_REAL, 0, 0)
print(json.dumps([seen, inst.errors()]))
"""
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    seen, errors = json.loads(proc.stdout.strip().splitlines()[-1])
    assert errors == "" and seen["fmu code, not held"] == 0, seen
    assert seen["fmu code, held"] > 0 and seen["elsewhere, not held"] > 0, seen  # both kinds of moment were hit


def test_importing_an_fmu_module_is_no_fmu_call():
    """A signal while `fmus.common.fmi` is being imported (its module code runs) is not held for an FMU
    call: only a function of that module on the stack is one."""
    import sys as _sys

    from orchestrator.cosim import stop

    seen = {}
    module_code = compile("seen['module'] = in_call(_sys._getframe())\n"
                          "def step():\n    seen['function'] = in_call(_sys._getframe())\nstep()\n",
                          "fmus/common/fmi.py", "exec")
    exec(module_code, {"__name__": "fmus.common.fmi", "seen": seen, "in_call": stop._in_fmu_call, "_sys": _sys})
    assert seen == {"module": False, "function": True}


def test_a_signal_arriving_while_the_loop_installs_its_handler_is_not_lost(monkeypatch):
    """CPython runs a pending signal's handler inside `signal.signal`, before the new handler is set:
    a signal arriving as the loop starts reaches the process handler there (held), and the loop must
    still see it and stop before its first step."""
    from orchestrator.cosim import stop

    real = signal.signal
    arrived = []

    def signal_with_one_pending(sig, handler):
        if not arrived:  # the signal came in just before the first install: the old handler runs now
            arrived.append(sig)
            stop._process_handler(signal.SIGINT, sys._getframe())
        return real(sig, handler)

    stop.install(hold=True)
    try:
        monkeypatch.setattr(stop.signal, "signal", signal_with_one_pending)
        with stop.StopRequest() as req:
            assert arrived and req.requested(0) == "SIGINT (Ctrl-C), received while the FMUs started,"
        monkeypatch.setattr(stop.signal, "signal", real)
    finally:
        stop.uninstall()
