"""`catenary-hil paper`: the reference paper's numerical experiments (Facchinetti, Gasparetto, Bruni
2013, section 4) as one command, with our FE catenary as the reference.

What it runs (modified C270 line, 3-mass pantograph, 300 km/h, as the paper's section 4.2):
- Figure 4 (sec. 4.1): static stiffness of the contact wire along one span at 100 N and 200 N, for
  the FE model (`FECatenary.static_stiffness`, nonlinear static solve with slack droppers, on a span
  in the middle of the tension section) and the Table 2 presets 3s-75-115, 3s-50-135, 5s-75-115,
  5s-50-135 (`fmus.catenary_modal.stiffness.stiffness_profile`, the window placed as the model
  places it);
- Figures 5-7 and Table 3 (sec. 4.2): coupled pantograph-catenary runs through the master
  recording the statistics' columns (orchestrator.run.run_scenario(loop="fast"), the FMUs loaded with
  fmpy) for FE, 3s-75-115, 3s-50-135,
  5s-75-115-TUM, 5s-75-115-TMS (and 5s-50-135, which the paper dropped after Figure 4): contact
  point displacement along four spans, 1/3-octave band r.m.s. spectra of displacement and force,
  banded r.m.s. of the force in 0-2, 7-18 and 0-20 Hz (orchestrator.analysis.stats: r.m.s. of the zero-phase
  band-pass filtered force) and the percentage to FE, each row beside the paper's own value.

Every static profile and every coupled run is an independent job of orchestrator.study.executor: as many
at a time as there are cores (--jobs), each in a fresh worker process of its own (or on a Dask
cluster, --scheduler), with a progress bar over the jobs. The FMUs are built once, before. Each job
has a content-addressed folder (the digest of the study, the configuration and the FMU files), so
a study stopped and started again into the same DIR redoes only the jobs that had not finished.

Outputs in DIR: figure4_stiffness.png, figure5_displacement.png, figure6_spectra_displacement.png,
figure7_spectra_force.png, table3.md, table3.json, paper.json (every number behind the figures),
runs/<config>-<digest>/ (each coupled run's results, run.json, stats.json, job.json),
stiffness/<config>-<force>-<digest>/job.json (each static profile).

The paper's FE model and ATR95 data are not public: the numbers are not ours to match one for
one; its findings are (tests/test_paper.py).
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from ..analysis import stats as stats_mod

# --- the paper's configurations and numbers ----------------------------------------------------

# Figure 4: label -> (model, modal preset)
STIFFNESS_CONFIGS: dict[str, tuple[str, str | None]] = {
    "FEM": ("fe", None),
    "3s-75-115": ("modal", "3s-75-115"),
    "3s-50-135": ("modal", "3s-50-135"),
    "5s-75-115": ("modal", "5s-75-115-tum"),  # static: the shift position plays no role
    "5s-50-135": ("modal", "5s-50-135"),
}
# Figures 5-7, Table 3: label -> (model, modal preset); the paper leaves 5s-50-135 out after Figure 4,
# we run it too (its row has no paper value)
COUPLED_CONFIGS: dict[str, tuple[str, str | None]] = {
    "FEM": ("fe", None),
    "3s-75-115": ("modal", "3s-75-115"),
    "3s-50-135": ("modal", "3s-50-135"),
    "5s-75-115-TUM": ("modal", "5s-75-115-tum"),
    "5s-75-115-TMS": ("modal", "5s-75-115-tms"),
    "5s-50-135": ("modal", "5s-50-135"),
}
REFERENCE = "FEM"
BANDS = (("rms_0_2_N", "0-2 Hz"), ("rms_7_18_N", "7-18 Hz"), ("rms_0_20_N", "0-20 Hz"))

# Paper Table 3 (banded force r.m.s., N; % to FEM)
PAPER_TABLE3: dict[str, dict[str, float]] = {
    "FEM": {"rms_0_2_N": 15.35, "rms_7_18_N": 19.11, "rms_0_20_N": 26.73},
    "3s-75-115": {"rms_0_2_N": 16.73, "rms_7_18_N": 17.20, "rms_0_20_N": 26.84,
                  "pct_0_2": 9.02, "pct_7_18": -9.96, "pct_0_20": 0.41},
    "3s-50-135": {"rms_0_2_N": 17.52, "rms_7_18_N": 27.16, "rms_0_20_N": 34.35,
                  "pct_0_2": 14.15, "pct_7_18": 42.16, "pct_0_20": 28.52},
    "5s-75-115-TUM": {"rms_0_2_N": 17.76, "rms_7_18_N": 24.24, "rms_0_20_N": 31.61,
                      "pct_0_2": 15.67, "pct_7_18": 26.83, "pct_0_20": 18.29},
    "5s-75-115-TMS": {"rms_0_2_N": 18.04, "rms_7_18_N": 22.63, "rms_0_20_N": 30.10,
                      "pct_0_2": 17.51, "pct_7_18": 18.42, "pct_0_20": 12.64},
}


def pct_key(band_key: str) -> str:
    """'rms_7_18_N' -> 'pct_7_18'."""
    return "pct_" + band_key[len("rms_"):-len("_N")]


# --- the study ---------------------------------------------------------------------------------

@dataclass(frozen=True)
class Study:
    """Settings of the paper study. Lengths in spans of the line (57 m for c270).

    lead_spans: spans run before the analysis section (start transient of the coupled system);
    analysis_spans: spans of the analysis section (statistics, spectra); Figure 5 shows the first
        four of them (or all, if fewer);
    points_per_span: static stiffness points along the span (Figure 4), supports included;
    stiffness_s_m: explicit points along the span instead of points_per_span;
    record_every: record every n-th communication step (1 = 2 kHz).
    """

    line: str = "c270"
    pantograph: str = "3mass-hs"
    speed_kmh: float = 300.0
    step_s: float = 0.5e-3
    lead_spans: int = 2
    analysis_spans: int = 12
    forces_N: tuple[float, ...] = (100.0, 200.0)
    points_per_span: int = 115
    stiffness_s_m: tuple[float, ...] | None = None  # explicit points along the span instead (m from a support)
    start_span: int = 2  # the train starts this many spans into the line (orchestrator convention)
    f_min_Hz: float = 0.8
    f_max_Hz: float = 25.0
    stiffness_configs: tuple[str, ...] = tuple(STIFFNESS_CONFIGS)
    coupled_configs: tuple[str, ...] = tuple(COUPLED_CONFIGS)

    def span(self) -> float:
        from fmus.common.line import preset
        return float(preset(self.line).span_length)

    def geometry(self) -> dict:
        """Run start and end, analysis section (m along the line)."""
        L = self.span()
        x0 = self.start_span * L
        a = x0 + self.lead_spans * L
        b = a + self.analysis_spans * L
        return {"x_start_m": x0, "x_end_m": b, "x_from_m": a, "x_to_m": b, "span_m": L}


def scenario(study: Study, label: str, model: str, preset: str | None, parameters: dict | None = None):
    """The coupled run of one configuration as an orchestrator Scenario (built in code)."""
    from ..scenario import Pantograph, Scenario

    g = study.geometry()
    return Scenario(
        name=f"paper-{label}", description=f"paper sec. 4.2: {label} on {study.line}, {study.pantograph}, "
                                           f"{study.speed_kmh:g} km/h",
        catenary_model=model, line=study.line, catenary_preset=preset,
        catenary_parameters=dict(parameters or {}),
        pantographs=[Pantograph(preset=study.pantograph, n_strips=1)],
        speed_kmh=study.speed_kmh, x_start_m=g["x_start_m"], x_end_m=g["x_end_m"], step_s=study.step_s,
        analysis_from_m=g["x_from_m"], analysis_to_m=g["x_to_m"], plots=False)


# --- jobs (top-level functions: they run in worker processes, orchestrator.study.executor) ------------

def stiffness_job(study: Study, label: str, model: str, preset: str | None, force: float,
                  folder: str | None = None) -> dict:
    """Static stiffness along one span (s from 0 to L, supports at both ends)."""
    L = study.span()
    s = np.linspace(0.0, L, int(study.points_per_span)) if study.stiffness_s_m is None \
        else np.asarray(study.stiffness_s_m, dtype=float)
    t0 = time.perf_counter()
    if model == "fe":
        from fmus.common.fe import static as fe_static
        from fmus.common.line import load
        line = load(study.line)
        x0 = fe_static.middle_span(line)
        k, slack_at = fe_static.stiffness(line, x0 + s, force, slack=True)
    else:
        from fmus.catenary_modal import static as modal_static
        x0 = 2 * L  # as `catenary-hil stiffness` does
        k, slack_at = modal_static.stiffness(study.line, x0 + s, force, preset=preset, slack=True)
    slack_x = [(np.asarray(v) - x0).tolist() for v in slack_at]
    n_slack = [len(v) for v in slack_x]
    return {"kind": "stiffness", "label": label, "force_N": float(force), "s_m": s.tolist(),
            "stiffness_N_per_m": np.asarray(k, dtype=float).tolist(), "n_slack": list(map(int, n_slack)),
            "slack_s_m": slack_x, "wall_s": time.perf_counter() - t0}


def collect_run(study: Study, label: str, out: str | Path) -> dict:
    """A finished run read back from its folder (results, run.json): the analysis-section signals,
    the statistics (orchestrator.analysis.stats.analyse) and the timings."""
    from ..analysis import results, schema

    meta = results.read_meta(out)
    if meta.get("status") != "completed":
        return {"kind": "run", "label": label, "status": meta.get("status", "missing"),
                "reason": meta.get("reason", f"no completed run in {out}")}
    data = results.read(out)
    st = stats_mod.analyse(data, meta)
    g = study.geometry()
    sig = schema.pantograph_signals(data, meta, 1)
    x = sig.x
    mask = (x >= g["x_from_m"]) & (x <= g["x_to_m"])
    fs = 1.0 / float(np.median(np.diff(data["time"])))
    timing = meta.get("timing", {})
    return {"kind": "run", "label": label, "status": "completed", "fs_Hz": fs,
            "x_m": x[mask], "z_m": sig.z[mask], "force_N": sig.force[mask],
            "stats": st["pantograph1"], "n_steps": int(meta.get("stopped_at", {}).get("step", data.size - 1)),
            "wall_s": float(meta.get("wall_s", float("nan"))),
            "catenary_doStep_us": timing.get("fmu_doStep_us", {}).get("catenary", float("nan")),
            "per_step_us": timing.get("per_step_us", float("nan"))}


SPREAD_MARK = "~"  # job label of repeat k of a configuration: f"{label}~{k}"


def run_jobs(study: Study, configs: list[tuple[str, str, str | None, dict | None]], fmus: dict,
             root: Path, spread: int = 1) -> list:
    """Coupled-run jobs (label, model, preset, parameters) of orchestrator.study.jobs.scenario_job in
    content-addressed folders under root (`<label>-<digest>`): the digest covers the configuration's
    scenario and the FMU files' bytes. spread > 1: also repeats 1 .. spread - 1 of each, perturbed
    at round-off level (orchestrator.run.perturbed; labels `<label>~<k>`)."""
    from . import jobs
    from ..run import perturbed

    digests: dict[str, str] = {}
    out = []
    for (label, model, preset, parameters), k in ((c, k) for c in configs for k in range(max(spread, 1))):
        sc = perturbed(scenario(study, label, model, preset, parameters), k)
        out.append(jobs.job(sc, fmus, f"{label}{SPREAD_MARK}{k}" if k else label, root, digests, prefix=f"{label}-"))
    return out


def run_stats(value: dict) -> dict:
    """Of a coupled run's job (orchestrator.study.jobs.summary): its status, pantograph 1's statistics
    and the catenary's doStep time (us per step)."""
    return {"status": value["status"], "stats": value["stats"]["pantograph1"],
            "catenary_doStep_us": value["fmu_doStep_us"].get("catenary", float("nan"))}


# --- analysis ----------------------------------------------------------------------------------

def table3(runs: dict[str, dict], spread: dict[str, list[dict]] | None = None) -> list[dict]:
    """Rows of Table 3: per configuration our banded r.m.s. and % to FE, the paper's beside them.
    With `spread` ({label: [statistics of each perturbed repeat]}): each value's spread too, as
    `<key>_min`, `<key>_max` over the nominal run and its repeats (the % of repeat k against FE's
    repeat k, or FE's nominal run when FE has fewer repeats)."""
    ref = runs[REFERENCE]["stats"]
    spread = spread or {}
    rows = []
    for label, r in runs.items():
        row = {"config": label}
        reps = [r["stats"], *spread.get(label, [])]
        ref_reps = [ref, *spread.get(REFERENCE, [])]
        for key, _ in BANDS:
            ours = float(r["stats"][key])
            row[key] = ours
            if len(reps) > 1:
                row[key + "_min"], row[key + "_max"] = min(x[key] for x in reps), max(x[key] for x in reps)
            if label != REFERENCE:
                row[pct_key(key)] = 100.0 * (ours - ref[key]) / ref[key]
                if len(reps) > 1:
                    pcts = [100.0 * (x[key] - ref_reps[min(i, len(ref_reps) - 1)][key]) / ref_reps[
                        min(i, len(ref_reps) - 1)][key] for i, x in enumerate(reps)]
                    row[pct_key(key) + "_min"], row[pct_key(key) + "_max"] = min(pcts), max(pcts)
            paper = PAPER_TABLE3.get(label, {})
            row["paper_" + key] = paper.get(key)
            if label != REFERENCE:
                row["paper_" + pct_key(key)] = paper.get(pct_key(key))
        rows.append(row)
    return rows


def table3_markdown(rows: list[dict], study: Study, spreads: dict | None = None) -> str:
    def f(v, fmt):
        return "—" if v is None else format(v, fmt)

    g = study.geometry()
    head = ["configuration"]
    for _, band in BANDS:
        head += [f"{band} ours (N)", f"{band} paper (N)", "% to FE ours", "% to FE paper"]
    lines = ["# Table 3: banded r.m.s. of the contact force, ours beside the paper's",
             "",
             f"{study.line} line, {study.pantograph} pantograph, {study.speed_kmh:g} km/h; analysis section "
             f"{g['x_from_m']:.0f} - {g['x_to_m']:.0f} m ({study.analysis_spans} spans) after {study.lead_spans} "
             f"lead-in spans; reference: our FE catenary. Banded r.m.s. = r.m.s. of the zero-phase Butterworth "
             f"band-pass filtered force fluctuation (orchestrator.analysis.stats). Paper: Facchinetti et al. 2013, Table 3.",
             "",
             "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    def spread(r, k, fmt):
        return "" if k + "_min" not in r else f" ({format(r[k + '_min'], fmt)} .. {format(r[k + '_max'], fmt)})"

    for r in rows:
        cells = [r["config"]]
        for key, _ in BANDS:
            pk = pct_key(key)
            cells += [f(r[key], ".2f") + spread(r, key, ".2f"), f(r.get("paper_" + key), ".2f"),
                      f(r.get(pk), "+.2f") + (spread(r, pk, "+.2f") if pk in r else ""),
                      f(r.get("paper_" + pk), "+.2f")]
        lines.append("| " + " | ".join(cells) + " |")
    n = max((len(v) for v in (spreads or {}).values()), default=0)
    if n:
        lines += ["", f"In brackets: the range over the nominal run and {n} repeat(s) perturbed at round-off level "
                      f"(orchestrator.run.perturbed); digits inside the range carry no information."]
    return "\n".join(lines) + "\n"


def spectra(run: dict, study: Study) -> dict:
    """1/3-octave band r.m.s. spectra of the contact point displacement (mm) and the force (N)."""
    fc, zr = stats_mod.third_octave_rms(np.asarray(run["z_m"]) * 1e3, run["fs_Hz"], study.f_min_Hz, study.f_max_Hz)
    _, Fr = stats_mod.third_octave_rms(np.asarray(run["force_N"]), run["fs_Hz"], study.f_min_Hz, study.f_max_Hz)
    return {"f_Hz": fc, "z_mm": zr, "force_N": Fr}


# --- execution ---------------------------------------------------------------------------------

def default_jobs() -> int:
    from .executor import default_workers
    return default_workers()


def build_fmus(models, out: Path | None = None, study: Study | None = None) -> dict[str, str]:
    """{FMU name: path} of the study's coupled runs with these catenary models, built where missing
    (orchestrator.study.jobs.fmus_for over their scenarios)."""
    from . import jobs

    study = study or Study()
    fmus: dict[str, str] = {}
    for f in jobs.fmus_for([scenario(study, m, m, None) for m in sorted(models)], out):
        fmus.update(f)
    return fmus


def run_study(study: Study, out: str | Path, jobs: int | None = None, progress: bool = True,
              stiffness: bool = True, coupled: bool = True, backend: str = "local",
              scheduler: str | None = None, spread: int = 1) -> dict:
    """Run the study's jobs into `out` (orchestrator.study.executor: `jobs` workers, local processes or
    Dask); return {'stiffness': {label: {force: result}}, 'runs': {label: result}, 'errors': [...]}.
    Jobs completed in `out` before (same study, same FMUs) are read back, not run again.
    spread > 1: each coupled run also repeated spread - 1 times perturbed at round-off level; their
    statistics in res['spread'] = {label: [stats of repeat 1, ...]}."""
    from . import executor

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    pending = []
    if coupled:
        fmus = build_fmus({COUPLED_CONFIGS[c][0] for c in study.coupled_configs}, study=study)
        # the FE run is the longest: submit it first so it never waits for a free worker at the end
        configs = [(label, *COUPLED_CONFIGS[label], None)
                   for label in sorted(study.coupled_configs, key=lambda c: COUPLED_CONFIGS[c][0] != "fe")]
        pending += run_jobs(study, configs, fmus, out / "runs", spread)
    if stiffness:
        for label in study.stiffness_configs:
            model, preset = STIFFNESS_CONFIGS[label]
            for F in study.forces_N:
                kwargs = {"study": study, "label": label, "model": model, "preset": preset, "force": float(F)}
                pending.append(executor.make_job(stiffness_job, kwargs, f"{label}@{F:g}N", out / "stiffness",
                                              prefix=f"{label}-{F:g}N-"))
    outcomes = executor.execute(pending, backend=backend, workers=jobs, scheduler=scheduler, progress=progress,
                                desc="paper")
    res = {"stiffness": {}, "runs": {}, "errors": [], "spread": {}}
    repeats = {}
    for o in outcomes:
        if not o.ok:
            res["errors"].append({"label": o.job.label, "status": o.status, "reason": o.reason})
        elif o.value.get("kind") == "stiffness":
            res["stiffness"].setdefault(o.value["label"], {})[o.value["force_N"]] = o.value
        elif SPREAD_MARK in o.job.label:
            label, k = o.job.label.split(SPREAD_MARK)
            repeats.setdefault(label, {})[int(k)] = run_stats(o.value)["stats"]
        else:
            r = collect_run(study, o.job.label, o.job.folder)
            r["folder"] = str(o.job.folder)
            res["runs"][r["label"]] = r
    # keep the paper's order
    res["runs"] = {c: res["runs"][c] for c in study.coupled_configs if c in res["runs"]}
    res["spread"] = {c: [v[k] for k in sorted(v)] for c, v in repeats.items()}
    return res


def _json(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    raise TypeError(type(o).__name__)


def write_outputs(study: Study, res: dict, out: Path) -> list[Path]:
    """Table 3 (markdown, JSON), paper.json and the four figures."""
    from ..reports import paper_plots

    out = Path(out)
    files = []
    summary = {"study": asdict(study), "geometry": study.geometry(), "errors": res["errors"],
               "stiffness": res["stiffness"]}
    if REFERENCE in res["runs"]:
        rows = table3(res["runs"], res.get("spread"))
        (out / "table3.md").write_text(table3_markdown(rows, study, res.get("spread")))
        (out / "table3.json").write_text(json.dumps({"study": asdict(study), "geometry": study.geometry(),
                                                     "rows": rows, "filter": stats_mod.FILTER_DESCRIPTION},
                                                    indent=2, default=_json))
        files += [out / "table3.md", out / "table3.json"]
        summary["table3"] = rows
    summary["runs"] = {}
    for label, r in res["runs"].items():
        sp = spectra(r, study)
        summary["runs"][label] = {"stats": r["stats"], "spectra": sp, "n_steps": r["n_steps"], "wall_s": r["wall_s"],
                                  "catenary_doStep_us": r["catenary_doStep_us"],
                                  "mean_z_mm": 1e3 * float(np.mean(r["z_m"]))}
    (out / "paper.json").write_text(json.dumps(summary, indent=2, default=_json))
    files.append(out / "paper.json")
    files += paper_plots.figures(study, res, summary, out)
    return files


def main(args) -> int:
    out = Path(getattr(args, "out", None) or "out/paper")
    jobs = getattr(args, "jobs", None)
    if jobs is not None and jobs < 1:
        print(f"catenary-hil paper: --jobs = {jobs}: at least one worker is needed", file=sys.stderr)
        return 2
    from ..scenario import ScenarioError, check_out
    try:
        out = check_out(out)
    except ScenarioError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    study = Study()
    t0 = time.perf_counter()
    print(f"paper study: {len(study.stiffness_configs) * len(study.forces_N)} static profiles, "
          f"{len(study.coupled_configs)} coupled runs on {jobs or default_jobs()} worker(s) -> {out}/", file=sys.stderr)
    spread = 1 if getattr(args, "spread", None) is None else args.spread
    if spread < 1:
        print(f"catenary-hil paper: --spread = {spread}: the number of runs must be at least 1", file=sys.stderr)
        return 2
    res = run_study(study, out, jobs, scheduler=getattr(args, "scheduler", None), spread=spread)
    files = write_outputs(study, res, out)
    if REFERENCE in res["runs"]:
        print((out / "table3.md").read_text())
    for e in res["errors"]:
        print(f"error: {e.get('label')}: {e.get('reason')}", file=sys.stderr)
    print(f"wrote {', '.join(str(f) for f in files)} in {time.perf_counter() - t0:.0f} s", file=sys.stderr)
    return 1 if res["errors"] else 0
