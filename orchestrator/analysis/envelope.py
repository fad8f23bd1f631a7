"""The acceptance envelope of a speed sweep (`catenary-hil sweep` with `run.speed_kmh` in [grid]):
every run's contact force statistics against the criteria of current collection quality, a
pass/fail table per speed and one plot.

Criteria (pantograph `pantograph` of the study, default 1; v the speed in km/h):
- mean contact force Fm <= fm_a * v^2 + fm_b (default 0.00097 v^2 + 70 N, the AC target curve);
- standard deviation sigma <= sigma_ratio * Fm (default 0.3);
- statistical minimum Fm - 3 sigma > 0 N;
- loss of contact <= loss_limit_pct (default 0 %: a simulation has no arcing tolerance);
- maximum uplift at a support <= uplift_limit_mm (only when the study gives it: the limit is the
  line's design clearance, not a number of the standard).

The force curve and the 0.3 ratio are recalled from EN 50367 / the Energy TSI (the limit on the mean
contact force of AC lines and the limit on its standard deviation); they were NOT verified against
the text of the standards, which was not at hand: check them before using a verdict for acceptance.
Every criterion can be set in the study's [acceptance] table (system = "AC" selects the defaults).

Writes DIR/envelope.md, DIR/envelope.json and DIR/envelope.png.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

SOURCE = ("EN 50367 / Energy TSI, recalled (not verified against the standards' text): "
          "Fm <= 0.00097 v^2 + 70 N for AC lines, sigma <= 0.3 Fm")
DEFAULTS = {"AC": {"fm_a": 0.00097, "fm_b": 70.0, "sigma_ratio": 0.3, "loss_limit_pct": 0.0}}
KEYS = {"system", "pantograph", "fm_a", "fm_b", "sigma_ratio", "loss_limit_pct", "uplift_limit_mm"}
SPEED = "run.speed_kmh"


class EnvelopeError(ValueError):
    pass


def criteria(acceptance: dict | None) -> dict:
    a = dict(acceptance or {})
    extra = set(a) - KEYS
    if extra:
        raise EnvelopeError(f"[acceptance]: unknown key(s) {sorted(extra)}; known: {sorted(KEYS)}")
    system = a.get("system", "AC")
    if system not in DEFAULTS:
        raise EnvelopeError(f"[acceptance] system = {system!r}: only {', '.join(DEFAULTS)} has recalled defaults; "
                            f"give fm_a, fm_b, sigma_ratio and loss_limit_pct for another system")
    c = {**DEFAULTS[system], "system": system, "pantograph": 1, "uplift_limit_mm": None, **a}
    return c


def fm_limit(c: dict, v_kmh: float) -> float:
    return c["fm_a"] * v_kmh ** 2 + c["fm_b"]


def check_row(c: dict, row: dict) -> dict:
    """One run's verdicts (None where the run has no statistics)."""
    p = f"pantograph{c['pantograph']}."
    v = float(row[SPEED])
    fm, sd = row.get(p + "mean_N"), row.get(p + "std_N")
    loss, up = row.get(p + "loss_of_contact_pct"), row.get("uplift_at_support_max_mm")
    out = {"speed_kmh": v, "run": row["run"], "status": row["status"], "Fm_N": fm, "Fm_limit_N": fm_limit(c, v),
           "sigma_N": sd, "sigma_limit_N": None, "stat_min_N": None, "loss_of_contact_pct": loss,
           "uplift_mm": up, "uplift_limit_mm": c["uplift_limit_mm"]}
    if row["status"] != "completed" or fm is None or not math.isfinite(fm):
        out.update(ok_Fm=None, ok_sigma=None, ok_stat_min=None, ok_loss=None, ok_uplift=None, passed=False)
        return out
    out["sigma_limit_N"] = c["sigma_ratio"] * fm
    out["stat_min_N"] = fm - 3 * sd
    out["ok_Fm"] = bool(fm <= out["Fm_limit_N"])
    out["ok_sigma"] = bool(sd <= out["sigma_limit_N"])
    out["ok_stat_min"] = bool(out["stat_min_N"] > 0.0)
    out["ok_loss"] = bool(loss <= c["loss_limit_pct"])
    out["ok_uplift"] = None if c["uplift_limit_mm"] is None else bool(up <= c["uplift_limit_mm"])
    out["passed"] = all(out[k] is not False for k in ("ok_Fm", "ok_sigma", "ok_stat_min", "ok_loss", "ok_uplift"))
    return out


def per_speed(checked: list[dict]) -> list[dict]:
    """One row per speed: runs, passed, and the worst value of each criterion over the runs."""
    speeds = sorted({r["speed_kmh"] for r in checked})
    table = []
    for v in speeds:
        rs = [r for r in checked if r["speed_kmh"] == v]
        ok = [r for r in rs if r["ok_Fm"] is not None]

        def worst(key, fn=max):
            vals = [r[key] for r in ok if r[key] is not None]
            return fn(vals) if vals else None
        table.append({"speed_kmh": v, "runs": len(rs), "passed_runs": sum(r["passed"] for r in rs),
                      "Fm_max_N": worst("Fm_N"), "Fm_limit_N": rs[0]["Fm_limit_N"],
                      "sigma_over_Fm_max": worst_ratio(ok), "stat_min_min_N": worst("stat_min_N", min),
                      "loss_max_pct": worst("loss_of_contact_pct"), "uplift_max_mm": worst("uplift_mm"),
                      "uplift_limit_mm": rs[0]["uplift_limit_mm"], "passed": all(r["passed"] for r in rs)})
    return table


def worst_ratio(rows: list[dict]) -> float | None:
    vals = [r["sigma_N"] / r["Fm_N"] for r in rows if r["Fm_N"]]
    return max(vals) if vals else None


def markdown(c: dict, speeds: list[dict], study_name: str) -> str:
    def f(x, fmt=".1f"):
        return "—" if x is None else format(x, fmt)
    up = f"uplift <= {c['uplift_limit_mm']:g} mm" if c["uplift_limit_mm"] is not None else "uplift (no limit given)"
    lines = [f"# Acceptance envelope: {study_name} (pantograph {c['pantograph']}, {c['system']})", "",
             f"Criteria: Fm <= {c['fm_a']:g} v^2 + {c['fm_b']:g} N; sigma <= {c['sigma_ratio']:g} Fm; Fm - 3 sigma > 0; "
             f"loss of contact <= {c['loss_limit_pct']:g} %; {up}. Source: {SOURCE}. A speed passes when every "
             f"run at it passes (worst values over its runs below).", "",
             "| speed (km/h) | runs | passed | max Fm (N) | Fm limit (N) | max sigma/Fm | min Fm-3sigma (N) | "
             "max loss (%) | max uplift (mm) | verdict |", "|" + "---|" * 10]
    for s in speeds:
        lines.append(f"| {s['speed_kmh']:g} | {s['runs']} | {s['passed_runs']} | {f(s['Fm_max_N'])} | "
                     f"{s['Fm_limit_N']:.1f} | {f(s['sigma_over_Fm_max'], '.3f')} | {f(s['stat_min_min_N'])} | "
                     f"{f(s['loss_max_pct'], '.2f')} | {f(s['uplift_max_mm'])} | {'pass' if s['passed'] else '**FAIL**'} |")
    return "\n".join(lines) + "\n"


def plot(c: dict, checked: list[dict], path: Path, title: str) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    ok = [r for r in checked if r["ok_Fm"] is not None]
    v = np.array([r["speed_kmh"] for r in ok])
    vv = np.linspace(min([r["speed_kmh"] for r in checked]), max([r["speed_kmh"] for r in checked]), 100)
    colour = ["C2" if r["passed"] else "C3" for r in ok]
    fig, axes = plt.subplots(1, 4, figsize=(17, 3.8))
    ax = axes[0]
    ax.scatter(v, [r["Fm_N"] for r in ok], c=colour, s=14, zorder=3)
    ax.plot(vv, fm_limit(c, vv), "k-", lw=1.2, label=f"limit {c['fm_a']:g} v^2 + {c['fm_b']:g} N")
    ax.scatter(v, [r["stat_min_N"] for r in ok], c=colour, s=10, marker="v", label="Fm - 3 sigma")
    ax.axhline(0.0, color="k", lw=0.8, ls=":")
    ax.set_ylabel("mean contact force Fm (N)")
    ax.legend(fontsize=7)
    ax = axes[1]
    ax.scatter(v, [r["sigma_N"] / r["Fm_N"] for r in ok], c=colour, s=14, zorder=3)
    ax.axhline(c["sigma_ratio"], color="k", lw=1.2, label=f"sigma / Fm = {c['sigma_ratio']:g}")
    ax.set_ylabel("sigma / Fm")
    ax.legend(fontsize=7)
    ax = axes[2]
    ax.scatter(v, [r["uplift_mm"] for r in ok], c=colour, s=14, zorder=3)
    if c["uplift_limit_mm"] is not None:
        ax.axhline(c["uplift_limit_mm"], color="k", lw=1.2, label=f"limit {c['uplift_limit_mm']:g} mm")
        ax.legend(fontsize=7)
    ax.set_ylabel("max uplift at a support (mm)")
    ax = axes[3]
    ax.scatter(v, [r["loss_of_contact_pct"] for r in ok], c=colour, s=14, zorder=3)
    ax.axhline(c["loss_limit_pct"], color="k", lw=1.2, label=f"limit {c['loss_limit_pct']:g} %")
    ax.set_ylabel("loss of contact (%)")
    ax.legend(fontsize=7)
    for ax in axes:
        ax.set_xlabel("speed (km/h)")
        ax.grid(alpha=0.3)
    fig.suptitle(f"{title}: acceptance envelope (green pass, red fail; criteria recalled, not verified)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def evaluate(study, table: list[dict], out: Path) -> dict:
    """Check every run of a speed sweep; write envelope.md/.json/.png into out. EnvelopeError naming
    the study file when it is no speed sweep or its [acceptance] table is wrong."""
    if SPEED not in study.varied:
        raise EnvelopeError(f"{study.source}: [acceptance] needs {SPEED!r} in [grid] or [random] (a speed sweep)")
    try:
        c = criteria(study.acceptance)
    except EnvelopeError as e:
        raise EnvelopeError(f"{study.source}: {e}") from None
    checked = [check_row(c, r) for r in table]
    speeds = per_speed(checked)
    md = markdown(c, speeds, study.name)
    out = Path(out)
    (out / "envelope.md").write_text(md)
    (out / "envelope.json").write_text(json.dumps({"criteria": c, "source": SOURCE, "speeds": speeds,
                                                   "runs": checked}, indent=1))
    files = [out / "envelope.md", out / "envelope.json", plot(c, checked, out / "envelope.png", study.name)]
    return {"criteria": c, "speeds": speeds, "runs": checked, "passed": all(s["passed"] for s in speeds),
            "markdown": md, "files": files}
