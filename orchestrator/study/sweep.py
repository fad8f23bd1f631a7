"""`catenary-hil sweep STUDY.toml [--scheduler ADDRESS] [--out DIR]`: a design study, a family of
coupled runs made from one base scenario by changing some of its keys, run on Dask
(orchestrator.study.executor: a local cluster on the cores there are, or the running cluster at
ADDRESS), with one table of results and plots of every statistic against every varied value.

Study file:

    name = "speed-tension"               # optional (default: the file's stem)
    base = "en50318-300"                 # a shipped scenario or a scenario file (relative to this file)

    [set]                                # changes applied to every run (not varied)
    "run.x_end_m" = 360.0

    [grid]                               # every combination of these values (the last key fastest)
    "run.speed_kmh" = [250.0, 300.0, 350.0]
    'catenary.parameters."contact_wire.tension"' = [20000.0, 22000.0]

    [random]                             # Monte Carlo: `samples` draws at every grid point
    samples = 20
    seed = 1
    "pantograph[1].parameters.static_force" = { distribution = "normal", mean = 120.0, std = 5.0 }

    [acceptance]                         # optional: the acceptance envelope of a speed sweep
    system = "AC"                        # (orchestrator.analysis.envelope)
    uplift_limit_mm = 120.0

A key is a dotted path into the scenario's TOML layout (orchestrator.scenario): tables by name,
a quoted segment for a name that holds dots (`catenary.parameters."contact_wire.tension"`), the
k-th of an array of tables as `pantograph[k]` (k from 1). A `line.<field>` key (a Line field, e.g.
`line.dropper_height_error_std`) on a base that names its line ([catenary] line = "en50318") makes
that line a [line] table with base = the named line. Missing tables on the way are created,
so a path is only as valid as the scenario it makes: every run's scenario is built
(scenario.from_dict) and checked (scenario.check), and the parameter names under
`catenary.parameters` / `pantograph[k].parameters` are checked against the FMUs' model
descriptions, before anything runs; the first bad key is one `error:` line naming it.

Distributions of [random]: normal (mean, std), uniform (low, high), triangular (low, mode, high),
integers (low, high: a whole number in [low, high], e.g. a seed), choice (values), fixed (value).
The draws come from numpy's default_rng(seed) in the order of the keys in the file, one array of
`samples` per key; sample j has the same values at every grid point (common random numbers, so a
difference between grid points is not noise of different draws).

Output in DIR (default out/<name>): runs.parquet and runs.csv (one row per run: run, sample, the
varied values, status, reason, wall_s, resumed, folder, and every statistic of the run's stats.json
per pantograph, `pantograph<p>.<statistic>`, plus `uplift_at_support_max_mm`), plots/<statistic>.png
(each statistic against each varied value; the spread of the Monte Carlo samples as bands: min-max
and mean +- one standard deviation), study.json, and the runs in runs/<digest>/ (content addressed:
a study stopped and started again into the same DIR redoes only the runs that had not finished).
"""

from __future__ import annotations

import copy
import itertools
import json
import math
import re
import sys
import time
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

STUDY_KEYS = {"name", "description", "base", "set", "grid", "random", "acceptance"}
DISTRIBUTIONS = {"normal": ("mean", "std"), "uniform": ("low", "high"), "triangular": ("low", "mode", "high"),
                 "integers": ("low", "high"), "choice": ("values",), "fixed": ("value",)}
PARAMETER_TABLES = ("catenary", "pantograph")  # <table>.parameters.<FMU parameter name>


class StudyError(ValueError):
    """A study that cannot run; the message names the key, the value and the rule."""


# --- key paths -------------------------------------------------------------------------------

_SEGMENT = re.compile(r'(?:"(?P<quoted>[^"]+)"|(?P<bare>[A-Za-z0-9_\-]+))(?:\[(?P<index>[^\]]*)\])?')


def parse_key(key: str) -> list[str | int]:
    """'pantograph[1].parameters."a.b"' -> ['pantograph', 0, 'parameters', 'a.b'] (indices from 0)."""
    parts: list[str | int] = []
    pos = 0
    while True:
        m = _SEGMENT.match(key, pos)
        if m is None:
            raise StudyError(f"key {key!r}: cannot read a table name at character {pos + 1}; a key is names "
                             f"separated by dots, a quoted name for one that holds dots, [k] for the k-th table")
        parts.append(m["quoted"] if m["quoted"] is not None else m["bare"])
        if m["index"] is not None:
            if not m["index"].isdigit() or int(m["index"]) < 1:
                raise StudyError(f"key {key!r}: index [{m['index']}] must be a whole number from 1")
            parts.append(int(m["index"]) - 1)
        pos = m.end()
        if pos == len(key):
            return parts
        if key[pos] != ".":
            raise StudyError(f"key {key!r}: expected '.' at character {pos + 1}, found {key[pos]!r}")
        pos += 1


def apply(d: dict, key: str, value) -> None:
    """Set the value at the key path in the scenario dict `d` (tables on the way are created)."""
    parts = parse_key(key)
    if parts[0] == "line" and len(parts) > 1 and "line" not in d:
        # a line value of a scenario that names its line: the line becomes a [line] table on that base
        cat = d.get("catenary")
        named = cat.pop("line", "c270") if isinstance(cat, dict) else "c270"
        d["line"] = {"base": named}
    node = d
    for i, part in enumerate(parts[:-1]):
        nxt = parts[i + 1]
        if isinstance(part, int):
            continue  # handled with the name before it
        if isinstance(nxt, int):
            arr = node.get(part)
            if isinstance(arr, dict):  # a single [table] is the first of its array
                arr = node[part] = [arr]
            if arr is None and nxt == 0:
                arr = node[part] = [{}]
            if not isinstance(arr, list) or nxt >= len(arr):
                have = len(arr) if isinstance(arr, list) else 0
                raise StudyError(f"key {key!r}: {part}[{nxt + 1}] does not exist; the base has {have} [[{part}]] "
                                 f"table(s)")
            node = arr[nxt]
        else:
            child = node.setdefault(part, {})
            if not isinstance(child, dict):
                raise StudyError(f"key {key!r}: {part!r} is a value ({child!r}), not a table")
            node = child
    last = parts[-1]
    if isinstance(last, int):
        raise StudyError(f"key {key!r}: ends with an index; name the value inside the table")
    node[last] = value


def parameter_name(key: str) -> tuple[str, int, str] | None:
    """(table, index from 0, parameter) for a key that sets an FMU parameter, else None."""
    parts = parse_key(key)
    if parts[0] in PARAMETER_TABLES:
        rest = parts[1:]
        index = 0
        if rest and isinstance(rest[0], int):
            index, rest = rest[0], rest[1:]
        if len(rest) == 2 and rest[0] == "parameters":
            return str(parts[0]), index, str(rest[1])
    return None


# --- the study -------------------------------------------------------------------------------

@dataclass
class Study:
    name: str
    base: Path
    base_dict: dict
    source: str = ""
    description: str = ""
    fixed: dict = field(default_factory=dict)
    grid: dict = field(default_factory=dict)
    samples: int = 0
    seed: int = 0
    random: dict = field(default_factory=dict)
    acceptance: dict | None = None

    @property
    def varied(self) -> list[str]:
        return list(self.grid) + list(self.random)


def _base_path(base, where: Path) -> Path:
    from ..scenario import shipped

    if not isinstance(base, str) or not base:
        raise StudyError(f"{where}: base = {base!r} must name a shipped scenario or a scenario file")
    for cand in (Path(base), where.parent / base):
        if cand.is_file():
            return cand
    table = shipped()
    if base in table:
        return table[base]
    raise StudyError(f"{where}: base = {base!r}: no such file and no shipped scenario of that name; shipped: "
                     f"{', '.join(sorted(table))}")


def load(path: str | Path) -> Study:
    """Read and check a study file (not yet its scenarios: `plan`)."""
    path = Path(path)
    try:
        d = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise StudyError(f"study file {str(path)!r} not found") from None
    except tomllib.TOMLDecodeError as e:
        raise StudyError(f"{path}: not valid TOML: {e}") from None
    extra = set(d) - STUDY_KEYS
    if extra:
        raise StudyError(f"{path}: unknown key(s) {sorted(extra)} at the top level; known: {sorted(STUDY_KEYS)}")
    if "base" not in d:
        raise StudyError(f"{path}: no base = \"...\"; name the scenario the study changes")
    base = _base_path(d["base"], path)
    base_dict = tomllib.loads(base.read_text())
    for t in ("set", "grid", "random", "acceptance"):
        if t in d and not isinstance(d[t], dict):
            raise StudyError(f"{path}: [{t}] must be a table")
    grid = dict(d.get("grid", {}))
    for k, v in grid.items():
        parse_key(k)
        if not isinstance(v, list) or not v:
            raise StudyError(f"{path}: [grid] {k!r} = {v!r} must be a non-empty array of values")
    rnd = dict(d.get("random", {}))
    samples, seed = rnd.pop("samples", None), rnd.pop("seed", 0)
    if rnd and samples is None:
        raise StudyError(f"{path}: [random] has distributions but no samples = N")
    if samples is not None and (not isinstance(samples, int) or isinstance(samples, bool) or samples < 1):
        raise StudyError(f"{path}: [random] samples = {samples!r} must be a whole number >= 1")
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        raise StudyError(f"{path}: [random] seed = {seed!r} must be a whole number >= 0")
    for k, spec in rnd.items():
        parse_key(k)
        _check_distribution(path, k, spec)
    both = set(grid) & set(rnd)
    if both:
        raise StudyError(f"{path}: key(s) {sorted(both)} both in [grid] and [random]; vary each in one way")
    fixed = dict(d.get("set", {}))
    for k in fixed:
        parse_key(k)
    if "acceptance" in d:
        from ..analysis.envelope import SPEED, EnvelopeError, criteria
        try:
            criteria(d["acceptance"])
        except EnvelopeError as e:
            raise StudyError(f"{path}: {e}") from None
        if SPEED not in grid and SPEED not in rnd:
            raise StudyError(f"{path}: [acceptance] is the envelope of a speed sweep; vary {SPEED!r} in [grid]")
    return Study(name=d.get("name", path.stem), base=base, base_dict=base_dict, source=str(path),
                 description=d.get("description", ""), fixed=fixed, grid=grid, samples=int(samples or 0),
                 seed=int(seed), random=rnd, acceptance=d.get("acceptance"))


def _check_distribution(path, key: str, spec) -> None:
    if not isinstance(spec, dict) or "distribution" not in spec:
        raise StudyError(f"{path}: [random] {key!r} = {spec!r} must be a table {{ distribution = \"...\", ... }}")
    dist = spec["distribution"]
    if dist not in DISTRIBUTIONS:
        raise StudyError(f"{path}: [random] {key!r}: distribution = {dist!r} is not one of "
                         f"{', '.join(DISTRIBUTIONS)}")
    need = set(DISTRIBUTIONS[dist])
    have = set(spec) - {"distribution"}
    if have != need:
        raise StudyError(f"{path}: [random] {key!r}: distribution {dist!r} takes {sorted(need)}; got {sorted(have)}")
    if dist == "normal" and not spec["std"] >= 0:
        raise StudyError(f"{path}: [random] {key!r}: std = {spec['std']!r} must be >= 0")
    if dist in ("uniform", "integers") and not spec["low"] <= spec["high"]:
        raise StudyError(f"{path}: [random] {key!r}: low = {spec['low']!r} must be <= high = {spec['high']!r}")
    if dist == "triangular" and not spec["low"] <= spec["mode"] <= spec["high"]:
        raise StudyError(f"{path}: [random] {key!r}: low <= mode <= high does not hold")
    if dist == "choice" and not (isinstance(spec["values"], list) and spec["values"]):
        raise StudyError(f"{path}: [random] {key!r}: values must be a non-empty array")


def draws(study: Study) -> dict[str, list]:
    """The Monte Carlo values, `samples` per random key (numpy default_rng(seed), keys in file order)."""
    rng = np.random.default_rng(study.seed)
    out = {}
    n = study.samples
    for k, s in study.random.items():
        dist = s["distribution"]
        if dist == "normal":
            v = rng.normal(s["mean"], s["std"], n)
        elif dist == "uniform":
            v = rng.uniform(s["low"], s["high"], n)
        elif dist == "triangular":
            v = rng.triangular(s["low"], s["mode"], s["high"], n) if s["low"] < s["high"] else np.full(n, s["low"])
        elif dist == "integers":
            v = rng.integers(int(s["low"]), int(s["high"]), n, endpoint=True)
        elif dist == "choice":
            v = [s["values"][i] for i in rng.integers(0, len(s["values"]), n)]
        else:
            v = [s["value"]] * n
        out[k] = [x.item() if hasattr(x, "item") else x for x in v]
    return out


@dataclass
class Run:
    index: int
    sample: int | None
    values: dict  # varied key -> value
    scenario_dict: dict
    scenario: object  # orchestrator.scenario.Scenario


def plan(study: Study) -> list[Run]:
    """Every run of the study with its scenario, built and checked; StudyError on the first bad key."""
    from ..scenario import ScenarioError, check, from_dict

    mc = draws(study)
    grid_points = list(itertools.product(*study.grid.values())) if study.grid else [()]
    samples = range(study.samples) if study.samples else [None]
    runs = []
    for point in grid_points:
        for j in samples:
            values = dict(zip(study.grid, point))
            if j is not None:
                values.update({k: v[j] for k, v in mc.items()})
            d = copy.deepcopy(study.base_dict)
            for table, changes in (("set", study.fixed), ("grid/random", values)):
                for k, v in changes.items():
                    try:
                        apply(d, k, v)
                    except StudyError as e:
                        raise StudyError(f"{study.source}: [{table}] {e}") from None
            try:
                sc = from_dict(d, str(study.base))
                check(sc)
            except ScenarioError as e:
                what = ", ".join(f"{k} = {v!r}" for k, v in {**study.fixed, **values}.items())
                raise StudyError(f"{study.source}: the run with {what or 'the base as it is'}: {e}") from None
            runs.append(Run(len(runs), j, values, d, sc))
    return runs


# --- FMUs ------------------------------------------------------------------------------------

def check_parameters(study: Study, runs: list[Run], fmus: list[dict[str, str]]) -> None:
    """Every varied or set FMU parameter is declared by the FMU it is meant for (a parameter an FMU
    does not declare would be dropped with a warning in every run: the study would vary nothing)."""
    from fmpy import read_model_description

    names: dict[str, set[str]] = {}

    def declared(path: str) -> set[str]:
        if path not in names:
            names[path] = {v.name for v in read_model_description(path).modelVariables}
        return names[path]

    keys = list(study.fixed) + study.varied
    for r, f in zip(runs, fmus):
        for key in keys:
            p = parameter_name(key)
            if p is None:
                continue
            table, index, name = p
            fmu = (f.get(r.scenario.catenary_fmu_name) if table == "catenary"
                   else f.get(r.scenario.pantograph_fmu_key(min(index, len(r.scenario.pantographs) - 1) + 1)))
            if table == "catenary" and r.scenario.catenary_fmu:
                fmu = r.scenario.catenary_fmu
            if fmu is None:
                continue  # an explicit pantograph FMU file of the scenario: its own checks apply
            if name not in declared(fmu):
                raise StudyError(f"{study.source}: key {key!r}: {Path(fmu).name} has no parameter {name!r}; its "
                                 f"parameters: {', '.join(sorted(n for n in declared(fmu) if '[' not in n))}")


# --- the jobs --------------------------------------------------------------------------------

def jobs_for(study: Study, runs: list[Run], fmus: list[dict[str, str]], out: Path) -> list:
    """One orchestrator.study.jobs.scenario_job per run, in out/runs/<digest>/: keyed by the run's
    scenario TOML and its name (the one thing the base's location gives the scenario), never by
    where the FMU files and the base file lie (their content is the key)."""
    from . import jobs

    digests: dict[str, str] = {}
    return [jobs.job(r.scenario_dict, f, f"run {r.index}", out / "runs", digests, key={"name": r.scenario.name},
                     source=str(study.base), files=jobs.own_fmus(r.scenario)) for r, f in zip(runs, fmus)]


# --- the table -------------------------------------------------------------------------------

def _is_stat(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def stat_columns(stats: dict) -> dict[str, float]:
    """The numeric statistics of one stats.json as flat columns: `pantograph<p>.<stat>`, per analysis
    window `pantograph<p>.windows.<name>.<stat>`, per overlap passed
    `pantograph<p>.overlaps.<outgoing>><incoming>.<stat>`, and the run's own (`uplift_at_support_max_mm`).
    Sample counts and an overlap's extent are not statistics; a value None (no support in a window,
    no handover) is left out, so the table shows it as NaN."""
    cols = {}

    def add(prefix: str, d: dict, skip=()) -> None:
        cols.update({f"{prefix}.{s}": float(x) for s, x in d.items() if _is_stat(x) and s not in skip})

    for k, v in stats.items():
        if isinstance(v, dict) and k.startswith("pantograph"):
            add(k, v)
            for name, w in (v.get("windows") or {}).items():
                add(f"{k}.windows.{name}", w, skip=("samples",))
            for ov in v.get("overlaps") or []:
                add(f"{k}.overlaps.{ov['outgoing']}>{ov['incoming']}", ov, skip=("samples", "x_from_m", "x_to_m"))
        elif _is_stat(v):
            cols[k] = float(v)
    return cols


def rows(study: Study, runs: list[Run], outcomes: list) -> list[dict]:
    stat_names: list[str] = []
    for o in outcomes:
        if o.ok:
            for c in stat_columns(o.value["stats"]):
                if c not in stat_names:
                    stat_names.append(c)
    table = []
    for r, o in zip(runs, outcomes):
        row = {"run": r.index, "sample": r.sample, **{k: r.values[k] for k in study.varied},
               "status": o.status, "reason": o.reason, "wall_s": o.value.get("wall_s") if o.ok else None,
               "resumed": o.resumed, "folder": str(o.job.folder)}
        st = stat_columns(o.value["stats"]) if o.ok else {}
        row.update({c: st.get(c, math.nan) for c in stat_names})
        table.append(row)
    return table


def write_table(table: list[dict], out: Path) -> tuple[Path, Path]:
    """DIR/runs.parquet and DIR/runs.csv (pyarrow), one row per run."""
    import pyarrow as pa
    import pyarrow.csv as pacsv
    import pyarrow.parquet as pq

    t = pa.Table.from_pylist(table)
    pq.write_table(t, out / "runs.parquet")
    pacsv.write_csv(t, out / "runs.csv")
    return out / "runs.parquet", out / "runs.csv"


def read_table(out: str | Path) -> list[dict]:
    """The runs table of a study folder as a list of rows."""
    import pyarrow.parquet as pq
    return pq.read_table(Path(out) / "runs.parquet").to_pylist()


# --- the command -----------------------------------------------------------------------------

def run_study(study: Study, out: str | Path, workers: int | None = None, scheduler: str | None = None,
              progress: bool = True, backend: str = "dask") -> dict:
    """Plan, build, run (orchestrator.study.executor) and tabulate the study into `out`."""
    from . import executor, jobs

    out = Path(out)
    t0 = time.perf_counter()
    runs = plan(study)
    fmus = jobs.fmus_for([r.scenario for r in runs])  # built here once, not in the workers
    check_parameters(study, runs, fmus)
    out.mkdir(parents=True, exist_ok=True)
    outcomes = executor.execute(jobs_for(study, runs, fmus, out), backend=backend, workers=workers,
                                scheduler=scheduler, progress=progress, desc=study.name)
    table = rows(study, runs, outcomes)
    files = list(write_table(table, out))
    from ..reports import sweep_plots
    files += sweep_plots.plot_all(study, table, out / "plots")
    envelope = None
    if study.acceptance is not None or "run.speed_kmh" in study.grid:
        from ..analysis import envelope as envelope_mod
        try:
            envelope = envelope_mod.evaluate(study, table, out)
        except envelope_mod.EnvelopeError as e:
            raise StudyError(str(e)) from None
        files += envelope["files"]
    wall = time.perf_counter() - t0
    summary = {"name": study.name, "source": study.source, "base": str(study.base), "set": study.fixed,
               "grid": study.grid, "random": {"samples": study.samples, "seed": study.seed, **study.random},
               "runs": len(table), "completed": sum(o.ok for o in outcomes),
               "failed": sum(not o.ok for o in outcomes), "resumed": sum(o.resumed for o in outcomes),
               "wall_s": wall, "scheduler": scheduler or f"local cluster ({workers or executor.default_workers()} workers)",
               "envelope_passed": None if envelope is None else envelope["passed"]}
    (out / "study.json").write_text(json.dumps(summary, indent=2))
    files.append(out / "study.json")
    return {"summary": summary, "table": table, "files": files, "outcomes": outcomes, "envelope": envelope}


def main(args) -> int:
    from .executor import ExecutorError
    from ..scenario import ScenarioError, check_out

    try:
        study = load(args.study)
        out = check_out(Path(args.out) if args.out else Path("out") / study.name)
        res = run_study(study, out, workers=getattr(args, "jobs", None), scheduler=args.scheduler)
    except (StudyError, ExecutorError, ScenarioError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    s = res["summary"]
    for o in res["outcomes"]:
        if not o.ok:
            print(f"failed: {o.job.label} ({o.job.folder}): {o.reason}", file=sys.stderr)
    if res["envelope"] is not None:
        print(res["envelope"]["markdown"])
    print(f"{s['runs']} runs ({s['completed']} completed, {s['failed']} failed, {s['resumed']} from an earlier start) "
          f"in {s['wall_s']:.0f} s on {s['scheduler']}; wrote {out}/runs.parquet, runs.csv, plots/, study.json")
    return 1 if s["failed"] else 0
