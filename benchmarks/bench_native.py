"""Speed of the native (C) modal catenary FMU against the 0.5 ms real-time budget (not a test).

For the paper's Table 2 presets and for growing Nc + Nm (ratio 115:75, 3 spans), prints the time
of one fmi2DoStep (one internal step per call):
- from the C importer (tests/c/importer.c: dlopen, no Python): the median and 99th percentile
  over a run, and the shift-forward step (an O(Nc^2 + Nm^2) dense projection, once per span),
  timed alone: the FMU is built so that its first step shifts, and the importer repeats that step
  from the saved initial state (fmi2Get/SetFMUstate) and takes the median. Medians, because the
  largest single step of a run on a shared, non-real-time machine measures the OS, not the model;
- through fmpy (ctypes calls from Python, what a Python master pays);
- for the Table 2 presets, the pythonfmu catenary_modal.fmu through fmpy, for comparison;
each as a fraction of the 0.5 ms budget, with the step's stability bound (a 0.5 ms step is stable
only below some Nc + Nm; beyond it the run uses 0.9 of the bound, the cost of a step does not
depend on h). Then the largest Nc + Nm whose regular step, and whose shift step, fit in
0.5 ms, from the measured points (log-log interpolation between them).

Usage: python benchmarks/bench_native.py [--quick]
"""

from __future__ import annotations

import argparse
import math
import re
import subprocess
import tempfile
import zipfile
from pathlib import Path

import numpy as np

from fmus.catenary_modal.assembly import assemble, stability_bound
from fmus.catenary_modal.native import build as nb
from fmus.catenary_modal.parameters import MAX_MODES, PRESETS
from fmus.common.compiler import host_compiler

BUDGET = 0.5e-3
ROOT = Path(__file__).resolve().parents[1]
IMPORTER = ROOT / "tests" / "c" / "importer.c"
N_STEPS = 3000
SPEED = 300 / 3.6  # the ports' start value of `speed`


def compile_importer(work: Path) -> Path:
    exe = work / "importer"
    cmd = host_compiler()
    subprocess.run(cmd + ["-std=c99", "-O2", f"-I{nb.fmi_headers_dir()}", str(IMPORTER), "-o", str(exe), "-ldl"],
                   check=True)
    return exe


def build_case(work: Path, tag: str, preset: str, overrides: dict) -> tuple[Path, Path, float, float]:
    """(fmu, unzipped dir, step used, stability bound) for one configuration, linux64 only."""
    p = nb.parameters(preset, overrides)
    h_max, _ = stability_bound(assemble(p), p.line.damping_alpha, p.line.damping_beta)
    h = min(BUDGET, 0.9 * h_max)
    # the leading contact a quarter of a step's travel before the shift point: the first step shifts
    over = dict(overrides, step=h, x_start=p.shift_position + p.span - 0.25 * h * SPEED)
    out = work / tag
    fmu = nb.build(out, preset, over, platforms=("linux64",))
    unz = out / "unz"
    with zipfile.ZipFile(fmu) as z:
        z.extractall(unz)
    return fmu, unz, h, h_max


def importer_times(exe: Path, unz: Path, h: float, n: int = N_STEPS, repeats: int = 200) -> dict[str, float]:
    """{median, p99, shift} seconds of one fmi2DoStep from the C importer (empty environment)."""
    proc = subprocess.run(["/usr/bin/env", "-i", str(exe), str(unz), repr(n * h), repr(h), str(repeats)],
                          capture_output=True, text=True, check=True)

    def grab(label):
        return float(re.search(label + r": ([0-9.]+)", proc.stderr).group(1)) * 1e-6

    assert "calls during fmi2DoStep: 0" in proc.stderr, proc.stderr
    return {"median": grab("median us per fmi2DoStep"), "p99": grab("p99 us per fmi2DoStep"),
            "shift": grab("first step median us")}


def fmpy_times(fmu: Path, h: float, n: int = N_STEPS) -> float:
    """Mean time of FMU2Slave.doStep (one step per call) through fmpy."""
    from orchestrator.cosim import steptime

    with steptime.open_fmu(fmu, name="b", step=h) as s:
        s.advance(10)
        return s.block(n)[0]


def pythonfmu_times(preset: str, work: Path, n: int = 1000) -> float | None:
    """Mean doStep of the pythonfmu catenary_modal.fmu through fmpy for `preset` (None if absent)."""
    try:
        from fmus.build import ensure

        fmu = ensure(["catenary_modal"], work / "pythonfmu")["catenary_modal"]
    except Exception as e:  # the pythonfmu FMU is the modal helper's; report, do not fail
        print(f"  (pythonfmu catenary_modal.fmu unavailable: {e})")
        return None
    from orchestrator.cosim import steptime

    with steptime.open_fmu(fmu, {"preset": preset}, name="p", step=BUDGET) as s:
        s.advance(10)
        return s.block(n)[0]


def frac(t: float | None) -> str:
    return "-" if t is None else f"{t / BUDGET:8.4f}"


def largest_fitting(ns, ts) -> str:
    """Largest N with t(N) <= budget, log-log interpolated between measured points."""
    ns, ts = np.asarray(ns, float), np.asarray(ts, float)
    ok = ts <= BUDGET
    if ok.all():
        # extrapolate from the last two points (power law), flagged as such
        a = math.log(ts[-1] / ts[-2]) / math.log(ns[-1] / ns[-2])
        n = ns[-1] * (BUDGET / ts[-1]) ** (1 / a)
        return f"about {n:.0f} (extrapolated beyond the largest measured {ns[-1]:.0f}, t ~ N^{a:.2f})"
    i = int(np.argmax(~ok))
    if i == 0:
        return f"below {ns[0]:.0f}"
    a = math.log(ts[i] / ts[i - 1]) / math.log(ns[i] / ns[i - 1])
    n = ns[i - 1] * (BUDGET / ts[i - 1]) ** (1 / a)
    return f"about {n:.0f} (between measured {ns[i - 1]:.0f} and {ns[i]:.0f})"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="fewer sizes")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="bench-native-") as tmp:
        work = Path(tmp)
        exe = compile_importer(work)
        print("time per fmi2DoStep / 0.5 ms budget (one internal step per call; C: empty environment, no Python)")
        head = f"{'C median':>8s} {'C p99':>8s} {'C shift':>8s} {'fmpy':>8s}"
        print(f"{'configuration':>16s} {'Nc+Nm':>6s} {head} {'pythonfmu':>9s} {'h_max (ms)':>10s}")
        for name in PRESETS:
            fmu, unz, h, h_max = build_case(work, name, name, {})
            n_spans, nm, nc = PRESETS[name][:3]
            t = importer_times(exe, unz, h)
            tf = fmpy_times(fmu, h)
            tp = pythonfmu_times(name, work)
            print(f"{name:>16s} {nc + nm:6d} {frac(t['median'])} {frac(t['p99'])} {frac(t['shift'])} {frac(tf)} "
                  f"{frac(tp):>9s} {h_max * 1e3:10.3f}")
        sizes = [100, 190, 400, 800, 1200, 1600] + ([] if args.quick else [2400, 3200, 4000])
        sizes = [n for n in sizes if round(n * 115 / 190) <= MAX_MODES]  # what the parameters take per wire
        print("\ngrowing coordinates, 3 spans, Nc:Nm = 115:75 (run with step = min(0.5 ms, 0.9 h_max))")
        print(f"{'Nc+Nm':>6s} {head} {'h_max (ms)':>10s}")
        ns, regular, shifts, stable = [], [], [], []
        for n in sizes:
            nc = round(n * 115 / 190)
            nm = n - nc
            fmu, unz, h, h_max = build_case(work, f"n{n}", "3s-75-115", {"n_modes_contact": nc, "n_modes_messenger": nm})
            t = importer_times(exe, unz, h, n=2000, repeats=50)
            tf = fmpy_times(fmu, h, n=1000)
            print(f"{n:6d} {frac(t['median'])} {frac(t['p99'])} {frac(t['shift'])} {frac(tf)} {h_max * 1e3:10.3f}")
            ns.append(n)
            regular.append(t["median"])
            shifts.append(t["shift"])
            stable.append(h_max >= BUDGET)
        print("\nlargest Nc + Nm in 0.5 ms (C importer, 3 spans, 115:75):")
        print(f"  regular step (median):  {largest_fitting(ns, regular)}")
        print(f"  shift-forward step:     {largest_fitting(ns, shifts)}")
        st = [n for n, s in zip(ns, stable) if s]
        print(f"  a 0.5 ms step is stable (semi-implicit Euler, highest mode) up to {max(st) if st else 0} "
              f"of the measured sizes")
        print("  paper: 185-190 coordinates on its 2.6 GHz real-time board")


if __name__ == "__main__":
    main()
