"""The FE moving window against the full FE: accuracy on the paper's run and the kernel's cost.

Accuracy: the paper's coupled run (C270, 3mass-hs pantograph, 300 km/h, start two spans in, two
lead-in spans, twelve analysis spans: orchestrator/study/paper.py's Study) with the pantograph and
catenary models coupled directly in Python, Gauss-Seidel as the master does (catenary first with
the pantograph's last force, then the pantograph against the wire at the step's end). For the
full FE (catenary_fe) and each window: contact force statistics (orchestrator.analysis.stats: mean, std,
max/min of the 20 Hz filtered force, banded r.m.s. 0-2, 7-18, 0-20 Hz), max uplift at a support,
and the window's difference to the full FE in percent.

Cost: the window's numba kernel (FECatenary's Newmark step on the window's arrays, shifts
included) per 0.5 ms step, one call advancing many steps, and FEWindowCatenary.advance called once
per step (what the FMU's doStep does); best of several repeats, as a fraction of the 0.5 ms budget.

    python benchmarks/bench_fe_window.py                      # recommended window vs the full FE, cost
    python benchmarks/bench_fe_window.py --sweep              # window spans / ahead / element length
    python benchmarks/bench_fe_window.py --convergence        # element length x spans against the 0.25 m full FE
    python benchmarks/bench_fe_window.py --master             # the paper run through the FMUs and the master
    python benchmarks/bench_fe_window.py --lines              # other lines (not used to choose the window)
    python benchmarks/bench_fe_window.py --fmu                # doStep through fmpy, per step (fe-window and fe)
    python benchmarks/bench_fe_window.py --native             # the C step core against the numba kernel
    python benchmarks/bench_fe_window.py --native-fmu         # the native FMU: doStep from the C importer (SCHED_FIFO
                                                              # where permitted, the machine's floor), fmpy
    python benchmarks/bench_fe_window.py --native-fmu --instructions   # and its instructions per doStep
    python benchmarks/bench_fe_window.py --native-fmu --no-rt # the same under the normal scheduler
    python benchmarks/bench_fe_window.py --limits             # the step's floor: bytes / bandwidth, flops / rate
    python benchmarks/bench_fe_window.py --reflection         # wave packet at a window end, dashpot scales
    python benchmarks/bench_fe_window.py --section-end        # a section end ahead (12 vs 16 spans), EN 50318 starts
    python benchmarks/bench_fe_window.py --two-pantographs    # two pantographs in one window, through the master
    python benchmarks/bench_fe_window.py --two-pantographs --separations 200   # the 200 m trailer only
    python benchmarks/bench_fe_window.py --json out.json
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from fmus.catenary_fe.model import FECatenary
from fmus.common.fe.parameters import FEParameters
from fmus.catenary_fe_window.model import FEWindowCatenary
from fmus.catenary_fe_window.parameters import ELEMENT_LENGTH, WindowParameters
from fmus.common.line import preset as line_preset
from fmus.pantograph_lumped.model import LumpedPantograph
from fmus.pantograph_lumped.parameters import preset as pantograph_preset
from orchestrator.analysis import stats

STEP = 0.5e-3
# the native window's doStep as shares of the 0.5 ms budget: the board also runs the rig's I/O, the
# pantograph's safety and the logging in the same step
GOALS = {"median": 0.1, "p99": 0.15, "max": 0.2}


def coupled(cat, speed: float, x_end: float, pantograph: str = "3mass-hs") -> dict:
    """Gauss-Seidel coupled run of one pantograph on `cat` (FECatenary or FEWindowCatenary) from its
    position to x_end: contact force, height and position, uplift at the nearest support per step."""
    o = cat.outputs()
    pan = LumpedPantograph(pantograph_preset(pantograph), z_wire=[o["contact[1].z"]], speed=speed)
    pan.advance(0, [o["contact[1].z"]], [o["contact[1].vz"]], speed)
    n = int(math.ceil((x_end - cat.x_train) / speed / STEP - 1e-6))
    out = {k: np.empty(n) for k in ("force", "z", "x", "uplift")}
    f = [float(pan.force[0])]
    for i in range(n):
        cat.advance(STEP, speed, f)
        o = cat.outputs()
        pan.advance(1, [o["contact[1].z"]], [o["contact[1].vz"]], speed)
        f[0] = float(pan.force[0])
        out["force"][i], out["z"][i], out["x"][i], out["uplift"][i] = f[0], o["contact[1].z"], o["contact[1].x"], \
            o["uplift_support"]
    return out


def summary(run: dict, x_from: float, x_to: float) -> dict:
    mask = (run["x"] >= x_from) & (run["x"] <= x_to)
    st = stats.force_stats(run["force"], 1.0 / STEP, mask).as_dict()
    st["uplift_max_mm"] = stats.uplift_max_mm(run["uplift"], mask)
    return st


def paper_geometry(line: str = "c270") -> dict:
    from orchestrator.study.paper import Study
    return Study(line=line).geometry()


def run_case(line, fe: FEParameters, window: WindowParameters | None, speed: float, g: dict) -> tuple[dict, float]:
    t = time.perf_counter()
    if window is None:
        cat = FECatenary(line, fe, x_start=g["x_start_m"], speed=speed)
    else:
        cat = FEWindowCatenary(line, fe, window, x_start=g["x_start_m"], speed=speed)
    run = coupled(cat, speed, g["x_end_m"])
    return summary(run, g["x_from_m"], g["x_to_m"]), time.perf_counter() - t


KEYS = ("mean_N", "std_N", "max_N", "min_N", "rms_0_2_N", "rms_7_18_N", "rms_0_20_N", "uplift_max_mm")


def pct(st: dict, ref: dict) -> dict:
    return {k: 100.0 * (st[k] / ref[k] - 1.0) for k in KEYS}


def kernel_cost(line, fe: FEParameters, window: WindowParameters, speed: float, steps: int, repeats: int) -> dict:
    """ms per step: one call of many steps (kernel + shifts) and one call per step (the model call)."""
    m = FEWindowCatenary(line, fe, window, x_start=2 * line.span_length, speed=speed)
    m.advance(STEP, speed, [120.0])
    state = m.get_state()
    one, per = [], []
    for _ in range(repeats):
        m.set_state(state)
        t = time.process_time()
        m.advance(steps * STEP, speed, [120.0])
        one.append((time.process_time() - t) / steps * 1e3)
        m.set_state(state)
        t = time.process_time()
        for _ in range(steps):
            m.advance(STEP, speed, [120.0])
        per.append((time.process_time() - t) / steps * 1e3)
    return {"kernel_ms": min(one), "model_call_ms": min(per), "dofs": m.system.n,
            "kernel_budget_fraction": min(one) / (STEP * 1e3), "model_budget_fraction": min(per) / (STEP * 1e3)}


def fmu_cost(name: str, steps: int, speed: float = 300 / 3.6) -> dict:
    """Wall time of each doStep (0.5 ms) of FMU `name` through fmpy on C270 at `speed` from two spans in, with
    set force / get z, vz around it as the master does: median, p99, max, and the largest on a step where the
    leading contact point crossed a support (where fe-window shifts)."""
    from fmus.build import ensure
    from orchestrator.cosim import steptime

    path = ensure([name])[name]
    with steptime.open_fmu(path, name="bench", step=STEP) as fmu:
        dt = fmu.times(steps, {"contact[1].force": 120.0}, ["contact[1].z", "contact[1].vz"])
    x0, L = 2 * 57.0, 57.0
    t_sim = np.arange(steps) * STEP
    shift = np.floor((x0 + speed * (t_sim + STEP)) / L) != np.floor((x0 + speed * t_sim) / L)
    ms = dt * 1e3
    return {"median_ms": float(np.median(ms)), "p99_ms": float(np.percentile(ms, 99)), "max_ms": float(ms.max()),
            "shift_max_ms": float(ms[shift].max()) if shift.any() else float("nan"), "shift_steps": int(shift.sum())}


RT_PRIORITY = 80


def _grab(proc, label, scale=1e-3):
    return float(re.search(re.escape(label) + r": ([0-9.]+)", proc.stderr).group(1)) * scale


def _importer_run(p, load: float, x_start: float, speed: float, L: float) -> dict:
    """One run of the C importer read from its stderr: the FMU's and the floor step's figures, the worst
    steps (each marked where the window shifts), the interrupts and the host's real-time settings."""
    e = {"load": load, "shift_ms": _grab(p, "first step median us"),
         "allocations": int(re.search(r"calls during fmi2DoStep: (\d+)", p.stderr).group(1))}
    for tag, label in (("", "fmi2DoStep"), ("floor_", "floor step")):
        for q in ("median", "p99", "p99.9", "max"):
            e[f"{tag}{q.replace('.', '_')}_ms"] = _grab(p, f"{q} us per {label}")
        m = re.search(re.escape(label) + r": minor page faults (\d+) \(in \d+ steps\), involuntary context "
                      r"switches (\d+)", p.stderr)
        e[f"{tag}faults"], e[f"{tag}switches"] = int(m.group(1)), int(m.group(2))
        m = re.search(re.escape(label) + r": (\d+) steps longer than the median \+ 10 us, (\d+) of them on the "
                      r"([0-9.]+) ms grid", p.stderr)
        e[f"{tag}stretched"], e[f"{tag}on_tick"], e["tick_ms"] = int(m.group(1)), int(m.group(2)), \
            float(m.group(3))
    m = re.search(r"local timer interrupts (-?\d+), all interrupts (-?\d+)", p.stderr)
    e["timer_interrupts"], e["interrupts"] = int(m.group(1)), int(m.group(2))
    e["worst"] = [{"step": int(w[0]), "at_ms": float(w[1]), "us": float(w[2]), "faults": int(w[3]),
                   "switches": int(w[4]), "next_us": float(w[5])} for w in re.findall(
        r"worst fmi2DoStep \d+: step (\d+) at ([0-9.]+) ms, ([0-9.]+) us, faults (\d+), switches (\d+), "
        r"the next ([0-9.]+) us", p.stderr)]
    for w in e["worst"]:  # the window shifts in the step where the leading contact point passes a support
        x = x_start + speed * STEP * np.array([w["step"], w["step"] + 1])
        w["shift"] = bool(np.floor(x[1] / L) != np.floor(x[0] / L))
    e["rt"] = f"host: SCHED_FIFO priority {RT_PRIORITY} for the timed loops" in p.stderr
    m = re.search(r"host: SCHED_FIFO priority \d+ refused: (.*)", p.stderr)
    e["rt_refused"] = m.group(1) if m else None
    e["locked"] = "host: memory locked" in p.stderr
    return e


def native_fmu_cost(spans: int, ahead: int, element: float, steps: int, repeats: int = 200,
                    instructions: bool = False, runs: int = 1, rt: bool = True) -> dict:
    """catenary_fe_window_native on C270 (0.5 ms step), doStep wall time from the C importer (tests/c/importer.c,
    dlopen, empty environment, no Python; memory locked, pinned to the last CPU, outputs written after the run):
    median, p99, p99.9, max over `steps` steps of the default experiment, and the same of the machine's floor (a
    register-only step as long as the median, timed the same way right after), the worst steps with their
    faults and context switches, the CPU's interrupts over the loop and the stretched steps on its timer tick's
    grid; the median of `repeats` repetitions of a first step that shifts the window (x_start a quarter of a
    step's travel before the shift point); the allocations counted inside fmi2DoStep. With `instructions`, the
    instructions executed inside fmi2DoStep counted by valgrind's callgrind (independent of the machine's load):
    per regular step (1000 steps) and per shifting step (100 repetitions of the first step). `runs` runs of the
    importer on the one build: each figure is the median over the runs (each run's in "runs", with the load
    average before it); `rt`: the timed loops under SCHED_FIFO RT_PRIORITY where the system permits it ("rt" in
    the result says whether it did, "rt_refused" why not)."""
    import subprocess
    import tempfile
    import zipfile

    from fmus.catenary_fe_window.native import build as nb
    from fmus.common.compiler import host_compiler
    from fmus.common.native import codegen

    speed, L = 300 / 3.6, 57.0
    root = Path(__file__).resolve().parents[1]
    cpu = max(0, (os.cpu_count() or 1) - 1)
    with tempfile.TemporaryDirectory(prefix="bench-fewin-native-") as tmp:
        tmp = Path(tmp)
        over = {"window_spans": spans, "spans_ahead": ahead, "element_length": element,
                # the leading contact point's span is then s0 + spans_behind; it crosses the next support in step 1
                "x_start": 5 * L - 0.25 * STEP * speed}
        fmu = nb.build(tmp, overrides=over, platforms=("linux64",))
        unz = tmp / "unz"
        with zipfile.ZipFile(fmu) as z:
            z.extractall(unz)
        exe = tmp / "importer"
        cmd = host_compiler()
        subprocess.run(cmd + ["-std=c99", "-O2", f"-I{codegen.fmi_headers_dir()}", str(root / "tests/c/importer.c"),
                              "-o", str(exe), "-ldl"], check=True)
        options = [f"cpu={cpu}", "floor=1", "worst=3"] + ([f"fifo={RT_PRIORITY}"] if rt else [])
        procs, loads = [], []
        for _ in range(runs):
            loads.append(os.getloadavg()[0])
            procs.append(subprocess.run(["/usr/bin/env", "-i", str(exe), str(unz), repr(steps * STEP), repr(STEP),
                                         str(repeats), *options], capture_output=True, text=True, check=True))
        n = int(nb.model(overrides=over).arrays["n"])
        counts = {}
        if instructions:
            def collected(stop: float, rep: int) -> int:
                out = subprocess.run(["valgrind", "--tool=callgrind", "--toggle-collect=fmi2DoStep",
                                      f"--callgrind-out-file={tmp / 'cg.out'}", str(exe), str(unz), repr(stop),
                                      repr(STEP), str(rep)], capture_output=True, text=True, check=True).stderr
                return int(re.search(r"Collected : (\d+)", out).group(1))

            one = collected(STEP, 0)
            counts = {"instructions_per_step": (collected(1000 * STEP, 0) - one) / 999,
                      "instructions_shift_step": (collected(STEP, 100) - one) / 100}

    each = [_importer_run(p, load, over["x_start"], speed, L) for p, load in zip(procs, loads)]
    keys = [k for k, v in each[0].items() if isinstance(v, (int, float)) and not isinstance(v, bool)
            and k not in ("allocations",)]
    med = {k: float(np.median([e[k] for e in each])) for k in keys}
    return {"dofs": n, **med, "allocations": max(e["allocations"] for e in each), "runs": each, "cpu": cpu,
            "rt": all(e["rt"] for e in each), "rt_refused": next((e["rt_refused"] for e in each if e["rt_refused"]),
                                                                 None),
            "locked": all(e["locked"] for e in each), **counts}


LIMITS_C = r"""
/* Read bandwidth over a buffer of B bytes (best of R passes), the rate of independent multiplies and adds
 * (32 lanes of x = x c + d, no FMA), and the latency of one dependent chain y = d b - l y (a multiply and a
 * subtraction, the triangular solve's chain); each the best of many passes of about a millisecond, so that
 * passes another process interrupted do not count. */
#define _POSIX_C_SOURCE 200112L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
static double now(void) { struct timespec t; clock_gettime(CLOCK_MONOTONIC, &t); return t.tv_sec + 1e-9 * t.tv_nsec; }
int main(int argc, char **argv) {
    size_t bytes = (size_t)atof(argv[1]), n = bytes / 8, i;
    int reps = atoi(argv[2]), r;
    double *a = NULL, best = 1e30, s[8] = {0};
    if (argc < 3 || posix_memalign((void **)&a, 64, n * 8)) return 1;
    for (i = 0; i < n; i++) a[i] = 1e-3 * (double)(i % 97);
    for (r = 0; r < reps; r++) {
        double t = now();
        for (i = 0; i + 8 <= n; i += 8) {
            s[0] += a[i]; s[1] += a[i + 1]; s[2] += a[i + 2]; s[3] += a[i + 3];
            s[4] += a[i + 4]; s[5] += a[i + 5]; s[6] += a[i + 6]; s[7] += a[i + 7];
        }
        t = now() - t;
        if (t < best) best = t;
    }
    printf("read_GBps %.3f\n", (double)bytes / best * 1e-9);
    {
        double x[32], c = 0.999999, d = 1e-7, tb = 1e30;
        long k, K = 100000;
        for (i = 0; i < 32; i++) x[i] = 1.0 + (double)i;
        for (r = 0; r < 50; r++) {
            double t = now();
            for (k = 0; k < K; k++)
                for (i = 0; i < 32; i++) x[i] = x[i] * c + d;
            t = now() - t;
            if (t < tb) tb = t;
        }
        for (i = 1; i < 32; i++) x[0] += x[i];
        printf("gflops %.3f\n", 2.0 * 32 * (double)K / tb * 1e-9);
        s[0] += x[0];
    }
    {
        volatile double lv = 0.5, dv = 1.0, bv = 0.25;
        double l = lv, dd = dv, b = bv, y = 0.1, tb = 1e30;
        long k, K = 500000;
        for (r = 0; r < 50; r++) {
            double t = now();
            for (k = 0; k < K; k++) y = dd * b - l * y;
            t = now() - t;
            if (t < tb) tb = t;
        }
        printf("chain_ns %.4f\n", tb / (double)K * 1e9);
        s[0] += y;
    }
    fprintf(stderr, "%g\n", s[0] + s[1] + s[2] + s[3] + s[4] + s[5] + s[6] + s[7]);
    return 0;
}
"""


def step_traffic(spans: int, ahead: int, element: float) -> dict:
    """What one regular step of src/fewin.c must move and compute (no dropper slack, one contact point), counted
    from its loops on the build's step data: doubles read or written per step and distinct bytes (the working
    set), flops in the vectorised loops and rows of the solve's two dependent chains.
      prepare p, q:  read u, v, acc, write p, q (5 n);         13 flops per dof
      M p + K q + c q: read p, q, write rhs (3 n), blocks 13 rb_n; 45 flops per dof
      twisted solve: rhs read and written twice (4 n), L twice (12 n); 22 flops per dof in 2 x n / 2 chained rows
      update: read rhs, u, v, acc, write u, v, acc (7 n);       11 flops per dof"""
    from fmus.catenary_fe_window.native import build as nb

    over = {"window_spans": spans, "spans_ahead": ahead, "element_length": element}
    arr = nb.model(overrides=over).arrays
    n = int(arr["n"])
    rb = max(int(np.asarray(arr[k]).size) for k in arr if k.endswith("rb_c"))
    doubles = 5 * n + 3 * n + 13 * rb + 4 * n + 12 * n + 7 * n
    working = (6 * n + 13 * rb + 6 * n) * 8
    return {"dofs": n, "rb_n": rb, "bytes_moved": 8 * doubles, "working_set_bytes": working,
            "flops_vector": (13 + 45 + 11) * n, "flops_chain": 22 * n, "chain_rows": n}  # two chains of n / 2, twice


def limits(spans: int, ahead: int, element: float, runs: int = 5) -> dict:
    """The floor of one step on this core: bytes moved over the read bandwidth measured at the step's working-set
    size (best of `runs` runs of LIMITS_C, so the least disturbed), vectorised flops over the measured rate, and
    the solve's chains (n / 2 rows per chain, forward and backward) at the measured chain latency."""
    import subprocess
    import tempfile

    from fmus.common.compiler import host_compiler
    t = step_traffic(spans, ahead, element)
    with tempfile.TemporaryDirectory(prefix="bench-fewin-limits-") as tmp:
        src, exe = Path(tmp) / "limits.c", Path(tmp) / "limits"
        src.write_text(LIMITS_C)
        subprocess.run(host_compiler() + ["-std=c99", "-O3", "-mavx2", "-ffp-contract=off", str(src), "-o", str(exe)], check=True)
        best = {"read_GBps": 0.0, "gflops": 0.0, "chain_ns": math.inf}
        for _ in range(runs):
            out = subprocess.run([str(exe), str(t["working_set_bytes"]), "400"], capture_output=True, text=True,
                                 check=True).stdout
            for line in out.splitlines():
                k, v = line.split()
                best[k] = min(best[k], float(v)) if k == "chain_ns" else max(best[k], float(v))
    t_mem = t["bytes_moved"] / (best["read_GBps"] * 1e9) * 1e3
    t_vec = t["flops_vector"] / (best["gflops"] * 1e9) * 1e3
    t_chain = t["chain_rows"] * best["chain_ns"] * 1e-6  # n / 2 rows x 2 passes
    return {**t, **best, "memory_ms": t_mem, "vector_ms": t_vec, "chain_ms": t_chain,
            "floor_ms": max(t_mem, t_vec + t_chain)}


def pulse_response(cat, n: int) -> np.ndarray:
    """Contact-wire velocity at a stationary 20 ms Gaussian force pulse (50 N down: no dropper slackens)."""
    out = np.empty(n)
    for i in range(n):
        t = (i + 1) * STEP
        cat.advance(STEP, 0.0, [-50.0 * math.exp(-((t - 0.06) / 0.015) ** 2)])
        out[i] = cat.outputs()["contact[1].vz"]
    return out


def reflection(scales=(0.5, 0.65, 0.8, 1.0, 1.2), element: float = 0.5) -> None:
    """Error of a 5-span window against the full section at the source 1.5 spans from one end, until the
    other end's reflection arrives (2.5 s), relative to the packet and to the same window with pinned ends."""
    line = line_preset("c270").with_overrides(n_spans=13)
    fe = FEParameters(element_length=element)
    x = 6.5 * line.span_length
    n = round(2.5 / STEP)
    ref = pulse_response(FECatenary(line, fe, x_start=x), n)
    peak, rms0 = np.abs(ref).max(), np.sqrt(np.mean(ref[:400] ** 2))
    pinned = {}
    for ahead, end in ((1, "front"), (3, "back")):
        w = FEWindowCatenary(line, fe, WindowParameters(window_spans=5, spans_ahead=ahead, window_ends="pinned"),
                             x_start=x)
        pinned[end] = np.abs(pulse_response(w, n) - ref).max()
        print(f"pinned {end} end: peak error {pinned[end] / peak:.3f} of the packet")
    for scale in scales:
        for ahead, end in ((1, "front"), (3, "back")):
            w = FEWindowCatenary(line, fe, WindowParameters(window_spans=5, spans_ahead=ahead, absorber_scale=scale),
                                 x_start=x)
            e = pulse_response(w, n) - ref
            print(f"absorbing x {scale:g}, {end} end: peak error {np.abs(e).max() / peak:.3f} of the packet, "
                  f"{np.abs(e).max() / pinned[end]:.3f} of the pinned end's; r.m.s. error "
                  f"{np.sqrt(np.mean(e ** 2)) / rms0:.3f} of the packet's")


def section_end() -> None:
    """The window against the full FE where a section end is ahead of the run (12 spans) or out of reach
    (16), C270 300 km/h 1 m elements; and EN 50318 (en50318 pantograph, 250 km/h) from two starts."""
    L = 57.0
    for ns in (16, 12):
        line = line_preset("c270").with_overrides(n_spans=ns)
        g = {"x_start_m": 2 * L, "x_from_m": 4 * L, "x_to_m": 10 * L, "x_end_m": 10 * L}
        ref, _ = run_case(line, FEParameters(element_length=1.0), None, 300 / 3.6, g)
        st, _ = run_case(line, FEParameters(element_length=1.0), WindowParameters(), 300 / 3.6, g)
        d = pct(st, ref)
        print(f"c270 {ns}-span section, run 2 -> 10 spans: " + ", ".join(f"{k} {d[k]:+.2f} %" for k in KEYS))
    en = line_preset("en50318")
    fe = FEParameters(element_length=0.25)
    v = 250 / 3.6
    for x0 in (0.0, 60.0):
        out = {}
        for label, w in (("fe", None), ("7/3", WindowParameters()), ("5/2", WindowParameters(window_spans=5, spans_ahead=2)),
                         ("3/1", WindowParameters(window_spans=3, spans_ahead=1))):
            cat = FECatenary(en, fe, x_start=x0, speed=v) if w is None else FEWindowCatenary(en, fe, w, x_start=x0,
                                                                                            speed=v)
            out[label] = summary(coupled(cat, v, 480.0, "en50318"), 240.0, 360.0)
        print(f"EN 50318 250 km/h from {x0:g} m, std / 0-2 Hz (N): " + ", ".join(
            f"{k} {o['std_N']:.3f} / {o['rms_0_2_N']:.3f}" for k, o in out.items()))


def two_pantographs(separations=(100.0, 140.0, 200.0), spans: int = WindowParameters.window_spans,
                    ahead: int = WindowParameters.spans_ahead, element: float | None = None) -> dict:
    """The shipped two-pantographs scenario with the trailing pantograph d behind, fe-window (`spans` / `ahead`,
    grown behind for a spread beyond its room: parameters.holding) against fe, through the master; per
    pantograph the window's difference to the full FE in % (and whether each is within TWO_PANTOGRAPH_GOAL_PCT
    in the standard deviation). element: the window's element length (None: the scenario's, the FE's 0.25 m)."""
    import tempfile
    from pathlib import Path

    from orchestrator.run import run_scenario
    from orchestrator.scenario import load
    keys = ("mean_N", "std_N", "max_N", "min_N", "rms_0_2_N", "rms_7_18_N", "rms_0_20_N")
    out = {}
    for d in separations:
        res = {}
        with tempfile.TemporaryDirectory() as tmp:
            win = {"window_spans": spans, "spans_ahead": ahead, **({} if element is None else {"element_length": element})}
            for model, params in (("fe", {}), ("fe-window", win)):
                sc = load("two-pantographs").with_changes(catenary=model)
                sc.pantographs[1].position_m = -d
                sc.x_start_m = 114.0 + d
                sc.catenary_parameters.update(params)
                sc.plots = False
                try:
                    r = run_scenario(sc, Path(tmp) / model, progress=False)
                except Exception as e:  # the window's refusal, reported
                    print(f"{d:g} m apart, {model}: {str(e).splitlines()[0][:300]}")
                    break
                res[model] = {**r.stats, "element": float(sc.catenary_fmu_parameters().get("element_length", 0.25))}
        if len(res) == 2:
            for p in ("pantograph1", "pantograph2"):
                a, b = res["fe"][p], res["fe-window"][p]
                diff = {k: 100 * (b[k] / a[k] - 1) for k in keys}
                out[f"{d:g} m {p}"] = diff
                ok = "meets" if abs(diff["std_N"]) <= TWO_PANTOGRAPH_GOAL_PCT else "misses"
                el = res["fe-window"]["element"]
                print(f"{d:g} m apart, window {spans}/{ahead} at {el:g} m against fe at {res['fe']['element']:g} m, {p} (fe std {a['std_N']:.3f} N): "
                      + ", ".join(f"{k} {v:+.2f} %" for k, v in diff.items())
                      + f"; {ok} the {TWO_PANTOGRAPH_GOAL_PCT:g} % std goal")
    return out


# each pantograph's contact-force standard deviation, fe-window against fe, with a trailing pantograph
TWO_PANTOGRAPH_GOAL_PCT = 2.0


SWEEP = [  # (window_spans, spans_ahead, element_length)
    (3, 1, 0.25), (4, 1, 0.25), (4, 2, 0.25), (5, 1, 0.25), (5, 2, 0.25), (5, 3, 0.25), (6, 2, 0.25), (6, 3, 0.25),
    (6, 4, 0.25), (7, 2, 0.25), (7, 3, 0.25), (7, 4, 0.25), (5, 2, 0.5), (7, 3, 0.5), (7, 3, 1.0),
]


CONVERGENCE_ELEMENTS = (0.25, 0.33, 0.5, 1.0)  # m
CONVERGENCE_WINDOWS = ((7, 3), (7, 2), (6, 3), (6, 2), (5, 2))  # (window_spans, spans_ahead)
BANDS = ("std_N", "rms_0_2_N", "rms_7_18_N", "rms_0_20_N")
# The window's discretisation keeps every band within CONVERGENCE_BOUND_PCT of the full FE at its 0.25 m
# reference elements on any run; the sweep is one run (the paper's), so on it the window and the full FE at the
# same element length must each stay within half that, the other half the margin for other lines and speeds.
CONVERGENCE_BOUND_PCT = 1.0
CONVERGENCE_SAFETY = 2.0


def convergence(elements=CONVERGENCE_ELEMENTS, windows=CONVERGENCE_WINDOWS, json_path=None) -> dict:
    """Paper run: the full FE at 0.25 m (the FE's own element length, the reference) against the full FE and
    every window at each element length; the cheapest window (fewest dofs) whose every band (std, 0-2, 7-18,
    0-20 Hz r.m.s.), and the full FE's at its element length, are within CONVERGENCE_BOUND_PCT /
    CONVERGENCE_SAFETY of the reference."""
    line, speed, g = line_preset("c270"), 300 / 3.6, paper_geometry()
    ref, t = run_case(line, FEParameters(element_length=0.25), None, speed, g)
    print(f"full FE, 0.25 m elements (reference, {t:.0f} s): " + ", ".join(f"{k} {ref[k]:.3f}" for k in KEYS))
    head = f"{'model':>14} {'elem':>5} {'dofs':>6}  " + " ".join(f"{k.removesuffix('_N'):>10}" for k in KEYS)
    print(head + "   worst band (% to the full FE at 0.25 m)")
    rows, fe_worst = {}, {0.25: 0.0}
    for h in elements:
        fe = FEParameters(element_length=h)
        cases = ([("full FE", None)] if h != 0.25 else []) + [
            (f"window {ns}/{na}", WindowParameters(window_spans=ns, spans_ahead=na)) for ns, na in windows]
        for label, w in cases:
            st, _ = run_case(line, fe, w, speed, g)
            d = pct(st, ref)
            if w is None:
                dofs = FECatenary(line, fe, x_start=g["x_start_m"], speed=speed).system.n
            else:
                dofs = FEWindowCatenary(line, fe, w, x_start=g["x_start_m"], speed=speed).system.n
            worst = max(abs(d[k]) for k in BANDS)
            if w is None:
                fe_worst[h] = worst
            rows[f"{label} {h:g} m"] = {"element_length": h, "dofs": dofs, "pct_to_fe_025": d, "worst_band_pct": worst,
                                        "window": None if w is None else [w.window_spans, w.spans_ahead]}
            print(f"{label:>14} {h:>5g} {dofs:>6}  " + " ".join(f"{d[k]:>+9.2f}%" for k in KEYS) + f"   {worst:.2f} %",
                  flush=True)
    limit = CONVERGENCE_BOUND_PCT / CONVERGENCE_SAFETY
    ok = sorted((r["dofs"], r["worst_band_pct"], k) for k, r in rows.items()
                if r["window"] and r["worst_band_pct"] <= limit and fe_worst[r["element_length"]] <= limit)
    print(f"cheapest window with it and the full FE at its element length within {limit:g} % in every band "
          f"({CONVERGENCE_BOUND_PCT:g} % / safety {CONVERGENCE_SAFETY:g}): "
          + (f"{ok[0][2]} ({ok[0][0]} dofs, worst band {ok[0][1]:.2f} %)" if ok else "none"))
    if json_path:
        with open(json_path, "w") as f:
            json.dump({"reference": ref, "rows": rows, "choice": ok[0][2] if ok else None}, f, indent=1)
    return rows


def other_lines():
    """Lines the window was not chosen on: (label, line, speed m/s, start, analysis from, to, end)."""
    en = line_preset("en50318")
    soft = line_preset("c270").with_overrides(presag=0.05, n_spans=16, dropper_positions=tuple(
        5.0 + 47.0 * i / 7 for i in range(8)), **{"contact_wire.tension": 22000.0, "messenger.tension": 14000.0,
                                                  "contact_wire.mass_per_length": 1.07})
    soft = replace(soft, name="c270-soft")
    return [("en50318 250 km/h (from 60 m)", en, 250 / 3.6, 60.0, 240.0, 360.0, 480.0),
            ("c270-soft 250 km/h", soft, 250 / 3.6, 114.0, 228.0, 684.0, 684.0)]


def master_run(model: str, out) -> dict:
    """The paper's coupled run through the FMUs and the master (orchestrator.study.paper.scenario)."""
    from orchestrator.study.paper import Study, scenario
    from orchestrator.run import run_scenario

    res = run_scenario(scenario(Study(), model, model, None), out, progress=False)
    if not res.report.ok:
        raise RuntimeError(f"{model}: {res.report.reason}")
    st = dict(res.stats["pantograph1"])
    st["uplift_max_mm"] = res.stats["uplift_at_support_max_mm"]
    st["doStep_us"] = res.report.timing().get("fmu_doStep_us", {}).get("catenary", float("nan"))
    return st


def master_report(a) -> None:
    """The paper run through the master for fe and fe-window, fe-window in % to fe (--master)."""
    import tempfile
    from pathlib import Path
    with tempfile.TemporaryDirectory() as tmp:
        r = {m: master_run(m, Path(tmp) / m) for m in ("fe", "fe-window")}
    print("paper run through the master (Gauss-Seidel, FMUs), fe-window in % to fe:")
    for k in KEYS + ("doStep_us",):
        print(f"  {k:<14} fe {r['fe'].get(k, float('nan')):10.3f}  fe-window {r['fe-window'].get(k, float('nan')):10.3f}"
              f"  {100 * (r['fe-window'].get(k, float('nan')) / r['fe'].get(k, float('nan')) - 1):+7.2f} %")
    if a.json:
        with open(a.json, "w") as f:
            json.dump(r, f, indent=1)


def native_core_report(a) -> None:
    """The C step core (src/fewin.c) against the numba kernel, CPU time per step (--native)."""
    import tempfile

    from fmus.catenary_fe_window.native.binding import NativeWindow, compile_library, load_library
    with tempfile.TemporaryDirectory() as tmp:
        lib = load_library(compile_library(tmp))
        w = WindowParameters(window_spans=a.spans, spans_ahead=a.ahead)
        m = FEWindowCatenary(line_preset("c270"), FEParameters(element_length=a.element), w, x_start=114.0,
                             speed=300 / 3.6)
        c = NativeWindow(m, lib)
        best = {"C": math.inf, "numba": math.inf}
        for _ in range(a.repeats):
            for name, obj in (("C", c), ("numba", m)):
                t = time.process_time()
                obj.advance(a.steps * STEP, 300 / 3.6, [150.0])
                best[name] = min(best[name], (time.process_time() - t) / a.steps * 1e3)
    print(f"window {a.spans}/{a.ahead}, {a.element:g} m, {m.system.n} dofs, {a.steps} steps x {a.repeats}: C core "
          f"{best['C']:.4f} ms/step ({best['C'] / 0.5:.3f} of 0.5 ms), numba kernel {best['numba']:.4f} ms/step "
          f"({best['numba'] / 0.5:.3f}); shifts {m.shifts}")


def native_fmu_report(a) -> None:
    """catenary_fe_window_native: doStep from the C importer and through fmpy, against the goals (--native-fmu)."""
    import shutil
    c = native_fmu_cost(a.spans, a.ahead, a.element, a.steps, instructions=a.instructions, runs=a.runs, rt=a.rt)
    if a.rt and not c["rt"]:
        print(f"SCHED_FIFO {RT_PRIORITY} is not permitted here ({c['rt_refused']}; it needs CAP_SYS_NICE or an "
              "RLIMIT_RTPRIO): the steps below ran under the normal scheduler, where another process's time slice "
              "sets the max")
    sched = f"SCHED_FIFO {RT_PRIORITY}" if c["rt"] else "the normal scheduler"
    host = (f"{sched} on cpu {c['cpu']}, memory {'locked' if c['locked'] else 'not locked (mlockall refused)'}, "
            "no I/O in the loop")
    if a.runs > 1:
        for i, e in enumerate(c["runs"]):
            print(f"  run {i + 1} (load {e['load']:.1f}): median {e['median_ms'] / 0.5:.3f}, p99 "
                  f"{e['p99_ms'] / 0.5:.3f}, p99.9 {e['p99_9_ms'] / 0.5:.3f} (floor {e['floor_p99_9_ms'] / 0.5:.3f}), "
                  f"max {e['max_ms'] / 0.5:.3f} (floor {e['floor_max_ms'] / 0.5:.3f}), shifting step "
                  f"{e['shift_ms'] / 0.5:.3f}")
    print(f"catenary_fe_window_native, window {a.spans}/{a.ahead}, {a.element:g} m, {c['dofs']} dofs, C importer "
          f"({host}; wall, {a.steps} steps of 0.5 ms{f', medians of {a.runs} runs' if a.runs > 1 else ''}): "
          f"median {c['median_ms']:.4f} ms ({c['median_ms'] / 0.5:.3f} of 0.5 ms), p99 {c['p99_ms']:.4f} ms "
          f"({c['p99_ms'] / 0.5:.3f}), p99.9 {c['p99_9_ms']:.4f} ms ({c['p99_9_ms'] / 0.5:.3f}), max "
          f"{c['max_ms']:.4f} ms ({c['max_ms'] / 0.5:.3f}); a shifting step alone {c['shift_ms']:.4f} ms "
          f"({c['shift_ms'] / 0.5:.3f}); allocations in doStep {c['allocations']}")
    print(f"  the machine's floor (register arithmetic as long as the median step, {a.steps} steps timed the same "
          f"way right after): median {c['floor_median_ms'] / 0.5:.3f}, p99 {c['floor_p99_ms'] / 0.5:.3f}, p99.9 "
          f"{c['floor_p99_9_ms'] / 0.5:.3f}, max {c['floor_max_ms'] / 0.5:.3f}; the FMU's p99.9 "
          f"{(c['p99_9_ms'] - c['floor_p99_9_ms']) * 1e3:+.1f} us and max {(c['max_ms'] - c['floor_max_ms']) * 1e3:+.1f}"
          f" us from it; runs with the max within {GOALS['max']:g}: the FMU's "
          f"{sum(e['max_ms'] / 0.5 <= GOALS['max'] for e in c['runs'])}, the floor's "
          f"{sum(e['floor_max_ms'] / 0.5 <= GOALS['max'] for e in c['runs'])} of {len(c['runs'])}; the largest of all "
          f"runs: the FMU's {max(e['max_ms'] for e in c['runs']) / 0.5:.3f}, the floor's "
          f"{max(e['floor_max_ms'] for e in c['runs']) / 0.5:.3f}")
    print(f"  the tail (medians of the runs): {c['stretched']:.0f} steps over the median + 10 us "
          f"({c['floor_stretched']:.0f} of the floor's), {c['on_tick']:.0f} of them on the {c['tick_ms']:g} ms grid "
          f"of the timer tick through the worst step, {c['timer_interrupts']:.0f} local timer interrupts and "
          f"{c['interrupts']:.0f} interrupts in all on the CPU over the loop; context switches {c['switches']:.0f}, "
          f"minor page faults {c['faults']:.0f} in the steps")
    worst = max((w for e in c["runs"] for w in e["worst"]), key=lambda w: w["us"])
    print(f"  the worst step of all runs: step {worst['step']} ({'a shift' if worst['shift'] else 'no shift'}; "
          f"{worst['us']:.1f} us, faults {worst['faults']}, context switches {worst['switches']}); shift steps among "
          f"the runs' three worst: {sum(w['shift'] for e in c['runs'] for w in e['worst'])} of "
          f"{sum(len(e['worst']) for e in c['runs'])}")
    goals = {"median": (c["median_ms"], GOALS["median"]), "p99": (c["p99_ms"], GOALS["p99"]),
             "max": (c["max_ms"], GOALS["max"]), "shifting step": (c["shift_ms"], GOALS["max"])}
    print("  against the goals (share of 0.5 ms): " + ", ".join(
        f"{k} {v / 0.5:.3f} {'<=' if v / 0.5 <= g else '>'} {g:g}" for k, (v, g) in goals.items())
          + f" (load average {c['load']:.1f} on {os.cpu_count()} cores before the runs: the tail is the machine's "
            "while other processes and guests share its cores)")
    if a.instructions:
        print(f"  instructions inside fmi2DoStep (callgrind): {c['instructions_per_step']:,.0f} per step, "
              f"{c['instructions_shift_step']:,.0f} on a shifting step")
    elif shutil.which("valgrind"):
        print("  (--instructions counts the instructions per doStep with callgrind, independent of the load)")
    if a.json:
        with open(a.json, "w") as f:
            json.dump(c, f, indent=1)
    f = fmu_cost("catenary_fe_window_native", a.steps)
    print(f"catenary_fe_window_native doStep through fmpy (wall, {a.steps} steps, {f['shift_steps']} support "
          f"crossings): median {f['median_ms']:.4f} ms ({f['median_ms'] / 0.5:.3f} of 0.5 ms), p99 "
          f"{f['p99_ms']:.4f}, max {f['max_ms']:.4f}, largest at a crossing {f['shift_max_ms']:.4f} ms")


def limits_report(a) -> None:
    """The step's floor: bytes moved over the measured bandwidth, flops over the measured rate (--limits)."""
    lim = limits(a.spans, a.ahead, a.element)
    print(f"window {a.spans}/{a.ahead}, {a.element:g} m, {lim['dofs']} dofs: a regular step moves "
          f"{lim['bytes_moved'] / 1e6:.2f} MB through a working set of {lim['working_set_bytes'] / 1e6:.2f} MB, "
          f"{lim['flops_vector'] / 1e3:.0f}k vectorisable flops and two dependent chains of {lim['dofs'] // 2} rows "
          "(forward and backward)")
    print(f"  measured here (best of 5): read bandwidth {lim['read_GBps']:.1f} GB/s at that working set, "
          f"{lim['gflops']:.1f} GFLOP/s (multiplies and adds, no FMA), {lim['chain_ns']:.2f} ns per chained row")
    print(f"  floor: memory {lim['memory_ms'] * 1e3:.1f} us, vector flops {lim['vector_ms'] * 1e3:.1f} us + chains "
          f"{lim['chain_ms'] * 1e3:.1f} us = {(lim['vector_ms'] + lim['chain_ms']) * 1e3:.1f} us; the step's floor "
          f"{lim['floor_ms'] * 1e3:.1f} us ({lim['floor_ms'] / 0.5:.3f} of 0.5 ms), memory and compute overlapping; "
          f"{(lim['memory_ms'] + lim['vector_ms'] + lim['chain_ms']) * 1e3:.1f} us if they did not (load average "
          f"{os.getloadavg()[0]:.1f})")


def fmu_report(a) -> None:
    """doStep through fmpy per step of the fe-window and fe FMUs (--fmu)."""
    for name in ("catenary_fe_window", "catenary_fe"):
        c = fmu_cost(name, a.steps)
        print(f"{name} doStep through fmpy (wall, {a.steps} steps, {c['shift_steps']} support crossings): median "
              f"{c['median_ms']:.4f} ms ({c['median_ms'] / 0.5:.3f} of 0.5 ms), p99 {c['p99_ms']:.4f}, max "
              f"{c['max_ms']:.4f}, largest at a crossing {c['shift_max_ms']:.4f} ms")


def lines_report(a) -> None:
    """The window against the full FE on lines it was not chosen on (--lines)."""
    w = WindowParameters(window_spans=a.spans, spans_ahead=a.ahead)
    fe = FEParameters(element_length=a.element)
    for label, line, v, x0, xa, xb, xe in other_lines():
        g = {"x_start_m": x0, "x_from_m": xa, "x_to_m": xb, "x_end_m": xe}
        ref, _ = run_case(line, fe, None, v, g)
        st, _ = run_case(line, fe, w, v, g)
        d = pct(st, ref)
        print(f"{label}: full FE " + ", ".join(f"{k} {ref[k]:.2f}" for k in KEYS))
        print(f"  window {a.spans}/{a.ahead} in % to the full FE: " + ", ".join(f"{k} {d[k]:+.2f}" for k in KEYS))


def window_sweep(a) -> None:
    """The paper run on windows against the full FE at the same element length (the default report): SWEEP
    with --sweep, else the window of --spans, --ahead, --element."""
    line = line_preset("c270")
    speed = 300 / 3.6
    g = paper_geometry()
    print(f"paper run: c270, 3mass-hs, 300 km/h, x {g['x_start_m']:g} -> {g['x_end_m']:g} m, analysis "
          f"{g['x_from_m']:g} - {g['x_to_m']:g} m (Gauss-Seidel, Python coupling)")
    results = {}
    refs = {}
    cases = SWEEP if a.sweep else [(a.spans, a.ahead, a.element)]
    for h in sorted({c[2] for c in cases}):
        refs[h], t = run_case(line, FEParameters(element_length=h), None, speed, g)
        print(f"full FE, {h:g} m elements ({t:.0f} s): " + ", ".join(f"{k} {refs[h][k]:.3f}" for k in KEYS))
    head = f"{'spans':>5} {'ahead':>5} {'elem':>5}  " + " ".join(f"{k.removesuffix('_N'):>11}" for k in KEYS)
    print(head + "   (% to the full FE at the same element length; kernel ms/step)")
    for (ns, na, h) in cases:
        w = WindowParameters(window_spans=ns, spans_ahead=na)
        st, t = run_case(line, FEParameters(element_length=h), w, speed, g)
        d = pct(st, refs[h])
        cost = kernel_cost(line, FEParameters(element_length=h), w, speed, a.steps, a.repeats)
        results[f"{ns}-{na}-{h:g}"] = {"stats": st, "pct_to_fe": d, "cost": cost}
        print(f"{ns:>5} {na:>5} {h:>5g}  " + " ".join(f"{d[k]:>+10.2f}%" for k in KEYS)
              + f"   kernel {cost['kernel_ms']:.4f} ms ({cost['kernel_budget_fraction']:.3f} of 0.5 ms), model call "
                f"{cost['model_call_ms']:.4f} ms, {cost['dofs']} dofs")
    if a.json:
        with open(a.json, "w") as f:
            json.dump({"reference": {str(k): v for k, v in refs.items()}, "windows": results}, f, indent=1)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sweep", action="store_true", help="window spans / spans ahead / element length sweep")
    ap.add_argument("--convergence", action="store_true",
                    help="element length (0.25, 0.33, 0.5 m) x window spans / ahead against the 0.25 m full FE")
    ap.add_argument("--master", action="store_true", help="the paper run through the FMUs (fe and fe-window)")
    ap.add_argument("--reflection", action="store_true", help="wave packet at a window end, dashpot scales")
    ap.add_argument("--section-end", action="store_true", help="a section end ahead of the run; EN 50318 starts")
    ap.add_argument("--two-pantographs", action="store_true", help="two pantographs in one window (master)")
    ap.add_argument("--native", action="store_true", help="the C step core (src/fewin.c) against the numba kernel")
    ap.add_argument("--fmu", action="store_true", help="doStep through fmpy per step (fe-window and fe)")
    ap.add_argument("--native-fmu", action="store_true",
                    help="catenary_fe_window_native: doStep from the C importer (and through fmpy)")
    ap.add_argument("--instructions", action="store_true",
                    help="with --native-fmu: instructions per doStep counted by valgrind's callgrind")
    ap.add_argument("--rt", action=argparse.BooleanOptionalAction, default=True,
                    help="with --native-fmu: the C importer's timed loops under SCHED_FIFO 80 where permitted (the "
                         "default; --no-rt: the normal scheduler)")
    ap.add_argument("--runs", type=int, default=1,
                    help="with --native-fmu: runs of the C importer on one build; each figure the median of the runs")
    ap.add_argument("--limits", action="store_true",
                    help="the step's floor: bytes moved over the measured bandwidth, flops over the measured rate")
    ap.add_argument("--lines", action="store_true", help="the recommended window on other lines")
    ap.add_argument("--separations", type=float, nargs="+", default=[100.0, 140.0, 200.0],
                    help="with --two-pantographs: distances (m) of the trailing pantograph behind the leading one")
    ap.add_argument("--two-element", type=float, default=None,
                    help="with --two-pantographs: the window's element length (default the scenario's)")
    ap.add_argument("--spans", type=int, default=WindowParameters.window_spans)
    ap.add_argument("--ahead", type=int, default=WindowParameters.spans_ahead)
    ap.add_argument("--element", type=float, default=ELEMENT_LENGTH)
    ap.add_argument("--steps", type=int, default=4000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)
    reports = {"master": master_report, "convergence": lambda a: convergence(json_path=a.json), "reflection": lambda a: reflection(), "section_end": lambda a: section_end(),
               "two_pantographs": lambda a: two_pantographs(a.separations, a.spans, a.ahead, a.two_element), "native": native_core_report,
               "limits": limits_report, "native_fmu": native_fmu_report, "fmu": fmu_report, "lines": lines_report}
    chosen = [report for flag, report in reports.items() if getattr(a, flag)]  # the first flag given, as before
    (chosen[0] if chosen else window_sweep)(a)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
