"""`catenary-hil rt-bench`: the native catenary and the native pantograph in a closed loop at 2 kHz, measured.

The runner (runner.c; no Python in the loop) loads the native catenary FMU and the native pantograph
FMU (`pantograph_lumped_native`, built for the scenario's preset and parameters) with dlopen and
drives both through the FMI 2.0 API only, with absolute deadlines on CLOCK_MONOTONIC. This module
builds the runner with the host's C compiler (fmus.common.compiler), writes its input (the FMUs'
value references and the scenario's parameters from the model descriptions, less the constants each
build fixes), runs it and reduces its per-step samples:

- `wakeup_us`: time from a step's release (its place on the 0.5 ms grid) to the thread running;
- `compute_us`: time from waking to the end of the step (both doSteps and their gets/sets);
- `missed_deadlines`: steps that ended after the next release.

`rt.json` holds both as {p50, p99, p99_9, p99_99, max}, the steps, the misses, what the system
permitted (mlockall, SCHED_FIFO, the pinned CPU; with the error where refused), the machine (uname,
CPU model, whether the kernel is PREEMPT_RT, the load average) and the scenario; `rt_hist.png` the
histograms. A run with `trace=True` also keeps the closed loop's contact force per step, to compare
with the Python master's run of the same system.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from importlib import resources
from pathlib import Path

import numpy as np

from fmus import registry
from fmus.common import ports
from fmus.common.compiler import CompilerError, host_compiler

SOURCES = ("runner.c",)
HEADERS = ()
# the native builds of the default catenary and pantograph (fmus/registry.py)
CATENARY = registry.model("catenary", registry.DEFAULT_CATENARY).native
PANTOGRAPH = registry.model("pantograph", registry.DEFAULT_PANTOGRAPH).native
PANTOGRAPH_FMU = registry.model("pantograph", PANTOGRAPH).fmu
PERCENTILES = {"p50": 50.0, "p99": 99.0, "p99_9": 99.9, "p99_99": 99.99}
DEFAULT_PRIORITY = 80


class RtBenchError(RuntimeError):
    """The runner cannot be built or run; the message says why."""


def _fmi_headers() -> Path:
    import fmpy
    d = Path(fmpy.__file__).parent / "c-code"
    if not (d / "fmi2Functions.h").is_file():
        raise RtBenchError(f"FMI 2.0 headers not found in {d} (fmpy ships them in fmpy/c-code)")
    return d


def build(work: Path) -> Path:
    """Compile the runner into work/rt_runner (strict warnings as errors)."""
    try:
        compiler = host_compiler()
    except CompilerError as e:
        raise RtBenchError(str(e)) from None
    work = Path(work)
    work.mkdir(parents=True, exist_ok=True)
    src = resources.files("orchestrator.rtbench")
    for name in SOURCES + HEADERS:
        (work / name).write_text((src / name).read_text())
    exe = work / "rt_runner"
    cmd = [*compiler, "-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-ffp-contract=off", f"-I{_fmi_headers()}",
           *[str(work / s) for s in SOURCES], "-o", str(exe), "-ldl"]
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        raise RtBenchError(f"compiling the runner failed: {' '.join(cmd)}\n{r.stderr}")
    return exe


def native_catenaries() -> list[str]:
    """The scenario words of the native catenaries rt-bench may run (fmus/registry.py)."""
    return [m.word for m in registry.models("catenary") if m.is_native]


def scenario(name: str | None = None, seconds: float | None = None, catenary: str | None = None):
    """The rt-bench system: a scenario (default: the shipped `default`) with a native catenary
    (`catenary`, default the default catenary's native build), run for `seconds` (statistics over the
    whole run), checked as the master checks it."""
    from ..scenario import check, load
    word = CATENARY if catenary is None else catenary
    if word not in native_catenaries():
        raise RtBenchError(f"--catenary = {word!r}: the runner loads native FMUs only; known: "
                           f"{', '.join(native_catenaries())}")
    sc = load(name).with_changes(catenary=word)
    if len(sc.pantographs) != 1:
        raise RtBenchError(f"scenario {sc.name!r}: the runner couples one pantograph, the scenario has "
                           f"{len(sc.pantographs)}")
    if seconds is not None:
        sc.duration_s, sc.x_end_m = float(seconds), None
        sc.analysis_from_m = sc.analysis_to_m = None
        sc.analysis_windows = type(sc.analysis_windows)()  # statistics over the whole run only
    check(sc)
    return sc


def catenary_fmu(sc) -> Path:
    """The scenario's native catenary FMU, built (or reused) for its build options (orchestrator.run)."""
    from fmus import build
    from ..cosim.master import MasterError
    from ..run import build_options, fmu_dir
    if sc.catenary_fmu:
        return Path(sc.catenary_fmu)
    name = sc.catenary_fmu_name
    try:
        return build.ensure([name], fmu_dir(), build_options(sc, name))[name]
    except (build.BuildError, OSError) as e:
        raise MasterError(f"cannot build the FMU {name}: {type(e).__name__}: {e}") from e


def pantograph_fmu(sc, out: Path | None = None) -> Path:
    """The native pantograph FMU of the scenario's pantograph 1, built (or reused) by fmus.build for
    its preset and parameters (constants of that build)."""
    from fmus import build
    from ..run import fmu_dir
    pan = sc.pantographs[0]
    sc = sc.with_changes()
    sc.pantographs[0].model = PANTOGRAPH
    options = sc.pantograph_build_options(1)
    try:
        return build.ensure([PANTOGRAPH_FMU], Path(out or fmu_dir()), options)[PANTOGRAPH_FMU]
    except (build.BuildError, OSError) as e:
        raise RtBenchError(f"scenario {sc.name!r}: pantograph 1 (preset {pan.preset!r}, parameters {pan.parameters}): "
                           f"cannot build {PANTOGRAPH_FMU}: {e}") from None


def _unpack(fmu_path: Path, unzip: Path):
    from fmpy import extract, read_model_description
    md = read_model_description(str(fmu_path))
    if unzip.exists():
        shutil.rmtree(unzip)
    extract(str(fmu_path), unzipdir=str(unzip))
    return md, {v.name: v for v in md.modelVariables}


def _parameter_lines(prefix: str, variables: dict, role: str, fmu_name: str, params: dict) -> list[str]:
    """`[prefix]real|integer|boolean|string VR VALUE` of the parameters to set (master.settable_parameters:
    a constant of the build that holds the value already is left out)."""
    from ..cosim.master import settable_parameters
    lines = []
    for name, value in settable_parameters(variables, role, fmu_name, params).items():
        v = variables[name]
        kind = {"Real": "real", "Integer": "integer", "Enumeration": "integer", "Boolean": "boolean",
                "String": "string"}[v.type]
        text = (repr(float(value)) if kind == "real" else str(int(value)) if kind in ("integer", "boolean")
                else str(value))
        lines.append(f"{prefix}{kind} {v.valueReference} {text}")
    return lines


def second_wire(sc, cat_vars: dict, pan_vars: dict, K: int) -> bool:
    """Whether the runner couples the second wire (ports.WIRE2_LINKS): when both FMUs declare its ports.
    A route with overlaps (a strip touches two wires there) is refused when either does not."""
    def declares(names, variables):
        return all(n in variables for k in range(1, K + 1) for n in names(k))

    cat = declares(lambda k: [ports.contact(k, c) for c, _, _ in ports.WIRE2_LINKS], cat_vars)
    pan = declares(lambda k: [ports.strip(k, p) for _, p, _ in ports.WIRE2_LINKS], pan_vars)
    route = sc.route_obj()
    if route is not None and route.overlaps() and not (cat and pan):
        lacking = " and ".join(w for w, ok in (("the catenary FMU", cat), ("the pantograph FMU", pan)) if not ok)
        raise RtBenchError(f"scenario {sc.name!r}: route {route.name!r} has {len(route.overlaps())} overlap(s) where a "
                           f"strip touches two contact wires; {lacking} does not declare the second wire's ports "
                           f"(contact[k].z2/vz2/force2, strip[s].z_wire2/vz_wire2/force2), so the runner cannot couple "
                           f"it (run it with catenary-hil run)")
    return cat and pan


def write_input(sc, fmu_path: Path, work: Path, steps: int, realtime: bool = True, trace: bool = False,
                cpu: int | None = None, priority: int = DEFAULT_PRIORITY, pantograph: Path | None = None) -> Path:
    """The runner's input file for scenario sc (one pantograph) with the catenary FMU at fmu_path and
    the native pantograph FMU at `pantograph` (default: pantograph_fmu(sc))."""
    from ..cosim.master import MasterError
    if len(sc.pantographs) != 1:
        raise RtBenchError(f"scenario {sc.name!r}: the runner couples one pantograph, the scenario has "
                           f"{len(sc.pantographs)}")
    work = Path(work)
    md, vars_ = _unpack(Path(fmu_path), work / "fmu")
    pan_path = Path(pantograph) if pantograph is not None else pantograph_fmu(sc)
    pmd, pvars = _unpack(pan_path, work / "pantograph_fmu")
    K = len(sc.contacts())
    wire2 = second_wire(sc, vars_, pvars, K)
    lines = [f"fmu_dir {(work / 'fmu').resolve()}", f"model_identifier {md.coSimulation.modelIdentifier}",
             f"guid {md.guid}", f"pan_fmu_dir {(work / 'pantograph_fmu').resolve()}",
             f"pan_model_identifier {pmd.coSimulation.modelIdentifier}", f"pan_guid {pmd.guid}",
             f"period {sc.step_s!r}", f"steps {int(steps)}", f"speed {sc.speed!r}", f"realtime {int(realtime)}",
             f"lock_memory {int(realtime)}", f"cpu {-1 if cpu is None else int(cpu)}",
             f"priority {int(priority) if realtime else 0}", f"n_contacts {K}",
             f"vr_speed {vars_['speed'].valueReference}", f"vr_x_train {vars_['x_train'].valueReference}",
             f"pan_vr_speed {pvars['speed'].valueReference}"]
    for k in range(1, K + 1):
        lines.append(f"vr_contact {k} " + " ".join(str(vars_[ports.contact(k, f)].valueReference)
                                                  for f in ("force", "z", "vz")))
        lines.append(f"pan_vr_strip {k} " + " ".join(str(pvars[ports.strip(k, f)].valueReference)
                                                     for f in ("z_wire", "vz_wire", "force", "in_contact")))
        if wire2:
            lines.append(f"vr_contact2 {k} " + " ".join(str(vars_[ports.contact(k, f)].valueReference)
                                                       for f in ("force2", "z2", "vz2")))
            lines.append(f"pan_vr_strip2 {k} " + " ".join(str(pvars[ports.strip(k, f)].valueReference)
                                                         for f in ("z_wire2", "vz_wire2", "force2")))
    # as the master: a catenary parameter the FMU does not declare is dropped
    cat = {n: v for n, v in sc.catenary_fmu_parameters().items()
           if n in vars_ and vars_[n].causality in ("parameter", "local")}
    try:
        lines += _parameter_lines("", vars_, "catenary", Path(fmu_path).name, cat)
        # Gauss-Seidel, catenary first: the pantograph holds the wire of the step's end
        lines += _parameter_lines("pan_", pvars, "pantograph1", pan_path.name,
                                  {"extrapolate_wire": False, **sc.pantograph_fmu_parameters(1)})
    except MasterError as e:  # a parameter the FMU refuses, named with its value and rule
        raise RtBenchError(str(e)) from None
    lines += [f"samples {(work / 'samples.bin').resolve()}", f"report {(work / 'report.json').resolve()}"]
    if trace:
        lines.append(f"trace {(work / 'trace.bin').resolve()}")
    path = work / "input.txt"
    path.write_text("\n".join(lines) + "\n")
    return path


def percentiles(x_us: np.ndarray) -> dict:
    if x_us.size == 0:
        return {k: None for k in (*PERCENTILES, "max")}
    out = {k: float(np.percentile(x_us, q)) for k, q in PERCENTILES.items()}
    out["max"] = float(x_us.max())
    return out


def _kernel_info() -> dict:
    rt = Path("/sys/kernel/realtime")
    preempt_rt = (rt.is_file() and rt.read_text().strip() == "1") or "PREEMPT_RT" in os.uname().version
    return {"preempt_rt": bool(preempt_rt), "cpus": os.cpu_count(), "loadavg": os.getloadavg()}


def run(seconds: float, out: Path, scenario_name: str | None = None, realtime: bool = True, trace: bool = False,
        cpu: int | None = -1, priority: int = DEFAULT_PRIORITY, fmu: Path | None = None, system=None,
        pantograph: Path | None = None, catenary: str | None = None) -> dict:
    """Build and run the runner for `seconds` of simulated (and, in real time, wall) time; write
    out/rt.json (returned) and out/rt_hist.png. cpu = -1 pins to the last CPU this process may use,
    None pins nowhere. system: a Scenario to run instead of scenario(scenario_name, seconds, catenary);
    pantograph: a native pantograph FMU instead of pantograph_fmu(system)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    sc = scenario(scenario_name, seconds, catenary) if system is None else system
    if fmu is None:
        fmu = catenary_fmu(sc)
    steps = sc.n_steps
    if cpu == -1:
        cpu = max(os.sched_getaffinity(0))
    exe = build(out / "build")
    if pantograph is None:
        pantograph = pantograph_fmu(sc)
    inp = write_input(sc, Path(fmu), out, steps, realtime=realtime, trace=trace, cpu=cpu, priority=priority,
                      pantograph=pantograph)
    for name in ("report.json", "samples.bin", "trace.bin", "rt.json"):  # never read a previous run's
        (out / name).unlink(missing_ok=True)
    load_before = os.getloadavg()
    wall0 = time.perf_counter()
    r = subprocess.run([str(exe), str(inp)], capture_output=True, text=True)
    wall = time.perf_counter() - wall0
    report_path = out / "report.json"
    if not report_path.is_file():
        raise RtBenchError(f"the runner failed (exit {r.returncode}): {r.stderr.strip()}")
    rep = json.loads(report_path.read_text())
    n = rep["steps"]
    raw = np.fromfile(out / "samples.bin", dtype=np.int64)
    wake, comp = raw[:n] * 1e-3, raw[n:2 * n] * 1e-3
    budget = sc.step_s * 1e6
    machine = dict(rep["machine"], **_kernel_info(), loadavg_before=load_before)
    res = {"status": rep["status"], "error": rep["error"], "steps": n, "seconds": n * sc.step_s,
           "wall_s": wall,  # the runner process, from start to exit (FMU loading included)
           "period_us": budget, "compute_us": percentiles(comp), "wakeup_us": percentiles(wake),
           "missed_deadlines": rep["missed_deadlines"], "skipped_periods": rep["skipped_periods"],
           # what made the misses: a step misses when wake-up + compute exceeds the period
           "steps_with_wakeup_over_budget": int(np.sum(wake > budget)),
           "steps_with_compute_over_budget": int(np.sum(comp > budget)),
           "compute_p99_99_of_budget": percentiles(comp)["p99_99"] / budget if n else None,
           "compute_max_of_budget": float(comp.max()) / budget if n else None,
           "realtime": rep["realtime"], "permitted": rep["permitted"], "machine": machine,
           "system": {"scenario": sc.name, "catenary_fmu": str(fmu), "pantograph_fmu": str(pantograph),
                      "speed_kmh": sc.speed_kmh, "pantograph": sc.pantographs[0].preset,
                      "x_start_m": sc.x_start_m, "coupling": "gauss-seidel, catenary first"},
           "loss_of_contact_events": rep["loss_of_contact_events"]}
    if trace:
        cols = rep["trace_columns"]
        res["trace_file"] = str(out / "trace.bin")
        res["trace_columns"] = ["time", "x_train"] + [f"contact[{k}].{f}" for k in range(1, (cols - 2) // 3 + 1)
                                                      for f in ("force", "z", "vz")]
    (out / "rt.json").write_text(json.dumps(res, indent=1) + "\n")
    if n:
        plot(wake, comp, budget, out / "rt_hist.png", res)
    if rep["status"] != "completed":
        raise RtBenchError(f"the runner stopped: {rep['error']}")
    return res


def read_trace(out: Path) -> np.ndarray:
    """The closed loop's trace of a run with trace=True, as a structured array (time first)."""
    res = json.loads((Path(out) / "rt.json").read_text())
    names = res["trace_columns"]
    a = np.fromfile(res["trace_file"], dtype=np.float64).reshape(-1, len(names))
    return np.rec.fromarrays(a.T, names=names)


def plot(wake_us: np.ndarray, comp_us: np.ndarray, budget_us: float, path: Path, res: dict) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for ax, x, title in ((axes[0], comp_us, "compute time"), (axes[1], wake_us, "wake-up latency")):
        if not res["realtime"] and x is wake_us:
            ax.text(0.5, 0.5, "free-running: no schedule, no wake-up", ha="center", transform=ax.transAxes)
            ax.set_axis_off()
            continue
        hi = max(float(x.max()), 1.0)
        bins = np.logspace(np.log10(max(float(x.min()), 0.05)), np.log10(hi * 1.05), 120)
        ax.hist(x, bins=bins, color="C0")
        ax.set_xscale("log")
        ax.set_yscale("log")
        q = percentiles(x)
        for key, style in (("p50", ":"), ("p99_99", "--"), ("max", "-")):
            ax.axvline(q[key], color="C3", ls=style, lw=0.8, label=f"{key} {q[key]:.1f} us")
        ax.axvline(budget_us, color="k", lw=1.0, label=f"budget {budget_us:g} us")
        ax.set_xlabel(f"{title} (us)")
        ax.set_ylabel("steps")
        ax.legend(fontsize=8)
    p = res["permitted"]
    fig.suptitle(f"rt-bench: {res['steps']} steps at {1e3 / budget_us:g} kHz, {res['missed_deadlines']} missed; "
                 f"SCHED_FIFO {'yes' if p['sched_fifo'] else 'no'}, mlockall {'yes' if p['mlockall'] else 'no'}, "
                 f"CPU {'pinned' if p['cpu_affinity'] else 'not pinned'}; "
                 f"{'PREEMPT_RT' if res['machine']['preempt_rt'] else 'no real-time kernel'}", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def table(res: dict) -> str:
    rows = [f"{'':<12}" + "".join(f"{k:>10}" for k in (*PERCENTILES, "max"))]
    for key in ("compute_us", "wakeup_us"):
        q = res[key]
        rows.append(f"{key:<12}" + "".join(f"{q[k]:>10.2f}" for k in (*PERCENTILES, "max")))
    p, m = res["permitted"], res["machine"]
    rows.append(f"steps {res['steps']}, missed deadlines {res['missed_deadlines']} "
                f"(budget {res['period_us']:g} us; compute p99.99 = {res['compute_p99_99_of_budget']:.3f} of it); "
                f"steps whose wake-up alone exceeded the budget {res['steps_with_wakeup_over_budget']}, "
                f"whose compute did {res['steps_with_compute_over_budget']}")
    for what in ("mlockall", "sched_fifo", "cpu_affinity"):
        rows.append(f"{what}: " + ("yes" if p[what] else f"no ({p[what + '_error']})"))
    rows.append(f"machine: {m['cpu_model']}, {m['cpus']} CPUs, {m['uname']}; "
                f"{'PREEMPT_RT kernel' if m['preempt_rt'] else 'not a real-time kernel'}; "
                f"load average {m['loadavg_before'][0]:.2f} at the start")
    return "\n".join(rows)


def main(args) -> int:
    """`catenary-hil rt-bench [--seconds S] [--out DIR] [--scenario NAME] [--catenary WORD]`."""
    from ..cosim.master import MasterError
    from ..scenario import ScenarioError, check_out
    if not (args.seconds > 0 and np.isfinite(args.seconds)):
        print(f"error: --seconds = {args.seconds!r} must be a positive number of seconds", file=sys.stderr)
        return 2
    try:
        res = run(args.seconds, check_out(args.out), scenario_name=args.scenario,
                  catenary=getattr(args, "catenary", None))
    except (RtBenchError, ScenarioError, MasterError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(table(res))
    print(f"wrote {Path(args.out) / 'rt.json'} and {Path(args.out) / 'rt_hist.png'}")
    return 0
