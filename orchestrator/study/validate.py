"""`catenary-hil validate en50318`: the EN 50318:2002 acceptance test of a catenary model.

Runs the shipped scenarios en50318-250 and en50318-300 (the reference catenary of EN 50318 with
the 2-mass reference pantograph, contact force filtered at 20 Hz over the central analysis spans)
with the chosen catenary FMU, and compares each statistic with the standard's range of accepted
results. Writes DIR/validation.json, DIR/validation.md and the runs (with their plots) under
DIR/<speed>kmh/. The FE catenary must pass every row (exit code 1 otherwise); for the real-time
catenaries (the other catenary words of fmus/registry.py) a miss is a finding, reported with a note,
exit code 0.

The ranges are those reported for EN 50318:2002 by independent codes (the standard's text was not
at hand), see fmus/common/line.py:en50318.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

# (stats key, label, unit, {speed km/h: (low, high)})
RANGES = [
    ("mean_N", "mean force", "N", {250: (110, 120), 300: (110, 120)}),
    ("std_N", "standard deviation", "N", {250: (26, 31), 300: (32, 40)}),
    ("stat_max_N", "statistical max (mean + 3 sigma)", "N", {250: (190, 210), 300: (210, 230)}),
    ("stat_min_N", "statistical min (mean - 3 sigma)", "N", {250: (20, 40), 300: (-5, 20)}),
    ("max_N", "actual max", "N", {250: (175, 210), 300: (190, 225)}),
    ("min_N", "actual min", "N", {250: (50, 75), 300: (30, 55)}),
    ("uplift_at_support_max_mm", "max uplift at a support", "mm", {250: (48, 55), 300: (55, 65)}),
    ("loss_of_contact_pct", "loss of contact", "%", {250: (0, 0), 300: (0, 0)}),
]
SPEEDS = (250, 300)


def _value(st: dict, key: str) -> float:
    return float(st[key] if key in st else st["pantograph1"][key])


def rows_for(speed: int, st: dict, repeats: list[dict] = ()) -> list[dict]:
    """Compare one run's statistics (stats.json) with the ranges at its speed. With `repeats` (the
    statistics of the run perturbed at round-off level, orchestrator.run.perturbed) each row also
    carries the spread {min, max, half_range} over the run and its repeats, and `ok_within_spread`:
    whether the whole spread lies inside the range (a verdict that holds whatever the last bits)."""
    rows = []
    for key, label, unit, ranges in RANGES:
        lo, hi = ranges[speed]
        value = _value(st, key)
        row = {"quantity": label, "key": key, "unit": unit, "speed": speed, "low": lo, "high": hi,
               "value": value, "ok": bool(lo <= value <= hi)}
        if repeats:
            vals = [value] + [_value(r, key) for r in repeats]
            row["spread"] = {"min": min(vals), "max": max(vals), "half_range": 0.5 * (max(vals) - min(vals)),
                             "runs": len(vals)}
            row["ok_within_spread"] = bool(lo <= min(vals) and max(vals) <= hi)
        rows.append(row)
    return rows


def run_en50318(catenary: str = "fe", out: str | Path = Path("out/validate-en50318"), jobs: int = 2,
                scheduler: str | None = None, spread: int = 1, progress: bool = False) -> dict:
    """Run EN 50318 at both speeds with the given catenary (a word of registry.words("catenary")), `jobs` at a
    time (orchestrator.study.executor; on the Dask cluster at `scheduler` when given). spread > 1: each
    speed also repeated spread - 1 times perturbed at round-off level (into out/spread/<speed>kmh-<k>/),
    and each row carries its spread. progress: a progress bar over the runs.

    Returns {'catenary', 'rows': [{quantity, key, unit, speed, low, high, value, ok}], 'passed',
    'stats': {speed: stats.json}, 'files'}; writes validation.json / validation.md into out.
    Raises RuntimeError when a run does not complete.
    """
    from . import executor
    from .jobs import fmus_for, scenario_job
    from ..run import perturbed
    from ..scenario import load
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    folders = {v: out / f"{v}kmh" for v in SPEEDS}
    spread = max(int(spread), 1)
    # (speed, repeat k, folder, label): the nominal runs first, then the perturbed repeats
    runs = [(v, 0, folders[v], f"{v} km/h") for v in SPEEDS]
    runs += [(v, k, out / "spread" / f"{v}kmh-{k}", f"{v} km/h, repeat {k}") for v in SPEEDS for k in range(1, spread)]
    scenarios = [perturbed(load(f"en50318-{v}").with_changes(catenary=catenary), k) for v, k, _, _ in runs]
    fmus = fmus_for(scenarios)  # built once here, not in two processes at the same time
    pending = [executor.Job(scenario_job, {"scenario": sc, "folder": str(folder), "fmus": f, "plots": None},
                            label) for sc, f, (_, _, folder, label) in zip(scenarios, fmus, runs)]
    outcomes = executor.execute(pending, workers=min(jobs, len(pending)), scheduler=scheduler,
                                progress=progress, desc="EN 50318")
    failed = [o for o in outcomes if not o.ok]
    if failed:
        raise RuntimeError("; ".join(f"{o.job.label}: {o.reason}" for o in failed))
    all_stats = {v: o.value["stats"] for (v, k, _, _), o in zip(runs, outcomes) if k == 0}
    repeats = {v: [o.value["stats"] for (w, k, _, _), o in zip(runs, outcomes) if w == v and k] for v in SPEEDS}
    rows = [r for v in SPEEDS for r in rows_for(v, all_stats[v], repeats[v])]
    result = {"reference": "EN 50318:2002 (ranges as reported by independent codes)", "catenary": catenary,
              "rows": rows, "passed": all(r["ok"] for r in rows), "stats": {str(v): all_stats[v] for v in SPEEDS},
              "runs": {str(v): str(folders[v]) for v in SPEEDS}}
    (out / "validation.json").write_text(json.dumps(result, indent=2))
    (out / "validation.md").write_text(markdown(result))
    result["files"] = [str(out / "validation.json"), str(out / "validation.md")]
    return result


def _spread_text(r: dict) -> str:
    return f" +- {r['spread']['half_range']:.2g}" if "spread" in r else ""


def _verdict(r: dict) -> str:
    if not r["ok"]:
        return "FAIL"
    return "pass" if r.get("ok_within_spread", True) else "pass (not over the whole spread)"


def table(result: dict) -> str:
    spread = any("spread" in r for r in result["rows"])
    lines = [f"EN 50318 validation, {result['catenary']} catenary (contact force low-pass 20 Hz, central spans)",
             f"{'quantity':<36}{'km/h':>6}{'range':>16}{'computed':>11}{'  spread' if spread else ''}  verdict"]
    for r in result["rows"]:
        rng = f"{r['low']:g} - {r['high']:g} {r['unit']}" if r["low"] != r["high"] else f"{r['low']:g} {r['unit']}"
        sp = f"{_spread_text(r):<10}" if spread else ""
        lines.append(f"{r['quantity']:<36}{r['speed']:>6}{rng:>16}{r['value']:>11.2f}{sp}  {_verdict(r)}")
    if spread:
        n = max(r["spread"]["runs"] for r in result["rows"] if "spread" in r)
        lines.append(f"+-: half the range over {n} runs perturbed at round-off level (orchestrator.run.perturbed)")
    lines.append("all rows within range" if result["passed"] else
                 f"{sum(not r['ok'] for r in result['rows'])} row(s) outside range")
    return "\n".join(lines)


def markdown(result: dict) -> str:
    lines = [f"# EN 50318 validation: {result['catenary']} catenary", "",
             f"{result['reference']}; contact force low-pass filtered at 20 Hz over the two central spans.", "",
             "| quantity | speed (km/h) | accepted range | computed | verdict |", "|---|---|---|---|---|"]
    for r in result["rows"]:
        rng = f"{r['low']:g} - {r['high']:g} {r['unit']}" if r["low"] != r["high"] else f"{r['low']:g} {r['unit']}"
        verdict = _verdict(r)
        lines.append(f"| {r['quantity']} | {r['speed']} | {rng} | {r['value']:.2f}{_spread_text(r)} {r['unit']} | "
                     f"{verdict if r['ok'] else '**FAIL**'} |")
    lines += ["", f"Result: {'all rows within range' if result['passed'] else 'outside range in at least one row'}.", ""]
    for v, folder in result["runs"].items():
        name = Path(folder).name
        lines += [f"## {v} km/h", "", f"![contact force]({name}/force.png)", "",
                  f"![contact point displacement]({name}/displacement.png)", "", f"![spectra]({name}/spectra.png)", ""]
    return "\n".join(lines)


def main(args) -> int:
    """`catenary-hil validate en50318 [--catenary WORD] [--out DIR]` (WORD: registry.words("catenary"))."""
    if args.reference != "en50318":
        print(f"error: unknown acceptance test {args.reference!r}; known: en50318", file=sys.stderr)
        return 2
    from ..scenario import ScenarioError, check_out
    try:
        spread = 1 if getattr(args, "spread", None) is None else args.spread
        if spread < 1:
            raise ScenarioError(f"--spread = {spread}: the number of runs must be at least 1")
        result = run_en50318(args.catenary, check_out(args.out), scheduler=getattr(args, "scheduler", None),
                             spread=spread, progress=True)
    except (RuntimeError, ScenarioError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    print(table(result))
    print(f"wrote {', '.join(result['files'])} and the runs under {args.out}/")
    if result["passed"]:
        return 0
    if args.catenary == "fe":
        return 1
    print(f"note: the {args.catenary} catenary misses EN 50318 in some rows; for a real-time model this is a "
          f"finding, not a failure (the FE reference is the one that must pass)")
    return 0
