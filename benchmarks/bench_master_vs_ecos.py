"""Per-step cost of one coupled system in the master's one loop and in Ecos, measured in one run:
the master (orchestrator.cosim.master: its compiled loop, orchestrator.cosim.stepper) recording every port to
disk, recording a study's columns (record="statistics", what `sweep`, `paper` and `validate` runs
write), and without a results folder; Ecos (ecospy, stepping the exported SSP, nothing read back).

System: the shipped `default` scenario with the native catenary (c270, 3s-75-115; `--catenary
modal` for the pythonfmu one) and the pythonfmu pantograph (3mass-hs; `--pantograph native` for
`pantograph_lumped_native`, built for the preset as `rt-bench` builds it), 300 km/h, 0.5 ms; the
same FMU files in every loop. Ecos's fixed-step algorithm is the Jacobi scheme; ours run
Gauss-Seidel (the cost per step is the same: the same FMI calls in another order). Each loop runs
`--repeat` times, interleaved, so a change of the machine's load hits all of them alike; the table
gives the median and the best of the repeats, and the ratios use the medians. CPU us/step (median;
our process, Ecos's child with all its threads) is what a step costs the machine: a loop stepping
FMUs in parallel threads would show a wall time below its CPU time.

The FMUs' own cost: `doStep only` steps the started system in the same compiled loop with a program
of the FMUs' doStep calls alone (no exchange, no recording: a C-level loop of doStep calls), and the
master's run.json times every doStep inside the coupled loop (`fmu_doStep_us`); the coupling's
overhead is the master's wall time over the sum of the doStep times.

The goals, printed with their ratios and whether each is met (the master recording every port,
medians): wall time per step at most Ecos's wall time on the same FMUs; CPU time per step below
Ecos's; and, for the native catenary with the native pantograph, wall time within 1.5 times the
FMUs' own doStep cost (`doStep only`). On a shared machine the wall times follow its load: the load
average before and after is printed, and the CPU ratios are the steadier ones.

    python benchmarks/bench_master_vs_ecos.py [--seconds 5] [--repeat 5] [--catenary native|modal]
                                              [--pantograph pythonfmu|native]
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

from orchestrator import scenario
from orchestrator.cosim import master
from orchestrator.cosim.system import compile_system
from orchestrator.exports import ecos, ssp
from orchestrator.run import ensure_fmus


def system(seconds: float, catenary: str = "native", pantograph: str = "pythonfmu") -> scenario.Scenario:
    sc = scenario.load("default").with_changes(catenary=catenary)
    sc.duration_s, sc.x_end_m = float(seconds), None
    sc.analysis_from_m = sc.analysis_to_m = None
    if pantograph == "native":
        from orchestrator import rtbench
        sc.pantographs[0].fmu = str(rtbench.pantograph_fmu(sc))
    return sc


def do_steps_only(sc: scenario.Scenario, fmus: dict) -> tuple[float, float]:
    """(wall, CPU) seconds of the started system's FMUs stepped n times by the compiled loop with
    only their doStep calls in the program."""
    with master.started(compile_system(sc, fmus), None, False, []) as (system, _):
        st = system.stepper
        st.progs = np.array([(st.k.DO_STEP, f) for f in range(len(st.instances))], dtype=np.int64)
        st.n_plain = len(st.progs)
        rows = np.empty((2, len(system.recorder.columns)))
        wall0, cpu0 = time.perf_counter(), time.process_time()
        done, _, fail = st.run(0, sc.n_steps, sc.step_s, sc.n_steps + 1, sc.n_steps + 1, rows, 0)
        wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
        assert fail is None and done == sc.n_steps, fail
    return wall, cpu


def main() -> None:
    args = _arguments()
    warnings.simplefilter("ignore")
    sc = system(args.seconds, args.catenary, args.pantograph)
    fmus = ensure_fmus(sc)
    master.kernels()
    load0 = os.getloadavg()
    us, cpu, dostep_in_loop, failures = measure(sc, fmus, args.repeat)
    load1 = os.getloadavg()
    n = sc.n_steps
    print(f"{args.catenary} catenary, {args.pantograph} pantograph: {n} steps of {sc.step_s * 1e3:g} ms per run, "
          f"{args.repeat} runs each ({len(us['ecos (nothing read back)'])} of Ecos); load average "
          f"{load0[0]:.2f} before, {load1[0]:.2f} after, {os.cpu_count()} CPUs")
    report(us, cpu, 1e6 * statistics.median(dostep_in_loop) / n, failures)
    if args.pantograph != "native":
        print("  (the 1.5 goal is set for the native catenary with the native pantograph: --pantograph native)")


def _arguments() -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=5.0, help="simulated seconds per run")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--catenary", choices=["native", "modal"], default="native",
                    help="native C catenary (default) or the pythonfmu modal one")
    ap.add_argument("--pantograph", choices=["pythonfmu", "native"], default="pythonfmu",
                    help="the pythonfmu pantograph (default) or pantograph_lumped_native")
    return ap.parse_args()


def measure(sc: scenario.Scenario, fmus: dict, repeat: int) -> tuple[dict, dict, list, list]:
    """({loop: wall us/step of each run}, {loop: CPU us/step of each run}, the master's summed doStep
    seconds of each run recording every port, Ecos's lost samples): each loop run `repeat` times,
    interleaved."""
    n = sc.n_steps
    dostep_in_loop = []
    with tempfile.TemporaryDirectory(prefix="bench-ecos-") as d:
        d = Path(d)
        path = ssp.export(sc, fmus, d / "system.ssp")
        failures = []

        def ours(out, record="all"):
            r = master.run(sc, fmus, out=out, progress=False, overwrite=True, record=record)
            if out is not None and record == "all":
                dostep_in_loop.append(sum(r.fmu_step_s.values()))
            return r.wall_s, r.cpu_s

        def eco():
            try:
                r = ecos.run(path, sc.step_s, n, [], ssp.PARAMETER_SET)
            except ecos.EcosError as e:  # a crash of Ecos's child loses that sample, not the benchmark
                failures.append(str(e).splitlines()[0][-120:])
                return None, None
            return r["wall_s"], r["cpu_s"]

        loops = {
            "master (records every port to disk)": lambda: ours(d / "all"),
            "master (a study's columns to disk)": lambda: ours(d / "stats", "statistics"),
            "master (no results folder)": lambda: ours(None),
            "doStep only (the FMUs' own cost)": lambda: do_steps_only(sc, fmus),
            "ecos (nothing read back)": eco,
        }
        us = {name: [] for name in loops}
        cpu = {name: [] for name in loops}
        for _ in range(repeat):
            for name, f in loops.items():
                wall_s, cpu_s = f()
                if wall_s is None:
                    continue
                us[name].append(1e6 * wall_s / n)
                cpu[name].append(1e6 * cpu_s / n)
    return us, cpu, dostep_in_loop, failures


def report(us: dict, cpu: dict, inside: float, failures: list) -> None:
    """The table of the loops (median, best, ratios to Ecos) and the goals; inside: the doStep time
    per step inside the coupled loop, us."""
    med = {k: statistics.median(v) for k, v in us.items()}
    cmed = {k: statistics.median(v) for k, v in cpu.items()}
    ecos_us, ecos_cpu = med["ecos (nothing read back)"], cmed["ecos (nothing read back)"]
    print(f"{'loop':<40}{'median us/step':>16}{'best':>10}{'/ ecos':>10}{'CPU us/step':>14}{'/ ecos CPU':>12}")
    for name, v in us.items():
        print(f"{name:<40}{med[name]:>16.1f}{min(v):>10.1f}{med[name] / ecos_us:>10.2f}{cmed[name]:>14.1f}"
              f"{cmed[name] / ecos_cpu:>12.2f}")
    for f in failures:
        print(f"ecos sample lost: {f}")
    own, own_cpu = med["doStep only (the FMUs' own cost)"], cmed["doStep only (the FMUs' own cost)"]
    rec, rec_cpu = med["master (records every port to disk)"], cmed["master (records every port to disk)"]
    print(f"master recording every port / doStep only: {rec / own:.2f} (CPU {rec_cpu / own_cpu:.2f}); doStep inside "
          f"the coupled loop {inside:.1f} us/step, master recording every port / that: {rec / inside:.2f}")
    best = {k: min(v) for k, v in us.items()}
    b_rec, b_own, b_ecos = (best[k] for k in ("master (records every port to disk)",
                                              "doStep only (the FMUs' own cost)", "ecos (nothing read back)"))
    print("goals, the master recording every port (ratio of the medians, met or not; of the best runs):")
    goals = [("wall time per step at most Ecos's wall time", rec / ecos_us, rec <= ecos_us, b_rec / b_ecos),
             ("CPU time per step below Ecos's CPU time", rec_cpu / ecos_cpu, rec_cpu < ecos_cpu, None),
             ("wall time per step within 1.5 times the FMUs' own doStep (doStep only)", rec / own, rec <= 1.5 * own,
              b_rec / b_own)]
    for text, ratio, met, of_best in goals:
        print(f"  {text:<76}{ratio:>6.2f}  {'met' if met else 'NOT MET':<8}"
              + (f"best {of_best:.2f}" if of_best is not None else ""))


if __name__ == "__main__":
    main()
