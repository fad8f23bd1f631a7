"""Real-time factor of the coupled pantograph-catenary run through the master, with the paper's
Table 2 presets (and the FE reference), and where the time of one communication step goes.

    python benchmarks/bench_coupled.py [--seconds 2.0] [--catenary modal native fe] [--presets ...] [--realtime]

For each catenary build and preset: C270 line, 3-mass pantograph '3mass-hs', 300 km/h, 0.5 ms
step, Gauss-Seidel, `--seconds` of simulated time after one warm-up run (numba caches, FMU
unpacking). Printed per step (us): the catenary's doStep, the pantograph's doStep, the coupling
exchange (FMI get/set of the coupled ports), the recording (reading every port, buffering, CSV),
the master's own bookkeeping, the total, and the real-time factor (wall / simulated time; < 1 is
faster than real time) and the ratio of the step to the 0.5 ms budget. With --realtime, each
configuration then runs paced to the wall clock (soft real time, as `catenary-hil run --realtime`)
and the step-time percentiles and deadline overruns are printed.

Not a test: timings depend on the machine and its load.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

from orchestrator.cosim import master
from orchestrator.run import ensure_fmus
from orchestrator.scenario import load

TABLE2 = ["3s-75-115", "3s-50-135", "5s-75-115-tum", "5s-75-115-tms", "5s-50-135"]


def paced(catenary: str, preset: str | None, seconds: float) -> dict:
    """One run paced to the wall clock: step-time percentiles and overruns (master.run --realtime)."""
    sc = _scenario(catenary, preset, seconds)
    fmus = ensure_fmus(sc)
    with tempfile.TemporaryDirectory() as d:
        rep = master.run(sc, fmus, out=Path(d), progress=False, realtime=True)
    if not rep.ok:
        raise RuntimeError(f"{catenary} {preset}: {rep.reason}")
    return rep.realtime


def _scenario(catenary, preset, seconds):
    sc = load("default").with_changes(catenary=catenary)
    sc.catenary_preset = preset
    sc.x_end_m = None
    sc.duration_s = seconds
    sc.analysis_from_m = sc.analysis_to_m = None
    return sc


def bench(catenary: str, preset: str | None, seconds: float, repeat: int = 2) -> dict:
    sc = _scenario(catenary, preset, seconds)
    fmus = ensure_fmus(sc)
    best = None
    for _ in range(repeat):  # the first run warms up (numba caches, unpacking); keep the best
        with tempfile.TemporaryDirectory() as d:
            t0 = time.perf_counter()
            rep = master.run(sc, fmus, out=Path(d), progress=False)
            total = time.perf_counter() - t0
        if not rep.ok:
            raise RuntimeError(f"{catenary} {preset}: {rep.reason}")
        t = rep.timing()
        t["setup_s"] = total - rep.wall_s
        if best is None or t["per_step_us"] < best["per_step_us"]:
            best = t
    return best


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=2.0, help="simulated time per run (s)")
    ap.add_argument("--catenary", nargs="*", default=["modal", "native", "fe"])
    ap.add_argument("--presets", nargs="*", default=TABLE2)
    ap.add_argument("--realtime", action="store_true", help="also run each configuration paced to the wall clock")
    args = ap.parse_args(argv)
    print(f"coupled run through the master: C270, 3mass-hs, 300 km/h, step 0.5 ms, {args.seconds:g} s simulated; "
          f"{os.cpu_count()} cores, load {os.getloadavg()[0]:.2f}")
    head = (f"{'catenary':<10}{'preset':<15}{'cat doStep':>11}{'pan doStep':>11}{'coupling':>10}{'recording':>10}"
            f"{'total':>8}{'/0.5ms':>8}{'RT factor':>10}")
    print(head)
    print(f"{'':<25}{'(us/step)':>11}")
    for cat in args.catenary:
        presets = [None] if cat == "fe" else args.presets
        for preset in presets:
            try:
                t = bench(cat, preset, args.seconds)
            except Exception as e:  # report and go on: one broken build must not hide the others
                print(f"{cat:<10}{preset or '-':<15}failed: {type(e).__name__}: {str(e)[:120]}")
                continue
            f = t["fmu_doStep_us"]
            print(f"{cat:<10}{preset or '-':<15}{f['catenary']:>11.1f}{f['pantograph1']:>11.1f}"
                  f"{t['coupling_us']:>10.1f}{t['recording_us']:>10.1f}"
                  f"{t['per_step_us']:>8.1f}{t['per_step_us'] / 500:>8.2f}{t['realtime_factor']:>10.3f}")
            sys.stdout.flush()
    if args.realtime:
        print(f"\npaced to the wall clock ({args.seconds:g} s): step time (ms) and deadline overruns of 0.5 ms")
        print(f"{'catenary':<10}{'preset':<15}{'p50':>8}{'p90':>8}{'p99':>8}{'max':>8}{'overruns':>10}{'max lag':>9}")
        for cat in args.catenary:
            for preset in ([None] if cat == "fe" else args.presets):
                try:
                    r = paced(cat, preset, args.seconds)
                except Exception as e:
                    print(f"{cat:<10}{preset or '-':<15}failed: {type(e).__name__}: {str(e)[:120]}")
                    continue
                print(f"{cat:<10}{preset or '-':<15}{r['step_ms_p50']:>8.3f}{r['step_ms_p90']:>8.3f}"
                      f"{r['step_ms_p99']:>8.3f}{r['step_ms_max']:>8.2f}{r['overruns']:>6}/{r['steps']:<5}"
                      f"{r['lag_ms_max']:>7.2f}")
                sys.stdout.flush()
    return 0


if __name__ == "__main__":
    sys.exit(main())
