"""Figures of `catenary-hil sweep` (the only sweep module that imports matplotlib; Agg, no display).

One PNG per statistic, one panel per varied key. Against a grid key: the statistic's mean over the
Monte Carlo samples at each grid value, one line per combination of the other grid keys, with the
samples' spread as bands (min-max light, mean +- one standard deviation darker); without samples,
one point per run. At most eight lines: evenly spaced values when one other key has more, else
the other keys pooled (the line their mean, the bands their spread). Against a random
key: every run as a point (the sampled value on the abscissa).
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

MAX_LINES = 8
NON_STATS = {"run", "sample", "status", "reason", "wall_s", "resumed", "folder"}
# a study key or statistic (its last dotted part) in words; the unit from the name's suffix
WORDS = {"speed_kmh": "train speed", "x_start_m": "start position", "x_end_m": "end position",
         "step_s": "communication step", "mean_N": "mean contact force", "std_N": "standard deviation of the force",
         "stat_max_N": "statistical max (mean + 3 sigma)", "stat_min_N": "statistical min (mean - 3 sigma)",
         "max_N": "actual max of the force", "min_N": "actual min of the force",
         "loss_of_contact_pct": "loss of contact", "rms_0_2_N": "force r.m.s. 0-2 Hz",
         "rms_7_18_N": "force r.m.s. 7-18 Hz", "rms_0_20_N": "force r.m.s. 0-20 Hz",
         "uplift_at_support_max_mm": "max uplift at a support", "dropper_height_error_std": "dropper length error std",
         "dropper_height_error_seed": "dropper length error seed", "tension": "tension", "preset": "preset"}
UNITS = (("_kmh", "km/h"), ("_pct", "%"), ("_mm", "mm"), ("_N", "N"), ("_m", "m"), ("_s", "s"))


def words(name: str) -> str:
    """'pantograph1.std_N' -> 'standard deviation of the force, pantograph 1 (N)'; 'run.speed_kmh' ->
    'train speed (km/h)'; an unknown name as it is, with its unit where its suffix gives one."""
    parts = name.split(".")
    last = parts[-1]
    unit = next((u for suffix, u in UNITS if last.endswith(suffix)), None)
    if last == "dropper_height_error_std":
        unit = "m"
    elif last == "tension":
        unit = "N"
    text = WORDS.get(last, last.replace("_", " "))
    where = [m.group(1) + " " + m.group(2) for m in (re.fullmatch(r"(pantograph)(\d+)", q) for q in parts[:-1]) if m]
    wire = [q.replace("_", " ") for q in parts[:-1] if q in ("contact_wire", "messenger")]
    window = [parts[i + 1] for i, q in enumerate(parts[:-2]) if q == "windows"]  # <prefix>.windows.<name>.<stat>
    text = " ".join([*wire, text]) + (f", {where[0]}" if where else "") + (f", window {window[0]}" if window else "")
    return f"{text} ({unit})" if unit else text


TRANSIENT_SPANS = 2.0  # a start from rest disturbs an analysis section that starts closer than this


def in_start_transient(row: dict) -> bool:
    """Whether the run of a sweep row started from rest less than TRANSIENT_SPANS spans before its
    analysis section (read from the run's run.json), so that the start transient reaches it."""
    import json
    try:
        sc = json.loads((Path(row["folder"]) / "run.json").read_text())["scenario"]
        line = sc["catenary"]["line"]
        from fmus.common.line import load
        span = float(load(line).span_length) if isinstance(line, str) else float(line["span_length"])
        x0, a = float(sc["run"]["x_start_m"]), float(sc["analysis"]["x_from_m"])
    except (OSError, KeyError, TypeError, ValueError, ImportError):
        return False
    return sc["run"].get("start", "rest") == "rest" and a - x0 < TRANSIENT_SPANS * span


def _transient_failures(ax, table, stat, failed) -> None:
    """Ring and name the runs that fail a limit with their analysis section in the start transient."""
    from ..analysis.envelope import SPEED
    hits = [r for r in table if r.get(stat) is not None and failed(r) and in_start_transient(r)]
    if hits:
        ax.plot([float(r[SPEED]) for r in hits], [r[stat] for r in hits], "o", mfc="none", mec="C1", ms=10,
                label="fails: analysis section in the start transient")


def _limits(ax, study, table, stat) -> None:
    """The acceptance criteria of a speed sweep (orchestrator.analysis.envelope) over the speeds of the panel."""
    acceptance = getattr(study, "acceptance", None)
    if acceptance is None:
        return
    from ..analysis.envelope import SPEED, criteria, fm_limit
    c = criteria(acceptance)
    p = f"pantograph{c['pantograph']}."
    v = np.array(sorted({float(r[SPEED]) for r in table}))
    style = {"color": "C3", "lw": 1.2, "ls": "--"}
    if stat == p + "mean_N":
        ax.plot(v, [fm_limit(c, x) for x in v], label="limit: Fm <= a v^2 + b", **style)
        failed = lambda r: r[stat] > fm_limit(c, float(r[SPEED]))  # noqa: E731
    elif stat == p + "std_N":
        fm = [np.nanmean([r[p + "mean_N"] for r in table if float(r[SPEED]) == x and r.get(p + "mean_N") is not None])
              for x in v]
        ax.plot(v, c["sigma_ratio"] * np.asarray(fm, float), label=f"limit: {c['sigma_ratio']:g} Fm", **style)
        failed = lambda r: r.get(p + "mean_N") is not None and r[stat] > c["sigma_ratio"] * r[p + "mean_N"]  # noqa: E731
    elif stat == p + "stat_min_N":
        ax.axhline(0.0, label="limit: > 0 N", **style)
        failed = lambda r: r[stat] <= 0.0  # noqa: E731
    elif stat == p + "loss_of_contact_pct":
        ax.axhline(c["loss_limit_pct"], label=f"limit: {c['loss_limit_pct']:g} %", **style)
        failed = lambda r: r[stat] > c["loss_limit_pct"]  # noqa: E731
    elif stat == "uplift_at_support_max_mm" and c.get("uplift_limit_mm") is not None:
        ax.axhline(c["uplift_limit_mm"], label=f"limit: {c['uplift_limit_mm']:g} mm", **style)
        failed = lambda r: r[stat] > c["uplift_limit_mm"]  # noqa: E731
    else:
        return
    _transient_failures(ax, table, stat, failed)
    ax.legend(fontsize=6)


def statistics(study, table: list[dict]) -> list[str]:
    varied = set(study.varied)
    return [c for c in (table[0] if table else {}) if c not in NON_STATS and c not in varied]


def _numeric(values) -> bool:
    return all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)


def _panel_grid(ax, study, table, key, stat):
    others = [k for k in study.grid if k != key]
    combos = sorted({tuple(r[k] for k in others) for r in table},
                    key=lambda c: tuple((0, v) if isinstance(v, (int, float)) else (1, str(v)) for v in c))
    pooled = False
    if len(combos) > MAX_LINES and len(others) == 1:  # evenly spaced values of the other key, ends included
        combos = [combos[i] for i in sorted(set(np.linspace(0, len(combos) - 1, MAX_LINES).round().astype(int)))]
    elif len(combos) > MAX_LINES:
        others, combos, pooled = [], [()], True
    xs_all = list(dict.fromkeys(r[key] for r in table))
    numeric = _numeric(xs_all)
    xs_all = sorted(xs_all) if numeric else xs_all
    pos = {x: (x if numeric else i) for i, x in enumerate(xs_all)}
    for ci, combo in enumerate(combos):
        sel = [r for r in table if tuple(r[k] for k in others) == combo]
        label = ", ".join(f"{k} = {v:g}" if isinstance(v, float) else f"{k} = {v}" for k, v in zip(others, combo))
        xs, mean, sd, lo, hi = [], [], [], [], []
        for x in xs_all:
            v = np.array([r[stat] for r in sel if r[key] == x and r[stat] is not None], dtype=float)
            v = v[np.isfinite(v)]
            if v.size == 0:
                continue
            xs.append(pos[x])
            mean.append(v.mean())
            sd.append(v.std(ddof=1) if v.size > 1 else 0.0)
            lo.append(v.min())
            hi.append(v.max())
        if not xs:
            continue
        colour = f"C{ci % 10}"
        xs, mean, sd = np.array(xs, float), np.array(mean), np.array(sd)
        ax.plot(xs, mean, "o-", color=colour, ms=4, label=label or None)
        if study.samples > 1 or pooled:
            ax.fill_between(xs, lo, hi, color=colour, alpha=0.15, lw=0)
            ax.fill_between(xs, mean - sd, mean + sd, color=colour, alpha=0.3, lw=0)
    if not numeric:
        ax.set_xticks(range(len(xs_all)), [str(x) for x in xs_all])
    if any(ax.get_legend_handles_labels()[1]):
        ax.legend(fontsize=6)


def _panel_random(ax, table, key, stat):
    x = np.array([r[key] for r in table], dtype=float)
    y = np.array([math.nan if r[stat] is None else r[stat] for r in table], dtype=float)
    ax.plot(x, y, ".", ms=4, color="C0")


WINDOW_STAT = re.compile(r"^(?P<prefix>.+)\.windows\.(?P<window>[^.]+)\.(?P<stat>[^.]+)$")


def _figures(stats: list[str]) -> list[tuple[str, list[str]]]:
    """The figures to draw: (file stem, its statistics, one row of panels each). A statistic of an
    analysis window (`<prefix>.windows.<name>.<stat>`) shares one figure with the same statistic of
    the other windows, a row per window in their order; any other statistic has a figure of its own."""
    figures: dict[str, list[str]] = {}
    for stat in stats:
        m = WINDOW_STAT.match(stat)
        figures.setdefault(f"{m['prefix']}.windows.{m['stat']}" if m else stat, []).append(stat)
    return list(figures.items())


def plot_all(study, table: list[dict], folder: Path) -> list[Path]:
    """One PNG per statistic (per statistic over all analysis windows), a panel per varied key."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    keys = [k for k in study.varied if _numeric([r[k] for r in table]) or k in study.grid]
    files = []
    if not keys or not table:
        return files
    for stem, rows in _figures(statistics(study, table)):
        fig, axes = plt.subplots(len(rows), len(keys), figsize=(4.2 * len(keys), 0.4 + 3.2 * len(rows)),
                                 squeeze=False)
        for ax_row, stat in zip(axes, rows):
            for ax, key in zip(ax_row, keys):
                if key in study.grid:
                    _panel_grid(ax, study, table, key, stat)
                else:
                    _panel_random(ax, table, key, stat)
                if key == "run.speed_kmh":
                    _limits(ax, study, table, stat)  # the section's limits; none drawn for a window
                ax.set_xlabel(words(key), fontsize=8)
                ax.set_ylabel(words(stat), fontsize=8)
                ax.grid(alpha=0.3)
        band = " (bands: min-max and mean +- 1 sigma of the samples)" if study.samples > 1 else ""
        fig.suptitle(f"{study.name}: {words(stem)}{band}", fontsize=10)
        fig.tight_layout()
        path = folder / (re.sub(r"[^A-Za-z0-9_.-]+", "_", stem) + ".png")
        fig.savefig(path, dpi=110)
        plt.close(fig)
        files.append(path)
    return files
