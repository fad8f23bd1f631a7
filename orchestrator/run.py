"""`catenary-hil run [SCENARIO]`: build what is missing, run the coupled simulation, write results,
statistics (stats.json, printed as a table) and plots.

`run_scenario()` is the library form the validation, the paper study, the sweep and the benchmarks
call (the studies with `loop="fast"`: only the statistics' columns recorded).
"""

from __future__ import annotations

import copy
import json
import sys
import warnings
from dataclasses import dataclass
from pathlib import Path

from .analysis import results, stats
from .cosim import master
from .cosim.system import compile_system
from .scenario import Scenario, ScenarioError, check, check_out, checked_notes, load

# where built FMUs go; relative to the working directory unless CATENARY_HIL_FMUS says otherwise


def fmu_dir() -> Path:
    """Where a run builds and finds its FMUs (fmus.build.fmu_dir)."""
    from fmus.build import fmu_dir as where

    return where()


def ensure_fmus(scenario: Scenario, out: Path | None = None) -> dict[str, Path]:
    """The FMU files the scenario needs, built (or rebuilt when their sources or options changed)
    by fmus.build, each for its own build options: {FMU name: path}, and {role: path} for a
    pantograph whose model is built for its own preset and parameters (Scenario.pantograph_fmu_key)."""
    from fmus import build
    out = Path(out or fmu_dir())
    needs = {}  # key -> (FMU name, build options)
    if not scenario.catenary_fmu:
        needs[scenario.catenary_fmu_name] = (scenario.catenary_fmu_name,
                                             build_options(scenario, scenario.catenary_fmu_name))
    for p, pan in enumerate(scenario.pantographs, 1):
        if pan.fmu is None:
            needs[scenario.pantograph_fmu_key(p)] = (scenario.pantograph_fmu_name(p),
                                                     scenario.pantograph_build_options(p))
    names = sorted({name for name, _ in needs.values()})
    try:
        return {key: build.ensure([name], out, opts)[name] for key, (name, opts) in needs.items()}
    except (build.BuildError, OSError) as e:  # a model that cannot be built is a missing FMU: say which and why
        raise master.MasterError(f"cannot build the FMU(s) {', '.join(names)}: {type(e).__name__}: {e}") from e


def build_options(sc: Scenario, name: str) -> dict:
    """The build options of FMU `name` for the scenario (fmus/registry.py): a native catenary FMU
    carries its matrices, so its preset, line and line/model parameters (the FE window's also its
    step) are fixed by its build; the pythonfmu FMUs take none."""
    from fmus import registry
    return registry.by_fmu(name).build_options(sc)


@dataclass
class Outcome:
    report: master.RunReport
    stats: dict | None
    out: Path
    plots: list


LOOPS = ("master", "fast")
SPREAD_DIR = "spread"  # under a run's folder: the perturbed repeats of `run --spread N`
PERTURBATION = ("repeat k moves the start position x_start_m up by k ulps of max(|x_start_m|, 1 m), "
                "the speed down by k ulps and the contact wire tension (on a route: every section's) down by k ulps")


def perturbed(scenario: Scenario, k: int) -> Scenario:
    """Repeat k of a spread run: the scenario with its initial state (the start position) and two
    parameters (the speed, and the contact wire tension, which moves the static design the way a
    different BLAS does) changed in their last bits; k = 0 is the scenario itself."""
    import numpy as np
    if k == 0:
        return scenario
    s = copy.deepcopy(scenario)
    s.x_start_m = float(scenario.x_start_m + k * np.spacing(max(abs(scenario.x_start_m), 1.0)))
    s.speed_kmh = float(scenario.speed_kmh - k * np.spacing(scenario.speed_kmh))
    if scenario.route is not None:  # the route's sections carry their lines: each one's tension, in the route's text
        from dataclasses import replace

        route = scenario.route_obj()
        sections = []
        for sec in route.sections:
            t = float(sec.line.contact_wire.tension)
            sections.append(replace(sec, line=sec.line.with_overrides(
                **{"contact_wire.tension": float(t - k * np.spacing(t))})))
        s.route = replace(route, sections=tuple(sections)).to_toml()
        return s
    tension = float(scenario.line_obj().contact_wire.tension)
    s.catenary_parameters = {**scenario.catenary_parameters,
                             "contact_wire.tension": float(tension - k * np.spacing(tension))}
    return s


def run_scenario(scenario: Scenario, out: str | Path, realtime: bool = False, plots: bool | None = None,
                 progress: bool | None = None, fmus: dict[str, Path] | None = None, overwrite: bool = False,
                 loop: str = "master", spread: int = 1, **master_kw) -> Outcome:
    """Check, build, run, analyse and plot one scenario into folder `out`.

    `loop`: "master" (every port recorded) or "fast" (for studies: only the statistics' columns
    recorded, master.run(record="statistics")); the same loop and numbers either way.

    Raises ScenarioError / MasterError when the system cannot start, results.FolderError when `out`
    is in use or holds an earlier run (unless overwrite); a run that stops later (FMU error, NaN,
    a signal, a full disk) returns with report.status telling so and its partial results kept
    (statistics are computed when the analysis section holds enough samples). Statistics and
    plots read only the columns they need from the record.

    `spread` > 1: the completed run is repeated spread - 1 times perturbed at round-off level
    (`perturbed`, into out/spread/<k>/, statistics only) and stats.json carries, under "spread",
    each statistic's min, max, std and half range over the spread runs (stats.spread)."""
    if loop not in LOOPS:
        raise ValueError(f"loop = {loop!r}: one of {', '.join(LOOPS)}")
    out = Path(out)
    master_kw = dict(master_kw)
    extra = master_kw.pop("notes", ())
    notes = checked_notes(scenario, extra)
    fmus = ensure_fmus(scenario) if fmus is None else fmus
    plan = master_kw.pop("plan", None)
    system = compile_system(scenario, fmus, plan)
    if system.rig is not None and plan is None:  # [rig]: the HIL rig inserted by the plan
        system, fmus = _with_rig(system, fmus)
        plan = system.plan  # the spread's repeats run on it too
    report = _run(system, notes, out, loop, realtime, progress, overwrite, master_kw)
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
    if spread > 1 and st is not None and report.ok:
        kw = {**master_kw, "plan": plan, "notes": extra}
        st["spread"] = _spread(scenario, out, spread, fmus, loop, st, progress, kw)
        (out / "stats.json").write_text(json.dumps(st, indent=2))
    files = []
    if (scenario.plots if plots is None else plots) and report.steps > 1:
        from .reports import plots as plots_mod  # matplotlib only when plotting
        files = plots_mod.plot_run(out)
    return Outcome(report, st, out, files)


def _spread(scenario: Scenario, out: Path, n: int, fmus: dict, loop: str, nominal: dict, progress,
            master_kw: dict) -> dict:
    """The statistics' spread over the nominal run and n - 1 perturbed repeats of it."""
    runs = [nominal]
    ks = range(1, n)
    if progress is not False and sys.stderr.isatty():
        from tqdm import tqdm
        ks = tqdm(ks, desc=f"spread of {scenario.name}", unit="run", file=sys.stderr)
    for k in ks:
        folder = out / SPREAD_DIR / str(k)
        sc = perturbed(scenario, k)
        if build_options(sc, sc.catenary_fmu_name) and not sc.catenary_fmu:  # a native build bakes the line in
            fmus = {**fmus, **ensure_fmus(sc)}
        kw = dict(master_kw)
        notes = checked_notes(sc, kw.pop("notes"))
        rep = _run(compile_system(sc, fmus, kw.pop("plan")), notes, folder, loop, False, False, True, kw)
        if not rep.ok:
            raise master.MasterError(f"spread repeat {k} of {scenario.name} {rep.status}: {rep.reason}")
        order = getattr(scenario, "filter_order", None) or stats.FILTER_ORDER
        st = stats.of_folder(folder, order=order)[0]
        (folder / "stats.json").write_text(json.dumps({**st, "status": rep.status}, indent=2))
        runs.append(st)
    return {**stats.spread(runs), "perturbation": PERTURBATION, "folders": f"{SPREAD_DIR}/1 .. {SPREAD_DIR}/{n - 1}"}


def _with_rig(system, fmus: dict) -> tuple:
    """The system with its [rig] inserted (hil_coupling.with_rig), and `fmus` with the rig FMU."""
    from fmus import build
    from .cosim.hil_coupling import RIG, rig_model, with_rig
    rig = rig_model(system).fmu
    if rig not in fmus:
        fmus = {**fmus, **build.ensure([rig], fmu_dir())}
    system = with_rig(system, fmus, dict(system.rig))
    return system, {**fmus, RIG: system.component(RIG).fmu}


def _run(system, notes: list, out: Path, loop: str, realtime: bool, progress, overwrite: bool,
         master_kw: dict) -> master.RunReport:
    """The compiled system run by the master; `notes`: the scenario check's (scenario.checked_notes)."""
    return master.run_system(system, out=out, realtime=realtime, progress=progress, overwrite=overwrite,
                             record="statistics" if loop == "fast" else "all", notes=notes, **master_kw)


def default_folder(own: Scenario, sc: Scenario) -> str:
    """The results folder name of scenario `sc` run from `own` (the scenario as its file gives it):
    its name, and the catenary model's word when the command line chose another one, so that an
    FE window run of en50318-300 never lands in the folder of its FE run."""
    return sc.name if sc.catenary_model == own.catenary_model else f"{sc.name}-{sc.catenary_model}"


def main(args) -> int:
    try:
        own = load(args.scenario)
        sc = own.with_changes(catenary=args.catenary, speed_kmh=args.speed, coupling=args.coupling)
        notes = check(sc)
        out = check_out(Path(args.out) if args.out else Path("out") / default_folder(own, sc))
        spread = 1 if getattr(args, "spread", None) is None else args.spread
        if spread < 1:
            raise ScenarioError(f"--spread = {spread}: the number of runs must be at least 1")
    except ScenarioError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    for n in notes:
        print(f"note: {n}", file=sys.stderr)
    a, b = sc.analysis()
    print(f"scenario {sc.name}: {sc.catenary_model} catenary ({sc.catenary_fmu_name}), "
          f"{sc.line_label if sc.route is not None else 'line ' + sc.line_obj().name}, "
          f"{len(sc.pantographs)} pantograph(s) {', '.join(p.preset for p in sc.pantographs)}, {sc.speed_kmh:g} km/h, "
          f"x {sc.x_start_m:g} -> {sc.x_end:g} m, analysis {a:g} - {b:g} m, step {sc.step_s * 1e3:g} ms, {sc.coupling}")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("always")
            warnings.showwarning = _show
            res = run_scenario(sc, out, realtime=args.realtime, plots=False if args.no_plots else None,
                               overwrite=getattr(args, "overwrite", False), spread=spread)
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
