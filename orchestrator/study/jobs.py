"""A study's coupled run as a job, and the FMUs a study's runs load: what `catenary-hil sweep`,
`paper`, `paper --sweep`, `validate` and `hil` share.

- `fmus_for(scenarios)`: the FMU files of each scenario, built once in the study's own process
  before any job starts (two workers never build the same FMU), each with the build options its
  scenario gives it (fmus/registry.py: a native FMU fixes its preset, line and parameters, so runs
  that differ in them load different builds, fmus.build's variant folders);
- `scenario_job(scenario, folder, fmus)`: one run into its folder (orchestrator.run.run_scenario,
  by default recording the statistics' columns only) returning `summary(folder)`: its status,
  stats.json, wall time, steps and per-step timing, read back from the folder; `recover(folder)`
  is the same for a run whose worker died after its last step;
- `job(...)`: that run as an executor Job in a content-addressed folder (orchestrator.study.executor),
  keyed by the scenario and the bytes of the FMU files it loads, not by where they lie.
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path

STATS_FILE = "stats.json"


def fmus_for(scenarios, root: str | Path | None = None, rig: bool = False) -> list[dict[str, str]]:
    """{FMU key: absolute .fmu path} of each scenario (orchestrator.run.ensure_fmus: its catenary's
    FMU name, each pantograph's Scenario.pantograph_fmu_key), built into `root` (default
    run.fmu_dir()) where missing or stale; a scenario's own FMU files (`fmu = PATH`) are not built.
    `rig`: the HIL rig's FMU too (fmus/registry.py role "rig"), for studies that insert it."""
    from fmus import build, registry

    from ..run import ensure_fmus, fmu_dir

    root = Path(root or fmu_dir())
    built: dict[str, dict[str, str]] = {}  # one build per distinct set of FMU names and options
    out = []
    for sc in scenarios:
        needs = json.dumps({"catenary": [sc.catenary_fmu_name, sc.catenary_entry.build_options(sc)],
                            "pantographs": [[sc.pantograph_fmu_name(p), sc.pantograph_build_options(p)]
                                            for p in range(1, len(sc.pantographs) + 1)]}, sort_keys=True, default=str)
        if needs not in built:
            built[needs] = {k: str(Path(v).resolve()) for k, v in ensure_fmus(sc, root).items()}
        fmus = dict(built[needs])
        if rig:
            from ..cosim.hil_coupling import rig_model

            name = rig_model(sc).fmu
            fmus[name] = str(build.ensure([name], root)[name].resolve())
        out.append(fmus)
    return out


def own_fmus(sc) -> dict[str, str]:
    """The user's own FMU files a scenario names (`fmu = PATH`, with a port map or without), by role,
    as absolute paths: a worker in another folder finds them."""
    files = {"catenary": sc.catenary_fmu} if sc.catenary_fmu else {}
    files.update({f"pantograph{p}": pan.fmu for p, pan in enumerate(sc.pantographs, 1) if pan.fmu})
    return {role: str(Path(f).resolve()) for role, f in files.items()}


def summary(folder: str | Path) -> dict:
    """What a study keeps of a run, read from its folder: {status, reason, stats (stats.json),
    wall_s, steps, per_step_us, fmu_doStep_us {role: us}} (run.json's timing)."""
    from ..analysis import results

    meta = results.read_meta(folder)
    timing = meta.get("timing", {})
    stats_file = Path(folder) / STATS_FILE
    return {"status": meta.get("status", "missing"), "reason": meta.get("reason", f"no run in {folder}"),
            "stats": json.loads(stats_file.read_text()) if stats_file.is_file() else None,
            "wall_s": float(meta.get("wall_s", float("nan"))),
            "steps": int(meta.get("stopped_at", {}).get("step", 0)),
            "per_step_us": timing.get("per_step_us", float("nan")),
            "fmu_doStep_us": dict(timing.get("fmu_doStep_us", {}))}


def scenario_job(scenario, folder: str, fmus: dict | None = None, source: str = "", loop: str = "fast",
                 plots: bool | None = False, files: dict | None = None) -> dict:
    """One coupled run of a study into `folder` (a job of orchestrator.study.executor, in a process of
    its own): `scenario` an orchestrator.scenario.Scenario or its TOML layout as a dict (read with
    scenario.from_dict(scenario, source)), a perturbed repeat already perturbed (its native FMU
    is a build of its own: fmus_for of the perturbed scenario); `fmus` {key: .fmu path} (fmus_for;
    None: built here); `loop`: "fast" records the statistics' columns, "master" every port;
    `plots`: None draws them where the scenario asks. Returns summary(folder); RuntimeError when
    the run did not complete. `files`: own_fmus() of the scenario, where this process finds them."""
    from ..run import run_scenario
    from ..scenario import Scenario, from_dict

    sc = scenario if isinstance(scenario, Scenario) else from_dict(scenario, source)
    for role, path in (files or {}).items():
        if role == "catenary":
            sc.catenary_fmu = path
        else:
            sc.pantographs[int(role.removeprefix("pantograph")) - 1].fmu = path
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # dropped parameters are recorded in run.json
        res = run_scenario(sc, folder, plots=plots, progress=False, overwrite=True, loop=loop,
                           fmus=None if fmus is None else {k: Path(v) for k, v in fmus.items()})
    if not res.report.ok:
        raise RuntimeError(f"the run of {sc.name} {res.report.status}: {res.report.reason}")
    return summary(folder)


def recover(folder: Path) -> dict | None:
    """A run whose worker died after its last step: its summary, when run.json says it completed
    and its statistics were written."""
    s = summary(folder)
    return s if s["status"] == "completed" and s["stats"] is not None else None


def job(scenario, fmus: dict, label: str, root: str | Path, digests: dict | None = None, prefix: str = "",
        key: dict | None = None, files: dict | None = None, **kwargs):
    """scenario_job as an executor Job in a folder under `root` named after its digest: the
    scenario (and `kwargs`, `key`) and the SHA-256 of each FMU file it loads (`digests`: a cache of
    them, {path: digest}, shared by a study's jobs), never the FMU files' or the base file's
    location (an FMU rebuilt with other bytes is another input, another folder). `files`: the
    user's own FMU files (own_fmus), keyed by their content too."""
    from . import executor

    digests = {} if digests is None else digests
    fmus = {k: str(Path(v).resolve()) for k, v in fmus.items()}  # workers may start elsewhere
    for v in fmus.values():
        if v not in digests:
            digests[v] = executor.file_digest(v)
    keyed = {"fmus": {k: digests[v] for k, v in sorted(fmus.items())}, **(key or {})}
    if files:
        keyed["own_fmus"] = {k: digests.setdefault(v, executor.file_digest(v)) for k, v in sorted(files.items())}
        kwargs["files"] = files
    return executor.make_job(scenario_job, {"scenario": scenario, "fmus": fmus, **kwargs}, label, root, key=keyed,
                             recover=recover, prefix=prefix, unkeyed=("fmus", "source", "files"))
