"""`catenary-hil run [SCENARIO]`: build what is missing, run the coupled simulation, write results,
statistics (stats.json, printed as a table) and plots.

`run_scenario()` is the library form the validation, the paper study, the sweep and the benchmarks
call (the studies with `loop="fast"`: only the statistics' columns recorded).
"""

from __future__ import annotations

import json
import os
import sys
import warnings
from dataclasses import dataclass
from pathlib import Path

from . import master, results, stats
from .scenario import Scenario, ScenarioError, check, check_out, load

# where built FMUs go; relative to the working directory unless CATENARY_HIL_FMUS says otherwise
DEFAULT_FMU_DIR = "build/fmus"


def fmu_dir() -> Path:
    return Path(os.environ.get("CATENARY_HIL_FMUS", DEFAULT_FMU_DIR))


def ensure_fmus(scenario: Scenario, out: Path | None = None) -> dict[str, Path]:
    """The FMU files the scenario needs, built (or rebuilt when their sources or options changed)
    by fmus.build, each for its own build options."""
    from fmus import build
    out = Path(out or fmu_dir())
    needs = {}
    if not scenario.catenary_fmu:
        needs[scenario.catenary_fmu_name] = build_options(scenario, scenario.catenary_fmu_name)
    if any(p.fmu is None for p in scenario.pantographs):
        needs["pantograph_lumped"] = {}
    try:
        return {name: build.ensure([name], out, opts)[name] for name, opts in needs.items()}
    except (build.BuildError, OSError) as e:  # a model that cannot be built is a missing FMU: say which and why
        raise master.MasterError(f"cannot build the FMU(s) {', '.join(needs)}: {type(e).__name__}: {e}") from e


def build_options(sc: Scenario, name: str) -> dict:
    """The build options of FMU `name` for the scenario: a native catenary FMU carries its matrices,
    so its preset, line and line/model parameters (the FE window's also its step) are fixed by its
    build; the pythonfmu FMUs take none."""
    if name == "catenary_modal_native":
        return {"preset": sc.catenary_preset, "overrides": {"line": sc.line_parameter(), **sc.catenary_parameters}}
    if name == "catenary_fe_window_native":  # no model preset; its step is fixed by the build too
        return {"overrides": {"line": sc.line_parameter(), "step": float(sc.step_s), **sc.catenary_parameters}}
    return {}


@dataclass
class Outcome:
    report: master.RunReport
    stats: dict | None
    out: Path
    plots: list


LOOPS = ("master", "fast")


def run_scenario(scenario: Scenario, out: str | Path, realtime: bool = False, plots: bool | None = None,
                 progress: bool | None = None, fmus: dict[str, Path] | None = None, overwrite: bool = False,
                 loop: str = "master", **master_kw) -> Outcome:
    """Check, build, run, analyse and plot one scenario into folder `out`.

    `loop`: "master" (every port recorded) or "fast" (for studies: only the statistics' columns
    recorded, master.run(record="statistics")); the same loop and numbers either way.

    Raises ScenarioError / MasterError when the system cannot start, results.FolderError when `out`
    is in use or holds an earlier run (unless overwrite); a run that stops later (FMU error, NaN,
    a signal, a full disk) returns with report.status telling so and its partial results kept
    (statistics are computed when the analysis section holds enough samples). Statistics and
    plots read only the columns they need from the record."""
    if loop not in LOOPS:
        raise ValueError(f"loop = {loop!r}: one of {', '.join(LOOPS)}")
    out = Path(out)
    check(scenario)
    fmus = ensure_fmus(scenario) if fmus is None else fmus
    if scenario.rig is not None and master_kw.get("plan") is None:  # [rig]: the HIL rig inserted by the plan
        from fmus import build
        from .hil_coupling import with_rig
        if "hil_rig" not in fmus:
            fmus = {**fmus, **build.ensure(["hil_rig"], fmu_dir())}
        plan, fmus = with_rig(scenario, fmus, scenario.rig)
        master_kw = {**master_kw, "plan": plan}
    report = _run(scenario, fmus, out, loop, realtime, progress, overwrite, master_kw)
    st = None
    try:
        # the scenario's [analysis] filter_order where it has one
        st, sp = stats.of_folder(out, order=getattr(scenario, "filter_order", None) or stats.FILTER_ORDER)
        st["status"] = report.status
        (out / "stats.json").write_text(json.dumps(st, indent=2))
        sp = {p: {k: [float(x) for x in v] for k, v in s.items()} for p, s in sp.items()}
        (out / "spectra.json").write_text(json.dumps({"description": "1/3-octave band r.m.s. over the analysis "
                                                      "section: band centre f_Hz, contact force force_N (N), contact "
                                                      "point height z_m (m)", **sp}, indent=1))
    except stats.StatsError as e:
        if report.ok:
            raise
        warnings.warn(f"no statistics for the stopped run: {e}", RuntimeWarning, stacklevel=2)
    files = []
    if (scenario.plots if plots is None else plots) and report.steps > 1:
        from . import plots as plots_mod  # matplotlib only when plotting
        files = plots_mod.plot_run(out)
    return Outcome(report, st, out, files)


def _run(scenario: Scenario, fmus: dict, out: Path, loop: str, realtime: bool, progress, overwrite: bool,
         master_kw: dict) -> master.RunReport:
    return master.run(scenario, fmus, out=out, realtime=realtime, progress=progress, overwrite=overwrite,
                      record="statistics" if loop == "fast" else "all", **master_kw)


def main(args) -> int:
    try:
        sc = load(args.scenario).with_changes(catenary=args.catenary, speed_kmh=args.speed, coupling=args.coupling)
        notes = check(sc)
        out = check_out(Path(args.out) if args.out else Path("out") / sc.name)
    except ScenarioError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    for n in notes:
        print(f"note: {n}", file=sys.stderr)
    a, b = sc.analysis()
    print(f"scenario {sc.name}: {sc.catenary_model} catenary ({sc.catenary_fmu_name}), line {sc.line_obj().name}, "
          f"{len(sc.pantographs)} pantograph(s) {', '.join(p.preset for p in sc.pantographs)}, {sc.speed_kmh:g} km/h, "
          f"x {sc.x_start_m:g} -> {sc.x_end:g} m, analysis {a:g} - {b:g} m, step {sc.step_s * 1e3:g} ms, {sc.coupling}")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("always")
            warnings.showwarning = _show
            res = run_scenario(sc, out, realtime=args.realtime, plots=False if args.no_plots else None,
                               overwrite=getattr(args, "overwrite", False))
    except (ScenarioError, master.MasterError, results.WriteError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted before the first step", file=sys.stderr)
        return 130
    except OSError as e:  # statistics or plots that cannot be written (the run's record is kept)
        print(f"error: cannot write into {out}: {e}", file=sys.stderr)
        return 1
    rep = res.report
    if res.stats is not None:
        print(stats.format_table(res.stats))
    t = rep.timing()
    print(f"{rep.steps} steps, {rep.time_s:.3f} s simulated in {rep.wall_s:.2f} s wall "
          f"(real-time factor {t['realtime_factor']:.2f}: {t['per_step_us']:.0f} us per {sc.step_s * 1e6:.0f} us step)")
    if rep.realtime:
        r = rep.realtime
        print(f"real time: step time p50 {r['step_ms_p50']:.3f} ms, p90 {r['step_ms_p90']:.3f} ms, p99 "
              f"{r['step_ms_p99']:.3f} ms, max {r['step_ms_max']:.3f} ms against the {r['deadline_ms']:.3f} ms "
              f"deadline; {r['overruns']} overrun(s) in {r['steps']} steps")
    csv = ", results.csv" if results.read_meta(out).get("csv") == results.CSV else ""
    print(f"results in {out}/ ({results.RECORD}{csv}, run.json{', stats.json, spectra.json' if res.stats else ''}"
          f"{', ' + ', '.join(p.name for p in res.plots) if res.plots else ''})")
    if rep.status == "completed":
        return 0
    print(f"run {rep.status}: {rep.reason}", file=sys.stderr)
    print(f"results up to t = {rep.time_s:.4f} s (x_train = {rep.x_train_m:.1f} m) are kept in {out}/", file=sys.stderr)
    return rep.exit_code or 1


def _show(message, category, filename, lineno, file=None, line=None):
    print(f"warning: {message}", file=sys.stderr)
