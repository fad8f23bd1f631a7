"""Random FMI call sequences on every FMU (tests/fmi_fuzz_driver.py, in child processes): zero
crashes, zero hangs, and no pythonfmu instance ever reported dead (which would mean a Python
exception escaped into pythonfmu's C wrapper).

- pythonfmu FMUs: FMI 2.0 sequences, each in its own process; instantiate's own arguments
  (several on fresh instances in one process: they load no model unless they instantiate);
- native FMUs, FMI 2.0, FMI 3.0 and embedded builds: sequences and instantiate's arguments, each
  on a fresh instance, several in one process; a wrong GUID or token is never accepted and the
  FMU's own arguments always instantiate.

Sized for CI (a minute or so on two cores): CATENARY_HIL_FUZZ_SEQUENCES sequences per FMU
(default 4) of CATENARY_HIL_FUZZ_CALLS calls (default 60), seeds from CATENARY_HIL_FUZZ_SEED
(default 2026), so a failure is reproduced by running the driver with the seed it names.
benchmarks/fuzz_nightly.py runs the nightly size (300 and more sequences per FMU).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
from fmpy import extract

from fmus import build

DRIVER = Path(__file__).with_name("fmi_fuzz_driver.py")
SEQUENCES = int(os.environ.get("CATENARY_HIL_FUZZ_SEQUENCES", "4"))
CALLS = int(os.environ.get("CATENARY_HIL_FUZZ_CALLS", "60"))
SEED = int(os.environ.get("CATENARY_HIL_FUZZ_SEED", "2026"))
TIMEOUT = 90.0  # s per sequence: a hang, not a slow machine (a sequence takes 1-10 s)
PYTHONFMU = ("pantograph_lumped", "catenary_modal", "catenary_fe", "hil_rig")
NATIVE = "catenary_modal_native"


# native builds fuzzed besides the FMI 2.0 default: (registry name, build options, driver flags)
NATIVE_VARIANTS = {
    "modal_fmi3": ("catenary_modal_native", {"fmi_version": 3, "platforms": ["linux64"]}, ["--fmi3"]),
    "modal_embedded": ("catenary_modal_native", {"embedded": True, "platforms": ["linux64"]}, []),
    "fe_window_fmi3": ("catenary_fe_window_native", {"fmi_version": 3, "platforms": ["linux64"]}, ["--fmi3"]),
    # a route build: its FMU states (every open section's window) saved, restored and fuzzed with junk
    "fe_window_route": ("catenary_fe_window_native", {"overrides": {"route": "en50318-3sections"},
                                                      "platforms": ["linux64"]}, []),
    "rig": ("hil_rig_native", {"platforms": ["linux64"]}, []),
    "rig_fmi3": ("hil_rig_native", {"fmi_version": 3, "platforms": ["linux64"]}, ["--fmi3"]),
}
NATIVE_SEQUENCES = 4 * SEQUENCES  # a native sequence takes milliseconds


@pytest.fixture(scope="module")
def unzipped(fmu_cache):
    names = list(PYTHONFMU)
    if build.REGISTRY[NATIVE].missing() is None:
        names.append(NATIVE)
    return {n: extract(str(p)) for n, p in build.ensure(names, fmu_cache).items()}


@pytest.fixture(scope="module")
def variants(fmu_cache):
    """{variant: (unzipped folder, driver flags)} of the native FMI 3.0 and embedded builds."""
    found = {}
    for key, (name, opts, flags) in NATIVE_VARIANTS.items():
        if build.REGISTRY[name].missing() is None:
            found[key] = (extract(str(build.ensure([name], fmu_cache, opts)[name])), flags)
    return found


def run_driver(folder: str, seed: int, flags=(), count: int = 1, calls: int = CALLS, timeout: float = TIMEOUT) -> list[dict]:
    """Results of `count` driver sequences from `seed` in one child process; a crash or a hang is a
    result with a "problem" naming the sequence it ended (the driver prints one line per sequence)."""
    cmd = [sys.executable, str(DRIVER), folder, str(seed), str(calls), *flags] + (["--count", str(count)] if count > 1 else [])
    try:
        res = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout * count)
        out, code, err = res.stdout, res.returncode, res.stderr
    except subprocess.TimeoutExpired as e:
        out = e.stdout.decode() if isinstance(e.stdout, bytes) else (e.stdout or "")
        code, err = None, ""
    results = []
    for line in out.strip().splitlines():
        if line.startswith("{"):
            r = json.loads(line)
            if r.get("dead"):
                r["problem"] = f"instance reported dead: {r['dead'][0]}"
            results.append(r)
    done = {r["seed"] for r in results}
    missing = [s for s in range(seed, seed + count) if s not in done]
    if missing:
        what = f"hang: no end within {timeout * count:g} s" if code is None else f"exit status {code}"
        results.append({"seed": missing[0], "problem": f"{what} in sequence {missing[0]}", "stderr": err[-1500:]})
    return results


def _run(folder: str, seed: int, junk: bool) -> dict:
    return run_driver(folder, seed, [] if junk else ["--no-junk-states"])[0]


def _fuzz(folder: str, junk: bool, first_seed: int) -> list[dict]:
    with ThreadPoolExecutor(max_workers=2) as pool:
        return list(pool.map(lambda s: _run(folder, s, junk), range(first_seed, first_seed + SEQUENCES)))


@pytest.mark.parametrize("name", PYTHONFMU)
def test_random_call_sequences_never_crash_hang_or_kill_an_instance(unzipped, name):
    results = _fuzz(unzipped[name], True, SEED)
    problems = [r for r in results if "problem" in r]
    assert not problems, f"{name}: reproduce with python {DRIVER} <unzipped {name}> <seed> {CALLS}: {problems}"
    statuses = {}
    for r in results:
        for k, v in r["statuses"].items():
            statuses[k] = statuses.get(k, 0) + v
    # the sequences did real work and met refusals; nothing came back fatal
    assert statuses.get("0", 0) > 0 and statuses.get("3", 0) > 0 and "4" not in statuses, statuses
    assert sum(r["sequence"].count("doStep") for r in results) > 0


def test_native_fmu_random_call_sequences(unzipped):
    if NATIVE not in unzipped:
        pytest.skip("the native FMU's sources are not there")
    problems = [r for r in _fuzz(unzipped[NATIVE], False, SEED) if "problem" in r]
    assert not problems, problems


def test_native_fmu_junk_states(unzipped):
    if NATIVE not in unzipped:
        pytest.skip("the native FMU's sources are not there")
    problems = [r for r in _fuzz(unzipped[NATIVE], True, SEED + 1000) if "problem" in r]
    assert not problems, problems


@pytest.mark.parametrize("name", PYTHONFMU)
def test_instantiate_arguments_never_crash_and_a_wrong_guid_never_instantiates(unzipped, name):
    results = run_driver(unzipped[name], SEED, ["--instantiate"], count=3 * SEQUENCES)
    problems = [r for r in results if "problem" in r]
    assert not problems, f"{name}: reproduce with python {DRIVER} <unzipped {name}> <seed> 0 --instantiate: {problems}"
    assert any(r["instantiated"] for r in results) and not all(r["instantiated"] for r in results)


def _native_targets(unzipped, variants):
    targets = {}
    if NATIVE in unzipped:
        targets["modal_fmi2"] = (unzipped[NATIVE], [])
    targets.update(variants)
    return targets


@pytest.mark.parametrize("variant", ["modal_fmi2", *NATIVE_VARIANTS])
def test_native_builds_fmi2_fmi3_embedded_call_sequences_and_instantiate_arguments(unzipped, variants, variant):
    targets = _native_targets(unzipped, variants)
    if variant not in targets:
        pytest.skip(f"{variant}: the native FMU's sources are not there")
    folder, flags = targets[variant]
    with ThreadPoolExecutor(max_workers=2) as pool:  # the call sequences and instantiate's arguments, side by side
        sequences = pool.submit(run_driver, folder, SEED + 2000, flags, count=NATIVE_SEQUENCES)
        instantiate = pool.submit(run_driver, folder, SEED + 3000, flags + ["--instantiate"], count=NATIVE_SEQUENCES)
        results = sequences.result() + instantiate.result()
    problems = [r for r in results if "problem" in r]
    assert not problems, f"{variant}: reproduce with python {DRIVER} <unzipped> <seed> {CALLS} {' '.join(flags)}: {problems}"
    statuses = {}
    for r in results:
        for k, v in r["statuses"].items():
            statuses[k] = statuses.get(k, 0) + v
    assert statuses.get("0", 0) > 0 and statuses.get("3", 0) > 0 and "4" not in statuses, statuses
    inst = [r for r in results if "instantiated" in r]
    assert any(r["instantiated"] for r in inst) and not all(r["instantiated"] for r in inst)
